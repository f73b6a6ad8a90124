"""Online planning, measured: each window's solve time against the time the robot takes to
traverse it, the latency until the first window is ready, and how well a time budget holds.

Run: .venv/bin/python bench/bench_online.py [--configs NAME ...] [--repeat K]
     [--budget-config NAME] [--budget-fraction 0.25]

For each config (default: every shipped one), planned K times with default settings:
the median over the runs of the slowest window's solve time over its traverse time
(tf - t0), of the median window's, of the latency from the start of ``plan()`` to the
first window being solved (what a controller could start executing once the nominal's
first samples are out), and of ``total_s``. Beside the first, the same ratio read the
other way round: each window's median over the runs, and the slowest of those. A run's
slowest window is a maximum, and on this shared machine one window in a run can take
twice its time (the same window, the same work, a second later: half); the median of
each window is its typical time, and its slowest the window that is slowest typically.

Then the time budget: the budget config is planned K times without a budget, and K times
with ``optimizer.time_budget`` set to ``budget-fraction`` of the unbudgeted runs' median
``windows_s``; printed are the median ``windows_s`` over the budget (the target is <= 1.1),
how many windows each budgeted run cut short, and its squared cost against the nominal's
and the unbudgeted plan's. Medians: the machine is shared and noisy.
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import time
from pathlib import Path

from mjplan.config import load_config
from mjplan.planner import PlanResult, Problem, build, plan

ROOT = Path(__file__).resolve().parents[1]


def timed_plan(problem: Problem) -> tuple[PlanResult, float | None]:
    """Plan; return the result and the seconds from the call to the first window solved."""
    start = time.perf_counter()
    first: list[float] = []

    def progress(done: int, total: int) -> None:
        if not first:
            first.append(time.perf_counter() - start)

    result = plan(problem, progress=progress)
    return result, (first[0] if first else None)


def _median(values: list[float]) -> float:
    return statistics.median(values) if values else float("nan")


def online(names: list[str], repeat: int) -> None:
    """Per config: window solve time over traverse time, first-window latency, total."""
    print("per config, medians over the runs [s or ratio]")
    print(
        f"{'config':22s} {'windows':>7s} {'slowest solve/traverse':>23s} "
        f"{'slowest window median':>22s} {'median solve/traverse':>22s} "
        f"{'first window ready':>19s} {'total_s':>8s}"
    )
    for name in names:
        problem = build(load_config(ROOT / "configs" / f"{name}.yaml"))
        slowest, typical, latency, total = [], [], [], []
        per_window: list[list[float]] = []
        count = 0
        for _ in range(repeat):
            result, first = timed_plan(problem)
            ratios = [w.solve_s / (w.tf - w.t0) for w in result.window_results]
            count = len(ratios)
            if ratios:
                slowest.append(max(ratios))
                typical.append(statistics.median(ratios))
                per_window.append(ratios)
            if first is not None:
                latency.append(first)
            total.append(result.timings["total_s"])
        # the plans' windows are the same in every run: each one's median over the runs
        window_medians = [statistics.median(r) for r in zip(*per_window, strict=True)]
        print(
            f"{name:22s} {count:7d} {_median(slowest):23.3f} "
            f"{max(window_medians, default=float('nan')):22.3f} {_median(typical):22.3f} "
            f"{_median(latency):19.3f} {_median(total):8.3f}"
        )


def budget(name: str, repeat: int, fraction: float) -> None:
    """Plan with and without a time budget of ``fraction`` of the unbudgeted windows' time."""
    problem = build(load_config(ROOT / "configs" / f"{name}.yaml"))
    free = [plan(problem) for _ in range(repeat)]
    free_s = _median([r.timings["windows_s"] for r in free])
    limit = fraction * free_s
    opt = dataclasses.replace(problem.optimizer, time_budget=limit)
    capped = [plan(dataclasses.replace(problem, optimizer=opt)) for _ in range(repeat)]
    used = [r.timings["windows_s"] / limit for r in capped]
    cut = [sum(w.stop == "time_budget" for w in r.window_results) for r in capped]
    nominal = free[0].nominal_cost.squared
    print()
    print(
        f"time budget on {name}: {fraction:g} of the unbudgeted windows_s "
        f"(median {free_s:.3f} s over {repeat} runs) = {limit:.3f} s"
    )
    print(
        f"  windows_s / budget       median {_median(used):.3f} "
        f"(min {min(used):.3f}, max {max(used):.3f}; target <= 1.1)"
    )
    print(f"  windows cut short        {cut} of {len(capped[0].window_results)} per run")
    print(
        f"  squared cost             nominal {nominal:.4g}, unbudgeted "
        f"{_median([r.plan_cost.squared for r in free]):.4g}, budgeted "
        f"{_median([r.plan_cost.squared for r in capped]):.4g}"
    )


def main() -> None:
    parser = argparse.ArgumentParser()
    shipped = sorted(p.stem for p in (ROOT / "configs").glob("*.yaml"))
    parser.add_argument("--configs", nargs="+", default=shipped)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--budget-config", default="rrrrr_constrained")
    parser.add_argument("--budget-fraction", type=float, default=0.25)
    args = parser.parse_args()
    online(args.configs, args.repeat)
    budget(args.budget_config, args.repeat, args.budget_fraction)


if __name__ == "__main__":
    main()
