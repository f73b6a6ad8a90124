"""Is the optimum real? Default settings against much tighter ones, window by window.

Run: python bench/bench_optimum.py [--configs rrrtt_constrained ...] [--norm-window 2]
     [--starts-only] [--repeat 3] [--sqp-model secant|gauss_newton]

* `squared`: for every window of the four thesis configs, the converged objective (the
  transcribed cost checked two orders higher, eq. 3.3.29's I_{n+2}) with the default
  settings against eps = 1e-6, no iteration cap and maximum order 12. Prints the relative
  gap; the claim is that it stays within 1 %. For information, also against the tight
  settings started from cubic lines (line_order = 3, the thesis's first mesh): the SQP
  finds local minima, and a different start can find a different one.
* `norm`: for one window, the integral and peak of the spliced samples (five-point
  measure) at each refinement level (maximum order 4 .. 12): the norm objective keeps
  lowering its integral by concentrating jerk, so it depends on the mesh limits.
* starts: every window solved from the quintic start alone and from it and the cubic
  continuation (`optimizer.extra_starts`): how often the starts disagree on the first mesh
  and by how much, what the extra start gains in the end, and the time it adds.
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
from pathlib import Path

import numpy as np

from mjplan.config import load_config
from mjplan.metrics import instantaneous_cost, jerk_cost
from mjplan.optimize.window import optimize_window
from mjplan.planner import build, plan

ROOT = Path(__file__).resolve().parents[1]
THESIS = ["rrrtt_unconstrained", "rrrtt_constrained", "rrrrr_unconstrained", "rrrrr_constrained"]


def window_objective(result) -> float:
    return min(it.checked_cost for it in result.iterations) if result.iterations else float("nan")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--configs", nargs="*", default=THESIS)
    ap.add_argument("--norm-config", default="rrrtt_constrained")
    ap.add_argument("--norm-window", type=int, default=2)
    ap.add_argument("--starts-only", action="store_true")
    ap.add_argument("--repeat", type=int, default=3, help="runs per window for the start times")
    ap.add_argument(
        "--sqp-model",
        default="secant",
        choices=["secant", "gauss_newton"],
        help="optimizer.sqp_model of the starts' comparison",
    )
    args = ap.parse_args()
    if args.starts_only:
        starts(args.configs, args.repeat, args.sqp_model)
        return
    print("squared: default settings against eps = 1e-6, no cap, max order 12")
    print("(and, for information, the tight settings started from cubic lines, line_order = 3:")
    print(" a different start can reach a different local minimum)")
    cols = (
        f"{'window':>6s} {'t0':>7s} {'tf':>7s} {'default':>12s} {'tight':>12s} {'gap':>8s} "
        f"{'tight, l3':>12s} {'gap':>8s}"
    )
    print(f"{'config':22s} {cols}")
    worst = 0.0
    for name in args.configs:
        problem = build(load_config(ROOT / "configs" / f"{name}.yaml"))
        base = plan(problem, optimize=False)
        Q = np.array(problem.settings.Q)
        ref = (base.nominal.t, base.nominal.q)
        default = dataclasses.replace(problem.optimizer, objective="squared")
        tight = dataclasses.replace(
            default, eps=1e-6, max_mesh_iterations=None, max_order=12, max_elements=200
        )
        tight3 = dataclasses.replace(tight, line_order=3)
        for i, w in enumerate(base.windows):
            a = optimize_window(problem.robot, problem.task, problem.trajectory, w, ref, Q, default)
            b = optimize_window(problem.robot, problem.task, problem.trajectory, w, ref, Q, tight)
            c = optimize_window(problem.robot, problem.task, problem.trajectory, w, ref, Q, tight3)
            fa, fb, fc = window_objective(a), window_objective(b), window_objective(c)
            gap = (fa - fb) / max(abs(fb), 1e-12)
            gap3 = (fa - fc) / max(abs(fc), 1e-12)
            worst = max(worst, gap)
            print(
                f"{name:22s} {i:6d} {w.t0:7.3f} {w.tf:7.3f} {fa:12.5g} {fb:12.5g} "
                f"{100 * gap:7.3f}% {fc:12.5g} {100 * gap3:7.3f}%"
            )
    print(f"largest gap: {100 * worst:.3f}%")

    print(f"\nnorm: {args.norm_config}, window {args.norm_window}, by maximum order")
    problem = build(load_config(ROOT / "configs" / f"{args.norm_config}.yaml"))
    base = plan(problem, optimize=False)
    Q = np.array(problem.settings.Q)
    T = problem.settings.period
    w = base.windows[args.norm_window]
    nominal = f"nominal integral {w.nominal.cost:.1f}, peak {w.nominal.peak:.1f}"
    print(f"window {w.t0:.3f} .. {w.tf:.3f} s: {nominal}")
    print(f"{'max order':>9s} {'integral':>10s} {'peak':>10s} {'elements':>9s} {'status':s}")
    for order in (4, 6, 8, 10, 12):
        s = dataclasses.replace(
            problem.optimizer, objective="norm", max_order=order, max_elements=200, line_order=3
        )
        r = optimize_window(
            problem.robot,
            problem.task,
            problem.trajectory,
            w,
            (base.nominal.t, base.nominal.q),
            Q,
            s,
        )
        if r.samples is None:
            print(f"{order:9d} {'-':>10s} {'-':>10s} {r.elements:9d} {r.status}")
            continue
        q = base.nominal.q.copy()
        q[w.i0 : w.i_f + 1] = r.samples
        c = jerk_cost(instantaneous_cost(q, T, Q), T, slice(w.i0, w.i_f + 1))
        print(f"{order:9d} {c.cost:10.1f} {c.peak:10.1f} {r.elements:9d} {r.status}")
    starts(args.configs, args.repeat, args.sqp_model)


def starts(configs: list[str], repeat: int, sqp_model: str = "secant") -> None:
    """The quintic start alone against it and the cubic continuation, window by window.

    Prints, per window, the first mesh's measured objective from each start, which start
    continued, the final objective of one start and of both, and the solve times (medians
    of ``repeat``); then how often the starts disagree and by how much, and the time the
    extra start adds to the whole plan.
    """
    print(
        "\nstarts: the quintic start alone against it and the cubic continuation (line order 3), "
        f"sqp_model {sqp_model}"
    )
    print(
        f"{'config':22s} {'window':>6s} {'t0':>7s} {'quintic':>12s} {'cubic':>12s} {'diff':>8s} "
        f"{'kept':>7s} {'one start':>12s} {'both':>12s} {'gain':>7s} {'t one':>6s} {'t both':>6s}"
    )
    diffs, gains, t_one, t_both = [], [], 0.0, 0.0
    for name in configs:
        problem = build(load_config(ROOT / "configs" / f"{name}.yaml"))
        base = plan(problem, optimize=False)
        Q = np.array(problem.settings.Q)
        ref = (base.nominal.t, base.nominal.q)
        one = dataclasses.replace(problem.optimizer, extra_starts=(), sqp_model=sqp_model)
        both = dataclasses.replace(problem.optimizer, extra_starts=(3,), sqp_model=sqp_model)
        for i, w in enumerate(base.windows):
            runs = {}
            for label, s in (("one", one), ("both", both)):
                times = []
                for _ in range(repeat):
                    r = optimize_window(
                        problem.robot, problem.task, problem.trajectory, w, ref, Q, s
                    )
                    times.append(r.solve_s)
                runs[label] = (r, statistics.median(times))
            r1, r2 = runs["one"][0], runs["both"][0]
            f1 = r1.iterations[r1.kept].measured_objective if r1.kept is not None else np.nan
            f2 = r2.iterations[r2.kept].measured_objective if r2.kept is not None else np.nan
            first = {st.line_order: st.measured_objective for st in r2.starts}
            q5, c3 = first.get(5, np.nan), first.get(3, np.nan)
            diff = (c3 - q5) / max(abs(q5), 1e-12) if 3 in first else np.nan
            kept = "cubic" if 3 in first and c3 < q5 else "quintic"
            gain = (f1 - f2) / max(abs(f1), 1e-12)
            if np.isfinite(diff):
                diffs.append(diff)
            gains.append(gain)
            t_one, t_both = t_one + runs["one"][1], t_both + runs["both"][1]
            print(
                f"{name:22s} {i:6d} {w.t0:7.3f} {q5:12.6g} {c3:12.6g} {100 * diff:7.2f}% "
                f"{kept:>7s} {f1:12.6g} {f2:12.6g} {100 * gain:6.2f}% {runs['one'][1]:6.2f} "
                f"{runs['both'][1]:6.2f}"
            )
    d = np.array(diffs)
    g = np.array(gains)
    print(
        f"windows {len(g)}; the starts differ on the first mesh by more than 0.1 % on "
        f"{int(np.sum(np.abs(d) > 1e-3))} of {d.size} (the cubic lower on "
        f"{int(np.sum(d < -1e-3))}), by at most {100 * np.max(np.abs(d)):.1f} %"
    )
    print(
        f"the final objective is lower with both starts on {int(np.sum(g > 1e-3))} windows "
        f"(by at most {100 * np.max(g):.1f} %), higher on {int(np.sum(g < -1e-3))} "
        f"(by at most {100 * max(0.0, -np.min(g)):.1f} %)"
    )
    print(
        f"solve time of all windows (medians of {repeat}, serial): one start {t_one:.2f} s, "
        f"both {t_both:.2f} s ({100 * (t_both / t_one - 1):+.0f} %)"
    )


if __name__ == "__main__":
    main()
