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
from typing import cast

import numpy as np
from numpy.typing import NDArray

from mjplan.exceptions import MjplanError
from mjplan.kinematics import jacobian_jets, task_kinematics, task_value_jacobian
from mjplan.projection import weight_factor
from mjplan.robot import Robot
from mjplan.tasks import TaskSpace

FloatArray = NDArray[np.float64]


class ClosureError(MjplanError):
    """The closure of q_m did not converge at some node (the manifold chart broke down)."""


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


@dataclass(frozen=True)
class Closure:
    """Joint motion at a batch of nodes, closed on the task, with its sensitivity.

    Attributes:
        q: Joint jets (q, q', q'', q'''), shape (4, B, n).
        S: Sensitivity of q''' to (z, z', z'', z'''), shape (B, n, 4, r); None if not asked.
    """

    q: FloatArray
    S: FloatArray | None


def _newton(
    robot: Robot,
    task: TaskSpace,
    par: Parametrization,
    z: FloatArray,
    x_value: FloatArray,
    qm_guess: FloatArray,
    tol: float,
    max_iter: int,
) -> tuple[FloatArray, FloatArray]:
    """Newton on q_m with z fixed; return the positions (B, n) and their Jacobians."""
    mi = list(par.m)
    q = np.zeros((z.shape[0], robot.nq))
    q[:, list(par.z)] = z
    q[:, mi] = qm_guess
    for _ in range(max_iter):
        value, J = task_value_jacobian(robot, task, q)
        e = task.error_batch(value, x_value)
        if np.max(np.abs(e)) <= tol:
            return q, J
        q[:, mi] += np.linalg.solve(J[:, :, mi], e[..., None])[..., 0]
    worst = float(np.max(np.linalg.norm(e, axis=1)))
    raise ClosureError(f"closure of q_m did not converge: task error {worst:.2e}")


def close_positions(
    robot: Robot,
    task: TaskSpace,
    par: Parametrization,
    z: FloatArray,
    x_value: FloatArray,
    qm_guess: FloatArray,
    *,
    tol: float = 1e-12,
    max_iter: int = 30,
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
    return _newton(robot, task, par, z, x_value, qm_guess, tol, max_iter)[0]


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
    max_iter: int = 30,
) -> Closure:
    """Close q_m on the task at a batch of nodes and derive q', q'', q''' and dq'''/dz.

    Args:
        robot: The robot.
        task: The task space.
        par: The parametrization.
        zjet: z and its derivatives at the nodes, shape (4, B, r).
        x_value: Desired task values at the nodes, shape (B, len(value_names)).
        x_dot: Desired x', x'', x''' at the nodes, shape (3, B, m).
        qm_guess: Warm start for q_m, shape (B, m).
        sensitivity: Also compute dq'''/d(z, z', z'', z''').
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
    q[0], J = _newton(robot, task, par, zjet[0], x_value, qm_guess, tol, max_iter)
    zeros = np.zeros((B, n))
    Jz: FloatArray = J[:, :, zi]
    Jm: FloatArray = J[:, :, mi]

    def solve(rhs: FloatArray) -> FloatArray:
        return cast(FloatArray, np.linalg.solve(Jm, rhs[..., None])[..., 0])

    def mv(A: FloatArray, v: FloatArray) -> FloatArray:
        return np.einsum("bij,bj->bi", A, v)

    q[1][:, mi] = solve(x_dot[0] - mv(Jz, zjet[1]))
    if task.integrable.all():
        # x = f(q): dJ/dq(a) b = dJ/dq(b) a, so J'' q' = d2J(q', q') q' + J' q'' and one
        # pass along (q, q', 0) gives both J' and d2J(q', q')
        Jj = jacobian_jets(robot, task, np.stack([q[0], q[1], zeros]))
        J1, D2 = Jj[1], Jj[2]
        q[2][:, mi] = solve(x_dot[1] - mv(J1, q[1]) - mv(Jz, zjet[2]))
        q[3][:, mi] = solve(x_dot[2] - 3 * mv(J1, q[2]) - mv(D2, q[1]) - mv(Jz, zjet[3]))
    else:
        J1 = jacobian_jets(robot, task, np.stack([q[0], q[1]]))[1]
        q[2][:, mi] = solve(x_dot[1] - mv(J1, q[1]) - mv(Jz, zjet[2]))
        J2 = jacobian_jets(robot, task, q[:3])[2]
        q[3][:, mi] = solve(x_dot[2] - 2 * mv(J1, q[2]) - mv(J2, q[1]) - mv(Jz, zjet[3]))
    if not sensitivity:
        return Closure(q=q, S=None)
    k3 = task_kinematics(robot, task, q[0], q[1], q[2], q[3], partials=True)
    P = k3.partials  # P[k-1, j] = dx^(k)/dq^(j), (B, m, n)
    if P is None:  # pragma: no cover - asked for above
        raise MjplanError("kinematics returned no partials")
    r = len(zi)
    dq = np.zeros((4, B, n, 4 * r))  # d q^(k) / d (z^(0..3))
    for k in range(4):
        dq[k][:, zi, k * r : (k + 1) * r] = np.eye(r)
        rhs = np.einsum("bmz,bzc->bmc", Jz, dq[k][:, zi])
        for j in range(k):
            rhs += np.einsum("bmn,bnc->bmc", P[k - 1, j], dq[j])
        dq[k][:, mi] = -np.linalg.solve(Jm, rhs)
    S = dq[3].reshape(B, n, 4, r)
    return Closure(q=q, S=S)


def minimum_jerk(
    t0: float, tf: float, start: tuple[FloatArray, ...], end: tuple[FloatArray, ...], t: FloatArray
) -> FloatArray:
    """Sample the quintic with the given position, velocity and acceleration at both ends.

    The minimum of the integral of the squared jerk between two states (eqs 3.3.8-3.3.15).

    Args:
        t0: Start time [s].
        tf: End time [s].
        start: (q, q', q'') at t0.
        end: (q, q', q'') at tf.
        t: Sample times [s].

    Returns:
        The samples, shape (len(t), n).
    """
    h = tf - t0
    s = (np.asarray(t) - t0)[:, None] / h
    (p0, v0, a0), (p1, v1, a1) = start, end
    v0, a0, v1, a1 = v0 * h, a0 * h * h, v1 * h, a1 * h * h
    c0, c1, c2 = p0, v0, 0.5 * a0
    c3 = 10 * (p1 - p0) - 6 * v0 - 4 * v1 - 1.5 * a0 + 0.5 * a1
    c4 = -15 * (p1 - p0) + 8 * v0 + 7 * v1 + 1.5 * a0 - a1
    c5 = 6 * (p1 - p0) - 3 * v0 - 3 * v1 - 0.5 * a0 + 0.5 * a1
    return c0 + s * (c1 + s * (c2 + s * (c3 + s * (c4 + s * c5))))


def project_batch(
    robot: Robot,
    task: TaskSpace,
    q: FloatArray,
    x_value: FloatArray,
    Q: FloatArray,
    *,
    tol: float = 1e-12,
    max_iter: int = 30,
) -> FloatArray:
    """Move each configuration of a batch onto its task value (Algorithm 3.3, batched).

    Raises:
        ClosureError: The iteration did not converge.
    """
    L = weight_factor(Q, robot.nq)
    Linv_t = np.linalg.inv(L).T
    qq = q.copy()
    for _ in range(max_iter):
        value, J = task_value_jacobian(robot, task, qq)
        e = task.error_batch(value, x_value)
        if np.max(np.abs(e)) <= tol:
            return qq
        JL = J @ Linv_t
        step = np.einsum("ij,bjk,bk->bi", Linv_t, np.linalg.pinv(JL), e)
        qq += step
    worst = float(np.max(np.linalg.norm(e, axis=1)))
    raise ClosureError(f"projection onto the task did not converge: task error {worst:.2e}")
