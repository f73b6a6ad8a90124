"""Robot models: a Pinocchio model from any URDF, a tool frame, and the chain that moves it.

A :class:`Robot` is the kinematic chain mjplan plans for: the revolute and prismatic
joints that move one tool frame, in Pinocchio's model order. Joints off that chain (a
gripper's fingers, the other arm of a humanoid) are locked at a given or neutral value by
Pinocchio's model reduction, so ``q`` always means the chain's joints and nothing else.
"""

from __future__ import annotations

import importlib.metadata
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Literal

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from mjplan.exceptions import (
    ChainError,
    FrameNotFoundError,
    RobotModelError,
    ShapeError,
    UnknownRobotError,
    UnsupportedJointError,
    UrdfStructureError,
)
from mjplan.urdf_checks import UrdfJointInfo, check_urdf, yourdfpy_errors

FloatArray = NDArray[np.float64]

#: Curated example-robot-data robots: name -> (URDF path under ``robots/``, tool frame).
EXAMPLE_ROBOTS: dict[str, tuple[str, str]] = {
    "panda": ("panda_description/urdf/panda.urdf", "panda_hand_tcp"),
    "xarm7": ("xarm_description/urdf/xarm7.urdf", "link_eef"),
    "ur3": ("ur_description/urdf/ur3_robot.urdf", "tool0"),
    "ur5": ("ur_description/urdf/ur5_robot.urdf", "tool0"),
    "ur10": ("ur_description/urdf/ur10_robot.urdf", "tool0"),
    "z1": ("z1_description/urdf/z1.urdf", "link06"),
    "kinova": ("kinova_description/robots/kinova.urdf", "j2s6s200_end_effector"),
    "so100": ("so_arm_description/urdf/so100.urdf", "Fixed_Jaw"),
}


@dataclass(frozen=True)
class ChainJoint:
    """One joint of the planning chain, as the exact-kinematics code needs it.

    Attributes:
        name: Joint name, as in the URDF.
        kind: ``"revolute"`` or ``"prismatic"``.
        parent: Index of the parent joint in the chain, or -1 for the world.
        placement: 4x4 homogeneous placement of this joint's frame in its parent's
            frame at q = 0 [m].
        axis: Unit joint axis in the joint's own frame.
    """

    name: str
    kind: Literal["revolute", "prismatic"]
    parent: int
    placement: FloatArray
    axis: FloatArray


def example_robot_data_dir() -> Path:
    """Return the ``share`` folder of the installed example-robot-data wheel.

    Passing it as a package dir lets ``package://example-robot-data/...`` meshes resolve.

    Raises:
        RobotModelError: The example-robot-data distribution is not installed.
    """
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError as e:
        raise RobotModelError(
            "example-robot-data is not installed; `pip install example-robot-data`"
        ) from e
    return Path(str(dist.locate_file("cmeel.prefix/share")))


@cache
def example_robot_names() -> dict[str, tuple[str, str | None]]:
    """Return every example-robot-data robot mjplan can load by name.

    The curated names of :data:`EXAMPLE_ROBOTS` come with a default tool frame; every
    other URDF of the wheel is reachable by its file stem and needs an explicit tool frame.

    Returns:
        name -> (URDF path relative to ``robots/``, default tool frame or None).
    """
    robots = example_robot_data_dir() / "example-robot-data" / "robots"
    names: dict[str, tuple[str, str | None]] = {}
    for urdf in sorted(robots.glob("*/*/*.urdf")):
        names.setdefault(urdf.stem, (str(urdf.relative_to(robots)), None))
    names.update(EXAMPLE_ROBOTS)
    return names


class Robot:
    """A kinematic chain from a URDF, with a tool frame.

    Build one with :meth:`from_urdf` or :meth:`from_example`. The configuration ``q`` has
    one entry per chain joint, in model order (:attr:`joint_names`).

    Attributes:
        name: The robot's name (URDF ``<robot name>``, or the example-robot-data name).
        model: The reduced Pinocchio model: only the chain's joints remain.
        data: Pinocchio data for :attr:`model`, reused by the methods here.
        tool_frame: Name of the tool frame.
        tool_frame_id: Its index in ``model.frames``.
        urdf_path: The URDF the model was read from.
        package_dirs: Folders where ``package://`` URIs resolve (meshes).
        chain: The chain's joints, as :class:`ChainJoint` records.
    """

    def __init__(
        self,
        model: pin.Model,
        tool_frame: str,
        *,
        name: str,
        urdf_path: Path,
        package_dirs: tuple[Path, ...] = (),
        full_model: pin.Model | None = None,
        q_locked: FloatArray | None = None,
    ) -> None:
        if not model.existFrame(tool_frame):
            raise FrameNotFoundError(
                f"tool frame {tool_frame!r} is not a frame of robot {name!r}; "
                f"its frames are {[f.name for f in model.frames]}"
            )
        self.model = model
        self.data = model.createData()
        self.name = name
        self.tool_frame = tool_frame
        self.tool_frame_id = int(model.getFrameId(tool_frame))
        self.urdf_path = urdf_path
        self.package_dirs = package_dirs
        self.full_model = full_model if full_model is not None else model
        self.q_locked = q_locked
        self.chain = _chain_of(model)
        self._tool_placement = model.frames[self.tool_frame_id].placement.homogeneous.copy()
        self._tool_parent = int(model.frames[self.tool_frame_id].parentJoint) - 1
        self._jet_constants: tuple[object, ...] | None = None  # filled by kinematics

    # ------------------------------------------------------------------ constructors
    @classmethod
    def from_urdf(
        cls,
        path: str | Path,
        tool_frame: str,
        *,
        joints: list[str] | None = None,
        q_locked: dict[str, float] | None = None,
        package_dirs: list[str | Path] | None = None,
        name: str | None = None,
    ) -> Robot:
        """Load a robot from a URDF file.

        Args:
            path: The URDF file.
            tool_frame: Name of the frame the task is about (a link or a fixed joint).
            joints: The joints to plan for, in any order; each must move the tool frame.
                Default: every joint that moves the tool frame.
            q_locked: Values for joints off the chain [rad or m]; the rest stay neutral.
            package_dirs: Folders where ``package://`` URIs resolve.
            name: Name to report; default: the URDF's robot name.

        Returns:
            The robot.

        Raises:
            RobotModelError: Any of its subclasses, with a message naming the problem.
        """
        path = Path(path)
        info = check_urdf(path)
        problems = yourdfpy_errors(path)
        if problems:
            raise UrdfStructureError(f"URDF file {str(path)!r} is invalid: {'; '.join(problems)}")
        dirs = tuple(Path(p) for p in (package_dirs or []))
        try:
            # Package dirs matter for geometry only (meshes); kinematics ignores them.
            full = pin.buildModelFromUrdf(str(path))
        except Exception as e:  # Pinocchio raises a bare RuntimeError or ValueError
            raise UrdfStructureError(
                f"Pinocchio cannot build a model from {str(path)!r}: {e}"
            ) from e
        if not full.existFrame(tool_frame):
            frames = [f.name for f in full.frames if f.name != "universe"]
            raise FrameNotFoundError(
                f"tool frame {tool_frame!r} is not a frame of {str(path)!r}; its frames are "
                f"{frames}"
            )
        model, q_ref = _reduce(full, tool_frame, joints, q_locked or {}, info)
        return cls(
            model,
            tool_frame,
            name=name or full.name,
            urdf_path=path,
            package_dirs=dirs,
            full_model=full,
            q_locked=q_ref,
        )

    @classmethod
    def from_example(
        cls,
        name: str,
        tool_frame: str | None = None,
        *,
        joints: list[str] | None = None,
        q_locked: dict[str, float] | None = None,
    ) -> Robot:
        """Load a robot of the example-robot-data package by name.

        Args:
            name: A name of :func:`example_robot_names` (``panda``, ``xarm7``, ``ur5``...).
            tool_frame: The tool frame; default: the curated robot's usual tool frame.
            joints: See :meth:`from_urdf`.
            q_locked: See :meth:`from_urdf`.

        Returns:
            The robot.

        Raises:
            UnknownRobotError: ``name`` is not an example-robot-data robot.
            RobotModelError: See :meth:`from_urdf`.
        """
        names = example_robot_names()
        if name not in names:
            raise UnknownRobotError(
                f"{name!r} is not an example-robot-data robot; available: {sorted(names)}"
            )
        rel, default_tool = names[name]
        tool = tool_frame or default_tool
        if tool is None:
            raise FrameNotFoundError(
                f"example-robot-data robot {name!r} has no default tool frame; name one"
            )
        share = example_robot_data_dir()
        return cls.from_urdf(
            share / "example-robot-data" / "robots" / rel,
            tool,
            joints=joints,
            q_locked=q_locked,
            package_dirs=[share],
            name=name,
        )

    # ------------------------------------------------------------------ properties
    @property
    def nq(self) -> int:
        """Number of chain joints n."""
        return int(self.model.nq)

    @property
    def joint_names(self) -> list[str]:
        """Chain joint names, in model order (the order of ``q``)."""
        return [j.name for j in self.chain]

    @property
    def lower(self) -> FloatArray:
        """Lower joint limits [rad or m], in model order."""
        return np.array(self.model.lowerPositionLimit, dtype=float)

    @property
    def upper(self) -> FloatArray:
        """Upper joint limits [rad or m], in model order."""
        return np.array(self.model.upperPositionLimit, dtype=float)

    def neutral(self) -> FloatArray:
        """Return the neutral configuration (all zeros for revolute and prismatic joints)."""
        return np.array(pin.neutral(self.model), dtype=float)

    def check_q(self, q: ArrayLike, what: str = "q") -> FloatArray:
        """Return ``q`` as a float vector of length :attr:`nq`, or raise :class:`ShapeError`."""
        arr = np.asarray(q, dtype=float)
        if arr.shape != (self.nq,) or not np.all(np.isfinite(arr)):
            raise ShapeError(
                f"{what} must be {self.nq} finite numbers (joints {self.joint_names}); "
                f"got shape {arr.shape}"
            )
        return arr

    # ------------------------------------------------------------------ kinematics
    def placement(self, q: ArrayLike) -> pin.SE3:
        """Return ``oMtool``, the tool placement in the world frame at ``q``."""
        qq = self.check_q(q)
        pin.forwardKinematics(self.model, self.data, qq)
        return pin.updateFramePlacement(self.model, self.data, self.tool_frame_id).copy()

    def frame_jacobian(
        self, q: ArrayLike, reference: pin.ReferenceFrame = pin.LOCAL_WORLD_ALIGNED
    ) -> FloatArray:
        """Return the 6 x n tool Jacobian (linear rows first) in the given reference frame."""
        qq = self.check_q(q)
        return np.array(
            pin.computeFrameJacobian(self.model, self.data, qq, self.tool_frame_id, reference)
        )

    def __repr__(self) -> str:
        return f"Robot({self.name!r}, tool_frame={self.tool_frame!r}, joints={self.joint_names})"


def _reduce(
    full: pin.Model,
    tool_frame: str,
    joints: list[str] | None,
    q_locked: dict[str, float],
    info: dict[str, UrdfJointInfo],
) -> tuple[pin.Model, FloatArray]:
    """Lock every joint that is not on the planning chain; return the model and lock values."""
    frame = full.frames[full.getFrameId(tool_frame)]
    moving = [full.names[i] for i in full.supports[frame.parentJoint].tolist()[1:]]
    all_joints = [full.names[i] for i in range(1, full.njoints)]
    if joints is None:
        chain = moving
    else:
        for j in joints:
            if j not in all_joints:
                raise ChainError(
                    f"joint {j!r} is not a joint of robot {full.name!r}; its joints are "
                    f"{all_joints}"
                )
        off = [j for j in joints if j not in moving]
        if off:
            raise ChainError(
                f"joint(s) {off} do not move tool frame {tool_frame!r}, so the sub-chain "
                f"does not reach the tool; the joints that move it are {moving}"
            )
        chain = [j for j in moving if j in joints]
    if not chain:
        raise ChainError(f"no joint moves tool frame {tool_frame!r} of robot {full.name!r}")
    for j in chain:
        jinfo = info.get(j)
        mimic = jinfo.mimic if jinfo is not None else None
        if mimic is not None:
            raise UnsupportedJointError(
                f"joint {j!r} mimics {mimic!r}; mimic joints are not planned for: "
                "lock it by leaving it out of `joints`"
            )
        jm = full.joints[full.getJointId(j)]
        if jm.nq != jm.nv or jm.nv != 1:
            kind = jinfo.type if jinfo is not None else jm.shortname()
            raise UnsupportedJointError(
                f"joint {j!r} is a {kind} joint (nq={jm.nq}, nv={jm.nv}); mjplan plans "
                "for revolute and prismatic joints only: give it limits as a revolute joint, "
                "or lock it by leaving it out of `joints`"
            )
    for j in q_locked:
        if j not in all_joints:
            raise ChainError(
                f"locked joint {j!r} is not a joint of robot {full.name!r}; its joints are "
                f"{all_joints}"
            )
        if j in chain:
            raise ChainError(f"joint {j!r} is both on the chain and locked; choose one")
    q_ref = np.array(pin.neutral(full), dtype=float)
    for j, value in q_locked.items():
        jm = full.joints[full.getJointId(j)]
        if jm.nq != 1:
            raise ChainError(f"locked joint {j!r} has {jm.nq} coordinates; give it none")
        q_ref[jm.idx_q] = float(value)
    lock_ids = [full.getJointId(j) for j in all_joints if j not in chain]
    model = pin.buildReducedModel(full, lock_ids, q_ref) if lock_ids else full.copy()
    return model, q_ref


def _chain_of(model: pin.Model) -> tuple[ChainJoint, ...]:
    """Describe each joint of a reduced, serial model by kind, parent, placement and axis."""
    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    chain: list[ChainJoint] = []
    for i in range(1, model.njoints):
        name = model.names[i]
        jm = model.joints[i]
        if jm.nq != 1 or jm.nv != 1:
            raise UnsupportedJointError(
                f"joint {name!r} has nq={jm.nq}, nv={jm.nv}; mjplan plans for revolute and "
                "prismatic joints only"
            )
        s = np.array(data.joints[i].S, dtype=float).reshape(6)
        lin, ang = s[:3], s[3:]
        if np.linalg.norm(ang) < 1e-12 and abs(np.linalg.norm(lin) - 1.0) < 1e-9:
            kind: Literal["revolute", "prismatic"] = "prismatic"
            axis = lin
        elif np.linalg.norm(lin) < 1e-12 and abs(np.linalg.norm(ang) - 1.0) < 1e-9:
            kind = "revolute"
            axis = ang
        else:
            raise UnsupportedJointError(
                f"joint {name!r} ({jm.shortname()}) is neither a pure revolute nor a pure "
                "prismatic joint; mjplan plans for revolute and prismatic joints only"
            )
        chain.append(
            ChainJoint(
                name=name,
                kind=kind,
                parent=int(model.parents[i]) - 1,
                placement=model.jointPlacements[i].homogeneous.copy(),
                axis=axis.copy(),
            )
        )
    for k, joint in enumerate(chain):
        if joint.parent != k - 1:
            raise ChainError(
                f"joint {joint.name!r} does not follow joint {chain[k - 1].name if k else 'world'}"
                " in the chain; the planning chain must be serial"
            )
    return tuple(chain)
