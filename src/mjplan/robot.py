"""Robot models: a Pinocchio model from any URDF, a tool frame, and the chain that moves it.

A :class:`Robot` is the kinematic chain mjplan plans for: the revolute, continuous and
prismatic joints that move one tool frame, in Pinocchio's model order. Joints off that
chain (a gripper's fingers, the other arm of a humanoid, a wheel) are locked at a given or
neutral value by Pinocchio's model reduction, so ``q`` always means the chain's joints and
nothing else: one number per joint [rad or m].

A continuous joint (URDF ``continuous``, Pinocchio's unbounded revolute joint, which
Pinocchio describes by (cos, sin) with two coordinates) is planned as a revolute joint
with no position limit: after the reduction it is replaced by the revolute joint of the
same axis, placement and inertia, with position limits -inf and +inf, so ``robot.model``
has ``nq == nv == n`` and ``q`` holds its angle. :attr:`Robot.continuous` says which chain
joints these are. The model as loaded stays in :attr:`Robot.full_model` (for the replay);
:meth:`Robot.full_configuration` maps ``q`` into it.

Frame names: Pinocchio 4 gives a URDF joint and a link of the same name two frames of that
name. mjplan resolves a name to the link's body frame first, then a fixed joint's frame,
then a joint's, an operational or a sensor frame (:func:`frame_index`). In
``robot.model`` every frame name is unique: the tool frame keeps the name it was asked
for, then the frame :func:`frame_index` prefers, and any other frame sharing a name is
renamed ``name[kind]`` (so100's locked jaw joint ``gripper`` becomes the frame
``gripper[fixed_joint]`` beside the tool frame, the link ``gripper``).
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import os
from collections.abc import Callable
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
from mjplan.urdf_checks import UrdfJointInfo, check_chain, check_urdf, yourdfpy_errors

FloatArray = NDArray[np.float64]

#: Curated example-robot-data robots: name -> (URDF path under ``robots/``, tool frame).
EXAMPLE_ROBOTS: dict[str, tuple[str, str]] = {
    "panda": ("panda_description/urdf/panda.urdf", "panda_hand_tcp"),
    "xarm7": ("xarm_description/urdf/xarm7.urdf", "link_eef"),
    "ur3": ("ur_description/urdf/ur3_robot.urdf", "tool0"),
    "ur5": ("ur_description/urdf/ur5_robot.urdf", "tool0"),
    "ur10": ("ur_description/urdf/ur10_robot.urdf", "tool0"),
    "z1": ("z1_description/urdf/z1.urdf", "gripperStator"),
    "kinova": ("kinova_description/robots/kinova.urdf", "j2s6s200_end_effector"),
    "so100": ("so_arm_description/urdf/so100.urdf", "gripper"),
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
        continuous: A revolute joint without position limits (URDF ``continuous``): its
            limits are -inf and +inf and any angle is valid.
    """

    name: str
    kind: Literal["revolute", "prismatic"]
    parent: int
    placement: FloatArray
    axis: FloatArray
    continuous: bool = False


@dataclass(frozen=True)
class ModelSource:
    """One part a robot's model was built from: a URDF file, or a built-in part.

    Attributes:
        path: The URDF file, or None for a part built in code (a :class:`~mjplan.mounting.Stage`).
        info: What the URDF says about each of its joints (empty for a built-in part).
        package_dirs: Folders where the URDF's ``package://`` URIs resolve (meshes).
        description: For a built-in part, the parameters that define it (they enter the
            robot's digest as a file's bytes do).
        geometry: For a built-in part, a builder of its geometry model
            (``geometry(model, kind)``), or None for none.
    """

    path: Path | None
    info: dict[str, UrdfJointInfo]
    package_dirs: tuple[Path, ...] = ()
    description: str = ""
    geometry: Callable[[pin.Model, pin.GeometryType], pin.GeometryModel] | None = None

    def geometry_model(self, model: pin.Model, kind: pin.GeometryType) -> pin.GeometryModel:
        """This part's geometry of ``kind`` (visual or collision) on ``model``.

        ``package://NAME/...`` resolves in the given package dirs first, then in the
        folders of ``ROS_PACKAGE_PATH``, then in the URDF's own ancestor folders (ROS keeps
        a package's URDF below its folder NAME: an example-robot-data URDF named by its
        path found no meshes). The ancestors are a guess and come last: Pinocchio would
        otherwise search them before ``ROS_PACKAGE_PATH``, which a user sets on purpose.
        """
        if self.path is not None:
            ros = [d for d in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep) if d]
            dirs = [str(d) for d in (*self.package_dirs, *ros, *self.path.resolve().parents)]
            return pin.buildGeomFromUrdf(model, str(self.path), kind, package_dirs=dirs)
        if self.geometry is not None:
            return self.geometry(model, kind)
        return pin.GeometryModel()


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


def example_urdf(name: str) -> tuple[Path, str | None, Path]:
    """The URDF of an example-robot-data robot, its default tool frame and its package dir.

    Raises:
        UnknownRobotError: ``name`` is not an example-robot-data robot.
    """
    names = example_robot_names()
    if name not in names:
        raise UnknownRobotError(
            f"{name!r} is not an example-robot-data robot; available: {sorted(names)}"
        )
    rel, default_tool = names[name]
    share = example_robot_data_dir()
    return share / "example-robot-data" / "robots" / rel, default_tool, share


class Robot:
    """A kinematic chain from a URDF, with a tool frame.

    Build one with :meth:`from_urdf` or :meth:`from_example`. The configuration ``q`` has
    one entry per chain joint, in model order (:attr:`joint_names`): an angle [rad] for a
    revolute or continuous joint, a displacement [m] for a prismatic one.

    Attributes:
        name: The robot's name (URDF ``<robot name>``, or the example-robot-data name).
        model: The reduced Pinocchio model: only the chain's joints remain, each with one
            coordinate (continuous joints become revolute joints with limits -inf, +inf).
        data: Pinocchio data for :attr:`model`, reused by the methods here.
        tool_frame: Name of the tool frame.
        tool_frame_id: Its index in ``model.frames``.
        urdf_path: The URDF the model was read from.
        package_dirs: Folders where ``package://`` URIs resolve (meshes).
        full_model: The model as loaded, every joint free (continuous joints as
            (cos, sin)); the replay draws it.
        q_locked: The full model's configuration that holds the locked joints, or None.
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
        tool_frame_id: int | None = None,
        sources: tuple[ModelSource, ...] | None = None,
        geometry: Callable[[pin.GeometryType], pin.GeometryModel] | None = None,
    ) -> None:
        """Wrap a serial Pinocchio model whose joints are the chain.

        Args:
            model: The chain's model; continuous joints in it are replaced by unbounded
                revolute joints (frames keep their indices).
            tool_frame: Name of the tool frame.
            name: The robot's name.
            urdf_path: The URDF the model was read from.
            package_dirs: Folders where ``package://`` URIs resolve.
            full_model: The model as loaded (default: ``model``).
            q_locked: The full model's configuration holding the locked joints.
            tool_frame_id: Index of the tool frame in ``model.frames``, when its name
                alone does not say which frame it is; default: :func:`frame_index`.
            sources: The parts the model was built from (default: the URDF alone).
            geometry: Builder of the full model's geometry of a kind (default: the URDF's).

        Raises:
            FrameNotFoundError: No frame of that name (or ``tool_frame_id`` names another).
            UnsupportedJointError, ChainError: The model is not a serial chain of
                revolute, continuous and prismatic joints.
        """
        model = _revolute_for_continuous(model)
        if tool_frame_id is None:
            tool_frame_id = frame_index(
                model, tool_frame, owner=f"robot {name!r}", what="tool frame"
            )
        elif not 0 <= tool_frame_id < len(model.frames) or (
            model.frames[tool_frame_id].name != tool_frame
        ):
            raise FrameNotFoundError(
                f"tool_frame_id {tool_frame_id} is not a frame named {tool_frame!r} of robot "
                f"{name!r}; give the index of that frame, or none"
            )
        self.model = model
        self.data = model.createData()
        self.name = name
        self.tool_frame = tool_frame
        self.tool_frame_id = int(tool_frame_id)
        self.urdf_path = urdf_path
        self.package_dirs = package_dirs
        self.full_model = full_model if full_model is not None else model
        self.q_locked = q_locked
        self.sources = (
            sources if sources is not None else (ModelSource(urdf_path, {}, package_dirs),)
        )
        self._geometry = geometry
        self.chain = _chain_of(model)
        self._tool_placement = model.frames[self.tool_frame_id].placement.homogeneous.copy()
        self._tool_parent = int(model.frames[self.tool_frame_id].parentJoint) - 1
        self._jet_constants: object | None = None  # filled by kinematics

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

        The whole file must be a valid URDF tree (:func:`~mjplan.urdf_checks.check_urdf`);
        only the chain's joints need position limits, and only the joints that move the
        tool need a non-zero axis (:func:`~mjplan.urdf_checks.check_chain`). Every other
        joint may be continuous, unlimited or lack limits: it is locked.

        Args:
            path: The URDF file.
            tool_frame: Name of the frame the task is about: a link, a fixed joint, or
                another frame (:func:`frame_index` says which one a shared name means).
            joints: The joints to plan for, in any order; each must move the tool frame.
                Default: every joint that moves the tool frame.
            q_locked: Values for joints off the chain [rad or m] (an angle for a
                continuous joint); the rest stay neutral (0).
            package_dirs: Folders where ``package://`` URIs resolve.
            name: Name to report; default: the URDF's robot name.

        Returns:
            The robot.

        Raises:
            RobotModelError: Any of its subclasses, with a message naming the problem.
        """
        path = Path(path)
        dirs = tuple(Path(p) for p in (package_dirs or []))
        full, info = load_urdf(path)
        source = ModelSource(path, info, dirs)
        return cls.from_model(
            full, tool_frame, (source,), joints=joints, q_locked=q_locked, name=name
        )

    @classmethod
    def from_model(
        cls,
        full: pin.Model,
        tool_frame: str,
        sources: tuple[ModelSource, ...],
        *,
        joints: list[str] | None = None,
        q_locked: dict[str, float] | None = None,
        name: str | None = None,
        geometry: Callable[[pin.GeometryType], pin.GeometryModel] | None = None,
    ) -> Robot:
        """Make the robot of a full Pinocchio model built from ``sources``.

        Each URDF source's checks run on the chain joints it holds (see :meth:`from_urdf`).

        Args:
            full: The model, every joint free.
            tool_frame: See :meth:`from_urdf`.
            sources: The parts the model was built from; the first URDF is the robot's
                :attr:`urdf_path`.
            joints: See :meth:`from_urdf`.
            q_locked: See :meth:`from_urdf`.
            name: Name to report; default: the model's name.
            geometry: Builder of the full model's geometry (default: the first URDF's).

        Raises:
            RobotModelError: Any of its subclasses, with a message naming the problem.
        """
        owner = repr(str(sources[0].path)) if sources and sources[0].path else repr(full.name)
        tool_id = frame_index(full, tool_frame, owner=owner, what="tool frame")
        chain, moving = _chain_joints(full, tool_id, joints)
        info: dict[str, UrdfJointInfo] = {}
        for src in sources:
            info.update(src.info)
            if src.path is None:
                continue
            mine = [j for j in chain if j in src.info]
            check_chain(src.path, src.info, mine, [j for j in moving if j in src.info])
            problems = yourdfpy_errors(src.path, joints=mine)
            if problems:
                raise UrdfStructureError(
                    f"URDF file {str(src.path)!r} is invalid: {'; '.join(problems)}"
                )
        _check_joint_kinds(full, chain, info)
        q_ref = _locked_configuration(full, chain, q_locked or {})
        model, reduced_tool_id = _reduce(full, tool_id, chain, q_ref, tool_frame)
        first = next((src for src in sources if src.path is not None), None)
        return cls(
            model,
            tool_frame,
            name=name or full.name,
            urdf_path=first.path if first is not None and first.path else Path(full.name),
            package_dirs=first.package_dirs if first is not None else (),
            full_model=full,
            q_locked=q_ref,
            tool_frame_id=reduced_tool_id,
            sources=sources,
            geometry=geometry,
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
        path, default_tool, share = example_urdf(name)
        tool = tool_frame or default_tool
        if tool is None:
            raise FrameNotFoundError(
                f"example-robot-data robot {name!r} has no default tool frame; name one"
            )
        return cls.from_urdf(
            path,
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
        """Lower position limits [rad or m], in model order; -inf for a continuous joint."""
        return np.array(self.model.lowerPositionLimit, dtype=float)

    @property
    def upper(self) -> FloatArray:
        """Upper position limits [rad or m], in model order; +inf for a continuous joint."""
        return np.array(self.model.upperPositionLimit, dtype=float)

    @property
    def continuous(self) -> tuple[bool, ...]:
        """Which chain joints are continuous: revolute joints with no position limit.

        Their :attr:`lower` and :attr:`upper` are -inf and +inf, so a limit check written
        as ``lower <= q <= upper`` holds for every angle; any turn of such a joint is as
        valid as any other.
        """
        return tuple(j.continuous for j in self.chain)

    @property
    def velocity_limit(self) -> FloatArray:
        """URDF velocity limits [rad/s or m/s], in model order; inf where there is none.

        A joint whose URDF gives no ``<limit>`` (a continuous joint may omit it) or
        ``velocity="0"`` (what URDFs write for "unknown") has no velocity limit: inf, so
        ``abs(q') <= velocity_limit`` holds for every speed.
        """
        v = np.array(self.model.velocityLimit, dtype=float)
        v[~(v > 0)] = np.inf
        return v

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

    def full_configuration(self, q: ArrayLike) -> FloatArray:
        """Return the configuration of :attr:`full_model` for chain joints ``q``.

        Locked joints keep their values (:attr:`q_locked`, else neutral); a continuous
        chain joint at angle ``a`` takes its two coordinates ``(cos a, sin a)``.

        Args:
            q: Chain joint values, shape (n,) [rad or m].

        Returns:
            The full model's configuration, shape (full_model.nq,).
        """
        qq = self.check_q(q)
        full = self.full_model
        out = np.array(self.q_locked if self.q_locked is not None else pin.neutral(full))
        for name, value in zip(self.joint_names, qq, strict=True):
            jm = full.joints[full.getJointId(name)]
            if jm.nq == 2:  # Pinocchio's unbounded revolute joint: (cos, sin)
                out[jm.idx_q : jm.idx_q + 2] = (np.cos(value), np.sin(value))
            else:
                out[jm.idx_q] = value
        return out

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
        J = pin.computeFrameJacobian(self.model, self.data, qq, self.tool_frame_id, reference)
        # eigenpy returns a 6 x 1 matrix as a vector of 6: keep the column for n = 1
        return np.array(J, dtype=float).reshape(6, self.nq)

    def geometry(self, kind: pin.GeometryType = pin.GeometryType.VISUAL) -> pin.GeometryModel:
        """The geometry (visual or collision) of :attr:`full_model`, for drawing the robot.

        Raises:
            Exception: Whatever Pinocchio raises for a missing or unreadable mesh.
        """
        if self._geometry is not None:
            return self._geometry(kind)
        return self.sources[0].geometry_model(self.full_model, kind)

    def digest(self) -> str:
        """SHA-256 of what the kinematics were built from.

        Each URDF's bytes and each built-in part's parameters, in order: a changed file
        makes another digest.
        """
        if len(self.sources) == 1 and self.sources[0].path and not self.sources[0].description:
            # one URDF: the SHA-256 of its bytes, which any tool can check
            return hashlib.sha256(Path(self.sources[0].path).read_bytes()).hexdigest()
        h = hashlib.sha256()
        for src in self.sources:
            if src.path is not None:
                h.update(hashlib.sha256(Path(src.path).read_bytes()).digest())
            h.update(src.description.encode())
        return h.hexdigest()

    def __repr__(self) -> str:
        return f"Robot({self.name!r}, tool_frame={self.tool_frame!r}, joints={self.joint_names})"


# ---------------------------------------------------------------------- frames by name
#: The order in which frame kinds answer to a name: a link, then a fixed joint, then the
#: rest. Pinocchio 4 gives a joint and a link of the same name one frame each.
FRAME_PREFERENCE: tuple[pin.FrameType, ...] = (
    pin.FrameType.BODY,
    pin.FrameType.FIXED_JOINT,
    pin.FrameType.JOINT,
    pin.FrameType.OP_FRAME,
    pin.FrameType.SENSOR,
)


def load_urdf(path: Path) -> tuple[pin.Model, dict[str, UrdfJointInfo]]:
    """Check a URDF file and build its Pinocchio model (every joint free).

    Raises:
        RobotModelError: The file is missing, malformed, or Pinocchio cannot build it.
    """
    info = check_urdf(path)
    try:
        # Package dirs matter for geometry only (meshes); kinematics ignores them.
        full = pin.buildModelFromUrdf(str(path))
    except Exception as e:  # Pinocchio raises a bare RuntimeError or ValueError
        raise UrdfStructureError(f"Pinocchio cannot build a model from {str(path)!r}: {e}") from e
    return full, info


def _rank(frame_type: pin.FrameType) -> int:
    return FRAME_PREFERENCE.index(frame_type) if frame_type in FRAME_PREFERENCE else 99


def frame_index(
    model: pin.Model, name: str, *, owner: str = "the model", what: str = "frame"
) -> int:
    """Return the index of the frame called ``name``, by kind when several share it.

    A link's body frame comes first, then a fixed joint's frame, then a joint's, an
    operational and a sensor frame (:data:`FRAME_PREFERENCE`); among frames of one kind
    the first. Unlike ``model.getFrameId(name)``, a shared name is never an error.

    Args:
        model: The Pinocchio model.
        name: The frame name.
        owner: What the model is, for the message (a robot's name or a file).
        what: What the frame is for, for the message (``"tool frame"``).

    Returns:
        The index in ``model.frames``.

    Raises:
        FrameNotFoundError: No frame has that name; the message lists those that exist.
    """
    matches = [i for i, f in enumerate(model.frames) if f.name == name]
    if not matches:
        frames = list(dict.fromkeys(f.name for f in model.frames if f.name != "universe"))
        raise FrameNotFoundError(
            f"{what} {name!r} is not a frame of {owner}; its frames are {frames}"
        )
    return min(matches, key=lambda i: _rank(model.frames[i].type))


def _kind(frame_type: pin.FrameType) -> str:
    return str(frame_type).rsplit(".", 1)[-1].lower()


def _make_names_unique(model: pin.Model, first: Callable[[int], tuple[int, ...]]) -> dict[str, str]:
    """Give every frame of ``model`` a distinct name, in place.

    Of the frames sharing a name, the one ``first`` ranks lowest keeps it; the others
    become ``name[kind]`` (numbered if that is taken too).

    Returns:
        New name -> old name, for each frame renamed.
    """
    groups: dict[str, list[int]] = {}
    for i, f in enumerate(model.frames):
        groups.setdefault(f.name, []).append(i)
    taken = set(groups)
    renamed: dict[str, str] = {}
    for name, indices in groups.items():
        keep = min(indices, key=first)
        for i in indices:
            if i == keep:
                continue
            frame = model.frames[i]
            base = f"{name}[{_kind(frame.type)}]"
            new, k = base, 2
            while new in taken:
                new, k = f"{base}{k}", k + 1
            taken.add(new)
            renamed[new] = name
            frame.name = new
            model.frames[i] = frame
    return renamed


def unique_frame_names(model: pin.Model) -> dict[str, str]:
    """Give every frame of ``model`` a distinct name, in place, a joint's frame keeping it.

    Pinocchio's model operations (``buildReducedModel``, ``appendModel``) find frames by
    name alone, and raise where a link and a joint share one (anymal's ``LF_HAA``); they
    run on a copy so renamed, and :func:`restore_frame_names` gives the result the names
    back.

    Returns:
        New name -> old name, for each frame renamed (``name[kind]``).
    """
    return _make_names_unique(
        model, lambda i: (model.frames[i].type != pin.FrameType.JOINT, _rank(model.frames[i].type))
    )


def restore_frame_names(model: pin.Model, renamed: dict[str, str]) -> None:
    """Undo :func:`unique_frame_names` on a model built from the renamed one, in place."""
    for i, frame in enumerate(model.frames):
        if frame.name in renamed:
            frame.name = renamed[frame.name]
            model.frames[i] = frame


# ---------------------------------------------------------------------- the chain
def _chain_joints(
    full: pin.Model, tool_id: int, joints: list[str] | None
) -> tuple[list[str], list[str]]:
    """Return the joints to plan for and every joint that moves the tool, root first."""
    frame = full.frames[tool_id]
    tool = frame.name
    moving = [full.names[i] for i in full.supports[frame.parentJoint].tolist()[1:]]
    all_joints = [full.names[i] for i in range(1, full.njoints)]
    if joints is None:
        chain = moving
    elif not joints:
        raise ChainError(
            f"joints is empty; name at least one joint, or none for all that move tool frame "
            f"{tool!r}: {moving}"
        )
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
                f"joint(s) {off} do not move tool frame {tool!r}, so the sub-chain "
                f"does not reach the tool; the joints that move it are {moving}"
            )
        chain = [j for j in moving if j in joints]
    if not chain:
        raise ChainError(
            f"no joint moves tool frame {tool!r} of robot {full.name!r}: it is fixed to the "
            "root link; choose a frame beyond a revolute, continuous or prismatic joint"
        )
    return chain, moving


def _check_joint_kinds(full: pin.Model, chain: list[str], info: dict[str, UrdfJointInfo]) -> None:
    """Refuse chain joints mjplan cannot plan for: mimic, planar and floating joints."""
    for j in chain:
        jinfo = info.get(j)
        mimic = jinfo.mimic if jinfo is not None else None
        if mimic is not None:
            raise UnsupportedJointError(
                f"joint {j!r} mimics {mimic!r}; mimic joints are not planned for: "
                "lock it by leaving it out of `joints`"
            )
        jm = full.joints[full.getJointId(j)]
        if jm.nv != 1 or jm.nq not in (1, 2):  # (cos, sin) of a continuous joint: nq = 2
            kind = jinfo.type if jinfo is not None else jm.shortname()
            raise UnsupportedJointError(
                f"joint {j!r} is a {kind} joint ({jm.nv} degrees of freedom); mjplan plans "
                "for revolute, continuous and prismatic joints only: lock it by leaving it "
                "out of `joints`"
            )


def _locked_configuration(
    full: pin.Model, chain: list[str], q_locked: dict[str, float]
) -> FloatArray:
    """The full model's configuration: neutral, with the locked joints' given values."""
    all_joints = [full.names[i] for i in range(1, full.njoints)]
    q_ref = np.array(pin.neutral(full), dtype=float)
    for j, value in q_locked.items():
        if j not in all_joints:
            raise ChainError(
                f"locked joint {j!r} is not a joint of robot {full.name!r}; its joints are "
                f"{all_joints}"
            )
        if j in chain:
            raise ChainError(f"joint {j!r} is both on the chain and locked; choose one")
        jm = full.joints[full.getJointId(j)]
        a = float(value)
        if not np.isfinite(a):
            raise ChainError(f"locked joint {j!r} = {value!r}; give it a finite value")
        if jm.nq == 1:
            lo = float(full.lowerPositionLimit[jm.idx_q])
            hi = float(full.upperPositionLimit[jm.idx_q])
            if not lo <= a <= hi:  # a pose the robot cannot hold: every reach would fail
                raise ChainError(
                    f"locked joint {j!r} = {a:g} is outside its URDF range [{lo:g}, {hi:g}] "
                    "[rad or m]; give a value inside it"
                )
            q_ref[jm.idx_q] = a
        elif jm.nq == 2 and jm.nv == 1:  # continuous: (cos, sin) of the given angle
            q_ref[jm.idx_q : jm.idx_q + 2] = (np.cos(a), np.sin(a))
        else:
            raise ChainError(
                f"locked joint {j!r} has {jm.nq} coordinates; q_locked takes one value per "
                "revolute, continuous or prismatic joint: leave it out to lock it at neutral"
            )
    return q_ref


def _reduce(
    full: pin.Model, tool_id: int, chain: list[str], q_ref: FloatArray, tool_frame: str
) -> tuple[pin.Model, int]:
    """Lock every joint off the chain; return the model and the tool frame's index in it.

    Pinocchio's ``buildReducedModel`` finds frames by name alone, so a joint and a link
    of the same name make it raise: it runs on a copy whose frame names are unique, in
    which a joint's frame keeps its name (the reduction finds a locked joint's frame by
    the joint's name). In the result the names come back, and of the frames sharing one
    the tool frame keeps it, then the frame :func:`frame_index` prefers; the others are
    ``name[kind]``.
    """
    work = full.copy()
    joint_first = unique_frame_names(work)
    tool_name = work.frames[tool_id].name
    lock_ids = [i for i in range(1, full.njoints) if full.names[i] not in chain]
    try:
        model = pin.buildReducedModel(work, lock_ids, q_ref) if lock_ids else work
    except (RuntimeError, ValueError) as e:  # unique names leave no known cause: wrap it
        raise RobotModelError(
            f"Pinocchio cannot lock joints {[full.names[i] for i in lock_ids]} of robot "
            f"{full.name!r}: {e}"
        ) from e
    model = _revolute_for_continuous(model)
    tid = next(i for i, f in enumerate(model.frames) if f.name == tool_name)
    restore_frame_names(model, joint_first)
    _make_names_unique(model, lambda i: (i != tid, _rank(model.frames[i].type)))
    return model, tid


def _revolute_joint(axis: FloatArray) -> pin.JointModel:
    """The bounded revolute joint about a unit axis (an aligned one where it is)."""
    for k, cls in enumerate((pin.JointModelRX, pin.JointModelRY, pin.JointModelRZ)):
        if abs(axis[k] - 1.0) < 1e-15:
            return pin.JointModel(cls())
    return pin.JointModel(pin.JointModelRevoluteUnaligned(axis))


def _revolute_for_continuous(model: pin.Model) -> pin.Model:
    """Replace each continuous joint by a revolute joint with limits -inf and +inf.

    Pinocchio's unbounded revolute joints (``JointModelRUBX/Y/Z``,
    ``JointModelRevoluteUnboundedUnaligned``) have two coordinates (cos, sin) and one
    velocity; mjplan's ``q`` is one angle per joint everywhere. The revolute joint of the
    same axis, placement, inertia and frames has the same kinematics at the angle
    ``atan2(sin, cos)``. Infinite limits say "no limit" to comparisons; note that
    ``pin.randomConfiguration`` refuses them.

    Returns:
        ``model`` itself when it has no continuous joint, else a rebuilt model with the
        same joints, frames (same indices), inertias and joint properties.
    """
    # two coordinates (cos, sin) and one velocity: Pinocchio's unbounded revolute joints
    unbounded = [
        i for i in range(1, model.njoints) if (model.joints[i].nq, model.joints[i].nv) == (2, 1)
    ]
    if not unbounded:
        return model
    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    out = pin.Model()
    out.name = model.name
    out.gravity = model.gravity
    out.inertias[0] = model.inertias[0]  # the root link's bodies, fixed to the world
    lower: list[float] = []
    upper: list[float] = []
    margin: list[float] = []
    for i in range(1, model.njoints):
        jm = model.joints[i]
        q = slice(jm.idx_q, jm.idx_q + jm.nq)
        if i in unbounded:
            axis = np.array(data.joints[i].S, dtype=float).reshape(6)[3:]
            joint = _revolute_joint(axis / np.linalg.norm(axis))
            lower.append(-np.inf)
            upper.append(np.inf)
            margin.append(0.0)
        else:
            joint = jm
            lower.extend(model.lowerPositionLimit[q])
            upper.extend(model.upperPositionLimit[q])
            margin.extend(model.positionLimitMargin[q])
        jid = out.addJoint(int(model.parents[i]), joint, model.jointPlacements[i], model.names[i])
        out.inertias[jid] = model.inertias[i]
    for frame in list(model.frames)[1:]:  # frame 0 is the universe, already there
        out.addFrame(pin.Frame(frame), False)  # False: the inertias are already in place
    out.lowerPositionLimit = np.array(lower)
    out.upperPositionLimit = np.array(upper)
    out.positionLimitMargin = np.array(margin)
    # velocity-indexed properties: continuous joints have one velocity, like a revolute
    for attr in _VELOCITY_PROPERTIES:
        setattr(out, attr, np.array(getattr(model, attr), dtype=float))
    return out


#: Model properties indexed by velocity that the rebuild copies unchanged.
_VELOCITY_PROPERTIES = (
    "lowerEffortLimit",
    "upperEffortLimit",
    "lowerVelocityLimit",
    "upperVelocityLimit",
    "lowerDryFrictionLimit",
    "upperDryFrictionLimit",
    "damping",
    "armature",
    "rotorInertia",
    "rotorGearRatio",
)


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
                f"joint {name!r} has nq={jm.nq}, nv={jm.nv}; mjplan plans for revolute, "
                "continuous and prismatic joints only"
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
                "prismatic joint; mjplan plans for revolute, continuous and prismatic joints only"
            )
        lo, hi = model.lowerPositionLimit[jm.idx_q], model.upperPositionLimit[jm.idx_q]
        chain.append(
            ChainJoint(
                name=name,
                kind=kind,
                parent=int(model.parents[i]) - 1,
                placement=model.jointPlacements[i].homogeneous.copy(),
                axis=axis.copy(),
                continuous=bool(kind == "revolute" and lo == -np.inf and hi == np.inf),
            )
        )
    for k, joint in enumerate(chain):
        if joint.parent != k - 1:
            raise ChainError(
                f"joint {joint.name!r} does not follow joint {chain[k - 1].name if k else 'world'}"
                " in the chain; the planning chain must be serial"
            )
    return tuple(chain)
