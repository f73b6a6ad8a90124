"""What a fresh process pays before and after planning: imports, the URDF checks, the
compiled kernels' load, the output.

Run: .venv/bin/python bench/bench_startup.py [--config rrrrr_constrained] [--repeat 5]

Each measurement is a new Python process, as a user's command is; medians of ``--repeat``,
the cases alternating so that the machine's load falls on all alike:

* ``python -c pass`` (the interpreter alone) and ``import mjplan``;
* ``mjplan run CONFIG`` (default settings, the pool of workers): the process's wall time,
  the ``total_s`` its ``report.json`` records, and the phases inside one process (import of
  the CLI's modules, ``build``, the compiled kernels' load, the nominal, the windows,
  ``write_run``);
* the same run with an empty cache folder (``MJPLAN_CACHE_DIR``): the first run of a URDF,
  which imports yourdfpy to validate it.

mjplan's ``.pyc`` are brought up to date first (``compileall``), as a user's second run
finds them: with ``PYTHONDONTWRITEBYTECODE`` set, a module edited since its ``.pyc`` would
otherwise be compiled from source in every process.
"""

from __future__ import annotations

import argparse
import compileall
import importlib.util
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

PHASES = r"""
import json, sys, time
t0 = time.perf_counter()
from mjplan.config import load_config
from mjplan.io import write_run
from mjplan.planner import build, plan
t1 = time.perf_counter()
problem = build(load_config(sys.argv[1]))
t2 = time.perf_counter()
result = plan(problem)
t3 = time.perf_counter()
write_run(sys.argv[2], result, sys.argv[1])
t4 = time.perf_counter()
print(json.dumps({"imports": t1 - t0, "build": t2 - t1, "kernels": result.timings["kernels_s"],
                  "nominal": result.timings["nominal_s"],
                  "windows": result.timings["windows_s"], "plan": t3 - t2, "write_run": t4 - t3}))
"""


def _wall(cmd: list[str], env: dict[str, str] | None = None) -> tuple[float, str]:
    start = time.perf_counter()
    out = subprocess.run(cmd, env=env, cwd=ROOT, capture_output=True, text=True, check=True)
    return time.perf_counter() - start, out.stdout


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--config", default="rrrrr_constrained")
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    config = str(ROOT / "configs" / f"{args.config}.yaml")
    py = sys.executable
    samples: dict[str, list[float]] = {}

    def add(key: str, value: float) -> None:
        samples.setdefault(key, []).append(value)

    # a user's second run imports mjplan from its .pyc; with PYTHONDONTWRITEBYTECODE set
    # (as here, and on some CI machines) a module edited since its .pyc was written is
    # compiled from source in every process (imports 0.55 s against 0.37 s), so the .pyc
    # are brought up to date first (compileall writes them whatever the variable says)
    stale = [
        f.name
        for f in sorted((ROOT / "src" / "mjplan").rglob("*.py"))
        if not Path(importlib.util.cache_from_source(str(f))).exists()
        or Path(importlib.util.cache_from_source(str(f))).stat().st_mtime < f.stat().st_mtime
    ]
    compileall.compile_dir(ROOT / "src" / "mjplan", quiet=1)
    with tempfile.TemporaryDirectory() as tmp:
        warm_env = dict(os.environ, MJPLAN_CACHE_DIR=str(Path(tmp) / "cache"))
        # the kernels compiled and the URDF's verdict kept before anything is timed
        _wall([py, "-m", "mjplan.cli", "run", config, "--out", f"{tmp}/w", "--quiet"], warm_env)
        for i in range(args.repeat):
            add("python -c pass", _wall([py, "-c", "pass"])[0])
            add("import mjplan", _wall([py, "-c", "import mjplan"])[0])
            out = f"{tmp}/run{i}"
            wall, _ = _wall(
                [py, "-m", "mjplan.cli", "run", config, "--out", out, "--quiet"], warm_env
            )
            add("mjplan run: process wall", wall)
            add(
                "mjplan run: total_s",
                json.loads((Path(out) / "report.json").read_text())["timings"]["total_s"],
            )
            cold_env = dict(os.environ, MJPLAN_CACHE_DIR=str(Path(tmp) / f"cold{i}"))
            cold, _ = _wall(
                [py, "-m", "mjplan.cli", "run", config, "--out", f"{out}c", "--quiet"], cold_env
            )
            add("mjplan run, empty cache: process wall", cold)
            _, text = _wall([py, "-c", PHASES, config, f"{out}p"], warm_env)
            for key, value in json.loads(text).items():
                add(f"  phase: {key}", value)
    print(f"{args.config}, medians of {args.repeat} fresh processes [s]")
    print(
        f"bytecode: mjplan's .pyc brought up to date beforehand ({len(stale)} modules were "
        f"stale or absent), PYTHONDONTWRITEBYTECODE "
        f"{'set' if os.environ.get('PYTHONDONTWRITEBYTECODE') else 'unset'}"
    )
    for key, values in samples.items():
        print(f"{key:40s} {statistics.median(values):7.3f}   (min {min(values):.3f})")


if __name__ == "__main__":
    main()
