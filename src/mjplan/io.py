"""Run outputs: CSV samples and a JSON report, written atomically and never over a user's files.

Every file of a run is written into a temporary folder beside the output folder, which
is swapped into place when all files are complete, so a run's folder is either whole or
absent (an existing folder is replaced only after the new one is complete). mjplan
replaces only what it wrote itself: a folder holding anything else, the current folder
or one of its parents, and the config's folder are refused; a run of another config is
replaced only when asked (``force``). See the README's "Outputs" and "Errors" sections.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import hashlib
import json
import math
import os
import re
import shutil
import sys
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, TypeGuard

import numpy as np
from numpy.typing import NDArray

from mjplan.config import load_config, short_repr
from mjplan.exceptions import MjplanError, ShapeError
from mjplan.limits import JointLimits, LimitUsage
from mjplan.planner import PlanResult, Problem, build, sample_count
from mjplan.robot import Robot
from mjplan.study import SimulationResult, StudyResult, command_violations
from mjplan.tasks import TASK_SPACES, TaskSpace
from mjplan.trajectory import PathFit

FORMAT_VERSION = 1

RUN_FILES = ("task.csv", "nominal.csv", "plan.csv", "report.json")
#: The figures ``mjplan plot`` writes into ``RUN/figures`` (``mjplan.viz.figures``).
FIGURE_FILES = ("path.png", "robot.png", "joints.png", "cost.png", "mesh.png", "z.png")
_COMPENSATE_FILE = re.compile(r"compensate\.json|run_\d{2,}_(nominal|optimized)\.csv")
#: Text near the end of every HTML replay mjplan writes (``mjplan.viz.replay``).
REPLAY_MARKER = "mjplan replay"
Layout = Literal["run", "figures", "compensate"]


class RunFolderError(MjplanError):
    """A folder that is not a complete mjplan run, or whose config cannot be found."""


class RunMismatchError(RunFolderError):
    """A run read back against a config (or model) that did not make it."""


class OutputError(MjplanError):
    """An output mjplan refuses to write, or whose writing failed.

    Refused: writing would destroy what mjplan did not write. In both cases what was there
    is left as it was.
    """


def _write_csv(path: Path, header: list[str], columns: NDArray[np.float64]) -> None:
    """Write one CSV file in one write.

    Each number is Python's float repr: the shortest string that reads back as the same
    float64 (0.003, not 0.0030000000000000001), see :func:`csv_rows`.
    """
    path.write_bytes(",".join(header).encode() + b"\n" + csv_rows(columns))


def csv_rows(columns: NDArray[np.float64]) -> bytes:
    """Return a 2-D array's rows as CSV lines (each ending in a newline), numbers as repr.

    orjson writes the shortest round-trip digits (Ryu) in a tenth of repr's time (8 ms
    against 85 ms for 19,716 rows of 7). Its text is repr's except for non-finite numbers
    (``null``) and magnitudes under 1e-4 (``1e-7`` and ``0.00005`` where repr writes
    ``1e-07`` and ``5e-05``), so the rows holding those are written with repr.

    Args:
        columns: The rows (n, m); n may be 0.

    Returns:
        The n lines, UTF-8.
    """
    import orjson  # only the commands that write runs need it

    a = np.ascontiguousarray(columns, dtype=np.float64)
    if a.ndim != 2:
        raise ShapeError(f"CSV rows must be a 2-D array; got shape {a.shape}")
    if a.shape[0] == 0:
        return b""
    text = orjson.dumps(a, option=orjson.OPT_SERIALIZE_NUMPY)[2:-2]  # b"[[1.0,2.0],[...]]"
    with np.errstate(invalid="ignore"):
        plain = np.isfinite(a) & ((a == 0.0) | (np.abs(a) >= 1e-4))
    odd = np.flatnonzero(~plain.all(axis=1))
    if odd.size == 0:
        return text.replace(b"],[", b"\n") + b"\n"
    lines = text.split(b"],[")
    for i in odd.tolist():
        lines[i] = ",".join(map(repr, a[i].tolist())).encode()
    return b"\n".join(lines) + b"\n"


def file_digest(path: str | Path | None) -> str | None:
    """Return the SHA-256 of a file's bytes (None without a file)."""
    if path is None or not Path(path).is_file():
        return None
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def config_digest(config_path: str | Path | None) -> str | None:
    """Return the SHA-256 of a config file's bytes (None without a file).

    A config that reads its path from a file (``trajectory.file``) is as stale as that
    file: then the digest covers the config's bytes and the path file's.
    """
    digest = file_digest(config_path)
    if digest is None or config_path is None:
        return digest
    path_file = _path_file(Path(config_path))
    if path_file is None:
        return digest
    h = hashlib.sha256(Path(config_path).read_bytes())
    h.update(b"\0" + (path_file.read_bytes() if path_file.is_file() else b"missing"))
    return h.hexdigest()


def _path_file(config_path: Path) -> Path | None:
    """The path file a config names (``trajectory.file``), or None."""
    import yaml  # a config is YAML; an unreadable one has no path file to cover

    try:
        data = yaml.safe_load(config_path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, yaml.YAMLError):
        return None
    traj = data.get("trajectory") if isinstance(data, dict) else None
    name = traj.get("file") if isinstance(traj, dict) else None
    return config_path.parent / name if isinstance(name, str) else None


def model_digest(robot: Robot) -> str | None:
    """Return the SHA-256 of what the robot's kinematics were built from.

    The URDF's bytes (for an example-robot-data robot, the wheel's URDF that was loaded);
    for a mounted robot, both URDFs' and a built-in stage's parameters
    (:meth:`Robot.digest`). The plan depends on the kinematics only, which these hold
    whole (meshes do not move them).
    """
    try:
        return robot.digest()
    except OSError:
        return None


def report_dict(
    result: PlanResult, config_path: str | None, *, timings: bool = True
) -> dict[str, Any]:
    """Return the JSON report of a run as plain data."""
    p = result.problem
    return {
        "format_version": FORMAT_VERSION,
        "config": config_path,
        "config_resolved": str(Path(config_path).resolve()) if config_path else None,
        "config_sha256": config_digest(config_path),
        "model_file": str(Path(p.robot.urdf_path).resolve()),
        "model_files": [str(Path(src.path).resolve()) for src in p.robot.sources if src.path],
        "model_sha256": model_digest(p.robot),
        "robot": p.robot.name,
        "joints": p.robot.joint_names,
        "tool_frame": p.robot.tool_frame,
        "task_space": p.task.name,
        "task": {"tool_axis": list(p.task.tool_axis), "pole": list(p.task.pole)}
        if p.task.name == "axis"
        else None,
        "path": _path_dict(p.trajectory.fit),
        "T": p.settings.period,
        "Q": list(p.settings.Q),
        "samples": int(result.nominal.t.size),
        "duration": float(result.nominal.t[-1]),
        "speed_factor": p.trajectory.speed_factor,
        "limits": limits_dict(p.settings.limits_of(p.robot)),
        "q_start": result.nominal.q_start.tolist(),
        "nominal": {
            "cost": result.nominal_cost.cost,
            "squared_cost": result.nominal_cost.squared,
            "peak": result.nominal_cost.peak,
            "tracking_error": result.nominal.tracking_error,
            "filter_error": result.nominal.filter_error,
            "saturated_samples": result.nominal.saturated,
            "starts_tried": result.nominal.starts_tried,
            "limit_fractions": usage_dict(result.usage_nominal, p.robot.joint_names),
        },
        "optimized": {
            "cost": result.plan_cost.cost,
            "squared_cost": result.plan_cost.squared,
            "peak": result.plan_cost.peak,
            "tracking_error": result.plan_tracking_error,
            "limit_fractions": usage_dict(result.usage_plan, p.robot.joint_names),
        },
        "objective": p.optimizer.objective,
        # a run made without the segment optimizer: its plan is the nominal
        "nominal_only": result.nominal_only,
        "windows": [_window_dict(result, i, timings) for i in range(len(result.windows))],
        "splice": _splice_summary(result),
        # a batch leaves the wall times out: its run files do not depend on the machine
        "timings": dict(result.timings) if timings else None,
    }


def _path_dict(fit: PathFit | None) -> dict[str, Any] | None:
    """How a path file became via points (null for a config's via points)."""
    if fit is None:
        return None
    return {
        "rows": fit.points,
        "via_points": len(fit.kept),
        "reduced_blends": len(fit.reduced),
        "smallest_blend_radius": float(np.min(fit.radii)) if len(fit.radii) else None,
    }


def _finite_or_none(values: Any) -> list[float | None]:
    """JSON has no infinity: a missing limit is written as null."""
    return [float(v) if np.isfinite(v) else None for v in np.asarray(values, dtype=float)]


def limits_dict(limits: JointLimits) -> dict[str, list[float | None]]:
    """The joint limits in force, per kind in joint order (null: no limit)."""
    return {
        "lower": _finite_or_none(limits.lower),
        "upper": _finite_or_none(limits.upper),
        "velocity": _finite_or_none(limits.velocity),
        "acceleration": _finite_or_none(limits.acceleration),
        "jerk": _finite_or_none(limits.jerk),
    }


def usage_dict(usage: LimitUsage, joints: list[str]) -> dict[str, dict[str, float | None]]:
    """Per limit kind, the largest fraction of the limit each joint uses (null: no limit)."""
    return {
        kind: dict(zip(joints, _finite_or_none(frac), strict=True))
        for kind, frac in usage.fraction.items()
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


def _window_dict(result: PlanResult, i: int, timings: bool = True) -> dict[str, Any]:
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
                        "solve_s": st.solve_s if timings else None,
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
                    "nominal_squared_cost": before.squared,
                    "optimized_squared_cost": after.squared,
                    "nominal_peak": before.peak,
                    "optimized_peak": after.peak,
                    "optimized_exact_peak": res.exact_peak,
                },
                "solve_s": res.solve_s if timings else None,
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


# ---------------------------------------------------------------------------- targets
@dataclass(frozen=True)
class RunTarget:
    """What an output folder holds, checked before a run is written into it.

    Attributes:
        path: The folder (absolute).
        previous: None when the folder is absent or empty; else how its run relates to
            the config being written: ``"same"`` (same file and bytes), ``"edited"`` (same
            file, changed since), ``"other"`` (another config: replaced only with force),
            ``"damaged"`` (mjplan's files, but not a readable run: only with force). Two
            runs built in code (no config file) count as ``"same"``.
        report: The run's ``report.json`` when it could be read, else None.
    """

    path: Path
    previous: Literal["same", "edited", "other", "damaged"] | None
    report: dict[str, Any] | None

    @property
    def notice(self) -> str | None:
        """One line saying what was replaced, for the CLI once the new run is written."""
        why = {
            "same": "made from the same config",
            "edited": "made from this config before it was edited",
            "other": "made from another config; --force",
            "damaged": "damaged; --force",
        }
        if self.previous is None:
            return None
        return f"replaced the run in {str(self.path)!r} ({why[self.previous]})"


def _resolve(path: str | Path) -> Path:
    return Path(os.path.abspath(Path(path).expanduser())).resolve()


def _resolve_output(path: str | Path) -> Path:
    """An output's absolute path, symlinks resolved; a symlink to nothing is refused.

    Followed, a dangling link would have mjplan create its target (and the folders above
    it) wherever it points.
    """
    given = Path(os.path.abspath(Path(path).expanduser()))
    if given.is_symlink() and not given.exists():
        raise OutputError(
            f"output {str(given)!r} is a symlink to {os.readlink(given)!r}, which does not "
            "exist; mjplan does not create a link's target: give a folder"
        )
    return given.resolve()


def _foreign_entries(folder: Path, layout: Layout) -> list[str]:
    """Entries of ``folder`` that mjplan does not write there (relative paths)."""
    foreign: list[str] = []
    for entry in sorted(os.listdir(folder)):
        path = folder / entry
        if layout == "figures":
            ok = entry in FIGURE_FILES and path.is_file()
        elif layout == "compensate":
            ok = bool(_COMPENSATE_FILE.fullmatch(entry)) and path.is_file()
        elif entry in ("figures", "compensate") and path.is_dir() and not path.is_symlink():
            sub: Layout = "figures" if entry == "figures" else "compensate"
            foreign += [f"{entry}/{e}" for e in _foreign_entries(path, sub)]
            continue
        else:
            ok = (entry in RUN_FILES and path.is_file()) or is_replay_html(path)
        if not ok:
            foreign.append(entry)
    return foreign


def _listed(entries: list[str]) -> str:
    """The first three entries, quoted, and how many more."""
    shown = ", ".join(short_repr(e, 60) for e in entries[:3])
    return shown + (f" and {len(entries) - 3} more" if len(entries) > 3 else "")


def is_replay_html(path: Path) -> bool:
    """True for an HTML replay mjplan wrote (its marker sits near the end)."""
    if path.suffix != ".html" or not path.is_file() or path.is_symlink():
        return False
    try:
        with open(path, "rb") as f:
            f.seek(max(0, path.stat().st_size - 16384))
            return REPLAY_MARKER.encode() in f.read()
    except OSError:
        return False


def _protected(target: Path, config_path: str | Path | None) -> str | None:
    """Why ``target`` must never be replaced whole, or None."""
    cwd = _resolve(Path.cwd())
    if target == cwd or target in cwd.parents:
        return "is the current folder or one of its parents"
    if config_path is not None:
        cfg_dir = _resolve(config_path).parent
        if target == cfg_dir or target in cfg_dir.parents:
            return f"holds the config {str(config_path)!r}"
    return None


def check_replaceable(
    target: str | Path, layout: Layout, *, config_path: str | Path | None = None
) -> Path:
    """Refuse a folder that mjplan must not replace with a freshly written one.

    Temporary folders that a killed mjplan left beside it are cleaned up first
    (:func:`clean_stale`), so what is checked is what a finished write had left.

    Args:
        target: The folder.
        layout: What mjplan writes there: ``"run"`` (the run files, ``figures/``,
            ``compensate/``, HTML replays), ``"figures"`` or ``"compensate"``.
        config_path: The config being run; its folder (and every folder above it) is refused.

    Returns:
        The folder, absolute.

    Raises:
        OutputError: The path is a file, the current folder or one of its parents, the
            config's folder or one above it, or a folder holding anything mjplan did not
            write there (named).
    """
    out = _resolve_output(target)
    _check_name_length(out)
    clean_stale(out)
    why = _protected(out, config_path)
    if why is not None:
        raise OutputError(f"output folder {str(out)!r} {why}; give a folder of its own")
    if os.path.lexists(out) and not out.is_dir():
        raise OutputError(f"output {str(out)!r} is a file, not a folder; mjplan never replaces it")
    if out.is_dir():
        foreign = _foreign_entries(out, layout)
        if foreign:
            raise OutputError(
                f"output folder {str(out)!r} holds files mjplan did not write "
                f"({_listed(foreign)}); mjplan replaces only its own folders: choose another "
                "folder or move them out"
            )
    return out


#: Longest file name most file systems take [bytes]; mjplan writes a folder beside its
#: target under the target's name plus at most this many bytes (``.NAME.mjplan-tmp-PID-X``).
_NAME_MAX, _TMP_EXTRA = 255, 40


def _check_name_length(out: Path) -> None:
    """Refuse, before any planning, a folder name too long for its temporary sibling."""
    size = len(os.fsencode(out.name))
    if size > _NAME_MAX - _TMP_EXTRA:
        raise OutputError(
            f"output folder name {short_repr(out.name, 60)} is {size} bytes long; mjplan "
            f"writes it beside itself under a name up to {_TMP_EXTRA} bytes longer, so give a "
            f"name of at most {_NAME_MAX - _TMP_EXTRA} bytes"
        )


def _is_batch_json(path: Path) -> bool:
    """True for a ``batch.json`` that mjplan wrote (a readable batch summary)."""
    if not path.is_file() or path.is_symlink():
        return False
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return False
    return (
        isinstance(data, dict)
        and isinstance(data.get("format_version"), int)
        and isinstance(data.get("jobs"), list)
        and isinstance(data.get("summary"), dict)
    )


def check_batch_target(out_dir: str | Path) -> Path:
    """Check, before planning, that a batch may write ``OUT/batch.json`` and its run folders.

    A batch adds to its folder (a run folder per job and ``batch.json``) instead of
    replacing it whole, so the folder may hold runs of other batches; anything else in it
    is the user's, and the folder is refused.

    Args:
        out_dir: The batch's output folder.

    Returns:
        The folder, absolute.

    Raises:
        OutputError: The path is a file, the current folder or one of its parents, or a
            folder holding anything mjplan did not write there (named): a file other than
            mjplan's ``batch.json``, or a folder that is not a run.
    """
    out = _resolve_output(out_dir)
    why = _protected(out, None)
    if why is not None:
        raise OutputError(f"batch folder {str(out)!r} {why}; give a folder of its own")
    if os.path.lexists(out) and not out.is_dir():
        raise OutputError(f"batch folder {str(out)!r} is a file; mjplan never replaces it")
    if not out.is_dir():
        return out
    foreign: list[str] = []
    for entry in sorted(os.listdir(out)):
        path = out / entry
        if entry == "batch.json":
            ok = _is_batch_json(path)
        elif entry.startswith(".batch.json.") or _TMP_ANY.fullmatch(entry):
            ok = True  # what an interrupted batch or run left while writing
        else:
            ok = path.is_dir() and not path.is_symlink() and not _foreign_entries(path, "run")
        if not ok:
            foreign.append(entry)
    if foreign:
        raise OutputError(
            f"batch folder {str(out)!r} holds files mjplan did not write ({_listed(foreign)}); "
            "a batch writes batch.json and one run folder per config there: choose another "
            "folder or move them out"
        )
    return out


def check_run_target(
    out_dir: str | Path, config_path: str | Path | None, *, force: bool = False
) -> RunTarget:
    """Check, before planning, that a run may be written into ``out_dir``.

    Args:
        out_dir: The output folder.
        config_path: The config file the run is made from (None: built in code).
        force: Replace a run of another config, or a damaged one.

    Returns:
        What the folder holds (:attr:`RunTarget.notice` says what would be replaced).

    Raises:
        OutputError: See :func:`check_replaceable`; or the folder holds a run of another
            config, or a damaged run, and ``force`` is not set.
    """
    out = check_replaceable(out_dir, "run", config_path=config_path)
    if not out.is_dir() or not os.listdir(out):
        return RunTarget(out, None, None)
    try:
        report = read_report(out)
        missing = [f for f in RUN_FILES if not (out / f).is_file()]
        if missing:
            raise RunFolderError(f"missing {missing}")
    except RunFolderError as e:
        if not force:
            raise OutputError(
                f"output folder {str(out)!r} holds mjplan files but not a readable run ({e}); "
                "pass --force to replace it"
            ) from None
        return RunTarget(out, "damaged", None)
    digest = config_digest(config_path)
    same_file = config_path is not None and report.get("config_resolved") == str(
        _resolve(config_path)
    )
    in_code = config_path is None and report.get("config") is None
    if (digest is not None and report.get("config_sha256") == digest) or in_code:
        # two problems built in code cannot be told apart: the caller chose the folder
        previous: Literal["same", "edited", "other"] = "same"
    elif same_file:
        previous = "edited"
    else:
        previous = "other"
        if not force:
            made = report.get("config_resolved") or report.get("config")
            raise OutputError(
                f"output folder {str(out)!r} holds a run of another config ({short_repr(made)}); "
                "pass --force to replace it (with its figures/ and compensate/), or choose "
                "another folder"
            )
    return RunTarget(out, previous, report)


def write_run(
    out_dir: str | Path,
    result: PlanResult,
    config_path: str | None = None,
    *,
    force: bool = False,
    timings: bool = True,
) -> Path:
    """Write ``task.csv``, ``nominal.csv``, ``plan.csv`` and ``report.json`` atomically.

    An existing run in ``out_dir`` is replaced whole (its ``figures/`` and
    ``compensate/`` show the old plan, so they go with it); see :func:`check_run_target`
    for what is refused.

    Args:
        out_dir: The output folder.
        result: The plan.
        config_path: The config it was made from (recorded in ``report.json``).
        force: Replace a run of another config, or a damaged one.
        timings: Record the wall times in ``report.json`` (a batch leaves them out, so
            that its run files are the same wherever the jobs ran).

    Returns:
        The output folder.

    Raises:
        OutputError: The folder may not be replaced, or writing failed (then nothing
            there changed).
    """
    out = check_run_target(out_dir, config_path, force=force).path
    with atomic_folder(out, "run", config_path=config_path) as tmp:
        nom = result.nominal
        t = nom.t[:, None]
        task_names = list(result.problem.task.value_names)
        _write_csv(tmp / "task.csv", ["t", *task_names], np.hstack([t, nom.x]))
        joints = ["t", *result.problem.robot.joint_names]
        _write_csv(tmp / "nominal.csv", joints, np.hstack([t, nom.q]))
        _write_csv(tmp / "plan.csv", joints, np.hstack([t, result.q]))
        report = report_dict(result, config_path, timings=timings)
        (tmp / "report.json").write_text(json.dumps(report, indent=2) + "\n")
    return out


# ---------------------------------------------------------------------------- atomic writes
_TMP_TAG = "mjplan-tmp"  # a folder being written (or, after a swap, the replaced one)
_OLD_TAG = "mjplan-old"  # holds the replaced folder as ``old`` between two renames


_TMP_ANY = re.compile(r"\..+\.(mjplan-tmp|mjplan-old)-\d+-[A-Za-z0-9_]+")


def _tmp_pattern(name: str) -> re.Pattern[str]:
    return re.compile(rf"\.{re.escape(name)}\.(mjplan-tmp|mjplan-old)-(\d+)-[A-Za-z0-9_]+")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except (ProcessLookupError, OverflowError):  # no such process (or no such pid at all)
        return False
    except PermissionError:  # another user's process
        return True
    return True


def clean_stale(target: Path) -> list[Path]:
    """Remove the temporary folders a killed mjplan left beside ``target``.

    Only folders named as mjplan names them (``.NAME.mjplan-tmp-PID-XXXX``) whose writing
    process no longer runs are removed; a concurrent writer's folder is left alone. A run
    killed between the two renames of a replacement (where the system cannot swap in one
    step) left ``target`` missing and the previous folder in ``.NAME.mjplan-old-...``:
    that folder is put back first.

    Returns:
        The folders removed.
    """
    pattern = _tmp_pattern(target.name)
    removed = []
    with contextlib.suppress(OSError):
        for entry in sorted(target.parent.iterdir()):
            m = pattern.fullmatch(entry.name)
            if not m or not entry.is_dir() or entry.is_symlink() or _alive(int(m.group(2))):
                continue
            old = entry / "old"
            if m.group(1) == _OLD_TAG and old.is_dir() and not os.path.lexists(target):
                os.replace(old, target)
            shutil.rmtree(entry, ignore_errors=True)
            removed.append(entry)
    return removed


def _umask() -> int:
    """The process's umask (read without changing it where Linux allows)."""
    with contextlib.suppress(OSError, ValueError):
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_folder(
    target: Path, layout: Layout, *, config_path: str | Path | None = None
) -> Iterator[Path]:
    """Yield a fresh folder beside ``target``; on success it replaces ``target`` whole.

    ``target`` is checked first (:func:`check_replaceable`): mjplan replaces only folders
    it wrote. The new folder gets the user's umask (not ``mkdtemp``'s 0700). Temporary
    folders a killed run left beside ``target`` are removed by that check.
    On any error or interrupt the temporary folder is removed and ``target`` is left as
    it was.

    Args:
        target: The folder to write.
        layout: What mjplan writes there (see :func:`check_replaceable`).
        config_path: The config being run (its folder is never replaced).

    Raises:
        OutputError: ``target`` may not be replaced, or writing failed (full disk, file
            size limit, permissions); nothing there changed.
    """
    target = check_replaceable(target, layout, config_path=config_path)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        prefix = f".{target.name}.{_TMP_TAG}-{os.getpid()}-"
        tmp = Path(tempfile.mkdtemp(prefix=prefix, dir=target.parent))
        os.chmod(tmp, 0o777 & ~_umask())
    except OSError as e:
        raise OutputError(f"cannot write {str(target)!r}: {_os_reason(e)}") from e
    try:
        yield tmp
        _replace_dir(tmp, target)
    except OSError as e:
        shutil.rmtree(tmp, ignore_errors=True)
        raise OutputError(
            f"cannot write {str(target)!r}: {_os_reason(e)}; nothing there was changed"
        ) from e
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def _os_reason(e: OSError) -> str:
    reason = e.strerror or str(e)
    return f"{reason} ({e.filename})" if e.filename else reason


_RENAME_EXCHANGE = 2
_AT_FDCWD = -100


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths in one step (Linux ``renameat2(RENAME_EXCHANGE)``).

    Returns:
        False where the system or file system cannot (then nothing was moved).
    """
    if not sys.platform.startswith("linux"):
        return False
    try:
        fn = ctypes.CDLL(None, use_errno=True).renameat2
    except (AttributeError, OSError):  # glibc before 2.28, or another libc
        return False
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    if fn(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.EINVAL, errno.ENOSYS, errno.EOPNOTSUPP):
        return False
    raise OSError(err, os.strerror(err), str(b))


def _replace_dir(new: Path, target: Path) -> None:
    """Move ``new`` to ``target``, replacing an existing folder only once ``new`` is whole.

    Where Linux allows, the two are swapped in one step, so there is no instant at which
    ``target`` is missing even under SIGKILL; the old folder is then removed from the
    temporary name (or by the next write, if the process dies first).
    """
    if os.path.lexists(target) and not (target.is_dir() and not os.listdir(target)):
        if _exchange(new, target):
            shutil.rmtree(new, ignore_errors=True)  # now holds the old folder
            return
        trash = Path(
            tempfile.mkdtemp(prefix=f".{target.name}.{_OLD_TAG}-{os.getpid()}-", dir=target.parent)
        )
        os.replace(target, trash / "old")
        os.replace(new, target)
        shutil.rmtree(trash, ignore_errors=True)
    else:
        os.replace(new, target)


# ---------------------------------------------------------------------------- reading
def read_csv(
    path: str | Path, *, columns: list[str] | None = None, rows: int | None = None
) -> tuple[list[str], NDArray[np.float64]]:
    """Read one of mjplan's CSV files: its header and its rows.

    Args:
        path: The file.
        columns: The header it must have; default any.
        rows: How many rows it must have (``report.json``'s ``samples``); default any.

    Raises:
        RunFolderError: The file is unreadable, its header or row count is not the one
            expected, or a row has a wrong number of values, text, or a value that is not
            finite; the message names the file and the row.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise RunFolderError(f"cannot read {str(p)!r}: {e}") from None
    lines = text.splitlines()
    if not lines:
        raise RunFolderError(f"{str(p)!r} is empty; the run is damaged (make it again)")
    header = lines[0].strip().split(",")
    if columns is not None and header != columns:
        raise RunFolderError(
            f"{str(p)!r} has header {short_repr(header)}; the report says {short_repr(columns)}"
        )
    body = lines[1:]
    if rows is not None and len(body) != rows:
        raise RunFolderError(
            f"{str(p)!r} has {len(body)} rows; report.json says {rows} samples (the file is "
            "truncated or not from this run)"
        )
    if not body:
        raise RunFolderError(f"{str(p)!r} has a header and no rows")
    try:
        data = np.loadtxt(body, delimiter=",", ndmin=2, dtype=float)
    except ValueError:
        raise RunFolderError(_bad_row(p, body, len(header))) from None
    if data.shape[1] != len(header):
        raise RunFolderError(
            f"{str(p)!r} has {data.shape[1]} values per row; its header names {len(header)}"
        )
    finite = np.isfinite(data).all(axis=1)
    if not finite.all():
        i = int(np.flatnonzero(~finite)[0])
        raise RunFolderError(
            f"{str(p)!r} row {i + 1} (line {i + 2}) holds a value that is not finite: "
            f"{short_repr(body[i], 80)}"
        )
    return header, data


def _bad_row(path: Path, body: list[str], width: int) -> str:
    """The message for the first row numpy could not read."""
    for i, line in enumerate(body):
        parts = line.split(",")
        where = f"{str(path)!r} row {i + 1} (line {i + 2})"
        if len(parts) != width:
            return f"{where} has {len(parts)} values; the header names {width}"
        for part in parts:
            try:
                float(part)
            except ValueError:
                return f"{where} holds {short_repr(part, 40)}, which is not a number"
    return f"{str(path)!r} cannot be read as numbers"


def _check_report(report: Any, path: Path) -> dict[str, Any]:
    """Refuse a ``report.json`` that is not one mjplan writes (the keys it is read for)."""
    where = f"{str(path)!r}"
    if not isinstance(report, dict):
        raise RunFolderError(f"{where} holds {type(report).__name__}, not a report object")
    version = report.get("format_version")
    if version != FORMAT_VERSION:
        raise RunFolderError(
            f"{where} has format_version {short_repr(version)}; this mjplan reads version "
            f"{FORMAT_VERSION}"
        )
    checks = {
        "samples": lambda v: isinstance(v, int) and not isinstance(v, bool) and v >= 5,
        "T": lambda v: isinstance(v, int | float) and math.isfinite(v) and v > 0,
        "joints": lambda v: isinstance(v, list) and v and all(isinstance(j, str) for j in v),
        "task_space": lambda v: v in TASK_SPACES,
        "robot": lambda v: isinstance(v, str),
    }
    for key, ok in checks.items():
        if not ok(report.get(key)):
            raise RunFolderError(
                f"{where} has {key} = {short_repr(report.get(key))}, which mjplan does not "
                "write; the run is damaged (make it again)"
            )
    bad = _bad_windows(report.get("windows", []), report["joints"])
    if bad is not None:
        raise RunFolderError(
            f"{where} has {bad}, which mjplan does not write; the run is damaged (make it again)"
        )
    return report


def _bad_windows(windows: Any, joints: list[str]) -> str | None:
    """What in ``report.json``'s windows the figures could not read, or None.

    The figures read each window's times, cost and z joints, and every mesh iteration's
    element bounds and orders and its z samples.
    """

    def number(v: Any) -> bool:
        return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)

    def numbers(v: Any) -> TypeGuard[list[Any]]:
        return isinstance(v, list) and all(number(x) for x in v)

    def names(v: Any) -> bool:
        return isinstance(v, list) and all(isinstance(x, str) and x in joints for x in v)

    if not isinstance(windows, list):
        return f"windows = {short_repr(windows)}"
    for i, w in enumerate(windows):
        key = f"windows[{i}]"
        if not isinstance(w, dict):
            return f"{key} = {short_repr(w)}"
        for field_ in ("t0", "tf", "nominal_cost"):
            if not number(w.get(field_)):
                return f"{key}.{field_} = {short_repr(w.get(field_))}"
        if not w["t0"] <= w["tf"]:
            return f"{key} from t0 = {w['t0']} to tf = {w['tf']}"
        iterations = w.get("iterations") or []
        # a window not optimized (--nominal-only) has no z joints, nor iterations
        if not (names(w.get("z_joints")) or (w.get("z_joints") is None and not iterations)):
            return f"{key}.z_joints = {short_repr(w.get('z_joints'))}"
        if not isinstance(iterations, list):
            return f"{key}.iterations = {short_repr(iterations)}"
        for k, it in enumerate(iterations):
            at = f"{key}.iterations[{k}]"
            if not isinstance(it, dict):
                return f"{at} = {short_repr(it)}"
            bounds, orders = it.get("bounds"), it.get("orders")
            if not (numbers(bounds) and len(bounds) >= 2):
                return f"{at}.bounds = {short_repr(bounds)}"
            if not (
                isinstance(orders, list)
                and len(orders) == len(bounds) - 1
                and all(isinstance(n, int) and not isinstance(n, bool) for n in orders)
            ):
                return f"{at}.orders = {short_repr(orders)}"
            z_names = it.get("z_joints") or w["z_joints"]
            z, times = it.get("z"), it.get("z_times")
            if it.get("z_joints") is not None and not names(it["z_joints"]):
                return f"{at}.z_joints = {short_repr(it['z_joints'])}"
            if not (isinstance(z, list) and numbers(times) and len(z) in (0, len(times))):
                return f"{at}.z = {short_repr(z)}"
            if z and not all(numbers(row) and len(row) == len(z_names) for row in z):
                return f"{at}.z = {short_repr(z)}"
    return None


def read_report(run_dir: str | Path) -> dict[str, Any]:
    """Read and check a run folder's ``report.json``.

    Raises:
        RunFolderError: Missing, unreadable, not JSON, or without the keys mjplan writes.
    """
    path = Path(run_dir) / "report.json"
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise RunFolderError(f"{str(path)!r} does not exist") from None
    except (OSError, UnicodeDecodeError) as e:
        raise RunFolderError(f"cannot read {str(path)!r}: {e}") from None
    try:
        report = json.loads(text)
    except json.JSONDecodeError as e:
        raise RunFolderError(
            f"{str(path)!r} is not valid JSON ({e.msg} at line {e.lineno}, column {e.colno}); "
            "the run is damaged (make it again)"
        ) from None
    except RecursionError:
        raise RunFolderError(f"{str(path)!r} nests too deeply to be a report") from None
    return _check_report(report, path)


# ---------------------------------------------------------------------------- chapter 6
def error_names(task_m: int, task_name: str) -> list[str]:
    """Column names of a following error in velocity coordinates."""
    return {
        "planar": ["e_x", "e_y", "e_theta"],
        "position": ["e_x", "e_y", "e_z"],
        "pose": ["e_x", "e_y", "e_z", "e_wx", "e_wy", "e_wz"],
        "axis": ["e_x", "e_y", "e_z", "e_u1", "e_u2"],
    }[task_name][:task_m]


def _sim_dict(sim: SimulationResult, usage: LimitUsage | None, joints: list[str]) -> dict[str, Any]:
    out: dict[str, Any] = {
        "cost": sim.cost.cost,
        "peak": sim.cost.peak,
        "max_error": sim.max_error,
        "rms_error": sim.rms_error,
        "max_correction": sim.max_correction,
    }
    if usage is not None:
        out["limit_fractions"] = usage_dict(usage, joints)
    return out


def _complex_list(values: tuple[complex, ...]) -> list[list[float]]:
    return [[float(complex(v).real), float(complex(v).imag)] for v in values]


def compensation_dict(
    study: StudyResult,
    config_path: str | None,
    joints: list[str],
    robot: Robot | None = None,
    usage: dict[tuple[int, str], LimitUsage] | None = None,
) -> dict[str, Any]:
    """Return ``compensate.json`` as plain data.

    ``robot``: the model it simulated; ``usage``: the commanded joints' use of the plan's
    limits (:func:`~mjplan.study.command_usage`), for ``limit_fractions`` and
    ``outside_limits``.
    """
    s, g = study.settings, study.gains
    nom, opt = study.undisturbed

    def used(index: int, plan: str) -> LimitUsage | None:
        return None if usage is None else usage[index, plan]

    runs = []
    for r in study.runs:
        runs.append(
            {
                "run": r.index,
                "offsets": dict(zip(joints, r.errors.offsets.tolist(), strict=True)),
                "lengths": dict(zip(joints, r.errors.lengths.tolist(), strict=True)),
                "nominal": _sim_dict(r.nominal, used(r.index, "nominal"), joints),
                "optimized": _sim_dict(r.optimized, used(r.index, "optimized"), joints),
                "improvement": r.improvement,
            }
        )
    outside = None
    if usage is not None:
        outside = [
            {
                "run": run,
                "plan": plan,
                "kind": v.kind,
                "joint": v.name,
                "t": v.index * g.period,
                "value": _finite(v.value),
                "limit": v.limit,
            }
            for (run, plan), v in command_violations(usage)
        ]
    imps = [r.improvement for r in study.runs]
    errs = [max(r.nominal.max_error, r.optimized.max_error) for r in study.runs]
    return {
        "format_version": FORMAT_VERSION,
        "config": config_path,
        "config_sha256": config_digest(config_path),
        # the study simulates this model: a changed URDF makes it stale like the plan
        "model_file": None if robot is None else str(Path(robot.urdf_path).resolve()),
        "model_sha256": None if robot is None else model_digest(robot),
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
            "outside_limits": outside,
        },
    }


def write_compensation(
    run_dir: str | Path,
    study: StudyResult,
    t: NDArray[np.float64],
    joints: list[str],
    task_name: str,
    config_path: str | None = None,
    robot: Robot | None = None,
    usage: dict[tuple[int, str], LimitUsage] | None = None,
) -> Path:
    """Write ``RUN_DIR/compensate/`` (``compensate.json`` and one CSV per run and plan).

    ``robot``, the model the study simulated, is recorded by its file and digest;
    ``usage``, the commanded joints' use of the plan's limits, with the runs.

    The folder is built beside its final place and moved in when complete; an existing
    ``compensate/`` is replaced only if it holds nothing but mjplan's files.

    Returns:
        The ``compensate`` folder.

    Raises:
        OutputError: ``compensate/`` holds other files, or writing failed.
    """
    out = _resolve_output(run_dir) / "compensate"
    with atomic_folder(out, "compensate") as tmp:
        for r in study.runs:
            for name, sim in (("nominal", r.nominal), ("optimized", r.optimized)):
                header = ["t", *joints, *error_names(sim.error.shape[1], task_name)]
                cols = np.hstack([t[:, None], sim.q_command, sim.error])
                _write_csv(tmp / f"run_{r.index:02d}_{name}.csv", header, cols)
        data = compensation_dict(study, config_path, joints, robot, usage)
        (tmp / "compensate.json").write_text(json.dumps(data, indent=2) + "\n")
    return out


def read_run(run_dir: str | Path) -> dict[str, Any]:
    """Read a run folder's report and samples (``task``, ``nominal``, ``plan``).

    Every CSV is checked against the report: its header, ``samples`` rows, finite
    values, and the same times in each file.

    Raises:
        RunFolderError: A file is missing, unreadable or does not match the report; the
            message names the file (and the row).
    """
    d = Path(run_dir)
    missing = [f for f in RUN_FILES if not (d / f).is_file()]
    if missing:
        raise RunFolderError(
            f"{str(d)!r} is not a complete mjplan run folder: missing {missing} (make one with "
            "`mjplan run CONFIG --out DIR`)"
        )
    report = read_report(d)
    n = report["samples"]
    joints = ["t", *report["joints"]]
    values = ["t", *TaskSpace(report["task_space"]).value_names]
    out: dict[str, Any] = {"report": report}
    for name, columns in (("task", values), ("nominal", joints), ("plan", joints)):
        out[name] = read_csv(d / f"{name}.csv", columns=columns, rows=n)[1]
        if not np.array_equal(out[name][:, 0], out["task"][:, 0]):
            raise RunFolderError(
                f"{str(d / (name + '.csv'))!r} has other sample times than task.csv; the run "
                "is damaged (make it again)"
            )
    return out


@dataclass(frozen=True)
class RunData:
    """A run folder read back, with the problem rebuilt from its config.

    Attributes:
        folder: The run folder. report: ``report.json``. problem: The rebuilt problem.
        t: Sample times [s], shape (N,). x: Task values, shape (N, len(value_names)).
        q_nominal: The nominal, shape (N, n). q_plan: The plan, shape (N, n).
        warnings: What differs between the config and the run without changing what is
            drawn (the config's bytes); one line each, for the caller to show.
    """

    folder: Path
    report: dict[str, Any]
    problem: Problem
    t: NDArray[np.float64]
    x: NDArray[np.float64]
    q_nominal: NDArray[np.float64]
    q_plan: NDArray[np.float64]
    warnings: tuple[str, ...] = ()


def load_run(
    run_dir: str | Path, config: str | Path | None = None, *, problem: Problem | None = None
) -> RunData:
    """Read a run folder written by :func:`write_run` and rebuild its problem.

    The rebuilt problem must be the run's: the same robot, joints, task space, period
    and number of samples, and (when the report records it) the same URDF bytes, else
    the figures or the replay would show the run on another robot.

    Args:
        run_dir: The folder.
        config: The config to rebuild the robot from; default the one the report names.
        problem: The problem itself, for a run planned in code without a config file.

    Raises:
        RunFolderError: A file is missing or damaged, or the config cannot be found.
        RunMismatchError: The config (or its URDF) is not the one the run was made from.
    """
    d = Path(run_dir)
    files = read_run(d)
    report = files["report"]
    if problem is not None:
        task, nom, pl = files["task"], files["nominal"], files["plan"]
        warnings = _compare(report, problem, Path("<code>"), d, task)
        return RunData(d, report, problem, nom[:, 0], task[:, 1:], nom[:, 1:], pl[:, 1:], warnings)
    cfg_path = Path(config) if config is not None else None
    if cfg_path is None:
        for cand in (report.get("config_resolved"), report.get("config")):
            if isinstance(cand, str) and cand and Path(cand).is_file():
                cfg_path = Path(cand)
                break
    if cfg_path is None or not cfg_path.is_file():
        named = report.get("config_resolved") or report.get("config")
        raise RunFolderError(
            f"cannot find the config of run {str(d)!r} (report names {short_repr(named)}); "
            "pass it with --config"
        )
    problem = build(load_config(cfg_path))
    task, nom, pl = files["task"], files["nominal"], files["plan"]
    warnings = _compare(report, problem, cfg_path, d, task)
    return RunData(d, report, problem, nom[:, 0], task[:, 1:], nom[:, 1:], pl[:, 1:], warnings)


#: How far the config's task trajectory may lie from the run's ``task.csv`` [m or rad]:
#: the file holds the samples' shortest round-trip digits, so the same trajectory is exact
TASK_MATCH_TOL = 1e-9


_OLDER = (
    "the config file is the one it was made from (config_sha256 matches), so an older "
    "mjplan made it (one that stopped a path without an end at rest up to a period short of "
    "its last via point, a sample fewer): plan it again"
)


def _compare(
    report: dict[str, Any], problem: Problem, cfg: Path, run: Path, task: NDArray[np.float64]
) -> tuple[str, ...]:
    """Refuse a config that does not describe the run; return the lesser differences.

    The run's task samples (``task.csv``) must be the config's task trajectory: a figure or
    replay draws the config's path and via points beside the run's motion.
    """
    robot = problem.robot
    T = problem.settings.period
    samples = sample_count(problem.trajectory.duration, T)
    rows = [
        ("robot", robot.name, report["robot"]),
        ("joints", robot.joint_names, report["joints"]),
        ("task space", problem.task.name, report["task_space"]),
        ("period T", T, report["T"]),
        ("number of samples", samples, report["samples"]),
    ]
    recorded = report.get("model_sha256")
    if recorded is not None:
        rows.append(("URDF (model_sha256)", model_digest(robot), recorded))
    # the same file planned differently now: an older mjplan made the run
    remedy = (
        _OLDER
        if report.get("config_sha256") == config_digest(cfg)
        else "it is not this run's config; pass the right one with --config, or plan it again"
    )
    for what, here, there in rows:
        if here != there:
            raise RunMismatchError(
                f"config {str(cfg)!r} gives {what} {short_repr(here)}, but run {str(run)!r} "
                f"was made with {short_repr(there)}: {remedy}"
            )
    ref = problem.trajectory.sample(task[:, 0]).value
    gap = np.abs(ref - task[:, 1:]).max(axis=1) if ref.shape == task[:, 1:].shape else None
    if gap is None or gap.max() > TASK_MATCH_TOL:
        where = (
            f"{gap.max():.3g} off the run's task samples at t = {task[int(gap.argmax()), 0]:.4f} s"
            if gap is not None
            else f"task values of shape {ref.shape} against the run's {task[:, 1:].shape}"
        )
        raise RunMismatchError(
            f"config {str(cfg)!r} gives another task trajectory (via points, speeds or blends: "
            f"{where}) than run {str(run)!r} was made with: {remedy}"
        )
    if report.get("config_sha256") not in (None, config_digest(cfg)):
        made = report.get("config_resolved")
        if made is not None and made != str(_resolve(cfg)):
            what = f"is not the file run {str(run)!r} was made from ({short_repr(made)})"
        else:
            what = f"has changed since run {str(run)!r} was made"
        return (
            f"config {str(cfg)!r} {what} (config_sha256 differs); robot, period, samples and "
            "the task trajectory match, so the run is drawn with it",
        )
    return ()
