"""The SQP's two models side by side: Gauss-Newton alone and with the secant curvature.

Run: .venv/bin/python bench/bench_sqp_model.py [--configs NAME ...] [--repeat 3]

For every window of each config (default: every shipped one), the window is optimized
``repeat`` times with ``optimizer.sqp_model: gauss_newton`` and as many with ``secant`` (the
default), alternating, in this process with BLAS on one thread (as ``plan()`` runs it).
Printed per window: the median solve time over the window's traverse time for each model,
the cost evaluations and Clarabel solves of each, and the secant's measured objective over
Gauss-Newton's. Then, over every window, the median of the paired time ratios
(secant / Gauss-Newton), the total evaluations and QPs, and the worst objective ratio.
Medians: the machine is shared and noisy.
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import time
from pathlib import Path

import numpy as np

from mjplan._threads import one_blas_thread
from mjplan.config import load_config
from mjplan.optimize.window import WindowResult, optimize_window
from mjplan.planner import build, plan

ROOT = Path(__file__).resolve().parents[1]
MODELS = ("gauss_newton", "secant")


def _objective(result: WindowResult) -> float:
    kept = result.kept
    return result.iterations[kept].measured_objective if kept is not None else float("nan")


def main() -> None:
    shipped = sorted(p.stem for p in (ROOT / "configs").glob("*.yaml"))
    ap = argparse.ArgumentParser()
    ap.add_argument("--configs", nargs="+", default=shipped)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    print(
        f"{'config':20s} {'window [s]':>13s} {'GN solve/trav':>13s} {'secant':>7s} "
        f"{'GN evals/QPs':>12s} {'secant':>9s} {'objective secant/GN':>20s}"
    )
    ratios: list[float] = []
    objectives: list[float] = []
    totals = {m: [0, 0] for m in MODELS}
    worst = {m: 0.0 for m in MODELS}
    for name in args.configs:
        problem = build(load_config(ROOT / "configs" / f"{name}.yaml"))
        base = plan(problem, optimize=False)
        Q = np.array(problem.settings.Q)
        ref = (base.nominal.t, base.nominal.q)
        for w in base.windows:
            times: dict[str, list[float]] = {m: [] for m in MODELS}
            last: dict[str, WindowResult] = {}
            for r in range(args.repeat):
                for model in MODELS if r % 2 == 0 else MODELS[::-1]:
                    settings = dataclasses.replace(problem.optimizer, sqp_model=model)
                    t = time.perf_counter()
                    with one_blas_thread():
                        last[model] = optimize_window(
                            problem.robot, problem.task, problem.trajectory, w, ref, Q, settings
                        )
                    times[model].append(time.perf_counter() - t)
            traverse = w.tf - w.t0
            med = {m: statistics.median(times[m]) for m in MODELS}
            ratios.append(med["secant"] / med["gauss_newton"])
            objectives.append(_objective(last["secant"]) / _objective(last["gauss_newton"]))
            for m in MODELS:
                totals[m][0] += last[m].evaluations
                totals[m][1] += last[m].qp_solves
                worst[m] = max(worst[m], med[m] / traverse)
            gn, sc = last["gauss_newton"], last["secant"]
            print(
                f"{name:20s} {w.t0:6.2f}..{w.tf:5.2f} {med['gauss_newton'] / traverse:13.3f} "
                f"{med['secant'] / traverse:7.3f} {gn.evaluations:6d}/{gn.qp_solves:<5d} "
                f"{sc.evaluations:4d}/{sc.qp_solves:<4d} {objectives[-1]:20.6f}"
            )
    print()
    print(f"windows: {len(ratios)}")
    med = statistics.median(ratios)
    print(f"solve time secant / Gauss-Newton, median of the paired ratios: {med:.3f}")
    print(f"  (min {min(ratios):.3f}, max {max(ratios):.3f})")
    for m in MODELS:
        print(
            f"{m:12s}: {totals[m][0]} cost evaluations, {totals[m][1]} Clarabel solves, "
            f"slowest window {worst[m]:.3f} of its traverse"
        )
    print(
        f"objective secant / Gauss-Newton: median {statistics.median(objectives):.6f}, "
        f"min {min(objectives):.6f}, max {max(objectives):.6f}"
    )


if __name__ == "__main__":
    main()
