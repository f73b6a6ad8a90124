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
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mjplan import jets
from mjplan._jit import njit
from mjplan.dense import mul_bt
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
class _ChainConstants:
    """The chain as plain arrays, computed once per robot: the compiled kernel's input."""

    revolute: NDArray[np.bool_]  # (n,)
    Rf: FloatArray  # (n, 3, 3) fixed rotation of each joint frame in its parent's
    pf: FloatArray  # (n, 3) fixed translation
    axis: FloatArray  # (n, 3) joint axis in the joint's own frame
    RfU: FloatArray  # Rf [axis]x
    RfU2: FloatArray  # Rf [axis]x^2
    RfI: FloatArray  # Rf (I + [axis]x^2): the value-order part of Rf exp([axis]x q)
    Rf_axis: FloatArray  # Rf axis: a prismatic joint's direction in its parent's frame
    tool_R: FloatArray  # (3, 3) the tool frame in its parent joint's frame
    tool_p: FloatArray  # (3,)
    tool_parent: int


def _constants(robot: Robot) -> _ChainConstants:
    """The chain's constants, kept on the robot (a Robot's chain never changes)."""
    cached = getattr(robot, "_jet_constants", None)
    if isinstance(cached, _ChainConstants):
        return cached
    Rf = np.stack([j.placement[:3, :3] for j in robot.chain])
    axis = np.stack([j.axis for j in robot.chain])
    U = jets.skew(axis)
    U2 = U @ U
    Mt = robot._tool_placement
    out = _ChainConstants(
        revolute=np.array([j.kind == "revolute" for j in robot.chain]),
        Rf=np.ascontiguousarray(Rf),
        pf=np.ascontiguousarray(np.stack([j.placement[:3, 3] for j in robot.chain])),
        axis=np.ascontiguousarray(axis),
        RfU=np.ascontiguousarray(Rf @ U),
        RfU2=np.ascontiguousarray(Rf @ U2),
        RfI=np.ascontiguousarray(Rf @ (np.eye(3) + U2)),
        Rf_axis=np.ascontiguousarray(np.einsum("nij,nj->ni", Rf, axis)),
        tool_R=np.ascontiguousarray(Mt[:3, :3]),
        tool_p=np.ascontiguousarray(Mt[:3, 3]),
        tool_parent=int(robot._tool_parent),
    )
    robot._jet_constants = out
    return out


_BINOM = np.array([[comb(k, j) for j in range(4)] for k in range(4)], dtype=float)


@njit
def chain_work(k1: int, n: int) -> tuple[Any, ...]:  # pragma: no cover - compiled
    """Scratch arrays of :func:`chain_state` for jets of order k1 - 1 on n joints."""
    return (
        np.zeros((k1, 3, 3)),  # Rp: the parent joint's rotation
        np.zeros((k1, 3)),  # pp: its position
        np.zeros((k1, 3, 3)),  # Ri: this joint's rotation
        np.zeros((k1, 3)),  # pi: its position
        np.zeros((k1, 3, 3)),  # Aj: this joint's rotation in its parent's frame
        np.zeros((k1, 3)),  # v: a prismatic joint's translation in its parent's frame
        np.zeros(k1),  # sj: sin q
        np.zeros(k1),  # cj: cos q
        np.zeros((k1, n, 3)),  # axes: world axes of the joints
        np.zeros((k1, n, 3)),  # origins: world origins of the joints
        np.zeros((k1, 3, 3)),  # Rl: the tool's parent joint's rotation
        np.zeros((k1, 3)),  # pl: its position
    )


@njit
def chain_state(
    qjet: FloatArray,
    b: int | np.integer[Any],
    revolute: NDArray[np.bool_],
    Rf: FloatArray,
    pf: FloatArray,
    axis: FloatArray,
    RfU: FloatArray,
    RfU2: FloatArray,
    RfI: FloatArray,
    Rf_axis: FloatArray,
    tool_R: FloatArray,
    tool_p: FloatArray,
    tool_parent: int,
    binom: FloatArray,
    work: tuple[Any, ...],
    R_out: FloatArray,
    p_out: FloatArray,
    Jv_out: FloatArray,
    Jw_out: FloatArray,
) -> None:  # pragma: no cover - compiled; tested through chain_jets
    """Jets of every joint placement down a serial chain, then of the tool and Jacobian.

    For state b of the batch: a revolute joint's placement in its parent's frame is
    ``Rf exp([u]x q) = Rf (I + s [u]x + (1 - c) [u]x^2)`` with the jets of ``s = sin q`` and
    ``c = cos q``; a prismatic joint's is ``(Rf, pf + Rf u q)``. Each is composed with its
    parent's by Leibniz's rule, order by order, so every derivative is exact. Writes the
    tool rotation and position and the Jacobian's linear and angular rows at index b.
    """
    k1, _, n = qjet.shape
    Rp, pp, Ri, pi, Aj, v, sj, cj, axes, origins, Rl, pl = work
    t1 = 0.0
    t2 = 0.0
    Rp[:] = 0.0
    pp[:] = 0.0
    for d in range(3):
        Rp[0, d, d] = 1.0
    for i in range(n):
        Ri[:] = 0.0
        if revolute[i]:
            t0 = qjet[0, b, i]
            s0, c0 = np.sin(t0), np.cos(t0)
            sj[0], cj[0] = s0, c0
            if k1 > 1:
                t1 = qjet[1, b, i]
                sj[1], cj[1] = c0 * t1, -s0 * t1
            if k1 > 2:
                t2 = qjet[2, b, i]
                sj[2] = -s0 * t1 * t1 + c0 * t2
                cj[2] = -c0 * t1 * t1 - s0 * t2
            if k1 > 3:
                t3 = qjet[3, b, i]
                sj[3] = -c0 * t1**3 - 3.0 * s0 * t1 * t2 + c0 * t3
                cj[3] = s0 * t1**3 - 3.0 * c0 * t1 * t2 - s0 * t3
            for k in range(k1):
                for r in range(3):
                    for c in range(3):
                        Aj[k, r, c] = sj[k] * RfU[i, r, c] - cj[k] * RfU2[i, r, c]
            for r in range(3):
                for c in range(3):
                    Aj[0, r, c] += RfI[i, r, c]
            for k in range(k1):
                for j in range(k + 1):
                    w = binom[k, j]
                    for r in range(3):
                        for c in range(3):
                            acc = 0.0
                            for m in range(3):
                                acc += Rp[j, r, m] * Aj[k - j, m, c]
                            Ri[k, r, c] += w * acc
                for r in range(3):
                    acc = 0.0
                    for m in range(3):
                        acc += Rp[k, r, m] * pf[i, m]
                    pi[k, r] = pp[k, r] + acc
        else:
            for k in range(k1):
                for r in range(3):
                    v[k, r] = Rf_axis[i, r] * qjet[k, b, i]
            for r in range(3):
                v[0, r] += pf[i, r]
            for k in range(k1):
                for r in range(3):
                    for c in range(3):
                        acc = 0.0
                        for m in range(3):
                            acc += Rp[k, r, m] * Rf[i, m, c]
                        Ri[k, r, c] = acc
                    pi[k, r] = pp[k, r]
                for j in range(k + 1):
                    w = binom[k, j]
                    for r in range(3):
                        acc = 0.0
                        for m in range(3):
                            acc += Rp[j, r, m] * v[k - j, m]
                        pi[k, r] += w * acc
        for k in range(k1):
            for r in range(3):
                acc = 0.0
                for m in range(3):
                    acc += Ri[k, r, m] * axis[i, m]
                axes[k, i, r] = acc
                origins[k, i, r] = pi[k, r]
        # copied element by element: an array assignment compiles numba's shape-mismatch
        # error path (its message formatting): about 3.4 s of a first run's compile
        for k in range(k1):
            for r in range(3):
                for c in range(3):
                    Rp[k, r, c] = Ri[k, r, c]
                pp[k, r] = pi[k, r]
                if i == tool_parent:
                    for c in range(3):
                        Rl[k, r, c] = Ri[k, r, c]
                    pl[k, r] = pi[k, r]
    for k in range(k1):
        for r in range(3):
            acc = 0.0
            for c in range(3):
                tot = 0.0
                for m in range(3):
                    tot += Rl[k, r, m] * tool_R[m, c]
                R_out[k, b, r, c] = tot
                acc += Rl[k, r, c] * tool_p[c]
            p_out[k, b, r] = pl[k, r] + acc
    for i in range(n):
        for k in range(k1):
            if revolute[i]:
                for r in range(3):
                    Jw_out[k, b, r, i] = axes[k, i, r]
                    Jv_out[k, b, r, i] = 0.0
                # the lever arm: axis x (tool - joint origin), by Leibniz's rule
                for j in range(k + 1):
                    w = binom[k, j]
                    a0, a1, a2 = axes[j, i, 0], axes[j, i, 1], axes[j, i, 2]
                    d0 = p_out[k - j, b, 0] - origins[k - j, i, 0]
                    d1 = p_out[k - j, b, 1] - origins[k - j, i, 1]
                    d2 = p_out[k - j, b, 2] - origins[k - j, i, 2]
                    Jv_out[k, b, 0, i] += w * (a1 * d2 - a2 * d1)
                    Jv_out[k, b, 1, i] += w * (a2 * d0 - a0 * d2)
                    Jv_out[k, b, 2, i] += w * (a0 * d1 - a1 * d0)
            else:
                for r in range(3):
                    Jv_out[k, b, r, i] = axes[k, i, r]
                    Jw_out[k, b, r, i] = 0.0


@njit
def chain_kernel(
    qjet: FloatArray,
    revolute: NDArray[np.bool_],
    Rf: FloatArray,
    pf: FloatArray,
    axis: FloatArray,
    RfU: FloatArray,
    RfU2: FloatArray,
    RfI: FloatArray,
    Rf_axis: FloatArray,
    tool_R: FloatArray,
    tool_p: FloatArray,
    tool_parent: int,
    binom: FloatArray,
    R_out: FloatArray,
    p_out: FloatArray,
    Jv_out: FloatArray,
    Jw_out: FloatArray,
) -> None:  # pragma: no cover - compiled; tested through chain_jets
    """:func:`chain_state` for every state of the batch."""
    k1, batch, n = qjet.shape
    work = chain_work(k1, n)
    for b in range(batch):
        chain_state(
            qjet, b, revolute, Rf, pf, axis, RfU, RfU2, RfI, Rf_axis, tool_R, tool_p,
            tool_parent, binom, work, R_out, p_out, Jv_out, Jw_out,
        )  # fmt: skip


def chain_jets(robot: Robot, qjet: FloatArray) -> ChainJets:
    """Propagate jets of the joint motion to jets of the tool placement and Jacobian.

    Args:
        robot: The robot.
        qjet: Joint jets (q and its first K time derivatives), shape (K+1, B, n)
            [rad or m per s^k], K <= 3.

    Returns:
        The jets of the tool placement and its world-aligned Jacobian.
    """
    k1, batch, n = qjet.shape
    if k1 > 4:
        raise ShapeError(f"chain jets carry at most 3 derivatives; got {k1 - 1}")
    R = np.empty((k1, batch, 3, 3))
    p = np.empty((k1, batch, 3))
    Jv = np.empty((k1, batch, 3, n))
    Jw = np.empty((k1, batch, 3, n))
    qq = np.ascontiguousarray(qjet, dtype=float)
    chain_kernel(qq, *kernel_constants(robot), R, p, Jv, Jw)  # type: ignore[call-arg]
    return ChainJets(R=R, p=p, Jv=Jv, Jw=Jw)


def kernel_constants(robot: Robot) -> tuple[Any, ...]:
    """The arguments of :func:`chain_kernel` that describe the robot, in its order."""
    c = _constants(robot)
    return (
        c.revolute,
        c.Rf,
        c.pf,
        c.axis,
        c.RfU,
        c.RfU2,
        c.RfI,
        c.Rf_axis,
        c.tool_R,
        c.tool_p,
        c.tool_parent,
        _BINOM,
    )


# ------------------------------------------------------------------- compiled task error
# The kinds of task space the compiled task error knows, in the order of TASK_SPACES' names
PLANAR, POSITION, POSE, AXIS = 0, 1, 2, 3
_KINDS = {"planar": PLANAR, "position": POSITION, "pose": POSE, "axis": AXIS}


def task_kernel_args(task: TaskSpace) -> tuple[int, FloatArray, FloatArray]:
    """The arguments of :func:`task_error_jacobian` that describe the task: kind, chart, axis.

    Fresh writable arrays: numba compiles a kernel for (and caches it with) the arrays'
    flags, so a read-only chart would compile it a second time.
    """
    chart = np.array(task.chart, dtype=float)
    return _KINDS[task.name], chart, np.array(task.tool_axis, dtype=float)


@njit
def log3(R: FloatArray) -> FloatArray:  # pragma: no cover - compiled
    """The rotation vector of a rotation matrix (the inverse of the exponential map)."""
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    c = min(1.0, max(-1.0, 0.5 * (tr - 1.0)))
    theta = np.arccos(c)
    w = np.zeros(3)
    w[0], w[1], w[2] = R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]
    if theta < 1e-4:  # theta / (2 sin theta) by its series: w = 2 sin(theta) a keeps the digits
        return w * (0.5 + theta * theta / 12.0)
    if theta < np.pi - 1e-4:
        return w * (0.5 * theta / np.sin(theta))
    # near pi: (R + R^T) / 2 = c I + (1 - c) a a^T gives the axis, w = 2 sin(theta) a its sign
    a = np.zeros(3)
    i = 0
    for r in range(3):
        if R[r, r] > R[i, i]:
            i = r
    a[i] = np.sqrt(max(0.0, (R[i, i] - c) / (1.0 - c)))
    for r in range(3):
        if r != i:
            a[r] = 0.5 * (R[i, r] + R[r, i]) / ((1.0 - c) * a[i])
    a /= np.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])
    if a[0] * w[0] + a[1] * w[1] + a[2] * w[2] < 0.0:
        a = -a
    return a * theta


@njit
def task_error_jacobian(
    kind: int,
    R: FloatArray,
    p: FloatArray,
    Jv: FloatArray,
    Jw: FloatArray,
    x: FloatArray,
    chart: FloatArray,
    tool_axis: FloatArray,
    e: FloatArray,
    J: FloatArray,
) -> None:  # pragma: no cover - compiled; tested against TaskSpace
    """Task error ``x (-) f(q)`` (into e) and task Jacobian (into J) of one state's chain.

    What :meth:`TaskSpace.error_batch` and :meth:`TaskSpace.jacobian_jet` give, for one
    state: ``x`` is the desired task value (:meth:`TaskSpace.value`'s coordinates: a
    quaternion ``(x, y, z, w)`` for a pose, a unit direction for an axis), ``R``, ``p``,
    ``Jv`` and ``Jw`` the tool's rotation, position and world-aligned Jacobian rows.
    """
    n = Jv.shape[1]
    if kind == PLANAR:
        u0, u1, u2 = R[0, 0], R[1, 0], R[2, 0]
        e[0] = x[0] - p[0]
        e[1] = x[1] - p[1]
        d = x[2] - np.arctan2(u1, u0)
        e[2] = np.arctan2(np.sin(d), np.cos(d))
        den = u0 * u0 + u1 * u1
        for j in range(n):
            J[0, j] = Jv[0, j]
            J[1, j] = Jv[1, j]
            # theta' = w_z - u_z (u_x w_x + u_y w_y) / (u_x^2 + u_y^2), u = tool x axis
            J[2, j] = Jw[2, j] - u2 * (u0 * Jw[0, j] + u1 * Jw[1, j]) / den if u2 else Jw[2, j]
        return
    for r in range(3):
        e[r] = x[r] - p[r]
        for j in range(n):
            J[r, j] = Jv[r, j]
    if kind == POSE:
        qx, qy, qz, qw = x[3], x[4], x[5], x[6]
        s = 1.0 / np.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
        qx, qy, qz, qw = qx * s, qy * s, qz * s, qw * s
        Rd = np.zeros((3, 3))
        Rd[0, 0] = 1.0 - 2.0 * (qy * qy + qz * qz)
        Rd[0, 1] = 2.0 * (qx * qy - qz * qw)
        Rd[0, 2] = 2.0 * (qx * qz + qy * qw)
        Rd[1, 0] = 2.0 * (qx * qy + qz * qw)
        Rd[1, 1] = 1.0 - 2.0 * (qx * qx + qz * qz)
        Rd[1, 2] = 2.0 * (qy * qz - qx * qw)
        Rd[2, 0] = 2.0 * (qx * qz - qy * qw)
        Rd[2, 1] = 2.0 * (qy * qz + qx * qw)
        Rd[2, 2] = 1.0 - 2.0 * (qx * qx + qy * qy)
        w = log3(mul_bt(Rd, R))
        for r in range(3):
            e[3 + r] = w[r]
            for j in range(n):
                J[3 + r, j] = Jw[r, j]
    elif kind == AXIS:
        nw = np.zeros(3)
        loc = np.zeros(3)
        ld = np.zeros(3)
        for r in range(3):
            nw[r] = R[r, 0] * tool_axis[0] + R[r, 1] * tool_axis[1] + R[r, 2] * tool_axis[2]
        for r in range(3):
            loc[r] = chart[0, r] * nw[0] + chart[1, r] * nw[1] + chart[2, r] * nw[2]
            ld[r] = chart[0, r] * x[3] + chart[1, r] * x[4] + chart[2, r] * x[5]
        den = 1.0 + loc[2]
        e[3] = 2.0 * ld[0] / (1.0 + ld[2]) - 2.0 * loc[0] / den
        e[4] = 2.0 * ld[1] / (1.0 + ld[2]) - 2.0 * loc[1] / den
        for j in range(n):
            # d n / d q_j = w_j x n, in the chart frame; u = 2 n'_xy / (1 + n'_z)
            d0 = Jw[1, j] * nw[2] - Jw[2, j] * nw[1]
            d1 = Jw[2, j] * nw[0] - Jw[0, j] * nw[2]
            d2 = Jw[0, j] * nw[1] - Jw[1, j] * nw[0]
            dl0 = chart[0, 0] * d0 + chart[1, 0] * d1 + chart[2, 0] * d2
            dl1 = chart[0, 1] * d0 + chart[1, 1] * d1 + chart[2, 1] * d2
            dl2 = chart[0, 2] * d0 + chart[1, 2] * d1 + chart[2, 2] * d2
            J[3, j] = 2.0 * (dl0 * den - loc[0] * dl2) / (den * den)
            J[4, j] = 2.0 * (dl1 * den - loc[1] * dl2) / (den * den)


@njit
def state_work(n: int) -> tuple[Any, ...]:  # pragma: no cover - compiled
    """Scratch arrays of one state's task error and Jacobian on n joints.

    ``(qjet, R, p, Jv, Jw, cw)``: :func:`chain_state` on the positions ``qjet[0, 0]``
    writes the tool's ``R[0, 0]``, ``p[0, 0]`` and Jacobian rows ``Jv[0, 0]``, ``Jw[0, 0]``,
    which :func:`task_error_jacobian` takes: what the nominal's filter and the closure's
    Newton iteration evaluate at every step. The callers unpack this tuple and
    :func:`kernel_constants`' once, before their loops, and call the two kernels
    themselves: each unpacking of a tuple of arrays counts a reference to each array, and
    a kernel called with 23 arrays passes each as its 9 or more fields, which together
    made up a third of a state's cost (1.40-1.62 against 0.92-1.04 us on rrrrr's five
    joints, measured side by side; ``bench/bench_kinematics.py`` prints the current one).
    """
    return (
        np.zeros((1, 1, n)),  # the state as a jet of order 0: its positions go in [0, 0]
        np.zeros((1, 1, 3, 3)),  # the tool's rotation
        np.zeros((1, 1, 3)),  # its position
        np.zeros((1, 1, 3, n)),  # the Jacobian's linear rows
        np.zeros((1, 1, 3, n)),  # its angular rows
        chain_work(1, n),
    )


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


def task_partials(robot: Robot, task: TaskSpace, qjet: FloatArray) -> FloatArray:
    r"""Return :math:`\partial x^{(k)}/\partial q^{(j)}` at a batch of joint jets.

    What :func:`task_kinematics` returns as ``partials``, without the task's value and its
    derivatives, which the closure's sensitivity (the only caller) does not use; nor are
    the jets checked: they come from a closure.

    Args:
        robot: The robot.
        task: The task space.
        qjet: Joint positions, velocities, accelerations and jerks, shape (4, B, n).

    Returns:
        ``P[k-1, j]``, shape (3, 4, B, m, n).
    """
    qjet = np.ascontiguousarray(qjet, dtype=float)
    cj = chain_jets(robot, qjet)
    J = task.jacobian_jet(cj.Jv, cj.Jw, cj.R)
    return _partials(task, cj, J, qjet)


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
    :math:`G_l = \partial R/\partial q_l = [a_l]_\times R` (zero for prismatic joints), so
    :math:`G_l^{(p)} = \sum_s \binom{p}{s} [a_l^{(s)}]_\times R^{(p-s)}`. Every term of
    :math:`\partial\hat\omega^{(k)}/\partial q^{(j)}_l` is then
    :math:`[a_l^{(s)}]_\times M_{pq}` or :math:`M_{pq} [a_l^{(s)}]_\times^T` with
    :math:`M_{pq} = R^{(p)} R^{(q)T}`, the same for every joint: summed over them into
    :math:`X_s` and :math:`Y_s`, the vee of :math:`[a]_\times X - Y [a]_\times` is
    :math:`\tfrac12 ((\mathrm{tr} X - \mathrm{tr} Y) I - X + Y^T) a`. Per joint that is a
    3x3 matrix times its axis' jet, where a product with each joint's :math:`G_l` took
    8 ms for 200 nodes of a 9-joint pose robot (1.6 ms this way).
    """
    R = cj.R  # (4, B, 3, 3)
    a = cj.Jw  # (4, B, 3, n): the world axes' jets (zero for prismatic joints)
    M = R[:, None] @ np.swapaxes(R, -1, -2)[None, :]  # M[p, q] = R^(p) R^(q)T
    batch, n = a.shape[1], a.shape[3]
    out = np.zeros((ORDER, ORDER + 1, batch, 3, n))
    eye = np.eye(3)
    for k in range(ORDER):  # omega^(k) is the angular part of x^(k+1)
        for j in range(k + 2):
            for s in range(k + 2 - j):
                X = np.zeros((batch, 3, 3))
                Y = np.zeros((batch, 3, 3))
                for i in range(k + 1):
                    if (p := i + 1 - j - s) >= 0:  # from d R^(i+1) / d q^(j) R^(k-i)T
                        X += comb(k, i) * comb(i + 1, j) * comb(i + 1 - j, s) * M[p, k - i]
                    if (q := k - i - j - s) >= 0:  # from R^(i+1) (d R^(k-i) / d q^(j))^T
                        Y += comb(k, i) * comb(k - i, j) * comb(k - i - j, s) * M[i + 1, q]
                tr = np.trace(X, axis1=-2, axis2=-1) - np.trace(Y, axis1=-2, axis2=-1)
                L = 0.5 * (tr[:, None, None] * eye - X + np.swapaxes(Y, -1, -2))
                out[k, j] += L @ a[s]
    return out
