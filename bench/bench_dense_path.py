"""Plan a dense CAM-style path read from a CSV file (10,000 points by default) and say
where the time goes.

Run: .venv/bin/python bench/bench_dense_path.py [--points N] [--repeat K] [--workers W]
     [--profile TOP]

The path is a wavy arc for the RRRTT robot (planar task): radius 1.5 m with a 4 cm ripple,
sampled every ~0.2 mm like a spline a CAM tool exports, so no two rows are collinear and
every row is a corner whose blend is shrunk to fit between its neighbours. It is written as
``x,y,theta`` rows to a temporary folder with a config beside it (the constrained RRRTT
planner settings), then loaded and planned K times. Prints the median wall time of each
phase (loading and fitting the file, the reachability check, the nominal, the windows),
the counts that explain them, and with ``--profile`` the top entries of a cProfile of the
last run (workers = 1 then, so the profile sees the windows).
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

from mjplan.config import load_config
from mjplan.planner import build, plan

ROOT = Path(__file__).resolve().parents[1]


def write_path(folder: Path, points: int) -> Path:
    """Write the wavy arc and its config; return the config's path."""
    phi = np.linspace(0.0, 1.2, points)
    r = 1.5 + 0.04 * np.sin(9.0 * phi)
    rows = np.column_stack([r * np.cos(phi), r * np.sin(phi), np.zeros(points)])
    csv = folder / "dense.csv"
    csv.write_text("x,y,theta\n" + "\n".join(f"{x:.9f},{y:.9f},{t:.1f}" for x, y, t in rows))
    cfg = {
        "name": f"dense{points}",
        "robot": {"urdf": str(ROOT / "urdf" / "rrrtt.urdf"), "tool_frame": "tool"},
        "task_space": "planar",
        "trajectory": {
            "file": csv.name,
            "speeds": [0.5],
            "blend_radius": 0.01,
            "start_at_rest": True,
            "end_at_rest": True,
        },
        "planner": {
            "Q": [100.0, 100.0, 1.0, 1.0, 1.0],
            "gain": 0.25,
            "penalty": {"joint4": [-0.1, 0.1], "joint5": [-0.1, 0.1]},
        },
    }
    path = folder / "dense.yaml"
    path.write_text(yaml.safe_dump(cfg))
    return path


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--points", type=int, default=10_000)
    parser.add_argument("--repeat", type=int, default=1)
    parser.add_argument("--workers", type=int, default=None, help="window pool (default: cores)")
    parser.add_argument("--profile", type=int, default=0, metavar="TOP")
    args = parser.parse_args()
    phases: dict[str, list[float]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        cfg_path = write_path(Path(tmp), args.points)
        for k in range(args.repeat):
            profiler = cProfile.Profile() if args.profile and k == args.repeat - 1 else None
            if profiler:
                profiler.enable()
            t0 = time.perf_counter()
            problem = build(load_config(cfg_path))
            t_build = time.perf_counter() - t0
            if args.workers is not None or profiler:
                import dataclasses

                problem = dataclasses.replace(problem, workers=1 if profiler else args.workers)
            result = plan(problem)
            total = time.perf_counter() - t0
            if profiler:
                profiler.disable()
            for key, value in (
                ("load + fit the file (build)", t_build),
                ("start pose + reachability of every point", result.timings["start_s"]),
                ("compiled kernels (once per process)", result.timings["kernels_s"]),
                ("nominal", result.timings["nominal_s"]),
                ("windows", result.timings["optimize_s"]),
                ("total", total),
            ):
                phases.setdefault(key, []).append(value)
    tr = result.problem.trajectory
    fit = tr.fit
    wr = result.window_results
    iters = [it for w in wr for it in w.iterations]
    print(
        f"path          {args.points} rows -> {len(tr.breakpoints)} breakpoints, "
        f"{tr.duration:.2f} s of motion, {result.nominal.t.size} samples"
    )
    if fit is not None:
        print(
            f"fit           {len(fit.kept)} via points kept of {fit.points} rows, "
            f"{len(fit.reduced)} corners with a smaller blend (smallest radius "
            f"{float(np.min(fit.radii)) * 1e3:.3f} mm)"
        )
    print(
        f"windows       {len(wr)}, {sum(w.samples is not None for w in wr)} spliced; "
        f"{len(iters)} mesh iterations, largest mesh "
        f"{max((len(it.elements) for it in iters), default=0)} elements, "
        f"{sum(it.qp_solves for it in iters)} Clarabel solves"
    )
    for w in wr:
        print(f"  window {w.t0:6.3f} .. {w.tf:6.3f} s: {w.status}")
    print(f"tracking      {result.plan_tracking_error:.2e} [m or rad]")
    print(
        f"cost          nominal {result.nominal_cost.squared:.4g}, "
        f"plan {result.plan_cost.squared:.4g} (squared integral)"
    )
    print(
        f"phase times   median of {args.repeat} run(s) [s]"
        f"{'; workers = 1 in the profiled run' if args.profile else ''}"
    )
    for key, values in phases.items():
        print(f"  {key:42s} {statistics.median(values):8.2f}   (min {min(values):.2f})")
    print(
        f"motion / plan {tr.duration / statistics.median(phases['total']):.3f} "
        "(seconds of motion planned per second)"
    )
    if profiler is not None:
        out = io.StringIO()
        pstats.Stats(profiler, stream=out).sort_stats("tottime").print_stats(args.profile)
        print(out.getvalue())


if __name__ == "__main__":
    main()
