"""Why plan() runs BLAS on one thread: the same plan with one BLAS thread and with two.

Run: .venv/bin/python bench/bench_blas_threads.py [--config rrrrr_constrained] [--repeat 5]

Plans the config ``--repeat`` times with each thread count, alternating, through the
planner's body without its one-thread limit (``mjplan.planner._plan``), and prints the
median ``total_s`` and ``windows_s`` of each and their ratio, and whether the two plans
agree to the bit (with the default pool of workers, two BLAS threads per worker
oversubscribe the cores; the threaded products also round differently).
"""

from __future__ import annotations

import argparse
import statistics
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

from mjplan.config import load_config
from mjplan.planner import build, plan

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--config", default="rrrrr_constrained")
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    problem = build(load_config(ROOT / "configs" / f"{args.config}.yaml"))
    unlimited = plan.__wrapped__  # type: ignore[attr-defined]
    unlimited(problem, optimize=False)  # the compiled kernels loaded once, outside the timing
    times: dict[int, list[tuple[float, float]]] = {1: [], 2: []}
    plans: dict[int, np.ndarray] = {}
    for _ in range(args.repeat):
        for n in (1, 2):
            with threadpool_limits(limits=n, user_api="blas"):
                r = unlimited(problem)
            times[n].append((r.timings["total_s"], r.timings["windows_s"]))
            plans[n] = r.q
    med = {n: [statistics.median(x) for x in zip(*times[n], strict=True)] for n in times}
    print(f"config {args.config}, medians of {args.repeat} runs each")
    for n in (1, 2):
        print(f"  {n} BLAS thread(s): total_s {med[n][0]:.3f}, windows_s {med[n][1]:.3f}")
    print(f"  two threads / one thread: total_s {med[2][0] / med[1][0]:.2f}")
    print(f"  largest difference between the plans: {np.abs(plans[1] - plans[2]).max():.1e}")


if __name__ == "__main__":
    main()
