"""mjplan's windows against the tool a user would pick instead: CasADi + IPOPT, exact Hessian.

Run: .venv/bin/pip install -e ".[bench]" && .venv/bin/python bench/bench_peer.py
     [--configs NAME ...] [--tol 1e-8] [--ends c3|positions] [--repeats 3]
     [--objective squared|priced]

For every high-jerk window of each config (default: the four thesis configs), mjplan's plan
is made with default settings (one worker, so each window's ``solve_s`` is its own time).
The peer solves the same window on the sample grid, the way a user of CasADi would write
it: every joint at every sample inside the window is a variable; the tool is on the task
at every sample (the forward kinematics written in CasADi from the Pinocchio model's joint
placements, checked against Pinocchio here); the samples before the window and after it
are the nominal's; the samples keep the joint limits mjplan's plan keeps (position,
and velocity, acceleration and jerk by the finite differences mjplan checks them with);
and the objective is the squared measure mjplan reports and minimizes,
``T sum_k ||q'''_k||_Q^2`` with the five-point jerk, over every sample whose stencil
reaches into the window. IPOPT (MUMPS) starts from the nominal with CasADi's exact
Hessian of the Lagrangian.

How the window joins the nominal (``--ends``): ``c3`` (the default, mjplan's default
splice) also holds the window's first three and last three samples at the nominal's, so
that the five-point jerk at the junction samples is the nominal's, the sample grid's C3;
``positions`` holds only the window's two end samples, so the jerk may step where the
window joins the nominal. Printed beside the costs: each plan's junction jerk step (how far
its jerk is off the nominal's at the junction samples, the report's measure) and its peak
jerk norm over the window, since a lower cost can come from a jerk that turns within a
sample or two next to the ends; and each plan's jump, the largest change of its jerk
between two neighbouring samples within ten samples of the window's ends, as a fraction of
its peak. The peer's c3 ends make its junction step zero by construction, but nothing stops
its jerk from stepping right after the held samples, where mjplan's held end elements (and
their snap price) make it turn over tens of milliseconds: the jump shows what a lower cost
paid.

The objective (``--objective``): ``squared`` (the default) is the jerk's measure alone;
mjplan's own objective also prices the snap of z on its held end elements
(``optimizer.end_turn``), which is what makes its jerk turn over tens of milliseconds
rather than step. ``priced`` gives the peer that price too, on the same z joints and the
same held spans (the five-point snap at the samples inside them), and measures both by the
whole objective, the like-for-like comparison; the jerk's part alone is printed beside it.
The snap term makes the NLP stiffer, and IPOPT ends in a failed step on most windows
(printed as its status); where it ends more than 1 % above mjplan it fell short of the
optimum, and the summary counts those windows.

Where mjplan ends more than 1 % above the peer, the window is solved again by mjplan with
the same settings, started from the peer's motion (``optimize_window``'s ``start``): each
solver finds a local minimum, the one of the basin it starts in, and this tells a miss of
the optimum from a start in another basin. It is printed below the window's row.

Both windows are measured by the same function (:func:`mjplan.metrics.instantaneous_cost`
on the spliced samples). Printed per window: the two costs and their ratio, both solve
times and their ratio, and the peer's setup (building its NLP: the expression graph and
CasADi's solver, which derives the exact Hessian; once per window, before its first
solve, measured once) with the ratio of setup and solve together to mjplan's time (a
window of mjplan's includes building its problem); then the medians and how many windows
are within 1 % (or lower) and at least 10 times faster.
The machine is shared and its speed varies by up to 2x within seconds, so each time is
the median of ``--repeats`` rounds, and a round makes the plan once (its windows'
``solve_s``) and then solves every peer window once from the same start (IPOPT's wall
time): both sides' times come from the same stretch of the machine's speed. One plan
before the rounds finds the windows (and warms the process, as building the NLPs warms
CasADi); the rounds' plans must come out the same.
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, Literal, cast

import numpy as np
import pinocchio as pin

from mjplan.config import load_config
from mjplan.limits import JointLimits, limit_usage
from mjplan.metrics import Window, instantaneous_cost, jerk_samples, junction_steps
from mjplan.nominal import tracking_errors
from mjplan.optimize.window import WindowResult, optimize_window
from mjplan.planner import Problem, build, plan
from mjplan.robot import Robot

ROOT = Path(__file__).resolve().parents[1]
THESIS = ["rrrtt_unconstrained", "rrrtt_constrained", "rrrrr_unconstrained", "rrrrr_constrained"]
STENCIL = 2  # the five-point jerk reaches two samples either side
HELD = 3  # nominal samples outside each end that the measure's stencils reach
C3_INSIDE = 3  # window samples held next to each end for --ends c3: the jerk there matches
RateKind = Literal["position", "velocity", "acceleration", "jerk"]
NEAR_END = 10  # samples next to each window end over which the jump is measured


def _rotation(ca, axis: np.ndarray, angle):
    """Rodrigues' formula for a unit axis and a symbolic angle."""
    K = ca.DM([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return ca.DM.eye(3) + ca.sin(angle) * K + (1 - ca.cos(angle)) * (K @ K)


def casadi_tool(robot: Robot):
    """The tool frame's placement as a CasADi function of the chain joints: (R, p)."""
    import casadi as ca

    model = robot.model
    q = ca.SX.sym("q", model.nq)
    frames: list[tuple] = [(ca.DM.eye(3), ca.DM.zeros(3))]
    for j in range(1, model.njoints):
        joint = model.joints[j]
        R_par, p_par = frames[model.parents[j]]
        M = model.jointPlacements[j]
        R = R_par @ ca.DM(M.rotation)
        p = p_par + R_par @ ca.DM(M.translation)
        kind = joint.shortname()
        if kind in ("JointModelRX", "JointModelRY", "JointModelRZ"):
            axis = np.eye(3)["XYZ".index(kind[-1])]
            R = R @ _rotation(ca, axis, q[joint.idx_q])
        elif kind == "JointModelRevoluteUnaligned":
            R = R @ _rotation(ca, np.asarray(joint.axis), q[joint.idx_q])
        elif kind in ("JointModelPX", "JointModelPY", "JointModelPZ"):
            p = p + R[:, "XYZ".index(kind[-1])] * q[joint.idx_q]
        elif kind == "JointModelPrismaticUnaligned":
            p = p + R @ ca.DM(np.asarray(joint.axis)) * q[joint.idx_q]
        else:
            raise SystemExit(f"bench_peer writes no CasADi kinematics for {kind}")
        frames.append((R, p))
    frame = model.frames[robot.tool_frame_id]
    R_par, p_par = frames[frame.parentJoint]
    R = R_par @ ca.DM(frame.placement.rotation)
    p = p_par + R_par @ ca.DM(frame.placement.translation)
    fk = ca.Function("tool", [q], [R, p])
    # the CasADi kinematics are Pinocchio's, or the comparison means nothing
    data = model.createData()
    rng = np.random.default_rng(0)
    for _ in range(5):
        qq = rng.uniform(-1.0, 1.0, model.nq)
        pin.framesForwardKinematics(model, data, qq)
        Rc, pc = fk(qq)
        M = data.oMf[robot.tool_frame_id]
        err = max(
            np.abs(np.asarray(Rc) - M.rotation).max(),
            np.abs(np.asarray(pc).ravel() - M.translation).max(),
        )
        if err > 1e-12:
            raise SystemExit(f"CasADi kinematics differ from Pinocchio's by {err:.1e}")
    return fk


def peer_window(
    fk,
    task: str,
    q_nom: np.ndarray,
    x: np.ndarray,
    i0: int,
    i_f: int,
    T: float,
    Q: np.ndarray,
    tol: float,
    inside: int = C3_INSIDE,
    limits: JointLimits | None = None,
    price: SnapPrice | None = None,
) -> Callable[[], tuple[np.ndarray, float, str]]:
    """Write one window's NLP on the sample grid; return a function that solves it.

    Each call solves the NLP from the same start (the nominal) and returns the samples,
    IPOPT's wall time and its status.

    ``inside`` window samples next to each end are held at the nominal's besides the end
    samples themselves (3: the five-point jerk at the junction samples is the nominal's).
    ``limits``: the joint limits mjplan's plan keeps, as constraints on every sample the
    free samples move, with the finite differences :func:`mjplan.limits.motion_rates` uses
    (position bounds, central velocity, second difference, five-point jerk).
    ``price``: mjplan's snap price on its held end elements, added to the objective
    (``--objective priced``; :func:`_price` measures it).
    """
    import casadi as ca

    a, b = i0 + 1 + inside, i_f - 1 - inside  # free samples; the rest is the nominal's
    # at a trajectory's end, fewer nominal samples are there to hold
    lo, hi = max(0, a - HELD - STENCIL), min(len(q_nom) - 1, b + HELD + STENCIL)
    n = q_nom.shape[1]
    free = ca.SX.sym("q", b - a + 1, n)
    rows = [ca.DM(q_nom[k]).T for k in range(lo, a)] + [free[k, :] for k in range(b - a + 1)]
    rows += [ca.DM(q_nom[k]).T for k in range(b + 1, hi + 1)]
    Qs = ca.DM(np.sqrt(Q))
    cost: Any = 0  # a CasADi expression once a term is added
    for k in range(STENCIL, len(rows) - STENCIL):
        d3 = (rows[k + 2] - 2 * rows[k + 1] + 2 * rows[k - 1] - rows[k - 2]) / (2 * T**3)
        cost += T * ca.sumsqr(d3 * Qs.T)
    if price is not None:
        Qz = ca.DM(np.sqrt(Q[list(price.z)])).T
        for k in price.samples(i0, i_f):
            r = k - lo
            d4 = (
                rows[r + 2] - 4 * rows[r + 1] + 6 * rows[r] - 4 * rows[r - 1] + rows[r - 2]
            ) / T**4
            cost += price.turn**2 * T * ca.sumsqr(d4[0, list(price.z)] * Qz)
    g = []
    for k in range(b - a + 1):
        R, p = fk(free[k, :].T)
        xk = x[a + k]
        if task == "planar":  # x, y and the heading, as sin of the heading error
            g += [p[0] - xk[0], p[1] - xk[1], R[1, 0] * np.cos(xk[2]) - R[0, 0] * np.sin(xk[2])]
        elif task == "position":
            g += [p[0] - xk[0], p[1] - xk[1], p[2] - xk[2]]
        else:
            raise SystemExit(f"bench_peer compares planar and position tasks, not {task}")
    n_eq = len(g)
    lbg, ubg = [0.0] * n_eq, [0.0] * n_eq
    K = b - a + 1
    lbx, ubx = -np.inf * np.ones(K * n), np.inf * np.ones(K * n)
    if limits is not None:
        lbx, ubx = np.repeat(limits.lower, K), np.repeat(limits.upper, K)  # ca.vec: by joint
        first, last = a - lo, b - lo  # the free rows' places in ``rows``
        stencils = {  # reach either side, and the rate at row k
            "velocity": (1, lambda k: (rows[k + 1] - rows[k - 1]) / (2 * T)),
            "acceleration": (1, lambda k: (rows[k + 1] - 2 * rows[k] + rows[k - 1]) / T**2),
            "jerk": (
                STENCIL,
                lambda k: (
                    (rows[k + 2] - 2 * rows[k + 1] + 2 * rows[k - 1] - rows[k - 2]) / (2 * T**3)
                ),
            ),
        }
        for kind, (reach, rate) in stencils.items():
            bound = limits.of(cast(RateKind, kind))
            joints = np.flatnonzero(np.isfinite(bound))
            if not joints.size:
                continue
            for k in range(max(reach, first - reach), min(len(rows) - reach, last + reach + 1)):
                r = rate(k)
                for j in joints:
                    g.append(r[0, int(j)])
                    lbg.append(-float(bound[j]))
                    ubg.append(float(bound[j]))
    # in units of the nominal's cost: the raw jerk terms are ~1e14 and IPOPT's steps fail
    c0 = _squared(q_nom, T, Q, i0, i_f) + _price(q_nom, T, Q, i0, i_f, price)
    nlp = {"x": ca.vec(free), "f": cost / c0, "g": ca.vertcat(*g)}
    opts: dict[str, Any] = {
        "ipopt.tol": tol,
        "ipopt.print_level": 0,
        "ipopt.sb": "yes",
        "print_time": False,
        "ipopt.max_iter": 500,
        # the snap term's Hessian is (turn / T)^2 = 400 times the jerk term's: with the
        # default monotone barrier IPOPT's steps failed far from the optimum on 4 of 13
        # windows (rrrtt_constrained 1.279 .. 2.692: 42 times mjplan's objective; with the
        # adaptive barrier 1.004 times)
        **({"ipopt.mu_strategy": "adaptive"} if price is not None else {}),
    }
    solver = ca.nlpsol("peer", "ipopt", nlp, opts)

    def solve_once() -> tuple[np.ndarray, float, str]:
        start = time.perf_counter()
        sol = solver(
            x0=ca.vec(ca.DM(q_nom[a : b + 1])), lbg=ca.DM(lbg), ubg=ca.DM(ubg), lbx=lbx, ubx=ubx
        )
        wall = time.perf_counter() - start
        out = q_nom.copy()
        out[a : b + 1] = np.asarray(sol["x"]).reshape(n, b - a + 1).T
        return out, wall, str(solver.stats()["return_status"])

    return solve_once


@dataclasses.dataclass(frozen=True)
class SnapPrice:
    """mjplan's snap price on a window's held end elements, on the sample grid.

    ``turn^2`` times the integral of the Q-weighted squared snap of the z joints over each
    held element (``WindowProblem._snap_rows``), as ``T sum_k`` of the five-point snap
    over the samples inside them (:meth:`samples`). It leaves out the two samples next to
    each end, whose stencils reach the nominal's, where the snap of a turn is largest: on
    three rrrrr_constrained windows (their first mesh's optimum) it measured 81-88 % of
    mjplan's own integral, so the peer pays a little less for the same motion.

    Attributes:
        z: The window's z joints (indices).
        turn: ``optimizer.end_turn`` [s].
        held: Samples per held element (its length over the period).
    """

    z: tuple[int, ...]
    turn: float
    held: int

    def samples(self, i0: int, i_f: int) -> list[int]:
        """The samples inside the two held elements whose snap stencil sees only the
        window's samples."""
        return [*range(i0 + 2, i0 + self.held + 1), *range(i_f - self.held, i_f - 1)]


def _price(
    q: np.ndarray, T: float, Q: np.ndarray, i0: int, i_f: int, price: SnapPrice | None
) -> float:
    """The snap price of samples ``q`` (0 without a price)."""
    if price is None:
        return 0.0
    k = np.array(price.samples(i0, i_f))
    z = list(price.z)
    d4 = (q[k + 2] - 4 * q[k + 1] + 6 * q[k] - 4 * q[k - 1] + q[k - 2])[:, z] / T**4
    return float(price.turn**2 * T * np.einsum("kn,n,kn->", d4, Q[z], d4))


def _window_jerk(q: np.ndarray, T: float, Q: np.ndarray, i0: int, i_f: int) -> np.ndarray:
    """The five-point jerk norm over the window and the stencil's reach."""
    return instantaneous_cost(q, T, Q)[max(0, i0 - STENCIL - HELD) : i_f + STENCIL + HELD + 1]


def _squared(q: np.ndarray, T: float, Q: np.ndarray, i0: int, i_f: int) -> float:
    """The squared measure over the window and the stencil's reach (the report's)."""
    inst = _window_jerk(q, T, Q, i0, i_f)
    return float(T * inst @ inst)


def _peak(q: np.ndarray, T: float, Q: np.ndarray, i0: int, i_f: int) -> float:
    """The largest five-point jerk norm over the window and the stencil's reach."""
    return float(_window_jerk(q, T, Q, i0, i_f).max())


def _jump(q: np.ndarray, T: float, Q: np.ndarray, i0: int, i_f: int) -> float:
    """The largest change of the five-point jerk between neighbouring samples (Q-norm)
    within ``NEAR_END`` samples of either end of the window.

    Where a plan's jerk steps between two samples next to a junction (the peer's, right
    after the samples its ends hold), this is the size of the step. Only near the ends:
    inside a window the task's own blends (C2: their jerk steps) make both plans' jerk
    step where the path's does.
    """
    jerk = jerk_samples(q, T)  # row k is sample k + 2
    out = 0.0
    for a, b in ((i0 - 1, i0 + NEAR_END), (i_f - NEAR_END, i_f + 1)):
        a, b = max(a, 2), min(b, len(q) - 3)  # the samples with a five-point jerk
        d = np.diff(jerk[a - 2 : b - 1], axis=0)
        if len(d):
            out = max(out, float(np.sqrt(np.einsum("kn,n,kn->k", d, Q, d)).max()))
    return out


def _snap_price(problem: Problem, w: Window, wr: WindowResult) -> SnapPrice | None:
    """The snap price mjplan's window pays: on the z joints and the held end elements of
    its kept mesh iteration (None where it pays none: ``norm``, C2, a kept nominal)."""
    s = problem.optimizer
    if s.objective != "squared" or s.splice != "c3" or s.end_turn <= 0.0 or wr.kept is None:
        return None
    kept = wr.iterations[wr.kept]
    first, last = kept.elements[0], kept.elements[-1]
    if abs((first[1] - first[0]) - (last[1] - last[0])) > 1e-9:
        raise SystemExit(f"window {w.t0:.3f}: its end elements differ; are they held?")
    names = problem.robot.joint_names
    z = tuple(names.index(j) for j in kept.z_joints)
    return SnapPrice(z, s.end_turn, round((first[1] - first[0]) / problem.settings.period))


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--configs", nargs="+", default=THESIS)
    parser.add_argument("--tol", type=float, default=1e-8)
    parser.add_argument("--ends", choices=("c3", "positions"), default="c3")
    parser.add_argument("--repeats", type=int, default=3, help="runs per time (median)")
    parser.add_argument(
        "--objective",
        choices=("squared", "priced"),
        default="squared",
        help="priced: the peer also pays mjplan's snap price on the held end elements, and "
        "both are measured by that whole objective",
    )
    args = parser.parse_args()
    if args.repeats < 1:
        parser.error(f"--repeats {args.repeats}: need at least 1 round")
    inside = C3_INSIDE if args.ends == "c3" else 0
    cost_ratios, time_ratios = [], []
    checks: list[tuple[float, bool]] = []
    steps: list[tuple[float, float]] = []
    peaks: list[tuple[float, float]] = []
    jumps: list[tuple[float, float]] = []
    jerk_ratios: list[float] = []
    setup_ratios: list[float] = []
    restarts: list[float] = []  # mjplan from the peer's motion, over the peer's cost
    print(
        f"peer's ends: {args.ends}; objective: {args.objective}; "
        f"times: medians of {args.repeats} runs"
    )
    print(
        f"{'config':20s} {'window [s]':>15s} {'mjplan cost':>12s} {'peer cost':>12s} "
        f"{'ratio':>7s} {'mjplan [s]':>10s} {'peer [s]':>9s} {'peer/mjplan':>11s} "
        f"{'setup [s]':>10s} {'with setup':>11s} "
        f"{'step mjplan':>11s} {'step peer':>10s} {'peak mjplan':>11s} {'peak peer':>10s} "
        f"{'jump mjplan':>11s} {'jump peer':>10s}  status"
    )
    for name in args.configs:
        problem = build(load_config(ROOT / "configs" / f"{name}.yaml"))
        serial = dataclasses.replace(problem, workers=1)
        result = plan(serial)  # the windows (and a warm process for the timed rounds)
        fk = casadi_tool(problem.robot)
        T, Q = problem.settings.period, np.asarray(problem.settings.Q)
        limits = problem.settings.limits_of(problem.robot)
        nominal = result.nominal
        task = problem.task.name
        prices: list[SnapPrice | None] = [None] * len(result.windows)
        if args.objective == "priced":
            prices = [
                _snap_price(problem, w, wr)
                for w, wr in zip(result.windows, result.window_results, strict=True)
            ]
        peers, setup_s = [], []
        for w, pr in zip(result.windows, prices, strict=True):
            # what a CasADi user pays once per window before solving: the expression graph
            # and the solver (nlpsol derives the exact Hessian); measured once, not per round
            start = time.perf_counter()
            peers.append(
                peer_window(
                    fk, task, nominal.q, nominal.x, w.i0, w.i_f, T, Q, args.tol, inside, limits, pr
                )
            )
            setup_s.append(time.perf_counter() - start)
        # rounds of the plan and then every peer window, so that both sides' times are
        # taken over the same stretch of this shared machine's (varying) speed
        ours_s: list[list[float]] = [[] for _ in result.windows]
        peer_s: list[list[float]] = [[] for _ in result.windows]
        solved: list[tuple[np.ndarray, str]] = []
        for _ in range(args.repeats):
            again = plan(serial)
            if not np.array_equal(again.q, result.q):
                raise SystemExit(f"{name}: the repeated plans differ")
            for k, wr in enumerate(again.window_results):
                ours_s[k].append(wr.solve_s)
            solved = []
            for k, solve_once in enumerate(peers):
                q_k, wall_k, status_k = solve_once()
                peer_s[k].append(wall_k)
                solved.append((q_k, status_k))
        for k, w in enumerate(result.windows):
            q_peer, status = solved[k]
            ours_jerk, theirs_jerk = (_squared(q, T, Q, w.i0, w.i_f) for q in (result.q, q_peer))
            jerk_ratios.append(ours_jerk / theirs_jerk)
            ours = ours_jerk + _price(result.q, T, Q, w.i0, w.i_f, prices[k])
            theirs = theirs_jerk + _price(q_peer, T, Q, w.i0, w.i_f, prices[k])
            mine, wall = statistics.median(ours_s[k]), statistics.median(peer_s[k])
            # the peer's samples are a motion too: on the path, inside the limits
            track = float(tracking_errors(problem.robot, problem.task, q_peer, nominal.x).max())
            usage = limit_usage(q_peer, T, limits)
            checks.append((track, not usage.violations))
            cost_ratios.append(ours / theirs)
            time_ratios.append(wall / mine)
            setup_ratios.append((setup_s[k] + wall) / mine)
            # how far each moves the jerk off the nominal's where it joins it (the plan's
            # junction measure): mjplan's C3 splice matches it at the junction instant, the
            # peer's c3 ends at the junction samples, its positions ends not at all
            step = [
                max(j.jerk_step for j in junction_steps(q, nominal.q, nominal.t, Q, w.i0, w.i_f))
                for q in (result.q, q_peer)
            ]
            steps.append((step[0], step[1]))
            peak = [_peak(q, T, Q, w.i0, w.i_f) for q in (result.q, q_peer)]
            peaks.append((peak[0], peak[1]))
            jump = [_jump(q, T, Q, w.i0, w.i_f) for q in (result.q, q_peer)]
            jumps.append((jump[0] / peak[0], jump[1] / peak[1]))
            print(
                f"{name:20s} {w.t0:6.3f} .. {w.tf:6.3f} {ours:12.5g} {theirs:12.5g} "
                f"{ours / theirs:7.4f} {mine:10.3f} {wall:9.3f} {wall / mine:11.1f} "
                f"{setup_s[k]:10.3f} {(setup_s[k] + wall) / mine:11.1f} "
                f"{step[0]:11.4g} {step[1]:10.4g} {peak[0]:11.4g} {peak[1]:10.4g} "
                f"{jump[0] / peak[0]:11.3f} {jump[1] / peak[1]:10.3f}  {status}",
                flush=True,
            )
            if ours / theirs > 1.01:
                again_w = optimize_window(
                    problem.robot,
                    problem.task,
                    problem.trajectory,
                    w,
                    (nominal.t, nominal.q),
                    Q,
                    problem.optimizer,
                    start=q_peer[w.i0 : w.i_f + 1],
                )
                if again_w.samples is None:
                    restarts.append(float("nan"))  # counted, never within 1 %
                    print(f"{'':20s} from the peer's motion: no samples ({again_w.status})")
                    continue
                q_again = result.q.copy()
                q_again[w.i0 : w.i_f + 1] = again_w.samples
                cost = _squared(q_again, T, Q, w.i0, w.i_f) + _price(
                    q_again, T, Q, w.i0, w.i_f, prices[k]
                )
                restarts.append(cost / theirs)
                print(
                    f"{'':20s} from the peer's motion: mjplan {cost:12.5g}, ratio "
                    f"{cost / theirs:.4f} to the peer's, {again_w.solve_s:.3f} s "
                    f"({again_w.status})",
                    flush=True,
                )
    within = sum(r <= 1.01 for r in cost_ratios)
    print()
    print(
        f"windows {len(cost_ratios)}: mjplan within 1 % of the peer's cost (or lower) on "
        f"{within}; median cost ratio mjplan/peer {statistics.median(cost_ratios):.4f}, "
        f"worst {max(cost_ratios):.4f}"
    )
    if restarts:
        print(
            f"of the {len(restarts)} windows more than 1 % above the peer, mjplan started from "
            f"the peer's motion ends within 1 % of the peer's cost (or lower) on "
            f"{sum(r <= 1.01 for r in restarts)} (ratios "
            f"{', '.join(f'{r:.4f}' for r in restarts)}; where it does, the default start and "
            f"the peer's found the minima of different basins)"
        )
    short = sum(r < 0.99 for r in cost_ratios)
    print(
        f"the peer ended more than 1 % above mjplan on {short} windows (short of the optimum "
        f"there: see its status)"
    )
    if args.objective == "priced":
        print(
            f"the jerk's part alone (without the snap price): within 1 % on "
            f"{sum(r <= 1.01 for r in jerk_ratios)}; median ratio "
            f"{statistics.median(jerk_ratios):.4f}, worst {max(jerk_ratios):.4f}"
        )
    print(
        f"peer's samples: worst tracking error {max(c[0] for c in checks):.1e} [m or rad], "
        f"inside the limits in {sum(c[1] for c in checks)} of {len(checks)} windows"
    )
    worse = sum(b > a for a, b in steps)
    print(
        f"junction jerk step (largest of the two ends, Q-norm off the nominal's jerk): the "
        f"peer's is larger on {worse} of {len(steps)} windows; median peer/mjplan "
        f"{statistics.median(b / max(a, 1e-300) for a, b in steps):.2f}"
    )
    print(
        f"peak jerk norm over the window: the peer's is higher on "
        f"{sum(b > a for a, b in peaks)} of {len(peaks)} windows; median peer/mjplan "
        f"{statistics.median(b / a for a, b in peaks):.3f}, "
        f"largest {max(b / a for a, b in peaks):.3f}"
    )
    print(
        f"largest one-sample jerk change next to the window's ends, as a fraction of its "
        f"peak: the peer's is larger on {sum(b > a for a, b in jumps)} of {len(jumps)} "
        f"windows; "
        f"median mjplan {statistics.median(a for a, _ in jumps):.3f}, peer "
        f"{statistics.median(b for _, b in jumps):.3f}; largest mjplan "
        f"{max(a for a, _ in jumps):.3f}, peer {max(b for _, b in jumps):.3f}"
    )
    print(
        f"median time ratio peer/mjplan {statistics.median(time_ratios):.1f} "
        f"(min {min(time_ratios):.1f}, max {max(time_ratios):.1f}; the target is >= 10); "
        f"at least 10 on {sum(r >= 10 for r in time_ratios)} of {len(time_ratios)} windows"
    )
    print(
        f"with the peer's setup (its NLP and solver, built once per window; one measurement "
        f"each): median (setup + solve)/mjplan {statistics.median(setup_ratios):.1f} (min "
        f"{min(setup_ratios):.1f}); at least 10 on {sum(r >= 10 for r in setup_ratios)} of "
        f"{len(setup_ratios)} windows"
    )


if __name__ == "__main__":
    main()
