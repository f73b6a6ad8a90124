r"""The self-motion manifold: the choice of z, the closure of q_m, and the initial guess.

Algorithm 3.2 chooses as z the r joints that best span the null space of J; the other m
joints, :math:`q_m`, close the kinematics :math:`f(z, q_m) = x(t)` (Newton), and their
derivatives follow from the task derivatives (eqs 2.2.18, 2.3.13, 2.3.14 with the complete
:math:`J''`):

.. math::
    J_m q_m' = x' - J_z z', \quad
    J_m q_m'' = x'' - J' q' - J_z z'', \quad
    J_m q_m''' = x''' - 2 J' q'' - J'' q' - J_z z'''.

The sensitivity of :math:`q'''` to :math:`(z, z', z'', z''')` at a node comes from the same
equations linearized, :math:`\sum_{j \le k} \partial x^{(k)}/\partial q^{(j)}\,\delta q^{(j)}
= 0`, solved order by order (the system is block lower-triangular with :math:`J` on its
diagonal): this is what makes the analytic gradient cheap.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import combinations
from typing import Any, cast

import numpy as np
from numpy.typing import NDArray

from mjplan._jit import njit
from mjplan.dense import chol, chol_apply, lu_solve, sym_bt
from mjplan.exceptions import MjplanError
from mjplan.kinematics import (
    chain_state,
    jacobian_jets,
    kernel_constants,
    state_work,
    task_error_jacobian,
    task_kernel_args,
    task_partials,
    task_value_jacobian,
)
from mjplan.projection import weight_factor
from mjplan.robot import Robot
from mjplan.tasks import TaskSpace

FloatArray = NDArray[np.float64]


class ClosureError(MjplanError):
    """The closure of q_m did not converge at some node (the manifold chart broke down).

    Attributes:
        failed: Indices of the states of the batch that did not converge (empty when not
            known).
    """

    def __init__(self, message: str, failed: NDArray[np.intp] | None = None) -> None:
        super().__init__(message)
        self.failed = np.zeros(0, dtype=np.intp) if failed is None else failed


@dataclass(frozen=True)
class Parametrization:
    """A split of the joints into z (free, on the manifold) and q_m (closing the task).

    Attributes:
        z: Indices of the z joints (r of them), ascending.
        m: Indices of the closing joints, ascending.
        sigma: Smallest singular value of the null-space rows of z (the choice's quality).
    """

    z: tuple[int, ...]
    m: tuple[int, ...]
    sigma: float


def choose_z(J: FloatArray, r: int) -> Parametrization:
    """Choose the r joints that best span the null space of J (Algorithm 3.2).

    With N an orthonormal null-space basis of J (n x r), the rows of N for a set of joints
    form an r x r matrix; the set whose matrix has the largest smallest singular value
    parametrizes the manifold best (and leaves the best-conditioned J_m).
    """
    n = J.shape[1]
    _, _, Vt = np.linalg.svd(J)
    N = Vt[n - r :].T
    best: Parametrization | None = None
    for combo in combinations(range(n), r):
        s = float(np.linalg.svd(N[list(combo)], compute_uv=False)[-1])
        if best is None or s > best.sigma + 1e-12:
            rest = tuple(i for i in range(n) if i not in combo)
            best = Parametrization(z=tuple(combo), m=rest, sigma=s)
    if best is None:  # r >= 1 guaranteed by the caller
        raise MjplanError("no parametrization: the robot has no redundancy")
    return best


def chart_quality(J: FloatArray, z: tuple[int, ...]) -> FloatArray:
    """Algorithm 3.2's measure of a choice of z, at each state of a batch.

    Args:
        J: Task Jacobians, shape (B, m, n).
        z: Indices of the z joints.

    Returns:
        The smallest singular value of the z rows of an orthonormal null-space basis of J,
        shape (B,): 1 at best, 0 where the z joints do not parametrize the self-motion (J_m
        singular; the closure's derivatives blow up as it approaches 0).
    """
    n, r = J.shape[2], len(z)
    _, _, Vt = np.linalg.svd(J)
    N = np.swapaxes(Vt[:, n - r :, :], 1, 2)  # (B, n, r)
    return cast(FloatArray, np.linalg.svd(N[:, list(z), :], compute_uv=False)[:, -1])


def choose_z_along(J: FloatArray, r: int) -> Parametrization:
    """Choose the r joints whose worst chart quality over a batch of states is the largest.

    Algorithm 3.2 applied to a whole motion instead of its first pose: the re-parametrization
    the thesis proposes (chapter 7) when the first choice degrades inside a window.

    Args:
        J: Task Jacobians along the motion, shape (B, m, n).
        r: Degree of redundancy.
    """
    n = J.shape[2]
    best: Parametrization | None = None
    for combo in combinations(range(n), r):
        s = float(chart_quality(J, combo).min())
        if best is None or s > best.sigma + 1e-12:
            rest = tuple(i for i in range(n) if i not in combo)
            best = Parametrization(z=combo, m=rest, sigma=s)
    if best is None:  # r >= 1 guaranteed by the caller
        raise MjplanError("no parametrization: the robot has no redundancy")
    return best


@dataclass(frozen=True)
class Closure:
    """Joint motion at a batch of nodes, closed on the task, with its sensitivity.

    Attributes:
        q: Joint jets (q, q', q'', q'''), shape (4, B, n).
        J: Task Jacobians at the positions, shape (B, m, n).
        dq: Sensitivity of every derivative to z's: ``dq[k, b, :, d, :]`` is
            d q^(k) / d z^(d) at node b, shape (4, B, n, 4, r) (zero for d > k); None if not
            asked. Limits on q, q', q'' linearize through ``dq[0..2]``.
    """

    q: FloatArray
    J: FloatArray
    dq: FloatArray | None

    @property
    def S(self) -> FloatArray | None:
        """Sensitivity of q''' to (z, z', z'', z'''), shape (B, n, 4, r); None if not asked."""
        return None if self.dq is None else self.dq[3]


# Newton steps longer than this (in joint units, rad or m) are shortened: a first step that
# long leaves the region where the linearization means anything and can land the closure on
# another branch of the inverse kinematics.
MAX_NEWTON_STEP = 0.5
# Round-off floor: an error the line search cannot lower any further is accepted when it is
# below this (it moves the five-point jerk by ~1e-10 / T^3 ~ 0.1 at T = 1 ms).
_STALL_TOL = 1e-10
_HALVINGS = 12


@njit
def _newton_states(
    kind: int,
    q: FloatArray,
    x: FloatArray,
    least_norm: bool,
    mi: NDArray[np.int64],
    Linv_t: FloatArray,
    chart: FloatArray,
    tool_axis: FloatArray,
    chain: tuple[Any, ...],
    tol: float,
    max_iter: int,
    max_step: float,
    halvings: int,
    J_out: FloatArray,
    e_out: FloatArray,
    stalled: NDArray[np.bool_],
) -> None:  # pragma: no cover - compiled; tested through close_positions and project_batch
    """Drive each state's task error to zero by Newton steps with backtracking, in place.

    State b starts at ``q[b]`` and moves to where its task error ``x[b] (-) f(q)`` has no
    component above ``tol``. Each step is the Newton step, on the joints ``mi`` alone
    (``J[:, mi] d = e``) or, with ``least_norm``, the least-``||d||_Q`` one over every joint
    (``d = L^-T (J L^-T)^+ e``, ``Linv_t`` being ``L^-T`` for ``Q = L L^T``); it is
    shortened to ``max_step`` and halved, at most ``halvings`` times, until the error's norm
    decreases (an Armijo test, for which the Newton direction is a descent direction).
    Compared with the plain iteration this cannot diverge: a state either converges, or
    stalls where no step lowers its error (a singular point of the chart: ``stalled[b]``),
    or runs out of its ``max_iter`` steps. Writes the final positions into q, their task
    Jacobians into ``J_out`` and errors into ``e_out``.
    """
    B, n = q.shape
    m = J_out.shape[1]
    nm = mi.size
    # unpacked once, and the two kernels called here: see state_work
    revolute, Rf, pf, axis, RfU, RfU2, RfI, Rf_axis, tool_R, tool_p, tool_parent, binom = chain
    qjet, R, p, Jv, Jw, cw = state_work(n)
    trial = qjet[0, 0]  # the positions chain_state evaluates
    zero = np.int64(0)  # not the constant 0: numba compiles a callee once per argument type
    e_t = np.zeros(m)
    J_t = np.zeros((m, n))
    d = np.zeros(n)
    Jm = np.zeros((m, nm))
    dm = np.zeros(nm)
    aty = np.zeros(n)
    A = np.zeros((m, n))
    G = np.zeros((m, m))
    L = np.zeros((m, m))
    y = np.zeros((m, 1))
    rhs = np.zeros((m, 1))
    for b in range(B):
        e = e_out[b]
        J = J_out[b]
        for j in range(n):
            trial[j] = q[b, j]
        chain_state(
            qjet, zero, revolute, Rf, pf, axis, RfU, RfU2, RfI, Rf_axis, tool_R, tool_p,
            tool_parent, binom, cw, R, p, Jv, Jw,
        )  # fmt: skip
        task_error_jacobian(
            kind, R[0, 0], p[0, 0], Jv[0, 0], Jw[0, 0], x[b], chart, tool_axis, e, J
        )
        norm = 0.0
        for r in range(m):
            norm += e[r] * e[r]
        norm = np.sqrt(norm)
        for _ in range(max_iter):
            worst = 0.0
            for r in range(m):
                worst = max(worst, abs(e[r]))
            if worst <= tol:
                break
            if least_norm:
                for r in range(m):
                    rhs[r, 0] = e[r]
                    for j in range(n):
                        acc = 0.0
                        for k in range(n):
                            acc += J[r, k] * Linv_t[k, j]
                        A[r, j] = acc
                sym_bt(A, A, G)
                if not chol(G, L):
                    stalled[b] = True
                    break
                chol_apply(L, rhs, y)
                for j in range(n):  # A^T y, then L^-T of it
                    acc = 0.0
                    for r in range(m):
                        acc += A[r, j] * y[r, 0]
                    aty[j] = acc
                for k in range(n):
                    acc = 0.0
                    for j in range(n):
                        acc += Linv_t[k, j] * aty[j]
                    d[k] = acc
            else:
                for r in range(m):
                    for a in range(nm):
                        Jm[r, a] = J[r, mi[a]]
                if not lu_solve(Jm, e, dm):
                    stalled[b] = True
                    break
                for j in range(n):
                    d[j] = 0.0
                for a in range(nm):
                    d[mi[a]] = dm[a]
            longest = 0.0
            for j in range(n):
                longest = max(longest, abs(d[j]))
            scale = min(1.0, max_step / max(longest, 1e-300))
            alpha = 1.0
            moved = False
            for _ in range(halvings):
                for j in range(n):
                    trial[j] = q[b, j] + alpha * (scale * d[j])
                chain_state(
                    qjet, zero, revolute, Rf, pf, axis, RfU, RfU2, RfI, Rf_axis, tool_R,
                    tool_p, tool_parent, binom, cw, R, p, Jv, Jw,
                )  # fmt: skip
                task_error_jacobian(
                    kind, R[0, 0], p[0, 0], Jv[0, 0], Jw[0, 0], x[b], chart, tool_axis, e_t, J_t
                )
                n_t = 0.0
                w_t = 0.0
                for r in range(m):
                    n_t += e_t[r] * e_t[r]
                    w_t = max(w_t, abs(e_t[r]))
                n_t = np.sqrt(n_t)
                if n_t <= (1.0 - 1e-4 * alpha) * norm or w_t <= tol:
                    for j in range(n):
                        q[b, j] = trial[j]
                    for r in range(m):
                        e[r] = e_t[r]
                        for j in range(n):
                            J[r, j] = J_t[r, j]
                    norm = n_t
                    moved = True
                    break
                alpha *= 0.5
            if not moved:
                stalled[b] = True
                break


def _newton(
    robot: Robot,
    task: TaskSpace,
    q: FloatArray,
    x_value: FloatArray,
    *,
    mi: tuple[int, ...] = (),
    Q: FloatArray | None = None,
    tol: float,
    max_iter: int,
    what: str,
) -> tuple[FloatArray, FloatArray]:
    """Run :func:`_newton_states` on a batch; return the positions (B, n) and Jacobians.

    On the joints ``mi`` alone, or with ``Q`` the least-``||dq||_Q`` steps on every joint.

    Raises:
        ClosureError: Some state did not converge; the message gives the largest error, the
            number of such states and whether the iteration stalled or ran out of steps.
    """
    q = np.array(q, dtype=float)
    B, n = q.shape
    kind, chart, tool_axis = task_kernel_args(task)
    Linv_t = np.eye(n) if Q is None else np.linalg.inv(weight_factor(Q, n)).T
    J = np.zeros((B, task.m, n))
    e = np.zeros((B, task.m))
    stalled = np.zeros(B, dtype=bool)
    _newton_states(
        kind, q, np.ascontiguousarray(x_value, dtype=float), Q is not None,
        np.array(mi, dtype=np.int64), np.ascontiguousarray(Linv_t), chart, tool_axis,
        kernel_constants(robot), tol, max_iter, MAX_NEWTON_STEP, _HALVINGS, J, e, stalled,
    )  # fmt: skip
    worst = np.max(np.abs(e), axis=1)
    bad = (worst > tol) & ~(stalled & (worst <= _STALL_TOL))
    if bad.any():
        how = "stalled (no step lowers the error)" if stalled[bad].all() else "ran out of steps"
        raise ClosureError(
            f"{what} did not converge at {int(bad.sum())} of {B} states: largest task "
            f"error {float(np.max(np.linalg.norm(e[bad], axis=1))):.2e} (tolerance {tol:g}); "
            f"Newton {how}",
            failed=np.flatnonzero(bad),
        )
    return q, J


def load_kernels(robot: Robot, task: TaskSpace) -> None:
    """Load the closure's compiled kernel into this process (from numba's cache).

    A pool's workers forked afterwards share it; otherwise each loads it on its first
    closure (60 ms on a slow machine), inside its first window's time and budget.
    """
    q = np.zeros((1, robot.nq))
    value, _ = task_value_jacobian(robot, task, q)
    _newton(robot, task, q, value, mi=tuple(range(task.m)), tol=1.0, max_iter=1, what="load")


def _closure_start(par: Parametrization, z: FloatArray, qm_guess: FloatArray, n: int) -> FloatArray:
    """Positions with z at ``z`` and q_m at the guess, shape (B, n)."""
    q = np.zeros((z.shape[0], n))
    q[:, list(par.z)] = z
    q[:, list(par.m)] = qm_guess
    return q


def close_positions(
    robot: Robot,
    task: TaskSpace,
    par: Parametrization,
    z: FloatArray,
    x_value: FloatArray,
    qm_guess: FloatArray,
    *,
    tol: float = 1e-12,
    max_iter: int = 50,
) -> FloatArray:
    """Close q_m on the task for given z at a batch of states: positions only.

    Args:
        robot: The robot.
        task: The task space.
        par: The parametrization.
        z: z at the states, shape (B, r).
        x_value: Desired task values, shape (B, len(value_names)).
        qm_guess: Warm start for q_m, shape (B, m).
        tol: Newton tolerance on the task error norm.
        max_iter: Newton iteration cap.

    Returns:
        The joint positions, shape (B, n).

    Raises:
        ClosureError: Newton did not converge at some state.
    """
    q = _closure_start(par, z, qm_guess, robot.nq)
    return _newton(
        robot, task, q, x_value, mi=par.m, tol=tol, max_iter=max_iter, what="closure of q_m"
    )[0]


def close(
    robot: Robot,
    task: TaskSpace,
    par: Parametrization,
    zjet: FloatArray,
    x_value: FloatArray,
    x_dot: FloatArray,
    qm_guess: FloatArray,
    *,
    sensitivity: bool = True,
    tol: float = 1e-12,
    max_iter: int = 50,
) -> Closure:
    """Close q_m on the task at a batch of nodes and derive q', q'', q''' and dq^(k)/dz.

    Args:
        robot: The robot.
        task: The task space.
        par: The parametrization.
        zjet: z and its derivatives at the nodes, shape (4, B, r).
        x_value: Desired task values at the nodes, shape (B, len(value_names)).
        x_dot: Desired x', x'', x''' at the nodes, shape (3, B, m).
        qm_guess: Warm start for q_m, shape (B, m).
        sensitivity: Also compute d q^(k) / d(z, z', z'', z''') for k = 0..3.
        tol: Newton tolerance on the task error norm.
        max_iter: Newton iteration cap.

    Raises:
        ClosureError: Newton did not converge at some node.
    """
    zi, mi = list(par.z), list(par.m)
    B = zjet.shape[1]
    n = robot.nq
    q = np.zeros((4, B, n))
    q[:, :, zi] = zjet
    q0 = _closure_start(par, zjet[0], qm_guess, n)
    q[0], J = _newton(
        robot, task, q0, x_value, mi=par.m, tol=tol, max_iter=max_iter, what="closure of q_m"
    )
    zeros = np.zeros((B, n))
    Jz: FloatArray = J[:, :, zi]
    Jm: FloatArray = J[:, :, mi]

    # J_m is inverted once per node: the closure then solves with it seven times
    try:
        Jm_inv = cast(FloatArray, np.linalg.inv(Jm))
    except np.linalg.LinAlgError as e:
        # Newton converged where J_m is singular: the chart z breaks down there
        raise ClosureError(
            "closure of q_m: J_m is singular at a node (the chosen z joints do not "
            "parametrize the self-motion there)"
        ) from e

    def solve(rhs: FloatArray) -> FloatArray:
        return cast(FloatArray, Jm_inv @ rhs)

    def solve_v(rhs: FloatArray) -> FloatArray:
        return solve(rhs[..., None])[..., 0]

    def mv(A: FloatArray, v: FloatArray) -> FloatArray:
        return np.einsum("bij,bj->bi", A, v)

    q[1][:, mi] = solve_v(x_dot[0] - mv(Jz, zjet[1]))
    if task.integrable.all():
        # x = f(q): dJ/dq(a) b = dJ/dq(b) a, so J'' q' = d2J(q', q') q' + J' q'' and one
        # pass along (q, q', 0) gives both J' and d2J(q', q')
        Jj = jacobian_jets(robot, task, np.stack([q[0], q[1], zeros]))
        J1, D2 = Jj[1], Jj[2]
        q[2][:, mi] = solve_v(x_dot[1] - mv(J1, q[1]) - mv(Jz, zjet[2]))
        q[3][:, mi] = solve_v(x_dot[2] - 3 * mv(J1, q[2]) - mv(D2, q[1]) - mv(Jz, zjet[3]))
    else:
        J1 = jacobian_jets(robot, task, np.stack([q[0], q[1]]))[1]
        q[2][:, mi] = solve_v(x_dot[1] - mv(J1, q[1]) - mv(Jz, zjet[2]))
        J2 = jacobian_jets(robot, task, q[:3])[2]
        q[3][:, mi] = solve_v(x_dot[2] - 2 * mv(J1, q[2]) - mv(J2, q[1]) - mv(Jz, zjet[3]))
    closure = Closure(q=q, J=J, dq=None)
    if not sensitivity:
        return closure
    return Closure(q=q, J=J, dq=closure_sensitivity(robot, task, par, closure, Jm_inv))


def closure_sensitivity(
    robot: Robot,
    task: TaskSpace,
    par: Parametrization,
    closure: Closure,
    Jm_inv: FloatArray | None = None,
) -> FloatArray:
    """The sensitivity d q^(k) / d z^(d) of a closure :func:`close` made without it.

    Apart from the closure, so that a trial point is closed first and only differentiated
    once the SQP accepts it: a rejected step's sensitivity would be thrown away.

    Args:
        robot: The robot.
        task: The task space.
        par: The parametrization the closure was made with.
        closure: The closed jets and their task Jacobians.
        Jm_inv: The inverses of the Jacobians' q_m columns, shape (B, m, m), when the
            caller has them (None: inverted here, as :func:`close` inverts them).

    Returns:
        ``dq`` of :class:`Closure`, shape (4, B, n, 4, r).
    """
    zi, mi = list(par.z), list(par.m)
    q, J = closure.q, closure.J
    B, n = q.shape[1], q.shape[2]
    Jz: FloatArray = J[:, :, zi]
    inverse = np.linalg.inv(J[:, :, mi]) if Jm_inv is None else Jm_inv
    P = task_partials(robot, task, q)  # P[k-1, j] = dx^(k)/dq^(j), (B, m, n)
    r = len(zi)
    dq = np.zeros((4, B, n, 4 * r))  # d q^(k) / d (z^(0..3))
    for k in range(4):
        dq[k][:, zi, k * r : (k + 1) * r] = np.eye(r)
        rhs = Jz @ dq[k][:, zi]
        for j in range(k):
            rhs += P[k - 1, j] @ dq[j]
        dq[k][:, mi] = -(inverse @ rhs)
    return dq.reshape(4, B, n, 4, r)


#: Two neighbouring nodes are suspected of lying on different branches of q_m where their
#: closures disagree by more than ``BRANCH_SIZES`` times their own Taylor steps plus
#: ``BRANCH_FLOOR`` [rad or m], from both sides (``WindowProblem`` then follows the
#: closure from one to the other to decide: a smooth but fast motion on a coarse mesh,
#: nodes 0.2-0.3 s apart, misses its steps by up to 1.6 times their size).
BRANCH_SIZES = 1.0
BRANCH_FLOOR = 1e-2


def branch_changes(t: FloatArray, q: FloatArray) -> NDArray[np.intp]:
    """Return the nodes after which the closure may have changed branch, from their jets.

    q_m is not a function of z alone: near a fold of the chart two (or more) q_m reach the
    task, and a closure warm-started across a fold lands on the other one. The nodes then
    each hold a motion smooth at themselves, so their jerk, and the transcribed cost, look
    fine, while the motion between them jumps (a 2.5 rad flip of the elbow inside 31 ms
    was seen on a random RRRTT path: the samples then move at 2,500 rad/s). Between two
    nodes of one smooth motion the third-order Taylor step from each predicts the other to
    its fourth-order term, below the step itself unless the nodes are some of the motion's
    time constants apart; across a branch change both predictions miss by the distance
    between the branches. A suspicion only: see ``WindowProblem._branch_changes``.

    Args:
        t: Node times, ascending [s], shape (B,).
        q: Joint jets at the nodes (position and its first three derivatives), shape
            (4, B, n).

    Returns:
        The indices k (ascending) for which nodes k and k + 1 may lie on different
        branches.
    """
    h = np.diff(t)[:, None]

    def miss(a: slice, b: slice, hh: FloatArray) -> FloatArray:
        steps = (hh * q[1][a], hh**2 / 2 * q[2][a], hh**3 / 6 * q[3][a])
        predicted = q[0][a] + steps[0] + steps[1] + steps[2]
        size = np.abs(steps[0]) + np.abs(steps[1]) + np.abs(steps[2])
        return np.asarray(np.abs(q[0][b] - predicted) - BRANCH_SIZES * size)

    ahead = miss(slice(None, -1), slice(1, None), h)
    behind = miss(slice(1, None), slice(None, -1), -h)
    jump = np.minimum(ahead, behind) > BRANCH_FLOOR
    return np.flatnonzero(jump.any(axis=1))


def minimum_jerk(
    t0: float, tf: float, start: tuple[FloatArray, ...], end: tuple[FloatArray, ...], t: FloatArray
) -> FloatArray:
    """Sample the quintic with the given position, velocity and acceleration at both ends.

    The minimum of the integral of the squared jerk between two states (eqs 3.3.8-3.3.15).
    Where a state also gives the jerk, the septic that matches it too: the quintic plus
    ``a s^3 (1 - s)^4 + b s^4 (1 - s)^3``, which leaves position, velocity and acceleration
    at both ends as they are (each term moves the jerk at one end only).

    Args:
        t0: Start time [s].
        tf: End time [s].
        start: (q, q', q'') or (q, q', q'', q''') at t0.
        end: The same at tf (either may have the jerk).
        t: Sample times [s].

    Returns:
        The samples, shape (len(t), n).
    """
    h = tf - t0
    s = (np.asarray(t) - t0)[:, None] / h
    (p0, v0, a0), (p1, v1, a1) = start[:3], end[:3]
    v0, a0, v1, a1 = v0 * h, a0 * h * h, v1 * h, a1 * h * h
    c0, c1, c2 = p0, v0, 0.5 * a0
    c3 = 10 * (p1 - p0) - 6 * v0 - 4 * v1 - 1.5 * a0 + 0.5 * a1
    c4 = -15 * (p1 - p0) + 8 * v0 + 7 * v1 + 1.5 * a0 - a1
    c5 = 6 * (p1 - p0) - 3 * v0 - 3 * v1 - 0.5 * a0 + 0.5 * a1
    out = c0 + s * (c1 + s * (c2 + s * (c3 + s * (c4 + s * c5))))
    # jerks in units of s: the quintic's 6 c3 at s = 0 and 6 c3 + 24 c4 + 60 c5 at s = 1;
    # the corrections' 6a at s = 0 and -6b at s = 1
    a = (start[3] * h**3 - 6 * c3) / 6 if len(start) > 3 else 0.0
    b = -(end[3] * h**3 - (6 * c3 + 24 * c4 + 60 * c5)) / 6 if len(end) > 3 else 0.0
    return out + s**3 * (1 - s) ** 3 * (a * (1 - s) + b * s)


def project_batch(
    robot: Robot,
    task: TaskSpace,
    q: FloatArray,
    x_value: FloatArray,
    Q: FloatArray,
    *,
    tol: float = 1e-12,
    max_iter: int = 50,
) -> FloatArray:
    """Move each configuration of a batch onto its task value (Algorithm 3.3, batched).

    Least-``||dq||_Q`` Newton steps, damped as in :func:`_newton_states`.

    Raises:
        ClosureError: The iteration did not converge.
    """
    return _newton(
        robot, task, q, x_value, Q=Q, tol=tol, max_iter=max_iter, what="projection onto the task"
    )[0]
