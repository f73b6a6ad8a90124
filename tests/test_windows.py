"""Windows of a plan: merging, jerk-continuous splices, closures that do not fail, starts and
statuses in words."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from conftest import ROOT, perturbed_config

from mjplan.config import load_config
from mjplan.exceptions import ShapeError
from mjplan.kinematics import task_value_jacobian
from mjplan.metrics import find_windows, jerk_samples, junction_samples, junction_steps
from mjplan.nominal import tracking_errors
from mjplan.optimize.manifold import (
    ClosureError,
    Parametrization,
    choose_z,
    close_positions,
    minimum_jerk,
)
from mjplan.optimize.mesh import hold_ends, initial_mesh
from mjplan.optimize.problem import WindowProblem
from mjplan.optimize.solver import solve
from mjplan.optimize.window import STOPS, OptimizerSettings, optimize_window
from mjplan.planner import PlanResult, build, plan, plan_tracking_errors
from mjplan.tasks import TaskSpace
from mjplan.trajectory import TaskSample

# the five-point jerk of a C3 splice at a window's end sample may differ from the nominal's
# by this fraction of the larger of the window's interior peak and the nominal's level
# there: the jerk is continuous, and what is left is its turn over the stencil's reach
# (up to 0.05 on the paths below). A C2 splice leaves a jerk step: 0.1 to 0.9 on them.
C3_END_TOLERANCE = 0.1


# --------------------------------------------------------------------------- merging
def test_windows_a_few_samples_apart_merge_and_far_ones_do_not():
    T = 0.001
    t = np.arange(3000) * T
    q = np.outer(t, np.ones(2))
    inst = np.zeros(3000)
    inst[300:310] = 600  # widened by the 0.1 s lead: samples 200 .. 409
    inst[513:520] = 700  # 413 .. 619: three nominal samples between the two
    inst[1500:1510] = 800  # 1400 .. 1609: far from both
    wins = find_windows(t, q, inst, 500.0, 0.1)
    assert [(w.i0, w.i_f) for w in wins] == [(200, 619), (1400, 1609)]
    assert wins[0].nominal.peak == 700
    # merging only overlapping windows (the old rule) keeps the first two apart
    old = find_windows(t, q, inst, 500.0, 0.1, merge_gap=0.0)
    assert [(w.i0, w.i_f) for w in old] == [(200, 409), (413, 619), (1400, 1609)]
    # a gap of exactly the lead stays a gap
    inst[513:520] = 0.0
    inst[610:620] = 700  # 510 .. 719: 100 samples after 409
    assert len(find_windows(t, q, inst, 500.0, 0.1)) == 3


def test_junction_samples_are_those_whose_stencil_straddles_an_end():
    start, end = junction_samples(10, 40, 100)
    assert start == [9, 10, 11] and end == [39, 40, 41]
    assert junction_samples(2, 97, 100) == ([2, 3], [96, 97])


# --------------------------------------------------------------------------- closure
def _plain_newton(robot, task, z_idx, m_idx, z, x, qm, iterations=30):
    """The closure as it was: full Newton steps on q_m, no safeguard."""
    q = np.zeros((1, robot.nq))
    q[0, z_idx], q[0, m_idx] = z, qm
    for _ in range(iterations):
        value, J = task_value_jacobian(robot, task, q)
        e = task.error_batch(value, x[None])
        if np.max(np.abs(e)) <= 1e-12:
            break
        q[0, m_idx] += np.linalg.solve(J[0][:, m_idx], e[0])
    value, _ = task_value_jacobian(robot, task, q)
    return float(np.max(np.abs(task.error_batch(value, x[None]))))


def test_damped_newton_closes_where_the_plain_one_diverges(rrrrr):
    # the macro links close a 2R arm: from a guess 0.8 rad off, full Newton steps overshoot
    task = TaskSpace("planar")
    z_idx, m_idx = [2, 3], [0, 1, 4]
    par = Parametrization(z=(2, 3), m=(0, 1, 4), sigma=1.0)
    rng = np.random.default_rng(0)
    q_true = rng.uniform(-3, 3, 5)
    x = task.value(rrrrr.placement(q_true))
    guess = q_true[m_idx] + rng.normal(0, 0.8, 3)
    assert _plain_newton(rrrrr, task, z_idx, m_idx, q_true[z_idx], x, guess) > 1.0
    q = close_positions(rrrrr, task, par, q_true[None, z_idx], x[None], guess[None])[0]
    error = task.error(task.value(rrrrr.placement(q)), x)
    assert np.max(np.abs(error)) <= 1e-12
    np.testing.assert_allclose(q, q_true, atol=1e-9)  # the closure the guess was near


def test_a_closure_with_no_solution_names_the_states(rrrrr):
    task = TaskSpace("planar")
    par = Parametrization(z=(2, 3), m=(0, 1, 4), sigma=1.0)
    reached = task.value(rrrrr.placement(np.array([0.3, 1.0, 0.0, 0.0, -0.2])))
    x = np.stack([reached, [9.0, 0.0, 0.0]])  # the second is out of reach
    guess = np.array([[0.4, 0.9, -0.1], [0.4, 0.9, -0.1]])
    with pytest.raises(ClosureError, match="1 of 2 states") as info:
        close_positions(rrrrr, task, par, np.zeros((2, 2)), x, guess)
    assert info.value.failed.tolist() == [1]


def test_the_pool_forks_after_the_closure_kernel_is_loaded():
    """plan() loads the closure's compiled kernel before the pool's workers fork: each
    worker would otherwise load it on its first closure, inside its window's budget. In a
    fresh process, the kernel holds a compiled signature when the windows start."""
    import subprocess
    import sys

    code = (
        "import sys\n"
        "from mjplan.config import load_config\n"
        "from mjplan import planner\n"
        "from mjplan.optimize import manifold\n"
        "seen = []\n"
        "run = planner._optimize_windows\n"
        "def spy(*args, **kwargs):\n"
        "    seen.append(len(getattr(manifold._newton_states, 'signatures', ())))\n"
        "    return run(*args, **kwargs)\n"
        "planner._optimize_windows = spy\n"
        "planner.plan(planner.build(load_config(sys.argv[1])))\n"
        "print(seen)\n"
    )
    config = str(ROOT / "configs" / "rrrtt_unconstrained.yaml")
    out = subprocess.run(
        [sys.executable, "-c", code, config], capture_output=True, text=True, check=True
    )
    assert out.stdout.strip() == "[1]", out.stdout + out.stderr


@pytest.mark.parametrize("jerks", [(True, True), (True, False), (False, True)])
def test_initial_guess_polynomial_matches_the_given_jerks(jerks):
    rng = np.random.default_rng(3)
    start = tuple(rng.normal(size=2) for _ in range(4))[: 3 + jerks[0]]
    end = tuple(rng.normal(size=2) for _ in range(4))[: 3 + jerks[1]]
    t0, tf = 0.3, 1.1

    def jets(t):
        coeffs = [
            np.polynomial.Polynomial.fit(
                np.linspace(t0, tf, 9),
                minimum_jerk(t0, tf, start, end, np.linspace(t0, tf, 9))[:, j],
                8,
            ).convert()
            for j in range(2)
        ]
        return [np.array([c.deriv(d)(t) for c in coeffs]) for d in range(4)]

    for t, state in ((t0, start), (tf, end)):
        got = jets(t)
        for d, want in enumerate(state):
            np.testing.assert_allclose(got[d], want, atol=1e-7 * 10**d)


# --------------------------------------------------------------------------- C3 splices
@pytest.fixture(scope="module")
def c3_plans() -> dict[str, PlanResult]:
    """rrrrr_constrained, and two random RRRTT paths (its via points moved up to 0.15 m)."""
    out = {
        "rrrrr_constrained": plan(build(load_config(ROOT / "configs" / "rrrrr_constrained.yaml")))
    }
    for seed in (3, 4):
        out[f"rrrtt random {seed}"] = plan(build(perturbed_config("rrrtt_constrained", seed, 0.15)))
    return out


def _jerk_ends(res: PlanResult):
    """Per spliced window end with a jerk condition: (plan - nominal jerk, scale) there.

    Windows start at sample 3 or later (where the nominal has a seven-point jerk), so the
    trajectory's first and last windows are checked too.
    """
    T = res.problem.settings.period
    Q = np.array(res.problem.settings.Q)
    jn, jp = jerk_samples(res.nominal.q, T), jerk_samples(res.q, T)
    for w, r in zip(res.windows, res.window_results, strict=True):
        if r.samples is None:
            continue
        interior = res.inst_plan[w.i0 + 2 : w.i_f - 1].max()
        for j, state in ((w.i0, w.start), (w.i_f, w.end)):
            if state.qddd is None:  # the trajectory's ends are C2 (no seven-point jerk)
                continue
            d = jp[j - 2] - jn[j - 2]
            yield w, j, float(np.sqrt(d @ (Q * d))), max(interior, res.inst_nominal[j])


@pytest.mark.parametrize("name", ["rrrrr_constrained", "rrrtt random 3", "rrrtt random 4"])
def test_c3_splices_match_the_nominal_jerk_at_both_ends(c3_plans, name):
    res = c3_plans[name]
    ends = list(_jerk_ends(res))
    assert len(ends) >= 4
    for w, j, step, scale in ends:
        assert step <= C3_END_TOLERANCE * scale, (w.t0, w.tf, j, step, scale)


@pytest.mark.parametrize("name", ["rrrrr_constrained", "rrrtt random 3", "rrrtt random 4"])
def test_the_plans_tracking_reuses_the_nominals_errors_exactly(c3_plans, name):
    """The plan's tracking error is measured by forward kinematics on the samples the
    windows changed and taken from the nominal elsewhere: every sample's error is the one
    a whole recomputation gives, to the byte, and the plan's worst is their max."""
    res = c3_plans[name]
    problem = res.problem
    changed = np.any(res.q != res.nominal.q, axis=1)
    assert 0 < changed.sum() < len(res.q)  # both kinds of sample are there
    whole = tracking_errors(problem.robot, problem.task, res.q, res.nominal.x)
    np.testing.assert_array_equal(plan_tracking_errors(problem, res.nominal, res.q), whole)
    assert res.plan_tracking_error == float(whole.max())
    assert res.nominal.errors is not None
    assert res.nominal.tracking_error == float(res.nominal.errors.max())


@pytest.mark.parametrize("name", ["rrrrr_constrained", "rrrtt random 3", "rrrtt random 4"])
def test_no_splice_lifts_a_sample_outside_the_windows_above_the_threshold(c3_plans, name):
    res = c3_plans[name]
    inside = np.zeros(len(res.q), dtype=bool)
    for w in res.windows:
        # stencils that see window samples only
        inside[w.i0 + 2 : w.i_f - 1] = True
        if w.i0 == 3:
            # a window at the first sample with a jerk (windows start there since 012d637;
            # this exempted the whole window at 2 before): its start junction samples are
            # the motion's first, where the jerk turns from the nominal's rest at the rate
            # the snap price sets, and the junction bound below checks them
            inside[w.i0 - 1 : w.i0 + 2] = True
    outside = ~inside
    created = (
        outside
        & (res.inst_plan > res.problem.threshold)
        & (res.inst_plan > res.inst_nominal + 1e-9)
    )
    assert not created.any(), np.flatnonzero(created)[:10]
    # and no junction spike: at most 1.5 x the window's own peak or the nominal's level
    for w, r in zip(res.windows, res.window_results, strict=True):
        if r.samples is None:
            continue
        interior = max(r.exact_peak, res.inst_plan[w.i0 + 2 : w.i_f - 1].max())
        for ks in junction_samples(w.i0, w.i_f, len(res.q)):
            bound = 1.5 * max(interior, res.inst_nominal[ks].max())
            assert res.inst_plan[ks].max() <= bound, (w.t0, ks)


def test_c3_plan_reports_the_jerk_steps(c3_plans):
    res = c3_plans["rrrrr_constrained"]
    assert len(res.junctions) == len(res.windows)
    for (a, b), w, r in zip(res.junctions, res.windows, res.window_results, strict=True):
        assert (a.t, b.t) == (w.t0, w.tf)
        if r.samples is None:
            assert a.jerk_step == b.jerk_step == 0.0
    # the window the C2 splice joined with a jerk of 655 where the nominal has 4
    ends = zip(res.junctions, res.windows, strict=True)
    start = next(a for (a, _), w in ends if abs(w.t0 - 6.18) < 5e-3)
    assert start.plan_peak < 0.5 * 655 and start.jerk_step < 0.25 * 607


def test_c2_splice_leaves_the_jerk_step_that_c3_removes_at_little_cost():
    problem, base, w = _window("rrrrr_constrained", 6.18)
    Q = np.array(problem.settings.Q)
    step, objective = {}, {}
    for splice in ("c2", "c3"):
        r = _optimize(problem, base, w, splice=splice, extra_starts=())
        q = base.nominal.q.copy()
        q[w.i0 : w.i_f + 1] = r.samples
        ends = junction_steps(q, base.nominal.q, base.nominal.t, Q, w.i0, w.i_f)
        step[splice] = max(e.jerk_step for e in ends) / r.exact_peak
        objective[splice] = r.iterations[r.kept].measured_objective
    # the C2 splice joins a jerk of about 600 to the nominal's 4; C3 turns it inside
    assert step["c2"] > 0.15 and step["c3"] < C3_END_TOLERANCE and step["c2"] > 4 * step["c3"]
    assert objective["c3"] <= 1.02 * objective["c2"]  # measured as both minimize


def test_matching_z_jerk_matches_every_joint_jerk():
    """q_m''' follows from the closure: with z, z', z'', z''' and the task's x''' as the
    nominal's, all of q''' at a window end is the nominal's (to the nominal's own distance
    from the manifold and the differences' error)."""
    problem = build(load_config(ROOT / "configs" / "rrrrr_constrained.yaml"))
    base = plan(problem, optimize=False)
    w = next(w for w in base.windows if abs(w.t0 - 6.18) < 5e-3)
    Q = np.array(problem.settings.Q)
    J0 = task_value_jacobian(problem.robot, problem.task, w.start.q[None])[1][0]
    par = choose_z(J0, 2)
    s = OptimizerSettings()
    tr = problem.trajectory
    mesh = initial_mesh(w.t0, w.tf, tr.breakpoints, lambda t: tr.kind_at(t) == "blend")
    mesh = hold_ends(mesh, s.end_length, s.held_order)
    prob = WindowProblem(
        problem.robot,
        problem.task,
        tr,
        mesh,
        par,
        w.start,
        w.end,
        Q,
        "squared",
        (base.nominal.t, base.nominal.q),
        s.continuity,
    )
    z = solve(prob, prob.initial_guess()).z
    for state in (w.start, w.end):
        jets = prob.joint_motion(z, np.array([state.t]))[:, 0]
        for d, want in enumerate((state.q, state.qd, state.qdd, state.qddd)):
            scale = max(1.0, float(np.abs(want).max()))
            np.testing.assert_allclose(jets[d], want, atol=2e-4 * scale * 10**d)


# --------------------------------------------------------------------------- guarded closures
def _window(name: str, t0: float):
    """The nominal's window that starts at t0 (to a few samples: where the nominal's jerk
    passes the threshold moves by a sample or two when the nominal changes)."""
    problem = build(load_config(ROOT / "configs" / f"{name}.yaml"))
    base = plan(problem, optimize=False)
    w = next(w for w in base.windows if abs(w.t0 - t0) < 5e-3)
    return problem, base, w


def _optimize(problem, base, w, nlp=solve, **settings):
    s = dataclasses.replace(problem.optimizer, **settings)
    Q = np.array(problem.settings.Q)
    ref = (base.nominal.t, base.nominal.q)
    return optimize_window(problem.robot, problem.task, problem.trajectory, w, ref, Q, s, nlp)


@pytest.mark.parametrize("source", ["rrrtt_constrained", "rrrtt 5 5", "rrrtt 5 3"])
def test_held_end_elements_leave_the_jerk_room_to_turn(source):
    """A window at the trajectory's start turns the nominal's start transient on its held
    start element. At order 6 the jerk there is a cubic, too stiff to turn and then follow
    the window's own: the jerk stepped at the held element's inner end, each refinement of
    its neighbour sharpened the step, and the window crawled through five or six mesh
    iterations to an optimum 8-9 % above what order 8 (the default) finds in two or three.
    Here on rrrtt_constrained and two random RRRTT paths (bench_random's generator)."""
    from conftest import bench_random_problem

    if source.startswith("rrrtt "):
        _, seed, index = source.split()
        problem = bench_random_problem("rrrtt", int(seed), int(index))
    else:
        problem = build(load_config(ROOT / "configs" / f"{source}.yaml"))
    assert problem.optimizer.held_order == 8  # squared: the snap price sets the turn
    base = plan(problem, optimize=False)
    w = base.windows[0]
    assert w.t0 < 0.01
    default = _optimize(problem, base, w)
    stiff = _optimize(problem, base, w, end_order=6)
    assert default.stop == "converged" and len(default.iterations) <= 3
    assert len(stiff.iterations) >= 5
    ours = default.iterations[default.kept].measured_objective
    assert ours < 0.95 * stiff.iterations[stiff.kept].measured_objective


def test_a_mesh_iteration_whose_closure_fails_steps_back():
    problem, base, w = _window("rrrrr_constrained", 6.18)
    calls = []

    def failing(prob, z0, **kw):
        calls.append(len(prob.mesh))
        if len(calls) >= 3:  # the third mesh's solve, and any retry with another z
            raise ClosureError("injected: the closure of q_m did not converge")
        return solve(prob, z0, **kw)

    r = _optimize(problem, base, w, failing, extra_starts=())
    assert r.stop == "closure_failed"
    assert r.status.startswith("closure failed on mesh iteration 3 (injected")
    assert r.samples is not None and r.kept is not None and r.kept < len(r.iterations)
    assert "kept mesh iteration" in r.status


def test_a_first_mesh_that_closes_nowhere_is_refined_everywhere():
    """When no start closes on the first mesh (nor with short ends or another z), the
    first mesh refined everywhere is tried: the window is spliced from there, and says so."""
    problem, base, w = _window("rrrrr_constrained", 6.18)
    first: list[WindowProblem] = []

    def failing(prob, z0, **kw):
        if not first:
            first.append(prob)
        if prob.nz <= first[0].nz:  # every solve on a mesh no larger than the first
            raise ClosureError("injected: the closure of q_m did not converge")
        return solve(prob, z0, **kw)

    r = _optimize(problem, base, w, failing, extra_starts=())
    assert r.samples is not None and r.stop in ("converged", "element_budget"), r.status
    assert any(n.startswith("a finer first mesh") for n in r.notes), r.notes
    coarse = [(e.t0, e.t1, e.order) for e in first[0].mesh]
    assert r.iterations[0].elements != coarse  # the first kept mesh is the refined one


def test_a_closure_failure_in_the_re_meshing_refines_everywhere(monkeypatch):
    problem, base, w = _window("rrrrr_constrained", 6.18)

    def failing(self, z, t):
        raise ClosureError("injected: the cost between the nodes did not close")

    monkeypatch.setattr(WindowProblem, "instantaneous_cost", failing)
    r = _optimize(problem, base, w, extra_starts=())
    assert r.stop in ("converged", "element_budget"), r.status
    assert r.samples is not None
    # Algorithm 3.4 needs the cost between the nodes: without it every element is refined
    orders = [[e[2] for e in it.elements] for it in r.iterations]
    assert len(r.iterations[1].elements) >= len(r.iterations[0].elements)
    assert orders[1] != orders[0]


def test_a_random_rrrtt_window_that_failed_by_closure_now_splices():
    """Via points moved up to 0.4 m (seed 23), the first window (the nominal's start
    transient, 1.3 s on one element): it failed with "closure of q_m did not converge",
    and with the damped closure still no start closed on the element bent to meet the
    transient's derivatives; short end elements absorb them."""
    problem = build(perturbed_config("rrrtt_constrained", 23, 0.4))
    base = plan(problem, optimize=False)
    r = _optimize(problem, base, base.windows[0])
    assert r.stop in ("converged", "mesh_cap", "element_budget", "mesh_limit"), r.status
    assert r.samples is not None


# --------------------------------------------------------------------------- starts
def test_the_cubic_continuation_finds_the_better_minimum():
    """rrrrr_unconstrained, window 6.18 .. 6.88 s: an independent solver found 7 % below
    the quintic start's minimum; with Gauss-Newton steps the cubic start, carried onto the
    first mesh, finds it. (The secant model's steps take the cubic start into the quintic
    start's basin on this window: the continuation is tested where it does find another.)"""
    problem, base, w = _window("rrrrr_unconstrained", 6.18)
    single = _optimize(problem, base, w, sqp_model="gauss_newton")
    multi = _optimize(problem, base, w, extra_starts=(3,), sqp_model="gauss_newton")
    assert [s.line_order for s in multi.starts] == [5, 3]
    first, cubic = (s.measured_objective for s in multi.starts)
    assert cubic < 0.97 * first
    best = multi.iterations[multi.kept].measured_objective
    assert best < 0.96 * single.iterations[single.kept].measured_objective
    # the start kept is the one that measured lowest on the first mesh
    assert multi.iterations[0].measured_objective == pytest.approx(min(first, cubic))


def test_a_window_started_from_a_motion_ends_in_that_motions_basin():
    """rrrrr_unconstrained, window 6.18 .. 6.88 s, default settings: the minimum-jerk start
    ends in the higher of the window's two minima. Started from a motion in the lower one
    (the samples the cubic continuation with Gauss-Newton steps ends at, see above), the
    same settings end in the lower one; started from their own optimum, they stay there."""
    problem, base, w = _window("rrrrr_unconstrained", 6.18)
    s = problem.optimizer
    Q = np.array(problem.settings.Q)
    args = (problem.robot, problem.task, problem.trajectory, w, (base.nominal.t, base.nominal.q))
    default = optimize_window(*args, Q, s)
    lower = _optimize(problem, base, w, extra_starts=(3,), sqp_model="gauss_newton")
    assert default.samples is not None and lower.samples is not None

    def objective(r):
        return r.iterations[r.kept].measured_objective

    assert objective(lower) < 0.96 * objective(default)
    started = optimize_window(*args, Q, s, start=lower.samples)
    assert started.stop == "converged" and started.samples is not None
    assert objective(started) < 0.96 * objective(default)
    assert objective(started) == pytest.approx(objective(lower), rel=1e-2)
    # the first mesh already starts there: its optimum is the lower basin's
    first = started.iterations[0].measured_objective
    assert first < 0.96 * default.iterations[0].measured_objective
    again = optimize_window(*args, Q, s, start=default.samples)
    assert objective(again) == pytest.approx(objective(default), rel=s.eps)
    # the start is the window's samples, one row of every joint each
    rows = w.i_f - w.i0 + 1
    with pytest.raises(ShapeError, match=rf"start has shape \({rows - 1}, 5\).*\({rows}, 5\)"):
        optimize_window(*args, Q, s, start=default.samples[1:])
    bad = default.samples.copy()
    bad[3, 1] = np.nan
    with pytest.raises(ShapeError, match="start has NaN or infinite joint positions"):
        optimize_window(*args, Q, s, start=bad)
    with pytest.raises(ShapeError, match=rf"start is not an array .* shape \({rows}, 5\)"):
        optimize_window(*args, Q, s, start=[[0.0] * 5, [0.0] * 4])


@pytest.mark.parametrize(("robot", "index"), [("planar6", 0), ("gantry_arm", 2)])
def test_a_random_window_started_from_its_own_optimum_stays_there(robot, index):
    """bench_random's paths on robots other than the thesis's: a window started from the
    samples it ended at ends at the same objective (to the mesh's tolerance), on the path."""
    from conftest import bench_random_problem

    problem = bench_random_problem(robot, 0, index)
    base = plan(problem, optimize=False)
    assert base.windows, "the path no longer has a window"
    w = max(base.windows, key=lambda w: w.tf - w.t0)
    first = _optimize(problem, base, w)
    assert first.samples is not None and first.kept is not None
    Q = np.array(problem.settings.Q)
    ref = (base.nominal.t, base.nominal.q)
    args = (problem.robot, problem.task, problem.trajectory, w, ref, Q, problem.optimizer)
    again = optimize_window(*args, start=first.samples)
    assert again.samples is not None and again.kept is not None
    a = first.iterations[first.kept].measured_objective
    b = again.iterations[again.kept].measured_objective
    assert b == pytest.approx(a, rel=10 * problem.optimizer.eps)
    rows = slice(w.i0, w.i_f + 1)
    track = tracking_errors(problem.robot, problem.task, again.samples, base.nominal.x[rows])
    assert track.max() < 1e-9


def test_the_secant_model_ends_at_gauss_newtons_optimum_in_fewer_steps(monkeypatch):
    """rrrrr_unconstrained, window 6.18 .. 6.88 s: Gauss-Newton's steps crawl in a
    shrinking trust region (most of them Clarabel QPs); with the secant estimate of the
    residuals' curvature the steps predict the decrease and the SQP reaches the same
    optimum, to the mesh's tolerance, in fewer evaluations and fewer QPs. (The window at
    17.19 s was the case while ``sqp_tol`` was 1e-5; at 1e-4 Gauss-Newton's crawl there
    is shorter, 12 evaluations against the secant's 9.) The steps the trust box stops are
    Clarabel's box QPs here, the models' own comparison: with the default ball steps
    inside the box neither model solves a QP on this window, and the secant one still
    needs fewer evaluations."""
    from mjplan.optimize import solver

    problem, base, w = _window("rrrrr_unconstrained", 6.179)
    balls = _optimize(problem, base, w), _optimize(problem, base, w, sqp_model="gauss_newton")
    assert balls[0].stop == balls[1].stop == "converged"
    assert balls[0].evaluations < 0.75 * balls[1].evaluations
    assert balls[0].qp_solves == balls[1].qp_solves == 0
    monkeypatch.setattr(solver, "BALL_STEPS", False)
    secant = _optimize(problem, base, w)
    plain = _optimize(problem, base, w, sqp_model="gauss_newton")
    assert secant.stop == plain.stop == "converged"
    a = secant.iterations[secant.kept].measured_objective
    b = plain.iterations[plain.kept].measured_objective
    assert a == pytest.approx(b, rel=problem.optimizer.eps / 10)
    assert secant.evaluations < 0.75 * plain.evaluations
    assert secant.qp_solves < 0.5 * plain.qp_solves


def test_sqp_model_is_checked():
    with pytest.raises(ShapeError, match=r"optimizer\.sqp_model = 'newton' must be 'secant'"):
        OptimizerSettings(sqp_model="newton")  # type: ignore[arg-type]


# --------------------------------------------------------------------------- statuses
PREFIX = {
    "converged": "converged after ",
    "mesh_cap": "mesh cap reached: ",
    "element_budget": "element budget reached: the next mesh needs ",
    "mesh_limit": "mesh limit reached: no element left to refine",
    "closure_failed": "closure failed on ",
    "kept_nominal": "kept nominal because ",
    "error": "stopped by an error: ",
}


def test_statuses_say_in_words_what_stopped_the_window(c3_plans):
    problem, base, w = _window("rrrrr_constrained", 6.18)
    results = [
        _optimize(problem, base, w, max_mesh_iterations=2),
        _optimize(problem, base, w, max_elements=4),
        *[r for res in c3_plans.values() for r in res.window_results],
    ]
    stops = {r.stop for r in results}
    assert {"converged", "mesh_cap", "element_budget"} <= stops <= set(STOPS)
    for r in results:
        assert r.status.startswith(PREFIX[r.stop]), (r.stop, r.status)
        assert "limit" not in r.status  # the old "stopped at 33 elements (limit 60)"
    capped = results[0]
    assert capped.status.startswith("mesh cap reached: 2 mesh iterations")
    budget = results[1]
    assert "the budget is 4" in budget.status


def test_a_status_says_each_step_once_and_counts_the_raised_margins():
    from mjplan.optimize.window import WindowResult

    def raised(m: float) -> str:
        return (
            f"solved again with the nodes kept {m:g} of the limit inside the upper position "
            "limit of j1 (its samples passed it by 0.001 of it)"
        )

    guard = "solved again with every node kept 0.02 of each limit inside the limit of j2"
    split = "split 1 element(s) where z left the chart between nodes (t = 0.100 .. 0.200 s)"
    two = WindowResult(0.0, 1.0, 0, 10, ["j1"], "")
    two.notes = [split, raised(0.01), raised(0.02)]
    two.finish("converged", "converged after 2 mesh iterations")
    assert two.status == "; ".join(["converged after 2 mesh iterations", *two.notes])
    many = WindowResult(0.0, 1.0, 0, 10, ["j1"], "")
    many.notes = [split, raised(0.01), guard, raised(0.02), raised(0.04)]
    many.finish("converged", "converged after 3 mesh iterations")
    assert many.status == (
        "converged after 3 mesh iterations; " + split + "; " + guard + "; solved again 3 "
        "times with the nodes kept further inside a limit its samples passed (the last time "
        "the nodes kept 0.04 of the limit inside the upper position limit of j1 (its samples "
        "passed it by 0.001 of it))"
    )
    # a window the splice refuses keeps what it did once, after why (a pr2 window said
    # its every note twice)
    before = many.status
    many.keep_nominal("kept nominal: the optimized window passes the position limit of j1")
    assert many.stop == "kept_nominal"
    assert (
        many.status
        == f"kept nominal: the optimized window passes the position limit of j1 ({before})"
    )


def test_the_report_carries_the_splice_and_the_window_outcomes(c3_plans):
    import json

    from mjplan.io import report_dict

    res = c3_plans["rrrrr_constrained"]
    report = json.loads(json.dumps(report_dict(res, None), allow_nan=False))
    assert report["splice"]["kind"] == "c3"
    steps = [w["splice"][e]["jerk_step"] for w in report["windows"] for e in ("start", "end")]
    assert report["splice"]["largest_jerk_step"] == pytest.approx(max(steps))
    for w in report["windows"]:
        assert w["stopped_by"] in STOPS and w["status"].startswith(PREFIX[w["stopped_by"]])
        assert set(w["splice"]["start"]) == {"t", "jerk_step", "plan_peak", "nominal_level"}
        assert w["starts"][0]["line_order"] == 5
        assert all(it["z_joints"] for it in w["iterations"])
        if w["spliced"]:
            assert 1 <= w["kept_iteration"] <= w["mesh_iterations"]


def test_refinement_never_makes_an_element_shorter_than_the_minimum():
    from mjplan.optimize.mesh import MIN_LENGTH, Element, refine

    errors = np.array([0.0, 0.0, 9.0, 0.0])  # not smooth: split at the worst midpoint
    near_end = Element(0.0, 0.1, 8)
    parts = refine(near_end, errors, np.array([0.02, 0.05, 0.0995, 0.1]), 3.0, 2, 8)
    assert min(e.h for e in parts) >= MIN_LENGTH  # the cut 0.5 ms from the end moves
    tiny = Element(1.0, 1.0 + 1.5 * MIN_LENGTH, 8)
    times = 1.0 + np.array([0.2, 0.5, 0.8, 1.0]) * tiny.h
    assert refine(tiny, errors, times, 3.0, 2, 8) == [tiny]


@pytest.mark.parametrize("max_order", [6, 7, 8])
def test_refining_everywhere_holds_every_motion_of_the_old_mesh(max_order):
    """The confirmation's mesh is a refinement: each old element's polynomial is one on it.

    An element at the top order is halved; a half must be able to carry the parent's
    polynomial exactly, or the confirmation compares optima over different spaces.
    """
    from mjplan.optimize.mesh import Element
    from mjplan.optimize.operators import operators
    from mjplan.optimize.remesh import refine_all

    old = [Element(0.0, 0.3, 6, held=True), Element(0.3, 0.8, max_order), Element(0.8, 1.0, 4)]
    new = refine_all(old, 2, max_order)
    assert new[0] == old[0]  # a held element (a C3 end) stays as it is
    rng = np.random.default_rng(max_order)
    for el in old[1:]:
        poly = np.polynomial.Polynomial(rng.normal(size=el.order + 1), domain=[el.t0, el.t1])
        parts = [e for e in new if el.t0 - 1e-15 <= e.t0 and e.t1 <= el.t1 + 1e-15]
        assert parts and parts[0].t0 == el.t0 and parts[-1].t1 == el.t1
        for e in parts:
            ops = operators(e.order)
            tau = np.linspace(-1.0, 1.0, 9)
            for d in range(4):  # values and the three derivatives the transcription uses
                got = ops.evaluation(tau, d) @ poly(e.times(ops.nodes)) * (2.0 / e.h) ** d
                want = poly.deriv(d)(e.times(tau)) if d else poly(e.times(tau))
                np.testing.assert_allclose(got, want, rtol=1e-8, atol=1e-8 * np.abs(want).max())


def test_a_pass_riding_a_limit_in_round_off_counts_as_inside_it():
    """The pass kept is the lowest inside the limits; round-off above one is not outside."""
    from types import SimpleNamespace

    from mjplan.limits import JointLimits
    from mjplan.optimize.window import _limit_excess

    inf = np.full(2, np.inf)
    lim = JointLimits(
        ("a", "b"), -np.ones(2), np.ones(2), np.full(2, 10.0), inf, inf, (False, False)
    )
    t = np.arange(50) * 1e-3
    q = np.zeros((50, 2))
    q[:, 0] = 1.0  # joint a rides its upper limit, as a nominal held there does
    window = SimpleNamespace(i0=10, i_f=39)
    samples = q[10:40].copy()
    samples[5, 0] = 1.0 + 1e-13
    assert _limit_excess(samples, window, (t, q), lim) == 0.0
    samples[5, 0] = 1.0 + 1e-6  # a real excess is measured in full
    assert _limit_excess(samples, window, (t, q), lim) == pytest.approx(1e-6, rel=1e-6)


@pytest.mark.parametrize(
    ("name", "t0"), [("rrrrr_unconstrained", 6.18), ("rrrrr_constrained", 14.27)]
)
def test_an_extra_start_is_solved_tightly_only_when_it_already_beats_the_first(name, t0):
    """The cubic start is solved loosely on the first mesh and continues only if it wins.

    The window at 6.18 s of the unconstrained RRRRR has two minima and the cubic start
    finds the lower (with Gauss-Newton steps, see the test above); at 14.27 s of the
    constrained one both starts find the same basin.
    """
    problem, base, w = _window(name, t0)
    s = problem.optimizer
    tols: list[float] = []

    def recording(prob, z0, **kw):
        tols.append(kw["tol"])
        assert kw["secant"] is False  # what sqp_model asks for reaches the SQP
        return solve(prob, z0, **kw)

    r = _optimize(problem, base, w, recording, extra_starts=(3,), sqp_model="gauss_newton")
    main, extra = r.starts  # the line order's start, then the cubic one
    assert (main.line_order, extra.line_order) == (s.line_order, 3)
    kept = r.iterations[0].measured_objective
    assert kept == min(main.measured_objective, extra.measured_objective)
    # first mesh: the main start tight, the cubic start's own mesh and its carried solve
    # loose, then a tight polish only when the loose solve already measured lower
    won = extra.measured_objective < main.measured_objective
    assert tols[:3] == [s.sqp_tol, s.start_tol, s.start_tol]
    assert (
        (tols[3] == s.sqp_tol and len(r.iterations) == len(tols) - 3)
        if won
        else (len(r.iterations) == len(tols) - 2)
    )
    if name == "rrrrr_unconstrained":
        assert won and extra.measured_objective < 0.97 * main.measured_objective


def test_an_extra_start_whose_first_mesh_was_split_goes_on_from_the_split_mesh():
    """bench_random's rrrtt path 5: the cubic start's loose solve on the first mesh splits
    two elements where z leaves the chart between nodes; it wins (with Gauss-Newton steps),
    and is solved on from the split mesh (its z belongs to that mesh, not to the first)."""
    import yaml

    from mjplan.config import from_dict
    from mjplan.random_paths import path_config, random_path

    tpath = ROOT / "configs" / "rrrtt_constrained.yaml"
    data = yaml.safe_load(tpath.read_text())
    data.setdefault("optimizer", {}).update(workers=1, extra_starts=[3], sqp_model="gauss_newton")
    base = build(dataclasses.replace(from_dict(data, str(tpath)), path=tpath))
    rng = np.random.default_rng([0, 5])
    path = random_path(
        base.robot, base.task, rng, length=(0.3, 1.5), speed=(0.3, 1.5), blend=(0.02, 0.1), turn=0.3
    )
    cfg = from_dict(path_config(data, path, "rrrtt_5"), str(tpath))
    result = plan(build(dataclasses.replace(cfg, path=tpath)))
    split = [r for r in result.window_results if any(n.startswith("split") for n in r.notes)]
    assert split, "the path no longer exercises a split first mesh"
    for r in split:
        assert r.stop == "converged" and r.samples is not None
        main, extra = r.starts
        assert extra.measured_objective < main.measured_objective
        assert r.iterations[0].measured_objective == extra.measured_objective
    assert result.plan_tracking_error < 1e-9


def test_a_window_given_the_nominals_task_samples_plans_as_one_that_samples_them():
    # the plan hands each window the task at its samples from the nominal's own sampling
    # (NominalTrajectory.xd), where a pose window once sampled the trajectory again: the
    # same numbers, so the same window, to the bit
    problem = build(load_config(ROOT / "configs" / "gantry_arm_pose.yaml"))
    base = plan(problem, optimize=False)
    nom = base.nominal
    assert nom.xd is not None and nom.xd.shape == (3, nom.t.size, problem.task.m)
    w = min(base.windows, key=lambda w: w.tf - w.t0)
    rows = slice(w.i0, w.i_f + 1)
    target = TaskSample(nom.t[rows], nom.x[rows], nom.xd[:, rows])
    again = problem.trajectory.sample(nom.t[rows])
    assert np.array_equal(again.value, target.value) and np.array_equal(again.xd, target.xd)
    Q = np.array(problem.settings.Q)
    args = (problem.robot, problem.task, problem.trajectory, w, (nom.t, nom.q), Q)
    given = optimize_window(*args, problem.optimizer, target=target)
    own = optimize_window(*args, problem.optimizer)
    assert given.samples is not None and np.array_equal(given.samples, own.samples)
    # and the window does take them: a task 0.1 mm aside closes elsewhere
    aside = target.value.copy()
    aside[:, 0] += 1e-4
    moved = optimize_window(*args, problem.optimizer, target=TaskSample(target.t, aside, target.xd))
    assert moved.samples is not None and not np.allclose(moved.samples, own.samples, atol=1e-6)
