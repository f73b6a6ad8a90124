"""Plan seeded random LSPB paths on several robots and report what a new user would meet.

Run: .venv/bin/python bench/bench_random.py [--paths 200] [--robots rrrtt rrrrr ...]
     [--seed 0] [--jobs 2] [--nominal-only]

For each robot, paths are drawn by :func:`mjplan.random_paths.random_path` (the first via
point is where the tool is at a random configuration inside the limits; the rest is a
random walk), put into the robot's template config and planned with default settings.
Besides the six robots with a shipped template config (the default), ``--robots`` takes
example-robot-data arms no config here uses (xarm7_pose, kinova_position, z1_position,
ur10_axis, tiago_pose), each with a config of defaults and no seed.
Every outcome is checked independently of the planner's own measures:

* refusals: an ``UnreachableError`` is a *false* refusal when a bounded least-squares solve
  (scipy's TRF from 32 random starts inside the limits) reaches the point to 1e-9;
* tracking: Pinocchio's forward kinematics of every written sample of the nominal and the
  plan against the task samples;
* limits: every sample of the plan against the URDF position and velocity limits (central
  differences);
* windows: failed windows, failures by the closure, and junction spikes (a plan sample
  within 10 of a spliced window's end above 1.5x the larger of the window's interior peak
  and the nominal's level there).

Prints one table per robot: counts, tracking quantiles, the largest fraction of a limit
used, median cost / squared-cost / peak reductions, and the median start-pose and total
times.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
import traceback
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import yaml
from scipy.optimize import least_squares

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from mjplan.config import from_dict  # noqa: E402
from mjplan.exceptions import MjplanError  # noqa: E402
from mjplan.ik import UnreachableError  # noqa: E402
from mjplan.limits import stroke  # noqa: E402
from mjplan.planner import build, plan  # noqa: E402
from mjplan.random_paths import path_config, position_template, random_path  # noqa: E402

# template config and path ranges per robot (lengths [m], speeds [m/s])
ROBOTS: dict[str, dict[str, Any]] = {
    "rrrtt": {
        "template": "rrrtt_constrained",
        "length": (0.3, 1.5),
        "speed": (0.3, 1.5),
        "blend": (0.02, 0.1),
        "turn": 0.3,
    },
    "rrrrr": {
        "template": "rrrrr_constrained",
        "length": (0.3, 2.0),
        "speed": (0.3, 1.5),
        "blend": (0.02, 0.1),
        "turn": 0.3,
    },
    "planar6": {
        "template": "planar6_square",
        "length": (0.1, 0.5),
        "speed": (0.1, 0.6),
        "blend": (0.02, 0.06),
        "turn": 0.3,
    },
    "gantry_arm": {
        "template": "gantry_arm_pose",
        "length": (0.05, 0.4),
        "speed": (0.05, 0.3),
        "blend": (0.01, 0.04),
        "turn": 0.3,
    },
    # the other two task spaces, on example-robot-data arms: the panda's tool point alone
    # (no shipped config uses the position task space) and a UR5 on a rail with its tool axis
    "panda_position": {
        "template": "panda_pose",
        "task_space": "position",
        "length": (0.05, 0.4),
        "speed": (0.05, 0.3),
        "blend": (0.01, 0.04),
        "turn": 0.3,
    },
    "rail_axis": {
        "template": "rail_raster_axis",
        "length": (0.05, 0.4),
        "speed": (0.05, 0.3),
        "blend": (0.01, 0.04),
        "turn": 0.3,
    },
    # example-robot-data arms no shipped config uses, with default settings: no seed, no
    # penalty, nothing tuned to them (--robots names them; the default is the six above)
    "xarm7_pose": {
        "example": ("xarm7", "link_eef", "pose"),
        "length": (0.05, 0.4),
        "speed": (0.05, 0.3),
        "blend": (0.01, 0.04),
        "turn": 0.3,
    },
    "kinova_position": {  # three continuous joints
        "example": ("kinova", "j2s6s200_end_effector", "position"),
        "length": (0.05, 0.4),
        "speed": (0.05, 0.3),
        "blend": (0.01, 0.04),
        "turn": 0.3,
    },
    "z1_position": {
        "example": ("z1", "gripperStator", "position"),
        "length": (0.05, 0.3),
        "speed": (0.05, 0.3),
        "blend": (0.01, 0.04),
        "turn": 0.3,
    },
    "ur10_axis": {
        "example": ("ur10", "tool0", "axis"),
        "length": (0.05, 0.4),
        "speed": (0.05, 0.3),
        "blend": (0.01, 0.04),
        "turn": 0.3,
    },
    "tiago_pose": {  # the torso's lift (0.07 m/s) and the arm: 8 joints
        "example": ("tiago_no_hand", "arm_tool_link", "pose"),
        "length": (0.05, 0.4),
        "speed": (0.05, 0.3),
        "blend": (0.01, 0.04),
        "turn": 0.3,
    },
}
#: What a run sweeps without --robots: the robots with a template config.
DEFAULT_ROBOTS = [name for name, spec in ROBOTS.items() if "template" in spec]

#: Via points of the right size for a template whose path random_path replaces.
_PLACEHOLDER_VIA = {
    "pose": [[0.0] * 6 + [1.0], [0.1] + [0.0] * 5 + [1.0]],
    "axis": [[0.0, 0.0, 0.0, 0.0, 0.0, 1.0], [0.1, 0.0, 0.0, 0.0, 0.0, 1.0]],
    "position": [[0.0, 0.0, 0.0], [0.1, 0.0, 0.0]],
}


def _template(spec: dict[str, Any]) -> tuple[dict[str, Any], Path]:
    """A robot's template config, with its task space replaced where the spec says so.

    An ``example`` spec is an example-robot-data robot with default settings (its path,
    the template's via points, is replaced); its config path names no file.
    """
    if "example" in spec:
        name, tool, space = spec["example"]
        traj = {"via": _PLACEHOLDER_VIA[space], "speeds": [0.1], "blend_radius": 0.01}
        traj.update(start_at_rest=True, end_at_rest=True)
        if space == "pose":
            traj["orientation"] = "quaternion"
        data: dict[str, Any] = {
            "name": f"{name}_{space}",
            "robot": {"example": name, "tool_frame": tool},
            "task_space": space,
            "trajectory": traj,
            "planner": {"period": 0.001},
        }
        if space == "axis":
            data["tool_axis"] = [0.0, 0.0, 1.0]
        return data, ROOT / "configs" / f"{name}_{space}.yaml"
    path = ROOT / "configs" / f"{spec['template']}.yaml"
    data = yaml.safe_load(path.read_text())
    if spec.get("task_space") == "position":
        data = position_template(data)
    return data, path


def _independent_reach(robot, task, x, lo, hi, rng) -> float:
    """Smallest task error a bounded least-squares solve finds from 32 starts."""
    fid = robot.tool_frame_id
    lo_b = np.where(np.isfinite(lo), lo, -1e3)
    hi_b = np.where(np.isfinite(hi), hi, 1e3)

    def res(q: np.ndarray) -> np.ndarray:
        pin.framesForwardKinematics(robot.model, robot.data, q)
        return task.error(task.value(robot.data.oMf[fid]), x)

    best = np.inf
    for _ in range(32):
        q0 = rng.uniform(np.maximum(lo_b, -np.pi), np.minimum(hi_b, np.pi))
        try:
            sol = least_squares(
                res,
                q0,
                bounds=(lo_b, hi_b),
                method="trf",
                xtol=1e-15,
                ftol=1e-15,
                gtol=1e-15,
                max_nfev=2000,
            )
        except ValueError:
            continue
        best = min(best, float(np.linalg.norm(res(sol.x))))
        if best < 1e-9:
            break
    return best


def _fk_errors(robot, task, q: np.ndarray, x: np.ndarray) -> np.ndarray:
    fid = robot.tool_frame_id
    out = np.empty(len(q))
    for k in range(len(q)):
        pin.framesForwardKinematics(robot.model, robot.data, q[k])
        out[k] = np.linalg.norm(task.error(task.value(robot.data.oMf[fid]), x[k]))
    return out


def run_one(job: tuple[str, int, int, bool]) -> dict[str, Any]:
    robot_name, index, seed, nominal_only = job
    spec = ROBOTS[robot_name]
    data, tpath = _template(spec)
    data.setdefault("optimizer", {})["workers"] = 1  # the bench runs paths in parallel
    base = dataclasses.replace(from_dict(data, str(tpath)), path=tpath)
    problem0 = build(base)
    rng = np.random.default_rng([seed, index])
    path = random_path(
        problem0.robot,
        problem0.task,
        rng,
        length=spec["length"],
        speed=spec["speed"],
        blend=spec["blend"],
        turn=spec["turn"],
    )
    cfg = dataclasses.replace(
        from_dict(path_config(data, path, f"{robot_name}_{index}"), str(tpath)), path=tpath
    )
    out: dict[str, Any] = {"robot": robot_name, "index": index}
    t0 = time.perf_counter()
    try:
        problem = build(cfg)
        result = plan(problem, optimize=not nominal_only)
    except UnreachableError as e:
        lim = problem.settings.limits_of(problem.robot)
        indep = _independent_reach(
            problem.robot,
            problem.task,
            problem.trajectory.via[e.index],
            lim.lower,
            lim.upper,
            np.random.default_rng(index),
        )
        out.update(outcome="refused", residual=e.residual, independent=indep, message=str(e))
        return out
    except MjplanError as e:
        out.update(outcome=type(e).__name__, message=str(e))
        return out
    except Exception as e:
        out.update(
            outcome="crash", message=f"{type(e).__name__}: {e}", trace=traceback.format_exc()
        )
        return out
    wall = time.perf_counter() - t0
    robot, task, T = problem.robot, problem.task, problem.settings.period
    x = result.nominal.x
    track_nom = _fk_errors(robot, task, result.nominal.q, x).max()
    track_plan = _fk_errors(robot, task, result.q, x).max()
    lo, hi = robot.lower, robot.upper
    vel_lim = np.array(robot.model.velocityLimit, dtype=float)
    vel_lim = np.where(vel_lim > 0, vel_lim, np.inf)
    q = result.q
    vel = np.gradient(q, T, axis=0)
    pos_ok = bool(np.all(q >= lo - 1e-9) & np.all(q <= hi + 1e-9))
    vel_frac = float(np.max(np.abs(vel) / vel_lim))
    centre, half = stroke(lo, hi)  # a continuous joint: half-width inf, no fraction
    pos_frac = float(np.max(np.abs(q - centre) / half))
    inst_n, inst_p = result.inst_nominal, result.inst_plan
    # a window fails when nothing of it could be spliced for a reason other than the
    # nominal being as good (closure, error); the words are in its status
    failed = [r for r in result.window_results if r.stop in ("closure_failed", "error")]
    closure = [r for r in failed if r.stop == "closure_failed"]
    spikes = 0
    spike_at: list[str] = []
    for w, r in zip(result.windows, result.window_results, strict=False):
        if r.samples is None:
            continue
        interior = inst_p[w.i0 + 10 : w.i_f - 10].max() if w.i_f - w.i0 > 20 else 0.0
        for end in (w.i0, w.i_f):
            a, b = max(end - 10, 0), min(end + 11, len(q))
            level = max(interior, inst_n[a:b].max())
            if inst_p[a:b].max() > 1.5 * level:
                spikes += 1
                spike_at.append(
                    f"t = {result.nominal.t[end]:.3f} s: plan {inst_p[a:b].max():.4g} against "
                    f"{level:.4g} (window {w.t0:.3f} .. {w.tf:.3f} s, {r.stop})"
                )
    sq_n = T * float(np.sum(inst_n**2))
    sq_p = T * float(np.sum(inst_p**2))
    out.update(
        outcome="planned",
        track_nominal=float(track_nom),
        track_plan=float(track_plan),
        position_ok=pos_ok,
        velocity_fraction=vel_frac,
        position_fraction=pos_frac,
        cost_reduction=1 - result.plan_cost.cost / result.nominal_cost.cost,
        squared_reduction=1 - sq_p / sq_n if sq_n > 0 else 0.0,
        peak_reduction=1 - result.plan_cost.peak / result.nominal_cost.peak,
        windows=len(result.windows),
        failed_windows=len(failed),
        closure_failures=len(closure),
        failed_status=[r.status for r in failed] + spike_at,
        spikes=spikes,
        start_s=result.timings["start_s"],
        total_s=result.timings["total_s"],
        wall_s=wall,
        samples=len(q),
        saturated=result.nominal.saturated,
    )
    return out


def _q(values: list[float], p: float) -> str:
    return f"{np.quantile(values, p):.2e}" if values else "-"


def report(robot: str, rows: list[dict[str, Any]]) -> str:
    planned = [r for r in rows if r["outcome"] == "planned"]
    refused = [r for r in rows if r["outcome"] == "refused"]
    false_ref = [r for r in refused if r["independent"] < 1e-9]
    others: dict[str, int] = {}
    for r in rows:
        if r["outcome"] not in ("planned", "refused"):
            others[r["outcome"]] = others.get(r["outcome"], 0) + 1
    tn = [r["track_nominal"] for r in planned]
    tp = [r["track_plan"] for r in planned]
    lines = [
        f"## {robot}: {len(rows)} paths",
        f"planned {len(planned)}, refused unreachable {len(refused)} (false refusals "
        f"{len(false_ref)}; smallest refused residual "
        f"{min((r['residual'] for r in refused), default=float('nan')):.3g}), "
        f"refused otherwise {others or 0}",
        f"tracking nominal: median {_q(tn, 0.5)}, max {_q(tn, 1.0)}; plan: median "
        f"{_q(tp, 0.5)}, max {_q(tp, 1.0)} [m or rad]",
        f"position inside the URDF limits at every sample: "
        f"{sum(r['position_ok'] for r in planned)}/{len(planned)}; largest fraction of the "
        f"stroke {max((r['position_fraction'] for r in planned), default=0):.3f}, of the "
        f"speed limit {max((r['velocity_fraction'] for r in planned), default=0):.3f}",
        f"windows {sum(r['windows'] for r in planned)}, failed "
        f"{sum(r['failed_windows'] for r in planned)} (closure "
        f"{sum(r['closure_failures'] for r in planned)}), junction spikes "
        f"{sum(r['spikes'] for r in planned)}",
        "median reduction: cost "
        f"{100 * np.median([r['cost_reduction'] for r in planned] or [0]):.1f}%, squared "
        f"{100 * np.median([r['squared_reduction'] for r in planned] or [0]):.1f}%, peak "
        f"{100 * np.median([r['peak_reduction'] for r in planned] or [0]):.1f}%",
        f"median time: start pose and reachability "
        f"{1e3 * np.median([r['start_s'] for r in planned] or [0]):.1f} ms, plan "
        f"{np.median([r['total_s'] for r in planned] or [0]):.2f} s",
    ]
    return "\n".join(lines)


def markdown(robots: list[str], rows: list[dict[str, Any]], args: argparse.Namespace) -> str:
    """The README table: one row per robot."""
    head = (
        "| robot | paths | planned | refused: unreachable (false) | refused: limits, "
        "singularity, tracking | tracking, worst sample of any nominal / plan [m or rad] | "
        "plans inside position and speed limits | largest fraction of a stroke / a speed "
        "limit | windows (failed, by the closure) | junction spikes | median reduction: "
        "cost / squared / peak | median start pose, plan [s] |"
    )
    lines = [head, "|---|" + "---:|" * 11]
    for robot in robots:
        mine = [r for r in rows if r["robot"] == robot]
        ok = [r for r in mine if r["outcome"] == "planned"]
        ref = [r for r in mine if r["outcome"] == "refused"]
        false = sum(r["independent"] < 1e-9 for r in ref)
        other = len(mine) - len(ok) - len(ref)

        def med(key: str, ok: list[dict[str, Any]] = ok) -> float:
            return float(np.median([r[key] for r in ok])) if ok else float("nan")

        lines.append(
            f"| {robot} | {len(mine)} | {len(ok)} | {len(ref)} ({false}) | {other} | "
            f"{max((r['track_nominal'] for r in ok), default=0):.1e} / "
            f"{max((r['track_plan'] for r in ok), default=0):.1e} | "
            f"{sum(r['position_ok'] and r['velocity_fraction'] <= 1 for r in ok)}/{len(ok)} | "
            f"{max((r['position_fraction'] for r in ok), default=0):.3f} / "
            f"{max((r['velocity_fraction'] for r in ok), default=0):.3f} | "
            f"{sum(r['windows'] for r in ok)} ({sum(r['failed_windows'] for r in ok)}, "
            f"{sum(r['closure_failures'] for r in ok)}) | {sum(r['spikes'] for r in ok)} | "
            f"{100 * med('cost_reduction'):.1f}% / {100 * med('squared_reduction'):.1f}% / "
            f"{100 * med('peak_reduction'):.1f}% | {med('start_s'):.3f}, {med('total_s'):.2f} |"
        )
    refused = [r["residual"] for r in rows if r["outcome"] == "refused"]
    if refused:
        lines.append("")
        lines.append(
            f"Every refusal came with a bounded-solver residual of at least {min(refused):.3g} "
            "(the smallest task error any start reached)."
        )
    return "\n".join(lines)


def _write_readme(text: str, command: str) -> None:
    readme = ROOT / "README.md"
    body = readme.read_text()
    begin, end = "<!-- BEGIN random-paths -->", "<!-- END random-paths -->"
    if begin not in body or end not in body:
        raise SystemExit("README.md has no random-paths section")
    a, b = body.index(begin) + len(begin), body.index(end)
    note = f"Generated by `{command}`:\n\n"
    readme.write_text(body[:a] + "\n" + note + text + "\n" + body[b:])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--paths", type=int, default=200)
    ap.add_argument("--robots", nargs="*", default=DEFAULT_ROBOTS, help=f"of {', '.join(ROBOTS)}")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--nominal-only", action="store_true")
    ap.add_argument("--show", type=int, default=3, help="messages shown per kind of failure")
    ap.add_argument("--readme", action="store_true", help="write the table into README.md")
    args = ap.parse_args()
    jobs = [(r, i, args.seed, args.nominal_only) for r in args.robots for i in range(args.paths)]
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        rows = list(pool.map(run_one, jobs, chunksize=4))
    for robot in args.robots:
        mine = [r for r in rows if r["robot"] == robot]
        print(report(robot, mine))
        shown: dict[str, int] = {}
        for r in mine:
            kind = r["outcome"]
            bad = kind not in ("planned",) or r.get("failed_windows") or r.get("spikes")
            if bad and shown.get(kind, 0) < args.show:
                shown[kind] = shown.get(kind, 0) + 1
                msg = r.get("message") or r.get("failed_status")
                print(f"  [{kind} #{r['index']}] {msg}")
                if "trace" in r:
                    print(r["trace"])
        print()
    table = markdown(args.robots, rows, args)
    print(table)
    if args.readme:
        cmd = ".venv/bin/python bench/bench_random.py " + " ".join(sys.argv[1:])
        _write_readme(table, cmd.strip())
    return 0


if __name__ == "__main__":
    sys.exit(main())
