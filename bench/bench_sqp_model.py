"""The SQP's two models side by side: Gauss-Newton alone and with the secant curvature.

Run: .venv/bin/python bench/bench_sqp_model.py [--configs NAME ...] [--repeat 3] [--tol A B]

For every window of each config (default: every shipped one), the window is optimized
``repeat`` times with ``optimizer.sqp_model: gauss_newton`` and as many with ``secant`` (the
default), alternating, in this process with BLAS on one thread (as ``plan()`` runs it).
Printed per window: the median solve time over the window's traverse time for each model,
the cost evaluations and Clarabel solves of each, and the secant's measured objective over
Gauss-Newton's. Then, over every window, the median of the paired time ratios
(secant / Gauss-Newton), the total evaluations (and how many of them with the gradient)
and QPs, and the worst objective ratio.
Medians: the machine is shared and noisy.

With ``--tol A B`` the two sides are ``optimizer.sqp_tol`` A and B (the default model),
the same columns: what a tighter SQP tolerance costs and what it buys.
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import time
from pathlib import Path
from typing import Any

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


def _variants(tols: list[float] | None) -> dict[str, dict[str, Any]]:
    """The two settings compared: the two models, or (``--tol``) two SQP tolerances."""
    if tols is None:
        return {m: {"sqp_model": m} for m in MODELS}
    return {f"tol {t:g}": {"sqp_tol": t} for t in tols}


def main() -> None:
    shipped = sorted(p.stem for p in (ROOT / "configs").glob("*.yaml"))
    ap = argparse.ArgumentParser()
    ap.add_argument("--configs", nargs="+", default=shipped)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument(
        "--tol",
        nargs=2,
        type=float,
        metavar=("A", "B"),
        help="compare optimizer.sqp_tol A against B (secant model) instead of the models",
    )
    args = ap.parse_args()
    variants = _variants(args.tol)
    first, second = variants
    print(
        f"{'config':20s} {'window [s]':>13s} {first + ' solve/trav':>17s} {second:>10s} "
        f"{first + ' evals/QPs':>16s} {second:>10s} {'objective ' + second + '/' + first:>24s}"
    )
    ratios: list[float] = []
    objectives: list[float] = []
    totals = {m: [0, 0, 0] for m in variants}
    worst = {m: 0.0 for m in variants}
    for name in args.configs:
        problem = build(load_config(ROOT / "configs" / f"{name}.yaml"))
        base = plan(problem, optimize=False)
        Q = np.array(problem.settings.Q)
        ref = (base.nominal.t, base.nominal.q)
        for w in base.windows:
            times: dict[str, list[float]] = {m: [] for m in variants}
            last: dict[str, WindowResult] = {}
            for r in range(args.repeat):
                for m in list(variants) if r % 2 == 0 else list(variants)[::-1]:
                    settings = dataclasses.replace(problem.optimizer, **variants[m])
                    t = time.perf_counter()
                    with one_blas_thread():
                        last[m] = optimize_window(
                            problem.robot, problem.task, problem.trajectory, w, ref, Q, settings
                        )
                    times[m].append(time.perf_counter() - t)
            traverse = w.tf - w.t0
            med = {m: statistics.median(times[m]) for m in variants}
            ratios.append(med[second] / med[first])
            objectives.append(_objective(last[second]) / _objective(last[first]))
            for m in variants:
                totals[m][0] += last[m].evaluations
                totals[m][1] += last[m].qp_solves
                totals[m][2] += last[m].gradients
                worst[m] = max(worst[m], med[m] / traverse)
            a, b = last[first], last[second]
            print(
                f"{name:20s} {w.t0:6.2f}..{w.tf:5.2f} {med[first] / traverse:17.3f} "
                f"{med[second] / traverse:10.3f} {a.evaluations:10d}/{a.qp_solves:<5d} "
                f"{b.evaluations:4d}/{b.qp_solves:<5d} {objectives[-1]:24.6f}"
            )
    print()
    print(f"windows: {len(ratios)}")
    med_ratio = statistics.median(ratios)
    print(f"solve time {second} / {first}, median of the paired ratios: {med_ratio:.3f}")
    print(f"  (min {min(ratios):.3f}, max {max(ratios):.3f})")
    for m in variants:
        print(
            f"{m:12s}: {totals[m][0]} cost evaluations ({totals[m][2]} with the gradient), "
            f"{totals[m][1]} Clarabel solves, slowest window {worst[m]:.3f} of its traverse"
        )
    print(
        f"objective {second} / {first}: median {statistics.median(objectives):.6f}, "
        f"min {min(objectives):.6f}, max {max(objectives):.6f}"
    )


if __name__ == "__main__":
    main()
