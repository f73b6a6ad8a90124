"""Algorithm 3.1 for one window: parametrize, transcribe, solve, test, re-mesh, repeat.

The result carries everything the report shows about the window (Tables 5.3-5.6): the z
joints, the starts tried, the mesh at each iteration with its estimated (order n) and
checked (order n + 2) cost, evaluation and solve counts, timings, the joint samples to
splice, and in words what stopped it.

Every closure on the way (the start, the solve, the convergence test, the re-meshing, the
samples) is guarded the way the SQP guards its trial steps: a mesh iteration whose closure
fails is not taken. The window steps back to the best iteration so far and, when the
chosen z is what broke (the closure has no solution near the motion, J_m singular),
re-chooses z along that iteration's motion (the re-parametrization of chapter 7, for the
whole window) and carries on; when no better z exists it stops and keeps the best.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from mjplan.exceptions import MjplanError, ShapeError
from mjplan.kinematics import task_value_jacobian
from mjplan.limits import CHECK_SLACK, JointLimits, limit_usage, motion_rates, stroke
from mjplan.metrics import Window
from mjplan.optimize.manifold import (
    ClosureError,
    Parametrization,
    chart_quality,
    choose_z,
    choose_z_along,
)
from mjplan.optimize.mesh import (
    MIN_LENGTH,
    MIN_ORDER,
    Element,
    converged,
    hold_ends,
    initial_mesh,
)
from mjplan.optimize.operators import operators
from mjplan.optimize.problem import Objective, WindowProblem, end_conditions
from mjplan.optimize.remesh import (
    check_times,
    ensure_freedom,
    interpolate,
    refine_all,
    remesh,
    split_at,
    split_ends,
)
from mjplan.optimize.solver import SolveResult, solve
from mjplan.optimize.splice import Fade, measured_cost, nominal_offset, splice_samples
from mjplan.robot import Robot
from mjplan.tasks import TaskSpace
from mjplan.trajectory import TaskSample, TaskTrajectory

FloatArray = NDArray[np.float64]

Splice = Literal["c2", "c3"]
SqpModel = Literal["secant", "gauss_newton"]
# What stopped a window; ``WindowResult.status`` says it in words.
STOPS = (
    "converged",
    "mesh_cap",
    "element_budget",
    "mesh_limit",
    "closure_failed",
    "kept_nominal",
    "time_budget",
    "error",
)


@dataclass(frozen=True)
class OptimizerSettings:
    """Settings of the segment optimizer (see the README's configuration table).

    ``line_order``: starting order of the first mesh's elements off the blends. The thesis
    starts them at 3; a cubic there can hold the first solve in a worse local minimum that
    later refinement does not leave (one RRRRR window settled 6 % above the optimum that
    tight settings find), so the default is 5.

    ``extra_starts``: line orders of further starts. Each is solved on its own first mesh,
    carried onto the first mesh of ``line_order`` and solved there to ``start_tol``; only if
    its spliced samples then measure lower in the objective than the best start's is it
    solved on to ``sqp_tol``, and it continues. With ``sqp_model`` ``gauss_newton`` a cubic
    start (3) finds the better of two minima on one RRRRR window (see
    ``bench/bench_optimum.py --starts-only``), but on no other window of the shipped
    configs, nor on any of 66 random plans by more than 0.1 %; with the secant model it
    finds the same minimum as the quintic start on every thesis window. It adds about a
    third to every window's time: none by default.

    ``sqp_model``: the ``squared`` SQP's model (:func:`~mjplan.optimize.solver.solve`):
    ``secant`` adds to Gauss-Newton a secant estimate of the residuals' own curvature
    (:class:`~mjplan.optimize.solver.Curvature`), ``gauss_newton`` is without it. The
    secant model's steps predict the decrease better where the jerk stays large, which
    cuts most of the solve's tail of short steps on rrrrr's windows (see
    ``bench/bench_sqp_model.py``); an ``nlp`` other than mjplan's SQP is passed
    ``secant=False`` for ``gauss_newton`` and nothing for ``secant``.

    ``splice``: ``c3`` also matches the jerk at both window ends (no jerk step where the
    window joins the nominal); ``c2`` matches position, velocity and acceleration only.

    ``chart_min``: re-choose z for the rest of the window when the chosen joints' chart
    quality (:func:`~mjplan.optimize.manifold.chart_quality`) falls below this at some node
    of an iteration and another choice does at least twice as well there.

    ``confirm``: besides eq. 3.3.29 on every element, require the optimum to move by less
    than ``eps`` (relative) when the whole mesh is refined once more.

    ``end_length``, ``end_order``, ``end_turn``: a C3 window's held end elements [s], their
    order (None: :attr:`held_order`), and the time over which the snap penalty on them lets
    the jerk turn [s] (see :func:`~mjplan.optimize.mesh.hold_ends` and
    ``WindowProblem._snap_rows``).

    ``sqp_tol``: the SQP's tolerance (relative decrease, predicted or achieved) on a mesh
    that is measured: a tenth of ``eps``, the mesh's own relative accuracy, since a mesh is
    accepted only when the next one settles within ``eps`` of it. Tighter buys nothing the
    transcription keeps: at 1e-5, rrrrr's 12 windows spent 36 of their 166 cost
    evaluations (11 of 25 on the slowest) on the last 1e-4 of a mesh's cost, where the
    next mesh moves the cost by 1e-3 anyway (see ``bench/bench_sqp_model.py --tol``).
    Once a window's margins are raised (its samples passed a limit, :func:`_tighten`)
    its passes are solved to a tenth of it: they move the motion by millionths of a
    stroke, below the cost's tolerance, and solved to ``sqp_tol`` a random planar6
    window there settled on the same three-element mesh twice, with its samples 2e-7 m
    past a stroke end, and kept its nominal.

    ``start_tol``: SQP tolerance of an extra start on its own mesh and, at first, on the
    first mesh (it only picks a basin; one that wins is solved to ``sqp_tol`` there).

    ``limits``: joint limits every Gauss node keeps (position, velocity, acceleration,
    jerk; the SQP's subproblems take them as elastic rows), and every sample of a kept
    iteration: an iteration whose samples pass a limit is kept only when none keeps them.

    ``time_budget``, ``window_time_budget``: wall time [s] the run's windows may take
    together, and each window. When it runs out, the SQP stops at its current iterate,
    that pass is measured like any other, and the window keeps its best iteration so far
    (a window not yet started keeps the nominal); its stop is ``time_budget``.
    """

    objective: Objective = "squared"
    limits: JointLimits | None = None
    eps: float = 1e-3
    rho: float = 3.0
    order_step: int = 2
    max_order: int = 8
    line_order: int = 5
    max_mesh_iterations: int | None = None
    max_elements: int = 60
    sqp_tol: float = 1e-4
    sqp_max_iter: int = 60
    confirm: bool = True
    splice: Splice = "c3"
    extra_starts: tuple[int, ...] = ()
    sqp_model: SqpModel = "secant"
    chart_min: float = 0.02
    end_length: float = 0.1
    end_order: int | None = None
    end_turn: float = 0.02
    start_tol: float = 1e-3
    time_budget: float | None = None
    window_time_budget: float | None = None

    def __post_init__(self) -> None:
        if self.splice not in ("c2", "c3"):
            raise ShapeError(f"optimizer.splice = {self.splice!r} must be 'c3' or 'c2'")
        if self.sqp_model not in ("secant", "gauss_newton"):
            raise ShapeError(
                f"optimizer.sqp_model = {self.sqp_model!r} must be 'secant' or 'gauss_newton'"
            )
        bad = [k for k in self.extra_starts if not MIN_ORDER <= k <= self.max_order]
        if bad:
            raise ShapeError(
                f"optimizer.extra_starts = {list(self.extra_starts)}: each line order must be "
                f"between {MIN_ORDER} and max_order ({self.max_order}); {bad} are not"
            )
        if not 0.0 <= self.chart_min < 1.0:
            raise ShapeError(f"optimizer.chart_min = {self.chart_min} must be in [0, 1)")

    @property
    def held_order(self) -> int:
        """The held end elements' order: ``end_order``, or 8 (``squared``) or 6 (``norm``).

        Neither above ``max_order``.

        ``squared`` prices the snap on them, and that price sets how fast the jerk turns; the
        order only has to leave the turn room. At 6 the jerk on a held element is a cubic,
        too stiff to turn the jerk and then follow the window's own: the jerk stepped where
        the held element meets its neighbour, and every refinement of that neighbour
        sharpened the step a little more (a C3 join cannot hold a jerk the cost does not
        price) and lowered the cost by about 1e-3, so one RRRTT window took six mesh
        iterations and ended 9 % above what order 8 finds in two. ``norm`` prices no snap
        (a squared term would swamp it), so there the order is what bounds the turn: at 8,
        rrrtt_constrained's ``norm`` peak rose from 2488 to 4745.
        """
        if self.end_order is not None:
            return self.end_order
        return min(8 if self.objective == "squared" else 6, self.max_order)

    @property
    def continuity(self) -> int:
        """Derivatives matched at the window ends: 3 for ``c2``, 4 for ``c3``."""
        return 4 if self.splice == "c3" else 3


@dataclass(frozen=True)
class MeshIteration:
    """One pass of Algorithm 3.1 on a mesh.

    Attributes:
        elements: (t0, t1, order) of each element.
        free_variables: Unknowns minus constraints.
        estimated_cost: Sum of element costs at their orders (what the SQP minimized).
        checked_cost: Sum at orders n + 2 (eq. 3.3.29's I_{n+2}).
        actual_cost: The five-point measure of the window's samples, with the nominal's
            around them (Table 5.4's actual cost; the measure the report uses).
        measured_objective: The same samples measured by the objective (the integral of
            the jerk norm for ``norm``, of its square for ``squared``): the iteration
            kept is the one lowest in it.
        converged_elements: How many elements passed the test.
        evaluations: Cost evaluations in this pass. qp_solves: Clarabel solves.
        z_trace: This pass's z joints at every 10th sample of the window, shape (K, r),
            for Fig. 5.16.
        z_times: The times of ``z_trace`` [s].
        z_joints: The z joints of this pass (they change where z was re-chosen).
        chart_quality: The smallest chart quality of these z joints over the Gauss nodes.
    """

    elements: list[tuple[float, float, int]]
    free_variables: int
    estimated_cost: float
    checked_cost: float
    actual_cost: float
    measured_objective: float
    converged_elements: int
    evaluations: int
    qp_solves: int
    z_trace: FloatArray = field(default_factory=lambda: np.zeros((0, 0)))
    z_times: FloatArray = field(default_factory=lambda: np.zeros(0))
    z_joints: tuple[str, ...] = ()
    chart_quality: float = float("nan")


@dataclass(frozen=True)
class StartOutcome:
    """One start tried on the first mesh.

    Attributes:
        line_order: The line order of the mesh the start was first solved on.
        measured_objective: The objective of its spliced samples on the first mesh (inf
            when it failed).
        solve_s: Wall time of the start [s].
        error: Why it failed, or None.
    """

    line_order: int
    measured_objective: float
    solve_s: float
    error: str | None = None


@dataclass
class WindowResult:
    r"""What optimizing one window produced.

    Attributes:
        t0, tf: Window [s]. i0, i_f: Its sample indices.
        z_joints: Names of the z joints the window started with.
        status: What stopped the window, in words.
        stop: The same as one of :data:`STOPS`.
        iterations: The mesh iterations. samples: Joint samples i0..i_f, or None.
        kept: The mesh iteration whose samples are kept (0-based), or None.
        starts: The starts tried on the first mesh.
        z_changes: Where z was re-chosen: (mesh iteration, old joints, new joints, why).
        notes: Other steps taken on the way, in words (elements split where z left the
            chart between nodes).
        exact_peak: Largest :math:`\|q'''\|_Q` of the optimized motion at the samples,
            from the interpolant itself (not from differences).
        evaluations, gradients, qp_solves: Totals over every start and pass.
        solve_s: Wall time [s].
    """

    t0: float
    tf: float
    i0: int
    i_f: int
    z_joints: list[str]
    status: str
    stop: str = "error"
    iterations: list[MeshIteration] = field(default_factory=list)
    samples: FloatArray | None = None
    kept: int | None = None
    starts: list[StartOutcome] = field(default_factory=list)
    z_changes: list[tuple[int, list[str], list[str], str]] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    exact_peak: float = 0.0
    evaluations: int = 0
    gradients: int = 0
    qp_solves: int = 0
    solve_s: float = 0.0

    @property
    def elements(self) -> int:
        """Elements of the final mesh."""
        return len(self.iterations[-1].elements) if self.iterations else 0

    @property
    def free_variables(self) -> int:
        """Free variables of the final mesh."""
        return self.iterations[-1].free_variables if self.iterations else 0

    def finish(self, stop: str, words: str) -> None:
        """Set what stopped the window, adding which iteration is kept and z's changes."""
        if stop not in STOPS:  # pragma: no cover - a programming error
            raise ShapeError(f"stop {stop!r} is not one of {STOPS}")
        self.stop = stop
        kept = ""
        if self.kept is not None and stop != "converged":
            kept = f"; kept mesh iteration {self.kept + 1} of {len(self.iterations)}"
        changes = "".join(
            f"; z re-chosen at mesh iteration {it + 1} ({', '.join(a)} -> {', '.join(b)}: {why})"
            for it, a, b, why in self.z_changes
        )
        self.status = words + kept + changes + "".join(f"; {n}" for n in _told(self.notes))

    def keep_nominal(self, why: str) -> None:
        """Mark the window as not spliced, saying why before what the optimizer did."""
        self.stop = "kept_nominal"
        self.status = f"{why} ({self.status})"


# a note of _tighten's that a window can make once per pass of every mesh
_RAISED = "solved again with the nodes kept "


def _told(notes: list[str]) -> list[str]:
    """The notes as a status tells them: many raised margins counted, the last one said.

    A window riding a limit raises its margins on every mesh iteration; its status listed
    each time (a pr2 window said it 29 times, in 9,000 characters).
    """
    raised = [n for n in notes if n.startswith(_RAISED)]
    if len(raised) <= 2:
        return notes
    last = len(notes) - 1 - notes[::-1].index(raised[-1])  # where the last one was said
    summary = (
        f"solved again {len(raised)} times with the nodes kept further inside a limit its "
        f"samples passed (the last time the nodes kept {raised[-1][len(_RAISED) :]})"
    )
    before = [n for n in notes[:last] if not n.startswith(_RAISED)]
    return [*before, summary, *notes[last + 1 :]]


@dataclass
class _Pass:
    """One mesh's transcription, solved, checked and sampled."""

    problem: WindowProblem
    z: FloatArray
    solve: SolveResult
    element_costs: FloatArray = field(default_factory=lambda: np.zeros(0))
    checked: list[float] = field(default_factory=list)
    ok: list[bool] = field(default_factory=list)
    samples: FloatArray | None = None
    actual: float = float("inf")
    objective: float = float("inf")
    excess: float = 0.0  # how far its samples pass a joint limit (0: inside every one)


@dataclass
class _Context:
    """What every pass of one window shares."""

    robot: Robot
    task: TaskSpace
    trajectory: TaskTrajectory
    window: Window
    reference: tuple[FloatArray, FloatArray]
    Q: FloatArray
    settings: OptimizerSettings
    nlp: Callable[..., SolveResult]
    result: WindowResult
    fades: dict[tuple[int, ...], Fade] = field(default_factory=dict)
    best: _Pass | None = None
    deadline: float | None = None  # wall time (time.time()) the window must end by
    # how long measuring the last pass took (before the first is measured: how long its
    # start's closure at the nodes took, work of the same kind and about the same size)
    measure_s: float = 0.0
    # how far inside each limit the nodes keep (WindowProblem's margins); raised where the
    # samples between the nodes passed a limit, and half the raise kept for the next mesh
    margins: FloatArray | None = None
    # margins set to _GUARD everywhere once raising them did not help (raised from there,
    # never reset to the guard again)
    guarded: bool = False
    # the exact penalty's price, in units of solver.LIMIT_PRICE: raised for a second run
    # of a window whose every iteration ended outside a limit (see _solve_priced)
    price_scale: float = 1.0
    _target: TaskSample | None = None
    # the motion the first mesh starts from, at sample_times() (None: the minimum-jerk guess)
    start: FloatArray | None = None

    def out_of_time(self) -> bool:
        """Whether the time left is no more than what a pass's end takes (:meth:`reserve`)."""
        return self.deadline is not None and time.time() >= self.deadline - self.reserve()

    def reserve(self) -> float:
        """What a pass takes after its SQP, and the window after its last pass [s].

        Measuring the pass (the convergence test and the samples' closure), then the kept
        pass's exact peak (a closure with the jets at every sample): each about
        ``measure_s``. Kept out of the SQP's time, or every window ends that much past its
        deadline (7-26 ms each, median 17, on rrrrr_constrained with a 0.3 s budget,
        serially; the last windows of the run were then left nothing).
        """
        return 2.0 * self.measure_s

    def sample_times(self) -> FloatArray:
        """The nominal's sample times inside the window [s] (where a pass is spliced)."""
        return self.reference[0][self.window.i0 : self.window.i_f + 1]

    def target(self) -> TaskSample:
        """The task at :meth:`sample_times`, sampled once: every pass is measured there."""
        if self._target is None:
            self._target = self.trajectory.sample(self.sample_times())
        return self._target

    def names(self, par: Parametrization) -> list[str]:
        return [self.robot.joint_names[i] for i in par.z]

    def ends(self, continuity: int | None = None) -> tuple[int, int]:
        """Conditions per z joint at the window's start and end."""
        k = self.settings.continuity if continuity is None else continuity
        return end_conditions(self.window.start, k), end_conditions(self.window.end, k)

    def first_mesh(self, line_order: int, continuity: int | None = None) -> list[Element]:
        w, tr, s = self.window, self.trajectory, self.settings
        ends = self.ends(continuity)
        mesh = initial_mesh(
            w.t0,
            w.tf,
            tr.breakpoints,
            lambda t: tr.kind_at(t) == "blend",
            line_order=line_order,
            # room for refinement inside the element budget
            max_elements=max(4, s.max_elements // 3),
        )
        if 4 in ends:
            mesh = hold_ends(mesh, s.end_length, s.held_order, (ends[0] == 4, ends[1] == 4))
        return ensure_freedom(mesh, ends, s.max_order)


def optimize_window(
    robot: Robot,
    task: TaskSpace,
    trajectory: TaskTrajectory,
    window: Window,
    reference: tuple[FloatArray, FloatArray],
    Q: FloatArray,
    settings: OptimizerSettings,
    nlp: Callable[..., SolveResult] = solve,
    *,
    deadline: float | None = None,
    target: TaskSample | None = None,
    start: FloatArray | None = None,
) -> WindowResult:
    """Optimize one window (Algorithm 3.1) and sample the result at the window's samples.

    Args:
        robot: The robot.
        task: The task space.
        trajectory: The task trajectory.
        window: The window, with boundary states from the nominal.
        reference: The nominal's ``(t, q)`` samples (warm starts for the closure).
        Q: Joint weight diagonal.
        settings: Optimizer settings.
        nlp: The NLP solver for one mesh, ``nlp(problem, z0, tol=, max_iter=)`` (and
            ``deadline=`` when a time budget is set, ``secant=False`` with ``sqp_model``
            ``gauss_newton``); the benchmarks pass the thesis's way (SLSQP with finite
            differences) here.
        deadline: Wall time (:func:`time.time`) by which the run's windows must end
            (``settings.time_budget``); ``settings.window_time_budget`` may end it earlier.
        target: The task at the window's samples (``reference``'s times from
            ``window.i0`` to ``window.i_f``), as ``trajectory.sample`` gives it, when the
            caller has it (the nominal sampled it); None: sampled here.
        start: A motion to start the first mesh from, in place of the minimum-jerk guess:
            joint positions at the window's samples (``reference``'s times from
            ``window.i0`` to ``window.i_f``), shape (i_f - i0 + 1, nq) [rad or m]. Its z
            joints at the nodes (moved onto the boundary conditions) are the SQP's start
            and its positions the closure's. The SQP finds a local minimum, and which one
            depends on where it starts: a motion from elsewhere (a previous plan, another
            solver's) starts it in that motion's basin.

    Returns:
        The result; its status says in words what stopped it, and ``samples`` is None when
        no mesh iteration could be sampled.

    Raises:
        ShapeError: ``start`` is not one row of finite joint positions per window sample.
    """
    t_start = time.perf_counter()
    if start is not None:
        start = _checked_start(start, window, robot.nq)
    J0 = task_value_jacobian(robot, task, window.start.q[None])[1][0]
    par = choose_z(J0, robot.nq - task.m)
    result = WindowResult(
        t0=window.t0,
        tf=window.tf,
        i0=window.i0,
        i_f=window.i_f,
        z_joints=[robot.joint_names[i] for i in par.z],
        status="",
    )
    ctx = _Context(robot, task, trajectory, window, reference, np.asarray(Q), settings, nlp, result)
    ctx._target = target  # the nominal's samples, when given: target() samples no more
    ctx.start = start
    budget = "optimizer.time_budget"  # the key whose deadline binds, for the status
    if settings.window_time_budget is not None:
        own = time.time() + settings.window_time_budget
        if deadline is None or own <= deadline:
            budget = "optimizer.window_time_budget"
        deadline = own if deadline is None else min(deadline, own)
    ctx.deadline = deadline
    if ctx.out_of_time():
        result.finish(
            "time_budget",
            f"not optimized: the time budget ({budget}) ran out before the window started; "
            "the nominal is kept",
        )
        result.solve_s = time.perf_counter() - t_start
        return result
    try:
        first = _first_pass(ctx, par)
        if first is not None:
            _refine_until_done(ctx, first)
            _solve_priced(ctx, par)
    except MjplanError as e:
        result.finish("error", f"stopped by an error: {e}")
    if ctx.best is not None:
        result.samples = ctx.best.samples
        result.exact_peak = _exact_peak(ctx, ctx.best)
    result.solve_s = time.perf_counter() - t_start
    return result


def _checked_start(start: FloatArray, window: Window, nq: int) -> FloatArray:
    """``optimize_window``'s ``start``, as floats, or a ShapeError naming what is wrong."""
    rows = window.i_f - window.i0 + 1
    try:
        q = np.asarray(start, dtype=float)
    except (TypeError, ValueError) as e:
        raise ShapeError(
            f"start is not an array of joint positions ({e}): it must have shape ({rows}, {nq})"
        ) from None
    if q.shape != (rows, nq):
        raise ShapeError(
            f"start has shape {q.shape}: a window of samples {window.i0} .. {window.i_f} "
            f"starts from one row of {nq} joint positions per sample, shape ({rows}, {nq})"
        )
    if not np.isfinite(q).all():
        raise ShapeError("start has NaN or infinite joint positions: every one must be finite")
    return q


def _solve_priced(ctx: _Context, par: Parametrization) -> None:
    """Run a window again with the limits priced higher where it ended outside them.

    The SQP's exact penalty prices a unit of limit violation at ``LIMIT_PRICE`` times the
    start's cost. Where the optimum rides a limit the polynomials cannot follow exactly (a
    telescoping joint held at its stroke end through half a window), the limit's multiplier
    can be higher than that: every SQP then settles micrometres outside, no raised margin
    and not the guard bring it inside, and the window would keep the nominal (bench_random's
    planar6 path 13: 5.2 against an optimum of 0.12, for 5e-6 m). Where the best iteration
    passes a limit by no more than ``_MAX_OVERSHOOT`` of it, the window is run once more
    from its first mesh, margins reset, with the price ``_PRICED`` times higher; its
    iterations are ranked with the first run's. Only then: a higher price everywhere slows
    every SQP that starts outside a limit and ends some in worse minima (planar6 took
    eight times the QPs with it).
    """
    best, s = ctx.best, ctx.settings
    if best is None or best.samples is None or best.excess <= 0.0 or s.limits is None:
        return
    if ctx.out_of_time():
        return
    if _overshoot(best.samples, ctx.window, ctx.reference, s.limits).max() > _MAX_OVERSHOOT:
        return
    ctx.result.notes.append(
        f"run again with the limits priced {_PRICED:g} times higher: its best iteration "
        f"passed a limit by {best.excess:.2g} of it"
    )
    ctx.price_scale, ctx.margins, ctx.guarded = _PRICED, None, False
    first = _first_pass(ctx, par)
    if first is not None:
        _refine_until_done(ctx, first)


def _first_pass(ctx: _Context, par: Parametrization) -> _Pass | None:
    """Solve the first mesh from every start; return the best start's pass (or None).

    An extra start is a continuation: it is solved on its own mesh with the C2 boundary
    conditions (the jerk conditions of a C3 splice, imposed from the start, hold a cubic
    start in the minimum the quintic start finds), then carried onto the first mesh of
    ``line_order`` and solved there, so every start is measured on the same transcription.
    When no start closes, the first start is tried on the first mesh with short end
    elements (:func:`~mjplan.optimize.remesh.split_ends`), then with z re-chosen along the
    nominal's motion, then (with that z, where one was chosen) on the first mesh refined
    everywhere, once and twice (within ``max_elements``): near a fold of the chart a long
    element cannot follow the nominal, and even the nominal's z moved onto ``A z = F`` can
    leave the region where q_m closes.

    With a given start (``optimize_window``'s ``start``) the line order's start is that
    motion, not the minimum-jerk guess; the fallbacks start as without it.
    """
    s = ctx.settings
    mesh = ctx.first_mesh(s.line_order)
    candidates: list[_Pass] = []
    errors: list[str] = []
    for order in dict.fromkeys((s.line_order, *s.extra_starts)):
        if order != s.line_order and ctx.out_of_time():  # a start more is passes more
            ctx.result.notes.append(f"the start from line order {order} skipped: out of time")
            continue
        t = time.perf_counter()
        try:
            if order == s.line_order:
                p = (
                    _solve_pass(ctx, mesh, par)
                    if ctx.start is None
                    else _solve_from_samples(ctx, mesh, par, ctx.start)
                )
            else:
                own = ctx.first_mesh(order, continuity=3)
                if own == ctx.first_mesh(s.line_order, continuity=3):
                    continue  # nothing on this window to start differently
                pre = _solve_pass(ctx, own, par, measure=False, continuity=3)
                carried = interpolate(pre.problem, pre.z, mesh)
                warm = pre.problem.latest_warm
                # solved loosely first: it continues only if it already beats the best start
                # (the SQP only lowers its merit, so a tight solve would end lower still);
                # most starts find the same basin, and the tight tail is then wasted
                p = _solve_pass(ctx, mesh, par, carried, warm=warm, tol=s.start_tol)
                best = min(candidates, key=_rank, default=None)
                if best is None or _rank(p) < _rank(best):
                    # on its own transcription: a gap may have split the first mesh
                    warm = p.problem.latest_warm
                    p = _solve_pass(ctx, p.problem.mesh, par, p.z, warm=warm)
                else:  # what it measured loosely is recorded; it takes no part further
                    ctx.result.starts.append(
                        StartOutcome(order, p.objective, time.perf_counter() - t)
                    )
                    continue
        except ClosureError as e:
            ctx.result.starts.append(StartOutcome(order, np.inf, time.perf_counter() - t, str(e)))
            errors.append(str(e))
            continue
        ctx.result.starts.append(StartOutcome(order, p.objective, time.perf_counter() - t))
        candidates.append(p)
    # the fallbacks below are passes more: none once the time is up
    if not candidates and not ctx.out_of_time():
        short = split_ends(mesh, s.end_length)
        if short != mesh:
            try:
                candidates.append(_solve_pass(ctx, short, par))
                ctx.result.notes.append(
                    "short end elements on the first mesh: from the first mesh no start closed"
                )
            except ClosureError as e:
                errors.append(str(e))
    other: Parametrization | None = None
    if not candidates and not ctx.out_of_time():
        nominal = ctx.reference[1][ctx.window.i0 : ctx.window.i_f + 1]
        other = _along(ctx, nominal, par)
        if other is not None:
            why = f"no start closed on the first mesh ({errors[0]})"
            ctx.result.z_changes.append((0, ctx.names(par), ctx.names(other), why))
            try:
                candidates.append(_solve_pass(ctx, mesh, other))
            except ClosureError as e:
                errors.append(str(e))
    finer = mesh
    for _ in range(_FINER_FIRST_MESHES):
        if candidates or ctx.out_of_time():
            break
        finer = ensure_freedom(
            refine_all(finer, s.order_step, s.max_order), ctx.ends(), s.max_order
        )
        if len(finer) > s.max_elements:
            break
        try:
            candidates.append(_solve_pass(ctx, finer, other or par))
        except ClosureError as e:
            errors.append(str(e))
            continue
        ctx.result.notes.append(
            f"a finer first mesh ({len(finer)} elements): on the first mesh no start closed"
        )
    if not candidates:
        if ctx.out_of_time():
            ctx.result.finish(
                "time_budget",
                f"time budget reached on the first mesh ({_BUDGET_KEYS}), where the closure "
                f"failed ({errors[-1]}); the nominal is kept",
            )
        else:
            ctx.result.finish(
                "closure_failed",
                f"closure failed on the first mesh ({errors[-1]}); nothing to splice",
            )
        return None
    first = min(candidates, key=_rank)
    _record(ctx, first)
    return first


def _refine_until_done(ctx: _Context, current: _Pass) -> None:
    """Test, re-mesh and solve again until converged, capped, over budget or stuck."""
    s = ctx.settings
    cap = s.max_mesh_iterations or 1000
    previous: float | None = None
    while True:
        done = len(ctx.result.iterations)
        total = float(sum(current.checked))
        settled = previous is not None and abs(previous - total) <= s.eps * abs(total)
        if all(current.ok) and (not s.confirm or settled):
            ctx.result.finish("converged", f"converged after {done} mesh iterations")
            return
        if done >= cap:
            ctx.result.finish(
                "mesh_cap", f"mesh cap reached: {cap} mesh iterations (max_mesh_iterations)"
            )
            return
        if ctx.out_of_time():
            ctx.result.finish(
                "time_budget",
                f"time budget reached after {done} mesh iterations ({_BUDGET_KEYS})",
            )
            return
        previous = total
        mesh = _next_mesh(ctx, current)
        if mesh == current.problem.mesh:
            ctx.result.finish(
                "mesh_limit",
                f"mesh limit reached: no element left to refine (those that fail the test "
                f"are at order {s.max_order} and shorter than {2e3 * MIN_LENGTH:g} ms)",
            )
            return
        if len(mesh) > s.max_elements:
            ctx.result.finish(
                "element_budget",
                f"element budget reached: the next mesh needs {len(mesh)} elements, the budget "
                f"is {s.max_elements} (the last mesh had {len(current.problem.mesh)})",
            )
            return
        par = _chart_check(ctx, current)
        if ctx.margins is not None and not ctx.guarded:
            ctx.margins = _decayed(ctx.margins)
        try:
            if par == current.problem.par:
                z = interpolate(current.problem, current.z, mesh)
                nxt = _solve_pass(ctx, mesh, par, z, warm=current.problem.latest_warm)
            else:
                nxt = _switch(ctx, mesh, par, current)
        except ClosureError as e:
            if ctx.out_of_time():  # stepping back is a pass more
                ctx.result.finish(
                    "time_budget",
                    f"time budget reached after {done} mesh iterations ({_BUDGET_KEYS}), where "
                    f"mesh iteration {done + 1}'s closure failed ({e})",
                )
                return
            stepped = _step_back(ctx, mesh, par, e)
            if stepped is None:
                ctx.result.finish(
                    "closure_failed", f"closure failed on mesh iteration {done + 1} ({e})"
                )
                return
            nxt = stepped
        _record(ctx, nxt)
        current = nxt


def _solve_pass(
    ctx: _Context,
    mesh: list[Element],
    par: Parametrization,
    z_start: FloatArray | None = None,
    warm: tuple[FloatArray, FloatArray] | None = None,
    measure: bool = True,
    continuity: int | None = None,
    tol: float | None = None,
) -> _Pass:
    """Transcribe one mesh, solve it, and (``measure``) test it and sample its splice.

    The transcription sees the closure at its nodes only; z can leave the region where any
    q_m reaches the task between two nodes (near a fold of the chart). Where the samples
    or the test points do not close, the elements holding them are split there and the
    mesh is solved again from the same motion, up to ``_GAP_SPLITS`` times.

    Args:
        ctx: The window.
        mesh: The mesh.
        par: The parametrization.
        z_start: Where to start (None: the minimum-jerk guess).
        warm: Times [s] and positions (N, n) or jets (4, N, n) to start the closure from
            (None: the reference).
        measure: Also run the convergence test and sample and measure the splice.
        continuity: The boundary conditions (default: the splice's).
        tol: The SQP's tolerance (default: ``sqp_tol`` when measured, else ``start_tol``).

    Raises:
        ClosureError: The closure failed: no feasible start, or at the solution's test
            points or samples after the splits.
    """
    splits = tightened = 0
    first_start, first_warm, first_mesh = z_start, warm, mesh
    while True:
        try:
            p = _solve_once(ctx, mesh, par, z_start, warm, measure, continuity, tol)
        except _GapError as gap:
            splits += 1
            if splits > _GAP_SPLITS or ctx.out_of_time():  # each split is a pass more
                raise
            split = split_at(mesh, gap.times)
            if len(split) == len(mesh):
                raise
            ctx.result.notes.append(
                f"split {len(split) - len(mesh)} element(s) where z left the chart between "
                f"nodes (t = {gap.times.min():.3f} .. {gap.times.max():.3f} s)"
            )
            z_start = interpolate(gap.problem, gap.z, split)
            warm = gap.problem.latest_warm
            mesh = split
            continue
        how = "" if ctx.out_of_time() else _tighten(ctx, p, tightened)
        if not how:
            return p
        tightened += 1
        if how == "raised":  # from the same motion, the nodes kept further inside there
            z_start, warm = p.z, p.problem.latest_warm
        else:  # guarded: from the pass's own start, as if the margins had always been so
            z_start, warm, mesh = first_start, first_warm, first_mesh


class _GapError(ClosureError):
    """The closure failed between the nodes of a solved mesh, at known times."""

    def __init__(
        self, error: ClosureError, times: FloatArray, problem: WindowProblem, z: FloatArray
    ) -> None:
        super().__init__(str(error), error.failed)
        self.times, self.problem, self.z = times, problem, z


_GAP_SPLITS = 3
# first meshes refined everywhere once more, when no start closed on the first
_FINER_FIRST_MESHES = 2
# the settings a window's status names when a time budget stops it
_BUDGET_KEYS = "optimizer.time_budget or window_time_budget"
# how often one pass is solved again with its limit margins raised
_TIGHTENINGS = 3
# a raised margin: the node bound moves inside by twice what the samples passed the limit
# by (the samples between two nodes overshoot them by about as much again), at least this
# fraction of the limit, so that a pass cannot end a hair outside once more
_MIN_RAISE = 1e-6
# only a pass a hair outside is solved again (its samples within this fraction of the
# limit): one far outside has another fault (a poor chart), which a margin does not mend
_MAX_OVERSHOOT = 0.05
# the margin every node keeps once raising them where the samples passed did not do (the
# margin of every limit before: a window that needs it plans as it did then)
_GUARD = 0.02
# how much of a raised margin's rise above the default a new mesh keeps (see _decayed)
_MARGIN_DECAY = 0.5
# a window whose every iteration ended outside a limit is run once more with the exact
# penalty's price this many times higher (see _solve_priced)
_PRICED = 10.0


def _decayed(margins: FloatArray) -> FloatArray:
    """Raised margins moved ``_MARGIN_DECAY`` of the way back to the defaults, for a new mesh.

    What the samples pass a limit by between the nodes shrinks as the mesh is refined, and a
    margin raised on a coarse mesh, kept for the finer ones, made the optimum pay for room it
    no longer needed: on a random RRRTT path (24, seed 1) the window ended 5 % above what
    it reaches with the default margins. Reset to the defaults instead, every finer mesh
    passed the limit again and was solved again (planar6 took a third to three fifths more
    QPs on 55 random paths); halved, a margin that is needed is raised again from nearer.
    """
    default = WindowProblem.default_margins(margins.shape[2])
    return default + _MARGIN_DECAY * (margins - default)


def _tighten(ctx: _Context, p: _Pass, tightened: int) -> str:
    """Raise the margins where ``p``'s samples pass a limit; say how to solve again.

    The nodes keep the limits ``margins`` inside; the samples between them can still pass a
    limit, by a little, where the motion rides it (a nominal held at a stroke's end, a
    window end on a limit). Such a pass would be thrown away whole for a few micrometres.
    Instead, where the samples pass no limit by more than ``_MAX_OVERSHOOT`` of it, the
    margin of each joint, side and derivative they pass is raised by twice the excess and
    the pass solved again, up to ``_TIGHTENINGS`` times. Where that does not bring them
    inside (the nodes next to an end pinned on the limit cannot follow), or they pass by
    more, the pass is solved once more from its own start with every margin ``_GUARD``
    (what every node kept before margins were raised where needed), and the window keeps
    those margins, raised as above where a guarded pass still passes by a hair (a random
    gantry path's window ended 0.0022 of wrist_1's jerk limit outside the guard, and the
    plan failed on it); after that the pass is ranked and checked like any other.

    Returns:
        ``"raised"`` (solve again from ``p``), ``"guarded"`` (solve again from the pass's
        start) or ``""`` (keep ``p``).
    """
    s = ctx.settings
    if s.limits is None or p.samples is None or p.excess <= 0.0:
        return ""
    over = _overshoot(p.samples, ctx.window, ctx.reference, s.limits)
    current = p.problem.margins
    k, side, j = np.unravel_index(int(np.argmax(over)), over.shape)
    names = ("position", "velocity", "acceleration", "jerk")
    passed = (
        f"the {('lower', 'upper')[side]} {names[k]} limit of {s.limits.names[j]} (its samples "
        f"passed it by {over[k, side, j]:.2g} of it)"
    )
    if tightened < _TIGHTENINGS and 0.0 < over.max() <= _MAX_OVERSHOOT:
        raised = np.where(over > 0.0, current + np.maximum(2.0 * over, _MIN_RAISE), current)
        ctx.margins = np.maximum(raised, current if ctx.margins is None else ctx.margins)
        ctx.result.notes.append(
            f"{_RAISED}{ctx.margins[k, side, j]:.2g} of the limit inside {passed}"
        )
        return "raised"
    if ctx.guarded:
        return ""
    ctx.guarded = True
    ctx.margins = np.full_like(current, _GUARD)
    ctx.result.notes.append(
        f"solved again with every node kept {_GUARD:g} of each limit inside {passed}"
    )
    return "guarded"


def _overshoot(
    samples: FloatArray,
    window: Window,
    reference: tuple[FloatArray, FloatArray],
    limits: JointLimits,
) -> FloatArray:
    """How far the spliced samples pass each limit, in its scale, shape (4, 2, n).

    Per derivative (position, velocity, acceleration, jerk), side (lower, upper) and joint,
    the largest excess over the limit as a fraction of the half-stroke or of the rate limit
    (0 inside it, and up to ``CHECK_SLACK`` above it); the rates are the finite
    differences every limit check takes, over the window and the nominal around it.
    """
    local = _with_nominal_around(samples, window, reference)
    out = np.zeros((4, 2, local.shape[1]))
    centre, half = stroke(limits.lower, limits.upper)
    rates = motion_rates(local, float(reference[0][1] - reference[0][0]))
    values = [(local - centre) / half] + [
        v / rate
        for v, rate in zip(rates, (limits.velocity, limits.acceleration, limits.jerk), strict=True)
    ]
    for k, u in enumerate(values):
        u = np.where(np.isfinite(u), u, 0.0)  # no limit: the ratio is 0 or nan
        for side, far in enumerate((-u.min(axis=0), u.max(axis=0))):
            out[k, side] = np.where(far > 1.0 + CHECK_SLACK, far - 1.0, 0.0)
    return out


def _solve_once(
    ctx: _Context,
    mesh: list[Element],
    par: Parametrization,
    z_start: FloatArray | None,
    warm: tuple[FloatArray, FloatArray] | None,
    measure: bool,
    continuity: int | None,
    tol: float | None = None,
) -> _Pass:
    """One transcription of ``mesh`` solved (see :func:`_solve_pass`)."""
    s, w = ctx.settings, ctx.window
    problem = WindowProblem(
        ctx.robot,
        ctx.task,
        ctx.trajectory,
        mesh,
        par,
        w.start,
        w.end,
        ctx.Q,
        s.objective,
        ctx.reference,
        s.continuity if continuity is None else continuity,
        # the penalty is a squared snap, priced against the squared jerk; the norm objective
        # (a total variation of the acceleration) is defined by its mesh limits instead
        turn=s.end_turn if s.objective == "squared" else 0.0,
        limits=s.limits,
        margins=ctx.margins,
        price_scale=ctx.price_scale,
    )
    if warm is not None:
        problem.set_warm_start(*warm)
    qp_solves = 0
    try:
        t_start = time.perf_counter()
        z0 = _feasible_start(problem, z_start)
        if ctx.measure_s == 0.0:  # no pass measured yet: its start's closure instead
            ctx.measure_s = time.perf_counter() - t_start
        # a start's own mesh only picks a basin: solved loosely, it is refined on the first
        if tol is None:
            tol = s.sqp_tol if measure else s.start_tol
            if measure and ctx.margins is not None:
                # margins raised where samples passed a limit: the pass is to bring them in
                # by a few millionths of the stroke, a change below the cost's tolerance
                tol = 0.1 * s.sqp_tol
        extra: dict[str, Any] = {}
        if ctx.deadline is not None:
            extra["deadline"] = ctx.deadline - ctx.reserve()
        if s.sqp_model == "gauss_newton":  # the secant model is the SQP's default
            extra["secant"] = False
        sol = ctx.nlp(problem, z0, tol=tol, max_iter=s.sqp_max_iter, **extra)
        qp_solves = sol.qp_solves
        p = _Pass(problem, sol.z, sol)
        if not measure:
            return p
        t_measure = time.perf_counter()
        # evaluated once more at the solution: what follows starts its closures from here
        p.element_costs = problem.evaluate(p.z, gradient=False).element_costs
        try:
            p.checked = problem.element_costs_at_higher_order(p.z, 2)
        except ClosureError as e:
            raise _GapError(e, check_times(problem)[e.failed], problem, p.z) from e
        # held elements are not refined (mesh.hold_ends), so they do not hold the mesh back
        p.ok = [
            el.held or converged(a, b, s.eps)
            for el, a, b in zip(mesh, p.element_costs, p.checked, strict=True)
        ]
        if par.z not in ctx.fades:
            ctx.fades[par.z] = nominal_offset(problem, w, ctx.reference, ctx.target())
        try:
            p.samples = splice_samples(
                problem, p.z, w, ctx.reference, ctx.fades[par.z], ctx.target()
            )
        except ClosureError as e:
            times = ctx.sample_times()[e.failed]
            raise _GapError(e, times, problem, p.z) from e
        p.actual, p.objective = measured_cost(p.samples, w, ctx.reference, ctx.Q, s.objective)
        if s.limits is not None:
            p.excess = _limit_excess(p.samples, w, ctx.reference, s.limits)
        ctx.measure_s = time.perf_counter() - t_measure
        return p
    finally:
        ctx.result.evaluations += problem.n_evaluations
        ctx.result.gradients += problem.n_gradients
        ctx.result.qp_solves += qp_solves


def _with_nominal_around(
    samples: FloatArray, window: Window, reference: tuple[FloatArray, FloatArray]
) -> FloatArray:
    """A pass's samples with the nominal's four either side (the differences' reach)."""
    ts, qs = reference
    lo, hi = max(window.i0 - 4, 0), min(window.i_f + 5, len(ts))
    local = qs[lo:hi].copy()
    local[window.i0 - lo : window.i_f + 1 - lo] = samples
    return local


def _limit_excess(
    samples: FloatArray,
    window: Window,
    reference: tuple[FloatArray, FloatArray],
    limits: JointLimits,
) -> float:
    """How far a pass's samples pass the limits (0 inside them).

    The largest fraction of a limit used, above 1; the nominal's samples around the window
    are included for the differences across its ends. Up to ``CHECK_SLACK`` above a limit
    is inside it, as in every limit check: a nominal riding a limit uses 1 + 1e-13 of it
    in round-off, and an exact comparison of such excesses kept a pass at three times the
    best one's cost for 2e-16 less of it.
    """
    local = _with_nominal_around(samples, window, reference)
    return limit_usage(local, float(reference[0][1] - reference[0][0]), limits).excess()


def _feasible_start(problem: WindowProblem, z_start: FloatArray | None) -> FloatArray:
    """Return a start whose closure exists at every Gauss node.

    The minimum-jerk guess (or ``z_start``) first; where it does not close (on a start
    transient the quintic can swing z to where no q_m reaches the task), the reference's z,
    then the points between the two, nearest the guess first.

    Raises:
        ClosureError: Not even the reference's z closes.
    """
    z_try: FloatArray | None = None
    try:
        if z_start is None:
            z_try = problem.initial_guess()
        else:
            z_try = problem.project_onto_constraints(z_start)
        problem.evaluate(z_try)  # with the gradient: the SQP's first step asks for it
        return z_try
    except ClosureError:
        pass
    z_ref = problem.reference_guess()
    problem.evaluate(z_ref, gradient=False)
    if z_try is not None:
        for step in (0.5, 0.25, 0.125):
            z = z_ref + step * (z_try - z_ref)
            try:
                problem.evaluate(z)
                return z
            except ClosureError:
                continue
    return z_ref


def _rank(p: _Pass) -> tuple[float, float]:
    """How passes compare: inside the limits first, then by the objective measured."""
    return p.excess, p.objective


def _record(ctx: _Context, p: _Pass) -> None:
    """Append a pass as a mesh iteration; keep it if it measures best so far."""
    w, par = ctx.window, p.problem.par
    ts = ctx.reference[0]
    trace_idx = np.arange(0, w.i_f + 1 - w.i0, 10)
    samples = p.samples if p.samples is not None else np.zeros((0, ctx.robot.nq))
    J = task_value_jacobian(ctx.robot, ctx.task, p.problem.latest_closure[1])[1]
    ctx.result.iterations.append(
        MeshIteration(
            elements=[(e.t0, e.t1, e.order) for e in p.problem.mesh],
            free_variables=p.problem.degrees_of_freedom,
            estimated_cost=float(sum(p.element_costs)),
            checked_cost=float(sum(p.checked)),
            actual_cost=p.actual,
            measured_objective=p.objective,
            converged_elements=int(sum(p.ok)),
            evaluations=p.problem.n_evaluations,
            qp_solves=p.solve.qp_solves,
            z_trace=samples[trace_idx][:, par.z] if samples.size else np.zeros((0, len(par.z))),
            z_times=ts[w.i0 + trace_idx] if samples.size else np.zeros(0),
            z_joints=tuple(ctx.names(par)),
            chart_quality=float(chart_quality(J, par.z).min()),
        )
    )
    # judged by what is minimized (a squared optimum may measure worse in the norm), after
    # the limits: an iteration inside them beats one outside, whatever their objectives
    if p.samples is not None and (ctx.best is None or _rank(p) < _rank(ctx.best)):
        ctx.best = p
        ctx.result.kept = len(ctx.result.iterations) - 1


def _next_mesh(ctx: _Context, p: _Pass) -> list[Element]:
    """The mesh after ``p``: Algorithm 3.4 on its failed elements, or all refined once.

    Eq. 3.3.29 checks the quadrature of this z, not whether the mesh can hold the optimum:
    when every element passes, everything is refined once and the optimum must stay put.
    Algorithm 3.4 closes the cost between the nodes; where that closure fails the mesh is
    refined everywhere instead, which needs no closure.
    """
    s = ctx.settings
    everywhere = refine_all(p.problem.mesh, s.order_step, s.max_order)
    mesh = everywhere
    if not all(p.ok):
        try:
            mesh = remesh(p.problem, p.z, p.ok, s.rho, s.order_step, s.max_order)
        except ClosureError:
            mesh = everywhere
    return ensure_freedom(mesh, ctx.ends(p.problem.continuity), s.max_order)


def _chart_check(ctx: _Context, p: _Pass) -> Parametrization:
    """Keep z, or re-choose it where its chart degrades along the pass's motion."""
    par = p.problem.par
    quality = ctx.result.iterations[-1].chart_quality
    if not quality < ctx.settings.chart_min:
        return par
    other = _along(ctx, p.problem.latest_closure[1], par, better_than=2.0 * quality)
    if other is None:
        return par
    why = f"chart quality {quality:.2g} below chart_min {ctx.settings.chart_min:g}"
    ctx.result.z_changes.append((len(ctx.result.iterations), ctx.names(par), ctx.names(other), why))
    return other


def _step_back(
    ctx: _Context, mesh: list[Element], par: Parametrization, error: ClosureError
) -> _Pass | None:
    """After a failed closure: re-choose z along the best iteration and solve ``mesh`` again.

    Returns None when no other z parametrizes that motion better, or when the new z fails
    too; the window then stops with the best iteration so far.
    """
    best = ctx.best
    if best is None or best.samples is None:
        return None
    other = _along(ctx, best.samples, par)
    if other is None:
        return None
    why = f"the closure failed ({error})"
    ctx.result.z_changes.append((len(ctx.result.iterations), ctx.names(par), ctx.names(other), why))
    try:
        return _switch(ctx, mesh, other, best)
    except ClosureError:
        return None


def _along(
    ctx: _Context, q: FloatArray, par: Parametrization, better_than: float = 0.0
) -> Parametrization | None:
    """The z that best parametrizes the motion ``q`` (N, n), if it is not ``par``'s."""
    J = task_value_jacobian(ctx.robot, ctx.task, q[:: max(1, len(q) // 200)])[1]
    other = choose_z_along(J, len(par.z))
    if other.z == par.z or other.sigma <= better_than:
        return None
    return other


def _switch(ctx: _Context, mesh: list[Element], par: Parametrization, source: _Pass) -> _Pass:
    """Solve ``mesh`` with new z joints, started from the motion of ``source``."""
    if source.samples is None:  # pragma: no cover - only passes with samples are switched from
        raise ClosureError("no samples to re-parametrize from")
    return _solve_from_samples(ctx, mesh, par, source.samples)


def _solve_from_samples(
    ctx: _Context, mesh: list[Element], par: Parametrization, q: FloatArray
) -> _Pass:
    """Solve ``mesh`` started from a motion at the window's samples, shape (N, nq).

    Its z joints interpolated at the nodes are the SQP's start, and its positions the
    closure's.
    """
    t = ctx.sample_times()
    nodes = np.concatenate([el.times(operators(el.order).nodes) for el in mesh])
    z0 = np.stack([np.interp(nodes, t, q[:, j]) for j in par.z], axis=1).reshape(-1)
    return _solve_pass(ctx, mesh, par, z0, warm=(t, q))


def _exact_peak(ctx: _Context, p: _Pass) -> float:
    """Largest jerk norm of the kept motion at the samples, from the interpolant."""
    if p.samples is None:  # pragma: no cover - only passes with samples are kept
        return float("nan")
    try:
        qddd = p.problem.joint_motion(p.z, ctx.sample_times(), p.samples, ctx.target())[3]
    except ClosureError:  # pragma: no cover - these samples closed a moment ago
        return float("nan")
    return float(np.sqrt(np.einsum("bn,n,bn->b", qddd, p.problem.Q, qddd)).max())
