"""A time budget for the optimizer (optimizer.time_budget, window_time_budget): windows
stop when it runs out, keep their best iteration or the nominal, say so, and the plan stays
a valid one (on the path, inside the limits, not worse than the nominal)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from test_runs import _config, _plan

from mjplan.cli import main
from mjplan.config import ConfigError, load_config


def _valid(result) -> None:
    assert result.plan_tracking_error <= 1e-5
    assert not result.usage_plan.violations
    assert result.plan_cost.squared <= result.nominal_cost.squared * (1 + 1e-12)


def test_a_spent_run_budget_keeps_the_nominal_and_says_so(tmp_path):
    # a budget far below what starting one window takes: no window is optimized
    cfg = _config(tmp_path, optimizer__time_budget=1e-6, optimizer__workers=1)
    out = tmp_path / "run"
    assert main(["run", str(cfg), "--out", str(out), "--quiet"]) == 0
    report = json.loads((out / "report.json").read_text())
    assert report["windows"]
    for w in report["windows"]:
        assert w["stopped_by"] == "time_budget" and not w["spliced"]
        assert "time budget" in w["status"]
    assert report["optimized"]["squared_cost"] == report["nominal"]["squared_cost"]


def test_a_window_budget_cuts_each_window_short(tmp_path):
    # each window gets a tenth of a millisecond: its SQP takes no step, and the window
    # keeps the better of its first iterate and the nominal
    result = _plan(_config(tmp_path, optimizer__window_time_budget=1e-4))
    assert result.window_results
    for w in result.window_results:
        assert w.stop in ("time_budget", "kept_nominal")
        assert "time budget" in w.status
        assert len(w.iterations) <= 1
    _valid(result)


def test_an_ample_budget_changes_nothing(tmp_path):
    free = _plan(_config(tmp_path))
    budgeted = _plan(_config(tmp_path, optimizer__time_budget=3600.0))
    assert [w.stop for w in budgeted.window_results] == [w.stop for w in free.window_results]
    assert budgeted.plan_cost.squared == pytest.approx(free.plan_cost.squared, rel=1e-12)


@pytest.mark.parametrize("key", ["time_budget", "window_time_budget"])
@pytest.mark.parametrize("value", [0.0, -1.0, ".nan"])
def test_a_budget_must_be_positive(tmp_path, key, value):
    cfg = _config(tmp_path, **{f"optimizer__{key}": value})
    with pytest.raises(ConfigError, match=f"optimizer.{key}"):
        load_config(cfg)


def test_the_sqp_leaves_time_for_what_follows_it(tmp_path, monkeypatch):
    """A pass's SQP ends early enough to measure the pass and the window's exact peak after
    it: on the first pass, whose measuring has not been timed yet, its deadline lies twice
    the pass's start (a closure at the nodes, work of the same kind) before the window's."""
    import time

    from mjplan.optimize import window
    from mjplan.optimize.solver import solve
    from mjplan.planner import build, plan

    budget = 5.0
    starts: list[float] = []
    feasible_start = window._feasible_start

    def slow_start(*args, **kwargs):  # slowed, so that the reserve is far above the setup
        t = time.perf_counter()
        time.sleep(0.02)
        out = feasible_start(*args, **kwargs)
        starts.append(time.perf_counter() - t)
        return out

    first: dict[float, tuple[float, float, float]] = {}

    def recording(problem, z0, **kwargs):
        first.setdefault(problem.mesh[0].t0, (time.time(), kwargs["deadline"], starts[-1]))
        return solve(problem, z0, **kwargs)

    monkeypatch.setattr(window, "_feasible_start", slow_start)
    cfg = _config(tmp_path, optimizer__window_time_budget=budget, optimizer__workers=1)
    plan(build(load_config(cfg)), nlp=recording)
    assert first
    for now, deadline, start in first.values():
        # the window's own deadline is at most now + budget
        assert deadline <= now + budget - 2.0 * start


def test_no_pass_begins_once_the_time_is_up(tmp_path, monkeypatch):
    """Where a pass's closure fails between its nodes once the time is up, the window does
    not split the mesh and solve it again, nor try another start or chart: it keeps the
    nominal and says the budget ran out (a random RRRTT path took four times its budget
    so)."""
    from mjplan import planner
    from mjplan.optimize import window
    from mjplan.optimize.manifold import ClosureError
    from mjplan.planner import build, optimize_window, plan

    solve_once = window._solve_once
    calls: list[float] = []
    up = {"now": False}

    def failing(ctx, mesh, *args, **kwargs):
        calls.append(mesh[0].t0)
        p = solve_once(ctx, mesh, *args, **kwargs)
        up["now"] = True  # the time runs out during the pass, whose samples do not close
        mid = np.array([0.5 * (mesh[0].t0 + mesh[-1].t1)])
        raise window._GapError(ClosureError("between the nodes"), mid, p.problem, p.z)

    def fresh(*args, **kwargs):  # each window has its own time
        up["now"] = False
        return optimize_window(*args, **kwargs)

    monkeypatch.setattr(window, "_solve_once", failing)
    monkeypatch.setattr(window._Context, "out_of_time", lambda self: up["now"])
    monkeypatch.setattr(planner, "optimize_window", fresh)
    cfg = _config(tmp_path, optimizer__time_budget=60.0, optimizer__workers=1)
    result = plan(build(load_config(cfg)))
    assert result.window_results
    for w in result.window_results:
        assert calls.count(w.t0) == 1  # one pass, no split, start, short ends or chart
        assert w.stop == "time_budget" and "time budget" in w.status and w.samples is None
    _valid(result)
