r"""Bounded inverse kinematics: configurations on a task value inside the joint limits.

Two problems on the box :math:`l \le q \le u` of the joint limits:

* **reach**: find q with :math:`\|x \ominus f(q)\| \le` tol. Levenberg-Marquardt steps;
  a step that would leave the box is replaced by the box-constrained quadratic program of
  the same model (:mod:`mjplan.qp`), so a joint that meets its limit stops there and the
  other joints carry on (an unbounded step followed by clipping would push the clipped
  joint back out every time). When one start stalls, others are tried: the guesses given,
  then seeded random configurations inside the box.
* **prefer**: among the configurations on x inside the box, the one nearest a preferred
  pose in a weighted norm, :math:`\min \tfrac12 \|q - q_p\|_W^2` s.t. :math:`f(q) = x`,
  by an SQP whose subproblem keeps the linearized task as equality rows, the box, and a
  trust region; each step is brought back onto the task by the reach iteration.

Revolute joints take the turn (a multiple of :math:`2\pi`) nearest the preferred pose that
their limits allow: the tool does not move, and the nominal planner then starts as near
as it can to the middle of each stroke rather than a few turns away from it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from mjplan.exceptions import MjplanError, TaskSpaceError
from mjplan.limits import stroke
from mjplan.qp import QpError, solve_qp
from mjplan.robot import Robot
from mjplan.tasks import TaskSpace

FloatArray = NDArray[np.float64]

#: Task error norm below which a value counts as reached [m or rad].
REACH_TOL = 1e-10
# restarts of the best start where no start reached the task (see reach)
_RESTARTS = 3


class UnreachableError(MjplanError):
    """A task value no configuration inside the joint limits reaches.

    Attributes:
        index: Index of the via point.
        residual: The smallest task error found [m or rad].
        pinned: Names of the joints at a limit in the closest configuration found.
    """

    def __init__(
        self, message: str, index: int, residual: float, pinned: tuple[str, ...] = ()
    ) -> None:
        super().__init__(message)
        self.index = index
        self.residual = residual
        self.pinned = pinned


@dataclass(frozen=True)
class IkResult:
    """Outcome of :func:`reach` or :func:`start_pose`.

    Attributes:
        q: The configuration (the best found when not ``reached``) [rad or m].
        residual: Its task error norm [m or rad].
        reached: Whether ``residual`` is within the tolerance asked for.
        iterations: Iterations over all starts.
        starts: Starts tried.
        pinned: Indices of the joints at one of their limits.
    """

    q: FloatArray
    residual: float
    reached: bool
    iterations: int
    starts: int
    pinned: tuple[int, ...]


def _error_jacobian(
    robot: Robot, task: TaskSpace, q: FloatArray, x: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Task error ``x (-) f(q)`` and task Jacobian at q (one Pinocchio pass)."""
    J6 = pin.computeFrameJacobian(
        robot.model, robot.data, q, robot.tool_frame_id, pin.LOCAL_WORLD_ALIGNED
    )
    M = robot.data.oMf[robot.tool_frame_id]
    return task.error(task.value(M), x), task.jacobian(np.asarray(J6), M.rotation)


def _pinned(q: FloatArray, lower: FloatArray, upper: FloatArray) -> tuple[int, ...]:
    eps = 1e-9 * (1.0 + np.abs(q))
    at = (np.isfinite(lower) & (q <= lower + eps)) | (np.isfinite(upper) & (q >= upper - eps))
    return tuple(int(i) for i in np.flatnonzero(at))


def _box_step(H: FloatArray, g: FloatArray, lo: FloatArray, hi: FloatArray) -> FloatArray | None:
    """Minimize ``d'Hd/2 - g'd`` over the box ``lo <= d <= hi`` (closed form when inside)."""
    d = np.asarray(np.linalg.solve(H, g), dtype=float)
    if np.all(d >= lo) and np.all(d <= hi):
        return d
    scale = float(np.max(np.diag(H)))  # Clarabel sees O(1) data; the minimizer is unchanged
    try:
        return solve_qp(H / scale, -g / scale, lower=lo, upper=hi)
    except QpError:
        # a model too ill-conditioned to solve to tolerance: the clipped step, which the
        # caller accepts only if it lowers the task error
        return np.clip(d, lo, hi)


def _reach_from(
    robot: Robot,
    task: TaskSpace,
    x: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    q0: FloatArray,
    tol: float,
    max_iter: int,
) -> tuple[FloatArray, float, int]:
    """Levenberg-Marquardt inside the box from one start; returns (q, residual, iterations)."""
    q = np.clip(q0, lower, upper)
    e, J = _error_jacobian(robot, task, q, x)
    norm = float(np.linalg.norm(e))
    lam = 1e-3
    it = 0
    while it < max_iter and norm > tol:
        it += 1
        JtJ = J.T @ J
        # Marquardt's scaling: damping in units of each joint's own effect on the task
        D = np.maximum(np.diag(JtJ), 1e-9 * (1.0 + np.trace(JtJ)))
        d = _box_step(JtJ + lam * np.diag(D), J.T @ e, lower - q, upper - q)
        if d is None:  # pragma: no cover - d = 0 is always feasible
            break
        q_new = np.clip(q + d, lower, upper)
        e_new, J_new = _error_jacobian(robot, task, q_new, x)
        n_new = float(np.linalg.norm(e_new))
        if n_new < norm:
            q, e, J, norm = q_new, e_new, J_new, n_new
            lam = max(lam / 3.0, 1e-12)
        else:
            lam *= 4.0
            if lam > 1e8:  # no descent left: a local minimum of the error in the box
                break
    return q, norm, it


def _nearest_turn(
    robot: Robot, q: FloatArray, ref: FloatArray, lower: FloatArray, upper: FloatArray
) -> FloatArray:
    """Shift each revolute joint by whole turns toward ``ref``, staying inside its limits."""
    out = q.copy()
    two_pi = 2.0 * np.pi
    for i, joint in enumerate(robot.chain):
        if joint.kind != "revolute":
            continue
        k = np.round((ref[i] - q[i]) / two_pi)
        for cand in (k, k - 1, k + 1, 0.0):  # nearest first, then its neighbours
            v = q[i] + cand * two_pi
            if lower[i] <= v <= upper[i]:
                out[i] = v
                break
    return out


def random_configurations(
    lower: FloatArray, upper: FloatArray, count: int, rng: np.random.Generator
) -> FloatArray:
    """Uniform configurations in the central 80 % of each stroke (+-pi where unbounded)."""
    centre, half = stroke(lower, upper, unbounded=np.pi / 0.8)
    return np.asarray(centre + rng.uniform(-0.8, 0.8, (count, centre.size)) * half, dtype=float)


#: Random poses inside the limits on which :func:`require_task_rank` looks for a task
#: direction the tool cannot move along.
RANK_POSES = 32

#: A task Jacobian whose smallest singular value is below this fraction of its largest
#: has lost a rank (round-off leaves about 1e-16 of a structural zero).
_RANK_RTOL = 1e-9

_ROW_NAMES = {
    "planar": ("x", "y", "theta"),
    "position": ("x", "y", "z"),
    "pose": ("x", "y", "z", "rx", "ry", "rz"),
    "axis": ("x", "y", "z", "the axis u", "the axis v"),
}


def require_task_rank(robot: Robot, task: TaskSpace, lower: FloatArray, upper: FloatArray) -> None:
    """Refuse a task space with a direction the tool cannot move along in any pose.

    A planar robot given the ``position`` task, say, has a zero z row in its task Jacobian
    at every pose: every path is then a singularity, and the nominal would advise moving it
    away from the workspace boundary. Checked on :data:`RANK_POSES` random poses inside the
    limits (seeded: the same answer each run); a robot that keeps the task's full rank at
    any one of them passes. A pose where the Jacobian is not finite (the planar task's
    angle, with the tool's x axis vertical) is not judged; with none judged it passes.

    Raises:
        TaskSpaceError: The Jacobian lost a rank at every pose tried; the message names the
            direction (in the task's velocity rows) and the rank.
    """
    rng = np.random.default_rng(0)
    Js = []
    for q in random_configurations(lower, upper, RANK_POSES, rng):
        J6 = pin.computeFrameJacobian(
            robot.model, robot.data, q, robot.tool_frame_id, pin.LOCAL_WORLD_ALIGNED
        )
        with np.errstate(all="ignore"):  # a warning on stderr would break the one line
            J = task.jacobian(np.asarray(J6), robot.data.oMf[robot.tool_frame_id].rotation)
        if not np.isfinite(J).all():  # the planar angle of a vertical tool x axis: no answer
            continue
        s = np.linalg.svd(J, compute_uv=False)
        if s[-1] > _RANK_RTOL * max(float(s[0]), 1e-300):
            return
        Js.append(J)
    if not Js:
        return
    names = _ROW_NAMES[task.name]
    scale = max(float(np.abs(J).max()) for J in Js)
    # rows zero at every pose name the lost directions; else the common null direction
    zero = [i for i in range(task.m) if all(np.abs(J[i]).max() <= _RANK_RTOL * scale for J in Js)]
    if zero:
        labels = [names[i] for i in zero]
        along = ", ".join(labels[:-1]) + " and " + labels[-1] if len(labels) > 1 else labels[0]
    else:
        V = np.linalg.eigh(sum(J @ J.T for J in Js))[1]
        u = V[:, 0] / V[np.argmax(np.abs(V[:, 0])), 0]
        terms = [(c, names[i]) for i, c in enumerate(u) if abs(c) > 1e-6]
        along = "".join(
            ("-" if c < 0 else "+" if k else "")
            + (" " if k else "")
            + (f"{abs(c):.3g} " if abs(abs(c) - 1.0) > 1e-6 else "")
            + name
            + " "
            for k, (c, name) in enumerate(terms)
        ).strip()
    rank = max(int(np.linalg.matrix_rank(J, tol=_RANK_RTOL * scale)) for J in Js)
    raise TaskSpaceError(
        f"robot {robot.name!r} cannot move its tool frame {robot.tool_frame!r} along "
        f"{along} of the {task.name} task space in any pose: its task Jacobian has rank "
        f"{rank} of {task.m} at each of {len(Js)} poses tried inside the limits; choose "
        "a task space whose every direction the robot moves in (a robot in the x-y plane: "
        "planar) or a tool frame that moves along it"
    )


def reach(
    robot: Robot,
    task: TaskSpace,
    x: ArrayLike,
    lower: ArrayLike,
    upper: ArrayLike,
    guesses: Sequence[ArrayLike],
    *,
    rng: np.random.Generator | None = None,
    random_starts: int = 16,
    tol: float = REACH_TOL,
    max_iter: int = 100,
) -> IkResult:
    """Find a configuration on task value ``x`` inside the box ``[lower, upper]``.

    Args:
        robot: The robot.
        task: The task space.
        x: The task value to reach.
        lower: Lower joint limits (``-inf`` for none) [rad or m].
        upper: Upper joint limits (``inf`` for none).
        guesses: Starts to try first, in order (for example the previous via point's pose).
        rng: Source of the random starts tried after the guesses (default: seeded with 0,
            so the result is reproducible).
        random_starts: How many random starts to try at most.
        tol: Task error norm that counts as reached.
        max_iter: Iterations per start.

    Returns:
        The first configuration that reaches ``x``, or the one with the smallest residual
        (``reached`` False) when none does.
    """
    lo, hi = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    xt = task.check_value(x, "task value")
    gen = rng if rng is not None else np.random.default_rng(0)
    starts = [np.asarray(g, dtype=float) for g in guesses]
    best: tuple[FloatArray, float] | None = None
    total = 0
    count = 0
    pending = list(starts)
    randoms_left = random_starts
    while pending or randoms_left > 0:
        if not pending:
            pending.extend(random_configurations(lo, hi, min(4, randoms_left), gen))
            randoms_left -= min(4, randoms_left)
        q0 = pending.pop(0)
        count += 1
        q, res, it = _reach_from(robot, task, xt, lo, hi, q0, tol, max_iter)
        total += it
        if best is None or res < best[1]:
            best = (q, res)
        if res <= tol:
            break
    if best is None:  # pragma: no cover - random_starts >= 1 or guesses given
        raise ValueError("reach needs at least one start")
    q, res = best
    # near a singular solution the error falls slowly and the damping builds up: the best
    # start ran out of iterations at 6.5e-7 on a talos via point, and restarted from there
    # (the damping reset) it reaches 3.6e-11 in 43 iterations
    for _ in range(_RESTARTS):
        if res <= tol:
            break
        q_more, res_more, it = _reach_from(robot, task, xt, lo, hi, q, tol, max_iter)
        total += it
        if not res_more < 0.5 * res:  # no progress: a minimum of the error, not a slow one
            break
        q, res = q_more, res_more
    return IkResult(q, res, res <= tol, total, count, _pinned(q, lo, hi))


def _prefer(
    robot: Robot,
    task: TaskSpace,
    x: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    q: FloatArray,
    q_pref: FloatArray,
    weights: FloatArray,
    tol: float,
    max_iter: int,
) -> tuple[FloatArray, int]:
    """SQP toward the preferred pose on the task, inside the box; q starts on the task."""

    def obj(qq: FloatArray) -> float:
        return 0.5 * float(np.sum(weights * (qq - q_pref) ** 2))

    f = obj(q)
    radius = 0.5
    it = 0
    W = np.diag(weights)
    while it < max_iter and radius > 1e-10:
        it += 1
        e, J = _error_jacobian(robot, task, q, x)
        g = weights * (q - q_pref)
        lo = np.maximum(lower - q, -radius)
        hi = np.minimum(upper - q, radius)
        # closed form of min (q+d-qp)'W(q+d-qp)/2 s.t. J d = e; the QP when it leaves the box
        Wi = 1.0 / weights
        M, rhs = (J * Wi) @ J.T, e + J @ (Wi * g)
        try:
            y = np.linalg.solve(M, rhs)
        except np.linalg.LinAlgError:
            # J loses rank at q (a singular pose): the least-squares step, which the
            # projection after it brings back onto the task
            y = np.linalg.lstsq(M, rhs, rcond=None)[0]
        d: FloatArray | None = Wi * (J.T @ y) - Wi * g
        if d is not None and (np.any(d < lo) or np.any(d > hi)):
            try:
                d = solve_qp(W, g, lower=lo, upper=hi, A=J, b=e)
            except QpError:
                d = None  # treated as infeasible at this radius
        if d is None:  # the linearized task leaves the box within this radius
            radius *= 0.5
            continue
        if float(np.max(np.abs(d))) < 1e-12:
            break
        q_try, res, _ = _reach_from(robot, task, x, lower, upper, q + d, tol, 30)
        f_try = obj(q_try)
        if res > tol or f_try >= f:
            radius = 0.5 * float(np.max(np.abs(d)))
            continue
        decrease = f - f_try
        q, f = q_try, f_try
        if decrease <= 1e-12 * (1.0 + f):
            break
        radius = min(2.0 * radius, 10.0)
    return q, it


def start_pose(
    robot: Robot,
    task: TaskSpace,
    x: ArrayLike,
    lower: ArrayLike,
    upper: ArrayLike,
    q_pref: ArrayLike,
    weights: ArrayLike,
    guesses: Sequence[ArrayLike] = (),
    *,
    rng: np.random.Generator | None = None,
    tol: float = REACH_TOL,
    max_iter: int = 60,
    polish_starts: int = 4,
) -> IkResult:
    """A configuration on ``x`` inside the limits, as near ``q_pref`` as the task allows.

    Args:
        robot: The robot.
        task: The task space.
        x: The task value (the first via point).
        lower: Lower joint limits [rad or m].
        upper: Upper joint limits [rad or m].
        q_pref: The preferred pose (a seed, or the middle of each stroke).
        weights: Diagonal of the weighted norm ``||q - q_pref||_W`` [1/rad^2 or 1/m^2].
        guesses: Starts for the reach iteration, tried after ``q_pref``.
        rng: Source of random starts (see :func:`reach`).
        tol: Task error norm that counts as reached.
        max_iter: Iterations of the preference SQP.
        polish_starts: How many reached configurations the preference SQP starts from
            (the nearest result is kept).

    Returns:
        The pose; ``reached`` False (and the best residual) when no start reaches ``x``.
    """
    lo, hi = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    qp = np.asarray(q_pref, dtype=float)
    w = np.asarray(weights, dtype=float)
    xt = task.check_value(x, "task value")
    gen = rng if rng is not None else np.random.default_rng(0)
    first = reach(robot, task, xt, lo, hi, [qp, *guesses], rng=gen, tol=tol)
    if not first.reached:
        return first
    # The preference problem has stationary points that are not minima (a stretched arm
    # whose macro joints cannot move the tool along the path): polish a few reached starts
    # and keep the nearest.
    candidates = [first.q]
    tries = 0
    while len(candidates) < polish_starts and tries < 4 * polish_starts:
        tries += 1
        q0 = random_configurations(lo, hi, 1, gen)[0]
        q, res, _ = _reach_from(robot, task, xt, lo, hi, q0, tol, 100)
        if res <= tol:
            candidates.append(q)
    best: tuple[float, FloatArray] | None = None
    total = first.iterations
    for cand in candidates:
        q = _nearest_turn(robot, cand, qp, lo, hi)
        q, it = _prefer(robot, task, xt, lo, hi, q, qp, w, tol, max_iter)
        q = _nearest_turn(robot, q, qp, lo, hi)
        total += it
        f = float(np.sum(w * (q - qp) ** 2))
        if best is None or f < best[0] - 1e-12 * (1.0 + f):
            best = (f, q)
    if best is None:  # pragma: no cover - candidates holds first.q
        raise ValueError("no candidate")
    q = best[1]
    res = float(np.linalg.norm(_error_jacobian(robot, task, q, xt)[0]))
    return IkResult(q, res, res <= tol, total, first.starts + tries, _pinned(q, lo, hi))
