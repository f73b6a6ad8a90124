"""The pipeline: configuration -> robot, task trajectory -> nominal -> jerk -> windows.

:func:`build` turns a :class:`~mjplan.config.RunConfig` into the typed objects the
algorithms take (the one place where config meets the core); :func:`plan` runs them and
returns a :class:`PlanResult`. The segment optimizer plugs in after the windows.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from mjplan.config import RunConfig
from mjplan.disturbance import link_lengths
from mjplan.exceptions import ConvergenceError, MjplanError, ShapeError
from mjplan.metrics import (
    JerkCost,
    JunctionStep,
    Window,
    find_windows,
    instantaneous_cost,
    jerk_cost,
    junction_steps,
)
from mjplan.nominal import JointLimitPenalty, NominalSettings, NominalTrajectory, plan_nominal
from mjplan.optimize.solver import SolveResult, solve
from mjplan.optimize.window import OptimizerSettings, WindowResult, optimize_window
from mjplan.projection import project_to_task
from mjplan.robot import Robot
from mjplan.study import CompensationSettings
from mjplan.tasks import TaskSpace
from mjplan.trajectory import TaskTrajectory

FloatArray = NDArray[np.float64]


class UnreachableError(MjplanError):
    """A via point the tool cannot reach.

    Attributes:
        index: Index of the via point.
        residual: Task error left by the projection.
    """

    def __init__(self, message: str, index: int, residual: float) -> None:
        super().__init__(message)
        self.index = index
        self.residual = residual


@dataclass(frozen=True)
class Problem:
    """Everything a run needs, built from a configuration.

    Attributes:
        robot: The robot. task: The task space. trajectory: The task trajectory.
        settings: Nominal planner settings. seed: Seed pose [rad or m].
        threshold: Window threshold. lead: Window lead-in/out [s].
    """

    robot: Robot
    task: TaskSpace
    trajectory: TaskTrajectory
    settings: NominalSettings
    seed: FloatArray
    threshold: float
    lead: float
    optimizer: OptimizerSettings = field(default_factory=OptimizerSettings)
    workers: int | None = None
    compensation: CompensationSettings | None = None


@dataclass(frozen=True)
class PlanResult:
    """The outcome of :func:`plan`.

    Attributes:
        problem: The problem that was solved.
        nominal: The nominal trajectory.
        inst_nominal: Instantaneous jerk cost of the nominal at every sample.
        nominal_cost: Integral cost and peak of the nominal.
        windows: The high-jerk windows.
        timings: Wall-clock seconds per stage (``nominal_s``, ``optimize_s``, ``total_s``).
        q: The plan: the nominal with every improved window spliced in, shape (N, n).
        inst_plan: Instantaneous jerk cost of the plan at every sample.
        plan_cost: Integral cost and peak of the plan.
        window_results: One result per window (same order as ``windows``).
        window_costs: Per window, the measured (nominal, plan) cost over its samples.
        junctions: Per window, the jerk step its splice makes at its start and its end
            (zero steps where the nominal is kept).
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
    junctions: list[tuple[JunctionStep, JunctionStep]] = field(default_factory=list)


def _via_values(task: TaskSpace, cfg: RunConfig) -> FloatArray:
    rows = []
    for i, p in enumerate(cfg.trajectory.via):
        row = np.asarray(p, dtype=float)
        if task.name == "pose" and cfg.trajectory.orientation == "rpy":
            if row.shape != (6,):
                raise ShapeError(
                    f"via point {i} has {row.size} values; a pose with rpy orientation needs 6 "
                    "(x, y, z, roll, pitch, yaw)"
                )
            quat = pin.Quaternion(pin.rpy.rpyToMatrix(*row[3:])).coeffs()
            row = np.concatenate([row[:3], quat])
        rows.append(task.check_value(row, f"via point {i}"))
    return np.stack(rows)


def build(cfg: RunConfig) -> Problem:
    """Build the robot, task, trajectory and planner settings of a configuration.

    Raises:
        MjplanError: Any of its subclasses for a bad robot, task, trajectory or setting.
    """
    rc = cfg.robot
    if (rc.urdf is None) == (rc.example is None):
        raise ShapeError("robot: give exactly one of `urdf` (a file) or `example` (a name)")
    if rc.urdf is not None:
        if rc.tool_frame is None:
            raise ShapeError("robot.tool_frame is required with robot.urdf")
        robot = Robot.from_urdf(
            cfg.base_dir / rc.urdf,
            rc.tool_frame,
            joints=list(rc.joints) if rc.joints else None,
            q_locked=dict(rc.locked),
        )
    else:
        robot = Robot.from_example(
            str(rc.example),
            rc.tool_frame,
            joints=list(rc.joints) if rc.joints else None,
            q_locked=dict(rc.locked),
        )
    task = TaskSpace(cfg.task_space)
    task.require_redundancy(robot.nq)
    tc = cfg.trajectory
    trajectory = TaskTrajectory.lspb(
        task,
        _via_values(task, cfg),
        tc.speeds,
        tc.blend_radius,
        start_at_rest=tc.start_at_rest,
        end_at_rest=tc.end_at_rest,
    )
    pc = cfg.planner
    Q = pc.Q if pc.Q is not None else tuple([1.0] * robot.nq)
    if len(Q) != robot.nq or any(not w > 0 for w in Q):
        raise ShapeError(
            f"planner.Q = {list(Q)} must have {robot.nq} entries > 0, one per joint "
            f"{robot.joint_names}"
        )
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
    settings = NominalSettings(
        period=pc.period, Q=tuple(Q), gain=pc.gain, penalty=penalty, sigma_min=pc.sigma_min
    )
    seed = robot.check_q(pc.seed if pc.seed is not None else robot.neutral(), "planner.seed")
    oc = cfg.optimizer
    if not 3 <= oc.line_order <= oc.max_order:
        raise ShapeError(
            f"optimizer.line_order = {oc.line_order} must be between 3 and max_order "
            f"({oc.max_order})"
        )
    if oc.order_step < 1 or oc.max_order < 3 or oc.eps <= 0 or oc.rho <= 0:
        raise ShapeError(
            f"optimizer settings order_step={oc.order_step} (>= 1), max_order={oc.max_order} "
            f"(>= 3), eps={oc.eps} (> 0), rho={oc.rho} (> 0) are out of range"
        )
    if oc.max_mesh_iterations is not None and oc.max_mesh_iterations < 1:
        raise ShapeError(f"optimizer.max_mesh_iterations = {oc.max_mesh_iterations} must be >= 1")
    if oc.workers is not None and oc.workers < 1:
        raise ShapeError(f"optimizer.workers = {oc.workers} must be >= 1")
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
    if cc.sensor_delay < 0:
        raise ShapeError(f"compensator.sensor_delay = {cc.sensor_delay} must be >= 0 periods")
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
    settings.gains(cfg.planner.period)  # refuse unstable poles now, not after planning
    if cc.rate_time_constant is not None and cc.rate_time_constant < cfg.planner.period:
        raise ShapeError(
            f"compensator.rate_time_constant = {cc.rate_time_constant} s must be at least one "
            f"period ({cfg.planner.period} s), or null for the thesis's algorithm"
        )
    return settings


def check_reachable(problem: Problem) -> FloatArray:
    """Project the seed onto every via point in turn; return the poses.

    Raises:
        UnreachableError: A via point the tool cannot reach, with its index and residual.
    """
    robot = problem.robot
    lo, hi = robot.lower, robot.upper
    revolute = np.array([j.kind == "revolute" for j in robot.chain])
    poses = []
    for i, x in enumerate(problem.trajectory.via):
        q = problem.seed
        where = f"via point {i} {np.round(x, 6).tolist()} is out of reach of robot {robot.name!r}"
        # Newton ignores joint limits: clip into them and project again, a few times
        for _ in range(20):
            try:
                # unweighted: this only asks whether the point is reachable
                q = project_to_task(robot, problem.task, q, x, max_iter=200).q
            except ConvergenceError as e:
                raise UnreachableError(
                    f"{where}: the closest pose found leaves a task error of {e.residual:.3e}",
                    index=i,
                    residual=e.residual,
                ) from e
            # a revolute joint outside its limits may be inside them a turn away
            for shift in (2 * np.pi, -2 * np.pi):
                moved = revolute & ((q < lo) | (q > hi)) & (q + shift >= lo) & (q + shift <= hi)
                q = np.where(moved, q + shift, q)
            outside = (q < lo - 1e-9) | (q > hi + 1e-9)
            if not outside.any():
                break
            q_out = q
            q = np.clip(q, lo, hi)
        else:
            j = int(np.flatnonzero(outside)[0])
            x_clip = problem.task.value(robot.placement(q))
            residual = float(np.linalg.norm(problem.task.error(x_clip, x)))
            raise UnreachableError(
                f"{where} within its joint limits: it needs {robot.joint_names[j]} = "
                f"{q_out[j]:.4g} (limits [{lo[j]:.4g}, {hi[j]:.4g}]); within the limits the "
                f"task error stays {residual:.3e}",
                index=i,
                residual=residual,
            )
        poses.append(q)
    return np.stack(poses)


def plan(
    problem: Problem,
    *,
    optimize: bool = True,
    progress: Callable[[int, int], None] | None = None,
    nlp: Callable[..., SolveResult] = solve,
) -> PlanResult:
    """Run the pipeline: nominal, jerk, windows, and (by default) the segment optimizer.

    Args:
        problem: The built problem.
        optimize: Optimize the high-jerk windows (Algorithm 3.1) and splice them in.
        progress: Called as ``progress(done, total)`` after each window (for the CLI).
        nlp: The NLP solver of each mesh (default: mjplan's SQP on Clarabel); the
            benchmarks pass the thesis's way here. Must be picklable for the pool.
    """
    t_start = time.perf_counter()
    check_reachable(problem)
    t0 = time.perf_counter()
    nominal = plan_nominal(
        problem.robot, problem.task, problem.trajectory, problem.seed, problem.settings
    )
    nominal_s = time.perf_counter() - t0
    T = problem.settings.period
    Q = np.array(problem.settings.Q)
    inst = instantaneous_cost(nominal.q, T, Q)
    # windows closer than the lead merge: two splices a few samples apart interact
    windows = find_windows(nominal.t, nominal.q, inst, problem.threshold, problem.lead)
    t1 = time.perf_counter()
    results = _optimize_windows(problem, nominal, windows, progress, nlp) if optimize else []
    q, costs = _splice(problem, nominal.q, inst, windows, results)
    junctions = [
        junction_steps(q, nominal.q, nominal.t, Q, w.i0, w.i_f) for w in windows[: len(results)]
    ]
    inst_plan = instantaneous_cost(q, T, Q)
    return PlanResult(
        problem=problem,
        nominal=nominal,
        inst_nominal=inst,
        nominal_cost=jerk_cost(inst, T),
        windows=windows,
        timings={
            "nominal_s": nominal_s,
            "optimize_s": time.perf_counter() - t1,
            "total_s": time.perf_counter() - t_start,
        },
        q=q,
        inst_plan=inst_plan,
        plan_cost=jerk_cost(inst_plan, T),
        window_results=results,
        window_costs=costs,
        junctions=junctions,
    )


def _splice(
    problem: Problem,
    q_nominal: FloatArray,
    inst: FloatArray,
    windows: list[Window],
    results: list[WindowResult],
) -> tuple[FloatArray, list[tuple[JerkCost, JerkCost]]]:
    """Splice every window that lowers the objective; return the plan and the window costs.

    Each window is measured over its samples and those the five-point stencil sees across
    its ends, in the objective's integrand; one that is not better keeps the nominal and
    its status says so.
    """
    T = problem.settings.period
    Q = np.array(problem.settings.Q)
    q = q_nominal.copy()
    squared = problem.optimizer.objective == "squared"
    costs: list[tuple[JerkCost, JerkCost]] = []
    for w, res in zip(windows, results, strict=False):  # no results without optimize
        lo, hi = max(w.i0 - 2, 2), min(w.i_f + 3, len(q) - 2)
        before = jerk_cost(inst, T, slice(lo, hi))
        if res.samples is None:
            costs.append((before, before))
            continue
        trial = q.copy()
        trial[w.i0 : w.i_f + 1] = res.samples
        inst_after = instantaneous_cost(trial[lo - 2 : hi + 2], T, Q)[2:-2]
        after = jerk_cost(inst_after, T)
        # "better" in the objective that was minimized, measured the same way on samples
        obj_before = T * float(np.sum(inst[lo:hi] ** 2)) if squared else before.cost
        obj_after = T * float(np.sum(inst_after**2)) if squared else after.cost
        if obj_after < obj_before:
            q = trial
            costs.append((before, after))
        else:
            res.finish(
                "kept_nominal",
                f"kept nominal because the optimized {problem.optimizer.objective} measure "
                f"{obj_after:.4g} is not below the nominal's {obj_before:.4g} ({res.status})",
            )
            res.samples = None
            costs.append((before, before))
    return q, costs


_Job = tuple[Problem, NominalTrajectory, Window, Callable[..., SolveResult]]
_FORKED_JOBS: list[_Job] = []  # set before a fork pool starts: workers inherit, not unpickle


def _window_job(job: _Job | int) -> WindowResult:
    problem, nominal, window, nlp = _FORKED_JOBS[job] if isinstance(job, int) else job
    return optimize_window(
        problem.robot,
        problem.task,
        problem.trajectory,
        window,
        (nominal.t, nominal.q),
        np.array(problem.settings.Q),
        problem.optimizer,
        nlp,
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
    jobs: list[_Job] = [(problem, nominal, w, nlp) for w in windows]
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
        with ProcessPoolExecutor(max_workers=min(workers, len(jobs)), mp_context=ctx) as pool:
            futures = {pool.submit(_window_job, i if fork else jobs[i]): i for i in order}
            for fut in as_completed(futures):
                done[futures[fut]] = fut.result()
                if progress is not None:
                    progress(len(done), len(jobs))
    finally:
        _FORKED_JOBS.clear()
    return [done[i] for i in range(len(jobs))]
