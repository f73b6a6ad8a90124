"""Robots carried by robots: an arm on a stage, a rail or a gantry (Fig. 1.2's macro-micro cell).

:func:`mounted` joins two models with Pinocchio's model composition (``pin.appendModel``:
the arm's root fixed to a frame of the carrier at a given placement), not a hand-merged
XML, and returns a normal :class:`~mjplan.robot.Robot`: its chain runs from the carrier's
joints through the arm's to the tool, so every command works on it. The carrier is a URDF
or a built-in :class:`Stage` of prismatic axes along the world's x, y and z.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, overload

import numpy as np
import pinocchio as pin

from mjplan.exceptions import ChainError, ShapeError
from mjplan.robot import (
    ModelSource,
    Robot,
    frame_index,
    load_urdf,
    restore_frame_names,
    unique_frame_names,
)

Axis = Literal["x", "y", "z"]
_JOINT_MODELS = {"x": pin.JointModelPX, "y": pin.JointModelPY, "z": pin.JointModelPZ}


@dataclass(frozen=True)
class Stage:
    """A stage or gantry built in code: prismatic axes along the world's x, y and z.

    The axes are stacked in the order given (the first carries the second); each joint is
    named ``{name}_{axis}`` and the arm is mounted on the frame ``{name}_mount`` at the
    last carriage.

    Attributes:
        axes: The axes, each ``x``, ``y`` or ``z``, at most once.
        lower: Lower end of each stroke [m].
        upper: Upper end of each stroke [m].
        velocity: Largest speed of each axis [m/s].
        mass: Mass of each carriage [kg] (for the model's inertias; kinematics ignore it).
        name: Prefix of the joint and frame names.
    """

    axes: tuple[Axis, ...]
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    velocity: tuple[float, ...]
    mass: float = 10.0
    name: str = "stage"

    def __post_init__(self) -> None:
        n = len(self.axes)
        if n == 0 or len(set(self.axes)) != n or any(a not in _JOINT_MODELS for a in self.axes):
            raise ShapeError(f"stage axes {list(self.axes)} must be distinct, each x, y or z")
        for key in ("lower", "upper", "velocity"):
            values = getattr(self, key)
            if len(values) != n or not all(np.isfinite(v) for v in values):
                raise ShapeError(f"stage {key} {list(values)} must be {n} finite numbers")
        for a, lo, hi, v in zip(self.axes, self.lower, self.upper, self.velocity, strict=True):
            if not lo < hi:
                raise ShapeError(f"stage axis {a}: stroke [{lo}, {hi}] needs lower < upper [m]")
            if not v > 0:
                raise ShapeError(f"stage axis {a}: velocity {v} must be > 0 [m/s]")

    @property
    def mount_frame(self) -> str:
        """Name of the frame the arm is mounted on."""
        return f"{self.name}_mount"

    def model(self) -> pin.Model:
        """The stage as a Pinocchio model."""
        model = pin.Model()
        model.name = self.name
        parent, previous = 0, 0
        for a, lo, hi, v in zip(self.axes, self.lower, self.upper, self.velocity, strict=True):
            joint = model.addJoint(
                parent,
                _JOINT_MODELS[a](),
                pin.SE3.Identity(),
                f"{self.name}_{a}",
                np.array([1e3]),  # effort [N]: not used
                np.array([v]),
                np.array([lo]),
                np.array([hi]),
            )
            frame = model.addJointFrame(joint, previous)
            model.appendBodyToJoint(
                joint, pin.Inertia.FromBox(self.mass, 0.2, 0.2, 0.1), pin.SE3.Identity()
            )
            previous = model.addBodyFrame(f"{self.name}_{a}_link", joint, pin.SE3.Identity(), frame)
            parent = joint
        model.addFrame(
            pin.Frame(
                self.mount_frame, parent, previous, pin.SE3.Identity(), pin.FrameType.OP_FRAME
            )
        )
        return model

    def description(self) -> str:
        """The parameters that define the stage (for the robot's digest)."""
        return repr((self.name, self.axes, self.lower, self.upper, self.velocity, self.mass))

    def geometry(self, model: pin.Model, kind: pin.GeometryType) -> pin.GeometryModel:
        """A box per carriage, for the replay (the collision model is the same boxes)."""
        import coal  # the collision library Pinocchio 4 ships (its shapes)

        geom = pin.GeometryModel()
        for a in self.axes:
            joint = model.getJointId(f"{self.name}_{a}")
            frame = model.getFrameId(f"{self.name}_{a}_link")
            box = coal.Box(0.2, 0.2, 0.06)
            obj = pin.GeometryObject(f"{self.name}_{a}_box", joint, frame, pin.SE3.Identity(), box)
            obj.meshColor = np.array([0.45, 0.45, 0.5, 1.0])
            geom.addGeometryObject(obj)
        return geom


def _placement(xyz: tuple[float, float, float], rpy: tuple[float, float, float]) -> pin.SE3:
    return pin.SE3(pin.rpy.rpyToMatrix(*rpy), np.asarray(xyz, dtype=float))


def mounted(
    arm: Path,
    carrier: Path | Stage,
    *,
    tool_frame: str,
    frame: str | None = None,
    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0),
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0),
    joints: list[str] | None = None,
    q_locked: dict[str, float] | None = None,
    arm_package_dirs: tuple[Path, ...] = (),
    carrier_package_dirs: tuple[Path, ...] = (),
    name: str | None = None,
) -> Robot:
    """An arm (a URDF) mounted on a carrier (a URDF or a built-in stage).

    Args:
        arm: The arm's URDF.
        carrier: The carrier's URDF, or a :class:`Stage`.
        tool_frame: The tool frame (a frame of the arm).
        frame: The carrier's frame the arm's root is fixed to (default: a stage's
            mount frame; required for a URDF carrier).
        xyz: Position of the arm's root in that frame [m].
        rpy: Its orientation, roll, pitch, yaw [rad].
        joints: The joints to plan for (default: all that move the tool, the carrier's
            and the arm's).
        q_locked: Values of joints off the chain [rad or m].
        arm_package_dirs: Where the arm's ``package://`` URIs resolve.
        carrier_package_dirs: Where the carrier's resolve.
        name: The robot's name (default: ``{arm} on {carrier}``).

    Raises:
        ChainError: Joint names that both models use, or no mount frame named.
        RobotModelError: See :meth:`~mjplan.robot.Robot.from_urdf`.
    """
    arm_model, arm_info = load_urdf(Path(arm))
    arm_src = ModelSource(Path(arm), arm_info, tuple(arm_package_dirs))
    if isinstance(carrier, Stage):
        base = carrier.model()
        base_src = ModelSource(None, {}, (), carrier.description(), carrier.geometry)
        frame = frame or carrier.mount_frame
    else:
        base, base_info = load_urdf(Path(carrier))
        base_src = ModelSource(Path(carrier), base_info, tuple(carrier_package_dirs))
        if frame is None:
            raise ChainError(
                f"name the frame of {str(carrier)!r} the arm is mounted on (robot.mount.frame)"
            )
    shared = sorted(set(base.names[1:]) & set(arm_model.names[1:]))
    if shared:
        raise ChainError(
            f"the carrier and the arm both have joints named {shared}; joint names must be "
            "unique in the mounted robot: rename them in one of the URDFs"
        )
    _rename_shared_frames(arm_model, {f.name for f in base.frames}, prefix=f"{arm_model.name}/")
    mount_id = frame_index(base, frame, owner=f"carrier {base.name!r}", what="mount frame")
    aMb = _placement(xyz, rpy)
    full = _append(base, arm_model, mount_id, aMb)
    full.name = name or f"{arm_model.name} on {base.name}"

    geometry = _MountedGeometry(base, base_src, arm_model, arm_src, mount_id, aMb)
    return Robot.from_model(
        full,
        tool_frame,
        (arm_src, base_src),
        joints=joints,
        q_locked=q_locked,
        name=full.name,
        geometry=geometry,
    )


@dataclass(frozen=True)
class _MountedGeometry:
    """The geometry of a mounted robot: both parts' geometry composed like their models.

    An object rather than a closure, so a mounted robot pickles (for process pools and
    Dask workers).
    """

    base: pin.Model
    base_src: ModelSource
    arm: pin.Model
    arm_src: ModelSource
    mount_id: int
    aMb: pin.SE3

    def __call__(self, kind: pin.GeometryType) -> pin.GeometryModel:
        g_base = self.base_src.geometry_model(self.base, kind)
        g_arm = self.arm_src.geometry_model(self.arm, kind)
        return _append(self.base, self.arm, self.mount_id, self.aMb, (g_base, g_arm))[1]


@overload
def _append(base: pin.Model, arm: pin.Model, mount_id: int, aMb: pin.SE3) -> pin.Model: ...


@overload
def _append(
    base: pin.Model,
    arm: pin.Model,
    mount_id: int,
    aMb: pin.SE3,
    geometry: tuple[pin.GeometryModel, pin.GeometryModel],
) -> tuple[pin.Model, pin.GeometryModel]: ...


def _append(
    base: pin.Model,
    arm: pin.Model,
    mount_id: int,
    aMb: pin.SE3,
    geometry: tuple[pin.GeometryModel, pin.GeometryModel] | None = None,
) -> Any:
    """``pin.appendModel`` (and the parts' geometry, if given) on uniquely named copies.

    The copies' frame names are unique (:func:`unique_frame_names`); the composed model
    gets the names back.

    appendModel finds frames by name alone: an arm with a link and a joint of one name
    (anymal's ``LF_HAA``) made it raise "Several frames match the filter". The geometry's
    objects hold their frames by index, which the renaming keeps.
    """
    base_u, arm_u = base.copy(), arm.copy()
    renamed = {**unique_frame_names(base_u), **unique_frame_names(arm_u)}
    if geometry is None:
        full = pin.appendModel(base_u, arm_u, mount_id, aMb)
        restore_frame_names(full, renamed)
        return full
    full, geom = pin.appendModel(base_u, arm_u, *geometry, mount_id, aMb)
    restore_frame_names(full, renamed)
    return full, geom


def _rename_shared_frames(model: pin.Model, taken: set[str], prefix: str) -> None:
    """Give the arm's frames whose names the carrier already uses a prefix (in place).

    Both URDFs commonly name their root ``world`` or ``base_link``; Pinocchio refuses to
    compose models with a frame name in common.
    """
    for i in range(len(model.frames)):
        f = model.frames[i]
        if f.name in taken:
            f.name = prefix + f.name
            model.frames[i] = f
