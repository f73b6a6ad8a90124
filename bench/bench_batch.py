"""Plan a batch of random paths serially and on a Dask LocalCluster; print the speed-up.

Run: .venv/bin/python bench/bench_batch.py [--paths 100] [--robots rrrtt planar6 ...]

The paths are drawn as bench/bench_random.py draws them (mjplan.random_paths on the
robots' template configs) and written as configs into a temporary folder; the same batch
is then planned by ``mjplan.batch.run_batch`` one job after another in this process, and
on a LocalCluster with one single-threaded worker process per core. Printed: jobs
planned, wall time, throughput and the speed-up against the cores the machine gave
(``os.sched_getaffinity``), and whether the run files of both are the same byte for byte.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(ROOT / "bench"))

from bench_random import ROBOTS  # noqa: E402

from mjplan.batch import run_batch  # noqa: E402
from mjplan.config import from_dict  # noqa: E402
from mjplan.planner import build  # noqa: E402
from mjplan.random_paths import path_config, random_path  # noqa: E402


def write_configs(folder: Path, robots: list[str], paths: int, seed: int) -> list[Path]:
    out = []
    for k in range(paths):
        name = robots[k % len(robots)]
        spec = ROBOTS[name]
        tpath = ROOT / "configs" / f"{spec['template']}.yaml"
        data = yaml.safe_load(tpath.read_text())
        if "urdf" in data["robot"]:
            data["robot"]["urdf"] = str((tpath.parent / data["robot"]["urdf"]).resolve())
        base = build(from_dict(data, str(tpath)))
        rng = np.random.default_rng([seed, k])
        path = random_path(
            base.robot, base.task, rng, corners=(3, 5), length=spec["length"],
            speed=spec["speed"], blend=spec["blend"], turn=spec["turn"],
        )  # fmt: skip
        p = folder / f"{name}_{k:03d}.yaml"
        p.write_text(yaml.safe_dump(path_config(data, path, f"{name}_{k:03d}")))
        out.append(p)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--paths", type=int, default=100)
    ap.add_argument("--robots", nargs="*", default=["rrrtt", "rrrrr", "planar6"])
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    from distributed import Client, LocalCluster

    cores = len(os.sched_getaffinity(0))
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        configs = write_configs(folder, args.robots, args.paths, args.seed)
        t0 = time.perf_counter()
        serial = run_batch(configs, folder / "serial")
        t_serial = time.perf_counter() - t0
        with (
            LocalCluster(
                n_workers=cores, threads_per_worker=1, dashboard_address=None,
                silence_logs=logging.ERROR,
            ) as cluster,
            Client(cluster) as client,
        ):  # fmt: skip
            client.wait_for_workers(cores)
            t0 = time.perf_counter()
            dist = run_batch(configs, folder / "dist", executor=client.get_executor())
            t_dist = time.perf_counter() - t0
        planned = [j.name for j in serial.jobs if j.status == "planned"]
        same = all(
            (folder / "serial" / n / f).read_bytes() == (folder / "dist" / n / f).read_bytes()
            for n in planned
            for f in ("task.csv", "nominal.csv", "plan.csv", "report.json")
        )
        failed = sum(j.status == "failed" for j in serial.jobs)
        print(f"jobs          {len(configs)} ({len(planned)} planned, {failed} refused)")
        print(f"cores         {cores} (os.sched_getaffinity)")
        print(f"serial        {t_serial:.1f} s, {len(configs) / t_serial:.2f} jobs/s")
        print(f"LocalCluster  {t_dist:.1f} s, {len(configs) / t_dist:.2f} jobs/s ({cores} workers)")
        print(f"speed-up      {t_serial / t_dist:.2f}x on {cores} cores "
              f"({100 * t_serial / t_dist / cores:.0f}% of ideal)")  # fmt: skip
        print(f"byte-identical run files: {same}")
        print(f"dist failures {sum(j.status == 'failed' for j in dist.jobs)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
