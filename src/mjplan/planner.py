"""The pipeline: configuration -> robot, task trajectory -> nominal -> jerk -> windows.

:func:`build` turns a :class:`~mjplan.config.RunConfig` into the typed objects the
algorithms take (the one place where config meets the core); :func:`plan` runs them and
returns a :class:`PlanResult`. The segment optimizer plugs in after the windows.
"""

from __future__ import annotations

import contextlib
import ctypes
import fnmatch
import gc
import multiprocessing as mp
import os
import signal
import sys
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from mjplan._threads import one_blas_thread
from mjplan.config import RunConfig, read_path_file
from mjplan.disturbance import link_lengths
from mjplan.exceptions import MjplanError, ShapeError
from mjplan.ik import UnreachableError, reach, require_task_rank
from mjplan.limits import (
    CHECK_SLACK,
    KINDS,
    SPEED_POWER,
    SPLICE_SNAP,
    JointLimits,
    LimitError,
    LimitUsage,
    LimitViolation,
    fit_speed,
    limit_usage,
    motion_rates,
    onto_position_limits,
    outside_limits,
    tell_apart,
)
from mjplan.metrics import (
    JerkCost,
    JunctionStep,
    Window,
    find_windows,
    instantaneous_cost,
    jerk_cost,
    junction_steps,
)
from mjplan.mounting import Stage, mounted
from mjplan.nominal import (
    JointLimitPenalty,
    NominalSettings,
    NominalTrajectory,
    find_start,
    plan_nominal,
    plan_nominal_from_a_start,
    preference,
    sample_count,
    tracking_errors,
    unreachable,
)
from mjplan.nominal import load_kernels as load_nominal_kernels
from mjplan.optimize.problem import load_kernels
from mjplan.optimize.solver import SolveResult, solve
from mjplan.optimize.window import OptimizerSettings, WindowResult, optimize_window
from mjplan.robot import Robot, example_urdf
from mjplan.study import CompensationSettings
from mjplan.tasks import TaskSpace, axis_pole
from mjplan.trajectory import TaskSample, TaskTrajectory

FloatArray = NDArray[np.float64]


__all__ = ["PlanResult", "Problem", "UnreachableError", "build", "check_reachable", "plan"]


@dataclass(frozen=True)
class Problem:
    """Everything a run needs, built from a configuration.

    Attributes:
        robot: The robot. task: The task space. trajectory: The task trajectory.
        settings: Nominal planner settings (with the joint limits).
        seed: Preferred start pose [rad or m], or None (the middle of the strokes).
        threshold: Window threshold. lead: Window lead-in/out [s].
    """

    robot: Robot
    task: TaskSpace
    trajectory: TaskTrajectory
    settings: NominalSettings
    seed: FloatArray | None
    threshold: float
    lead: float
    optimizer: OptimizerSettings = field(default_factory=OptimizerSettings)
    workers: int | None = None
    compensation: CompensationSettings | None = None

    def __post_init__(self) -> None:
        # what a config's ranges refuse, refused for a problem made in code too
        for name in ("threshold", "lead"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ShapeError(f"{name} = {value!r} must be a number >= 0")
            if not (np.isfinite(value) and value >= 0):
                raise ShapeError(f"{name} = {value!r} must be a finite number >= 0")
        w = self.workers
        if w is not None and (isinstance(w, bool) or not isinstance(w, int) or w < 1):
            raise ShapeError(f"workers = {w!r} must be None (one per core) or an integer >= 1")
        if self.trajectory.task.name != self.task.name:
            raise ShapeError(
                f"the trajectory was built for the {self.trajectory.task.name!r} task space, "
                f"the problem's is {self.task.name!r}: build it with the problem's task"
            )

    @classmethod
    def create(
        cls,
        robot: Robot,
        task: TaskSpace,
        trajectory: TaskTrajectory,
        *,
        period: float = 0.001,
        Q: Sequence[float] | Mapping[str, float] | None = None,
        gain: float = 0.0,
        penalty: dict[str, tuple[float, float]] | None = None,
        seed: ArrayLike | None = None,
        limits: JointLimits | None = None,
        threshold: float = 500.0,
        lead: float = 0.15,
        optimizer: OptimizerSettings | None = None,
        workers: int | None = None,
    ) -> Problem:
        """A problem built in code, with the config's defaults (no YAML needed).

        Args:
            robot: The robot.
            task: The task space.
            trajectory: The task trajectory (see :meth:`TaskTrajectory.lspb`); an LSPB one
                is rebuilt for ``period`` (:meth:`TaskTrajectory.at_period`).
            period: Interpolation period T [s].
            Q: Joint weight diagonal, in joint order or by joint name or pattern (see
                :func:`joint_weights`; default: ones).
            gain: Null-space gain K of the joint-limit penalty (0: none).
            penalty: Joint name -> penalty stroke [lower, upper] [rad or m].
            seed: Preferred start pose [rad or m] (default: the middle of the strokes).
            limits: Joint limits (default: the URDF's).
            threshold: Instantaneous jerk cost that starts a window.
            lead: Lead-in and lead-out around a window [s].
            optimizer: Segment optimizer settings (default: the config's defaults).
            workers: Processes for independent windows (default: one per core).

        Raises:
            MjplanError: A bad setting, named; a task space with a direction the tool
                cannot move along (:func:`~mjplan.ik.require_task_rank`).
        """
        weights = joint_weights(robot, Q, "Q")
        pen = None
        if penalty:
            idx = [robot.joint_names.index(_chain_name(robot, j)) for j in penalty]
            lo, hi = zip(*(penalty[j] for j in penalty), strict=True)
            pen = JointLimitPenalty(tuple(idx), tuple(lo), tuple(hi))
        joint_limits = limits or JointLimits.of_robot(robot)
        settings = NominalSettings(period, weights, gain=gain, penalty=pen, limits=joint_limits)
        problem = cls(
            robot,
            task,
            trajectory.at_period(period),  # as build() makes it: a flying end on a sample
            settings,
            robot.check_q(seed, "seed") if seed is not None else None,
            threshold,
            lead,
            replace(optimizer or OptimizerSettings(), limits=joint_limits),
            workers,
        )
        require_task_rank(robot, task, joint_limits.lower, joint_limits.upper)
        return problem


def joint_weights(
    robot: Robot, Q: Sequence[float] | Mapping[str, float] | None, key: str = "planner.Q"
) -> tuple[float, ...]:
    """The joint weight diagonal from a list in joint order or a mapping by name.

    A mapping gives weights by joint name or by a shell-style pattern (``stage_*``, ``*``);
    entries apply in order, so a later match overrides an earlier one, and joints no entry
    matches weigh 1. It is how a macro-micro robot's slow joints are weighted heavily and
    the fast ones lightly (the thesis's RRRTT: 100 on the three revolute, 1 on the two
    prismatic joints) without counting positions.

    Args:
        robot: The robot.
        Q: The weights [dimensionless], or None for ones.
        key: The setting's name, for errors.

    Raises:
        ShapeError: A list of the wrong length, a weight that is not > 0, or a name or
            pattern that matches no joint.
    """
    names = robot.joint_names
    if Q is None:
        return (1.0,) * robot.nq
    if isinstance(Q, Mapping):
        out = [1.0] * robot.nq
        for pattern, w in Q.items():
            hits = [i for i, n in enumerate(names) if fnmatch.fnmatchcase(n, pattern)]
            if not hits:
                raise ShapeError(
                    f"{key} names {pattern!r}, which matches no chain joint; the joints are {names}"
                )
            for i in hits:
                out[i] = float(w)
        weights = tuple(out)
    else:
        weights = tuple(float(w) for w in Q)
        if len(weights) != robot.nq:
            raise ShapeError(
                f"{key} = {list(weights)} must have {robot.nq} entries, one per joint {names} "
                "(or give a mapping of joint names to weights)"
            )
    bad = [(n, w) for n, w in zip(names, weights, strict=True) if not (np.isfinite(w) and w > 0)]
    if bad:
        raise ShapeError(f"{key}: weight {bad[0][1]} of joint {bad[0][0]!r} must be a number > 0")
    return weights


def _chain_name(robot: Robot, name: str) -> str:
    if name not in robot.joint_names:
        raise ShapeError(f"{name!r} is not a chain joint; the joints are {robot.joint_names}")
    return name


@dataclass(frozen=True)
class PlanResult:
    """The outcome of :func:`plan`.

    Attributes:
        problem: The problem that was solved.
        nominal: The nominal trajectory.
        inst_nominal: Instantaneous jerk cost of the nominal at every sample.
        nominal_cost: Integral cost and peak of the nominal.
        windows: The high-jerk windows.
        timings: Wall-clock seconds per stage (``start_s``, ``kernels_s`` (numba and the
            compiled kernels the nominal and the windows run, loaded once per process: 0
            in a process that planned before), ``nominal_s`` (the filter), ``windows_s``
            (the windows alone: what ``optimizer.time_budget`` bounds), ``optimize_s``
            (with splicing and checking the plan), ``total_s`` (all of them)).
        q: The plan: the nominal with every improved window spliced in, shape (N, n).
        inst_plan: Instantaneous jerk cost of the plan at every sample.
        plan_cost: Integral cost and peak of the plan.
        window_results: One result per window (same order as ``windows``).
        window_costs: Per window, the measured (nominal, plan) cost over its samples.
        usage_nominal: How much of each joint limit the nominal uses.
        usage_plan: How much of each joint limit the plan uses.
        plan_tracking_error: Largest task error norm of the plan's samples [m or rad].
        junctions: Per window, the jerk step its splice makes at its start and its end
            (zero steps where the nominal is kept).
        nominal_only: The segment optimizer was not run (``plan(optimize=False)``): the
            plan is the nominal.
    """

    problem: Problem
    nominal: NominalTrajectory
    inst_nominal: FloatArray
    nominal_cost: JerkCost
    windows: list[Window]
    timings: dict[str, float]
    q: FloatArray
    inst_plan: FloatArray
    plan_cost: JerkCost
    window_results: list[WindowResult]
    window_costs: list[tuple[JerkCost, JerkCost]]
    usage_nominal: LimitUsage
    usage_plan: LimitUsage
    plan_tracking_error: float
    junctions: list[tuple[JunctionStep, JunctionStep]] = field(default_factory=list)
    nominal_only: bool = False


def _via_values(
    task: TaskSpace, raw: tuple[tuple[float, ...], ...], orientation: str, what: str = "via point"
) -> FloatArray:
    rows = []
    for i, p in enumerate(raw):
        row = np.asarray(p, dtype=float)
        if task.name == "pose" and orientation == "rpy":
            if row.shape != (6,):
                raise ShapeError(
                    f"via point {i} has {row.size} values; a pose with rpy orientation needs 6 "
                    "(x, y, z, roll, pitch, yaw)"
                )
            quat = pin.Quaternion(pin.rpy.rpyToMatrix(*row[3:])).coeffs()
            row = np.concatenate([row[:3], quat])
        rows.append(task.check_value(row, f"{what} {i}"))
    return np.stack(rows)


def _task_space(cfg: RunConfig, raw: tuple[tuple[float, ...], ...]) -> TaskSpace:
    """The task space; an axis task's chart is centred on the mean of the via axes."""
    if cfg.task_space != "axis":
        return TaskSpace(cfg.task_space)
    rows = [np.asarray(p, dtype=float) for p in raw]
    for i, row in enumerate(rows):
        if row.shape != (6,) or not np.all(np.isfinite(row)) or np.linalg.norm(row[3:]) < 1e-9:
            raise ShapeError(
                f"via point {i} has {row.size} values; an axis task needs 6 finite ones "
                "(x, y, z, nx, ny, nz), the direction not zero"
            )
    return TaskSpace("axis", tool_axis=cfg.tool_axis, pole=axis_pole([r[3:] for r in rows]))


def _trajectory(cfg: RunConfig) -> tuple[TaskTrajectory, TaskSpace]:
    """The task trajectory: through the config's via points, or along its path file."""
    tc = cfg.trajectory
    if (tc.file is None) == (not tc.via):
        raise ShapeError("trajectory: give exactly one of `via` (points) or `file` (a CSV path)")
    if tc.file is None:
        task = _task_space(cfg, tc.via)
        traj = TaskTrajectory.lspb(
            task,
            _via_values(task, tc.via, tc.orientation),
            tc.speeds,
            tc.blend_radius,
            start_at_rest=tc.start_at_rest,
            end_at_rest=tc.end_at_rest,
            period=cfg.planner.period,
        )
        return traj, task
    path = read_path_file(cfg)
    task = _task_space(cfg, path.points)
    speeds = path.speeds if path.speeds is not None else tc.speeds
    if path.speeds is None and len(tc.speeds) != 1:
        raise ShapeError(
            f"trajectory.speeds = {list(tc.speeds)}: a path file without a speed column needs "
            "one speed for all its segments [m/s]"
        )
    values = _via_values(task, path.points, path.orientation or tc.orientation, "point")
    traj = TaskTrajectory.from_points(
        task,
        values,
        speeds,
        tc.blend_radius,
        start_at_rest=tc.start_at_rest,
        end_at_rest=tc.end_at_rest,
        period=cfg.planner.period,
    )
    return traj, task


def _robot(cfg: RunConfig) -> Robot:
    """The robot: a URDF or an example-robot-data robot, on its carrier when it has one."""
    rc = cfg.robot  # exactly one of urdf and example, and the tool frame: checked by RunConfig
    joints = list(rc.joints) if rc.joints else None
    if rc.mount is None:
        if rc.urdf is not None and rc.tool_frame is not None:
            return Robot.from_urdf(
                cfg.base_dir / rc.urdf, rc.tool_frame, joints=joints, q_locked=dict(rc.locked)
            )
        return Robot.from_example(
            str(rc.example), rc.tool_frame, joints=joints, q_locked=dict(rc.locked)
        )
    dirs: tuple[Path, ...] = ()
    if rc.urdf is not None:
        arm, tool = cfg.base_dir / rc.urdf, rc.tool_frame
    else:
        arm, default_tool, share = example_urdf(str(rc.example))
        tool, dirs = rc.tool_frame or default_tool, (share,)
    if tool is None:
        raise ShapeError(f"robot.tool_frame: name the tool frame of {str(arm)!r}")
    mc = rc.mount
    carrier: Path | Stage
    if mc.stage is not None:
        sc = mc.stage
        carrier = Stage(tuple(sc.axes), tuple(sc.lower), tuple(sc.upper), tuple(sc.velocity))
    else:
        carrier = cfg.base_dir / str(mc.urdf)
    return mounted(
        arm,
        carrier,
        tool_frame=tool,
        frame=mc.frame,
        xyz=mc.xyz,
        rpy=mc.rpy,
        joints=joints,
        q_locked=dict(rc.locked),
        arm_package_dirs=dirs,
    )


def build(cfg: RunConfig) -> Problem:
    """Build the robot, task, trajectory and planner settings of a configuration.

    Raises:
        MjplanError: Any of its subclasses for a bad robot, task, trajectory or setting.
    """
    robot = _robot(cfg)
    trajectory, task = _trajectory(cfg)
    task.require_redundancy(robot.nq)
    pc = cfg.planner
    sample_count(trajectory.duration, pc.period)  # before anything of that size exists
    Q = joint_weights(robot, pc.Q)
    penalty = None
    if pc.penalty:
        idx, lo, hi = [], [], []
        for name, (a, b) in pc.penalty.items():
            if name not in robot.joint_names:
                raise ShapeError(
                    f"planner.penalty names joint {name!r}, which is not a chain joint; the "
                    f"joints are {robot.joint_names}"
                )
            idx.append(robot.joint_names.index(name))
            lo.append(a)
            hi.append(b)
        penalty = JointLimitPenalty(tuple(idx), tuple(lo), tuple(hi))
    lc = cfg.limits
    limits = JointLimits.of_robot(robot).tightened(
        dict(lc.position), dict(lc.velocity), dict(lc.acceleration), dict(lc.jerk)
    )
    require_task_rank(robot, task, limits.lower, limits.upper)
    settings = NominalSettings(
        period=pc.period,
        Q=tuple(Q),
        gain=pc.gain,
        penalty=penalty,
        sigma_min=pc.sigma_min,
        limits=limits,
        track_tol=pc.track_tol,
        ramp=pc.ramp,
    )
    seed = robot.check_q(pc.seed, "planner.seed") if pc.seed is not None else None
    oc = cfg.optimizer  # ranges checked by OptimizerConfig
    opt = OptimizerSettings(
        objective=oc.objective,
        eps=oc.eps,
        rho=oc.rho,
        order_step=oc.order_step,
        max_order=oc.max_order,
        line_order=oc.line_order,
        max_mesh_iterations=oc.max_mesh_iterations,
        splice=oc.splice,
        extra_starts=tuple(oc.extra_starts),
        sqp_model=oc.sqp_model,
        limits=limits,
        time_budget=oc.time_budget,
        window_time_budget=oc.window_time_budget,
    )
    comp = _compensation(cfg, robot, task)
    return Problem(
        robot, task, trajectory, settings, seed, oc.threshold, oc.lead, opt, oc.workers, comp
    )


def _compensation(cfg: RunConfig, robot: Robot, task: TaskSpace) -> CompensationSettings:
    cc = cfg.compensator
    n = robot.nq
    offsets = cc.offset_std if cc.offset_std is not None else (0.001,) * n
    if cc.length_std is not None:
        lengths = cc.length_std
    else:
        lengths = tuple(0.002 if ell > 1e-12 else 0.0 for ell in link_lengths(robot))
    for key, vals, count in (
        ("offset_std", offsets, n),
        ("length_std", lengths, n),
        ("sensor_noise", cc.sensor_noise, task.m),
    ):
        if vals is not None and (len(vals) != count or any(not v >= 0 for v in vals)):
            raise ShapeError(
                f"compensator.{key} = {list(vals)} must have {count} entries >= 0 (one per "
                f"{'chain joint ' + str(robot.joint_names) if count == n else 'task component'})"
            )
    settings = CompensationSettings(
        offset_std=tuple(offsets),
        length_std=tuple(lengths),
        noise_std=cc.sensor_noise,
        delay=cc.sensor_delay,
        predict=cc.predict_delay,
        rate_time_constant=cc.rate_time_constant,
        task_poles=tuple(complex(p) for p in cc.task_poles),
        omega_n=cc.omega_n,
        zeta=cc.zeta,
        align=cc.align,
    )
    # what depends on the period is checked where it is used (CompensationSettings.check),
    # so a run that never compensates does not fail on it
    return settings


def check_reachable(problem: Problem) -> FloatArray:
    """Find a pose inside the joint limits on every via point; return them.

    The first is the nominal's start (:func:`~mjplan.nominal.find_start`: nearest the seed,
    or the middle of the strokes); each later one starts from the pose before it, then from
    the preferred pose, then from seeded random poses inside the limits, so a via point is
    refused only when none of them reaches it.

    Returns:
        The poses, shape (number of via points, n).

    Raises:
        UnreachableError: A via point that no pose inside the limits reaches; the message
            names the point, the smallest task error found and the joints at their limits.
    """
    robot, task, settings = problem.robot, problem.task, problem.settings
    lim = settings.limits_of(robot)
    via = problem.trajectory.via
    poses = [find_start(robot, task, via[0], settings, problem.seed)]
    q_pref, _ = preference(robot, settings, problem.seed)
    for i in range(1, len(via)):
        rng = np.random.default_rng(i)  # reproducible starts, independent per via point
        res = reach(robot, task, via[i], lim.lower, lim.upper, [poses[-1], q_pref], rng=rng)
        if not res.reached:
            raise unreachable(robot, i, via[i], res)
        poses.append(res.q)
    return np.stack(poses)


@one_blas_thread()
def plan(
    problem: Problem,
    *,
    optimize: bool = True,
    progress: Callable[[int, int], None] | None = None,
    nlp: Callable[..., SolveResult] = solve,
    notice: Callable[[str], None] | None = None,
) -> PlanResult:
    """Run the pipeline: nominal, jerk, windows, and (by default) the segment optimizer.

    Args:
        problem: The built problem.
        optimize: Optimize the high-jerk windows (Algorithm 3.1) and splice them in.
        progress: Called as ``progress(done, total)`` after each window (for the CLI).
        nlp: The NLP solver of each mesh (default: mjplan's SQP on Clarabel); the
            benchmarks pass the thesis's way here. Must be picklable for the pool.
        notice: Called with one line before each plan made to check a LimitError's hint
            (for the CLI: those checks take up to :data:`HINT_TIMES` times the plan's
            time, at least :data:`_HINT_MIN_S`, and would otherwise pass in silence).

    BLAS runs on one thread meanwhile (:mod:`mjplan._threads`): the plan is the same to
    the byte in this process, in a pool and on a Dask worker.

    Raises:
        LimitError: The plan passes a joint limit. For a rate limit its hint (the speed at
            which the place fits, or what else would) is checked by planning the path
            again, up to :data:`HINT_PLANS` times (:func:`_limit_error`).
    """
    result = _plan_once(problem, optimize, progress, nlp)
    violations = result.usage_plan.violations
    if not violations:
        return result
    v = violations[0]
    checks = 0

    def replan(changed: Problem, what: str) -> PlanResult:
        nonlocal checks
        checks += 1
        if notice is not None:
            notice(
                f"the plan passes {v.name}'s {v.kind} limit ({v.ratio:.3g}x); planning again "
                f"{what} to check what fits (check {checks})"
            )
        # a check only asks whether the place fits: a nominal that fails elsewhere on a
        # speed limit need not check its own hint first
        return _plan_once(changed, optimize, None, nlp, check_hint=False)

    raise _limit_error(result, v, replan)


def _plan_once(
    problem: Problem,
    optimize: bool,
    progress: Callable[[int, int], None] | None,
    nlp: Callable[..., SolveResult],
    check_hint: bool = True,
) -> PlanResult:
    """:func:`plan` without the limit check: the plan, inside its limits or not.

    ``check_hint``: a nominal's speed-limit error checks the speed it names
    (:func:`~mjplan.nominal.plan_nominal`).
    """
    t_start = time.perf_counter()
    poses = check_reachable(problem)
    start_s = time.perf_counter() - t_start
    # numba and the compiled kernels, loaded once per process, are timed apart from what
    # they compute: a fresh process pays 0.1-0.2 s here, a process that planned before none
    t_k = time.perf_counter()
    load_nominal_kernels(problem.robot, problem.task, problem.trajectory, problem.settings)
    kernels_s = time.perf_counter() - t_k
    t0 = time.perf_counter()
    if problem.seed is None:  # the preferred start is a guess: others are tried too
        nominal = plan_nominal_from_a_start(
            problem.robot,
            problem.task,
            problem.trajectory,
            problem.settings,
            poses[0],
            check_hint=check_hint,
        )
    else:
        nominal = plan_nominal(
            problem.robot,
            problem.task,
            problem.trajectory,
            problem.seed,
            problem.settings,
            q_start=poses[0],
            check_hint=check_hint,
        )
    nominal_s = time.perf_counter() - t0
    T = problem.settings.period
    Q = np.array(problem.settings.Q)
    limits = problem.settings.limits_of(problem.robot)
    inst = instantaneous_cost(nominal.q, T, Q)
    # windows closer than the lead merge: two splices a few samples apart interact
    # where the nominal passes a limit (an acceleration or jerk limit: it holds the others)
    # is a window too, whatever its jerk, so the optimizer can bring it inside
    passing = outside_limits(nominal.q, T, limits)
    windows = find_windows(
        nominal.t, nominal.q, inst, problem.threshold, problem.lead, also=passing
    )
    if optimize and windows:
        t_k = time.perf_counter()
        load_kernels(problem.robot, problem.task)  # once here, not in every worker
        kernels_s += time.perf_counter() - t_k
    t1 = time.perf_counter()
    results = _optimize_windows(problem, nominal, windows, progress, nlp) if optimize else []
    windows_s = time.perf_counter() - t1
    q, costs = _splice(problem, nominal, inst, windows, results, limits)
    junctions = [
        junction_steps(q, nominal.q, nominal.t, Q, w.i0, w.i_f) for w in windows[: len(results)]
    ]
    inst_plan = instantaneous_cost(q, T, Q)
    usage_plan = limit_usage(q, T, limits)
    track = plan_tracking_errors(problem, nominal, q)
    return PlanResult(
        problem=problem,
        nominal=nominal,
        inst_nominal=inst,
        nominal_cost=jerk_cost(inst, T),
        windows=windows,
        timings={
            "start_s": start_s,
            "kernels_s": kernels_s,
            "nominal_s": nominal_s,
            "windows_s": windows_s,
            "optimize_s": time.perf_counter() - t1,
            "total_s": time.perf_counter() - t_start,
        },
        q=q,
        inst_plan=inst_plan,
        plan_cost=jerk_cost(inst_plan, T),
        window_results=results,
        window_costs=costs,
        usage_nominal=limit_usage(nominal.q, T, limits),
        usage_plan=usage_plan,
        plan_tracking_error=float(track.max()),
        junctions=junctions,
        nominal_only=not optimize,
    )


def plan_tracking_errors(problem: Problem, nominal: NominalTrajectory, q: FloatArray) -> FloatArray:
    """Task error norm of every sample of a plan ``q`` [m or rad], shape (N,).

    Forward kinematics of the samples the windows changed; the others are the nominal's
    own samples, whose errors the nominal measured (each sample's error is its own: the
    same numbers a whole recomputation gives).
    """
    errors = nominal.errors
    if errors is None or errors.shape[0] != q.shape[0]:
        return tracking_errors(problem.robot, problem.task, q, nominal.x)
    out = errors.copy()
    changed = np.flatnonzero(np.any(q != nominal.q, axis=1))
    if changed.size:
        out[changed] = tracking_errors(problem.robot, problem.task, q[changed], nominal.x[changed])
    return out


def _splice_refusal(
    problem: Problem,
    nominal: NominalTrajectory,
    trial: FloatArray,
    w: Window,
    old: LimitUsage,
    new: LimitUsage,
    limits: JointLimits,
) -> str | None:
    """Why an optimized window may not replace the plan there, or None when it may.

    A splice may not take the plan off the task or past a joint limit the plan keeps
    there (where the plan itself passes a joint's limit, no further than it does), each
    joint and kind of limit on its own: with one allowance for all, a window whose
    nominal passed a jerk limit 1.7 times was spliced 3.9 % past a position limit (a
    random planar6 path with jerk limits), a stroke end the robot cannot pass. ``old``
    and ``new`` are the limit usages of the plan and of ``trial`` around the window.
    """
    for kind in KINDS:
        worst = new.worst[kind]
        if worst is None:
            continue
        allowed = np.maximum(1.0, np.nan_to_num(old.fraction[kind], nan=0.0))
        ratio = np.nan_to_num(new.fraction[kind], nan=0.0)
        past = np.flatnonzero((ratio > allowed * (1 + 1e-9)) & (ratio > 1.0))
        if past.size:
            j = int(past[np.argmax(ratio[past])])
            how = (
                f"{abs(worst.value):.4g} against {abs(worst.limit):.4g} "
                f"{limits.units(kind, worst.joint)}"
                if worst.joint == j
                else f"{ratio[j]:.4g} of it"
            )
            return (
                f"kept nominal: the optimized window passes the {kind} limit of "
                f"{limits.names[j]} ({how})"
            )
    err = tracking_errors(
        problem.robot, problem.task, trial[w.i0 : w.i_f + 1], nominal.x[w.i0 : w.i_f + 1]
    )
    if err.max() > problem.settings.track_tol:
        return (
            f"kept nominal: the optimized window leaves the path by {err.max():.3e} "
            f"(planner.track_tol {problem.settings.track_tol:.1e})"
        )
    return None


@dataclass(frozen=True)
class _Trial:
    """A plan of the same path made to check a hint: what changed, and how it came out.

    Attributes:
        speed: The speed the named segments were held to [m/s] (None: speeds unchanged).
        here: The largest fraction of the limit used where the error was.
        passes: The plan's first violation, or None (inside every limit).
        result: The plan.
    """

    speed: float | None
    here: float
    passes: LimitViolation | None
    result: PlanResult


#: At most this many plans check a LimitError's speed, and as many what else would fit
#: where the speed does not help (a longer ramp, a lower gain).
HINT_PLANS = 3
#: A checked speed aims this far inside the limit: the windows do not scale exactly.
_HINT_TARGET = 0.99
#: No check is started once the checks have taken this many times the plan's own time
#: (at least ``_HINT_MIN_S``): slower speeds make longer plans, and a path with tight
#: limits took a minute to check.
HINT_TIMES = 4.0
_HINT_MIN_S = 20.0


def _limit_error(
    result: PlanResult, v: LimitViolation, replan: Callable[[Problem, str], PlanResult]
) -> LimitError:
    """The error for a plan that passes a joint limit: where, which, and what would fit.

    For a rate limit the speed at which that place fits is estimated from how joint rates
    scale with the tool speed (speed, its square, its cube) and checked by planning the
    path again with the segments there held to it: null-space motion does not scale that
    way (the joint-limit penalty's term, fading in over ``planner.ramp`` at the start, is
    the same at any speed), and the windows move. The next estimate comes from the
    fractions measured (a rate ``a v^p + b``). When lowering the speed does not lower the
    rate there, the error says so, and with a null-space term a longer ``planner.ramp``
    (at the start) or a lower ``planner.gain`` is tried (:func:`_remedy`). With a time
    budget nothing is planned again, and the speed is the estimate.
    """
    problem = result.problem
    traj = problem.trajectory
    limits = problem.settings.limits_of(problem.robot)
    time_s = float(result.nominal.t[v.index])
    place, segments = traj.where(time_s)
    units = limits.units(v.kind, v.joint)
    # a hair past it said "passes its position limit 0.4 m ...: 0.4 m"
    limit_s, value_s = tell_apart(abs(v.limit), abs(v.value), 4)
    head = (
        f"joint {v.name} passes its {v.kind} limit {limit_s} {units} at "
        f"t = {time_s:.4f} s ({place}): {'-' if v.value < 0 else ''}{value_s} {units}"
    )
    now = max(float(traj.speeds[s]) for s in segments) if traj.speeds is not None else None
    fit = fit_speed(v.kind, now, v.ratio) if now is not None else None
    if fit is None or now is None:
        hint = (
            "no speed helps: move the path, choose another start (planner.seed), or keep "
            "the joint away with a penalty (planner.gain, planner.penalty)"
        )
    elif traj.blend_radii is None or _budgeted(problem):
        fit_s, now_s = tell_apart(fit, now)
        why = "a run with a time budget" if _budgeted(problem) else "a path without LSPB speeds"
        which = traj.speed_keys(segments, fit)
        hint = (
            f"it would fit at about {fit_s} m/s instead of {now_s} m/s (lower {which}; an "
            f"estimate: {why} is not planned again to check it)"
        )
    else:
        until = time.perf_counter() + max(_HINT_MIN_S, HINT_TIMES * result.timings["total_s"])
        hint, fit = _checked_hint(result, v, time_s, segments, now, replan, until)
    return LimitError(f"{head}; {hint}", v, time_s, fit)


def _budgeted(problem: Problem) -> bool:
    opt = problem.optimizer
    return opt.time_budget is not None or opt.window_time_budget is not None


def _checked_hint(
    result: PlanResult,
    v: LimitViolation,
    time_s: float,
    segments: tuple[int, ...],
    now: float,
    replan: Callable[[Problem, str], PlanResult],
    until: float,
) -> tuple[str, float | None]:
    """The hint of :func:`_limit_error` for a rate limit, checked by planning again.

    No plan is started after ``until`` (:func:`time.perf_counter`) but the first.
    Returns the hint and the speed that fits there (None when none was found).
    """
    problem = result.problem
    traj = problem.trajectory
    assert traj.speeds is not None
    k = traj.primitive_index(time_s)
    power = SPEED_POWER[v.kind]
    points = [(now, v.ratio)]  # (speed, fraction) where it passes, highest speed first
    trials: list[_Trial] = []
    best: _Trial | None = None  # the fastest trial that fits there, whole plans first
    while len(trials) < HINT_PLANS:
        if trials and time.perf_counter() > until:
            break
        if best is None:
            speed = _next_speed(points, power)
            if speed is None and len(points) == 2 and points[1][0] > 0.85 * now:
                speed = 0.8 * now  # a step of a few percent is within the windows' own noise
            elif speed is not None and speed < 0.2 * now and len(points) == 1:
                # a rate hundreds of times its limit is a spike where the nominal holds a
                # joint at a limit, which does not scale: half the speed shows what does
                speed = 0.5 * now
            if speed is None or speed < 0.2 * now:
                break
        else:  # it fits at best.speed and not at points[-1]: aim between them
            assert best.speed is not None
            speed = _between(points[-1], (best.speed, best.here), power)
            if speed <= 1.02 * best.speed:
                break
        changed = replace(problem, trajectory=traj.held_to(segments, speed))
        trial = _trial(problem, changed, v, k, replan, f"at {speed:.3g} m/s")
        if trial is None:
            break
        trial = replace(trial, speed=speed)
        trials.append(trial)
        if trial.here > 1.0 + CHECK_SLACK:
            points.append((speed, trial.here))
        elif best is None or (trial.passes is None) >= (best.passes is None):
            best = trial
        if best is not None and len(points) == 1:
            break  # it fitted at the first estimate: nothing to aim between
    if best is not None:
        assert best.speed is not None
        fit_s, now_s = tell_apart(best.speed, now)
        planned = f"lower {traj.speed_keys(segments, best.speed)}; planned again at that speed"
        if best.passes is None:
            return (
                f"it fits at {fit_s} m/s instead of {now_s} m/s ({planned}: inside every limit)",
                best.speed,
            )
        return (
            f"it fits there at {fit_s} m/s instead of {now_s} m/s ({planned}), but then "
            f"{_passes(best.result, best.passes)}",
            best.speed,
        )
    tried = ", ".join(f"{t.speed:.3g} m/s: {t.here:.3f}" for t in trials)
    measured = f" (planned again at {tried} of the limit)" if trials else ""
    if not trials:  # planning again failed (another error): the estimate, unchecked
        speed = _next_speed(points, power)
        about = max(speed or 0.0, 0.5 * now)
        fit_s, now_s = tell_apart(about, now)
        which = traj.speed_keys(segments, about)
        return (
            f"it would fit at about {fit_s} m/s instead of {now_s} m/s (lower {which}; an "
            "estimate: planning again at that speed failed)",
            None,
        )
    nxt = _next_speed(points, power)
    if nxt is not None and nxt >= 0.2 * now:
        return (
            f"it fits only below {trials[-1].speed:.3g} m/s, about {nxt:.3g} m/s by the rates "
            f"measured{measured} (lower {traj.speed_keys(segments, nxt)})",
            None,
        )
    floor = min(t.here for t in trials)
    if v.ratio - floor > 0.25 * (v.ratio - 1.0):
        slower = f"lowering the speed brings it down to {floor:.3g} of the limit, not inside"
    else:
        slower = "lowering the speed does not help there"
    return f"{slower}{measured}; {_remedy(result, v, k, replan, until)}", None


def _next_speed(points: list[tuple[float, float]], power: int) -> float | None:
    """The speed at which a rate measured at ``points`` (speed, fraction) is just inside.

    From one point, the fraction scales as ``v^power``; from two or more, the last two
    fit ``a v^power + b`` (a part that does not scale: null-space motion), and the aim is
    :data:`_HINT_TARGET` or, nearer a ``b`` close to the limit, halfway from ``b`` to it.
    None when the part that does not scale is outside the limit, or the rate does not
    fall with the speed.
    """
    v1, r1 = points[-1]
    if len(points) == 1:
        return float(v1 * (_HINT_TARGET / r1) ** (1.0 / power))
    v0, r0 = points[-2]
    a = (r0 - r1) / (v0**power - v1**power)
    b = r1 - a * v1**power
    if not (a > 0 and b < 1.0):
        return None
    aim = _HINT_TARGET if b <= 2.0 * _HINT_TARGET - 1.0 else 0.5 * (1.0 + b)
    return float(((aim - b) / a) ** (1.0 / power))


def _between(fails: tuple[float, float], fits: tuple[float, float], power: int) -> float:
    """The speed between two measured (speed, fraction) where the fraction is just inside.

    The fraction taken as linear in ``v^power`` between them (regula falsi), aiming at
    :data:`_HINT_TARGET`: above ``fits``, below ``fails``.
    """
    (vf, rf), (vo, ro) = fails, fits
    aim = max(min(_HINT_TARGET, rf), ro)
    x = vo**power + (aim - ro) * (vf**power - vo**power) / (rf - ro)
    return float(x ** (1.0 / power))


def _trial(
    problem: Problem,
    changed: Problem,
    v: LimitViolation,
    k: int,
    replan: Callable[[Problem, str], PlanResult],
    what: str,
) -> _Trial | None:
    """Plan ``changed`` and measure the limit of ``v`` on primitive ``k`` (None: it failed).

    ``what`` says how ``changed`` differs from ``problem`` (for the notice of a check).
    """
    try:
        res = replan(changed, what)
    except MjplanError:
        return None
    prim = changed.trajectory.primitives[k]
    T = problem.settings.period
    t = res.nominal.t
    # the five-point stencil's reach on either side: a peak may sit on the junction
    near = (t >= prim.t0 - 2 * T) & (t <= prim.t1 + 2 * T)
    limits = problem.settings.limits_of(problem.robot)
    rate = motion_rates(res.q, T)[KINDS.index(v.kind) - 1]
    here = float(np.max(np.abs(rate[near]) / limits.of(v.kind)))
    passes = res.usage_plan.violations
    return _Trial(None, here, passes[0] if passes else None, res)


def _passes(res: PlanResult, w: LimitViolation) -> str:
    """``w`` in a few words: the joint, its limit, when and where."""
    t = float(res.nominal.t[w.index])
    return (
        f"{w.name} passes its {w.kind} limit by {w.ratio:.3g}x at t = {t:.4f} s "
        f"({res.problem.trajectory.where(t)[0]})"
    )


def _remedy(
    result: PlanResult,
    v: LimitViolation,
    k: int,
    replan: Callable[[Problem, str], PlanResult],
    until: float,
) -> str:
    """What else fits where lowering the speed does not, checked by planning again.

    A rate that does not scale with the speed is null-space motion: the joint-limit
    penalty's term, which fades in over ``planner.ramp`` from the start. A longer ramp
    (three and nine times) is tried there, then a third of ``planner.gain``, then no term
    at all; none but the first is started after ``until``.
    """
    problem = result.problem
    s = problem.settings
    other = "move the path or choose another start (planner.seed)"
    if s.gain <= 0:
        return other
    tries: list[tuple[str, NominalSettings]] = []
    if float(result.nominal.t[v.index]) <= s.ramp:
        ramp = max(s.ramp, 0.05)
        tries += [(f"planner.ramp = {f * ramp:.3g} s", replace(s, ramp=f * ramp)) for f in (3, 9)]
    tries.append((f"planner.gain = {s.gain / 3:.3g}", replace(s, gain=s.gain / 3)))
    # without the term nothing moves in the null space; the plan made then shows whether
    # the joints keep their position limits without it
    tries.append(("planner.gain = 0", replace(s, gain=0.0)))
    why = (
        f"the null-space term (planner.gain = {s.gain:g}, faded in over planner.ramp = "
        f"{s.ramp:g} s) moves the joints there at any speed"
    )
    tried: list[str] = []
    for name, settings in tries:
        if tried and time.perf_counter() > until:  # the first is tried whatever the time
            break
        tried.append(name)
        trial = _trial(problem, replace(problem, settings=settings), v, k, replan, f"with {name}")
        if trial is not None and trial.here <= 1.0 + CHECK_SLACK:
            if trial.passes is None:
                return f"{why}: it fits with {name} (planned again: inside every limit)"
            return (
                f"{why}: it fits there with {name} (planned again: then "
                f"{_passes(trial.result, trial.passes)})"
            )
    untried = " or ".join(name for name, _ in tries if name not in tried)
    names = " or ".join(tried)
    also = f" ({untried} not tried: the checks took their time)" if untried else ""
    return f"{why}; planned again with {names}, it still passes{also}: {other}"


def _splice(
    problem: Problem,
    nominal: NominalTrajectory,
    inst: FloatArray,
    windows: list[Window],
    results: list[WindowResult],
    limits: JointLimits,
) -> tuple[FloatArray, list[tuple[JerkCost, JerkCost]]]:
    """Splice every window that improves the plan; return the plan and the window costs.

    Each window is measured over its samples and those the five-point stencil sees across
    its ends: first by how far they pass the joint limits, then in the objective's
    integrand, as a window's own iterations are ranked. One that would take the plan off
    the path or past a joint limit (:func:`_splice_refusal`), or that is no better, keeps
    the nominal and its status says so.
    """
    T = problem.settings.period
    Q = np.array(problem.settings.Q)
    q = nominal.q.copy()
    squared = problem.optimizer.objective == "squared"
    costs: list[tuple[JerkCost, JerkCost]] = []
    for w, res in zip(windows, results, strict=False):  # no results without optimize
        lo, hi = max(w.i0 - 2, 2), min(w.i_f + 3, len(q) - 2)
        before = jerk_cost(inst, T, slice(lo, hi))
        if res.samples is None:
            costs.append((before, before))
            continue
        trial = q.copy()
        snapped = onto_position_limits(res.samples, limits, SPLICE_SNAP)
        trial[w.i0 : w.i_f + 1] = res.samples = snapped
        inst_after = instantaneous_cost(trial[lo - 2 : hi + 2], T, Q)[2:-2]
        after = jerk_cost(inst_after, T)
        # "better" in the objective that was minimized, measured the same way on samples
        obj_before = T * float(np.sum(inst[lo:hi] ** 2)) if squared else before.cost
        obj_after = T * float(np.sum(inst_after**2)) if squared else after.cost
        # the stencils of the rates reach two samples beyond the window on either side
        a, b = max(w.i0 - 4, 0), min(w.i_f + 5, len(q))
        old, new = limit_usage(q[a:b], T, limits), limit_usage(trial[a:b], T, limits)
        refusal = _splice_refusal(problem, nominal, trial, w, old, new, limits)
        old_excess, new_excess = old.excess(), new.excess()
        if refusal is not None:
            res.keep_nominal(refusal)
            res.samples = None
            costs.append((before, before))
        elif new_excess < old_excess or (new_excess == old_excess and obj_after < obj_before):
            # the limits first, as the window's own passes are ranked: where the nominal
            # passes a limit, a window that passes it less is spliced even if its jerk is
            # higher (keeping the limit costs jerk; the nominal would fail the plan)
            q = trial
            costs.append((before, after))
        else:
            res.keep_nominal(
                f"kept nominal because the optimized {problem.optimizer.objective} measure "
                f"{obj_after:.4g} is not below the nominal's {obj_before:.4g}"
            )
            res.samples = None
            costs.append((before, before))
    return q, costs


# the last two: the run's deadline (time.time()) and the window's share of the budget [s]
_Job = tuple[
    Problem, NominalTrajectory, Window, Callable[..., SolveResult], float | None, float | None
]
_FORKED_JOBS: list[_Job] = []  # set before a fork pool starts: workers inherit, not unpickle


def _window_job(job: _Job | int) -> WindowResult:
    problem, nominal, window, nlp, deadline, share = (
        _FORKED_JOBS[job] if isinstance(job, int) else job
    )
    if deadline is not None and share is not None:
        deadline = min(deadline, time.time() + share)
    rows = slice(window.i0, window.i_f + 1)
    target = (
        None
        if nominal.xd is None
        else TaskSample(nominal.t[rows], nominal.x[rows], nominal.xd[:, rows])
    )
    return optimize_window(
        problem.robot,
        problem.task,
        problem.trajectory,
        window,
        (nominal.t, nominal.q),
        np.array(problem.settings.Q),
        problem.optimizer,
        nlp,
        deadline=deadline,
        target=target,
    )


def _optimize_windows(
    problem: Problem,
    nominal: NominalTrajectory,
    windows: list[Window],
    progress: Callable[[int, int], None] | None,
    nlp: Callable[..., SolveResult],
) -> list[WindowResult]:
    """Optimize independent windows, in a process pool when more than one worker is asked."""
    workers = problem.workers or os.cpu_count() or 1
    budget = problem.optimizer.time_budget
    # an absolute wall time, so that it means the same in every worker process; a part is
    # kept for what the windows cannot see: starting the pool and collecting the results
    deadline = time.time() + 0.95 * budget - 0.02 if budget is not None else None
    # each window's share of the budget goes by its length, so that the first windows do
    # not take it all: each worker's windows add up to about the whole budget
    lengths = np.array([w.tf - w.t0 for w in windows])
    lanes = min(workers, len(windows))
    shares = (
        budget * lanes * lengths / lengths.sum()
        if budget is not None and len(windows)
        else [None] * len(windows)
    )
    jobs: list[_Job] = [
        (problem, nominal, w, nlp, deadline, None if sh is None else float(sh))
        for w, sh in zip(windows, shares, strict=True)
    ]
    if workers <= 1 or len(jobs) <= 1:
        results: list[WindowResult] = []
        for job in jobs:
            results.append(_window_job(job))
            if progress is not None:
                progress(len(results), len(jobs))
        return results
    # Longest windows first, so the last to start are short ones and the workers finish
    # together; with fork, the workers inherit the jobs instead of unpickling megabytes each.
    order = sorted(range(len(jobs)), key=lambda i: windows[i].tf - windows[i].t0, reverse=True)
    fork = mp.get_start_method(allow_none=False) == "fork"
    _FORKED_JOBS[:] = jobs if fork else []
    done: dict[int, WindowResult] = {}
    try:
        ctx = mp.get_context("fork") if fork else None
        pool = ProcessPoolExecutor(
            max_workers=min(workers, len(jobs)),
            mp_context=ctx,
            initializer=_worker_init,
            # a forkserver's workers are its children, not ours: nothing to tie them to
            initargs=(os.getpid() if mp.get_start_method() != "forkserver" else None,),
        )
        try:
            with _signals_held():  # the workers are forked here
                futures = {pool.submit(_window_job, i if fork else jobs[i]): i for i in order}
            for fut in as_completed(futures):
                done[futures[fut]] = fut.result()
                if progress is not None:
                    progress(len(done), len(jobs))
        except BaseException:
            _stop_pool(pool)
            raise
        # every result is in: the workers exit on their own (7-12 ms of a fork's teardown on
        # rrrrr_constrained, a seventh of a quarter budget), joined by the pool's thread
        pool.shutdown(wait=False)
    finally:
        _FORKED_JOBS.clear()
    return [done[i] for i in range(len(jobs))]


@contextlib.contextmanager
def _signals_held() -> Iterator[None]:
    """Hold Ctrl-C and SIGTERM back while the pool forks its workers.

    ``os.fork`` runs Python callbacks in the parent right after the fork, and Python
    drops (prints and forgets) an exception that a signal handler raises inside one: a
    signal arriving during a fork would be lost and the run would go on. Held, it is
    delivered when the workers have started, where its exception stops the pool.
    """
    if not hasattr(signal, "pthread_sigmask"):  # not POSIX
        yield
        return
    held = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, held)


def _stop_pool(pool: ProcessPoolExecutor) -> None:
    """Stop a pool after an error, Ctrl-C or the CLI's SIGTERM, without waiting on it.

    ``shutdown`` alone waits for the windows being solved; the workers are killed
    instead. The exception may have struck the pool halfway through starting (then
    ``shutdown(wait=True)`` fails, or waits on a thread that never ran), and what is
    being raised matters more than any cleanup error, so nothing here raises. The
    pool's manager thread, which ends once its workers are gone, is given a moment to:
    Python wakes it again at exit through a pipe it may be closing (3.11 prints an
    ignored ``OSError`` then).
    """
    procs = getattr(pool, "_processes", None) or {}
    manager = getattr(pool, "_executor_manager_thread", None)
    for proc in list(procs.values()):
        with contextlib.suppress(Exception):
            proc.kill()
    with contextlib.suppress(Exception):
        pool.shutdown(wait=False, cancel_futures=True)
    if manager is not None and manager.is_alive():
        manager.join(timeout=2.0)


_PR_SET_PDEATHSIG = 1


def _worker_init(parent: int | None) -> None:
    """Tie a pool worker's life to the process that started it.

    On Linux the kernel kills the worker when its parent dies, however it dies (SIGKILL
    included), so no worker outlives a killed run; elsewhere the pool's own shutdown is
    what stops it. Ctrl-C goes to the whole terminal's process group: the parent handles
    it (and stops the workers), so a worker ignores it instead of printing a traceback.

    Args:
        parent: The planning process's id, or None when the worker is not its child.
    """
    # what a forked worker inherits lives as long as it does: out of the collector, the
    # worker's collections walk only its own objects (and leave the shared pages unwritten)
    gc.freeze()
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)  # not a handler inherited by fork
    if hasattr(signal, "pthread_sigmask"):  # forked while the parent held them back
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT, signal.SIGTERM})
    if parent is None:
        return
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    if os.getppid() != parent:  # the parent died before the line above took effect
        os._exit(1)
