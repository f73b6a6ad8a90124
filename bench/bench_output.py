"""Run CSVs: mjplan's writer (orjson, repr's text) beside Python's repr and a binary write.

Run: .venv/bin/python bench/bench_output.py [--config rrrrr_constrained] [--repeat 9]

Plans the config's nominal (the optimizer skipped: only the arrays' size matters), then
formats ``plan.csv``'s rows each way, alternating, and prints the medians and the ratios:

* ``csv_rows``: what ``mjplan run`` writes (:func:`mjplan.io.csv_rows`);
* ``repr``: ``",".join(map(repr, row))`` per row, the text csv_rows reproduces (checked
  byte for byte here);
* ``np.save``: the same array as a binary ``.npy``, the speed the issue asks to approach.
"""

from __future__ import annotations

import argparse
import io
import statistics
import time
from pathlib import Path

import numpy as np

from mjplan.config import load_config
from mjplan.io import csv_rows
from mjplan.planner import build, plan

ROOT = Path(__file__).resolve().parents[1]


def _repr_rows(a: np.ndarray) -> bytes:
    return "".join(",".join(map(repr, row)) + "\n" for row in a.tolist()).encode()


def _npy(a: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.save(buf, a)
    return buf.getvalue()


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--config", default="rrrrr_constrained")
    parser.add_argument("--repeat", type=int, default=9)
    args = parser.parse_args()
    result = plan(build(load_config(ROOT / "configs" / f"{args.config}.yaml")), optimize=False)
    a = np.hstack([result.nominal.t[:, None], result.q])
    if csv_rows(a) != _repr_rows(a):
        raise SystemExit("csv_rows differs from repr's text")
    ways = {"csv_rows": csv_rows, "repr": _repr_rows, "np.save": _npy}
    times: dict[str, list[float]] = {k: [] for k in ways}
    for _ in range(args.repeat):
        for name, f in ways.items():
            start = time.perf_counter()
            f(a)
            times[name].append(time.perf_counter() - start)
    med = {k: statistics.median(v) for k, v in times.items()}
    print(f"{args.config}: plan.csv rows {a.shape[0]} x {a.shape[1]}, medians of {args.repeat}")
    for name, t in med.items():
        print(f"  {name:9s} {1e3 * t:8.2f} ms")
    print(
        f"  repr / csv_rows {med['repr'] / med['csv_rows']:.1f}x, "
        f"csv_rows / np.save {med['csv_rows'] / med['np.save']:.1f}x"
    )


if __name__ == "__main__":
    main()
