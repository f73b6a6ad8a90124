"""Run outputs: CSV samples and a JSON report, written atomically.

Every file of a run is written into a temporary folder beside the output folder, which
is renamed into place when all files are complete, so a run's folder is either whole or
absent (an existing folder is replaced only after the new one is complete).
See the README's "Outputs" section for the format.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mjplan.config import load_config
from mjplan.exceptions import MjplanError
from mjplan.planner import PlanResult, Problem, build
from mjplan.study import SimulationResult, StudyResult

FORMAT_VERSION = 1


def _write_csv(path: Path, header: list[str], columns: NDArray[np.float64]) -> None:
    np.savetxt(
        path, columns, delimiter=",", header=",".join(header), comments="", fmt="%.17g"
    )  # round-trips float64 exactly


def config_digest(config_path: str | Path | None) -> str | None:
    """Return the SHA-256 of a config file's bytes (None without a file)."""
    if config_path is None or not Path(config_path).is_file():
        return None
    return hashlib.sha256(Path(config_path).read_bytes()).hexdigest()


def report_dict(result: PlanResult, config_path: str | None) -> dict[str, Any]:
    """Return the JSON report of a run as plain data."""
    p = result.problem
    return {
        "format_version": FORMAT_VERSION,
        "config": config_path,
        "config_resolved": str(Path(config_path).resolve()) if config_path else None,
        "config_sha256": config_digest(config_path),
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
        "splice": _splice_summary(result),
        "timings": dict(result.timings),
    }


def _finite(x: float) -> float | None:
    """A number for JSON: None where it is not finite (JSON has no infinity)."""
    return float(x) if np.isfinite(x) else None


def _splice_summary(result: PlanResult) -> dict[str, Any]:
    """The splice kind and the largest jerk step any window end makes."""
    steps = [(j.jerk_step, j.t) for ends in result.junctions for j in ends]
    largest = max(steps, default=(0.0, None))
    return {
        "kind": result.problem.optimizer.splice,
        "largest_jerk_step": largest[0],
        "t": largest[1],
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
                "stopped_by": res.stop,
                "spliced": res.samples is not None,
                "kept_iteration": None if res.kept is None else res.kept + 1,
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
                        "measured_objective": it.measured_objective,
                        "converged_elements": it.converged_elements,
                        "bounds": [e[0] for e in it.elements] + [it.elements[-1][1]],
                        "z_times": it.z_times.tolist(),
                        "z": it.z_trace.tolist(),
                        "z_joints": list(it.z_joints),
                        "chart_quality": _finite(it.chart_quality),
                    }
                    for it in res.iterations
                ],
                "starts": [
                    {
                        "line_order": st.line_order,
                        "measured_objective": _finite(st.measured_objective),
                        "solve_s": st.solve_s,
                        "error": st.error,
                    }
                    for st in res.starts
                ],
                "z_changes": [
                    {"iteration": it + 1, "from": old, "to": new, "why": why}
                    for it, old, new, why in res.z_changes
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
    if i < len(result.junctions):
        out["splice"] = {
            name: {
                "t": j.t,
                "jerk_step": j.jerk_step,
                "plan_peak": j.plan_peak,
                "nominal_level": j.nominal_level,
            }
            for name, j in zip(("start", "end"), result.junctions[i], strict=True)
        }
    return out


def write_run(out_dir: str | Path, result: PlanResult, config_path: str | None = None) -> Path:
    """Write ``task.csv``, ``nominal.csv``, ``plan.csv`` and ``report.json`` atomically.

    Returns:
        The output folder.
    """
    out = Path(out_dir).resolve()
    with atomic_folder(out) as tmp:
        nom = result.nominal
        t = nom.t[:, None]
        task_names = list(result.problem.task.value_names)
        _write_csv(tmp / "task.csv", ["t", *task_names], np.hstack([t, nom.x]))
        joints = ["t", *result.problem.robot.joint_names]
        _write_csv(tmp / "nominal.csv", joints, np.hstack([t, nom.q]))
        _write_csv(tmp / "plan.csv", joints, np.hstack([t, result.q]))
        report = report_dict(result, config_path)
        (tmp / "report.json").write_text(json.dumps(report, indent=2) + "\n")
    return out


@contextlib.contextmanager
def atomic_folder(target: Path) -> Iterator[Path]:
    """Yield a fresh folder beside ``target``; on success it replaces ``target`` whole.

    On any error the temporary folder is removed and ``target`` is left as it was.
    """
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.", dir=target.parent))
    try:
        yield tmp
        _replace_dir(tmp, target)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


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


# ---------------------------------------------------------------------------- chapter 6
def error_names(task_m: int, task_name: str) -> list[str]:
    """Column names of a following error in velocity coordinates."""
    return {
        "planar": ["e_x", "e_y", "e_theta"],
        "position": ["e_x", "e_y", "e_z"],
        "pose": ["e_x", "e_y", "e_z", "e_wx", "e_wy", "e_wz"],
    }[task_name][:task_m]


def _sim_dict(sim: SimulationResult) -> dict[str, Any]:
    return {
        "cost": sim.cost.cost,
        "peak": sim.cost.peak,
        "max_error": sim.max_error,
        "rms_error": sim.rms_error,
        "max_correction": sim.max_correction,
    }


def _complex_list(values: tuple[complex, ...]) -> list[list[float]]:
    return [[float(complex(v).real), float(complex(v).imag)] for v in values]


def compensation_dict(
    study: StudyResult, config_path: str | None, joints: list[str]
) -> dict[str, Any]:
    """Return ``compensate.json`` as plain data."""
    s, g = study.settings, study.gains
    nom, opt = study.undisturbed
    runs = []
    for r in study.runs:
        runs.append(
            {
                "run": r.index,
                "offsets": dict(zip(joints, r.errors.offsets.tolist(), strict=True)),
                "lengths": dict(zip(joints, r.errors.lengths.tolist(), strict=True)),
                "nominal": _sim_dict(r.nominal),
                "optimized": _sim_dict(r.optimized),
                "improvement": r.improvement,
            }
        )
    imps = [r.improvement for r in study.runs]
    errs = [max(r.nominal.max_error, r.optimized.max_error) for r in study.runs]
    return {
        "format_version": FORMAT_VERSION,
        "config": config_path,
        "config_sha256": config_digest(config_path),
        "seed": study.seed,
        "settings": {
            "offset_std": list(s.offset_std),
            "length_std": list(s.length_std),
            "sensor_noise": None if s.noise_std is None else list(s.noise_std),
            "sensor_delay": s.delay,
            "predict_delay": s.predict,
            "rate_time_constant": s.rate_time_constant,
            "align": s.align,
        },
        "gains": {
            "T": g.period,
            "K_xp": float(g.task[0]),
            "K_xv": float(g.task[1]),
            "K_xa": float(g.task[2]),
            "K_v": float(g.self_motion[0]),
            "K_a": float(g.self_motion[1]),
            "task_poles": _complex_list(g.task_poles),
            "self_motion_poles": _complex_list(g.self_motion_poles),
        },
        "undisturbed": {
            "nominal": {"cost": nom.cost, "peak": nom.peak},
            "optimized": {"cost": opt.cost, "peak": opt.peak},
            "improvement": study.undisturbed_improvement,
        },
        "runs": runs,
        "summary": {
            "max_error": max(errs) if errs else None,
            "improvement_min": min(imps) if imps else None,
            "improvement_max": max(imps) if imps else None,
            "improvement_mean": sum(imps) / len(imps) if imps else None,
        },
    }


def write_compensation(
    run_dir: str | Path,
    study: StudyResult,
    t: NDArray[np.float64],
    joints: list[str],
    task_name: str,
    config_path: str | None = None,
) -> Path:
    """Write ``RUN_DIR/compensate/`` (``compensate.json`` and one CSV per run and plan).

    The folder is built beside its final place and moved in when complete.

    Returns:
        The ``compensate`` folder.
    """
    out = Path(run_dir).resolve() / "compensate"
    with atomic_folder(out) as tmp:
        for r in study.runs:
            for name, sim in (("nominal", r.nominal), ("optimized", r.optimized)):
                header = ["t", *joints, *error_names(sim.error.shape[1], task_name)]
                cols = np.hstack([t[:, None], sim.q_command, sim.error])
                _write_csv(tmp / f"run_{r.index:02d}_{name}.csv", header, cols)
        data = compensation_dict(study, config_path, joints)
        (tmp / "compensate.json").write_text(json.dumps(data, indent=2) + "\n")
    return out


def read_run(run_dir: str | Path) -> dict[str, Any]:
    """Read a run folder's report and samples (``task``, ``nominal``, ``plan``)."""
    d = Path(run_dir)
    report = json.loads((d / "report.json").read_text())
    out: dict[str, Any] = {"report": report}
    for name in ("task", "nominal", "plan"):
        out[name] = read_csv(d / f"{name}.csv")[1]
    return out


class RunFolderError(MjplanError):
    """A folder that is not a complete mjplan run, or whose config cannot be found."""


@dataclass(frozen=True)
class RunData:
    """A run folder read back, with the problem rebuilt from its config.

    Attributes:
        folder: The run folder. report: ``report.json``. problem: The rebuilt problem.
        t: Sample times [s], shape (N,). x: Task values, shape (N, len(value_names)).
        q_nominal: The nominal, shape (N, n). q_plan: The plan, shape (N, n).
    """

    folder: Path
    report: dict[str, Any]
    problem: Problem
    t: NDArray[np.float64]
    x: NDArray[np.float64]
    q_nominal: NDArray[np.float64]
    q_plan: NDArray[np.float64]


def load_run(run_dir: str | Path, config: str | Path | None = None) -> RunData:
    """Read a run folder written by :func:`write_run` and rebuild its problem.

    Args:
        run_dir: The folder.
        config: The config to rebuild the robot from; default the one the report names.

    Raises:
        RunFolderError: A file is missing, or the config cannot be found.
    """
    d = Path(run_dir)
    missing = [f for f in RUN_FILES if not (d / f).is_file()]
    if missing:
        raise RunFolderError(
            f"{str(d)!r} is not a complete mjplan run folder: missing {missing} (make one with "
            "`mjplan run CONFIG --out DIR`)"
        )
    report = json.loads((d / "report.json").read_text())
    cfg_path = Path(config) if config is not None else None
    if cfg_path is None:
        for cand in (report.get("config_resolved"), report.get("config")):
            if cand and Path(cand).is_file():
                cfg_path = Path(cand)
                break
    if cfg_path is None or not cfg_path.is_file():
        raise RunFolderError(
            f"cannot find the config of run {str(d)!r} (report names "
            f"{report.get('config_resolved') or report.get('config')!r}); pass it with --config"
        )
    problem = build(load_config(cfg_path))
    if problem.robot.joint_names != report.get("joints"):
        raise RunFolderError(
            f"config {str(cfg_path)!r} plans for joints {problem.robot.joint_names}, but run "
            f"{str(d)!r} has {report.get('joints')}"
        )
    files = read_run(d)
    task, nom, pl = files["task"], files["nominal"], files["plan"]
    return RunData(d, report, problem, nom[:, 0], task[:, 1:], nom[:, 1:], pl[:, 1:])


RUN_FILES = ("task.csv", "nominal.csv", "plan.csv", "report.json")
