"""Run outputs: CSV samples and a JSON report, written atomically.

Every file of a run is written into a temporary folder beside the output folder, which
is renamed into place when all files are complete, so a run's folder is either whole or
absent (an existing folder is replaced only after the new one is complete).
See the README's "Outputs" section for the format.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mjplan.planner import PlanResult

FORMAT_VERSION = 1


def _write_csv(path: Path, header: list[str], columns: NDArray[np.float64]) -> None:
    np.savetxt(
        path, columns, delimiter=",", header=",".join(header), comments="", fmt="%.17g"
    )  # round-trips float64 exactly


def report_dict(result: PlanResult, config_path: str | None) -> dict[str, Any]:
    """Return the JSON report of a run as plain data."""
    p = result.problem
    return {
        "format_version": FORMAT_VERSION,
        "config": config_path,
        "robot": p.robot.name,
        "joints": p.robot.joint_names,
        "tool_frame": p.robot.tool_frame,
        "task_space": p.task.name,
        "T": p.settings.period,
        "Q": list(p.settings.Q),
        "samples": int(result.nominal.t.size),
        "duration": float(result.nominal.t[-1]),
        "nominal": {
            "cost": result.nominal_cost.cost,
            "peak": result.nominal_cost.peak,
            "tracking_error": result.nominal.tracking_error,
        },
        "optimized": {"cost": result.plan_cost.cost, "peak": result.plan_cost.peak},
        "objective": p.optimizer.objective,
        "windows": [_window_dict(result, i) for i in range(len(result.windows))],
        "timings": dict(result.timings),
    }


def _window_dict(result: PlanResult, i: int) -> dict[str, Any]:
    w = result.windows[i]
    out: dict[str, Any] = {
        "t0": w.t0,
        "tf": w.tf,
        "nominal_cost": w.nominal.cost,
        "nominal_peak": w.nominal.peak,
    }
    if i < len(result.window_results):
        res = result.window_results[i]
        before, after = result.window_costs[i]
        out.update(
            {
                "z_joints": res.z_joints,
                "status": res.status,
                "spliced": res.samples is not None,
                "mesh_iterations": len(res.iterations),
                "elements": res.elements,
                "free_variables": res.free_variables,
                "cost_evaluations": res.evaluations,
                "gradient_evaluations": res.gradients,
                "qp_solves": res.qp_solves,
                "iterations": [
                    {
                        "elements": len(it.elements),
                        "orders": [e[2] for e in it.elements],
                        "free_variables": it.free_variables,
                        "estimated_cost": it.estimated_cost,
                        "checked_cost": it.checked_cost,
                        "actual_cost": it.actual_cost,
                        "converged_elements": it.converged_elements,
                    }
                    for it in res.iterations
                ],
                "measured": {
                    "nominal_cost": before.cost,
                    "optimized_cost": after.cost,
                    "nominal_peak": before.peak,
                    "optimized_peak": after.peak,
                    "optimized_exact_peak": res.exact_peak,
                },
                "solve_s": res.solve_s,
            }
        )
    return out


def write_run(out_dir: str | Path, result: PlanResult, config_path: str | None = None) -> Path:
    """Write ``task.csv``, ``nominal.csv``, ``plan.csv`` and ``report.json`` atomically.

    Returns:
        The output folder.
    """
    out = Path(out_dir).resolve()
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    try:
        nom = result.nominal
        t = nom.t[:, None]
        task_names = list(result.problem.task.value_names)
        _write_csv(tmp / "task.csv", ["t", *task_names], np.hstack([t, nom.x]))
        joints = ["t", *result.problem.robot.joint_names]
        _write_csv(tmp / "nominal.csv", joints, np.hstack([t, nom.q]))
        _write_csv(tmp / "plan.csv", joints, np.hstack([t, result.q]))
        report = report_dict(result, config_path)
        (tmp / "report.json").write_text(json.dumps(report, indent=2) + "\n")
        _replace_dir(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out


def _replace_dir(new: Path, target: Path) -> None:
    """Move ``new`` to ``target``, replacing an existing folder only once ``new`` is whole."""
    if target.exists():
        trash = Path(tempfile.mkdtemp(prefix=f".{target.name}.old.", dir=target.parent))
        os.replace(target, trash / "old")
        os.replace(new, target)
        shutil.rmtree(trash, ignore_errors=True)
    else:
        os.replace(new, target)


def read_csv(path: str | Path) -> tuple[list[str], NDArray[np.float64]]:
    """Read one of mjplan's CSV files: its header and its rows."""
    with open(path) as f:
        header = f.readline().strip().split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return header, data
