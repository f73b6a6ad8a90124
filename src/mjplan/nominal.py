r"""The nominal planner (Algorithm 4.1) and the joint-limit penalty H of section 4.4.

A discrete-time filter at period T: from the previous command,

.. math::
    q_k = q_{k-1} + T q'_{k-1}, \quad e_k = x_k \ominus f(q_k), \quad
    q'_k = J_Q^+ (x'_k + e_k / T) + (I - J^+ J)\, h(q_k), \quad h = -K \nabla H,

with :math:`J_Q^+` the Q-weighted pseudo-inverse (:mod:`mjplan.projection`) and the
unweighted null-space projector, as Algorithm 4.1 writes them. READING-NOTES note 4: the
start velocity is :math:`q'_0 = J_Q^+ x'_0`. The sign of the error term makes the filter
pull the tool back onto the task (the printed ``x' - e/T`` uses the opposite sign for e).
With K = 0 (:math:`q'_0 = 0` in the thesis) it is the "unconstrained" planner.

What mjplan adds, so that the nominal is a motion the robot can execute:

* **The start** is found, not supplied: a pose on the first via point inside the joint
  limits, nearest the seed or the middle of each stroke (:mod:`mjplan.ik`).
* **The null-space term fades in** with a C2 smoothstep over ``ramp`` seconds. Applied in
  full from k = 0 (or from k = 1, as the printed algorithm does) a penalty that is active
  at the start makes the null-space velocity jump, an impulsive jerk in the first samples
  that no window can remove. **It fades out before a stop at rest** over the last
  ``ramp`` seconds, and there the joint velocities themselves are blended from the motion
  with the term to the task's own motion (both inside the limits): a penalty still pulling
  at the last sample leaves the joints moving under a tool at rest (0.8 mrad/s on RRRTT),
  and the robot holding its last pose steps its jerk. Scaling the term instead is not
  enough where it saturates the joints' speeds: the motion then stops within the last few
  samples.
* **Limits held at every sample.** A joint whose next step would leave its position range
  or pass its speed limit is held at that bound, and the task is solved again on the other
  joints: saturation in the null space (Flacco, De Luca and Khatib, 2012). The path and its
  time law are kept; when the free joints cannot carry the task the path is refused with
  the time, the place, the joint and the limit (:class:`~mjplan.limits.LimitError`).
* **Samples on the task.** The explicit step sits off the task by about
  :math:`T^2 |x''| / 2` (it steps with the velocity at the start of the period), 4e-5 on a
  fast, tight blend. Each written sample is the filter's state moved onto the task by one
  weighted Newton step, :math:`q_k + J_Q^+ e_k`, which the filter computes anyway
  (:math:`T q'_k` contains it), so the samples stay smooth and the filter is unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mjplan._jit import njit
from mjplan.config import MAX_SAMPLES, ConfigError
from mjplan.dense import chol, chol_apply, chol_solve, mul_bt, sym_bt
from mjplan.exceptions import MjplanError, ShapeError
from mjplan.ik import (
    REACH_TOL,
    IkResult,
    UnreachableError,
    random_configurations,
    reach,
    start_pose,
)
from mjplan.kinematics import (
    chain_state,
    kernel_constants,
    state_work,
    task_error_jacobian,
    task_kernel_args,
    task_value_jacobian,
)
from mjplan.limits import (
    JointLimits,
    LimitError,
    LimitViolation,
    motion_rates,
    stroke,
    tell_apart,
)
from mjplan.robot import Robot
from mjplan.tasks import TaskSpace
from mjplan.trajectory import TaskTrajectory

FloatArray = NDArray[np.float64]
_PLANAR_ROWS = np.array([0, 1, 5])
#: The speed limits the filter holds are this fraction below the limits, so that the
#: finite differences of the written samples (which average two commands and include the
#: Newton step onto the task) stay inside them.
SPEED_MARGIN = 1e-3

#: Nominal plans made at most to check the speed a speed-limit error names.
SPEED_CHECKS = 4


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

    def _parts(self, q: FloatArray) -> tuple[NDArray[np.intp], FloatArray, FloatArray, FloatArray]:
        idx, c, half, slope = (np.array(v) for v in zip(*self.terms(), strict=True))
        joints = idx.astype(np.intp)
        d = q[..., joints] - c
        return joints, d, np.maximum(np.abs(d) - half, 0.0), slope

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
        limits: Joint limits held at every sample (position and speed) and checked on
            the plan (acceleration and jerk); None: the robot's URDF limits.
        track_tol: Largest task error of a written sample [m or rad].
        ramp: Time over which the null-space term fades in, and out before a path's end at
            rest [s] (0: in full from the first sample to the last).
    """

    period: float
    Q: tuple[float, ...]
    gain: float = 0.0
    penalty: JointLimitPenalty | None = None
    sigma_min: float = 1e-4
    limits: JointLimits | None = None
    track_tol: float = 1e-5
    ramp: float = 0.1

    def __post_init__(self) -> None:
        if not (np.isfinite(self.period) and self.period > 0):
            raise ShapeError(f"period T = {self.period} must be > 0 [s]")
        if any(not (np.isfinite(w) and w > 0) for w in self.Q):
            raise ShapeError(f"Q = {list(self.Q)} must have finite entries > 0")
        if not np.isfinite(self.gain) or self.gain < 0:
            raise ShapeError(f"gain K = {self.gain} must be >= 0")
        if not (np.isfinite(self.track_tol) and self.track_tol > 0):
            raise ShapeError(f"track_tol = {self.track_tol} must be > 0 [m or rad]")
        if not (np.isfinite(self.ramp) and self.ramp >= 0):
            raise ShapeError(f"ramp = {self.ramp} must be >= 0 [s]")

    def limits_of(self, robot: Robot) -> JointLimits:
        """The limits in force for ``robot``: the configured ones, or its URDF's."""
        return self.limits if self.limits is not None else JointLimits.of_robot(robot)


@dataclass(frozen=True)
class NominalTrajectory:
    """The nominal joint trajectory, one sample per period.

    Attributes:
        t: Sample times [s], shape (N,).
        q: Joint positions, shape (N, n) [rad or m]: the filter's state moved onto the task.
        qd: Joint velocity commands of the filter, shape (N, n).
        x: Desired task values at the samples, shape (N, len(value_names)).
        tracking_error: Largest task error norm of the written samples ``q`` [m or rad].
        q_start: The start pose.
        filter_error: Largest task error norm of the filter's own state (before each
            sample is moved onto the task), the T^2 |x''| / 2 of the explicit step.
        saturated: Samples at which a joint was held at a position or speed limit.
        errors: Task error norm of each written sample [m or rad], shape (N,), or None:
            a plan that keeps most samples reuses them (``tracking_error`` is their max).
        xd: The task's velocity, acceleration and jerk at the samples, shape (3, N, m), as
            :meth:`TaskTrajectory.sample` gives them, or None: the windows take theirs
            from here instead of sampling the trajectory again (a pose trajectory's
            samples cost a pose window about a tenth of its time).
        starts_tried: The start poses the nominal was planned from, this one last: 1 for
            the preferred start (:func:`plan_nominal_from_a_start`).
    """

    t: FloatArray
    q: FloatArray
    qd: FloatArray
    x: FloatArray
    tracking_error: float
    q_start: FloatArray
    filter_error: float = 0.0
    saturated: int = 0
    errors: FloatArray | None = None
    xd: FloatArray | None = None
    starts_tried: int = 1


class TrackingError(MjplanError):
    """The written samples leave the task by more than the tracking tolerance.

    Attributes:
        time: Time of the worst sample [s]. error: Its task error norm [m or rad].
        sigma_min: Smallest singular value of the task Jacobian there.
    """

    def __init__(self, message: str, time: float, error: float, sigma_min: float) -> None:
        super().__init__(message)
        self.time = time
        self.error = error
        self.sigma_min = sigma_min


def sample_count(duration: float, period: float) -> int:
    """Return the number of samples of a trajectory at period T, refusing too many.

    Args:
        duration: Trajectory duration [s].
        period: T [s].

    Raises:
        ConfigError: Fewer than 5 samples (the five-point jerk needs them) or more than
            :data:`~mjplan.config.MAX_SAMPLES`, naming ``planner.period``.
    """
    ratio = duration / period  # a float first: an absurd ratio must not overflow an int
    if not (np.isfinite(ratio) and ratio + 1 <= MAX_SAMPLES):
        raise ConfigError(
            f"planner.period = {period:g} s over the {duration:.6g} s trajectory gives "
            f"{ratio:.3g} samples; at most {MAX_SAMPLES:,} are allowed: raise planner.period "
            "or shorten the trajectory (trajectory.speeds)"
        )
    n = int(np.floor(ratio + 1e-9)) + 1
    if n < 5:
        raise ConfigError(
            f"planner.period = {period:g} s over the {duration:.6g} s trajectory gives {n} "
            "samples; the jerk measure needs at least 5: lower planner.period or "
            "trajectory.speeds"
        )
    return n


def sample_times(duration: float, period: float) -> FloatArray:
    """Return the sample times ``k T`` for ``k = 0..floor(duration / T)`` [s].

    Raises:
        ConfigError: Too few or too many samples (:func:`sample_count`).
    """
    return np.arange(sample_count(duration, period), dtype=float) * period


def preference(
    robot: Robot, settings: NominalSettings, seed: ArrayLike | None
) -> tuple[FloatArray, FloatArray]:
    """The preferred start pose and the weights of the distance to it.

    The target is the seed when one is given; otherwise the middle of each stroke, or of
    the penalty's dead zone for the joints it acts on. Distances are measured in units of
    each joint's half-stroke (of the dead zone's width for penalty joints; pi for a joint
    without limits), so no joint's units or weight dominate: the jerk weight Q would let
    the light joints wander by whole turns to spare the heavy ones a fraction of one.

    Returns:
        ``(q_pref, weights)``, both shape (n,).
    """
    lim = settings.limits_of(robot)
    centre, half = stroke(lim.lower, lim.upper, unbounded=np.pi)
    if settings.penalty is not None and settings.gain > 0:
        for i, c, dead, _ in settings.penalty.terms():
            centre[i], half[i] = c, 2.0 * dead
    target = robot.check_q(seed, "seed") if seed is not None else centre
    return target, 1.0 / half**2


def find_start(
    robot: Robot,
    task: TaskSpace,
    x0: ArrayLike,
    settings: NominalSettings,
    seed: ArrayLike | None = None,
    guesses: tuple[ArrayLike, ...] = (),
) -> FloatArray:
    """A start pose on the task value ``x0`` inside the limits, near the preferred pose.

    A seed that is already on ``x0`` inside the limits is the start itself.

    Raises:
        UnreachableError: No pose inside the limits reaches ``x0``; the message names the
            smallest residual and the joints pinned at their limits.
    """
    lim = settings.limits_of(robot)
    x = task.check_value(x0, "first via point")
    if seed is not None:
        q = robot.check_q(seed, "seed")
        inside = bool(np.all(q >= lim.lower) and np.all(q <= lim.upper))
        if inside and np.linalg.norm(task.error(task.value(robot.placement(q)), x)) <= REACH_TOL:
            return q
    q_pref, weights = preference(robot, settings, seed)
    # A seed asks for the pose nearest to it along the way the projection of Algorithm 3.3
    # would go, not for a better one on the far side of the manifold: polish only the pose
    # reached from it. The middle of the strokes can be a stationary point of the distance
    # (a stretched arm), so from there a few reached poses are polished.
    res = start_pose(
        robot,
        task,
        x,
        lim.lower,
        lim.upper,
        q_pref,
        weights,
        guesses,
        polish_starts=1 if seed is not None else 4,
    )
    if not res.reached:
        raise unreachable(robot, 0, x, res)
    return res.q


def unreachable(robot: Robot, index: int, x: FloatArray, res: IkResult) -> UnreachableError:
    """The error for a via point that no pose inside the limits reaches."""
    pinned = tuple(robot.joint_names[i] for i in res.pinned)
    return UnreachableError(
        f"via point {index} {np.round(x, 6).tolist()} is out of reach of robot "
        f"{robot.name!r} within its joint limits: the closest of {res.starts} starts leaves "
        f"a task error of {res.residual:.3e}"
        + (f" with {list(pinned)} at their limits" if pinned else "")
        + "; move the via point"
        + (
            ", widen those joints' ranges (limits.position only narrows the URDF's; the "
            "URDF's own limits bound it)"
            if pinned
            else ""
        )
        + ", or give planner.seed a pose that reaches it (a singular pose is hard to find)",
        index=index,
        residual=res.residual,
        pinned=pinned,
    )


#: Other start poses on the first via point the nominal is planned from when it cannot
#: follow the path from the preferred one (and no ``planner.seed`` names that).
OTHER_STARTS = 6

#: Two starts closer than this (the preference's distance: in half-strokes, a whole turn
#: of a continuous joint none) are one: poses of one branch a few tenths of a radian apart.
_SAME_START = 0.25


def other_starts(
    robot: Robot,
    task: TaskSpace,
    x0: ArrayLike,
    settings: NominalSettings,
    first: FloatArray,
    count: int = OTHER_STARTS,
) -> list[FloatArray]:
    """Up to ``count`` more poses on the first via point inside the limits, unlike ``first``.

    Each is reached by the bounded solver from a seeded random pose (the same ones each
    run), not drawn toward the preferred pose (which would bring most back to ``first``);
    they come nearest the preferred pose first, and poses within :data:`_SAME_START` of
    ``first`` or of one another count once (the nearest of them stands for them).
    """
    lim = settings.limits_of(robot)
    x = task.check_value(x0, "first via point")
    q_pref, weights = preference(robot, settings, None)
    turn = np.array(robot.continuous) & ~np.isfinite(lim.lower) & ~np.isfinite(lim.upper)

    def apart(a: FloatArray, b: FloatArray) -> float:
        d = a - b
        d[turn] = (d[turn] + np.pi) % (2.0 * np.pi) - np.pi  # a whole turn is the same pose
        return float(np.sqrt(weights @ d**2))

    rng = np.random.default_rng(0)
    reached = [
        res.q
        for q0 in random_configurations(lim.lower, lim.upper, 4 * count, rng)
        if (res := reach(robot, task, x, lim.lower, lim.upper, [q0], random_starts=0)).reached
    ]
    reached.sort(key=lambda q: apart(q, q_pref))  # nearest first, so it stands for its kind
    found: list[FloatArray] = []
    for q in reached:
        if all(apart(q, f) >= _SAME_START for f in [first, *found]):
            found.append(q)
    return found[:count]


def plan_nominal_from_a_start(
    robot: Robot,
    task: TaskSpace,
    trajectory: TaskTrajectory,
    settings: NominalSettings,
    start: FloatArray,
    *,
    check_hint: bool = True,
) -> NominalTrajectory:
    """:func:`plan_nominal` from ``start``, else from :func:`other_starts`, the first that plans.

    The preferred start is a guess (the middle of the strokes): from it a joint can drift
    to a limit the path then needs it past, where another pose on the same via point
    plans (a sweep's gantry and kinova paths, refused until ``planner.seed`` named one).
    Only when none plans is the preferred start's error raised, its hint checked; it says
    how many other starts were tried.

    Raises:
        LimitError, SingularityError, TrackingError: As :func:`plan_nominal`, from
            ``start``, when no other start plans either.
    """
    try:
        return plan_nominal(
            robot, task, trajectory, None, settings, q_start=start, check_hint=False
        )
    except (LimitError, SingularityError, TrackingError) as e:
        first: MjplanError = e
    others = other_starts(robot, task, trajectory.via[0], settings, start)
    for k, q0 in enumerate(others):
        try:  # only whether it plans: no hint is worked out for an error thrown away
            nominal = plan_nominal(
                robot, task, trajectory, None, settings, q_start=q0, check_hint=False,
                explain=False,
            )  # fmt: skip
        except MjplanError:
            continue
        return replace(nominal, starts_tried=k + 2)
    speed_limited = np.isfinite(settings.limits_of(robot).velocity).any()
    if check_hint and isinstance(first, LimitError) and speed_limited:  # as plan_nominal would
        first = _checked_speed(robot, task, trajectory, settings, start, first)
    if others:
        first.args = (
            f"{first.args[0]}; planned from {len(others)} other start poses on via point 0 "
            "too, it fails from each",
        )
    raise first


def plan_nominal(
    robot: Robot,
    task: TaskSpace,
    trajectory: TaskTrajectory,
    q_seed: ArrayLike | None,
    settings: NominalSettings,
    *,
    q_start: ArrayLike | None = None,
    check_hint: bool = True,
    explain: bool = True,
) -> NominalTrajectory:
    """Run Algorithm 4.1 along a task trajectory, inside the joint limits.

    Beyond the printed algorithm (see the module docstring):

    * the start is a pose on the first via point inside the limits (:func:`find_start`);
    * the null-space term fades in over ``settings.ramp`` (no impulse at the start), and
      out over the last ``settings.ramp`` of a path that ends at rest;
    * a joint whose next step would leave its position range or pass its speed limit is
      held at that bound and the task is shared among the other joints (saturation in the
      null space); when they cannot carry it, :class:`~mjplan.limits.LimitError`;
    * each written sample is the filter's state moved onto the task by one weighted Newton
      step (the explicit step alone sits off the task by about T^2 |x''| / 2).

    Args:
        robot: The robot.
        task: The task space (must be the trajectory's).
        trajectory: The task trajectory.
        q_seed: Preferred start pose, or None (see :func:`preference`).
        settings: Period, weight, gain, penalty, limits and tolerances.
        q_start: A start pose already found (on the first via point, inside the limits);
            skips the search.
        check_hint: Check the speed a speed-limit error names by planning again at it
            (:func:`_checked_speed`, at most :data:`SPEED_CHECKS` times); False: the
            estimate alone.
        explain: Sharpen a speed-limit error's estimate with a run without speed limits
            (:func:`_segment_speed`); False: the failing sample's estimate, for an error
            that is only asked whether it happens.

    Returns:
        The nominal trajectory.

    Raises:
        ShapeError: Q has the wrong length.
        UnreachableError: No pose inside the limits reaches the first via point.
        LimitError: The path cannot be followed within the position or speed limits; the
            message names the time, the place on the path, the joint and the limit, and
            for a speed limit a tool speed at which that place fits, checked.
        SingularityError: The task Jacobian's smallest singular value falls below
            ``settings.sigma_min``; the message names the time and the value.
        TrackingError: A written sample is off the task by more than ``settings.track_tol``.
    """
    n = robot.nq
    if len(settings.Q) != n:
        raise ShapeError(
            f"Q has {len(settings.Q)} entries; robot {robot.name!r} has {n} joints "
            f"{robot.joint_names}"
        )
    task.require_redundancy(n)
    T = settings.period
    t = sample_times(trajectory.duration, T)
    ref = trajectory.sample(t)
    if q_start is None:
        start = find_start(robot, task, ref.value[0], settings, q_seed)
    else:
        start = robot.check_q(q_start, "q_start")
    limits = settings.limits_of(robot)

    N = t.size
    xd_ref = np.ascontiguousarray(ref.xd[0])
    w_inv = 1.0 / np.array(settings.Q)  # W = Q^-1: J_Q^+ = W J^T (J W J^T)^-1
    lo, hi = limits.lower, limits.upper
    vmax = limits.velocity * (1.0 - SPEED_MARGIN)
    status, failed, saturated, qs, qds, Js, Es = _run_filter(
        robot, task, settings, trajectory, start, ref.value, xd_ref, w_inv, limits, vmax
    )
    if status == 2:
        k = failed
        rhs = np.stack((xd_ref[k] + (Es[k] / T if k else 0.0), Es[k]), axis=1)
        q = qs[k]
        ub = np.minimum(vmax, (hi - q) / T)
        lb = np.maximum(-vmax, (lo - q) / T)
        err = _limit_error(trajectory, limits, t[k], q, Js[k], w_inv, rhs, xd_ref[k], lb, ub, vmax)
        if err.fit_speed is None or not np.isfinite(limits.velocity).any() or not explain:
            # (the run without speed limits that sharpens the estimate has none)
            raise err
        sharp = _segment_speed(robot, task, trajectory, settings, start, err)
        if check_hint and isinstance(sharp, LimitError):
            raise _checked_speed(robot, task, trajectory, settings, start, sharp)
        raise sharp
    # singularity check on every sample at once, after the (cheap) filter has run
    last = failed if status == 1 else N - 1
    bad = below_singular_value(Js[: last + 1], settings.sigma_min)
    if status == 1 and not bad.size:
        # J keeps its rank but J W J^T (W = Q^-1) does not: the weights, not the pose
        k = failed
        Qs = np.asarray(settings.Q, dtype=float)
        raise ConfigError(
            f"planner.Q spans {Qs.max() / Qs.min():.3g}x (from {Qs.min():.3g} to "
            f"{Qs.max():.3g}): at t = {t[k]:.4f} s the weighted task Jacobian J Q^-1 J^T "
            f"lost rank in floating point, though J's smallest singular value is "
            f"{_sigma_min(Js[k]):.3e}; keep the weights within about 1e8 of each other"
        )
    if bad.size or status == 1:
        k = int(bad[0]) if bad.size else failed
        sv = {k: _sigma_min(Js[k])}
        raise SingularityError(
            f"the trajectory drives robot {robot.name!r} into a singularity at "
            f"t = {t[k]:.4f} s ({trajectory.where(t[k])[0]}): smallest singular value of the "
            f"task Jacobian {sv[k]:.3e} < sigma_min {settings.sigma_min:.1e}; move the path "
            "away from the workspace boundary there",
            time=float(t[k]),
            sigma_min=float(sv[k]),
        )
    # the Newton step can push a joint resting on a limit past it by round-off
    np.clip(qs, lo, hi, out=qs)
    errors = tracking_errors(robot, task, qs, ref.value)
    worst = int(np.argmax(errors))
    if errors[worst] > settings.track_tol:
        sv = {worst: _sigma_min(Js[worst])}
        raise TrackingError(
            f"the tool leaves the path by {errors[worst]:.3e} at t = {t[worst]:.4f} s "
            f"({trajectory.where(t[worst])[0]}), more than planner.track_tol = "
            f"{settings.track_tol:.1e}; the task Jacobian's smallest singular value there is "
            f"{sv[worst]:.3e}: the path passes near a singularity (move it away from the "
            "workspace boundary, or slow down there)",
            time=float(t[worst]),
            error=float(errors[worst]),
            sigma_min=float(sv[worst]),
        )
    return NominalTrajectory(
        t=t,
        q=qs,
        qd=qds,
        x=ref.value,
        tracking_error=float(errors[worst]),
        q_start=start,
        filter_error=float(np.sqrt((Es * Es).sum(axis=1).max())),
        saturated=saturated,
        errors=errors,
        xd=ref.xd,
    )


def _run_filter(
    robot: Robot,
    task: TaskSpace,
    settings: NominalSettings,
    trajectory: TaskTrajectory,
    start: FloatArray,
    x_ref: FloatArray,
    xd_ref: FloatArray,
    w_inv: FloatArray,
    limits: JointLimits,
    vmax: FloatArray,
) -> tuple[int, int, int, FloatArray, FloatArray, FloatArray, FloatArray]:
    """Run :func:`_filter` over the samples of ``x_ref``; its status and what it wrote.

    Returns:
        ``(status, k, saturated, qs, qds, Js, Es)``: see :func:`_filter`.
    """
    n, m, N = robot.nq, task.m, x_ref.shape[0]
    K = settings.gain
    penalty = settings.penalty if K > 0 else None
    terms = penalty.terms() if penalty is not None else ()
    qs = np.empty((N, n))
    qds = np.empty((N, n))
    Js = np.zeros((N, m, n))
    Es = np.zeros((N, m))
    kind, chart, tool_axis = task_kernel_args(task)
    status, failed, saturated = _filter(
        kind,
        start.astype(float),
        np.ascontiguousarray(x_ref),
        xd_ref,
        settings.period,
        w_inv,
        limits.lower,
        limits.upper,
        vmax,
        np.array([tm[0] for tm in terms], dtype=np.int64),
        np.array([tm[1] for tm in terms], dtype=float),
        np.array([tm[2] for tm in terms], dtype=float),
        np.array([-K * tm[3] for tm in terms], dtype=float),
        settings.ramp / settings.period,
        bool(trajectory.end_at_rest),
        chart,
        tool_axis,
        kernel_constants(robot),
        qs,
        qds,
        Js,
        Es,
    )
    return status, failed, saturated, qs, qds, Js, Es


def load_kernels(
    robot: Robot, task: TaskSpace, trajectory: TaskTrajectory, settings: NominalSettings
) -> None:
    """Load the nominal's compiled kernels into this process: numba, and each from its cache.

    The trajectory's sampling (:func:`~mjplan.trajectory._horner`), the filter and the
    chain's jets (the tracking check), each run once on one sample with the argument types
    :func:`plan_nominal` gives them. Once per process: about 0.15 s of a fresh one (numba's
    import alone is most of it), which a plan otherwise pays inside its first nominal.
    """
    ref = trajectory.sample(np.zeros(1))
    limits = settings.limits_of(robot)
    q = np.clip(np.zeros(robot.nq), limits.lower, limits.upper)
    _run_filter(
        robot, task, settings, trajectory, q, ref.value, np.ascontiguousarray(ref.xd[0]),
        1.0 / np.array(settings.Q), limits, limits.velocity * (1.0 - SPEED_MARGIN),
    )  # fmt: skip
    tracking_errors(robot, task, q[None], ref.value)


def _sigma_min(J: FloatArray) -> float:
    return float(np.linalg.svd(J, compute_uv=False)[-1])


def below_singular_value(Js: FloatArray, floor: float) -> NDArray[np.intp]:
    """Indices of the Jacobians (B, m, n) whose smallest singular value is below ``floor``.

    With ``A = J J^T`` and its eigenvalues l_1 <= ... <= l_m, the arithmetic-geometric mean
    inequality gives ``l_1 >= det A / (tr A / (m - 1))^(m - 1)``: a bound from a
    determinant and a trace, which clears almost every sample; only those it does not clear
    get their eigenvalues computed.
    """
    A = Js @ np.swapaxes(Js, 1, 2)
    m = A.shape[1]
    if m == 1:
        return np.flatnonzero(np.sqrt(A[:, 0, 0]) < floor)
    tr = np.trace(A, axis1=1, axis2=2)
    bound = np.linalg.det(A) / np.maximum(tr / (m - 1), 1e-300) ** (m - 1)
    suspect = np.flatnonzero(~(bound >= floor * floor))
    if not suspect.size:
        return suspect
    smallest = np.sqrt(np.maximum(np.linalg.eigvalsh(A[suspect])[:, 0], 0.0))
    return suspect[smallest < floor]


def tracking_errors(robot: Robot, task: TaskSpace, q: FloatArray, x: FloatArray) -> FloatArray:
    """How far each sample's tool is from the task (:meth:`TaskSpace.deviation`).

    Forward kinematics against the desired values: the task error norm [m or rad], with
    an axis's direction error as an angle.

    Args:
        robot: The robot.
        task: The task space.
        q: Joint samples, shape (N, n).
        x: Desired task values, shape (N, len(value_names)).
    """
    out = np.empty(q.shape[0])
    for a in range(0, q.shape[0], 4096):  # batched jets; blocks bound the memory
        value, _ = task_value_jacobian(robot, task, q[a : a + 4096])
        out[a : a + 4096] = task.deviation(value, x[a : a + 4096])
    return out


def _limit_error(
    trajectory: TaskTrajectory,
    limits: JointLimits,
    time: float,
    q: FloatArray,
    J: FloatArray,
    w_inv: FloatArray,
    rhs: FloatArray,
    xd_path: FloatArray,
    lb: FloatArray,
    ub: FloatArray,
    vmax: FloatArray,
) -> LimitError:
    """Say which limit stops the path at this sample and what speed would fit.

    ``lb``, ``ub``: the step's velocity bounds, the speed bounds ``vmax`` the filter holds
    tightened by each joint's position limit within the step.
    """
    place, segments = trajectory.where(time)
    # the fraction of the path's velocity (the feed-forward term) that fits within the
    # bounds, by bisection: speed limits scale with it, position limits do not
    lo_s, hi_s = 0.0, 1.0
    feed = rhs.copy()
    feedback = rhs[:, 0] - xd_path
    for _ in range(30):
        mid = 0.5 * (lo_s + hi_s)
        feed[:, 0] = mid * xd_path + feedback
        trial_qd, trial_corr = np.zeros(J.shape[1]), np.zeros(J.shape[1])
        no_h = np.zeros(J.shape[1])
        if _saturate(J, w_inv, feed, no_h, False, lb, ub, trial_qd, trial_corr):
            lo_s = mid
        else:
            hi_s = mid
    at_position = (np.isfinite(limits.upper) & (q >= limits.upper - 1e-9)) | (
        np.isfinite(limits.lower) & (q <= limits.lower + 1e-9)
    )
    # what each joint would need with those held at a position limit standing still and the
    # others carrying the task (weighted minimum norm): the need of the joints that block.
    # Without holding them it names a joint well inside its limit (a random gantry path
    # said 0.07 rad/s against 3.2, where elbow_joint needed 6.3 against 3.15). A joint whose
    # need would carry it past a position limit within this step is held too, one at a
    # time as the saturation holds them (a stage 4e-5 m from its stroke end, named as
    # needing 0.26 m/s against 0.5, could move 0.04 m/s)
    for _ in range(q.size):
        Jw = J * (w_inv * ~at_position)
        need = Jw.T @ np.linalg.lstsq(Jw @ J.T, rhs[:, 0], rcond=None)[0]
        bound = np.where(need > 0.0, ub, lb)  # the bound in the direction of the need
        over = np.where(
            ~at_position & (np.abs(bound) < vmax), np.abs(need) - np.abs(bound), -np.inf
        )
        if not over.max() > 0.0:
            break
        at_position[int(np.argmax(over))] = True
    ratio = np.abs(need) / np.where(np.isfinite(limits.velocity), limits.velocity, np.inf)
    held = [limits.names[i] for i in np.flatnonzero(at_position)]
    if lo_s <= 0.0:  # not even a standing path fits: the position limits block it
        j = int(np.flatnonzero(at_position)[0]) if at_position.any() else int(np.argmax(ratio))
        bound = (
            limits.upper[j]
            if q[j] >= 0.5 * (limits.lower[j] + limits.upper[j])
            else (limits.lower[j])
        )
        v = LimitViolation("position", j, limits.names[j], -1, float(q[j]), float(bound), 1.0)
        return LimitError(
            f"the path cannot be followed within the joint limits at t = {time:.4f} s "
            f"({place}): {limits.names[j]} is held at its position limit "
            f"{bound:.6g} {limits.units('position', j)} and the other joints cannot carry the "
            "task there; no speed helps: move the path, choose another start "
            "(planner.seed), or keep the joint away with a penalty (planner.gain, "
            "planner.penalty)",
            v,
            time,
            None,
        )
    # the joint that most needs more speed, among those not held at a position limit
    j = int(np.argmax(np.where(at_position, -np.inf, ratio)))
    speeds = trajectory.speeds
    now = max(float(speeds[s]) for s in segments) if speeds is not None else 1.0
    v = LimitViolation(
        "velocity",
        j,
        limits.names[j],
        -1,
        float(need[j]),
        float(limits.velocity[j]),
        float(ratio[j]),
    )
    return _speed_error(trajectory, limits, v, time, now, now * lo_s, tuple(held))


def _speed_error(
    trajectory: TaskTrajectory,
    limits: JointLimits,
    v: LimitViolation,
    time: float,
    now: float,
    fit: float | None,
    held: tuple[str, ...] = (),
    hint: str | None = None,
) -> LimitError:
    """The error for a path too fast at ``time``: with ``hint``, or the estimate ``fit``."""
    place, segments = trajectory.where(time)
    j = v.joint
    also = f" with {list(held)} held at their position limits" if held else ""
    if hint is None:
        assert fit is not None
        fit_s, now_s = tell_apart(fit, now)
        which = trajectory.speed_keys(segments, fit)
        hint = f"it would fit at about {fit_s} m/s instead of {now_s} m/s (lower {which})"
    if v.ratio > 1.0:
        what = (
            f"{v.name} would need {abs(v.value):.4g} {limits.units('velocity', j)} (limit "
            f"{v.limit:.4g}){also} and the other joints cannot take it over"
        )
    else:  # no joint's need passes its speed limit: the stroke ends within a period bind
        # (a so100 path said shoulder_lift "would need 0.01051 rad/s (limit 1)")
        what = (
            f"{also.strip() + ', ' if held else ''}the joints cannot carry the path within their "
            "speed limits and the position limits they would reach within one period"
        )
    return LimitError(
        f"the path is too fast for the joint speed limits at t = {time:.4f} s ({place}): "
        f"{what}; {hint}",
        v,
        time,
        fit,
        held,
    )


def _checked_speed(
    robot: Robot,
    task: TaskSpace,
    trajectory: TaskTrajectory,
    settings: NominalSettings,
    start: FloatArray,
    err: LimitError,
) -> LimitError:
    """``err`` with the speed it names checked: the nominal planned again at it.

    The estimate is the fraction of the path's speed the saturation carries at the failing
    sample, sharpened by a run without speed limits (:func:`_segment_speed`); where that
    run fails too, it is the failing sample's alone, and a joint that needs more speed
    with every sample makes it a step too small: a random tiago path said "it would fit at
    about 0.1766 m/s instead of 0.1767 m/s", and at 0.1766 m/s it failed the same way.
    The segments there are held to the speed and the path planned again; while it fails
    there, the next speed is the lower of that run's estimate and 0.8 of the speed tried.

    Returns:
        The error, its message saying at which speed the place fits (and ``fit_speed``
        that speed), or below which it does not; ``fit_speed`` None when none was found
        in :data:`SPEED_CHECKS` plans.
    """
    speeds = trajectory.speeds
    if speeds is None or trajectory.blend_radii is None or err.fit_speed is None:
        return err
    segments = trajectory.where(err.time)[1]
    place = trajectory.primitive_index(err.time)
    now = max(float(speeds[s]) for s in segments)
    speed = err.fit_speed
    tried: list[float] = []
    hint: str | None = None
    fit: float | None = None
    while len(tried) < SPEED_CHECKS and speed > 0.0:
        slower = trajectory.held_to(segments, speed)
        which = trajectory.speed_keys(segments, speed)
        if not slower.duration / settings.period < MAX_SAMPLES:
            hint = (
                f"it could fit only below {speed:.3g} m/s (lower {which}), where the path "
                f"takes more than {MAX_SAMPLES:,} samples of planner.period: raise the "
                "joints' speed limits instead"
            )
            break
        tried.append(speed)
        fit_s, now_s = tell_apart(speed, now)
        said = f"{fit_s} m/s instead of {now_s} m/s (lower {which}; planned again at that speed"
        try:
            plan_nominal(robot, task, slower, None, settings, q_start=start, check_hint=False)
        except MjplanError as e:
            # the same place is the same primitive: a blend past the lowered segment keeps
            # the next segment's speed, and lowering this one does not help there
            if (
                isinstance(e, LimitError)
                and e.violation.kind == "velocity"
                and slower.primitive_index(e.time) == place
            ):
                nxt = 0.8 * speed
                speed = nxt if e.fit_speed is None else min(e.fit_speed, nxt)
                continue
            hint = f"it fits there at {said}), but then {_first_clause(e)}"
        else:
            hint = f"it fits at {said}: the nominal keeps the position and speed limits)"
        fit = speed
        break
    if not tried and hint is None:
        return err
    if hint is None:
        at = ", ".join(f"{s:.3g}" for s in tried)
        which = trajectory.speed_keys(segments, tried[-1])
        hint = (
            f"it fits only below {tried[-1]:.3g} m/s (lower {which}; planned again at {at} "
            "m/s: too fast there each time)"
        )
        if err.held:  # what the slower plans suggest: the stroke ends, not the speed
            hint += (
                f"; with {list(err.held)} at their position limits the other joints may not "
                "carry the path there at any speed: move the path or choose another start "
                "(planner.seed)"
            )
    v = err.violation
    return _speed_error(
        trajectory, settings.limits_of(robot), v, err.time, now, fit, err.held, hint
    )


def _first_clause(e: MjplanError) -> str:
    """An error's message up to its hint (the first ``;``)."""
    return str(e).split("; ")[0]


def _segment_speed(
    robot: Robot,
    task: TaskSpace,
    trajectory: TaskTrajectory,
    settings: NominalSettings,
    start: FloatArray,
    err: LimitError,
) -> MjplanError:
    """Sharpen a speed-limit error with the whole segment's need, from a run without them.

    The error names the speed that fits at the failing sample; nearer a singularity the
    need keeps growing, so the path is planned again without speed limits and the largest
    ratio of speed to limit over the samples of the same segment (or blend) sets the
    estimate. When that run meets a singularity, the singularity is the error to report.
    """
    limits = settings.limits_of(robot)
    relaxed = replace(settings, limits=replace(limits, velocity=np.full(robot.nq, np.inf)))
    try:
        free = plan_nominal(robot, task, trajectory, None, relaxed, q_start=start)
    except SingularityError as e:
        return e
    except MjplanError:
        return err
    segments = trajectory.where(err.time)[1]
    on = np.array([trajectory.primitive_at(tk).segment in segments for tk in free.t])
    vel = motion_rates(free.q, settings.period)[0][on]
    ratio = np.abs(vel) / limits.velocity
    k, j = np.unravel_index(int(np.argmax(ratio)), ratio.shape)
    worst = float(ratio[k, j])
    if worst <= 1.0 or err.fit_speed is None:
        return err
    speeds = trajectory.speeds
    now = max(float(speeds[s]) for s in segments) if speeds is not None else 1.0
    v = LimitViolation(
        "velocity",
        int(j),
        limits.names[int(j)],
        -1,
        float(vel[k, j]),
        float(limits.velocity[int(j)]),
        worst,
    )
    fit = min(err.fit_speed, now / worst)
    return _speed_error(trajectory, limits, v, err.time, now, fit, err.held)


# ---------------------------------------------------------------------------- compiled
# The filter runs one small dense step per sample, tens of thousands of times: it is
# compiled (numba), with the chain kinematics of mjplan.kinematics as its forward model.
@njit
def _solve_free(
    J: FloatArray,
    w_inv: FloatArray,
    rhs: FloatArray,
    h: FloatArray,
    use_h: bool,
    free: NDArray[np.bool_],
    fixed: FloatArray,
    qd: FloatArray,
    corr: FloatArray,
) -> bool:  # pragma: no cover - compiled
    """Velocity (into qd) and Newton step (into corr) with the non-free joints at ``fixed``.

    The free joints take the least ``||q'||_Q`` velocity that carries the task
    ``rhs[:, 0]`` minus what the held joints do, plus the null-space term ``h`` projected
    onto their null space; ``corr`` solves ``rhs[:, 1]`` alone. False when the free joints
    cannot carry the task (fewer than m, or their Jacobian is singular).
    """
    m, n = J.shape
    nf = 0
    for j in range(n):
        nf += 1 if free[j] else 0
    if nf < m:
        return False
    idx = np.empty(nf, dtype=np.int64)
    a = 0
    for j in range(n):
        if free[j]:
            idx[a] = j
            a += 1
    JF = np.empty((m, nf))
    JW = np.empty((m, nf))
    for a in range(nf):
        for r in range(m):
            JF[r, a] = J[r, idx[a]]
            JW[r, a] = J[r, idx[a]] * w_inv[idx[a]]
    r2 = rhs.copy()
    for j in range(n):
        if not free[j]:
            for r in range(m):
                r2[r, 0] -= J[r, j] * fixed[j]
    ok, Y = chol_solve(mul_bt(JW, JF), r2)
    if not ok:
        return False
    for j in range(n):
        qd[j] = fixed[j]
        corr[j] = 0.0
    for a in range(nf):
        acc0 = 0.0
        acc1 = 0.0
        for r in range(m):
            acc0 += JW[r, a] * Y[r, 0]
            acc1 += JW[r, a] * Y[r, 1]
        qd[idx[a]] = acc0
        corr[idx[a]] = acc1
    if use_h:
        hF = np.empty((nf, 1))
        for a in range(nf):
            hF[a, 0] = h[idx[a]]
        ok, v = chol_solve(mul_bt(JF, JF), mul_bt(JF, hF.T))
        if not ok:
            return False
        for a in range(nf):
            back = 0.0
            for r in range(m):
                back += JF[r, a] * v[r, 0]
            qd[idx[a]] += hF[a, 0] - back
    return True


@njit
def _saturate(
    J: FloatArray,
    w_inv: FloatArray,
    rhs: FloatArray,
    h: FloatArray,
    use_h: bool,
    lb: FloatArray,
    ub: FloatArray,
    qd: FloatArray,
    corr: FloatArray,
) -> bool:  # pragma: no cover - compiled
    """Saturation in the null space: hold joints at their bounds, the others carry the task.

    The joint that passes its bound by the most is held at it and the task is solved again
    on the remaining joints, until every joint is within its bounds (Flacco, De Luca and
    Khatib's SNS, without task scaling: the path's time law is kept). False when the free
    joints can no longer carry the task.
    """
    n = J.shape[1]
    free = np.ones(n, dtype=np.bool_)
    fixed = np.zeros(n)
    for _ in range(n):
        if not _solve_free(J, w_inv, rhs, h, use_h, free, fixed, qd, corr):
            return False
        worst = 0.0
        jw = -1
        for j in range(n):
            if free[j]:
                over = max(qd[j] - ub[j], lb[j] - qd[j])
                if over > worst:
                    worst, jw = over, j
        if jw < 0:
            return True
        fixed[jw] = ub[jw] if qd[jw] > ub[jw] else lb[jw]
        free[jw] = False
    return False


@njit
def _put_row(a: FloatArray, k: int, v: FloatArray) -> None:  # pragma: no cover - compiled
    """``a[k] = v`` element by element.

    An array assignment compiles numba's shape-mismatch error path (its message
    formatting): about 1.7 s of a first run's compile.
    """
    for j in range(v.shape[0]):
        a[k, j] = v[j]


@njit
def _filter(
    kind: int,
    q0: FloatArray,
    x_ref: FloatArray,
    xd_ref: FloatArray,
    T: float,
    w_inv: FloatArray,
    lo: FloatArray,
    hi: FloatArray,
    vmax: FloatArray,
    pen_idx: NDArray[np.int64],
    pen_c: FloatArray,
    pen_half: FloatArray,
    pen_gain: FloatArray,
    ramp_steps: float,
    fade_out: bool,
    chart: FloatArray,
    tool_axis: FloatArray,
    chain: tuple[Any, ...],
    qs: FloatArray,
    qds: FloatArray,
    Js: FloatArray,
    Es: FloatArray,
) -> tuple[int, int, int]:  # pragma: no cover - compiled; tested through plan_nominal
    """Algorithm 4.1 with the fade-in, the limits and the Newton step (module docstring).

    Returns:
        ``(status, k, saturated)``: status 0 when every sample was made; 1 when J lost
        rank at sample k; 2 when the limits stopped the path at sample k (``qs[k]`` then
        holds the filter's state there, ``Js[k]`` and ``Es[k]`` its Jacobian and error).
    """
    N, m, n = Js.shape
    inv_T = 1.0 / T
    # unpacked once, and the two kernels called here: see state_work
    revolute, Rf, pf, axis, RfU, RfU2, RfI, Rf_axis, tool_R, tool_p, tool_parent, binom = chain
    qjet, R, p, Jv, Jw, cw = state_work(n)
    q = qjet[0, 0]  # the filter's state: the positions chain_state evaluates
    for j in range(n):
        q[j] = q0[j]
    zero = np.int64(0)  # not the constant 0: numba compiles a callee once per argument type
    qd = np.zeros(n)
    corr = np.zeros(n)
    h = np.zeros(n)
    rhs = np.zeros((m, 2))
    JW = np.zeros((m, n))
    A = np.zeros((m, m))
    L = np.zeros((m, m))
    Y = np.zeros((m, 2))
    Jh = np.zeros((m, 1))
    v = np.zeros((m, 1))
    ub = np.zeros(n)
    lb = np.zeros(n)
    qd_task = np.zeros(n)
    corr_task = np.zeros(n)
    saturated = 0
    for k in range(N):
        if k:
            for j in range(n):
                q[j] += T * qd[j]
        J = Js[k]
        e = Es[k]
        chain_state(
            qjet, zero, revolute, Rf, pf, axis, RfU, RfU2, RfI, Rf_axis, tool_R, tool_p,
            tool_parent, binom, cw, R, p, Jv, Jw,
        )  # fmt: skip
        task_error_jacobian(
            kind, R[0, 0], p[0, 0], Jv[0, 0], Jw[0, 0], x_ref[k], chart, tool_axis, e, J
        )
        for r in range(m):
            rhs[r, 0] = xd_ref[k, r] + (e[r] * inv_T if k else 0.0)
            rhs[r, 1] = e[r]
            for j in range(n):
                JW[r, j] = J[r, j] * w_inv[j]
        sym_bt(JW, J, A)
        if not chol(A, L):  # J lost rank: the caller names the first ill-conditioned sample
            _put_row(qs, k, q)
            return 1, k, saturated
        chol_apply(L, rhs, Y)
        for j in range(n):
            a0 = 0.0
            a1 = 0.0
            for r in range(m):
                a0 += JW[r, j] * Y[r, 0]
                a1 += JW[r, j] * Y[r, 1]
            qd[j] = a0
            corr[j] = a1  # one Newton step from the state onto the task
        # the fade-out before a stop at rest: the fraction of the null-space motion kept
        keep = 1.0
        if fade_out and ramp_steps > 0:
            u_out = (N - 1 - k) / ramp_steps
            if u_out < 1.0:
                keep = u_out * u_out * u_out * (10.0 - 15.0 * u_out + 6.0 * u_out * u_out)
                for j in range(n):  # the task's own motion, before the null-space term
                    qd_task[j] = qd[j]
                    corr_task[j] = corr[j]
        active = False
        if pen_idx.size:
            u = k / ramp_steps if ramp_steps > 0 else 1.0
            scale = 1.0 if u >= 1.0 else u * u * u * (10.0 - 15.0 * u + 6.0 * u * u)
            for a in range(pen_idx.size):
                i = pen_idx[a]
                d = q[i] - pen_c[a]
                over = abs(d) - pen_half[a]
                if over > 0.0 and scale > 0.0:
                    h[i] = scale * pen_gain[a] * over * (1.0 if d > 0 else -1.0)
                    active = True
                else:
                    h[i] = 0.0
            if active:  # inside the dead zone h = 0
                # unweighted null-space projector (I - J^+ J), as Algorithm 4.1 writes it
                for r in range(m):
                    acc = 0.0
                    for j in range(n):
                        acc += J[r, j] * h[j]
                    Jh[r, 0] = acc
                sym_bt(J, J, A)
                if not chol(A, L):
                    _put_row(qs, k, q)
                    return 1, k, saturated
                chol_apply(L, Jh, v)
                for j in range(n):
                    acc = 0.0
                    for r in range(m):
                        acc += J[r, j] * v[r, 0]
                    qd[j] += h[j] - acc
        inside = True
        for j in range(n):
            ub[j] = min(vmax[j], (hi[j] - q[j]) * inv_T)
            lb[j] = max(-vmax[j], (lo[j] - q[j]) * inv_T)
            if qd[j] > ub[j] or qd[j] < lb[j]:
                inside = False
        blend = active and keep < 1.0
        if blend:
            # the task's own motion, inside the bounds too: the blend of two motions that
            # carry the task inside the (convex) bounds carries it inside them
            inside_task = True
            for j in range(n):
                if qd_task[j] > ub[j] or qd_task[j] < lb[j]:
                    inside_task = False
            if not inside_task:  # where it cannot stay inside, the null-space term stays
                blend = _saturate(J, w_inv, rhs, h, False, lb, ub, qd_task, corr_task)
        if not inside:
            saturated += 1
            # the null-space term is the secondary task: where the joints it pushes to
            # their bounds leave the others unable to carry the path, it gives way first
            # (a random gantry path that fits at full speed without it was refused)
            if not _saturate(J, w_inv, rhs, h, bool(active), lb, ub, qd, corr) and not (
                active and _saturate(J, w_inv, rhs, h, False, lb, ub, qd, corr)
            ):
                _put_row(qs, k, q)
                return 2, k, saturated
        if blend:
            # a scaled penalty still drives saturated joints at their bounds, and the motion
            # would stop in the last few samples: the velocities fade instead
            for j in range(n):
                qd[j] = qd_task[j] + keep * (qd[j] - qd_task[j])
                corr[j] = corr_task[j] + keep * (corr[j] - corr_task[j])
        for j in range(n):
            qs[k, j] = q[j] + corr[j]
            qds[k, j] = qd[j]
    return 0, N, saturated
