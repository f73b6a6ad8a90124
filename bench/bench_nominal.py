"""Time the nominal planner (Algorithm 4.1) on rrrrr_constrained.yaml.

Run: python bench/bench_nominal.py [--repeat N]
Prints the median wall time of plan_nominal over N runs, the time per sample, and the
ratio to the 1 s target (about 18 s of motion, about 19,700 samples at T = 1 ms).
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

from mjplan.config import load_config
from mjplan.nominal import plan_nominal
from mjplan.planner import build

ROOT = Path(__file__).resolve().parents[1]
TARGET_S = 1.0


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--repeat", type=int, default=7)
    parser.add_argument("--config", default=str(ROOT / "configs" / "rrrrr_constrained.yaml"))
    args = parser.parse_args()
    p = build(load_config(args.config))
    times = []
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        nom = plan_nominal(p.robot, p.task, p.trajectory, p.seed, p.settings)
        times.append(time.perf_counter() - t0)
    med = statistics.median(times)
    print(f"config        {Path(args.config).name}")
    print(f"samples       {nom.t.size} ({nom.t[-1]:.2f} s of motion)")
    spread = f"(min {min(times):.3f}, max {max(times):.3f})"
    print(f"median        {med:.3f} s over {args.repeat} runs {spread}")
    print(f"per sample    {med / nom.t.size * 1e6:.1f} us")
    print(f"target ratio  {med / TARGET_S:.2f} of the {TARGET_S:.0f} s target")


if __name__ == "__main__":
    main()
