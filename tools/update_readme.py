"""Regenerate the README's generated sections from the code and from real runs.

Run: python tools/update_readme.py        (rewrites README.md in place)
     python tools/update_readme.py --check (exit 1 if README.md is out of date)

Sections between ``<!-- BEGIN name -->`` and ``<!-- END name -->`` are replaced:
``config-keys`` (``mjplan keys``) and ``nominal-table`` (the four thesis configs planned
now, beside the thesis's Tables 4.1, 4.2, 5.1, 5.2).
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

import dataclasses  # noqa: E402

import numpy as np  # noqa: E402

from mjplan.compensator import PoleError, delayed_loop_radius  # noqa: E402
from mjplan.config import load_config, reference_table  # noqa: E402
from mjplan.planner import PlanResult, build, plan  # noqa: E402
from mjplan.study import CompensationSettings, StudyResult, compensation_study  # noqa: E402

# Table 6.3: five disturbed runs, (nominal, optimized) realized cost
THESIS_6_3 = [(4233, 3760), (4121, 3636), (4085, 3595), (4367, 3881), (4091, 3600)]
THESIS_6_2 = (4010, 3509)  # undisturbed

# Optimal cost and peak the thesis reports, beside the nominal ones below
THESIS_OPT = {
    "rrrtt_unconstrained": (194, 828),
    "rrrtt_constrained": (1082, 4925),
    "rrrrr_unconstrained": (3487, 51304),
    "rrrrr_constrained": (3509, 50766),
}

# Nominal cost and peak the thesis reports (READING-NOTES.md, "The numbers the text reports")
THESIS = {
    "rrrtt_unconstrained": ("RRRTT, q0' = 0", "Table 4.1", 199, 1382),
    "rrrtt_constrained": ("RRRTT, joint-limit penalty", "Table 4.2", 4314, 213565),
    "rrrrr_unconstrained": ("RRRRR, q0' = 0", "Table 5.1", 3631, 68685),
    "rrrrr_constrained": ("RRRRR, joint-limit penalty", "Table 5.2", 4010, 76217),
}


_RUNS: dict[tuple[str, str, int | None, str], PlanResult] = {}


def run(
    name: str, objective: str = "squared", cap: int | None = None, splice: str = "c3"
) -> PlanResult:
    """Plan one config (cached), with the given objective, mesh-iteration cap and splice."""
    key = (name, objective, cap, splice)
    if key not in _RUNS:
        problem = build(load_config(ROOT / "configs" / f"{name}.yaml"))
        opt = dataclasses.replace(
            problem.optimizer, objective=objective, max_mesh_iterations=cap, splice=splice
        )
        if objective == "norm":  # the thesis's mesh settings: lines start as cubics
            opt = dataclasses.replace(opt, line_order=3)
        _RUNS[key] = plan(dataclasses.replace(problem, optimizer=opt))
    return _RUNS[key]


def nominal_table() -> str:
    """The nominal cost and peak of the thesis configs, beside the thesis."""
    rows = [
        "| run | thesis | thesis cost | mjplan cost | thesis peak | mjplan peak | windows |",
        "|---|---|---:|---:|---:|---:|---:|",
    ]
    for name, (label, table, cost, peak) in THESIS.items():
        c = run(name).nominal_cost
        rows.append(
            f"| `{name}` ({label}) | {table} | {cost} | {c.cost:.0f} | {peak} | {c.peak:.0f} "
            f"| {len(run(name).windows)} |"
        )
    return "\n".join(rows)


def _pct(a: float, b: float) -> str:
    return f"{100 * (1 - b / a):.0f}%"


def optimizer_table() -> str:
    """Nominal and optimized cost and peak, thesis beside mjplan, both objectives."""
    rows = [
        "| run | source | nominal cost | optimized cost | removed | nominal peak "
        "| optimized peak | removed |",
        "|---|---|---:|---:|---:|---:|---:|---:|",
    ]
    for name, (_label, table, cost, peak) in THESIS.items():
        oc, op = THESIS_OPT[name]
        rows.append(
            f"| `{name}` | thesis ({table}) | {cost} | {oc} | {_pct(cost, oc)} | {peak} | {op} "
            f"| {_pct(peak, op)} |"
        )
        for objective in ("norm", "squared"):
            r = run(name, objective)
            n, p = r.nominal_cost, r.plan_cost
            rows.append(
                f"| | mjplan `{objective}` | {n.cost:.0f} | {p.cost:.0f} | {_pct(n.cost, p.cost)} "
                f"| {n.peak:.0f} | {p.peak:.0f} | {_pct(n.peak, p.peak)} |"
            )
    return "\n".join(rows)


def _largest_step(res: PlanResult) -> float:
    return max((j.jerk_step for ends in res.junctions for j in ends), default=0.0)


def splice_table() -> str:
    """What C3 splices cost against C2, per config (`squared`, default settings)."""
    rows = [
        "| run | C2 cost | C3 cost | change | C2 peak | C3 peak | change "
        "| C2 largest jerk step | C3 largest jerk step "
        "| C3 largest step off the trajectory's ends |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for name in [*THESIS, "panda_pose"]:
        c2, c3 = run(name, splice="c2"), run(name)
        a, b = c2.plan_cost, c3.plan_cost
        n = len(c3.nominal.t)
        inner = [
            j.jerk_step
            for w, ends in zip(c3.windows, c3.junctions, strict=False)
            for j, i in zip(ends, (w.i0, w.i_f), strict=True)
            if 3 <= i <= n - 4
        ]
        rows.append(
            f"| `{name}` | {a.cost:.1f} | {b.cost:.1f} | {100 * (b.cost / a.cost - 1):+.1f}% "
            f"| {a.peak:.0f} | {b.peak:.0f} | {100 * (b.peak / a.peak - 1):+.1f}% "
            f"| {_largest_step(c2):.0f} | {_largest_step(c3):.0f} | {max(inner, default=0.0):.0f} |"
        )
    return "\n".join(rows)


def solver_table() -> str:
    """Per window of rrrrr_constrained (Tables 5.3, 5.6), uncapped and capped at 4."""
    rows = [
        "| window | t0 [s] | tf [s] | z | mesh it. | time [s] | cost evals | capped: mesh it. "
        "| capped: time [s] | capped: cost evals |",
        "|---:|---:|---:|---|---:|---:|---:|---:|---:|---:|",
    ]
    full, capped = run("rrrrr_constrained"), run("rrrrr_constrained", cap=4)
    for i, (a, b) in enumerate(zip(full.window_results, capped.window_results, strict=True)):
        rows.append(
            f"| {i} | {a.t0:.3f} | {a.tf:.3f} | {', '.join(a.z_joints)} | {len(a.iterations)} "
            f"| {a.solve_s:.2f} | {a.evaluations} | {len(b.iterations)} | {b.solve_s:.2f} "
            f"| {b.evaluations} |"
        )
    tot = [sum(r.evaluations for r in x.window_results) for x in (full, capped)]
    rows.append(
        f"| all | | | | | {full.timings['optimize_s']:.2f} (wall) | {tot[0]} | "
        f"| {capped.timings['optimize_s']:.2f} (wall) | {tot[1]} |"
    )
    rows.append(f"| cost | | | | | | {full.plan_cost.cost:.0f} | | | {capped.plan_cost.cost:.0f} |")
    return "\n".join(rows)


def _study(settings: CompensationSettings, runs: int) -> StudyResult:
    res = run("rrrrr_constrained")
    p = res.problem
    return compensation_study(
        p.robot,
        p.task,
        p.settings.period,
        p.settings.Q,
        res.nominal.q,
        res.q,
        settings,
        runs=runs,
        seed=0,
        x_task=res.nominal.x,
    )


def compensator_table() -> str:
    """Tables 6.2 and 6.3: five seeded disturbed runs, Algorithm 6.1 as printed and ours."""
    base = run("rrrrr_constrained").problem.compensation
    assert base is not None
    thesis = _study(dataclasses.replace(base, rate_time_constant=None), 5)
    ours = _study(base, 5)
    rows = [
        "| run | thesis nominal | thesis optimized | thesis impr. | Alg. 6.1 nominal | "
        "Alg. 6.1 optimized | Alg. 6.1 impr. | Alg. 6.1 max error | mjplan nominal | "
        "mjplan optimized | mjplan impr. | mjplan max error |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    nom, opt = thesis.undisturbed
    t_imp = 1 - THESIS_6_2[1] / THESIS_6_2[0]
    rows.append(
        f"| undisturbed | {THESIS_6_2[0]} | {THESIS_6_2[1]} | {100 * t_imp:.1f}% | "
        f"{nom.cost:.0f} | {opt.cost:.0f} | {100 * thesis.undisturbed_improvement:.1f}% | | "
        f"{nom.cost:.0f} | {opt.cost:.0f} | {100 * ours.undisturbed_improvement:.1f}% | |"
    )
    for (tn, to), a, b in zip(THESIS_6_3, thesis.runs, ours.runs, strict=True):
        ea = max(a.nominal.max_error, a.optimized.max_error)
        eb = max(b.nominal.max_error, b.optimized.max_error)
        rows.append(
            f"| {a.index} | {tn} | {to} | {100 * (1 - to / tn):.1f}% | {a.nominal.cost.cost:.0f} | "
            f"{a.optimized.cost.cost:.0f} | {100 * a.improvement:.1f}% | {ea:.2e} | "
            f"{b.nominal.cost.cost:.0f} | {b.optimized.cost.cost:.0f} | {100 * b.improvement:.1f}% "
            f"| {eb:.2e} |"
        )
    return "\n".join(rows)


def compensator_noise_table() -> str:
    """Run 1 of the study with sensor noise, delay and softer poles."""
    base = run("rrrrr_constrained").problem.compensation
    assert base is not None
    soft = (0.95, 0.95, 0.95)
    cases = [
        ("perfect sensor (default settings)", {}),
        ("noise 1e-6", {"noise_std": (1e-6,) * 3}),
        ("noise 1e-6, task poles 0.95", {"noise_std": (1e-6,) * 3, "task_poles": soft}),
        ("noise 1e-5, task poles 0.8", {"noise_std": (1e-5,) * 3, "task_poles": (0.8,) * 3}),
        ("noise 1e-5, task poles 0.95", {"noise_std": (1e-5,) * 3, "task_poles": soft}),
        (
            "noise 1e-5, task poles 0.95, no rate estimate",
            {"noise_std": (1e-5,) * 3, "task_poles": soft, "rate_time_constant": None},
        ),
        ("delay 3", {"delay": 3}),
        ("delay 10", {"delay": 10}),
        ("delay 3, no predictor", {"delay": 3, "predict": False}),
        (
            "delay 3, noise 1e-6, task poles 0.95",
            {"delay": 3, "noise_std": (1e-6,) * 3, "task_poles": soft},
        ),
    ]
    rows = [
        "| sensor and compensator | max error | RMS error | nominal cost | optimized cost | "
        "improvement | stable |",
        "|---|---:|---:|---:|---:|---:|---|",
    ]
    for label, kw in cases:
        settings = dataclasses.replace(base, **kw)
        res = run("rrrrr_constrained")
        period = res.problem.settings.period
        try:
            settings.check(period, len(res.nominal.t))
        except PoleError:  # refused before it runs: an unstable loop
            radius = delayed_loop_radius(settings.gains(period), settings.delay)
            rows.append(
                f"| {label} | - | - | - | - | - | no: refused, the loop's largest pole "
                f"has \\|z\\| = {radius:.4g} |"
            )
            continue
        r = _study(settings, 1).runs[0]
        err = max(r.nominal.max_error, r.optimized.max_error)
        rms = max(r.nominal.rms_error, r.optimized.rms_error)
        stable = "yes" if err < 1e-2 else "no: diverges"
        rows.append(
            f"| {label} | {err:.2e} | {rms:.2e} | {r.nominal.cost.cost:.4g} | "
            f"{r.optimized.cost.cost:.4g} | {100 * r.improvement:.1f}% | {stable} |"
        )
    return "\n".join(rows)


def readme_figures() -> str:
    """Draw the constrained RRRRR run's figures; keep two for the README in docs/figures."""
    import shutil
    import tempfile

    from mjplan.io import load_run, write_run
    from mjplan.viz.figures import write_figures

    res = run("rrrrr_constrained")
    dest = ROOT / "docs" / "figures"
    dest.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        cfg = ROOT / "configs" / "rrrrr_constrained.yaml"
        folder = write_run(Path(tmp) / "run", res, config_path=str(cfg))
        write_figures(load_run(folder))
        for name in ("cost.png", "path.png"):
            shutil.copy(folder / "figures" / name, dest / f"rrrrr_constrained_{name}")
    return (
        "![Instantaneous jerk cost of the constrained RRRRR run, nominal dashed, optimized "
        "solid, windows shaded, with a zoom on the worst window]"
        "(docs/figures/rrrrr_constrained_cost.png)\n\n"
        "![Tool path, wrist trace and via points of the same run]"
        "(docs/figures/rrrrr_constrained_path.png)"
    )


def robot_sweep_table() -> str:
    """Every example-robot-data URDF loaded to its leaves (tools/sweep_robots.py --markdown)."""
    import sweep_robots  # beside this script

    return sweep_robots.readme_table()


EXAMPLES = {  # the real-cell examples (README "Real cells"): config, what it is
    "cell_stage_pose": "UR5 hanging from an xyz stage (Fig. 1.2 cell), blended rectangle",
    "rail_raster_axis": "UR5 on a linear rail, panel raster from `panel_raster.csv`",
    "panda_raster_axis": "Panda, the same raster",
}


def _usage(res: PlanResult) -> str:
    """The largest fraction of each limit kind the plan uses, and of which joint."""
    names = res.problem.robot.joint_names
    parts = []
    for kind, frac in res.usage_plan.fraction.items():
        if np.isfinite(frac).any():
            j = int(np.nanargmax(frac))
            parts.append(f"{kind} {100 * frac[j]:.0f}% ({names[j]})")
    return ", ".join(parts)


def examples_table() -> str:
    """The real-cell examples planned with their shipped configs (default settings)."""
    rows = [
        "| example | robot and path | task, n, r | path rows -> via points | windows spliced "
        "| integral [rad/s^2] nominal -> plan | squared integral [rad^2/s^5] nominal -> plan "
        "| peak [rad/s^3] nominal -> plan | tracking [m or rad] | largest limit use "
        "| plan time [s] |",
        "|---|---|---|---:|---:|---:|---:|---:|---:|---|---:|",
    ]
    for name, what in EXAMPLES.items():
        r = run(name)
        p = r.problem
        n, c = r.nominal_cost, r.plan_cost
        fit = p.trajectory.fit
        rows_via = f"{fit.points} -> {len(fit.kept)}" if fit is not None else "-"
        spliced = sum(w.samples is not None for w in r.window_results)
        rows.append(
            f"| `{name}` | {what} | {p.task.name}, {p.robot.nq}, {p.robot.nq - p.task.m} "
            f"| {rows_via} | {spliced} of {len(r.window_results)} "
            f"| {n.cost:.1f} -> {c.cost:.1f} ({100 * (c.cost / n.cost - 1):+.1f}%) "
            f"| {n.squared:.4g} -> {c.squared:.4g} ({100 * (c.squared / n.squared - 1):+.1f}%) "
            f"| {n.peak:.0f} -> {c.peak:.0f} ({100 * (c.peak / n.peak - 1):+.1f}%) "
            f"| {r.plan_tracking_error:.1e} | {_usage(r)} | {r.timings['total_s']:.1f} |"
        )
    return "\n".join(rows)


def examples_figures() -> str:
    """Figures of two real-cell examples, kept in docs/figures."""
    import shutil
    import tempfile

    from mjplan.io import load_run, write_run
    from mjplan.viz.figures import write_figures

    dest = ROOT / "docs" / "figures"
    dest.mkdir(parents=True, exist_ok=True)
    kept = {"cell_stage_pose": ("path.png", "cost.png"), "rail_raster_axis": ("path.png",)}
    for name, figures in kept.items():
        with tempfile.TemporaryDirectory() as tmp:
            cfg = ROOT / "configs" / f"{name}.yaml"
            folder = write_run(Path(tmp) / "run", run(name), config_path=str(cfg))
            write_figures(load_run(folder))
            for fig in figures:
                shutil.copy(folder / "figures" / fig, dest / f"{name}_{fig}")
    return (
        "![Tool path of the Fig. 1.2 cell, the UR5's tool on the blended rectangle, and the "
        "trace of its wrist](docs/figures/cell_stage_pose_path.png)\n\n"
        "![Instantaneous jerk cost of the same cell, nominal dashed, optimized solid]"
        "(docs/figures/cell_stage_pose_cost.png)\n\n"
        "![The panel raster painted by the UR5 on a rail: tool path and wrist trace]"
        "(docs/figures/rail_raster_axis_path.png)"
    )


def replay_sizes() -> str:
    """The size of the standalone HTML replay of two runs (default settings)."""
    import tempfile

    from mjplan import write_replay
    from mjplan.io import load_run, write_run

    cases = {
        "rrrrr_constrained": "boxes and cylinders",
        "panda_raster_axis": "the Panda's meshes",
    }
    parts = []
    with tempfile.TemporaryDirectory() as tmp:
        for name, what in cases.items():
            cfg = ROOT / "configs" / f"{name}.yaml"
            folder = write_run(Path(tmp) / name, run(name), config_path=str(cfg))
            html = write_replay(load_run(folder), Path(tmp) / f"{name}.html")
            r = run(name)
            parts.append(
                f"`{name}` ({what}, {r.nominal.t[-1]:.0f} s of motion): "
                f"{html.stat().st_size / 1e6:.1f} MB"
            )
    return "Measured sizes: " + "; ".join(parts) + "."


SECTIONS = {
    "config-keys": reference_table,
    "nominal-table": nominal_table,
    "optimizer-table": optimizer_table,
    "solver-table": solver_table,
    "splice-table": splice_table,
    "compensator-table": compensator_table,
    "compensator-noise-table": compensator_noise_table,
    "readme-figures": readme_figures,
    "examples-table": examples_table,
    "examples-figures": examples_figures,
    "replay-sizes": replay_sizes,
    "robot-sweep": robot_sweep_table,
}


def render(text: str, bodies: dict[str, str]) -> str:
    """Replace the named generated sections of the README text."""
    for name, body in bodies.items():
        pattern = re.compile(rf"(<!-- BEGIN {name} -->\n).*?(<!-- END {name} -->)", re.S)
        if not pattern.search(text):
            raise SystemExit(f"README.md has no section {name!r}")
        text = pattern.sub(lambda m, body=body: m.group(1) + body + "\n" + m.group(2), text)
    return text


def compute(only: list[str] | None = None) -> dict[str, str]:
    """Compute the bodies of the generated sections (all, or those named)."""
    names = only or list(SECTIONS)
    unknown = sorted(set(names) - set(SECTIONS))
    if unknown:
        raise SystemExit(f"unknown section(s) {unknown}; sections are {list(SECTIONS)}")
    return {name: SECTIONS[name]() for name in names}


def main() -> int:
    """Rewrite or check README.md."""
    parser = argparse.ArgumentParser()
    parser.add_argument("--check", action="store_true")
    parser.add_argument("--only", nargs="+", help="regenerate only these sections")
    args = parser.parse_args()
    readme = ROOT / "README.md"
    bodies = compute(args.only)  # minutes of planning: read the README only afterwards,
    old = readme.read_text()  # so edits made meanwhile outside the sections survive
    new = render(old, bodies)
    if args.check:
        if new != old:
            sys.stderr.write("README.md is out of date: run python tools/update_readme.py\n")
            return 1
        return 0
    readme.write_text(new)
    return 0


if __name__ == "__main__":
    sys.exit(main())
