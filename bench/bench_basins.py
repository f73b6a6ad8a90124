"""Does a window end in the lowest basin near it? Soft-mode hops from the first mesh.

Run: python bench/bench_basins.py [--configs NAME ...] [--random 10] [--seeds 1 2]
     [--robots rrrrr rrrtt planar6 gantry_arm] [--modes 2] [--rise 0.05] [--radius F]

The SQP is local: it ends in the minimum of the basin it starts in, and two windows of
the same config can have minima a few per cent apart (bench_peer.py's restart from the
peer's motion tells them apart). This measures what a simple globalization would buy and
cost, so the choice can be made on numbers. Every window is solved twice in one run, one
after the other: with the default settings, and with the same settings and an NLP solver
(``optimize_window``'s ``nlp``) that, on the window's first mesh, also solves from hops.
A hop starts from the first mesh's solution moved along one of its ``--modes`` softest
directions (the eigenvectors of the cost's Hessian on ``A z = F``, by central differences
of the exact gradient, in z's own units [rad or m]), either way, as far as that Hessian
predicts a rise of ``--rise`` times the cost; the solve that ends lowest continues
(refinement, splice, limits as always). A hop whose start does not close is skipped.

Printed per window where the two differ by more than 0.1 %: both windows' objectives
(the kept iteration's measure of the spliced samples) and their ratio, and both times.
The summary counts the windows the hops end more than 1 % lower and more than 1 %
higher (a different path through the refinements can also end higher), the median time
ratio, and the Hessian's share (what a production version would take from the model's
diagonalization instead). Shipped configs (default: all) and bench_random's paths
(``--random`` per robot and seed, the paths of ``bench/bench_random.py``).

``--radius F`` compares, in place of the hops, the SQP with a first trust region of F
times ``1 + max |z0|`` (``solve``'s ``initial_radius``; the default is 0.1): larger first
steps are the other simple way out of a basin.
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from scipy.linalg import null_space

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from conftest import bench_random_problem  # noqa: E402

from mjplan._threads import one_blas_thread  # noqa: E402
from mjplan.config import load_config  # noqa: E402
from mjplan.exceptions import MjplanError  # noqa: E402
from mjplan.optimize.problem import WindowProblem  # noqa: E402
from mjplan.optimize.solver import SolveResult, solve  # noqa: E402
from mjplan.optimize.window import WindowResult, optimize_window  # noqa: E402
from mjplan.planner import Problem, build, plan  # noqa: E402


def soft_modes(
    problem: WindowProblem, z: np.ndarray, count: int, h: float = 1e-5
) -> tuple[np.ndarray, np.ndarray]:
    """The ``count`` smallest eigenpairs of the cost's Hessian on ``A z = F`` at z.

    Returns eigenvalues (count,) and directions (nz, count), each of unit length in z.
    """
    N = null_space(problem.A_dense)

    def gradient(x: np.ndarray) -> np.ndarray:
        g = problem.evaluate(x).gradient
        assert g is not None
        return g

    H = np.column_stack([(gradient(z + h * n) - gradient(z - h * n)) / (2.0 * h) for n in N.T])
    Hn = N.T @ H
    lam, V = np.linalg.eigh(0.5 * (Hn + Hn.T))
    return lam[:count], N @ V[:, :count]


@dataclasses.dataclass
class Hopping:
    """An ``nlp`` for ``optimize_window``: mjplan's SQP, with hops on the first mesh."""

    modes: int
    rise: float
    first: bool = True
    hessian_s: float = 0.0
    won: int = 0

    def __call__(self, problem: WindowProblem, z0: np.ndarray, **kw: Any) -> SolveResult:
        best = solve(problem, z0, **kw)
        if not self.first or problem.objective != "squared":
            return best
        self.first = False
        t = time.perf_counter()
        lam, U = soft_modes(problem, best.z, self.modes)
        self.hessian_s += time.perf_counter() - t
        start = best
        for k in range(lam.size):
            if not lam[k] > 0.0:
                continue
            amplitude = np.sqrt(2.0 * self.rise * start.cost / lam[k])
            for sign in (1.0, -1.0):
                try:
                    r = solve(problem, start.z + sign * amplitude * U[:, k], **kw)
                except MjplanError:  # the hop's start does not close
                    continue
                if r.cost < best.cost:
                    best = r
        self.won += best is not start
        return best


@dataclasses.dataclass
class Radius:
    """An ``nlp`` for ``optimize_window``: mjplan's SQP with another first trust region."""

    initial_radius: float
    hessian_s: float = 0.0
    won: int = 0

    def __call__(self, problem: WindowProblem, z0: np.ndarray, **kw: Any) -> SolveResult:
        return solve(problem, z0, initial_radius=self.initial_radius, **kw)


def _objective(r: WindowResult) -> float:
    return r.iterations[r.kept].measured_objective if r.kept is not None else float("nan")


def compare(
    label: str, problem: Problem, variant: Callable[[], Hopping | Radius]
) -> list[dict[str, Any]]:
    """Every window of ``problem`` solved by default and by ``variant()``, side by side."""
    base = plan(dataclasses.replace(problem, workers=1))
    reference = (base.nominal.t, base.nominal.q)
    Q = np.array(problem.settings.Q)
    args = (problem.robot, problem.task, problem.trajectory)
    rows = []
    for w in base.windows:
        default = optimize_window(*args, w, reference, Q, problem.optimizer)
        hopping = variant()
        hopped = optimize_window(*args, w, reference, Q, problem.optimizer, nlp=hopping)
        rows.append(
            {
                "label": label,
                "window": (w.t0, w.tf),
                "default": _objective(default),
                "other": _objective(hopped),
                "default_s": default.solve_s,
                "other_s": hopped.solve_s,
                "hessian_s": hopping.hessian_s,
                "won": hopping.won,
                "stops": (default.stop, hopped.stop),
            }
        )
    return rows


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--configs", nargs="*", default=None, help="default: every shipped config")
    ap.add_argument("--random", type=int, default=10, help="bench_random paths per robot and seed")
    ap.add_argument("--seeds", type=int, nargs="*", default=[1, 2])
    ap.add_argument("--robots", nargs="*", default=["rrrrr", "rrrtt", "planar6", "gantry_arm"])
    ap.add_argument("--modes", type=int, default=2, help="softest directions hopped along")
    ap.add_argument("--rise", type=float, default=0.05, help="predicted rise at a hop's start")
    ap.add_argument(
        "--radius", type=float, default=None, help="compare a first trust region, not hops"
    )
    args = ap.parse_args()
    variant: Callable[[], Hopping | Radius]
    if args.radius is not None:
        radius = args.radius
        variant = lambda: Radius(radius)  # noqa: E731
        what = f"first trust region {radius:g} (1 + max |z0|), not 0.1"
    else:
        modes, rise = args.modes, args.rise
        variant = lambda: Hopping(modes, rise)  # noqa: E731
        what = (
            f"hops: the {modes} softest directions, both ways, to a predicted rise of "
            f"{rise:g} of the cost, from the first mesh's solution"
        )
    names = args.configs
    if names is None:
        names = sorted(p.stem for p in (ROOT / "configs").glob("*.yaml"))
    jobs: list[tuple[str, Any]] = [(n, None) for n in names]
    jobs += [
        (f"{robot} seed {seed} path {i}", (robot, seed, i))
        for seed in args.seeds
        for robot in args.robots
        for i in range(args.random)
    ]
    print(f"default settings against {what}")
    rows: list[dict[str, Any]] = []
    refused = 0
    with one_blas_thread():
        for label, spec in jobs:
            try:
                if spec is None:
                    problem = build(load_config(ROOT / "configs" / f"{label}.yaml"))
                else:
                    problem = bench_random_problem(*spec)
                new = compare(label, problem, variant)
            except MjplanError as e:  # a random path the robot cannot follow
                refused += 1
                print(f"{label}: refused ({type(e).__name__})")
                continue
            rows += new
            for r in new:
                ratio = r["other"] / r["default"]
                if abs(ratio - 1.0) > 1e-3:
                    t0, tf = r["window"]
                    print(
                        f"{r['label']:28s} {t0:7.3f} .. {tf:7.3f} s  default {r['default']:.6g}"
                        f"  other {r['other']:.6g}  ratio {ratio:.4f}  time {r['default_s']:.3f}"
                        f" -> {r['other_s']:.3f} s  stops {r['stops'][0]} -> {r['stops'][1]}"
                    )
    ratios = np.array([r["other"] / r["default"] for r in rows])
    times = [r["other_s"] / r["default_s"] for r in rows]
    without = [(r["other_s"] - r["hessian_s"]) / r["default_s"] for r in rows]
    print(f"\nwindows {len(rows)} ({refused} plans refused)")
    print(
        f"the other ends more than 1 % lower on {int(np.sum(ratios < 0.99))}, more than 1 % higher "
        f"on {int(np.sum(ratios > 1.01))}; a hop won on the first mesh on "
        f"{sum(r['won'] for r in rows)}"
    )
    print(
        f"window time, other / default: median {statistics.median(times):.2f} "
        f"(without the difference Hessian: {statistics.median(without):.2f})"
    )


if __name__ == "__main__":
    main()
