"""Algorithm 3.1 for one window: parametrize, transcribe, solve, test, re-mesh, repeat.

The result carries everything the report shows about the window (Tables 5.3-5.6): the z
joints, the mesh at each iteration with its estimated (order n) and checked (order n + 2)
cost, evaluation and solve counts, timings, and the joint samples to splice.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from mjplan.exceptions import MjplanError
from mjplan.kinematics import task_value_jacobian
from mjplan.metrics import Window, instantaneous_cost
from mjplan.optimize.manifold import choose_z, close_positions
from mjplan.optimize.mesh import Element, converged, initial_mesh, refine
from mjplan.optimize.operators import operators
from mjplan.optimize.problem import Objective, WindowProblem
from mjplan.optimize.solver import SolveResult, solve
from mjplan.robot import Robot
from mjplan.tasks import TaskSpace
from mjplan.trajectory import TaskSample, TaskTrajectory

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class OptimizerSettings:
    """Settings of the segment optimizer (see the README's configuration table).

    ``line_order``: starting order of the first mesh's elements off the blends. The thesis
    starts them at 3; a cubic there can hold the first solve in a worse local minimum that
    later refinement does not leave (one RRRRR window settled 6 % above the optimum that
    tight settings find), so the default is 5.

    ``confirm``: besides eq. 3.3.29 on every element, require the optimum to move by less
    than ``eps`` (relative) when the whole mesh is refined once more.
    """

    objective: Objective = "squared"
    eps: float = 1e-3
    rho: float = 3.0
    order_step: int = 2
    max_order: int = 8
    line_order: int = 5
    max_mesh_iterations: int | None = None
    max_elements: int = 60
    sqp_tol: float = 1e-5
    sqp_max_iter: int = 60
    confirm: bool = True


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
        z_trace: This pass's z joints at every 10th sample of the window, shape (K, r)
            (empty when its samples could not be made), for Fig. 5.16.
        z_times: The times of ``z_trace`` [s].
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


@dataclass
class WindowResult:
    r"""What optimizing one window produced.

    Attributes:
        t0, tf: Window [s]. i0, i_f: Its sample indices.
        z_joints: Names of the z joints. status: ``converged``, ``capped``, or why not.
        iterations: The mesh iterations. samples: Joint samples i0..i_f, or None.
        exact_peak: Largest :math:`\|q'''\|_Q` of the optimized motion at the samples,
            from the interpolant itself (not from differences).
        evaluations, gradients, qp_solves: Totals. solve_s: Wall time [s].
    """

    t0: float
    tf: float
    i0: int
    i_f: int
    z_joints: list[str]
    status: str
    iterations: list[MeshIteration] = field(default_factory=list)
    samples: FloatArray | None = None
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


def _ensure_freedom(mesh: list[Element], max_order: int) -> list[Element]:
    """Raise orders until the mesh leaves at least one free variable per z joint."""
    mesh = list(mesh)
    while sum(e.order + 1 for e in mesh) - 3 * (len(mesh) + 1) < 1:
        i = int(np.argmax([e.h if e.order < max_order else -1 for e in mesh]))
        e = mesh[i]
        mesh[i] = Element(e.t0, e.t1, e.order + 1, e.blend)
    return mesh


def optimize_window(
    robot: Robot,
    task: TaskSpace,
    trajectory: TaskTrajectory,
    window: Window,
    reference: tuple[FloatArray, FloatArray],
    Q: FloatArray,
    settings: OptimizerSettings,
    nlp: Callable[..., SolveResult] = solve,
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
        nlp: The NLP solver for one mesh, ``nlp(problem, z0, tol=, max_iter=)``; the
            benchmarks pass the thesis's way (SLSQP with finite differences) here.

    Returns:
        The result; on failure its status says why and ``samples`` is None.
    """
    start = time.perf_counter()
    r = robot.nq - task.m
    J0 = task_value_jacobian(robot, task, window.start.q[None])[1][0]
    par = choose_z(J0, r)
    result = WindowResult(
        t0=window.t0,
        tf=window.tf,
        i0=window.i0,
        i_f=window.i_f,
        z_joints=[robot.joint_names[i] for i in par.z],
        status="failed",
    )
    ts, qs = reference
    mesh = initial_mesh(
        window.t0,
        window.tf,
        trajectory.breakpoints,
        lambda t: trajectory.kind_at(t) == "blend",
        line_order=settings.line_order,
    )
    mesh = _ensure_freedom(mesh, settings.max_order)
    # best so far by the measured cost of its samples (the five-point measure of the
    # report): the transcribed cost of a coarse mesh underestimates the true integral
    best: tuple[float, FloatArray, WindowProblem, FloatArray] | None = None
    fade: _Fade | None = None  # the nominal's offset at the ends: the same every pass
    z: FloatArray | None = None
    cap = settings.max_mesh_iterations or 1000
    previous: float | None = None
    last: FloatArray | None = None  # the previous iteration's samples: closure warm start
    try:
        for it in range(cap):
            problem = WindowProblem(
                robot,
                task,
                trajectory,
                mesh,
                par,
                window.start,
                window.end,
                Q,
                settings.objective,
                (ts, qs),
            )
            z0 = problem.initial_guess() if z is None else problem.project_onto_constraints(z)
            sol = nlp(problem, z0, tol=settings.sqp_tol, max_iter=settings.sqp_max_iter)
            z = sol.z
            ev = problem.evaluate(z, gradient=False)
            checked = problem.element_costs_at_higher_order(z, 2)
            ok = [
                converged(a, b, settings.eps)
                for a, b in zip(ev.element_costs, checked, strict=True)
            ]
            try:
                if fade is None:
                    fade = _nominal_offset(problem, window, reference)
                samples = _splice_samples(problem, z, window, reference, fade, last)
                last = samples
                actual, objective = _measured_cost(
                    samples, window, reference, Q, settings.objective
                )
            except MjplanError:
                samples, actual, objective = None, float("inf"), float("inf")
            trace_idx = np.arange(0, window.i_f + 1 - window.i0, 10)
            result.iterations.append(
                MeshIteration(
                    elements=[(e.t0, e.t1, e.order) for e in mesh],
                    free_variables=problem.degrees_of_freedom,
                    estimated_cost=ev.cost,
                    checked_cost=float(sum(checked)),
                    actual_cost=actual,
                    measured_objective=objective,
                    converged_elements=int(sum(ok)),
                    evaluations=problem.n_evaluations,
                    qp_solves=sol.qp_solves,
                    z_trace=(
                        samples[trace_idx][:, par.z] if samples is not None else np.zeros((0, r))
                    ),
                    z_times=ts[window.i0 + trace_idx] if samples is not None else np.zeros(0),
                )
            )
            result.evaluations += problem.n_evaluations
            result.gradients += problem.n_gradients
            result.qp_solves += sol.qp_solves
            # judged by what is minimized: a squared optimum may measure worse in the norm
            if samples is not None and (best is None or objective < best[0]):
                best = (objective, samples, problem, z)
            total = float(sum(checked))
            settled = previous is not None and abs(previous - total) <= settings.eps * abs(total)
            if all(ok) and (not settings.confirm or settled):
                result.status = "converged"
                break
            if it + 1 == cap:
                result.status = f"capped at {cap} mesh iterations"
                break
            previous = total
            if all(ok):
                # eq. 3.3.29 checks the quadrature of this z, not whether the mesh can hold
                # the optimum: refine everything once and require the optimum to stay put
                new_mesh = _refine_all(mesh, settings)
            else:
                new_mesh = _remesh(problem, z, ok, settings)
            if len(new_mesh) > settings.max_elements:
                result.status = f"stopped at {len(mesh)} elements (limit {settings.max_elements})"
                break
            z = _interpolate(problem, z, new_mesh)
            mesh = new_mesh
    except MjplanError as e:
        result.status = f"failed: {e}"
    if best is not None:
        _, result.samples, best_problem, best_z = best
        try:
            t = ts[window.i0 : window.i_f + 1]
            qddd = best_problem.joint_motion(best_z, t, result.samples)[3]
            result.exact_peak = float(
                np.sqrt(np.einsum("bn,n,bn->b", qddd, best_problem.Q, qddd)).max()
            )
        except MjplanError:  # pragma: no cover - these samples closed a moment ago
            result.exact_peak = float("nan")
    result.solve_s = time.perf_counter() - start
    return result


def _refine_all(mesh: list[Element], settings: OptimizerSettings) -> list[Element]:
    """Raise every element's order by one step; split those already at the maximum."""
    out: list[Element] = []
    for el in mesh:
        if el.order + settings.order_step <= settings.max_order:
            out.append(Element(el.t0, el.t1, el.order + settings.order_step, el.blend))
        else:
            mid = 0.5 * (el.t0 + el.t1)
            half = max(3, (el.order + 1) // 2)
            out += [Element(el.t0, mid, half, el.blend), Element(mid, el.t1, half, el.blend)]
    return out


def _interpolate(problem: WindowProblem, z: FloatArray, mesh: list[Element]) -> FloatArray:
    """z(t) of the old mesh evaluated at the new mesh's nodes."""
    times = np.concatenate([el.times(operators(el.order).nodes) for el in mesh])
    return problem.z_at(z, times)[0].reshape(-1)


def _remesh(
    problem: WindowProblem, z: FloatArray, ok: list[bool], settings: OptimizerSettings
) -> list[Element]:
    """Algorithm 3.4 on every non-converged element (their costs closed in one batch)."""
    todo = [i for i, good in enumerate(ok) if not good]
    plans = []
    for i in todo:
        el = problem.mesh[i]
        ops = operators(el.order)
        mid_tau = np.concatenate(
            [0.5 * (ops.nodes[:-1] + ops.nodes[1:]), [0.5 * (ops.nodes[-1] + 1)]]
        )
        plans.append((el, ops, mid_tau, el.times(ops.nodes), el.times(mid_tau)))
    times = np.concatenate([np.concatenate([p[3], p[4]]) for p in plans]) if plans else None
    phi = problem.instantaneous_cost(z, times) if times is not None else np.zeros(0)
    refined: dict[int, list[Element]] = {}
    start = 0
    for i, (el, ops, mid_tau, node_t, mid_t) in zip(todo, plans, strict=True):
        phi_nodes = phi[start : start + node_t.size]
        phi_mid = phi[start + node_t.size : start + node_t.size + mid_t.size]
        start += node_t.size + mid_t.size
        interp = ops.evaluation(mid_tau, 0) @ phi_nodes
        refined[i] = refine(
            el,
            np.abs(phi_mid - interp),
            mid_t,
            settings.rho,
            settings.order_step,
            settings.max_order,
        )
    new: list[Element] = []
    for i, el in enumerate(problem.mesh):
        new.extend(refined.get(i, [el]))
    return new


@dataclass(frozen=True)
class _Fade:
    """Where and how much of the nominal's offset from the manifold to add back."""

    near: NDArray[np.bool_]
    weight: FloatArray
    offset: FloatArray


def _nominal_offset(
    problem: WindowProblem,
    window: Window,
    reference: tuple[FloatArray, FloatArray],
    ramp: float = 0.05,
) -> _Fade:
    """Return the nominal's offset from the manifold near the window's ends, and its fade.

    The nominal filter sits off the task by a few 1e-6 (it steps with the velocity at the
    start of each period), while the closed window sits on it exactly; left alone, that
    step between two samples reads as a jerk of thousands in the five-point measure. So
    near each end the nominal's offset from the manifold, ``d = q_nom - closure(z_nom)``, is
    added back and faded out with a C2 smoothstep over ``ramp`` seconds: the spliced plan
    joins the nominal C2 and the fade adds a jerk of order ``|d| / ramp^3``.
    """
    ts, qs = reference
    t = ts[window.i0 : window.i_f + 1]
    q_nom = qs[window.i0 : window.i_f + 1]
    length = min(ramp, 0.25 * (window.tf - window.t0))
    u = np.minimum(t - window.t0, window.tf - t) / length
    near = u < 1.0
    if not near.any():
        return _Fade(near, np.zeros(0), np.zeros((0, q_nom.shape[1])))
    z_nom = q_nom[near][:, list(problem.par.z)]
    closed = _close_positions(problem, z_nom, problem.trajectory.sample(t[near]), q_nom[near])
    w = 1.0 - u[near] ** 3 * (10.0 - 15.0 * u[near] + 6.0 * u[near] ** 2)
    return _Fade(near, w, q_nom[near] - closed)


def _splice_samples(
    problem: WindowProblem,
    z: FloatArray,
    window: Window,
    reference: tuple[FloatArray, FloatArray],
    fade: _Fade,
    q_guess: FloatArray | None = None,
) -> FloatArray:
    """Sample the optimized window's positions at the nominal's sample times, to splice.

    Positions only: the five-point measure and the splice need no more. The nominal's
    offset (:func:`_nominal_offset`) is faded in at the ends.
    """
    ts, qs = reference
    t = ts[window.i0 : window.i_f + 1]
    z_t = problem.z_at(z, t)[0]
    guess = q_guess if q_guess is not None else qs[window.i0 : window.i_f + 1]
    out = _close_positions(problem, z_t, problem.trajectory.sample(t), guess)
    out[fade.near] += fade.weight[:, None] * fade.offset
    return out


def _close_positions(
    problem: WindowProblem, z: FloatArray, target: TaskSample, q_guess: FloatArray
) -> FloatArray:
    """Positions on the manifold for given z, shape (B, r) (warm-started at ``q_guess``)."""
    return close_positions(
        problem.robot, problem.task, problem.par, z, target.value, q_guess[:, list(problem.par.m)]
    )


def _measured_cost(
    samples: FloatArray,
    window: Window,
    reference: tuple[FloatArray, FloatArray],
    Q: FloatArray,
    objective: str,
) -> tuple[float, float]:
    """Five-point integrals over the window and the stencil's reach, nominal around it.

    Returns:
        The integral of the jerk norm, and the integral of the objective's integrand.
    """
    ts, qs = reference
    lo, hi = max(window.i0 - 4, 0), min(window.i_f + 5, len(ts))
    local = qs[lo:hi].copy()
    local[window.i0 - lo : window.i_f + 1 - lo] = samples
    T = float(ts[1] - ts[0])
    inst = instantaneous_cost(local, T, Q)
    a, b = max(window.i0 - 2, 2) - lo, min(window.i_f + 3, len(ts) - 2) - lo
    part = inst[a:b]
    integrand = part**2 if objective == "squared" else part
    return float(T * part.sum()), float(T * integrand.sum())
