"""The ``mjplan`` command line: ``run``, ``compensate``, ``plot``, ``replay`` and ``keys``.

Only this module prints. Errors from mjplan are reported as one line on stderr with exit
status 2; nothing is left half-written.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from mjplan.config import load_config, reference_table
from mjplan.exceptions import MjplanError
from mjplan.io import config_digest, load_run, read_run, write_compensation, write_run
from mjplan.planner import PlanResult, build, plan
from mjplan.study import StudyResult, compensation_study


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
        f"start      {_vector(nom.q_start)} [rad or m]",
        f"limits     plan uses {_usage(result)}"
        + (f"; nominal held at a limit on {nom.saturated} samples" if nom.saturated else ""),
        "",
        f"{'':10s} {'cost':>12s} {'peak':>12s}",
        f"{'nominal':10s} {result.nominal_cost.cost:12.1f} {result.nominal_cost.peak:12.1f}",
    ]
    if result.window_results:
        nc, pc = result.nominal_cost, result.plan_cost
        lines.append(f"{'optimized':10s} {pc.cost:12.1f} {pc.peak:12.1f}")
        lines.append(
            f"{'removed':10s} {100 * (1 - pc.cost / nc.cost):11.1f}% "
            f"{100 * (1 - pc.peak / nc.peak):11.1f}%   (objective {p.optimizer.objective})"
        )
    lines += [
        "",
        f"high-jerk windows (threshold {p.threshold:g}, lead {p.lead:g} s): {len(result.windows)}",
    ]
    for i, w in enumerate(result.windows):
        line = f"  {i:2d}  t = {w.t0:7.3f} .. {w.tf:7.3f} s   nominal {w.nominal.cost:9.1f}"
        if i < len(result.window_results):
            res = result.window_results[i]
            after = result.window_costs[i][1]
            line += (
                f"  optimized {after.cost:9.1f}  z {','.join(res.z_joints)}  "
                f"{len(res.iterations)} mesh it.  {res.solve_s:6.2f} s  {res.status}"
            )
        lines.append(line)
    lines.append("")
    tm = result.timings
    lines.append(
        f"time       nominal {tm['nominal_s']:.3f} s, optimizer {tm['optimize_s']:.3f} s, "
        f"total {tm['total_s']:.3f} s"
    )
    return "\n".join(lines)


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


def _run(args: argparse.Namespace) -> int:
    cfg = load_config(args.config)
    progress = _progress("optimizing windows", args.quiet)
    result = plan(build(cfg), optimize=not args.nominal_only, progress=progress)
    out = write_run(args.out, result, config_path=str(Path(args.config)))
    if not args.quiet:
        print(summary(result))
        print(f"\nwrote {out}/task.csv, nominal.csv, plan.csv, report.json")
    if args.plots:
        _plot_folder(out, args.config, args.quiet)
    return 0


def _plot_folder(folder: Path, config: str | None, quiet: bool) -> None:
    from mjplan.viz.figures import write_figures  # matplotlib: only when asked for

    files = write_figures(load_run(folder, config))
    if not quiet:
        print(f"wrote {len(files)} figures to {files[0].parent}")


def _plot(args: argparse.Namespace) -> int:
    _plot_folder(Path(args.dir), args.config, args.quiet)
    return 0


def _replay(args: argparse.Namespace) -> int:
    from mjplan.viz import replay  # meshcat: only when asked for

    run = load_run(args.dir, args.config)
    if args.html:
        out = replay.write_html(run, args.html, show_nominal=not args.no_nominal, fps=args.fps)
        print(f"wrote {out} (open it in a browser; add #t=SECONDS to its address to pause there)")
        return 0
    viewer = replay.new_viewer()
    try:
        scene = replay.build_scene(
            run, viewer=viewer, show_nominal=not args.no_nominal, fps=args.fps
        )
        print(f"meshcat viewer: {viewer.url()}")
        print(f"playing {scene.duration:.2f} s of motion ({scene.frames} frames); Ctrl-C to stop")
        if not args.no_browser:
            viewer.open()
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        return 0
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


def _compensate(args: argparse.Namespace) -> int:
    cfg = load_config(args.config)
    problem = build(cfg)
    out = Path(args.out)
    digest = config_digest(args.config)
    reused = False
    if (out / "report.json").is_file():
        try:
            run = read_run(out)
            reused = run["report"].get("config_sha256") == digest
        except (OSError, ValueError):
            reused = False
    if not reused:
        result = plan(problem, progress=_progress("optimizing windows", args.quiet))
        write_run(out, result, config_path=str(Path(args.config)))
        run = read_run(out)
    assert problem.compensation is not None
    progress = _progress("compensating runs", args.quiet)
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
    )
    folder = write_compensation(
        out,
        study,
        run["nominal"][:, 0],
        problem.robot.joint_names,
        problem.task.name,
        config_path=str(Path(args.config)),
    )
    if not args.quiet:
        print(f"plan {'reused from' if reused else 'written to'} {out}")
        print(compensation_summary(study))
        print(f"\nwrote {folder}/compensate.json and {2 * args.runs} run CSVs")
    return 0


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number >= 1")
    return value


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``mjplan`` command."""
    parser = argparse.ArgumentParser(
        prog="mjplan",
        description="Minimum-jerk joint motion for redundant robots on a task trajectory.",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="plan a configured run and write its outputs")
    run.add_argument("config", help="run configuration (YAML)")
    run.add_argument("--out", required=True, help="output folder (replaced when complete)")
    run.add_argument("--quiet", action="store_true", help="print nothing on success")
    run.add_argument("--nominal-only", action="store_true", help="skip the segment optimizer")
    run.add_argument("--plots", action="store_true", help="also draw the figures (DIR/figures)")
    comp = sub.add_parser(
        "compensate", help="run the plans through the compensator on disturbed robots"
    )
    comp.add_argument("config", help="run configuration (YAML)")
    comp.add_argument("--out", required=True, help="run folder (a plan there is reused)")
    comp.add_argument("--runs", type=_positive_int, default=5, help="disturbed robots (default 5)")
    comp.add_argument("--seed", type=int, default=0, help="seed of the disturbances")
    comp.add_argument("--quiet", action="store_true", help="print nothing on success")
    plot_p = sub.add_parser("plot", help="draw the figures of a run into DIR/figures")
    plot_p.add_argument("dir", help="a run folder written by `mjplan run`")
    plot_p.add_argument("--config", help="the run's config (default: the one it names)")
    plot_p.add_argument("--quiet", action="store_true", help="print nothing on success")
    rep = sub.add_parser("replay", help="replay a run in meshcat, or write it as HTML")
    rep.add_argument("dir", help="a run folder written by `mjplan run`")
    rep.add_argument("--html", help="write a standalone HTML replay to this file instead")
    rep.add_argument("--no-nominal", action="store_true", help="show the plan only")
    rep.add_argument("--fps", type=float, default=30.0, help="animation frames per second")
    rep.add_argument("--config", help="the run's config (default: the one it names)")
    rep.add_argument("--no-browser", action="store_true", help="print the URL, open nothing")
    sub.add_parser("keys", help="print the reference of every configuration key")
    args = parser.parse_args(argv)
    try:
        if args.command == "keys":
            print(reference_table())
            return 0
        if args.command == "compensate":
            return _compensate(args)
        if args.command == "plot":
            return _plot(args)
        if args.command == "replay":
            return _replay(args)
        return _run(args)
    except MjplanError as e:
        print(f"mjplan: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
