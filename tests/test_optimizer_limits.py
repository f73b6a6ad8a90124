"""Joint limits inside the segment optimizer: for each kind, a config whose unconstrained
optimum breaks a limit the nominal keeps, planned with that limit, keeps it at every
sample, and still splices its windows."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from conftest import bench_random_config, build_config
from test_runs import _config, _plan

from mjplan.limits import motion_rates
from mjplan.optimize.solver import solve
from mjplan.planner import build, plan

CASES = [  # config, kind, joint, limit: between the nominal's largest and the optimum's
    ("rrrtt_constrained", "position", "joint5", 0.15),
    ("rrrrr_constrained", "velocity", "joint3", 4.5),
    ("rrrrr_unconstrained", "acceleration", "joint1", 10.7),
    ("rrrrr_unconstrained", "jerk", "joint1", 266.0),
]
KIND = {"position": 0, "velocity": 1, "acceleration": 2, "jerk": 3}


def _largest(q: np.ndarray, kind: str, j: int) -> float:
    """The largest |value| of a kind over the samples (rates by the limits' differences)."""
    if kind == "position":
        return float(np.abs(q[:, j]).max())
    rate = motion_rates(q, 0.001)[KIND[kind] - 1]
    return float(np.abs(rate[:, j]).max())


@pytest.fixture(scope="module")
def unconstrained(tmp_path_factory):
    folder = tmp_path_factory.mktemp("free")
    names = sorted({c[0] for c in CASES})
    return {name: _plan(_config(folder, name=name)) for name in names}


@pytest.mark.parametrize(("name", "kind", "joint", "limit"), CASES, ids=[c[1] for c in CASES])
def test_a_limit_the_optimum_breaks_is_kept(tmp_path, unconstrained, name, kind, joint, limit):
    free = unconstrained[name]
    j = free.problem.robot.joint_names.index(joint)
    # the case is what it says: the nominal keeps the limit, the free optimum does not
    assert _largest(free.nominal.q, kind, j) < limit < _largest(free.q, kind, j)
    value = [-limit, limit] if kind == "position" else limit
    result = _plan(_config(tmp_path, name=name, limits={kind: {joint: value}}))
    assert _largest(result.q, kind, j) <= limit * (1 + 1e-9)
    assert not result.usage_plan.violations
    # and the optimizer still works inside it: every window spliced, the objective lower
    assert all(r.samples is not None for r in result.window_results)
    assert result.plan_cost.squared < result.nominal_cost.squared


def test_windows_where_the_nominal_passes_a_limit_are_repaired(tmp_path):
    # the constrained RRRTT nominal jerks joint1 at 18,000 rad/s^3 in its corners; with a
    # jerk limit of 300 the windows there (and any other sample past it) are optimized
    # inside the limit
    result = _plan(_config(tmp_path, limits={"jerk": {"joint1": 300.0}}))
    j = 0
    assert _largest(result.nominal.q, "jerk", j) > 10 * 300.0
    assert _largest(result.q, "jerk", j) <= 300.0 * (1 + 1e-9)
    assert not result.usage_plan.violations


def test_limits_hold_under_the_norm_objective(tmp_path):
    # the prox-linear SOCP has epigraph variables after the step: the limit rows must be
    # padded past them (they once crashed it with a shape mismatch)
    name, kind, joint, limit = CASES[0]
    result = _plan(
        _config(
            tmp_path,
            name=name,
            limits={kind: {joint: [-limit, limit]}},
            optimizer__objective="norm",
        )
    )
    j = result.problem.robot.joint_names.index(joint)
    assert _largest(result.q, kind, j) <= limit * (1 + 1e-9)
    assert not result.usage_plan.violations
    # a window whose samples pass the limit keeps the nominal and says so; the rest splice
    for r in result.window_results:
        assert r.samples is not None or "passes the position limit" in r.status
    assert sum(r.samples is not None for r in result.window_results) >= 4
    assert result.plan_cost.cost < result.nominal_cost.cost


def test_limits_the_optimum_keeps_do_not_hold_the_norm_objective_back(tmp_path):
    # the constrained RRRTT nominal comes near joint 1's speed limit, so the limit rows
    # enter the prox-linear SOCPs; Clarabel once stalled on them (InsufficientProgress) and
    # the SQP stopped early at 2.3x the cost it reaches with the limits widened tenfold,
    # although that optimum keeps the real limits

    from mjplan.config import load_config
    from mjplan.limits import limit_usage
    from mjplan.planner import plan

    # the thesis's mesh settings (cubic lines, one start), two mesh iterations: enough to
    # show it (the stall was on the first mesh: 1422 against 617 before the fix)
    cfg = _config(
        tmp_path,
        optimizer__objective="norm",
        optimizer__max_mesh_iterations=2,
        optimizer__line_order=3,
        optimizer__extra_starts=[],
    )
    problem = build(load_config(cfg))
    real = problem.optimizer.limits
    wide = dataclasses.replace(real, velocity=10 * real.velocity)
    free = plan(
        dataclasses.replace(problem, optimizer=dataclasses.replace(problem.optimizer, limits=wide))
    )
    assert not limit_usage(free.q, problem.settings.period, real).violations
    held = plan(problem)
    assert held.plan_cost.cost <= 1.05 * free.plan_cost.cost


def test_the_overshoot_is_what_the_limit_check_measures(rrrtt):
    """``_overshoot`` (what raises a pass's margins) sees what ``limit_usage`` sees: per
    derivative the largest excess over the limit, on the side and joint where it is."""
    from types import SimpleNamespace

    from mjplan.limits import JointLimits, limit_usage
    from mjplan.optimize.window import _overshoot

    rng = np.random.default_rng(3)
    lim = dataclasses.replace(
        JointLimits.of_robot(rrrtt),
        lower=np.array([-0.29, -0.28, -np.inf, -0.1, -0.12]),
        upper=np.array([0.28, 0.29, np.inf, 0.12, 0.1]),
        velocity=np.full(5, 2.0),
        acceleration=np.full(5, 40.0),
        jerk=np.full(5, 400.0),
    )
    t = np.arange(400) * 0.001
    passed = dict.fromkeys(range(4), 0)
    for _ in range(20):
        q = 0.3 * np.sin(rng.uniform(1, 12, 5) * t[:, None] + rng.uniform(0, 6, 5))
        q[:, 3:] *= rng.uniform(0.3, 0.45)
        window = SimpleNamespace(i0=20, i_f=379)
        reference = (t, q + rng.normal(0, 1e-3, q.shape) * (np.arange(400) < 20)[:, None])
        samples = q[20:380]
        over = _overshoot(samples, window, reference, lim)
        local = reference[1][16:384].copy()  # the window and four samples either side
        local[4:364] = samples
        usage = limit_usage(local, 0.001, lim)
        for k, kind in enumerate(("position", "velocity", "acceleration", "jerk")):
            worst = usage.worst[kind]
            assert worst is not None
            expected = max(worst.ratio - 1.0, 0.0)
            assert over[k].max() == pytest.approx(expected, rel=1e-9, abs=1e-12)
            if expected > 1e-9:  # on the joint and the side the check names
                passed[k] += 1
                below = worst.value < 0 if kind != "position" else worst.limit < 0
                assert over[k, 0 if below else 1, worst.joint] == pytest.approx(expected, rel=1e-9)
    assert all(passed.values()), passed  # every kind was passed in some draws


def _random_planar6_plan(index: int, nlp=solve):
    """bench_random's planar6 path ``index`` (seed 0), planned with one worker."""
    from conftest import bench_random_problem

    from mjplan.planner import plan

    return plan(bench_random_problem("planar6", 0, index), nlp=nlp)


def test_a_window_whose_nominal_rides_a_stroke_end_is_optimized_inside_it():
    """bench_random's planar6 path 4: the nominal holds the telescoping joint3 at its lower
    stroke end (0 m) through the window at 3.1 s. With the nodes kept 2 % of the stroke
    inside, the optimum cost 2.6 times the nominal and the window kept the nominal; held at
    the limit itself, its samples pass it by 4e-4 of the stroke and it is solved again with
    that joint's margin raised, and spliced below the nominal, inside every limit."""
    from mjplan.limits import limit_usage

    result = _random_planar6_plan(4)
    problem = result.problem
    j = problem.robot.joint_names.index("joint3")
    lim = problem.optimizer.limits
    assert lim is not None
    pairs = list(zip(result.windows, result.window_results, strict=True))
    w, r = next((w, r) for w, r in pairs if abs(w.t0 - 3.075) < 2e-3)
    # the case is what it says: the nominal rides the stroke's end through the window
    nominal = result.nominal.q[w.i0 : w.i_f + 1]
    assert limit_usage(nominal, 0.001, lim).fraction["position"][j] == pytest.approx(1.0)
    assert "solved again with the nodes kept" in r.status and "joint3" in r.status
    assert r.samples is not None
    kept = r.iterations[r.kept].measured_objective
    assert kept < 0.95 * w.nominal.squared
    assert not result.usage_plan.violations
    assert result.plan_tracking_error < 1e-9


def test_a_window_the_raised_margins_do_not_bring_inside_falls_back_to_the_guard():
    """bench_random's planar6 path 49: in the window at 1.21 s the samples pass joint3's
    speed limit (0.5 m/s) by 2 %, then, with that margin raised, by 7.5 %. The pass is then
    solved again from its own start with every node 2 % inside every limit, the margin
    the window keeps from then on, and the window is spliced inside the limits (it kept the
    nominal, 350 times its optimum, when the raises were all it had)."""
    result = _random_planar6_plan(49)
    pairs = list(zip(result.windows, result.window_results, strict=True))
    w, r = next((w, r) for w, r in pairs if abs(w.t0 - 1.214) < 2e-3)
    assert "solved again with every node kept 0.02 of each limit" in r.status
    assert r.samples is not None
    assert r.iterations[r.kept].measured_objective < 0.01 * w.nominal.squared
    assert not result.usage_plan.violations
    assert result.plan_tracking_error < 1e-9


def test_a_window_the_guard_leaves_outside_is_run_again_with_the_limits_priced_higher():
    """bench_random's planar6 path 13: the nominal holds joint3 at its lower stroke end
    (0 m) through the first half of the window at 3.78 s, whose optimum (0.12 against the
    nominal's 5.2) settled 5e-6 m below it. The SQP's exact penalty priced a unit of the
    violation below its multiplier there, so no raised margin and not the guard brought it
    inside, and the window kept the nominal; run again with the limits priced ten times
    higher, it ends inside them and is spliced at a fortieth of the nominal's measure.
    Those passes are solved to a tenth of ``sqp_tol``: solved to ``sqp_tol`` itself, the
    window settled on its three-element mesh with the samples 2e-7 m past the stroke's end
    and kept the nominal."""
    tols: list[tuple[float, float, bool]] = []  # window start, tolerance, margins raised?

    def recording(prob, z0, **kw):
        default = prob.default_margins(prob.robot.nq)
        tols.append((prob.start.t, kw["tol"], not np.array_equal(prob.margins, default)))
        return solve(prob, z0, **kw)

    result = _random_planar6_plan(13, recording)
    s = result.problem.optimizer
    here = [(tol, raised) for t0, tol, raised in tols if abs(t0 - 3.777) < 2e-3]
    assert here[0] == (s.sqp_tol, False)  # the window's first pass, as every window's
    assert any(raised for _, raised in here)
    assert all(tol == 0.1 * s.sqp_tol for tol, raised in here if raised)
    pairs = list(zip(result.windows, result.window_results, strict=True))
    w, r = next((w, r) for w, r in pairs if abs(w.t0 - 3.777) < 2e-3)
    assert "solved again with every node kept 0.02 of each limit" in r.status
    assert "run again with the limits priced 10 times higher" in r.status
    assert r.stop == "converged" and r.samples is not None
    assert r.iterations[r.kept].measured_objective < 0.05 * w.nominal.squared
    assert not result.usage_plan.violations
    assert result.plan_tracking_error < 1e-9


def test_a_margin_raised_on_one_mesh_is_halved_on_the_next(monkeypatch):
    """bench_random's RRRTT path 24 (seed 1): on the window's first mesh the samples pass
    joint2's speed limit by 0.6 % and its margin is raised from 2 % to 3.2 %. Kept at that
    for the finer meshes, whose samples follow the nodes closer, the window ends 5 % above
    what it reaches with the raise halved on each new mesh; and the halved plan is inside
    every limit."""
    from conftest import bench_random_problem

    import mjplan.optimize.window as window_module
    from mjplan.planner import plan

    problem = bench_random_problem("rrrtt", 1, 24)
    halved = plan(problem)
    r = halved.window_results[0]
    assert (
        "solved again with the nodes kept 0.032 of the limit inside the lower velocity" in r.status
    )
    assert not halved.usage_plan.violations
    assert halved.plan_tracking_error < 1e-9
    monkeypatch.setattr(window_module, "_MARGIN_DECAY", 1.0)  # the raise kept as it was
    kept = plan(problem)
    ours = r.iterations[r.kept].measured_objective
    theirs = kept.window_results[0].iterations[kept.window_results[0].kept].measured_objective
    assert ours < 0.97 * theirs


def test_a_window_near_a_fold_of_the_chart_keeps_its_branch_between_the_nodes():
    """bench_random's RRRRR path 29 (seed 1): its window at 0.97 s passes near a fold of the
    chart, where the Taylor steps of the node jets disagree. Started from the nearer step
    everywhere, the samples' closure landed on the other branch (joint3 at 356 rad/s) and
    the window kept its nominal, at five times the plan's cost; started from the positions
    interpolated there, every window is spliced, inside the limits and on the path, and the
    others converge. Between nodes 0.23 s apart the samples' closure can still jump to the
    other branch at one sample (joint3 at 611 rad/s, 1.2 rad in a period) while every node
    and their continuations stay on one: the pass was then kept with samples outside the
    limits, and the window refined that motion until its element budget ran out (21 s); a
    jump between samples now splits the element there, as a failed sample's closure does,
    and the window converges in a few mesh iterations at under a fifth of the nominal's
    squared measure (0.196 with the ball steps). Which mesh it ends on depends on round-off
    this near the fold, so the stop may also be the mesh limit. (Before the jump was found,
    it ran into its element budget at 0.2017 with one set of wheels, and the bound here was
    a quarter; it is a fifth again, as it was before.)

    On the time law it was found on: its flying end 0.35 of a period past a sample, not
    stretched onto the next (TaskTrajectory.lspb's period). Stretched, its speeds 5.6e-5 lower,
    the window at the fold keeps its nominal: the fold is that near."""
    import dataclasses

    from conftest import bench_random_problem

    from mjplan.planner import plan
    from mjplan.trajectory import TaskTrajectory

    problem = bench_random_problem("rrrrr", 1, 29)
    traj = problem.trajectory
    assert traj.speeds is not None and traj.speed_factor < 1.0
    as_found = TaskTrajectory.lspb(
        problem.task, traj.via, traj.speeds, traj.blend_radii, start_at_rest=traj.start_at_rest
    )
    result = plan(dataclasses.replace(problem, trajectory=as_found))
    fold = next(r for r in result.window_results if abs(r.t0 - 0.97) < 5e-3)
    assert fold.stop in ("converged", "mesh_limit")
    assert fold.samples is not None
    spliced = slice(fold.i0, fold.i_f + 1)  # the plan's own samples there, both measured
    assert np.sum(result.inst_plan[spliced] ** 2) < 0.2 * np.sum(result.inst_nominal[spliced] ** 2)
    others = [r.stop for r in result.window_results if r is not fold]
    assert others == ["converged"] * 3
    assert not result.usage_plan.violations
    assert result.plan_tracking_error < 1e-9


def test_a_window_that_keeps_a_limit_the_nominal_passes_is_spliced_at_a_higher_jerk():
    # a random path on the gantry arm (bench_random's ranges) with jerk limits at 0.8 of
    # what its unlimited plan uses: the nominal passes wrist_1's near t = 5 s, and the window
    # there keeps it at a squared measure 0.1 % above the nominal's. The splice once kept the
    # nominal for that (the lower jerk wins), and the plan failed with a LimitError
    config, tpath = bench_random_config("gantry_arm", 21, 1)
    base = build_config(config, tpath)
    jerk = [64.2, 37.8, 33.1, 98.6, 47.7, 35.3, 55.8, 92.4, 58.4]
    config["limits"] = {"jerk": dict(zip(base.robot.joint_names, jerk, strict=True))}
    result = plan(build_config(config, tpath))
    limit = np.array(jerk)
    rate = np.abs(motion_rates(result.q, base.settings.period)[2])
    assert (rate <= limit * (1 + 1e-9)).all()
    # the case is what it says: a window spliced where the nominal passes the limit, its
    # jerk measure above the nominal's there
    passing = np.abs(motion_rates(result.nominal.q, base.settings.period)[2]) > limit
    assert passing.any()
    higher = [
        w
        for w, r, (before, after) in zip(
            result.windows, result.window_results, result.window_costs, strict=True
        )
        if r.samples is not None
        and after.squared > before.squared
        and passing[w.i0 : w.i_f + 1].any()
    ]
    assert higher
    assert result.plan_tracking_error < 1e-9
