"""mjplan's optimizer against the thesis's way of solving the same transcription.

Run: python bench/bench_optimizer.py [--config configs/rrrrr_constrained.yaml] [--repeat 3]
     [--skip-slsqp] [--slsqp-uncapped]

Side by side in one run, on the same windows, meshes and settings:
  * mjplan: exact gradients, Gauss-Newton QP steps on Clarabel (objective `squared`), and
    the prox-linear SOCP for `norm`;
  * the thesis's way: a general SQP (scipy's SLSQP) with finite-difference gradients on the
    same transcribed cost and the same linear constraints (SNOPT in the thesis).
Prints medians of wall time (whole plan, nominal included), cost + gradient evaluations,
final costs, and the ratios. The thesis reports 405 s / 1.1e6 evaluations to convergence and
44 s / 3.1e5 capped at 4 mesh iterations for rrrrr_constrained.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import statistics
import time
from pathlib import Path

import numpy as np
from scipy.optimize import minimize

from mjplan.config import load_config
from mjplan.optimize.manifold import ClosureError
from mjplan.optimize.problem import WindowProblem
from mjplan.optimize.solver import SolveResult, solve
from mjplan.planner import build, plan

ROOT = Path(__file__).resolve().parents[1]


def slsqp(problem: WindowProblem, z0: np.ndarray, *, tol: float, max_iter: int) -> SolveResult:
    """The thesis's way: SQP with finite-difference gradients (SLSQP for SNOPT)."""
    start = time.perf_counter()
    A = problem.A.toarray()
    big = 1e3 * problem.cost(z0)

    def cost(z: np.ndarray) -> float:
        try:
            return problem.cost(z)
        except ClosureError:  # a trial step left the manifold chart: reject it by value
            return big

    res = minimize(
        cost,
        z0,
        method="SLSQP",
        constraints=[{"type": "eq", "fun": lambda z: A @ z - problem.F, "jac": lambda z: A}],
        options={"maxiter": 200, "ftol": 1e-10},
    )
    return SolveResult(
        z=res.x,
        cost=float(res.fun),
        status="converged" if res.success else f"slsqp: {res.message}",
        iterations=int(res.nit),
        qp_solves=int(res.nit),
        time_s=time.perf_counter() - start,
    )


def run(problem, cap, objective, nlp=solve, workers=1):
    opt = dataclasses.replace(problem.optimizer, max_mesh_iterations=cap, objective=objective)
    p = dataclasses.replace(problem, optimizer=opt, workers=workers)
    t0 = time.perf_counter()
    result = plan(p, nlp=nlp)
    return time.perf_counter() - t0, result


def _spin(n: int = 3_000_000) -> float:
    t = time.perf_counter()
    x = 0
    for i in range(n):
        x += i
    return time.perf_counter() - t


def cores_available() -> float:
    """How many cores' worth of CPU this shared machine gives right now (1 .. cores)."""
    from concurrent.futures import ProcessPoolExecutor

    cores = os.cpu_count() or 1
    one = min(_spin() for _ in range(3))
    with ProcessPoolExecutor(cores) as pool:
        start = time.perf_counter()
        list(pool.map(_spin, [3_000_000] * cores))
        many = time.perf_counter() - start
    return cores * one / many


def evaluations(result) -> int:
    return sum(r.evaluations + r.gradients for r in result.window_results)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--config", default=str(ROOT / "configs" / "rrrrr_constrained.yaml"))
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--objective", default="squared", choices=["squared", "norm"])
    ap.add_argument("--skip-slsqp", action="store_true")
    ap.add_argument("--slsqp-uncapped", action="store_true")
    args = ap.parse_args()
    problem = build(load_config(args.config))
    print(f"config {Path(args.config).name}, objective {args.objective}, serial (workers = 1)")
    print(f"cores available now: {cores_available():.2f} of {os.cpu_count()} (shared machine)")
    print(f"{'solver':28s} {'cap':>5s} {'time [s]':>9s} {'evals':>8s} {'cost':>9s} {'peak':>9s}")
    rows = {}
    for cap in (None, 4):
        times, res = [], None
        for _ in range(args.repeat):
            dt, res = run(problem, cap, args.objective)
            times.append(dt)
        med = statistics.median(times)
        rows["mjplan", cap] = (med, evaluations(res), res)
        print(
            f"{'mjplan (exact grad, Clarabel)':28s} {cap or '-':>5} {med:9.2f} "
            f"{evaluations(res):8d} {res.plan_cost.cost:9.1f} {res.plan_cost.peak:9.1f}"
        )
        slowest = max(res.window_results, key=lambda r: r.solve_s / (r.tf - r.t0))
        print(
            f"{'':28s} slowest window solves in {slowest.solve_s / (slowest.tf - slowest.t0):.2f}"
            " x its traversal time"
        )
    cores = os.cpu_count() or 1
    for cap in (None, 4):
        times = [run(problem, cap, args.objective, workers=cores)[0] for _ in range(args.repeat)]
        print(
            f"{'mjplan, pool of ' + str(cores) + ' workers':28s} {cap or '-':>5} "
            f"{statistics.median(times):9.2f}   (whole plan, nominal included; median of "
            f"{args.repeat}: {', '.join(f'{t:.2f}' for t in sorted(times))})"
        )
    if not args.skip_slsqp:
        for cap in [None, 4] if args.slsqp_uncapped else [4]:
            dt, res = run(problem, cap, args.objective, nlp=slsqp)
            rows["slsqp", cap] = (dt, evaluations(res), res)
            print(
                f"{'SLSQP + finite differences':28s} {cap or '-':>5} {dt:9.2f} "
                f"{evaluations(res):8d} {res.plan_cost.cost:9.1f} {res.plan_cost.peak:9.1f}"
            )
        for cap in [None, 4] if args.slsqp_uncapped else [4]:
            a, b = rows["mjplan", cap], rows["slsqp", cap]
            print(
                f"ratio SLSQP / mjplan (cap {cap or '-'}): time {b[0] / a[0]:.1f}x, "
                f"evaluations {b[1] / max(a[1], 1):.1f}x"
            )
    for cap, thesis_evals in ((None, 1.1e6), (4, 3.1e5)):
        a = rows["mjplan", cap]
        print(f"thesis / mjplan evaluations (cap {cap or '-'}): {thesis_evals / max(a[1], 1):.0f}x")


if __name__ == "__main__":
    main()
