r"""Exact task-space kinematics along a motion, up to jerk, with the partials a gradient needs.

Given joint states :math:`(q, q', q'', q''')`, :func:`task_kinematics` returns the task
value, the task velocity, acceleration and jerk

.. math::
    x' = J q', \quad x'' = J q'' + J' q', \quad x''' = J q''' + 2 J' q'' + J'' q',

the Jacobian and its first three time derivatives, with the complete
:math:`J'' = \partial^2 J/\partial q^2 (q', q') + \partial J/\partial q\,(q'')`
(READING-NOTES note 2: the printed eq. 2.1.14 drops the second term), and the partial
derivatives :math:`\partial x^{(k)} / \partial q^{(j)}` that the optimizer's analytic
gradient chains through. These partials contain those of :math:`J, J', J''` with respect
to :math:`q, q', q''` contracted with the joint derivatives they multiply, which is the form
the gradient uses (for example
:math:`\partial x'''/\partial q' = \partial (J'' q')/\partial q' + 2 J'`).

How it is computed: the placement of every joint is propagated as a *jet* (value and
three time derivatives, :mod:`mjplan.jets`) down the chain that Pinocchio's model
describes; the Jacobian columns follow from the joint axes and origins. Everything is
exact and vectorized over a batch of states (the optimizer evaluates all its collocation
nodes in one call). For task coordinates that are functions of ``q`` (planar, position,
the pose's position) the partials obey :math:`\partial x^{(k)}/\partial q^{(j)} =
\binom{k}{j} J^{(k-j)}`; for the pose's angular velocity, which is not the derivative of
any coordinates, they are differentiated through :math:`\hat\omega = R' R^T`.
"""

from __future__ import annotations

from dataclasses import dataclass
from math import comb

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mjplan import jets
from mjplan.exceptions import ShapeError
from mjplan.robot import Robot
from mjplan.tasks import TaskSpace

FloatArray = NDArray[np.float64]

ORDER = 3  # jets carry value and derivatives up to jerk


@dataclass(frozen=True)
class ChainJets:
    """Jets (value and three time derivatives) of the tool placement and Jacobian.

    Attributes:
        R: Tool rotation ``oRtool``, shape (4, B, 3, 3).
        p: Tool position [m], shape (4, B, 3).
        Jv: Linear rows of the world-aligned tool Jacobian, shape (4, B, 3, n).
        Jw: Angular rows (world frame), shape (4, B, 3, n).
    """

    R: FloatArray
    p: FloatArray
    Jv: FloatArray
    Jw: FloatArray


@dataclass(frozen=True)
class TaskKinematics:
    r"""Exact task kinematics at a batch of B joint states.

    Attributes:
        value: Task values, shape (B, len(task.value_names)).
        xd: Task velocity, acceleration and jerk: ``xd[k-1]`` is :math:`x^{(k)}`,
            shape (3, B, m) [m/s^k or rad/s^k].
        J: The task Jacobian and its time derivatives: ``J[i]`` is :math:`J^{(i)}`,
            shape (4, B, m, n).
        partials: ``partials[k-1, j]`` is :math:`\partial x^{(k)}/\partial q^{(j)}`,
            shape (3, 4, B, m, n); zero for ``j > k``. None when not requested.
        chain: The underlying jets of the tool placement and 6-row Jacobian.
    """

    value: FloatArray
    xd: FloatArray
    J: FloatArray
    partials: FloatArray | None
    chain: ChainJets


def _as_batch(robot: Robot, arrays: tuple[ArrayLike, ...]) -> FloatArray:
    """Stack (q, q', q'', q''') into a jet array of shape (4, B, n)."""
    stacked = [np.atleast_2d(np.asarray(a, dtype=float)) for a in arrays]
    shape = stacked[0].shape
    for name, a in zip(("q", "q'", "q''", "q'''"), stacked, strict=True):
        if a.shape != shape or a.shape[-1] != robot.nq or a.ndim != 2:
            raise ShapeError(
                f"{name} must have shape (n,) or (B, n) with n = {robot.nq} and the same B "
                f"for all four; got {a.shape} (q: {shape})"
            )
        if not np.all(np.isfinite(a)):
            raise ShapeError(f"{name} has non-finite entries")
    return np.stack(stacked)


@dataclass(frozen=True)
class _JointConstants:
    """Per-joint constants of the chain, computed once per robot."""

    Rf: FloatArray  # fixed rotation of the joint frame in its parent
    pf: FloatArray  # fixed translation
    RfU: FloatArray  # Rf [axis]x, for revolute joints
    RfU2: FloatArray  # Rf [axis]x^2
    RfI: FloatArray  # Rf (I + [axis]x^2): the value-order part of Rf exp([axis]x q)
    Rf_axis: FloatArray  # Rf axis, for prismatic joints


def _constants(robot: Robot) -> tuple[_JointConstants, ...]:
    """The chain's constants, kept on the robot (a Robot's chain never changes)."""
    cached = getattr(robot, "_jet_constants", None)
    if cached is None:
        out = []
        for joint in robot.chain:
            Rf, pf = joint.placement[:3, :3].copy(), joint.placement[:3, 3].copy()
            U = jets.skew(joint.axis)
            U2 = U @ U
            out.append(
                _JointConstants(Rf, pf, Rf @ U, Rf @ U2, Rf @ (np.eye(3) + U2), Rf @ joint.axis)
            )
        cached = tuple(out)
        robot._jet_constants = cached
    return cached


def chain_jets(robot: Robot, qjet: FloatArray) -> ChainJets:
    """Propagate jets of the joint motion to jets of the tool placement and Jacobian.

    Args:
        robot: The robot.
        qjet: Joint jets ``(q, q', q'', q''')``, shape (K+1, B, n) [rad or m per s^k].

    Returns:
        The jets of the tool placement and its world-aligned Jacobian.
    """
    k1, batch, n = qjet.shape
    consts = _constants(robot)
    # sin and cos of every joint at once: cheaper than joint by joint
    s_all, c_all = jets.sin_cos(qjet)
    rots: list[FloatArray] = []
    poss: list[FloatArray] = []
    axes = np.zeros((k1, batch, n, 3))
    for i, joint in enumerate(robot.chain):
        k = consts[i]
        if joint.kind == "revolute":
            # Rf exp([u]x q) = Rf (I + s [u]x + (1 - c) [u]x^2), as a jet
            A = s_all[:, :, i, None, None] * k.RfU - c_all[:, :, i, None, None] * k.RfU2
            A[0] += k.RfI
            if joint.parent < 0:  # the world frame is constant: no Leibniz sum needed
                Ri = A
                pi = np.zeros((k1, batch, 3))
                pi[0] = k.pf
            else:
                Rp, pp = rots[joint.parent], poss[joint.parent]
                Ri = jets.matmul(Rp, A)
                pi = pp + Rp @ k.pf
        else:
            v = k.Rf_axis * qjet[:, :, i, None]
            v[0] += k.pf
            if joint.parent < 0:
                Ri = np.zeros((k1, batch, 3, 3))
                Ri[0] = k.Rf
                pi = v
            else:
                Rp, pp = rots[joint.parent], poss[joint.parent]
                Ri = Rp @ k.Rf
                pi = pp + jets.matmul(Rp, v[..., None])[..., 0]
        rots.append(Ri)
        poss.append(pi)
        axes[:, :, i] = Ri @ joint.axis
    Mt = robot._tool_placement
    Rl, pl = rots[robot._tool_parent], poss[robot._tool_parent]
    R = Rl @ Mt[:3, :3]
    p = pl + Rl @ Mt[:3, 3]
    origins = np.stack(poss, axis=2)  # (4, B, n, 3)
    revolute = np.array([j.kind == "revolute" for j in robot.chain])
    lever = jets.cross(axes, p[:, :, None, :] - origins)
    Jv = np.where(revolute[None, None, :, None], lever, axes)
    Jw = np.where(revolute[None, None, :, None], axes, 0.0)
    return ChainJets(R=R, p=p, Jv=np.swapaxes(Jv, 2, 3), Jw=np.swapaxes(Jw, 2, 3))


def jacobian_jets(robot: Robot, task: TaskSpace, qjet: FloatArray) -> FloatArray:
    """Return the jet of the task Jacobian along joint jets of any order <= 3.

    Args:
        robot: The robot.
        task: The task space.
        qjet: Joint jets, shape (K+1, B, n).

    Returns:
        ``J^(i)`` for i = 0..K, shape (K+1, B, m, n).
    """
    cj = chain_jets(robot, qjet)
    return task.jacobian_jet(cj.Jv, cj.Jw, cj.R)


def task_value_jacobian(
    robot: Robot, task: TaskSpace, q: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Return task values and Jacobians at a batch of positions, without derivatives.

    The jets of order 0: what a Newton iteration on positions needs, at a fraction of the
    cost of :func:`task_kinematics` (whose Leibniz products grow with the order squared).

    Args:
        robot: The robot.
        task: The task space.
        q: Joint positions, shape (B, n) [rad or m].

    Returns:
        Values, shape (B, len(value_names)), and Jacobians, shape (B, m, n).
    """
    cj = chain_jets(robot, np.asarray(q, dtype=float)[None])
    return task.values_from_jets(cj.R[0], cj.p[0]), task.jacobian_jet(cj.Jv, cj.Jw, cj.R)[0]


def task_kinematics(
    robot: Robot,
    task: TaskSpace,
    q: ArrayLike,
    qd: ArrayLike,
    qdd: ArrayLike,
    qddd: ArrayLike,
    *,
    partials: bool = True,
) -> TaskKinematics:
    r"""Return exact task kinematics at one state or a batch of states.

    Args:
        robot: The robot.
        task: The task space.
        q: Joint positions, shape (n,) or (B, n) [rad or m].
        qd: Joint velocities, same shape [per s].
        qdd: Joint accelerations, same shape [per s^2].
        qddd: Joint jerks, same shape [per s^3].
        partials: Also compute :math:`\partial x^{(k)}/\partial q^{(j)}`.

    Returns:
        The task kinematics, always with a batch axis (B = 1 for a single state).
    """
    qjet = _as_batch(robot, (q, qd, qdd, qddd))
    cj = chain_jets(robot, qjet)
    J = task.jacobian_jet(cj.Jv, cj.Jw, cj.R)
    xd = np.zeros((ORDER, *J.shape[1:3]))
    for k in range(1, ORDER + 1):
        for i in range(k):
            xd[k - 1] += comb(k - 1, i) * np.einsum("bmn,bn->bm", J[i], qjet[k - i])
    value = task.values_from_jets(cj.R[0], cj.p[0])
    part = _partials(task, cj, J, qjet) if partials else None
    return TaskKinematics(value=value, xd=xd, J=J, partials=part, chain=cj)


def _partials(task: TaskSpace, cj: ChainJets, J: FloatArray, qjet: FloatArray) -> FloatArray:
    """Return ``P[k-1, j] = d x^(k) / d q^(j)``, shape (3, 4, B, m, n)."""
    out = np.zeros((ORDER, ORDER + 1, *J.shape[1:]))
    for k in range(1, ORDER + 1):
        for j in range(k + 1):
            out[k - 1, j] = comb(k, j) * J[k - j]
    if task.name == "pose":
        out[:, :, :, 3:, :] = _angular_partials(cj)
    return out


def _angular_partials(cj: ChainJets) -> FloatArray:
    r"""Partials of :math:`\omega^{(k-1)}` (rows of :math:`x^{(k)}`) by :math:`q^{(j)}`.

    With :math:`\hat\omega = R' R^T` and the tool rotation's entries functions of ``q``,
    :math:`\partial R^{(m)}/\partial q^{(j)}_l = \binom{m}{j} G_l^{(m-j)}` where
    :math:`G_l = \partial R/\partial q_l = [a_l]_\times R` (zero for prismatic joints).
    """
    R = cj.R  # (4, B, 3, 3)
    a = np.swapaxes(cj.Jw, 2, 3)  # (4, B, n, 3): world axes, zero for prismatic
    G = jets.matmul(jets.skew(a), R[:, :, None])  # (4, B, n, 3, 3)
    Rt = np.swapaxes(R, -1, -2)[:, :, None]

    def dR(m: int, j: int) -> FloatArray | None:
        return comb(m, j) * G[m - j] if m >= j else None

    batch, n = G.shape[1], G.shape[2]
    out = np.zeros((ORDER, ORDER + 1, batch, 3, n))
    for k in range(ORDER):  # omega^(k) is the angular part of x^(k+1)
        for j in range(k + 2):
            acc = np.zeros((batch, n, 3, 3))
            for i in range(k + 1):
                c = comb(k, i)
                left = dR(i + 1, j)
                if left is not None:
                    acc += c * (left @ Rt[k - i])
                right = dR(k - i, j)
                if right is not None:
                    acc += c * (R[i + 1][:, None] @ np.swapaxes(right, -1, -2))
            out[k, j] = np.swapaxes(jets.vee(acc), 1, 2)
    return out
