"""The kinematic-error study of chapter 6.3: plans run through the compensator.

:func:`simulate` runs one plan on one (disturbed) robot through the compensator;
:func:`compensation_study` does it for the nominal and the optimized plan on N seeded
disturbed robots and measures what the thesis reports in Tables 6.2 and 6.3: the
following error and the realized cost of each plan, and the optimized plan's
improvement over the nominal.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from concurrent.futures import Executor, as_completed
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mjplan._threads import one_blas_thread
from mjplan.compensator import (
    Compensator,
    CompensatorGains,
    PlanReference,
    PoleError,
    compensator_gains,
    delayed_loop_radius,
    plan_reference,
    self_motion_poles,
)
from mjplan.disturbance import KinematicErrors, Sensor, disturbed_robot, perturb, sample_errors
from mjplan.exceptions import ShapeError
from mjplan.kinematics import jacobian_jets
from mjplan.limits import JointLimits, LimitUsage, LimitViolation, limit_usage
from mjplan.metrics import JerkCost, instantaneous_cost, jerk_cost
from mjplan.projection import project_to_task
from mjplan.robot import Robot
from mjplan.tasks import TaskSpace

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class CompensationSettings:
    """Settings of the compensator and of the simulated disturbance.

    Attributes:
        offset_std: Joint offset deviations [rad or m], one per chain joint.
        length_std: Link length deviations [m], one per chain joint.
        noise_std: Sensor noise per task velocity component [m or rad]; None: perfect.
        delay: Sensor delay [periods].
        predict: Smith predictor for the delay.
        task_poles: Poles of the task-space error dynamics.
        omega_n: Self-motion natural frequency [rad/s]; None: pi / (100 T).
        zeta: Self-motion damping ratio.
        align: Start each run with the disturbed robot's tool on the first task value
            (a correction at rest found by projection), as a cell would approach the
            path's start before running it. Without it the start's offset is removed by
            the dead-beat loop in three periods, a jerk that dwarfs the rest.
    """

    offset_std: tuple[float, ...]
    length_std: tuple[float, ...]
    noise_std: tuple[float, ...] | None = None
    delay: int = 0
    predict: bool = True
    rate_time_constant: float | None = None
    task_poles: tuple[complex, ...] = (0.0, 0.0, 0.0)
    omega_n: float | None = None
    zeta: float = 0.7
    align: bool = True

    def gains(self, period: float) -> CompensatorGains:
        """Return the gains these settings place at period ``period``."""
        return compensator_gains(
            period, self.task_poles, self_motion_poles(period, self.omega_n, self.zeta)
        )

    def check(self, period: float, samples: int) -> None:
        """Refuse what cannot work at this period on a plan of this many samples.

        Called before planning by ``mjplan compensate`` and by :func:`compensation_study`:
        only where the compensator is used, since these depend on the plan.

        Args:
            period: T [s].
            samples: Number of samples of the plan.

        Raises:
            PoleError: A pole on or outside the unit circle at this period, or a sensor
                delay without the predictor that makes the loop unstable.
            ShapeError: ``rate_time_constant`` shorter than one period, or a sensor delay
                of the plan's length or more.
        """
        gains = self.gains(period)
        if self.delay >= samples:
            raise ShapeError(
                f"compensator.sensor_delay = {self.delay} periods is not shorter than the "
                f"plan ({samples} samples); no reading would arrive in time"
            )
        if self.delay and not self.predict:
            _check_delay_without_predictor(gains, self.delay)
        if self.rate_time_constant is not None and not self.rate_time_constant >= period:
            raise ShapeError(
                f"compensator.rate_time_constant = {self.rate_time_constant} s must be at "
                f"least one period ({period} s), or null for the thesis's algorithm"
            )


# the largest delay checked exactly: the check is an eigenvalue problem of the delay's size
# (0.15 s at 500 periods, 1.2 s at 1000); a longer one is judged here
_DELAY_CHECKED = 500


def _check_delay_without_predictor(gains: CompensatorGains, delay: int) -> None:
    """Refuse a sensor delay that makes the loop without the Smith predictor unstable.

    A loop unstable at some delay is unstable at every longer one (checked for delays up
    to 1000 periods with triple task poles at 0, 0.5, 0.8, 0.9, 0.95, 0.99, 0.995 and
    0.999), so a delay past :data:`_DELAY_CHECKED` that is unstable there is refused (one
    stable there is let through unchecked), and the longest stable delay is found by
    doubling, then bisection.

    Raises:
        PoleError: The loop is unstable at ``delay`` (or at :data:`_DELAY_CHECKED`).
    """
    probe = min(delay, _DELAY_CHECKED)
    radius = delayed_loop_radius(gains, probe)
    if radius < 1.0:
        return
    stable, step = 0, 1  # stable at 0 (the placed poles); find the first unstable delay
    while step < probe and delayed_loop_radius(gains, step) < 1.0:
        stable, step = step, 2 * step
    unstable = min(step, probe)
    while unstable - stable > 1:
        mid = (stable + unstable) // 2
        if delayed_loop_radius(gains, mid) < 1.0:
            stable = mid
        else:
            unstable = mid
    at = "" if probe == delay else f" (already at {probe} periods)"
    raise PoleError(
        f"compensator.sensor_delay = {delay} periods without the predictor "
        f"(compensator.predict_delay: false) makes the loop unstable: its largest pole has "
        f"|z| = {radius:.4g} >= 1{at}, and these task poles hold a delay of at most {stable} "
        "periods without it; set compensator.predict_delay: true, or place slower task "
        "poles (compensator.task_poles nearer 1)"
    )


@dataclass(frozen=True)
class SimulationResult:
    """One plan run through the compensator on one robot.

    Attributes:
        q_command: The commanded joints ``q + q_c``, shape (N, n).
        error: Following error ``f(q)^-1 (x) x_true`` of the true tool against the
            plan's nominal forward kinematics, shape (N, m).
        task_error: True tool against the desired task value, shape (N, m); None when
            no task samples were given.
        cost: Realized integral cost and peak (5-point measure on ``q_command``).
        max_error: Largest following error norm.
        rms_error: RMS of the following error norm.
        max_correction: Largest |q_c| over the run [rad or m].
    """

    q_command: FloatArray
    error: FloatArray
    task_error: FloatArray | None
    cost: JerkCost
    max_error: float
    rms_error: float
    max_correction: float


def simulate(
    true_robot: Robot,
    task: TaskSpace,
    reference: PlanReference,
    gains: CompensatorGains,
    Q: ArrayLike,
    *,
    sensor: Sensor | None = None,
    predict: bool = True,
    rate_time_constant: float | None = None,
    align: bool = True,
    x_task: FloatArray | None = None,
) -> SimulationResult:
    """Run a plan on ``true_robot`` with the compensator closing the loop.

    Args:
        true_robot: The robot that moves (e.g. :func:`disturbed_robot`).
        task: The task space.
        reference: The plan's side (:func:`plan_reference`).
        gains: The compensator's gains.
        Q: Joint weight of the cost [per joint].
        sensor: The sensor on ``true_robot``; default perfect, no delay.
        predict: Smith predictor for the sensor delay.
        rate_time_constant: Time constant of the disturbance-rate estimate [s]; None
            for the thesis's algorithm (see :class:`~mjplan.compensator.Compensator`).
        align: Start with the true tool on the plan's first value (see
            :class:`CompensationSettings`).
        x_task: The desired task values, shape (N, len(value_names)), to report
            ``task_error``.
    """
    sensor = sensor if sensor is not None else Sensor(true_robot, task)
    N, n = reference.q.shape
    comp = Compensator(
        task,
        gains,
        reference,
        delay=sensor.delay,
        predict=predict,
        rate_time_constant=rate_time_constant,
    )
    if align:
        state, rate = _steady_start(
            true_robot, task, reference, gains, Q, rate_time_constant is not None
        )
        comp.reset(state, rate if rate_time_constant is not None else None)
    else:
        comp.reset()
    q_cmd = np.empty((N, n))
    err = np.empty((N, task.m))
    terr = np.empty((N, task.m)) if x_task is not None else None
    for k in range(N):
        c = comp.command()
        q_cmd[k] = c
        x_true = sensor.true_value(c)
        err[k] = task.error(reference.x[k], x_true)
        if terr is not None and x_task is not None:
            terr[k] = task.error(x_task[k], x_true)
        comp.update(sensor.observe(x_true))
    norms = np.linalg.norm(err, axis=1)
    inst = instantaneous_cost(q_cmd, gains.period, Q)
    return SimulationResult(
        q_command=q_cmd,
        error=err,
        task_error=terr,
        cost=jerk_cost(inst, gains.period),
        max_error=float(norms.max()),
        rms_error=float(np.sqrt(np.mean(norms**2))),
        max_correction=float(np.max(np.abs(q_cmd - reference.q))),
    )


def _steady_start(
    true_robot: Robot,
    task: TaskSpace,
    reference: PlanReference,
    gains: CompensatorGains,
    Q: ArrayLike,
    estimate_rate: bool,
) -> tuple[FloatArray, FloatArray]:
    """Return the correction state (4, n) and disturbance rate (m,) of a running loop.

    The plan starts moving; on the true robot the same joint velocity moves the tool at a
    different speed, ``v_d = (J_true - J) q'``. A loop that has been running holds
    ``J q_c' = -v_d`` and, by its own control law with ``e_a = 0``, the lag
    ``e_p = -(K_xv / K_xp) (J q_c' + v_hat)``, with ``v_hat = v_d`` when the loop estimates
    the disturbance rate and 0 when it does not. Starting there rather than at rest spares the first
    periods a dead-beat catch-up whose jerk would dwarf the plan's.
    """
    T = gains.period
    q0, qd0 = reference.q[0], (reference.q[1] - reference.q[0]) / T
    kxp, kxv, _ = gains.task
    state = np.zeros((4, q0.size))
    lag = np.zeros(task.m)
    v_d = np.zeros(task.m)
    for _ in range(3):  # the lag and the velocity depend on each other only weakly
        target = perturb(task, reference.x[0], lag)
        start = project_to_task(true_robot, task, q0 + state[0], target, Q=Q, tol=1e-13)
        c0 = start.q
        # the same jets as the plan's side, so an undisturbed robot gives v_d = 0 exactly
        Jt = jacobian_jets(true_robot, task, c0[None, None, :])[0, 0]
        v_d = (Jt - reference.J[0, 0]) @ qd0  # difference first: exact for equal Jacobians
        state[0] = c0 - q0
        state[1] = reference.pinv[0] @ (-v_d)
        seen = reference.J[0, 0] @ state[1] + (v_d if estimate_rate else 0.0)
        lag = -(kxv / kxp) * seen
    return state, v_d


@dataclass(frozen=True)
class StudyRun:
    """One disturbed robot, both plans.

    Attributes:
        index: Run number (1-based). errors: The kinematic errors drawn.
        nominal: The nominal plan's run. optimized: The optimized plan's run.
    """

    index: int
    errors: KinematicErrors
    nominal: SimulationResult
    optimized: SimulationResult

    @property
    def improvement(self) -> float:
        """Realized cost removed by the optimized plan, as a fraction of the nominal's."""
        return 1.0 - self.optimized.cost.cost / self.nominal.cost.cost


@dataclass(frozen=True)
class StudyResult:
    """The whole study.

    Attributes:
        settings: The settings used. gains: The gains placed. seed: The seed.
        undisturbed: (nominal, optimized) costs of the plans as planned.
        runs: One entry per disturbed robot.
    """

    settings: CompensationSettings
    gains: CompensatorGains
    seed: int
    undisturbed: tuple[JerkCost, JerkCost]
    runs: list[StudyRun] = field(default_factory=list)

    @property
    def undisturbed_improvement(self) -> float:
        """Cost removed by the optimized plan before any disturbance."""
        nom, opt = self.undisturbed
        return 1.0 - opt.cost / nom.cost


def command_usage(study: StudyResult, limits: JointLimits) -> dict[tuple[int, str], LimitUsage]:
    """How much of each joint limit the commanded joints ``q + q_c`` use, run by run.

    The compensator's correction is not held inside the limits (Algorithm 6.1 has none),
    and its self-motion is damped in speed, not in position: on a plan that rides a limit
    a correction of a few milliradians passes it.

    Returns:
        Per ``(run, plan)`` (plan ``nominal`` or ``optimized``), the usage; its
        ``violations`` are the kinds of limit passed, each at its worst sample.
    """
    return {
        (r.index, name): limit_usage(sim.q_command, study.gains.period, limits)
        for r in study.runs
        for name, sim in (("nominal", r.nominal), ("optimized", r.optimized))
    }


def command_violations(
    usage: dict[tuple[int, str], LimitUsage],
) -> list[tuple[tuple[int, str], LimitViolation]]:
    """The limits the commanded joints pass, from :func:`command_usage`.

    Returns:
        ``((run, plan), violation)`` for each kind of limit passed, at its worst sample.
    """
    return [(key, v) for key, used in usage.items() for v in used.violations]


@one_blas_thread()
def study_run(
    robot: Robot,
    task: TaskSpace,
    refs: dict[str, PlanReference],
    gains: CompensatorGains,
    Q: FloatArray,
    settings: CompensationSettings,
    seed: int,
    index: int,
    x_task: FloatArray | None = None,
) -> StudyRun:
    """Run i of a study: draw the disturbed robot and run both plans on it.

    Run i draws its kinematic errors from ``numpy.random.default_rng([seed, i])`` and its
    sensor noise from ``default_rng([seed, i, 1])``, so it is the same wherever and in
    whatever order it runs (one process, a pool, a Dask cluster), with BLAS on one thread
    (:mod:`mjplan._threads`).
    """
    rng = np.random.default_rng([seed, index])
    errors = sample_errors(robot, settings.offset_std, settings.length_std, rng)
    true_robot = disturbed_robot(robot, errors)
    sims = {}
    for name, ref in refs.items():
        sensor = Sensor(
            true_robot,
            task,
            noise_std=settings.noise_std,
            delay=settings.delay,
            rng=np.random.default_rng([seed, index, 1]),  # the same noise for both plans
        )
        sims[name] = simulate(
            true_robot,
            task,
            ref,
            gains,
            Q,
            sensor=sensor,
            predict=settings.predict,
            rate_time_constant=settings.rate_time_constant,
            align=settings.align,
            x_task=x_task,
        )
    return StudyRun(index, errors, sims["nominal"], sims["optimized"])


def compensation_study(
    robot: Robot,
    task: TaskSpace,
    period: float,
    Q: Sequence[float],
    q_nominal: FloatArray,
    q_optimized: FloatArray,
    settings: CompensationSettings,
    *,
    runs: int = 5,
    seed: int = 0,
    x_task: FloatArray | None = None,
    progress: Callable[[int, int], None] | None = None,
    executor: Executor | None = None,
) -> StudyResult:
    """Run the nominal and the optimized plan on ``runs`` seeded disturbed robots.

    Run i draws its kinematic errors from ``numpy.random.default_rng([seed, i])``, so a
    run is reproducible on its own and independent of how many runs are asked for
    (:func:`study_run`).

    Args:
        robot: The robot the plans were made for.
        task: The task space.
        period: T [s].
        Q: Joint weight of the cost.
        q_nominal: The nominal's samples, shape (N, n).
        q_optimized: The plan's samples, shape (N, n).
        settings: Disturbances, sensor and compensator settings.
        runs: How many disturbed robots.
        seed: The study's seed.
        x_task: The desired task values, to report the true task error.
        progress: Called as ``progress(done, runs)`` after each run.
        executor: Where the runs go (any ``concurrent.futures.Executor``, such as a Dask
            client's ``get_executor()``); default: one after another in this process.
            The result is the same either way.
    """
    settings.check(period, int(np.shape(q_nominal)[0]))
    gains = settings.gains(period)
    Qa = np.asarray(Q, dtype=float)
    refs = {
        "nominal": plan_reference(robot, task, q_nominal, period, None),
        "optimized": plan_reference(robot, task, q_optimized, period, None),
    }
    undisturbed = (
        jerk_cost(instantaneous_cost(q_nominal, period, Qa), period),
        jerk_cost(instantaneous_cost(q_optimized, period, Qa), period),
    )
    result = StudyResult(settings=settings, gains=gains, seed=seed, undisturbed=undisturbed)
    args = (robot, task, refs, gains, Qa, settings, seed)
    if executor is None:
        for i in range(1, runs + 1):
            result.runs.append(study_run(*args, i, x_task))
            if progress is not None:
                progress(i, runs)
        return result
    # Each job computes the plans' references itself (a few percent of a run's time) and
    # does two runs: the samples travel to the workers, not megabytes of Jacobians per run.
    chunks = [list(range(i, min(i + 2, runs + 1))) for i in range(1, runs + 1, 2)]
    plans = (robot, task, period, q_nominal, q_optimized, gains, Qa, settings, seed)
    futures = [executor.submit(_study_chunk, *plans, chunk, x_task) for chunk in chunks]
    done: dict[int, StudyRun] = {}
    for fut in as_completed(futures):
        for run in fut.result():
            done[run.index] = run
        if progress is not None:
            progress(len(done), runs)
    result.runs.extend(done[i] for i in range(1, runs + 1))
    return result


def _study_chunk(
    robot: Robot,
    task: TaskSpace,
    period: float,
    q_nominal: FloatArray,
    q_optimized: FloatArray,
    gains: CompensatorGains,
    Q: FloatArray,
    settings: CompensationSettings,
    seed: int,
    indices: list[int],
    x_task: FloatArray | None,
) -> list[StudyRun]:
    """Some runs of a study, on a worker: the references once, then each run."""
    refs = {
        "nominal": plan_reference(robot, task, q_nominal, period, None),
        "optimized": plan_reference(robot, task, q_optimized, period, None),
    }
    return [study_run(robot, task, refs, gains, Q, settings, seed, i, x_task) for i in indices]
