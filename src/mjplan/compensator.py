r"""The real-time compensator of chapter 6 (Algorithm 6.1, READING-NOTES 6 and 7).

A plan made on the nominal model misses on a robot whose kinematics differ. The
compensator adds a correction :math:`q_c` to the plan, a discrete triple integrator
driven by the jerk of eq. 6.1.1,

.. math::

   q_c''' = J^+ (x_c''' - 2 J' q_c'' - J'' q_c') + (I - J^+ J)(K_v q_c' + K_a q_c''),
   \qquad x_c''' = K_{xp} e_p + K_{xv} e_v + K_{xa} e_a,

with :math:`e_p = f(q)^{-1} \otimes x_s` the measured tool against the plan's nominal
forward kinematics, :math:`e_v = J q_c'` and :math:`e_a = J' q_c' + J q_c''`. (The text's
last-but-one line prints :math:`J'' q'`; by eq. 6.1.1 it is :math:`J'' q_c'`.) J, J', J''
are taken along the plan and :math:`J^+` is the same Q-weighted pseudo-inverse the nominal
planner uses.

Gains come from pole placement on the two chains of integrators (eqs 6.2.6, 6.2.8), never
from printed numbers: :func:`compensator_gains`. Task poles all at zero give the
dead-beat gains :math:`K_{xp} = -1/T^3`, :math:`K_{xv} = -2/T^2`,
:math:`K_{xa} = -11/(6T)`; the self-motion poles default to
:math:`\omega_n = \pi/(100 T)`, :math:`\zeta = 0.7`, i.e. :math:`z = 0.978 \pm 0.0219 i`.

Beyond the thesis, the compensator can estimate how fast the disturbance moves the tool.
The thesis takes :math:`e_v = J q_c'`, the correction's own task velocity, which leaves
out the disturbance's rate :math:`v_d`; a dead-beat loop then lags it by :math:`2 T v_d`.
What the correction does not explain in the measured error, :math:`e_p - J q_c`, is the
disturbance, so :math:`\hat v_d = \frac{d}{dt}(e_p - J q_c) + J' q_c`, low-passed with a
time constant ``rate_time_constant``, joins :math:`e_v`. None gives the thesis's filter.

A sensor delay of d periods is handled by a Smith predictor: the
delayed error is brought forward by the change the compensator itself made since then,
:math:`e_p \approx e_{p,k-d} + J_k q_{c,k} - J_{k-d} q_{c,k-d}`, which keeps the loop's
poles where they were placed. Without it, dead-beat gains go unstable at a delay of 3.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mjplan.exceptions import MjplanError, ShapeError
from mjplan.kinematics import jacobian_jets
from mjplan.projection import weight_factor
from mjplan.robot import Robot
from mjplan.tasks import TaskSpace

FloatArray = NDArray[np.float64]


class PoleError(MjplanError):
    """Requested poles that no stable compensator has (on or outside the unit circle)."""


# ------------------------------------------------------------------------ pole placement
def integrator_chain(order: int, period: float) -> tuple[FloatArray, FloatArray]:
    """Return ``(A, B)`` of a discrete chain of ``order`` integrators driven by jerk.

    For order 3 this is eq. 6.2.1 / 6.2.5 (state: position, velocity, acceleration); for
    order 2, eq. 6.2.8 (state: velocity, acceleration).
    """
    A = np.eye(order)
    B = np.zeros(order)
    for i in range(order):
        for j in range(i + 1, order):
            A[i, j] = period ** (j - i) / _fact(j - i)
        B[i] = period ** (order - i) / _fact(order - i)
    return A, B


def _fact(k: int) -> float:
    return float(np.prod(np.arange(1, k + 1)))


def _check_poles(poles: Sequence[complex], count: int, what: str) -> tuple[complex, ...]:
    ps = tuple(complex(p) for p in poles)
    if len(ps) != count:
        raise PoleError(f"{what}: need {count} poles, got {len(ps)} ({list(ps)})")
    for p in ps:
        if not np.isfinite(p) or abs(p) >= 1.0:
            raise PoleError(
                f"{what}: pole {p} is on or outside the unit circle (|p| = {abs(p):.4g}); a "
                "stable discrete compensator needs every pole strictly inside, |p| < 1"
            )
    coeffs = np.poly(ps)
    if np.max(np.abs(coeffs.imag)) > 1e-9:
        raise PoleError(f"{what}: complex poles {list(ps)} must come in conjugate pairs")
    return ps


def place_poles(A: FloatArray, B: FloatArray, poles: Sequence[complex]) -> FloatArray:
    """Return ``K`` such that ``A + B K`` has the given poles (Ackermann's formula).

    Ackermann's formula handles repeated poles (dead-beat), which a single-input system
    needs and general-purpose pole placement refuses.

    Args:
        A: State matrix, shape (k, k).
        B: Input vector, shape (k,).
        poles: The k closed-loop poles.
    """
    k = A.shape[0]
    coeffs = np.real(np.poly(poles))  # z^k + c1 z^(k-1) + ... + ck
    phi = np.zeros_like(A)
    Ap = np.eye(k)
    for c in coeffs[::-1]:
        phi += c * Ap
        Ap = Ap @ A
    ctrb = np.column_stack([np.linalg.matrix_power(A, i) @ B for i in range(k)])
    last = np.linalg.solve(ctrb.T, np.eye(k)[-1])  # e_k^T C^-1
    return -(last @ phi)


def delayed_loop_radius(gains: CompensatorGains, delay: int) -> float:
    """The largest closed-loop pole's modulus of the task loop with a delayed reading.

    Along each task direction the correction's task value ``y`` is the integrator chain
    the gains were placed on, fed back with the position error read ``delay`` periods
    late (``e_p`` of period k - d) and its rates from the correction itself (of period
    k), as :meth:`Compensator.update` does without the Smith predictor. The placed poles
    hold at delay 0 only; a modulus of 1 or more is an unstable loop (dead-beat gains: 0.85
    at a delay of 1, 0.99 at 2, 1.04 at 3).

    Args:
        gains: The gains placed.
        delay: Sensor delay [periods], >= 0.
    """
    A, B = integrator_chain(3, gains.period)
    kxp, kxv, kxa = gains.task
    size = 3 + delay
    M = np.zeros((size, size))  # state: y, y', y'' at k, then y at k-1 .. k-d
    M[:3, :3] = A + np.outer(B, [0.0 if delay else kxp, kxv, kxa])
    if delay:
        M[:3, size - 1] += B * kxp
        M[3, 0] = 1.0
        for i in range(4, size):
            M[i, i - 1] = 1.0
    return float(np.max(np.abs(np.linalg.eigvals(M))))


def self_motion_poles(
    period: float, omega_n: float | None = None, zeta: float = 0.7
) -> tuple[complex, complex]:
    """Return the discrete poles ``exp(s T)`` of a second-order mode.

    Args:
        period: T [s].
        omega_n: Natural frequency [rad/s]; default pi / (100 T) (section 6.3).
        zeta: Damping ratio, 0 < zeta < 1.
    """
    if omega_n is None:
        omega_n = np.pi / (100 * period)
    if not (omega_n > 0 and np.isfinite(omega_n)):
        raise PoleError(f"self-motion omega_n must be > 0 rad/s; got {omega_n}")
    if not 0 < zeta < 1:
        raise PoleError(f"self-motion damping ratio zeta must be in (0, 1); got {zeta}")
    s = complex(-zeta * omega_n, omega_n * np.sqrt(1 - zeta**2))
    z = np.exp(s * period)
    return complex(z), complex(np.conj(z))


@dataclass(frozen=True)
class CompensatorGains:
    """Feedback gains of Algorithm 6.1 and the poles they place.

    Attributes:
        period: T [s].
        task: ``(K_xp, K_xv, K_xa)`` [1/s^3, 1/s^2, 1/s].
        self_motion: ``(K_v, K_a)`` [1/s^2, 1/s].
        task_poles: Closed-loop poles of the task-space error (eq. 6.2.6).
        self_motion_poles: Closed-loop poles of the self-motion (eq. 6.2.8).
    """

    period: float
    task: FloatArray
    self_motion: FloatArray
    task_poles: tuple[complex, ...]
    self_motion_poles: tuple[complex, ...]


def compensator_gains(
    period: float,
    task_poles: Sequence[complex] = (0.0, 0.0, 0.0),
    self_motion: Sequence[complex] | None = None,
) -> CompensatorGains:
    """Place the compensator's poles.

    Args:
        period: T [s].
        task_poles: Three poles of the task-space error dynamics; default all at zero.
        self_motion: Two poles of the self-motion dynamics; default
            :func:`self_motion_poles` (omega_n = pi/(100 T), zeta = 0.7).

    Raises:
        PoleError: A pole on or outside the unit circle, a complex pole without its
            conjugate, or the wrong number of poles.
    """
    if not (period > 0 and np.isfinite(period)):
        raise PoleError(f"period must be > 0 s; got {period}")
    tp = _check_poles(task_poles, 3, "task-space poles")
    sp = _check_poles(
        self_motion if self_motion is not None else self_motion_poles(period),
        2,
        "self-motion poles",
    )
    A3, B3 = integrator_chain(3, period)
    A2, B2 = integrator_chain(2, period)
    return CompensatorGains(
        period=period,
        task=place_poles(A3, B3, tp),
        self_motion=place_poles(A2, B2, sp),
        task_poles=tp,
        self_motion_poles=sp,
    )


# ------------------------------------------------------------------------ the plan's side
@dataclass(frozen=True)
class PlanReference:
    """What the compensator needs from the plan at every sample, computed ahead.

    Everything here depends on the plan only, not on the correction, so it is computed
    once, batched; at run time a period costs a few small products.

    Attributes:
        q: Planned joints, shape (N, n).
        x: Nominal forward kinematics f(q) of the plan, shape (N, len(value_names)).
        J: Task Jacobian and its first two time derivatives along the plan,
            shape (N, 3, m, n).
        pinv: Q-weighted pseudo-inverse of J, shape (N, n, m).
        null: Null-space projector ``I - J^+ J``, shape (N, n, n).
    """

    q: FloatArray
    x: FloatArray
    J: FloatArray
    pinv: FloatArray
    null: FloatArray


def sample_derivatives(q: ArrayLike, period: float) -> tuple[FloatArray, FloatArray]:
    """Return velocity and acceleration of joint samples by central differences.

    Second-order accurate inside, second-order one-sided at the ends.
    """
    qq = np.asarray(q, dtype=float)
    if qq.ndim != 2 or qq.shape[0] < 4:
        raise ShapeError(f"need at least 4 joint samples of shape (N, n); got {qq.shape}")
    qd = np.gradient(qq, period, axis=0, edge_order=2)
    qdd = np.empty_like(qq)
    qdd[1:-1] = (qq[2:] - 2 * qq[1:-1] + qq[:-2]) / period**2
    qdd[0] = (2 * qq[0] - 5 * qq[1] + 4 * qq[2] - qq[3]) / period**2
    qdd[-1] = (2 * qq[-1] - 5 * qq[-2] + 4 * qq[-3] - qq[-4]) / period**2
    return qd, qdd


def plan_reference(
    robot: Robot,
    task: TaskSpace,
    q: ArrayLike,
    period: float,
    Q: ArrayLike | None = None,
    chunk: int = 2000,
) -> PlanReference:
    """Compute :class:`PlanReference` for joint samples ``q`` at period ``period``.

    Args:
        robot: The nominal robot the plan was made for.
        task: The task space.
        q: Planned joint samples, shape (N, n) [rad or m].
        period: T [s].
        Q: Joint weight of the pseudo-inverse (as the nominal planner's); default identity.
        chunk: Samples per batch (bounds the memory of the jets).
    """
    qq = np.asarray(q, dtype=float)
    if qq.ndim != 2 or qq.shape[1] != robot.nq:
        raise ShapeError(f"plan samples must have shape (N, {robot.nq}); got {qq.shape}")
    qd, qdd = sample_derivatives(qq, period)
    N, n = qq.shape
    L = weight_factor(Q, n)
    Linv_t = np.linalg.inv(L).T
    J = np.empty((N, 3, task.m, n))
    x = np.empty((N, len(task.value_names)))
    for s in range(0, N, chunk):
        sl = slice(s, min(N, s + chunk))
        Jj = jacobian_jets(robot, task, np.stack([qq[sl], qd[sl], qdd[sl]]))
        J[sl] = np.swapaxes(Jj, 0, 1)
    # f(q) by the same forward kinematics a sensor model uses (Pinocchio), so that a robot
    # without disturbance reads exactly what the plan predicts and gets no correction
    for k in range(N):
        x[k] = task.value(robot.placement(qq[k]))
    JL = J[:, 0] @ Linv_t
    pinv = Linv_t @ np.linalg.pinv(JL, rcond=1e-12)
    null = np.eye(n) - pinv @ J[:, 0]
    return PlanReference(q=qq, x=x, J=J, pinv=pinv, null=null)


# ------------------------------------------------------------------------ the filter
class Compensator:
    """Algorithm 6.1 as a stateful discrete filter.

    Each period k, call :meth:`command` (it advances the correction with last period's
    jerk and returns the command ``q(k) + q_c``), let the robot execute it, then pass the
    sensor reading that arrived to :meth:`update`, which computes the next jerk.

    Args:
        task: The task space of the readings.
        gains: The feedback gains.
        reference: The plan's precomputed side (:func:`plan_reference`).
        delay: Sensor delay in periods (a reading passed to :meth:`update` at period k is
            of the command issued at period k - delay).
        predict: Bring delayed readings forward with a Smith predictor (recommended).
        rate_time_constant: Time constant of the disturbance-rate estimate [s], at least
            one period; None for the thesis's algorithm.

    Attributes:
        qc: Correction and its derivatives, shape (4, n): ``q_c``, ``q_c'``, ``q_c''``,
            ``q_c'''`` (the jerk that the next :meth:`command` applies).
        error: The last task error :math:`e_p` computed by :meth:`update`.
        rate: The current disturbance-rate estimate (zero without the estimate).
    """

    def __init__(
        self,
        task: TaskSpace,
        gains: CompensatorGains,
        reference: PlanReference,
        *,
        delay: int = 0,
        predict: bool = True,
        rate_time_constant: float | None = None,
    ) -> None:
        self.task, self.gains, self.ref = task, gains, reference
        self.delay, self.predict = int(delay), bool(predict)
        if rate_time_constant is not None and not rate_time_constant >= gains.period:
            raise PoleError(
                f"rate_time_constant must be at least one period ({gains.period} s) or None; "
                f"got {rate_time_constant}"
            )
        self._alpha = 0.0 if rate_time_constant is None else gains.period / rate_time_constant
        n = reference.q.shape[1]
        self.qc = np.zeros((4, n))
        self.error = np.zeros(task.m)
        self.rate = np.zeros(task.m)
        self.k = -1
        self._started = False
        self._residual: FloatArray | None = None
        self._history: deque[FloatArray] = deque()

    def reset(self, state: ArrayLike | None = None, rate: ArrayLike | None = None) -> None:
        """Restart before sample 0.

        Args:
            state: The correction and its derivatives at sample 0, shape (4, n) or just
                ``q_c`` (n,) at rest; default zero.
            rate: Initial estimate of the disturbance rate (see the class), shape (m,).
        """
        self.rate = np.zeros(self.task.m) if rate is None else np.asarray(rate, dtype=float)
        self._residual = None
        n = self.ref.q.shape[1]
        self.qc = np.zeros((4, n))
        if state is not None:
            st = np.asarray(state, dtype=float)
            if st.shape == (n,):
                self.qc[0] = st
            elif st.shape == (4, n):
                self.qc[:] = st
            else:
                raise ShapeError(
                    f"compensator state must have shape ({n},) or (4, {n}); got {st.shape}"
                )
        self._started = False
        self.k = -1
        self._history.clear()

    def command(self) -> FloatArray:
        """Advance to the next sample and return its command ``q(k) + q_c(k)``.

        The first call returns sample 0 with the state given to :meth:`reset`.
        """
        T = self.gains.period
        if self._started:
            c, cd, cdd, u = self.qc
            self.qc[0] = c + T * cd + T**2 / 2 * cdd + T**3 / 6 * u
            self.qc[1] = cd + T * cdd + T**2 / 2 * u
            self.qc[2] = cdd + T * u
        self._started = True
        self.k += 1
        if self.k >= self.ref.q.shape[0]:
            raise IndexError(f"the plan has {self.ref.q.shape[0]} samples; it has run out")
        self._history.append(self.ref.J[self.k, 0] @ self.qc[0])
        if len(self._history) > self.delay + 1:
            self._history.popleft()
        return self.ref.q[self.k] + self.qc[0]

    def update(self, x_s: ArrayLike) -> FloatArray:
        """Take the sensor reading that arrived this period; return the next jerk ``q_c'''``.

        Args:
            x_s: The measured tool task value, of the command issued ``delay`` periods ago
                (of the first command while fewer have been issued).
        """
        k, ref = self.k, self.ref
        km = max(0, k - self.delay)
        e = self.task.error(ref.x[km], x_s)  # f(q)^-1 (x) x_s, in velocity coordinates
        if self._alpha:
            # What the correction does not explain is the disturbance: its rate, low-passed.
            residual = e - self._history[0]
            if self._residual is not None:
                # d/dt (e - J q_c) = e' - J q_c' - J' q_c: add J' q_c back for e' - J q_c'
                raw = (residual - self._residual) / self.gains.period + ref.J[k, 1] @ self.qc[0]
                self.rate = self.rate + self._alpha * (raw - self.rate)
            self._residual = residual
        if self.delay and self.predict:
            e = e + self._history[-1] - self._history[0]
        self.error = e
        J, Jd, Jdd = ref.J[k]
        _, cd, cdd, _ = self.qc
        kxp, kxv, kxa = self.gains.task
        kv, ka = self.gains.self_motion
        xc = kxp * e + kxv * (J @ cd + self.rate) + kxa * (Jd @ cd + J @ cdd)
        u = ref.pinv[k] @ (xc - 2 * Jd @ cdd - Jdd @ cd) + ref.null[k] @ (kv * cd + ka * cdd)
        self.qc[3] = u
        return u
