"""Batches of plans: one job per config, on any executor (a Dask cluster, or this process).

A cell programmer plans a library of paths; a study needs many disturbed robots. Each job
is built on the client (config, URDFs and path files are read here, so workers need only
mjplan installed: the :class:`~mjplan.planner.Problem` travels with the job, robot models
included), planned wherever the executor runs it, and its run folder is written on the
client as soon as it returns. Jobs that fail do not stop the others; a job whose folder
already holds a complete run of the same config and model digests is skipped (resume).

Nothing here imports Dask: the caller passes any ``concurrent.futures.Executor`` (a Dask
client's ``get_executor()`` is one) or none, for the jobs one after another in this
process. The run files are the same either way, byte for byte: a batch leaves the
volatile timings out of ``report.json`` and records each job's time in ``batch.json``.
"""

from __future__ import annotations

import dataclasses
import json
import os
import tempfile
import time
from collections.abc import Callable, Sequence
from concurrent.futures import Executor, Future, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mjplan.config import load_config
from mjplan.exceptions import MjplanError
from mjplan.io import (
    OutputError,
    _umask,
    check_batch_target,
    check_run_target,
    config_digest,
    model_digest,
    read_report,
    write_run,
)
from mjplan.planner import PlanResult, Problem, build, plan, sample_count

FORMAT_VERSION = 1


class BatchError(MjplanError):
    """A batch that cannot start: no configs, or two with the same run name."""


@dataclass
class JobOutcome:
    """What became of one config of a batch.

    Attributes:
        name: The run's name (its folder under the batch's output folder).
        config: The config file.
        status: ``planned``, ``up to date`` (a complete run of the same config and model
            was already there) or ``failed``.
        error: The one-line reason a job failed, or None.
        time_s: Wall time of the job's plan [s], or None.
        numbers: Headline numbers of the plan (costs, peaks, windows), or None.
    """

    name: str
    config: Path
    status: str = "failed"
    error: str | None = None
    time_s: float | None = None
    numbers: dict[str, Any] | None = None

    def as_dict(self) -> dict[str, Any]:
        """The job's entry of ``batch.json``."""
        return {
            "name": self.name,
            "config": str(self.config),
            "status": self.status,
            "error": self.error,
            "time_s": self.time_s,
            **(self.numbers or {}),
        }


@dataclass
class BatchResult:
    """A whole batch.

    Attributes:
        folder: The output folder.
        jobs: One outcome per config, in the order given.
        wall_s: Wall time of the batch [s].
        where: Where the jobs ran (``this process`` or the executor's description).
    """

    folder: Path
    jobs: list[JobOutcome] = field(default_factory=list)
    wall_s: float = 0.0
    where: str = "this process"

    def as_dict(self) -> dict[str, Any]:
        """``batch.json``."""
        counts = {s: sum(j.status == s for j in self.jobs) for s in ("planned", "up to date")}
        return {
            "format_version": FORMAT_VERSION,
            "where": self.where,
            "wall_s": self.wall_s,
            "jobs": [j.as_dict() for j in self.jobs],
            "summary": {
                "jobs": len(self.jobs),
                "planned": counts["planned"],
                "up_to_date": counts["up to date"],
                "failed": sum(j.status == "failed" for j in self.jobs),
            },
        }


def collect_configs(paths: Sequence[str | Path]) -> list[Path]:
    """The config files named: files as given, folders by their ``*.yaml`` (sorted).

    Raises:
        BatchError: A path that is neither, or no config at all.
    """
    out: list[Path] = []
    for p in map(Path, paths):
        if p.is_dir():
            out.extend(sorted(p.glob("*.yaml")) + sorted(p.glob("*.yml")))
        elif p.is_file():
            out.append(p)
        else:
            raise BatchError(f"{str(p)!r} is neither a config file nor a folder of them")
    if not out:
        raise BatchError(f"no config files (*.yaml) in {[str(p) for p in paths]}")
    return out


def _numbers(result: PlanResult) -> dict[str, Any]:
    return {
        "samples": int(result.nominal.t.size),
        "nominal_cost": result.nominal_cost.cost,
        "optimized_cost": result.plan_cost.cost,
        "nominal_peak": result.nominal_cost.peak,
        "optimized_peak": result.plan_cost.peak,
        "windows": len(result.windows),
        "tracking_error": result.plan_tracking_error,
    }


def plan_job(problem: Problem, optimize: bool = True) -> tuple[PlanResult, float]:
    """Plan one job (on a worker): the plan and its wall time [s]."""
    start = time.perf_counter()
    return plan(problem, optimize=optimize), time.perf_counter() - start


def _up_to_date(folder: Path, config: Path, problem: Problem, optimize: bool) -> bool:
    """Whether ``folder`` holds a complete run of this config and model, planned as asked.

    A run made with ``optimize`` False (its plan the nominal) does not stand in for an
    optimized one, nor the other way round; nor does a run whose samples this config no
    longer gives (an older mjplan stopped a path without an end at rest up to a period
    short of its last via point, a sample fewer).
    """
    try:
        report = read_report(folder)
    except (MjplanError, OSError, ValueError):
        return False
    T = problem.settings.period
    return bool(
        report.get("config_sha256") == config_digest(config)
        and report.get("model_sha256") == model_digest(problem.robot)
        and report.get("nominal_only") is (not optimize)
        and report.get("T") == T
        and report.get("samples") == sample_count(problem.trajectory.duration, T)
    )


def run_batch(
    configs: Sequence[Path],
    out_dir: str | Path,
    *,
    executor: Executor | None = None,
    where: str = "this process",
    optimize: bool = True,
    force: bool = False,
    resume: bool = True,
    progress: Callable[[int, int], None] | None = None,
) -> BatchResult:
    """Plan every config; write ``OUT/<name>/`` for each and ``OUT/batch.json``.

    Args:
        configs: The config files.
        out_dir: The batch's output folder (created; it holds one run folder per job).
        executor: Where the jobs run (default: one after another in this process). With an
            executor, each job's own window pool is switched off, since the jobs already
            fill the cores.
        where: How ``batch.json`` names where the jobs ran.
        optimize: Run the segment optimizer (else the plans are the nominals).
        force: Replace runs of other configs in the jobs' folders.
        resume: Skip jobs whose folder holds a complete run of the same config and model,
            made with the optimizer or without it as ``optimize`` asks.
        progress: Called as ``progress(done, total)`` after each job.

    Raises:
        BatchError: Two configs with the same run name.
    """
    start = time.perf_counter()
    out = Path(out_dir)
    paths = [Path(c) for c in configs]
    jobs: list[JobOutcome] = []
    problems: dict[int, Problem] = {}
    for path in paths:
        job = JobOutcome(name=path.stem, config=path)
        try:
            cfg = load_config(path)
            job.name = cfg.run_name
            problem = build(cfg)
            if executor is not None:
                problem = dataclasses.replace(problem, workers=1)
            problems[len(jobs)] = problem
        except MjplanError as e:
            job.error = _one_line(e)
        jobs.append(job)
    names = [j.name for j in jobs]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise BatchError(
            f"run names {twice} are used by more than one config; give each config its own "
            "`name` (the name is the run's folder)"
        )
    out = check_batch_target(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise OutputError(f"cannot write batch folder {str(out)!r}: {e.strerror or e}") from e
    for i in problems:
        # refused now, not after its plan: a job folder the run could not replace
        try:
            check_run_target(out / jobs[i].name, jobs[i].config, force=force)
        except OutputError as e:
            jobs[i].error = _one_line(e)
    problems = {i: p for i, p in problems.items() if jobs[i].error is None}
    todo: list[int] = []
    for i, problem in problems.items():
        if resume and _up_to_date(out / jobs[i].name, jobs[i].config, problem, optimize):
            jobs[i].status = "up to date"
        else:
            todo.append(i)
    done = len(jobs) - len(todo)
    if progress is not None:
        progress(done, len(jobs))

    def finish(i: int, fut: Future[tuple[PlanResult, float]]) -> None:
        job = jobs[i]
        try:
            result, seconds = fut.result()
            write_run(out / job.name, result, str(job.config), force=force, timings=False)
            job.status, job.time_s, job.numbers = "planned", seconds, _numbers(result)
        except MjplanError as e:
            job.error = _one_line(e)
        except Exception as e:  # a job's failure must not stop the batch
            job.error = _one_line(e, f"{type(e).__name__}: ")

    if executor is None:
        for i in todo:
            fut: Future[tuple[PlanResult, float]] = Future()
            try:
                fut.set_result(plan_job(problems[i], optimize))
            except Exception as e:  # recorded by finish
                fut.set_exception(e)
            finish(i, fut)
            done += 1
            if progress is not None:
                progress(done, len(jobs))
    else:
        futures = {executor.submit(plan_job, problems[i], optimize): i for i in todo}
        for f in as_completed(futures):
            finish(futures[f], f)
            done += 1
            if progress is not None:
                progress(done, len(jobs))
    result = BatchResult(out, jobs, time.perf_counter() - start, where)
    _write_json(out / "batch.json", result.as_dict())
    return result


def _one_line(e: BaseException, prefix: str = "") -> str:
    text = " ".join(str(e).split())
    return prefix + (text if len(text) <= 400 else text[:397] + "...")


def _write_json(path: Path, data: dict[str, Any]) -> None:
    """Write a JSON file whole or not at all (a temporary file moved into place)."""
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        os.fchmod(fd, 0o666 & ~_umask())  # the user's umask, not mkstemp's 0600
        with os.fdopen(fd, "w") as f:
            f.write(json.dumps(data, indent=2) + "\n")
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def summary_table(result: BatchResult) -> str:
    """The batch's table: one line per job."""
    lines = [
        f"{'run':24s} {'status':11s} {'time [s]':>9s} {'nominal':>10s} {'optimized':>10s}  error",
    ]
    for j in result.jobs:
        nums = j.numbers or {}
        t = f"{j.time_s:9.2f}" if j.time_s is not None else f"{'':9s}"
        nc = f"{nums['nominal_cost']:10.1f}" if nums else f"{'':10s}"
        oc = f"{nums['optimized_cost']:10.1f}" if nums else f"{'':10s}"
        lines.append(f"{j.name[:24]:24s} {j.status:11s} {t} {nc} {oc}  {j.error or ''}")
    s = result.as_dict()["summary"]
    lines.append(
        f"\n{s['jobs']} jobs: {s['planned']} planned, {s['up_to_date']} up to date, "
        f"{s['failed']} failed, in {result.wall_s:.1f} s on {result.where}"
    )
    return "\n".join(lines)
