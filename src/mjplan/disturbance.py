"""Disturbed kinematics and a simulated tool sensor (chapter 6.3).

A plan is computed on the nominal model; the real robot's joint offsets and link lengths
differ from it. :func:`sample_errors` draws such differences (zero-mean normal, one
standard deviation per parameter, seeded: Table 6.1), :func:`disturbed_robot` builds the
robot that has them, and :class:`Sensor` reads that robot's tool, with optional Gaussian
noise and a delay of whole periods (the thesis assumed a perfect sensor).

The parameters of joint i of the chain are its *offset* (an angle [rad] for a revolute
joint, a displacement [m] for a prismatic one, added to the joint value) and the *length*
of the link after it: the distance from joint i to joint i+1, or to the tool frame for the
last joint [m]. A length error moves the next joint (or the tool) along the line from
joint i, so the link keeps its direction; a link of zero length has no direction and its
length error must be 0.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from mjplan.exceptions import MjplanError, ShapeError
from mjplan.robot import Robot
from mjplan.tasks import TaskSpace, inverse_stereographic, stereographic

FloatArray = NDArray[np.float64]

TABLE_6_1_OFFSET_STD = (0.001, 0.001, 0.003, 0.003, 0.003)
"""Table 6.1, RRRRR joint angle offsets q1..q5 [rad]."""
TABLE_6_1_LENGTH_STD = (0.02, 0.02, 0.002, 0.002, 0.0)
"""Table 6.1, RRRRR link lengths 1..4 [m]; the tool sits on joint 5's axis (length 0)."""


class DisturbanceError(MjplanError):
    """Disturbance or sensor settings that cannot be used."""


@dataclass(frozen=True)
class KinematicErrors:
    """Errors of a robot's kinematic parameters, per chain joint.

    Attributes:
        offsets: Joint offsets [rad or m], shape (n,).
        lengths: Errors of the link lengths after each joint [m], shape (n,).
    """

    offsets: FloatArray
    lengths: FloatArray

    @classmethod
    def zero(cls, n: int) -> KinematicErrors:
        """Return no error at all for ``n`` joints."""
        return cls(offsets=np.zeros(n), lengths=np.zeros(n))


def link_lengths(robot: Robot) -> FloatArray:
    """Return the length of the link after each chain joint [m], shape (n,)."""
    out = np.zeros(robot.nq)
    for i in range(robot.nq):
        out[i] = np.linalg.norm(_next_offset(robot.model, robot, i))
    return out


def _next_offset(model: pin.Model, robot: Robot, i: int) -> FloatArray:
    """Translation from joint i to the next joint (or the tool), in joint i's frame."""
    if i + 1 < robot.nq:
        return np.array(model.jointPlacements[i + 2].translation)
    frame = model.frames[robot.tool_frame_id]
    if int(frame.parentJoint) != i + 1:  # the tool hangs off an earlier joint
        return np.zeros(3)
    return np.array(frame.placement.translation)


def _std(values: ArrayLike, n: int, what: str) -> FloatArray:
    arr = np.asarray(values, dtype=float)
    if arr.shape != (n,) or not np.all(np.isfinite(arr)) or np.any(arr < 0):
        raise DisturbanceError(
            f"{what} must be {n} finite standard deviations >= 0 (one per chain joint); "
            f"got {np.asarray(values).tolist()}"
        )
    return arr


def sample_errors(
    robot: Robot,
    offset_std: ArrayLike,
    length_std: ArrayLike,
    rng: np.random.Generator,
) -> KinematicErrors:
    """Draw zero-mean normal kinematic errors.

    Args:
        robot: The nominal robot.
        offset_std: Standard deviation of each joint's offset [rad or m], shape (n,).
        length_std: Standard deviation of each link length [m], shape (n,).
        rng: The random generator (seed it for a reproducible study).

    Raises:
        DisturbanceError: A deviation is negative, or the wrong count, or asks for a
            length error on a link of zero length.
    """
    n = robot.nq
    so = _std(offset_std, n, "offset_std")
    sl = _std(length_std, n, "length_std")
    lengths = link_lengths(robot)
    for i in np.flatnonzero((sl > 0) & (lengths < 1e-12)):
        raise DisturbanceError(
            f"length_std[{i}] = {sl[i]:g} but the link after joint {robot.joint_names[i]!r} "
            "has zero length, so a length error has no direction; set it to 0"
        )
    return KinematicErrors(
        offsets=rng.normal(0.0, 1.0, n) * so, lengths=rng.normal(0.0, 1.0, n) * sl
    )


def disturbed_robot(robot: Robot, errors: KinematicErrors) -> Robot:
    """Return a copy of ``robot`` whose kinematic parameters carry ``errors``.

    The copy's forward kinematics at ``q`` equals the nominal model's with each joint value
    shifted by its offset and each link stretched by its length error.
    """
    n = robot.nq
    if errors.offsets.shape != (n,) or errors.lengths.shape != (n,):
        raise ShapeError(f"kinematic errors must have {n} offsets and {n} lengths")
    model = pin.Model(robot.model)
    for i, joint in enumerate(robot.chain):
        jid = i + 1
        d = float(errors.offsets[i])
        if joint.kind == "revolute":
            shift = pin.SE3(pin.exp3(joint.axis * d), np.zeros(3))
        else:
            shift = pin.SE3(np.eye(3), joint.axis * d)
        # Every later placement expressed in joint i's frame must see the shifted frame.
        # Rotating the joint's own placement by exp(u d) shifts its value: M exp(u (q+d)).
        model.jointPlacements[jid] = model.jointPlacements[jid] * shift
        dl = float(errors.lengths[i])
        if dl == 0.0:
            continue
        t = _next_offset(model, robot, i)
        step = t / np.linalg.norm(t) * dl
        if i + 1 < n:
            M = model.jointPlacements[jid + 1]
            model.jointPlacements[jid + 1] = pin.SE3(M.rotation, M.translation + step)
        else:
            f = model.frames[robot.tool_frame_id]
            f.placement = pin.SE3(f.placement.rotation, f.placement.translation + step)
            model.frames[robot.tool_frame_id] = f
    return Robot(
        model,
        robot.tool_frame,
        name=f"{robot.name} (disturbed)",
        urdf_path=robot.urdf_path,
        package_dirs=robot.package_dirs,
    )


class Sensor:
    """A tool sensor on a (disturbed) robot: noise per task component and a delay.

    :meth:`read` takes the joint command the robot executes this period and returns the
    reading that reaches the controller now: the tool's task value ``delay`` periods ago,
    plus noise. Before the first ``delay`` periods it returns readings of the first
    command (the robot stood there before the run started).

    Args:
        robot: The robot the sensor watches.
        task: The task space of the readings.
        noise_std: Standard deviation of the noise per task velocity component [m or rad],
            shape (m,); None for a perfect sensor. Orientation noise is a small rotation.
        delay: Whole periods between the tool's pose and its reading, >= 0.
        rng: Random generator for the noise.
    """

    def __init__(
        self,
        robot: Robot,
        task: TaskSpace,
        *,
        noise_std: ArrayLike | None = None,
        delay: int = 0,
        rng: np.random.Generator | None = None,
    ) -> None:
        if isinstance(delay, bool) or not isinstance(delay, int | np.integer) or delay < 0:
            raise DisturbanceError(
                f"sensor delay must be a whole number of periods >= 0; got {delay!r}"
            )
        self.robot, self.task, self.delay = robot, task, int(delay)
        self.noise = None
        if noise_std is not None:
            self.noise = _std(noise_std, task.m, "sensor noise_std (one per task component)")
            if not np.any(self.noise):
                self.noise = None
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self._queue: deque[FloatArray] = deque()

    def true_value(self, q: FloatArray) -> FloatArray:
        """Return the tool's task value at joint position ``q``, without noise or delay."""
        return self.task.value(self.robot.placement(q))

    def read(self, q_command: FloatArray) -> FloatArray:
        """Return the reading that arrives this period (see the class docstring)."""
        return self.observe(self.true_value(q_command))

    def observe(self, x_true: FloatArray) -> FloatArray:
        """:meth:`read` for a tool value already computed by :meth:`true_value`."""
        x = x_true
        if self.noise is not None:
            x = perturb(self.task, x, self.rng.normal(0.0, 1.0, self.task.m) * self.noise)
        if not self._queue:
            self._queue.extend([x] * self.delay)
        self._queue.append(x)
        return self._queue.popleft()


def perturb(task: TaskSpace, x: FloatArray, e: FloatArray) -> FloatArray:
    """Return the task value ``x`` moved by the small error ``e`` (velocity coordinates).

    The inverse of :meth:`TaskSpace.error`: ``task.error(x, perturb(task, x, e)) == e``.
    """
    if task.name == "axis":
        B = task.chart
        n = inverse_stereographic(stereographic(x[3:6], B) + e[3:5], B)
        return np.concatenate([x[:3] + e[:3], n])
    if task.name != "pose":
        return x + e
    quat = pin.Quaternion(x[6], x[3], x[4], x[5])
    R = pin.exp3(e[3:]) @ quat.toRotationMatrix()
    return np.concatenate([x[:3] + e[:3], pin.Quaternion(R).coeffs()])
