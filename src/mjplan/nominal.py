r"""The nominal planner (Algorithm 4.1) and the joint-limit penalty H of section 4.4.

A discrete-time filter at period T: from the previous command,

.. math::
    q_k = q_{k-1} + T q'_{k-1}, \quad e_k = x_k \ominus f(q_k), \quad
    q'_k = J_Q^+ (x'_k + e_k / T) + (I - J^+ J)\, h(q_k), \quad h = -K \nabla H,

with :math:`J_Q^+` the Q-weighted pseudo-inverse (:mod:`mjplan.projection`) and the
unweighted null-space projector, as Algorithm 4.1 writes them. READING-NOTES note 4: the
start velocity is :math:`q'_0 = J_Q^+ x'_0`. The sign of the error term makes the filter
pull the tool back onto the task (the printed ``x' - e/T`` uses the opposite sign for e).
With K = 0 (:math:`q'_0 = 0` in the thesis) it is the "unconstrained" planner. The
null-space term is applied from the first sample on: Algorithm 4.1 starts from
:math:`J^+ x'_0` alone, which, when the penalty is already active at the start pose, makes
the null-space velocity jump at k = 1, an impulsive jerk in the first samples that no
window can remove (its boundary states would straddle the jump).

The filter sits off the task by about :math:`T^2 |x''| / 2` after each step, since it
steps with the velocity at the start of the period.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import lapack

from mjplan.exceptions import MjplanError, ShapeError
from mjplan.projection import project_to_task
from mjplan.robot import Robot
from mjplan.tasks import TaskSpace
from mjplan.trajectory import TaskTrajectory

FloatArray = NDArray[np.float64]
_PLANAR_ROWS = np.array([0, 1, 5])


class SingularityError(MjplanError):
    """The trajectory drives the robot into (or too near) a kinematic singularity.

    Attributes:
        time: Time of the first offending sample [s].
        sigma_min: Smallest singular value of the task Jacobian there.
    """

    def __init__(self, message: str, time: float, sigma_min: float) -> None:
        super().__init__(message)
        self.time = time
        self.sigma_min = sigma_min


@dataclass(frozen=True)
class JointLimitPenalty:
    r"""The joint-limit penalty H(q) of section 4.4, for some joints.

    For each named joint with stroke [lo, hi], centre c and half-stroke s = (hi - lo)/2:
    zero while :math:`|q - c| \le s/2` (the central 50 % of the stroke), quadratic beyond,
    and 0.5 at the stroke's ends: :math:`H_i = 2 (|q - c| - s/2)^2 / s^2`.

    Attributes:
        indices: Joint indices (into q) the penalty applies to.
        lower: Stroke lower ends [rad or m].
        upper: Stroke upper ends [rad or m].
    """

    indices: tuple[int, ...]
    lower: tuple[float, ...]
    upper: tuple[float, ...]

    def __post_init__(self) -> None:
        if not (len(self.indices) == len(self.lower) == len(self.upper)):
            raise ShapeError("penalty indices, lower and upper must have the same length")
        for i, lo, hi in zip(self.indices, self.lower, self.upper, strict=True):
            if not lo < hi:
                raise ShapeError(f"penalty stroke of joint index {i} is [{lo}, {hi}]; need lo < hi")

    def terms(self) -> tuple[tuple[int, float, float, float], ...]:
        """Per joint: (index, centre c, dead-zone half-width s/2, slope 4/s^2).

        With ``over = max(|q_i - c| - s/2, 0)``: ``H_i = slope * over^2 / 2`` and
        ``dH/dq_i = slope * over * sign(q_i - c)``. The planner's hot loop uses these.
        """
        out = []
        for i, lo, hi in zip(self.indices, self.lower, self.upper, strict=True):
            s = 0.5 * (hi - lo)
            out.append((i, 0.5 * (lo + hi), 0.5 * s, 4.0 / s**2))
        return tuple(out)

    def _parts(self, q: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        idx, c, half, slope = (np.array(v) for v in zip(*self.terms(), strict=True))
        d = q[..., idx.astype(int)] - c
        return idx.astype(int), d, np.maximum(np.abs(d) - half, 0.0), slope

    def value(self, q: ArrayLike) -> FloatArray:
        """Return H(q) (summed over the penalty joints); q may be (n,) or (N, n)."""
        _, _, over, slope = self._parts(np.asarray(q, dtype=float))
        return np.asarray(np.sum(0.5 * slope * over * over, axis=-1), dtype=float)

    def gradient(self, q: ArrayLike) -> FloatArray:
        """Return the gradient of H at q, shape like q."""
        qq = np.asarray(q, dtype=float)
        idx, d, over, slope = self._parts(qq)
        g = np.zeros_like(qq)
        g[..., idx] = slope * over * np.sign(d)
        return g


@dataclass(frozen=True)
class NominalSettings:
    """Settings of the nominal planner.

    Attributes:
        period: Interpolation period T [s].
        Q: Joint weight diagonal (cost and pseudo-inverse weight).
        gain: Null-space gain K (0: the "unconstrained" planner).
        penalty: The joint-limit penalty, or None.
        sigma_min: Smallest admissible singular value of the task Jacobian.
    """

    period: float
    Q: tuple[float, ...]
    gain: float = 0.0
    penalty: JointLimitPenalty | None = None
    sigma_min: float = 1e-4

    def __post_init__(self) -> None:
        if not (np.isfinite(self.period) and self.period > 0):
            raise ShapeError(f"period T = {self.period} must be > 0 [s]")
        if any(not (np.isfinite(w) and w > 0) for w in self.Q):
            raise ShapeError(f"Q = {list(self.Q)} must have finite entries > 0")
        if not np.isfinite(self.gain) or self.gain < 0:
            raise ShapeError(f"gain K = {self.gain} must be >= 0")


@dataclass(frozen=True)
class NominalTrajectory:
    """The nominal joint trajectory, one sample per period.

    Attributes:
        t: Sample times [s], shape (N,).
        q: Joint positions, shape (N, n) [rad or m].
        qd: Joint velocity commands of the filter, shape (N, n).
        x: Desired task values at the samples, shape (N, len(value_names)).
        tracking_error: Largest task error norm over the samples.
        q_start: The start pose (the seed projected onto the first via point).
    """

    t: FloatArray
    q: FloatArray
    qd: FloatArray
    x: FloatArray
    tracking_error: float
    q_start: FloatArray


def sample_times(duration: float, period: float) -> FloatArray:
    """Return the sample times ``k T`` for ``k = 0..floor(duration / T)`` [s]."""
    n = int(np.floor(duration / period + 1e-9)) + 1
    return np.arange(n, dtype=float) * period


def plan_nominal(
    robot: Robot,
    task: TaskSpace,
    trajectory: TaskTrajectory,
    q_seed: ArrayLike,
    settings: NominalSettings,
) -> NominalTrajectory:
    """Run Algorithm 4.1 along a task trajectory.

    Args:
        robot: The robot.
        task: The task space (must be the trajectory's).
        trajectory: The task trajectory.
        q_seed: Seed configuration, projected onto the first via point (Algorithm 3.3).
        settings: Period, weight, gain and penalty.

    Returns:
        The nominal trajectory.

    Raises:
        ShapeError: Q has the wrong length.
        ConvergenceError: The seed cannot be projected onto the first via point.
        SingularityError: The task Jacobian's smallest singular value falls below
            ``settings.sigma_min``; the message names the time and the value.
    """
    n, m = robot.nq, task.m
    if len(settings.Q) != n:
        raise ShapeError(
            f"Q has {len(settings.Q)} entries; robot {robot.name!r} has {n} joints "
            f"{robot.joint_names}"
        )
    task.require_redundancy(n)
    T = settings.period
    t = sample_times(trajectory.duration, T)
    ref = trajectory.sample(t)
    start = project_to_task(robot, task, q_seed, ref.value[0], Q=np.array(settings.Q))

    model, data, fid = robot.model, robot.data, robot.tool_frame_id
    K = settings.gain
    penalty = settings.penalty if K > 0 else None
    if penalty is not None:
        # the penalty gradient, unrolled here because it runs at every sample
        p_terms = [(i, c, half, -K * slope) for i, c, half, slope in penalty.terms()]
    error_and_jacobian = _kernel(task)

    N = t.size
    qs = np.empty((N, n))
    qds = np.empty((N, n))
    Js = np.empty((N, m, n))
    Es = np.zeros((N, m))
    inv_T = 1.0 / T
    q = start.q.copy()
    qd = np.zeros(n)
    h = np.zeros(n)
    xd_ref, x_ref = ref.xd[0], ref.value
    w_inv = 1.0 / np.array(settings.Q)  # W = Q^-1: J_Q^+ = W J^T (J W J^T)^-1
    failed = -1
    for k in range(N):
        if k:
            q = q + T * qd
        J6 = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)
        e, J = error_and_jacobian(data.oMf[fid], J6, x_ref[k])
        Js[k] = J
        Es[k] = e
        JW = J * w_inv
        _, y, info = lapack.dposv(JW @ J.T, xd_ref[k] + e * inv_T if k else xd_ref[k], lower=1)
        if info != 0:  # J lost rank: reported below with the first ill-conditioned sample
            failed = k
            break
        qd = JW.T @ y
        if penalty is not None:  # from k = 0 on: see the module docstring
            active = False
            for i, c, half, scale in p_terms:  # scalar loop: 1-3 joints, hot path
                d = float(q[i]) - c
                over = abs(d) - half
                if over > 0.0:
                    h[i] = scale * over * (1.0 if d > 0 else -1.0)
                    active = True
                else:
                    h[i] = 0.0
            if active:  # inside the dead zone h = 0
                # unweighted null-space projector (I - J^+ J), as Algorithm 4.1 writes it
                _, v, _ = lapack.dposv(J @ J.T, J @ h, lower=1)
                qd = qd + h - J.T @ v
        qs[k] = q
        qds[k] = qd
    # singularity check on every sample at once, after the (cheap) filter has run
    last = failed if failed >= 0 else N - 1
    sv = np.linalg.svd(Js[: last + 1], compute_uv=False)[:, -1]
    bad = np.flatnonzero(sv < settings.sigma_min)
    if bad.size or failed >= 0:
        k = int(bad[0]) if bad.size else failed
        raise SingularityError(
            f"the trajectory drives robot {robot.name!r} into a singularity at "
            f"t = {t[k]:.4f} s: smallest singular value of the task Jacobian "
            f"{sv[k]:.3e} < sigma_min {settings.sigma_min:.1e}",
            time=float(t[k]),
            sigma_min=float(sv[k]),
        )
    return NominalTrajectory(
        t=t,
        q=qs,
        qd=qds,
        x=ref.value,
        tracking_error=float(np.sqrt((Es * Es).sum(axis=1).max())),
        q_start=start.q,
    )


Kernel = Callable[[pin.SE3, FloatArray, FloatArray], tuple[FloatArray, FloatArray]]


def _kernel(task: TaskSpace) -> Kernel:
    """Return ``f(oMtool, J6, x_desired) -> (error, J)`` for the task, lean for the loop."""
    if task.name == "planar":

        def planar(M: pin.SE3, J6: FloatArray, xd: FloatArray) -> tuple[FloatArray, FloatArray]:
            H = M.homogeneous  # one copy out of Pinocchio for R and p
            u0, u1, u2 = H[0, 0], H[1, 0], H[2, 0]
            J = J6[_PLANAR_ROWS]
            if u2 != 0.0:  # the tool x axis leaves the plane: theta' is not w_z
                J[2] -= u2 * (u0 * J6[3] + u1 * J6[4]) / (u0 * u0 + u1 * u1)
            dth = xd[2] - math.atan2(u1, u0)
            dth = math.atan2(math.sin(dth), math.cos(dth))
            return np.array((xd[0] - H[0, 3], xd[1] - H[1, 3], dth)), J

        return planar
    if task.name == "position":
        return lambda M, J6, xd: (xd - M.translation, J6[:3])
    return lambda M, J6, xd: (task.error(task.value(M), xd), J6)
