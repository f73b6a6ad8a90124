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
=========  ===  ===========================  =====================================

``theta`` is the heading of the tool's x axis about world z, ``atan2(R[1,0], R[0,0])``;
for a robot moving in the x-y plane it is the sum of the joint angles. The planar and
position velocities are time derivatives of the task value (the coordinates are
integrable); the pose's angular velocity is not the derivative of any coordinates, which
the exact kinematics accounts for.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from mjplan import jets
from mjplan.exceptions import ShapeError, TaskSpaceError

FloatArray = NDArray[np.float64]
TaskName = Literal["planar", "position", "pose"]
TASK_SPACES: tuple[TaskName, ...] = ("planar", "position", "pose")


@dataclass(frozen=True)
class TaskSpace:
    """A task space: value, error and Jacobian of the tool placement.

    Attributes:
        name: ``planar``, ``position`` or ``pose``.
    """

    name: TaskName

    def __post_init__(self) -> None:
        if self.name not in TASK_SPACES:
            raise TaskSpaceError(
                f"unknown task space {self.name!r}; valid task spaces are {list(TASK_SPACES)}"
            )

    @property
    def m(self) -> int:
        """Dimension of the task velocity."""
        return 6 if self.name == "pose" else 3

    @property
    def value_names(self) -> tuple[str, ...]:
        """Names of the task value's components (CSV column names)."""
        return {
            "planar": ("x", "y", "theta"),
            "position": ("x", "y", "z"),
            "pose": ("x", "y", "z", "qx", "qy", "qz", "qw"),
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
        return arr

    def error(self, x: ArrayLike, x_desired: ArrayLike) -> FloatArray:
        r"""Return the task error that moves ``x`` onto ``x_desired``, in velocity coordinates.

        This is the thesis's :math:`f(q)^{-1} \otimes x`: for a pose, the position
        difference and ``log3(R_d R^T)``, the world-frame rotation vector from ``R`` to
        ``R_d``; for planar, the heading difference is wrapped to (-pi, pi].
        """
        a, b = np.asarray(x, dtype=float), np.asarray(x_desired, dtype=float)
        if self.name == "position":
            return b - a
        if self.name == "planar":
            e = b - a
            e[2] = np.arctan2(np.sin(e[2]), np.cos(e[2]))
            return e
        Ra = pin.Quaternion(a[6], a[3], a[4], a[5]).normalized().toRotationMatrix()
        Rb = pin.Quaternion(b[6], b[3], b[4], b[5]).normalized().toRotationMatrix()
        return np.concatenate([b[:3] - a[:3], pin.log3(Rb @ Ra.T)])

    def error_batch(self, x: FloatArray, x_desired: FloatArray) -> FloatArray:
        """Return :meth:`error` for a batch of values, shape (B, m)."""
        if self.name == "position":
            return x_desired - x
        if self.name == "planar":
            e = x_desired - x
            e[:, 2] = np.arctan2(np.sin(e[:, 2]), np.cos(e[:, 2]))
            return e
        return np.stack([self.error(a, b) for a, b in zip(x, x_desired, strict=True)])

    def values_from_jets(self, R: FloatArray, p: FloatArray) -> FloatArray:
        """Return the task values of a batch of placements (R: (B, 3, 3), p: (B, 3))."""
        if self.name == "position":
            return p.copy()
        if self.name == "planar":
            return np.stack([p[:, 0], p[:, 1], np.arctan2(R[:, 1, 0], R[:, 0, 0])], axis=1)
        quats = np.stack([pin.Quaternion(r).coeffs() for r in R])
        return np.concatenate([p, quats], axis=1)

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
        # theta' = w_z - u_z (u_x w_x + u_y w_y) / (u_x^2 + u_y^2), u = tool x axis.
        u = R[:, :, :, 0]  # (K+1, B, 3)
        if not np.any(u[:, :, 2]):  # a planar robot: the tool x axis stays in the plane
            return np.concatenate([Jv[:, :, :2, :], Jw[:, :, 2:3, :]], axis=2)
        ux, uy, uz = (u[:, :, i, None] for i in range(3))
        num = jets.mul(ux, Jw[:, :, 0, :]) + jets.mul(uy, Jw[:, :, 1, :])
        den = jets.mul(ux, ux) + jets.mul(uy, uy)
        row = Jw[:, :, 2, :] - jets.mul(uz, jets.div(num, den))
        return np.concatenate([Jv[:, :, :2, :], row[:, :, None, :]], axis=2)


def task_space(name: str) -> TaskSpace:
    """Return the task space called ``name``, or raise :class:`TaskSpaceError`."""
    if name not in TASK_SPACES:
        raise TaskSpaceError(f"unknown task space {name!r}; valid task spaces are {TASK_SPACES}")
    return TaskSpace(name)
