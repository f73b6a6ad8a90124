"""The ``mjplan`` command line: ``run``, ``compensate``, ``plot``, ``replay`` and ``keys``.

Only this module prints. Every argument is checked before anything is planned or
written. An expected failure (bad input, a damaged run folder, a refused or failed write)
is one line ``mjplan: error: ...`` on stderr with exit status 2; an interrupt (Ctrl-C,
SIGTERM) is one line saying what was written, with status 130 or 143. Nothing is left
half-written, and no worker or viewer process outlives the command.
"""

from __future__ import annotations

import argparse
import contextlib
import gc
import importlib.util
import json
import logging
import math
import multiprocessing
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Executor
from pathlib import Path
from types import FrameType
from typing import TYPE_CHECKING, Any

from mjplan.config import json_schema, load_config, reference_table
from mjplan.exceptions import MjplanError

# Each command imports what it runs (the planner, the run folders, the study) when it
# runs: `mjplan --version`, `mjplan keys` and a config's error need none of them.
if TYPE_CHECKING:
    from mjplan.metrics import JerkCost
    from mjplan.planner import PlanResult, Problem
    from mjplan.study import StudyResult


def _path_line(p: Problem) -> list[str]:
    """What the path file became (nothing for via points in the config)."""
    fit = p.trajectory.fit
    if fit is None:
        return []
    line = f"path       {fit.points} rows -> {len(fit.kept)} via points (straight runs merged)"
    if len(fit.reduced):
        line += (
            f"; {len(fit.reduced)} corners too close for the blend radius got smaller blends "
            f"(smallest {min(fit.radii):.3g} m)"
        )
    return [line]


def summary(result: PlanResult) -> str:
    """Return the short summary table of a run."""
    p = result.problem
    nom = result.nominal
    lines = [
        f"robot      {p.robot.name} ({p.robot.nq} joints, tool frame {p.robot.tool_frame!r}, "
        f"task {p.task.name}, r = {p.task.redundancy(p.robot.nq)})",
        f"trajectory {nom.t[-1]:.3f} s, {nom.t.size} samples at T = {p.settings.period:g} s, "
        f"tracking error {nom.tracking_error:.2e} (nominal), "
        f"{result.plan_tracking_error:.2e} (plan) [m or rad]",
        *_path_line(p),
        f"start      {_vector(nom.q_start)} [rad or m]"
        + (
            f"; the nominal could not follow the path from the preferred pose: this is "
            f"start {nom.starts_tried} of those tried (planner.seed picks one)"
            if nom.starts_tried > 1
            else ""
        ),
        f"limits     plan uses {_usage(result)}"
        + (f"; nominal held at a limit on {nom.saturated} samples" if nom.saturated else ""),
        "",
        "jerk of the joints on the written samples: |q'''|_Q is the Q-weighted norm of the",
        "five-point jerk of each sample [rad/s^3; m/s^3 for a prismatic joint]",
        f"{'':10s} {'integral |q' + J3 + '|_Q':>22s} {'integral |q' + J3 + '|_Q^2':>24s} "
        f"{'peak |q' + J3 + '|_Q':>16s}",
        f"{'':10s} {'[rad/s^2]':>22s} {'[rad^2/s^5]':>24s} {'[rad/s^3]':>16s}",
        _cost_row("nominal", result.nominal_cost),
    ]
    if result.window_results:
        nc, pc = result.nominal_cost, result.plan_cost
        lines.append(_cost_row("optimized", pc, nc))
        minimized = {"squared": "the squared integral", "norm": "the integral (the thesis's)"}
        lines.append(
            f"the optimizer minimized {minimized[p.optimizer.objective]} (optimizer.objective: "
            f"{p.optimizer.objective}); the other measure may rise where it spreads the jerk"
        )
    lines += [
        "",
        f"high-jerk windows, where |q{J3}|_Q passes {p.threshold:g} (optimizer.threshold), "
        f"widened by {p.lead:g} s (optimizer.lead): {len(result.windows)}",
    ]
    if result.windows:
        lines.append(
            f"   #  from .. to [s]     integral |q{J3}|_Q [rad/s^2]   integral |q{J3}|_Q^2 "
            "[rad^2/s^5]   z joints   mesh iterations   solve [s]   status"
        )
        lines.append(f"{'':24s}nominal  optimized         nominal   optimized")
    for i, w in enumerate(result.windows):
        before = result.window_costs[i][0] if i < len(result.window_costs) else w.nominal
        line = f"  {i:2d}  {w.t0:7.3f} .. {w.tf:7.3f}  {before.cost:9.1f}"
        if i < len(result.window_results):
            res = result.window_results[i]
            after = result.window_costs[i][1]
            line += (
                f" {after.cost:10.1f}  {before.squared:14.4g} {after.squared:11.4g}   "
                f"{','.join(res.z_joints)}  {len(res.iterations)}  {res.solve_s:6.2f}  "
                f"{res.status}"
            )
        lines.append(line)
    if result.window_results:
        lines.append(
            "(z joints: the r joints the optimizer moves freely, the others close the task; "
            "mesh iterations: passes of the hp mesh, Algorithm 3.1)"
        )
    lines.append("")
    tm = result.timings
    lines.append(
        f"time       nominal {tm['nominal_s']:.3f} s, optimizer {tm['optimize_s']:.3f} s, "
        f"total {tm['total_s']:.3f} s (compiled kernels loaded in {tm['kernels_s']:.3f} s)"
    )
    return "\n".join(lines)


J3 = "'''"  # the jerk's three primes, for the summary's labels


def _cost_row(label: str, c: JerkCost, ref: JerkCost | None = None) -> str:
    """One row of the summary's cost table, with the change against ``ref``."""

    def cell(value: float, base: float | None, width: int, fmt: str) -> str:
        text = format(value, fmt)
        if base is not None and base > 0:
            text += f" ({100 * (value / base - 1):+.1f}%)"
        return f"{text:>{width}s}"

    return (
        f"{label:10s} {cell(c.cost, ref.cost if ref else None, 22, '.1f')} "
        f"{cell(c.squared, ref.squared if ref else None, 24, '.4g')} "
        f"{cell(c.peak, ref.peak if ref else None, 16, '.1f')}"
    )


def _vector(q: object) -> str:
    return "(" + ", ".join(f"{v:.4g}" for v in list(q)) + ")"  # type: ignore[call-overload]


def _usage(result: PlanResult) -> str:
    """The largest fraction of each kind of limit the plan uses, and the joint using it."""
    parts = []
    for kind, worst in result.usage_plan.worst.items():
        if worst is None:
            parts.append(f"{kind} -")
        else:
            parts.append(f"{kind} {100 * worst.ratio:.0f}% ({worst.name})")
    return ", ".join(parts)


def _progress(label: str, quiet: bool) -> Callable[[int, int], None] | None:
    """A progress line on stderr, only when it is a terminal and not ``--quiet``."""
    if quiet or not sys.stderr.isatty():
        return None

    def progress(done: int, total: int) -> None:
        print(f"\r{label}: {done}/{total}", end="", file=sys.stderr, flush=True)
        if done == total:
            print(file=sys.stderr)

    return progress


class Terminated(BaseException):
    """SIGTERM, raised in the main thread so that every ``finally`` runs (pool, viewer)."""


def _say(message: str) -> None:
    print(f"mjplan: {message}", file=sys.stderr)


def _check_viz(module: str, what: str) -> None:
    if importlib.util.find_spec(module) is None:
        raise MjplanError(f"{what} needs {module}: pip install 'mjplan[viz]'")


def _run(args: argparse.Namespace, written: list[str]) -> int:
    cfg = load_config(args.config)  # a config's error comes before the planner is imported
    from mjplan.io import check_run_target, write_run
    from mjplan.planner import build, plan

    problem = build(cfg)
    target = check_run_target(args.out, args.config, force=args.force)
    if args.plots:
        _check_viz("matplotlib", "--plots")
    progress = _progress("optimizing windows", args.quiet)
    result = plan(
        problem,
        optimize=not args.nominal_only,
        progress=progress,
        notice=None if args.quiet else _say,
    )
    out = write_run(args.out, result, config_path=str(Path(args.config)), force=args.force)
    written.append(f"the run in {str(out)!r}")
    if target.notice is not None:
        _say(target.notice)
    if not args.quiet:
        print(summary(result))
        print(f"\nwrote {out}/task.csv, nominal.csv, plan.csv, report.json")
    if args.plots:
        _plot_folder(out, args.config, args.quiet, written)
    return 0


def _plot_folder(folder: Path, config: str | None, quiet: bool, written: list[str]) -> None:
    from mjplan.io import check_replaceable, load_run

    _check_viz("matplotlib", "mjplan plot")
    run = load_run(folder, config)
    for warning in run.warnings:
        _say(f"warning: {warning}")
    check_replaceable(run.folder / "figures", "figures")  # before drawing, not after
    from mjplan.viz.figures import write_figures  # matplotlib: only when asked for

    files = write_figures(run)
    written.append(f"the figures in {str(files[0].parent)!r}")
    if not quiet:
        print(f"wrote {len(files)} figures to {files[0].parent}")


def _plot(args: argparse.Namespace, written: list[str]) -> int:
    _plot_folder(Path(args.dir), args.config, args.quiet, written)
    return 0


def _replay(args: argparse.Namespace, written: list[str]) -> int:
    _check_viz("meshcat", "mjplan replay")
    from mjplan.io import load_run
    from mjplan.viz import replay  # meshcat: only when asked for

    html = replay.check_html_target(args.html, force=args.force) if args.html else None
    run = load_run(args.dir, args.config)
    for warning in run.warnings:
        _say(f"warning: {warning}")
    if html is not None:
        out = replay.write_html(
            run, html, show_nominal=not args.no_nominal, fps=args.fps, force=args.force
        )
        written.append(f"{str(out)!r}")
        print(f"wrote {out} (open it in a browser; add #t=SECONDS to its address to pause there)")
        return 0
    viewer = replay.new_viewer(args.host)
    try:
        scene = replay.build_scene(
            run, viewer=viewer, show_nominal=not args.no_nominal, fps=args.fps
        )
        print(f"meshcat viewer: {viewer.url()}", flush=True)
        print(
            f"playing {scene.duration:.2f} s of motion ({scene.frames} frames); Ctrl-C to stop",
            flush=True,
        )
        if not args.no_browser:
            viewer.open()
        while True:  # until Ctrl-C or SIGTERM (main returns 0 for those here)
            time.sleep(3600)
    finally:
        replay.close_viewer(viewer)


def compensation_summary(study: StudyResult) -> str:
    """Return the table of a compensation study (Tables 6.2 and 6.3)."""
    g = study.gains
    nom, opt = study.undisturbed
    lines = [
        f"gains      K_xp {g.task[0]:.4g}  K_xv {g.task[1]:.4g}  K_xa {g.task[2]:.4g}  "
        f"K_v {g.self_motion[0]:.4g}  K_a {g.self_motion[1]:.4g}",
        "",
        f"{'':12s} {'nominal':>9s} {'optimized':>10s} {'improvement':>12s} {'max error':>10s}",
        f"{'undisturbed':12s} {nom.cost:9.1f} {opt.cost:10.1f} "
        f"{100 * study.undisturbed_improvement:11.1f}%",
    ]
    for r in study.runs:
        err = max(r.nominal.max_error, r.optimized.max_error)
        lines.append(
            f"{'run ' + str(r.index):12s} {r.nominal.cost.cost:9.1f} {r.optimized.cost.cost:10.1f} "
            f"{100 * r.improvement:11.1f}% {err:10.2e}"
        )
    return "\n".join(lines)


def _compensate(args: argparse.Namespace, written: list[str]) -> int:
    cfg = load_config(args.config)  # a config's error comes before the planner is imported
    from mjplan.io import (
        RunFolderError,
        check_replaceable,
        check_run_target,
        model_digest,
        read_run,
        write_compensation,
        write_run,
    )
    from mjplan.planner import build, plan, sample_count
    from mjplan.study import command_usage, command_violations, compensation_study

    problem = build(cfg)
    if problem.compensation is None:  # build always sets it; a Problem made in code may not
        raise MjplanError("the problem has no compensator settings")
    T = problem.settings.period
    problem.compensation.check(T, sample_count(problem.trajectory.duration, T))
    target = check_run_target(args.out, args.config, force=args.force)
    out = target.path
    had_study = (out / "compensate").is_dir()
    check_replaceable(out / "compensate", "compensate")
    run = None
    notice = target.notice
    if target.previous == "same" and target.report is not None:
        # reuse a plan only when it was made from these config bytes and this URDF
        recorded = target.report.get("model_sha256")
        nominal_only = target.report.get("nominal_only")
        if nominal_only is not False:
            # a --nominal-only run's plan is the nominal: the study compares two plans
            why = "without the optimizer" if nominal_only else "it records no nominal_only"
            notice = f"replaced the run in {str(out)!r} (made from the same config, but {why})"
        elif recorded is not None and recorded == model_digest(problem.robot):
            try:
                run = read_run(out)
            except RunFolderError as e:
                notice = f"replaced the run in {str(out)!r} (damaged: {e})"
        else:
            why = "its URDF has changed since" if recorded else "it records no URDF digest"
            notice = f"replaced the run in {str(out)!r} (made from the same config, but {why})"
    reused = run is not None
    if run is None:
        result = plan(
            problem,
            progress=_progress("optimizing windows", args.quiet),
            notice=None if args.quiet else _say,
        )
        write_run(out, result, config_path=str(Path(args.config)), force=args.force)
        written.append(f"the run in {str(out)!r}")
        if notice is not None:
            _say(notice)
        run = read_run(out)
    progress = _progress("compensating runs", args.quiet)
    with _executor(args.scheduler) as (executor, _):
        study = compensation_study(
            problem.robot,
            problem.task,
            problem.settings.period,
            problem.settings.Q,
            run["nominal"][:, 1:],
            run["plan"][:, 1:],
            problem.compensation,
            runs=args.runs,
            seed=args.seed,
            x_task=run["task"][:, 1:],
            progress=progress,
            executor=executor,
        )
    limits = problem.settings.limits_of(problem.robot)
    usage = command_usage(study, limits)
    folder = write_compensation(
        out,
        study,
        run["nominal"][:, 0],
        problem.robot.joint_names,
        problem.task.name,
        config_path=str(Path(args.config)),
        robot=problem.robot,
        usage=usage,
    )
    written.append(f"the study in {str(folder)!r}")
    passed = command_violations(usage)
    if passed:  # one line: a study of many runs said it for each
        (index, plan_name), v = max(passed, key=lambda p: p[1].ratio)
        units = limits.units(v.kind, v.joint)
        # a position limit is the bound passed (signed); a rate limit, a magnitude
        bound = v.limit if v.kind == "position" else abs(v.limit)
        count = len({key for key, _ in passed})
        _say(
            f"warning: {count} of the {len(usage)} commanded motions ({len(study.runs)} runs, "
            f"each plan) pass a joint limit, the worst run {index}'s {plan_name}: {v.name}'s "
            f"{v.kind} limit {bound:.6g} {units} at t = {v.index * T:.4f} s, {v.value:.6g} "
            f"{units} (the compensator's correction is not held inside the limits; "
            "compensate.json lists each under summary.outside_limits)"
        )
    if had_study and reused:  # a replaced run took its old study with it
        _say(f"replaced the study in {str(folder)!r}")
    if not args.quiet:
        print(f"plan {'reused from' if reused else 'written to'} {out}")
        print(compensation_summary(study))
        print(f"\nwrote {folder}/compensate.json and {2 * args.runs} run CSVs")
    return 0


# ---------------------------------------------------------------------------- arguments
def _whole(low: int, high: int | None = None) -> Callable[[str], int]:
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            value = low - 1
        if value < low or (high is not None and value > high):
            span = f"from {low} to {high}" if high is not None else f">= {low}"
            raise argparse.ArgumentTypeError(f"{text[:40]!r} is not a whole number {span}")
        return value

    return parse


def _fps(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and 1.0 <= value <= 240.0):
        raise argparse.ArgumentTypeError(f"{text[:40]!r} is not a frame rate from 1 to 240")
    return value


def _nonempty(what: str) -> Callable[[str], str]:
    def parse(text: str) -> str:
        if not text.strip():
            raise argparse.ArgumentTypeError(f"an empty {what} is not a path")
        return text

    return parse


def _host(text: str) -> str:
    if not text.strip() or ":" in text or any(c.isspace() for c in text):
        raise argparse.ArgumentTypeError(
            f"{text[:60]!r} is not a host name or IPv4 address (meshcat's server does not "
            "take IPv6 addresses)"
        )
    return text


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line, like mjplan's others.

    Options are spelled out: argparse's abbreviations took ``--ou`` for ``--out``, which
    a later option of that prefix would change into an error or another option.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("allow_abbrev", False)
        super().__init__(*args, **kwargs)
        self._commands: dict[str, _Parser] = {}

    def parse(self, args: Sequence[str] | None) -> argparse.Namespace:
        """Parse, with what a command does not take named by that command's parser."""
        words = list(sys.argv[1:] if args is None else args)
        parsed, extra = self.parse_known_args(words)
        if extra:
            # the command's, if they come after its name; mjplan's, if before (--x keys)
            name = getattr(parsed, "command", None)
            after = words[words.index(name) + 1 :] if name in words else []
            command = self._commands.get(name or "", self)
            owner = command if all(x in after for x in extra) else self
            owner.error(f"unrecognized arguments: {' '.join(extra)}")
        return parsed

    def command(self, sub: Any, name: str, **kwargs: Any) -> _Parser:
        """Add the subcommand ``name`` (``sub``: this parser's subparsers)."""
        parser: _Parser = sub.add_parser(name, **kwargs)
        self._commands[name] = parser
        return parser

    def error(self, message: str) -> Any:  # argparse's signature returns NoReturn
        command = self.prog.removeprefix("mjplan").strip()
        where = f"{command}: " if command else ""
        self.exit(2, f"mjplan: error: {where}{message} (see {self.prog} --help)\n")


def _parser() -> _Parser:
    parser = _Parser(
        prog="mjplan",
        description="Minimum-jerk joint motion for redundant robots on a task trajectory.",
    )
    from mjplan import __version__

    parser.add_argument("--version", action="version", version=f"mjplan {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    force_help = "replace a run of another config (or a damaged run) in --out"
    out = _nonempty("--out")
    run = parser.command(sub, "run", help="plan a configured run and write its outputs")
    run.add_argument("config", help="run configuration (YAML)")
    run.add_argument(
        "--out", required=True, type=out, help="output folder (replaced when complete)"
    )
    run.add_argument("--force", action="store_true", help=force_help)
    run.add_argument("--quiet", action="store_true", help="print nothing on success")
    run.add_argument("--nominal-only", action="store_true", help="skip the segment optimizer")
    run.add_argument(
        "--plots", action="store_true", help="also draw the figures (DIR/figures; needs matplotlib)"
    )
    comp = parser.command(
        sub, "compensate", help="run the plans through the compensator on disturbed robots"
    )
    comp.add_argument("config", help="run configuration (YAML)")
    comp.add_argument("--out", required=True, type=out, help="run folder (a plan there is reused)")
    comp.add_argument("--force", action="store_true", help=force_help)
    comp.add_argument(
        "--runs", type=_whole(1, 1000), default=5, help="disturbed robots, 1 to 1000 (default 5)"
    )
    comp.add_argument(
        "--seed", type=_whole(0), default=0, help="seed of the disturbances, >= 0 (default 0)"
    )
    comp.add_argument("--quiet", action="store_true", help="print nothing on success")
    plot_p = parser.command(sub, "plot", help="draw the figures of a run into DIR/figures")
    plot_p.add_argument("dir", help="a run folder written by `mjplan run`")
    plot_p.add_argument("--config", help="the run's config (default: the one it names)")
    plot_p.add_argument("--quiet", action="store_true", help="print nothing on success")
    rep = parser.command(sub, "replay", help="replay a run in meshcat, or write it as HTML")
    rep.add_argument("dir", help="a run folder written by `mjplan run`")
    rep.add_argument(
        "--html", type=_nonempty("--html"), help="write a standalone HTML replay to this file"
    )
    rep.add_argument(
        "--force", action="store_true", help="replace an --html file mjplan did not write"
    )
    rep.add_argument("--no-nominal", action="store_true", help="show the plan only")
    rep.add_argument(
        "--fps", type=_fps, default=30.0, help="animation frames per second, 1-240 (default 30)"
    )
    rep.add_argument("--config", help="the run's config (default: the one it names)")
    rep.add_argument("--no-browser", action="store_true", help="print the URL, open nothing")
    rep.add_argument(
        "--host",
        type=_host,
        default="127.0.0.1",
        help="address the live viewer listens on (default 127.0.0.1; 0.0.0.0: every interface)",
    )
    bat = parser.command(sub, "batch", help="plan many configs, one job each, on Dask or here")
    bat.add_argument("configs", nargs="+", help="config files, or folders of *.yaml")
    bat.add_argument("--out", required=True, type=out, help="folder of the runs and batch.json")
    bat.add_argument("--force", action="store_true", help=force_help)
    bat.add_argument(
        "--no-resume", action="store_true", help="plan again jobs whose run is up to date"
    )
    bat.add_argument("--nominal-only", action="store_true", help="skip the segment optimizer")
    bat.add_argument("--quiet", action="store_true", help="print nothing on success")
    for p in (bat, comp):
        p.add_argument(
            "--scheduler",
            type=_scheduler,
            default="local",
            help="where jobs run: `local` (a Dask LocalCluster sized to this machine; the "
            "default, or the cluster DASK_SCHEDULER_ADDRESS names), `none` (one after another "
            "in this process), or a scheduler's address tcp://HOST:PORT",
        )
    parser.command(sub, "keys", help="print the reference of every configuration key")
    parser.command(sub, "schema", help="print the JSON Schema of a config (for editors)")
    return parser


def _scheduler(text: str) -> str:
    if text in ("local", "none") or text.startswith(("tcp://", "tls://", "inproc://")):
        return text
    raise argparse.ArgumentTypeError(
        f"{text!r} is not `local`, `none` or a scheduler address like tcp://HOST:PORT"
    )


@contextlib.contextmanager
def _executor(spec: str) -> Iterator[tuple[Executor | None, str]]:
    """A Dask executor for ``--scheduler`` (Dask imported only here), or None for `none`."""
    if spec == "none":
        yield None, "this process"
        return
    try:
        from distributed import Client, LocalCluster
    except ImportError as e:  # pragma: no cover - distributed is a dependency
        raise MjplanError("--scheduler needs Dask: pip install distributed") from e
    address = spec if spec != "local" else os.environ.get("DASK_SCHEDULER_ADDRESS")
    if address:
        try:
            client = Client(address, timeout="10s")
        except OSError as e:
            raise MjplanError(f"cannot reach the Dask scheduler at {address!r}: {e}") from e
        with client:
            n = len(client.scheduler_info().get("workers", {}))
            yield client.get_executor(), f"the Dask cluster at {address} ({n} workers)"
        return
    n = os.cpu_count() or 1
    with (
        LocalCluster(
            n_workers=n,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            silence_logs=logging.ERROR,
        ) as cluster,
        Client(cluster) as client,
    ):
        yield client.get_executor(), f"a Dask LocalCluster of {n} workers"


def _batch(args: argparse.Namespace, written: list[str]) -> int:
    from mjplan.batch import collect_configs, run_batch, summary_table

    configs = collect_configs(args.configs)
    with _executor(args.scheduler) as (executor, where):
        result = run_batch(
            configs,
            args.out,
            executor=executor,
            where=where,
            optimize=not args.nominal_only,
            force=args.force,
            resume=not args.no_resume,
            progress=_progress("planning configs", args.quiet),
        )
    written.append(str(result.folder / "batch.json"))
    if not args.quiet:
        print(summary_table(result))
        print(f"\nwrote {result.folder}/batch.json and a run folder per planned job")
    return 0 if all(j.status != "failed" for j in result.jobs) else 1


#: Seconds a first Ctrl-C or SIGTERM leaves for cleaning up before the process ends anyway.
_GRACE_S = 3.0


class _Interrupts:
    """Ctrl-C and SIGTERM while a command runs (installed from the main thread only).

    A signal raises :class:`KeyboardInterrupt` or :class:`Terminated` in the main thread,
    so that every ``finally`` on the way out runs: the pool's workers are stopped, the
    viewer's server too, a half-written temporary folder is removed. Python drops an
    exception raised inside a callback that C code calls (``os.fork`` runs some while
    the pool starts its workers), and the command would then go on; so the first signal
    also starts a timer, and when it runs out (or at a second signal) the process kills
    its children and ends with the one line it would have printed.

    The timer stays armed after a signal until the process ends, since ending can hang
    too (a pool's threads joined at exit); it is cancelled when the signal was the
    expected way to stop (a live replay).

    Attributes:
        signum: The signal received, or None.
        reported: The line for it was printed.
        expected: The signal was the way to stop the command, not an interruption.
    """

    def __init__(self, written: list[str]) -> None:
        self.written = written
        self.signum: int | None = None
        self.reported = False
        self.expected = False
        self._timer: threading.Timer | None = None
        self._previous: dict[int, Any] = {}

    def __enter__(self) -> _Interrupts:
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                # a signal the caller ignores (nohup, a shell's background job) stays so
                if signal.getsignal(sig) is not signal.SIG_IGN:
                    self._previous[sig] = signal.signal(sig, self._handle)
        return self

    def __exit__(self, *exc: object) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        if self._timer is not None and self.expected:
            self._timer.cancel()

    def report(self, e: BaseException | None) -> int:
        """Print the line for the signal that raised ``e`` (None: the one received).

        Returns:
            The exit status, 128 + the signal.
        """
        if self.signum is None:  # raised by Python's own handler, not this one's
            self.signum = signal.SIGTERM if isinstance(e, Terminated) else signal.SIGINT
        _say(self.message())
        self.reported = True
        return 128 + self.signum

    def message(self) -> str:
        """The line for the signal received."""
        end = " (terminated)" if self.signum == signal.SIGTERM else ""
        return f"error: {_interrupted(self.written)}{end}"

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        if self.signum is not None:
            self._exit_now()
        self.signum = signum
        self._timer = threading.Timer(_GRACE_S, self._exit_now)
        self._timer.daemon = True
        self._timer.start()
        raise Terminated if signum == signal.SIGTERM else KeyboardInterrupt

    def _exit_now(self) -> None:
        for child in multiprocessing.active_children():  # the pool's workers
            child.kill()
        if not self.reported:
            _say(self.message())
        with contextlib.suppress(Exception):
            sys.stderr.flush()
        os._exit(128 + (self.signum or signal.SIGTERM))


def _one_line(text: str, limit: int = 2000) -> str:
    line = " ".join(text.split())
    return line if len(line) <= limit else line[: limit - 3] + "..."


def _interrupted(written: list[str]) -> str:
    if not written:
        return "interrupted; nothing was written"
    return f"interrupted; wrote {' and '.join(written)}, nothing after"


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``mjplan`` command.

    Returns:
        0 on success, 2 on an error (one line on stderr), 130 after Ctrl-C, 143 after
        SIGTERM.
    """
    written: list[str] = []
    commands: dict[str, Callable[[argparse.Namespace, list[str]], int]] = {
        "run": _run,
        "compensate": _compensate,
        "plot": _plot,
        "replay": _replay,
        "batch": _batch,
    }
    args: argparse.Namespace | None = None
    with _Interrupts(written) as interrupts:
        try:
            args = _parser().parse(argv)
            if args.command == "keys":
                print(reference_table())
                return 0
            if args.command == "schema":
                print(json.dumps(json_schema(), indent=2))
                return 0
            code = commands[args.command](args, written)
        except SystemExit as e:  # a bad argument (one line already printed), or --help
            return e.code if isinstance(e.code, int) else 2
        except MjplanError as e:
            _say(f"error: {_one_line(str(e))}")
            return 2
        except OSError as e:  # the library wraps its writes; this is the edge's last net
            reason = e.strerror or str(e)
            _say(f"error: {_one_line(reason + (f' ({e.filename})' if e.filename else ''))}")
            return 2
        except (KeyboardInterrupt, Terminated) as e:
            if args is not None and args.command == "replay" and not args.html:
                interrupts.expected = True
                return 0  # the way to stop a live replay: not an error
            return interrupts.report(e)
        if interrupts.signum is None:
            return code
        # Python dropped the exception (raised in a callback C code called) and the
        # command finished: say so all the same, and what was written
        return interrupts.report(None)


def console() -> None:
    """The ``mjplan`` command: :func:`main`, then exit with its status.

    The objects left at exit are frozen out of the collector first: the interpreter's
    last collections would walk numba's hundred thousand objects (0.2 s) to free memory
    the process hands back to the system anyway. Files are closed by then (every output
    is written and moved into place inside :func:`main`).
    """
    code = main()
    gc.freeze()
    sys.exit(code)


if __name__ == "__main__":  # pragma: no cover
    console()
