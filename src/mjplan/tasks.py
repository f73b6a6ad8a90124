r"""Task spaces: what part of the tool's placement the plan must follow.

A task space maps the tool placement ``oMtool`` to a task value and joint velocity to a
task velocity ``x' = J(q) q'``. mjplan uses world-aligned coordinates throughout (the
thesis writes its Jacobians in tool coordinates, eq. 2.1.6; the two differ by the tool
rotation, and the tests check both):

=========  ===  ===========================  =====================================
name       m    task value                   task velocity
=========  ===  ===========================  =====================================
planar     3    (x, y, theta)                (x', y', theta')
position   3    (x, y, z)                    (x', y', z')
pose       6    (x, y, z, qx, qy, qz, qw)    (x', y', z', wx, wy, wz), w in world
axis       5    (x, y, z, nx, ny, nz)        (x', y', z', u1', u2')
=========  ===  ===========================  =====================================

``theta`` is the heading of the tool's x axis about world z, ``atan2(R[1,0], R[0,0])``;
for a robot moving in the x-y plane it is the sum of the joint angles. The planar and
position velocities are time derivatives of the task value (the coordinates are
integrable); the pose's angular velocity is not the derivative of any coordinates, which
the exact kinematics accounts for.

``axis`` is the tool position and the direction ``n = R a`` of a chosen tool axis ``a``
(a unit vector in the tool frame, z by default); the rotation about n is free, one more
degree of redundancy than ``pose``. Its velocity coordinates are the time derivatives of a
chart of the sphere, the stereographic projection from the antipode of a pole direction
``c``: with ``n' = B^T n`` in a frame B whose z axis is c,
``u = 2 (n'_x, n'_y) / (1 + n'_z)``. Near the pole a unit of u is a radian of tilt (twice
that at 90 degrees from it); the chart covers every direction but ``-c``, and its
coordinates are functions of q, so the axis task is integrable like planar and position.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Literal, cast

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from mjplan import jets
from mjplan.exceptions import ShapeError, TaskSpaceError

FloatArray = NDArray[np.float64]
TaskName = Literal["planar", "position", "pose", "axis"]
TASK_SPACES: tuple[TaskName, ...] = ("planar", "position", "pose", "axis")


def chart_frame(pole: ArrayLike) -> FloatArray:
    """A rotation whose z axis is the unit vector ``pole`` (the axis chart's frame B)."""
    c = np.asarray(pole, dtype=float)
    c = c / np.linalg.norm(c)
    helper = np.array([1.0, 0.0, 0.0]) if abs(c[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, c)
    x /= np.linalg.norm(x)
    return np.stack([x, np.cross(c, x), c], axis=1)


@functools.lru_cache(maxsize=64)
def _chart_of(pole: tuple[float, float, float]) -> FloatArray:
    # every chart evaluation asks for the frame (thousands of times a plan): made once
    B = chart_frame(pole)
    B.setflags(write=False)
    return B


def stereographic(n: FloatArray, B: FloatArray) -> FloatArray:
    """Chart coordinates u of unit vectors n (..., 3) in the frame B (see module doc)."""
    local = n @ B  # B^T n for every row
    return 2.0 * local[..., :2] / (1.0 + local[..., 2:3])


def inverse_stereographic(u: FloatArray, B: FloatArray) -> FloatArray:
    """Unit vectors n (..., 3) of chart coordinates u (..., 2)."""
    v = 0.5 * np.asarray(u, dtype=float)
    s = np.sum(v * v, axis=-1, keepdims=True)
    local = np.concatenate([2.0 * v, 1.0 - s], axis=-1) / (1.0 + s)
    return np.asarray(local @ B.T, dtype=float)


@dataclass(frozen=True)
class TaskSpace:
    """A task space: value, error and Jacobian of the tool placement.

    Attributes:
        name: ``planar``, ``position``, ``pose`` or ``axis``.
        tool_axis: For ``axis``: the tool axis a whose direction is followed, a unit
            vector in the tool frame.
        pole: For ``axis``: the direction at the centre of the chart (unit, world frame);
            choose it near the path's axes (:func:`axis_pole` does).
    """

    name: TaskName
    tool_axis: tuple[float, float, float] = (0.0, 0.0, 1.0)
    pole: tuple[float, float, float] = (0.0, 0.0, 1.0)

    def __post_init__(self) -> None:
        if self.name not in TASK_SPACES:
            raise TaskSpaceError(
                f"unknown task space {self.name!r}; valid task spaces are {list(TASK_SPACES)}"
            )
        for key in ("tool_axis", "pole"):
            v = np.asarray(getattr(self, key), dtype=float)
            big = float(np.max(np.abs(v))) if v.shape == (3,) else 0.0
            if v.shape != (3,) or not np.all(np.isfinite(v)) or big < 1e-9:
                shown = [float(x) for x in v.ravel()]
                raise TaskSpaceError(f"{key} {shown} must be three finite numbers, not all 0")
            v = v / big  # first by its largest entry: the norm of [0, 0, 1e200] overflows
            object.__setattr__(self, key, tuple(float(x) for x in v / np.linalg.norm(v)))

    @property
    def m(self) -> int:
        """Dimension of the task velocity."""
        return {"pose": 6, "axis": 5}.get(self.name, 3)

    @property
    def chart(self) -> FloatArray:
        """The axis chart's frame B (its z axis is the pole), read-only."""
        return _chart_of(self.pole)

    @property
    def value_names(self) -> tuple[str, ...]:
        """Names of the task value's components (CSV column names)."""
        return {
            "planar": ("x", "y", "theta"),
            "position": ("x", "y", "z"),
            "pose": ("x", "y", "z", "qx", "qy", "qz", "qw"),
            "axis": ("x", "y", "z", "nx", "ny", "nz"),
        }[self.name]

    @property
    def integrable(self) -> FloatArray:
        """Boolean mask of the velocity rows that are time derivatives of coordinates."""
        mask = np.ones(self.m, dtype=bool)
        if self.name == "pose":
            mask[3:] = False
        return mask

    def redundancy(self, n: int) -> int:
        """Return the degree of redundancy ``r = n - m`` for ``n`` joints."""
        return n - self.m

    def require_redundancy(self, n: int) -> int:
        """Return ``r = n - m``, or raise :class:`TaskSpaceError` when ``r < 1``."""
        r = self.redundancy(n)
        if r < 1:
            raise TaskSpaceError(
                f"a robot with {n} joints has redundancy r = {r} in the {self.name} task space "
                f"(m = {self.m}); planning on the self-motion manifold needs r >= 1, so use a "
                f"robot with more than {self.m} joints or a smaller task space"
            )
        return r

    # ------------------------------------------------------------------ values
    def value(self, oMtool: pin.SE3) -> FloatArray:
        """Return the task value of a tool placement."""
        R, p = oMtool.rotation, oMtool.translation
        if self.name == "planar":
            return np.array([p[0], p[1], np.arctan2(R[1, 0], R[0, 0])])
        if self.name == "position":
            return np.array(p, dtype=float)
        if self.name == "axis":
            return np.concatenate([p, R @ np.asarray(self.tool_axis)])
        quat = pin.Quaternion(R).coeffs()  # x, y, z, w
        return np.concatenate([p, quat])

    def check_value(self, x: ArrayLike, what: str = "task value") -> FloatArray:
        """Return ``x`` as a task value, or raise :class:`ShapeError` naming what is wrong."""
        arr = np.asarray(x, dtype=float)
        n = len(self.value_names)
        if arr.shape != (n,) or not np.all(np.isfinite(arr)):
            raise ShapeError(
                f"{what} for the {self.name} task space must be {n} finite numbers "
                f"{self.value_names}; got shape {arr.shape}"
            )
        if self.name == "pose":
            norm = np.linalg.norm(arr[3:])
            if not 0.5 < norm < 2.0:
                raise ShapeError(f"{what}: quaternion {arr[3:]} is not near unit length")
            arr = np.concatenate([arr[:3], arr[3:] / norm])
        if self.name == "axis":
            norm = np.linalg.norm(arr[3:])
            if not 0.5 < norm < 2.0:
                raise ShapeError(f"{what}: axis direction {arr[3:]} is not near unit length")
            arr = np.concatenate([arr[:3], arr[3:] / norm])
            if float(arr[3:] @ np.asarray(self.pole)) < -0.98:
                raise ShapeError(
                    f"{what}: axis direction {np.round(arr[3:], 6).tolist()} is opposite the "
                    f"chart's pole {list(self.pole)}, where the axis chart is singular"
                )
        return arr

    def error(self, x: ArrayLike, x_desired: ArrayLike) -> FloatArray:
        r"""Return the task error that moves ``x`` onto ``x_desired``, in velocity coordinates.

        This is the thesis's :math:`f(q)^{-1} \otimes x`: for a pose, the position
        difference and ``log3(R_d R^T)``, the world-frame rotation vector from ``R`` to
        ``R_d``; for planar, the heading difference is wrapped to (-pi, pi]; for an axis,
        the position difference and the difference of the axis chart coordinates.
        """
        a, b = np.asarray(x, dtype=float), np.asarray(x_desired, dtype=float)
        if self.name == "position":
            return b - a
        if self.name == "axis":
            return self.error_batch(a[None], b[None])[0]
        if self.name == "planar":
            e = b - a
            e[2] = np.arctan2(np.sin(e[2]), np.cos(e[2]))
            return e
        # one row, as the compensator asks every period: rotation_log's arithmetic on floats
        # (numpy's per-call overhead on one row is ten times the work)
        return np.concatenate([b[:3] - a[:3], _rotation_log_one(a[3:7], b[3:7])])

    def error_batch(self, x: FloatArray, x_desired: FloatArray) -> FloatArray:
        """Return :meth:`error` for a batch of values, shape (B, m)."""
        if self.name == "position":
            return x_desired - x
        if self.name == "planar":
            e = x_desired - x
            e[:, 2] = np.arctan2(np.sin(e[:, 2]), np.cos(e[:, 2]))
            return e
        if self.name == "axis":
            B = self.chart
            du = stereographic(x_desired[:, 3:6], B) - stereographic(x[:, 3:6], B)
            return np.concatenate([x_desired[:, :3] - x[:, :3], du], axis=1)
        # a pose: the rotation vector of R_d R^T, from the quaternions (the closure calls
        # this at every Newton step, on every node: a loop over Pinocchio's log3 took 11 us
        # a row)
        rotation = rotation_log(x[:, 3:7], x_desired[:, 3:7])
        return np.concatenate([x_desired[:, :3] - x[:, :3], rotation], axis=1)

    def deviation(self, x: FloatArray, x_desired: FloatArray) -> FloatArray:
        """How far each value is from the desired one, for the tracking tolerance.

        The norm of the task error, except for an axis, whose direction error is the
        angle between the axes [rad] (a chart's unit of length is not a radian).
        """
        if self.name != "axis":
            return np.asarray(np.linalg.norm(self.error_batch(x, x_desired), axis=1))
        dp = np.linalg.norm(x_desired[:, :3] - x[:, :3], axis=1)
        cos = np.clip(np.sum(x[:, 3:6] * x_desired[:, 3:6], axis=1), -1.0, 1.0)
        sin = np.linalg.norm(np.cross(x[:, 3:6], x_desired[:, 3:6]), axis=1)
        return np.asarray(np.hypot(dp, np.arctan2(sin, cos)))

    def values_from_jets(self, R: FloatArray, p: FloatArray) -> FloatArray:
        """Return the task values of a batch of placements (R: (B, 3, 3), p: (B, 3))."""
        if self.name == "position":
            return p.copy()
        if self.name == "planar":
            return np.stack([p[:, 0], p[:, 1], np.arctan2(R[:, 1, 0], R[:, 0, 0])], axis=1)
        if self.name == "axis":
            return np.concatenate([p, R @ np.asarray(self.tool_axis)], axis=1)
        return np.concatenate([p, quaternion_coeffs(R)], axis=1)

    # ------------------------------------------------------------------ Jacobians
    def jacobian(self, J6: FloatArray, rotation: FloatArray) -> FloatArray:
        """Return the m x n task Jacobian from the 6 x n world-aligned tool Jacobian.

        Args:
            J6: Tool Jacobian in ``LOCAL_WORLD_ALIGNED`` (linear rows first).
            rotation: The tool's rotation ``oRtool``.
        """
        if self.name == "position":
            return J6[:3].copy()
        if self.name == "pose":
            return J6.copy()
        if self.name == "axis":
            jet = self.jacobian_jet(J6[None, None, :3], J6[None, None, 3:], rotation[None, None])
            return np.asarray(jet[0, 0])
        u = rotation[:, 0]
        w = J6[3:]
        row = w[2] - u[2] * (u[0] * w[0] + u[1] * w[1]) / (u[0] ** 2 + u[1] ** 2)
        return np.vstack([J6[:2], row])

    def jacobian_jet(self, Jv: FloatArray, Jw: FloatArray, R: FloatArray) -> FloatArray:
        """Return the jet of the task Jacobian from jets of the tool Jacobian and rotation.

        Args:
            Jv: Jet of the linear rows, shape (K+1, B, 3, n).
            Jw: Jet of the angular rows (world frame), shape (K+1, B, 3, n).
            R: Jet of the tool rotation, shape (K+1, B, 3, 3).

        Returns:
            The jet of the task Jacobian, shape (K+1, B, m, n).
        """
        if self.name == "position":
            return Jv.copy()
        if self.name == "pose":
            return np.concatenate([Jv, Jw], axis=2)
        if self.name == "axis":
            return np.concatenate([Jv, self._axis_rows(Jw, R)], axis=2)
        # theta' = w_z - u_z (u_x w_x + u_y w_y) / (u_x^2 + u_y^2), u = tool x axis.
        u = R[:, :, :, 0]  # (K+1, B, 3)
        if not np.any(u[:, :, 2]):  # a planar robot: the tool x axis stays in the plane
            return np.concatenate([Jv[:, :, :2, :], Jw[:, :, 2:3, :]], axis=2)
        ux, uy, uz = (u[:, :, i, None] for i in range(3))
        num = jets.mul(ux, Jw[:, :, 0, :]) + jets.mul(uy, Jw[:, :, 1, :])
        den = jets.mul(ux, ux) + jets.mul(uy, uy)
        row = Jw[:, :, 2, :] - jets.mul(uz, jets.div(num, den))
        return np.concatenate([Jv[:, :, :2, :], row[:, :, None, :]], axis=2)

    def chart_jet(self, n: FloatArray) -> FloatArray:
        """Jet of the axis chart coordinates u from a jet of unit directions n (K+1, b, 3)."""
        local = n @ self.chart  # B^T n
        den = local[:, :, 2].copy()  # the jet of 1 + n'_z
        den[0] += 1.0
        return 2.0 * jets.div(local[:, :, :2], den[:, :, None])

    def _axis_rows(self, Jw: FloatArray, R: FloatArray) -> FloatArray:
        r"""Jet of the chart rows :math:`\partial u / \partial q` of the axis task.

        The axis n = R a turns with each joint's angular column: :math:`\partial n /
        \partial q_i = \omega_i \times n`; in the chart frame, :math:`n' = B^T n`, and
        :math:`u = 2 n'_{xy} / (1 + n'_z)` by the quotient rule, every factor a jet.
        """
        B = self.chart
        n_world = R @ np.asarray(self.tool_axis)  # (K+1, b, 3)
        cols = np.swapaxes(Jw, 2, 3)  # (K+1, b, n, 3): each joint's angular column
        dn = jets.cross(cols, np.broadcast_to(n_world[:, :, None, :], cols.shape))
        local = n_world @ B  # B^T n
        dlocal = dn @ B
        den = local[:, :, 2].copy()  # (K+1, b): the jet of 1 + n'_z
        den[0] += 1.0
        den2 = jets.mul(den, den)[:, :, None]
        rows = []
        for c in range(2):
            num = jets.mul(dlocal[..., c], den[:, :, None]) - jets.mul(
                local[:, :, c, None], dlocal[..., 2]
            )
            rows.append(2.0 * jets.div(num, den2))
        return np.stack(rows, axis=2)  # (K+1, b, 2, n)


def axis_pole(axes: ArrayLike) -> tuple[float, float, float]:
    """The chart pole for a path's axis directions: their normalized mean.

    Raises:
        TaskSpaceError: The directions cancel out (they point all over the sphere), so no
            single chart holds them.
    """
    n = np.asarray(axes, dtype=float).reshape(-1, 3)
    n = n / np.linalg.norm(n, axis=1, keepdims=True)
    mean = n.mean(axis=0)
    if np.linalg.norm(mean) < 0.2:
        raise TaskSpaceError(
            "the path's tool axis directions point all over the sphere (their mean is "
            f"{np.round(mean, 3).tolist()}); the axis task needs them within about 150 "
            "degrees of a common direction"
        )
    c = mean / np.linalg.norm(mean)
    return (float(c[0]), float(c[1]), float(c[2]))


def task_space(name: str) -> TaskSpace:
    """Return the task space called ``name``, or raise :class:`TaskSpaceError`."""
    if name not in TASK_SPACES:
        raise TaskSpaceError(f"unknown task space {name!r}; valid task spaces are {TASK_SPACES}")
    return TaskSpace(name)


def quaternion_coeffs(R: FloatArray) -> FloatArray:
    """Return the unit quaternions ``(x, y, z, w)`` of rotation matrices, shape (B, 4).

    Eigen's conversion (what ``pin.Quaternion(R).coeffs()`` returns, signs included: w >= 0
    when the trace is positive, else the largest diagonal's component is positive), with
    every branch computed for every row and the right one picked.

    Args:
        R: Rotation matrices, shape (B, 3, 3).
    """
    R = np.asarray(R, dtype=float)
    m00, m01, m02 = R[:, 0, 0], R[:, 0, 1], R[:, 0, 2]
    m10, m11, m12 = R[:, 1, 0], R[:, 1, 1], R[:, 1, 2]
    m20, m21, m22 = R[:, 2, 0], R[:, 2, 1], R[:, 2, 2]
    tr = m00 + m11 + m22
    with np.errstate(invalid="ignore", divide="ignore"):  # the branches not taken
        t = np.sqrt(tr + 1.0)
        h = 0.5 / t
        by_w = np.stack([(m21 - m12) * h, (m02 - m20) * h, (m10 - m01) * h, 0.5 * t], axis=1)
        t = np.sqrt(m00 - m11 - m22 + 1.0)
        h = 0.5 / t
        by_x = np.stack([0.5 * t, (m10 + m01) * h, (m20 + m02) * h, (m21 - m12) * h], axis=1)
        t = np.sqrt(m11 - m22 - m00 + 1.0)
        h = 0.5 / t
        by_y = np.stack([(m01 + m10) * h, 0.5 * t, (m21 + m12) * h, (m02 - m20) * h], axis=1)
        t = np.sqrt(m22 - m00 - m11 + 1.0)
        h = 0.5 / t
        by_z = np.stack([(m02 + m20) * h, (m12 + m21) * h, 0.5 * t, (m10 - m01) * h], axis=1)
    y_over_x = m11 > m00
    z_largest = m22 > np.where(y_over_x, m11, m00)
    pivot = np.where(z_largest[:, None], by_z, np.where(y_over_x[:, None], by_y, by_x))
    return cast(FloatArray, np.where((tr > 0)[:, None], by_w, pivot))


def _rotation_log_one(q: FloatArray, q_desired: FloatArray) -> FloatArray:
    """:func:`rotation_log` of one pair, on Python floats (the same formula)."""
    x0, y0, z0, w0 = (float(c) for c in q)
    x1, y1, z1, w1 = (float(c) for c in q_desired)
    n0 = math.sqrt(x0 * x0 + y0 * y0 + z0 * z0 + w0 * w0)
    n1 = math.sqrt(x1 * x1 + y1 * y1 + z1 * z1 + w1 * w1)
    ax, ay, az, aw = -x0 / n0, -y0 / n0, -z0 / n0, w0 / n0
    bx, by, bz, bw = x1 / n1, y1 / n1, z1 / n1, w1 / n1
    w = bw * aw - bx * ax - by * ay - bz * az
    vx = bw * ax + bx * aw + by * az - bz * ay
    vy = bw * ay - bx * az + by * aw + bz * ax
    vz = bw * az + bx * ay - by * ax + bz * aw
    if w < 0.0:
        vx, vy, vz, w = -vx, -vy, -vz, -w
    s = math.sqrt(vx * vx + vy * vy + vz * vz)
    scale = 2.0 * math.atan2(s, w) / s if s > 0.0 else 2.0
    return np.array([vx * scale, vy * scale, vz * scale])


def rotation_log(q: FloatArray, q_desired: FloatArray) -> FloatArray:
    """Return ``log3(R_d R^T)`` of quaternion pairs ``(x, y, z, w)``, shape (B, 3) [rad].

    The rotation vector of ``q_d * conj(q)`` (both normalized first), taken with w >= 0 so
    that its angle ``2 atan2(|v|, w)`` is in [0, pi]: Pinocchio's ``log3`` of the matrices,
    to round-off (atan2 keeps full precision at every angle, where an arccos of the trace
    loses half the digits near 0 and pi).
    """
    a = q / np.linalg.norm(q, axis=1, keepdims=True)
    b = q_desired / np.linalg.norm(q_desired, axis=1, keepdims=True)
    ax, ay, az, aw = -a[:, 0], -a[:, 1], -a[:, 2], a[:, 3]  # conj(q)
    bx, by, bz, bw = b[:, 0], b[:, 1], b[:, 2], b[:, 3]
    w = bw * aw - bx * ax - by * ay - bz * az
    v = np.stack(
        [
            bw * ax + bx * aw + by * az - bz * ay,
            bw * ay - bx * az + by * aw + bz * ax,
            bw * az + bx * ay - by * ax + bz * aw,
        ],
        axis=1,
    )
    sign = np.where(w < 0.0, -1.0, 1.0)
    v, w = v * sign[:, None], w * sign
    s = np.linalg.norm(v, axis=1)
    # angle / |v|, and its limit 2 / w as |v| -> 0 (w is then 1)
    scale = np.where(s > 0.0, 2.0 * np.arctan2(s, w) / np.where(s > 0.0, s, 1.0), 2.0)
    return cast(FloatArray, v * scale[:, None])
