r"""The transcribed window problem: built once, evaluated many times (section 3.3).

The only unknowns are the values of z at the nodes of every element (left end plus Gauss
points). At each Gauss node, :math:`z', z'', z'''` follow from the element's interpolant,
:math:`q_m` and its derivatives from the closure (:mod:`manifold`), and the cost is the
Gauss quadrature of

* ``squared``: :math:`\|q'''\|_Q^2` (the classic minimum-jerk criterion), or
* ``norm``: :math:`\|q'''\|_Q` (the thesis's eq. 2.1.4).

The conditions at both window ends (matching the nominal's q, q', q'' there, and q''' for a
C3 splice) and the C2 conditions between elements are linear: :math:`A z = F` (eqs
3.3.19-3.3.26), built sparse. Matching z''' suffices for all of q''': at an end, q_m'''
follows from the closure :math:`J_m q_m''' = x''' - 2 J' q'' - J'' q' - J_z z'''` with the
same lower-order state and the same task jerk x''' as the nominal's. The Jacobian of
:math:`q'''` at the Gauss nodes with respect to z is exact and assembled element by element;
the cost gradient is its contraction.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import cache, cached_property
from itertools import pairwise
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from mjplan._jit import njit
from mjplan.exceptions import ShapeError
from mjplan.limits import JointLimits, stroke
from mjplan.metrics import BoundaryState
from mjplan.optimize.manifold import (
    Closure,
    ClosureError,
    Parametrization,
    branch_changes,
    close,
    close_positions,
    closure_sensitivity,
    minimum_jerk,
    project_batch,
)
from mjplan.optimize.manifold import load_kernels as load_closure_kernels
from mjplan.optimize.mesh import Element
from mjplan.optimize.operators import operators, vandermonde
from mjplan.qp import CscMatrix, CsrMatrix, coo_to_csc
from mjplan.robot import Robot
from mjplan.tasks import TaskSpace
from mjplan.trajectory import TaskSample, TaskTrajectory

FloatArray = NDArray[np.float64]
Objective = Literal["squared", "norm"]


@dataclass(frozen=True)
class Evaluation:
    """The problem evaluated at one z.

    Attributes:
        cost: The transcribed cost: the jerk's, plus the held elements' snap penalty.
        element_costs: The jerk's part on each element.
        qddd: Joint jerk at the Gauss nodes, shape (B, n).
        G: d q''' / d z at the Gauss nodes, shape (B, n, Nz); None without gradient.
        gradient: d cost / d z, shape (Nz,); None without gradient.
        q: Joint jets (q, q', q'', q''') at the Gauss nodes, shape (4, B, n).
        dq: The closure's sensitivities d q^(k) / d z^(d) at the nodes, shape
            (4, B, n, 4, r); None without gradient. :meth:`WindowProblem.jacobian` turns
            them into d q^(k) / d z, what a limit on q^(k) linearizes with.
        penalty: The snap penalty's residuals ``penalty_rows @ z``; its cost is their
            squared norm.
        J: The task Jacobians at the nodes' positions, shape (B, m, n): what the gradient
            is derived from when it is asked for later (:meth:`WindowProblem.evaluate`).
    """

    cost: float
    element_costs: FloatArray
    qddd: FloatArray
    G: FloatArray | None
    gradient: FloatArray | None
    q: FloatArray | None = None
    dq: FloatArray | None = None
    penalty: FloatArray = field(default_factory=lambda: np.zeros(0))
    J: FloatArray | None = None


class WindowProblem:
    """One high-jerk window transcribed on a mesh.

    Args:
        robot: The robot.
        task: The task space.
        trajectory: The task trajectory.
        mesh: The mesh elements, contiguous from the window start to its end.
        par: The parametrization (z and q_m joints).
        start: Boundary state at the window start (from the nominal).
        end: Boundary state at the window end.
        Q: Joint weight diagonal.
        objective: ``squared`` or ``norm``.
        reference: Reference samples ``(t, q)`` used to warm-start the closure [s, rad/m].
        continuity: Derivatives of z matched to the boundary states at both ends: 3 (q, q',
            q'': a C2 splice) or 4 (and the jerk: C3, at each end whose state has one).
        turn: On held elements the cost also prices the snap of z, ``turn^2`` times the
            integral of its Q-weighted square, so the jerk turns from the nominal's to the
            window's over about ``turn`` seconds [s] (see :meth:`_snap_rows`).
        limits: Joint limits the motion keeps at every Gauss node (position, velocity,
            acceleration and jerk; :meth:`limit_rows`), or None.
        margins: How far inside each limit the nodes keep, as a fraction of the limit's
            scale (the half-stroke, or the rate limit), shape (4, 2, n): derivative
            (position, velocity, acceleration, jerk), side (lower, upper), joint. None:
            :data:`LIMIT_MARGIN`.
        price_scale: How many times :data:`mjplan.optimize.solver.LIMIT_PRICE` the SQP's
            exact penalty prices a unit of limit violation (raised only where a window's
            passes keep ending outside a limit).
    """

    #: The fraction of each limit the nodes keep inside it by default, per derivative
    #: (position, velocity, acceleration, jerk), so that the samples between the nodes (and
    #: their finite differences) keep the limit too. Zero for positions: a nominal held at
    #: a stroke's end (the nominal filter saturates there) rides the limit through a window
    #: whose ends sit on it, and 2 % of the stroke inside cost up to 5 times the nominal on
    #: random planar6 paths. Where the samples then pass a limit by a hair, the window
    #: raises that joint's margin and solves again (``window._tighten``).
    LIMIT_MARGIN = (0.0, 0.02, 0.02, 0.02)
    #: Rows enter a subproblem only where a node uses more than this fraction of a limit
    #: (a step inside the trust region moves a value far less than the rest of the range).
    NEAR_FRACTION = 0.3

    def __init__(
        self,
        robot: Robot,
        task: TaskSpace,
        trajectory: TaskTrajectory,
        mesh: list[Element],
        par: Parametrization,
        start: BoundaryState,
        end: BoundaryState,
        Q: FloatArray,
        objective: Objective,
        reference: tuple[FloatArray, FloatArray],
        continuity: int = 3,
        turn: float = 0.0,
        limits: JointLimits | None = None,
        margins: FloatArray | None = None,
        price_scale: float = 1.0,
    ) -> None:
        if continuity not in (3, 4):
            raise ShapeError(f"continuity = {continuity} must be 3 (a C2 splice) or 4 (C3)")
        self.continuity = continuity
        self.limits = limits
        if not price_scale > 0.0:
            raise ShapeError(f"price_scale = {price_scale} must be positive")
        self.price_scale = float(price_scale)
        if margins is not None and np.shape(margins) != (4, 2, robot.nq):
            raise ShapeError(f"margins of shape {np.shape(margins)}; need (4, 2, {robot.nq})")
        self.margins = (
            self.default_margins(robot.nq) if margins is None else np.asarray(margins, dtype=float)
        )
        self.robot, self.task, self.trajectory = robot, task, trajectory
        self.mesh = list(mesh)
        self.par = par
        self.start, self.end = start, end
        self.Q = np.asarray(Q, dtype=float)
        self.objective = objective
        self.reference = reference
        self.r = len(par.z)
        self.n_evaluations = 0
        self.n_gradients = 0
        # the latest evaluations, newest last: the start check, the SQP's first step and its
        # accepted iterate are asked for again at the same z (see :meth:`evaluate`)
        self._recent: list[tuple[FloatArray, Evaluation]] = []
        # per element: node offsets, Gauss times, evaluation matrices scaled to time
        self._offsets = np.cumsum([0] + [e.order + 1 for e in self.mesh])
        self.n_nodes = int(self._offsets[-1])
        self.nz = self.n_nodes * self.r
        self._E: list[list[FloatArray]] = []
        self._E_stack: list[FloatArray] = []
        weights, times, owner = [], [], []
        for i, el in enumerate(self.mesh):
            ops = operators(el.order)
            gauss = ops.nodes[1:]
            self._E.append([E_d * (2.0 / el.h) ** d for d, E_d in enumerate(ops.at_gauss())])
            self._E_stack.append(np.stack(self._E[-1]))  # (4, order, order+1), for _assemble
            weights.append(0.5 * el.h * ops.weights)
            times.append(el.times(gauss))
            owner.append(np.full(el.order, i))
        self.quad_weights = np.concatenate(weights)
        self.gauss_times = np.concatenate(times)
        self._owner = np.concatenate(owner)
        self._inner_bounds = np.array([e.t0 for e in self.mesh[1:]])  # where elements meet
        # rows of the Gauss nodes among all nodes (each element: left end, then Gauss points)
        self._gauss_rows = np.concatenate(
            [self._offsets[i] + np.arange(1, el.order + 1) for i, el in enumerate(self.mesh)]
        )
        target = trajectory.sample(self.gauss_times)
        self._x_value, self._x_dot = target.value, target.xd
        # the closure starts from the latest closed positions at the Gauss nodes (B, n), or
        # their jets (4, B, n) when a closure left them: those start the closures between
        self._latest: FloatArray = self._reference_q(self.gauss_times)
        self.A, self.F = self._constraints()
        self.penalty_rows = self._snap_rows(turn)
        # dense copies, made once: the SQP's subproblems and the projection use them every step
        self.A_dense = self.A.toarray()
        self.penalty_dense = self.penalty_rows.toarray()
        self._penalty_T = self.penalty_rows.T  # for the gradient, transposed once

    @classmethod
    def default_margins(cls, n: int) -> FloatArray:
        """:data:`LIMIT_MARGIN` for ``n`` joints, shape (4, 2, n)."""
        default = np.asarray(cls.LIMIT_MARGIN, dtype=float)[:, None, None]
        return np.broadcast_to(default, (4, 2, n)).copy()

    # ------------------------------------------------------------------ layout
    @property
    def node_times(self) -> FloatArray:
        """Times of all nodes, element by element [s]."""
        return np.concatenate([el.times(operators(el.order).nodes) for el in self.mesh])

    def element_slice(self, i: int) -> slice:
        """Rows of z (as an (n_nodes, r) array) belonging to element i."""
        return slice(int(self._offsets[i]), int(self._offsets[i + 1]))

    def _reference_q(self, t: FloatArray) -> FloatArray:
        ts, qs = self.reference
        # the samples around t only: np.interp copies each (strided) column it is given,
        # and the reference is the whole nominal (a column of the thesis's is 160 kB)
        if t.size and np.isfinite(t).all():  # (a NaN's slice would be the last sample)
            lo = max(int(np.searchsorted(ts, t.min())) - 1, 0)
            hi = min(int(np.searchsorted(ts, t.max())) + 2, ts.size)
            ts, qs = ts[lo:hi], qs[lo:hi]
        return np.stack([np.interp(t, ts, qs[:, j]) for j in range(qs.shape[1])], axis=1)

    def warm_start(self, t: FloatArray) -> FloatArray:
        """Positions to start the closure from at times ``t``, shape (len(t), n).

        The latest closure at the Gauss nodes: it belongs to the current z, which can lie
        far from the reference's, and a Newton started from the nominal's q_m there can
        fail to find the closure at all. Where that closure left its jets, a time between
        two nodes whose Taylor steps agree starts from the nearer one's (off by the fourth
        derivative times (h/2)^4 / 24 for nodes h apart, against the second times h^2 / 8
        when interpolated); elsewhere the node positions are interpolated
        (:func:`_positions_at`).
        """
        tt = np.atleast_1d(np.asarray(t, dtype=float))
        return _positions_at(self.gauss_times, self.latest_warm[1], tt)

    def reference_guess(self) -> FloatArray:
        """Return the reference samples' z at the nodes, moved onto ``A z = F``.

        The reference (the nominal) lies on the manifold everywhere and meets the boundary
        states, so this z closes where the minimum-jerk guess may not: that guess can leave
        the region of z for which any q_m reaches the task.
        """
        t = self.node_times
        q = self._reference_q(t)
        self._latest = q[self._gauss_rows]
        self._recent = []  # from another warm start a closure may find another branch
        return self.project_onto_constraints(q[:, list(self.par.z)].reshape(-1))

    @property
    def latest_closure(self) -> tuple[FloatArray, FloatArray]:
        """The Gauss node times [s] and the positions the latest closure found there (B, n)."""
        return self.gauss_times, self._latest if self._latest.ndim == 2 else self._latest[0]

    @property
    def latest_warm(self) -> tuple[FloatArray, FloatArray]:
        """The Gauss node times [s] and the latest closure's jets there (4, B, n).

        Only the positions (B, n) where the latest positions came from elsewhere (the
        reference, a warm start): what :meth:`set_warm_start` takes.
        """
        return self.gauss_times, self._latest

    def set_warm_start(self, t: FloatArray, q: FloatArray) -> None:
        """Start the next closure from positions (N, n), or jets (4, N, n), at times ``t`` [s]."""
        self._latest = _positions_at(np.asarray(t, dtype=float), q, self.gauss_times)
        self._recent = []  # from another warm start a closure may find another branch

    # ------------------------------------------------------------------ constraints
    def _constraints(self) -> tuple[CscMatrix, FloatArray]:
        """A z = F: z's derivatives at both ends and where elements meet, per z joint.

        C2 where elements meet, C3 next to a held element (:func:`joint_conditions`).
        """
        r, E = self.r, len(self.mesh)
        rows: list[NDArray[np.intp]] = []
        cols: list[NDArray[np.intp]] = []
        vals: list[FloatArray] = []
        zi = list(self.par.z)
        zs = [np.asarray(v)[zi] for v in _jets(self.start)[: self.continuity]]
        ze = [np.asarray(v)[zi] for v in _jets(self.end)[: self.continuity]]
        joins = [joint_conditions(a, b) for a, b in zip(self.mesh[:-1], self.mesh[1:], strict=True)]
        F = np.zeros((len(zs) + len(ze) + sum(joins)) * r)

        # a derivative row of order d is scaled by (h/2)^d, a time unit of the element: the
        # rows are then O(1) whatever the element's length (a 10 ms element's jerk row is
        # otherwise 1e6 times its position row, and the projection onto A z = F and the QP
        # lose the constraints to round-off). The rows of every z joint are alike: written
        # once for the first, then repeated for the others, their columns shifted by one.
        def put(row: int, el: int, side: int, k: int, sign: float, unit: float) -> None:
            """Rows row .. row + k - 1: derivatives 0 .. k - 1 at element el's end ``side``."""
            e = self.mesh[el]
            scales = np.array([(unit * 2.0 / e.h) ** d for d in range(k)])
            w = _end_rows(e.order)[side, :k] * scales[:, None]
            d, j = np.nonzero(w)
            rows.append(row + d)
            cols.append((int(self._offsets[el]) + j) * r)
            vals.append(-w[d, j] if sign < 0 else w[d, j])

        first, last = self.mesh[0].h / 2, self.mesh[-1].h / 2
        put(0, 0, 0, len(zs), 1.0, first)
        row = len(zs)
        for b in range(E - 1):
            unit = 0.25 * (self.mesh[b].h + self.mesh[b + 1].h)
            put(row, b, 1, joins[b], 1.0, unit)
            put(row, b + 1, 0, joins[b], -1.0, unit)
            row += joins[b]
        put(row, E - 1, 1, len(ze), 1.0, last)
        row += len(ze)
        per = row  # rows per z joint
        for c in range(r):
            F[c * per : c * per + len(zs)] = [zs[d][c] * first**d for d in range(len(zs))]
            F[(c + 1) * per - len(ze) : (c + 1) * per] = [
                ze[d][c] * last**d for d in range(len(ze))
            ]
        rr, cc, vv = np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)
        all_rows = np.concatenate([rr + c * per for c in range(r)])
        all_cols = np.concatenate([cc + c for c in range(r)])
        return coo_to_csc(np.tile(vv, r), all_rows, all_cols, (r * per, self.nz)), F

    def _snap_rows(self, turn: float) -> CsrMatrix:
        r"""Rows R with :math:`\|R z\|^2 = turn^2 \int_{held} \|z''''\|_{Q_z}^2 dt`.

        A C3 end pins the jerk, and the integral of the squared jerk does not price how
        fast the jerk then turns to the window's own: the optimum turns it as fast as the
        end element's polynomial allows, and a turn within a sample or two reads as a jerk
        step in the five-point measure. Pricing the snap there makes the turn take about
        ``turn`` seconds (the two terms balance at that width). The quadrature is exact:
        z'''' is a polynomial of degree n - 4 on an element of order n.
        """
        counts: list[NDArray[np.intp]] = []  # entries per row
        cols: list[NDArray[np.intp]] = []
        vals: list[FloatArray] = []
        Qz = self.Q[list(self.par.z)]
        row = 0
        for i, el in enumerate(self.mesh):
            if not el.held or turn <= 0.0 or el.order < 4:
                continue
            ops = operators(el.order)
            E4 = _snap_at_gauss(el.order) * (2.0 / el.h) ** 4
            w = 0.5 * el.h * ops.weights
            base = int(self._offsets[i])
            n, r = el.order, self.r
            # row b * r + c: Gauss point b, z joint c, over the element's node columns j
            scale = turn * np.sqrt(w[:, None] * Qz[None, :])  # (n, r)
            vals.append((scale[:, :, None] * E4[:, None, :]).reshape(-1))
            counts.append(np.full(n * r, n + 1))
            node_cols = (base + np.arange(n + 1))[None, :] * r + np.arange(r)[:, None]  # (r, n+1)
            cols.append(np.broadcast_to(node_cols, (n, r, n + 1)).reshape(-1))
            row += n * r
        if not vals:
            return CsrMatrix.empty((row, self.nz))
        # every row holds its element's n + 1 node columns, ascending: CSR as it stands
        data, indices = np.concatenate(vals), np.concatenate(cols)
        indptr = np.concatenate([[0], np.cumsum(np.concatenate(counts))])
        return CsrMatrix(data, indices, indptr, (row, self.nz))

    def constraint_residual(self, z: FloatArray) -> FloatArray:
        """Return ``A z - F`` (each derivative row in a time unit of its element)."""
        return np.asarray(self.A @ z - self.F)

    @property
    def degrees_of_freedom(self) -> int:
        """Free variables left by the constraints."""
        return self.nz - self.A.shape[0]

    # ------------------------------------------------------------------ interpolation
    def z_at(self, z: FloatArray, t: FloatArray, count: int = 4) -> FloatArray:
        """Return z and its first ``count - 1`` time derivatives at times ``t``.

        Shape (count, len(t), r); ``count`` 1 is z alone (the splice, a carried start).
        """
        Z = z.reshape(self.n_nodes, self.r)
        tt = np.atleast_1d(np.asarray(t, dtype=float))
        out = np.zeros((count, tt.size, self.r))
        idx = np.searchsorted(self._inner_bounds, tt, side="right")
        groups: list[tuple[int, slice | NDArray[np.bool_]]]
        if tt.size < 2 or bool(np.all(idx[1:] >= idx[:-1])):
            # times in order (every caller's): each element's are one run, a slice
            cuts = np.searchsorted(idx, np.arange(len(self.mesh) + 1))
            groups = [(i, slice(a, b)) for i, (a, b) in enumerate(pairwise(cuts)) if b > a]
        else:
            groups = [(int(i), idx == i) for i in np.unique(idx)]
        for i, sel in groups:
            el = self.mesh[i]
            tau = np.minimum(np.maximum(2.0 * (tt[sel] - el.t0) / el.h - 1.0, -1.0), 1.0)
            Zi = Z[self.element_slice(i)]
            for d, E_d in enumerate(operators(el.order).evaluations(tau, count)):
                out[d, sel] = E_d * (2.0 / el.h) ** d @ Zi
        return out

    def joint_motion(
        self,
        z: FloatArray,
        t: FloatArray,
        q_guess: FloatArray | None = None,
        target: TaskSample | None = None,
    ) -> FloatArray:
        """Return the joint jets (q, q', q'', q''') at times ``t`` on the manifold, (4, N, n).

        ``q_guess`` (N, n) warm-starts the closure; default: :meth:`warm_start`.
        ``target``: the task at ``t`` when the caller has it (default: sampled here).
        """
        tt = np.atleast_1d(np.asarray(t, dtype=float))
        zj = self.z_at(z, tt)
        if target is None:
            target = self.trajectory.sample(tt)
        ref = self.warm_start(tt) if q_guess is None else q_guess
        guess = ref[:, list(self.par.m)]
        cl = close(
            self.robot, self.task, self.par, zj, target.value, target.xd, guess, sensitivity=False
        )
        return cl.q

    def instantaneous_cost(self, z: FloatArray, t: FloatArray) -> FloatArray:
        r"""Return :math:`\|q'''\|_Q` at times ``t``."""
        qddd = self.joint_motion(z, t)[3]
        return np.sqrt(np.einsum("bn,n,bn->b", qddd, self.Q, qddd))

    # ------------------------------------------------------------------ evaluation
    def _phi(self, qddd: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Integrand and its gradient with respect to q''' at each node."""
        Qq = qddd * self.Q
        sq = np.einsum("bn,bn->b", qddd, Qq)
        if self.objective == "squared":
            return sq, 2.0 * Qq
        norm = np.sqrt(sq)
        safe = np.maximum(norm, 1e-12)  # the norm is not differentiable at zero jerk
        return norm, Qq / safe[:, None]

    #: How many of the latest evaluations :meth:`evaluate` keeps to answer again.
    RECENT = 3
    #: Steps of the continuation that checks a suspected change of branch between nodes.
    _CONTINUATION = 24

    def evaluate(self, z: FloatArray, gradient: bool = True) -> Evaluation:
        """Evaluate the cost (and its gradient, and d q'''/dz) at ``z``.

        A z evaluated lately (one of the last :attr:`RECENT`) is answered from that
        evaluation, not closed again: the start's check, the SQP's first step and the
        measuring of its result each ask for a z evaluated shortly before. Asked for a
        gradient it lacks, the evaluation is completed from its closure: the SQP evaluates
        a trial point without one and asks for it only once the step is accepted. The
        closure's warm start is then set from it, as a new closure would set it.
        """
        for k in range(len(self._recent) - 1, -1, -1):
            old_z, ev = self._recent[k]
            if np.array_equal(old_z, z):
                if gradient and ev.G is None:
                    ev = self._differentiated(z, ev)
                    self._recent[k] = (old_z, ev)
                if ev.q is not None:
                    self._latest = ev.q
                return ev
        ev = self._evaluate(z, gradient)
        self._recent = [*self._recent[1 - self.RECENT :], (z.copy(), ev)]
        return ev

    def _evaluate(self, z: FloatArray, gradient: bool) -> Evaluation:
        Z = z.reshape(self.n_nodes, self.r)
        B = self.gauss_times.size
        zjet = np.zeros((4, B, self.r))
        start = 0
        for i, el in enumerate(self.mesh):
            block = Z[self.element_slice(i)]
            for d in range(4):
                zjet[d, start : start + el.order] = self._E[i][d] @ block
            start += el.order
        cl = close(
            self.robot,
            self.task,
            self.par,
            zjet,
            self._x_value,
            self._x_dot,
            self.latest_closure[1][:, list(self.par.m)],
            sensitivity=gradient,
        )
        jumps = self._branch_changes(z, cl.q)
        if jumps.size:
            # kept out of the warm start: the next closure starts from the branch it had
            raise ClosureError(
                f"closure of q_m changed branch between nodes at t = "
                f"{', '.join(f'{self.gauss_times[k]:.3f}' for k in jumps[:3])} s",
                failed=np.unique(np.concatenate([jumps, jumps + 1])),
            )
        self._latest = cl.q
        self.n_evaluations += 1
        qddd = cl.q[3]
        phi, dphi = self._phi(qddd)
        wphi = self.quad_weights * phi
        per_element = np.bincount(self._owner, weights=wphi, minlength=len(self.mesh))
        element_costs = per_element.astype(float)
        penalty = np.asarray(self.penalty_rows @ z)
        cost = float(wphi.sum() + penalty @ penalty)
        ev = Evaluation(cost, element_costs, qddd, None, None, q=cl.q, penalty=penalty, J=cl.J)
        if not gradient or cl.dq is None:
            return ev
        return self._with_gradient(ev, cl.dq, dphi)

    def _differentiated(self, z: FloatArray, ev: Evaluation) -> Evaluation:
        """``ev`` (at ``z``, without gradient) with its gradient, from its closure."""
        if ev.q is None or ev.J is None:  # pragma: no cover - _evaluate keeps both
            return self._evaluate(z, True)
        closure = Closure(q=ev.q, J=ev.J, dq=None)
        dq = closure_sensitivity(self.robot, self.task, self.par, closure)
        return self._with_gradient(ev, dq, self._phi(ev.qddd)[1])

    def _with_gradient(self, ev: Evaluation, dq: FloatArray, dphi: FloatArray) -> Evaluation:
        """``ev`` with the Jacobian of its jerk and its cost gradient, from ``dq``."""
        self.n_gradients += 1
        Gz = self._assemble(dq[3])
        grad = np.einsum("b,bn,bnz->z", self.quad_weights, dphi, Gz)
        grad = grad + 2.0 * np.asarray(self._penalty_T @ ev.penalty)
        return replace(ev, G=Gz, gradient=grad, dq=dq)

    def _branch_changes(self, z: FloatArray, q: FloatArray) -> NDArray[np.intp]:
        """The nodes after which the closure ``q`` (4, B, n) at ``z`` changed branch.

        :func:`~mjplan.optimize.manifold.branch_changes` names the pairs of neighbouring
        nodes whose Taylor steps do not predict each other; a fast motion on a coarse mesh
        can do that too, so each such pair is followed by continuation: the closure is
        carried from the first node to the second over ``_CONTINUATION`` steps of z, each
        started from the last (with a secant predictor). A pair whose continuation does
        not arrive where the second node's closure is (or breaks on the way) lies on two
        branches.
        """
        cand = branch_changes(self.gauss_times, q)
        if cand.size == 0:
            return cand
        g, m = self.gauss_times, list(self.par.m)
        s = np.linspace(0.0, 1.0, self._CONTINUATION + 1)[1:]
        ts = g[cand][:, None] + s[None, :] * (g[cand + 1] - g[cand])[:, None]  # (c, S)
        zt = self.z_at(z, ts.reshape(-1), 1)[0].reshape(cand.size, s.size, self.r)
        x = self.trajectory.sample(ts.reshape(-1)).value.reshape(cand.size, s.size, -1)
        qm, prev = q[0][cand][:, m], q[0][cand][:, m]
        broken = np.zeros(cand.size, dtype=bool)
        for i in range(s.size):
            guess = 2.0 * qm - prev  # the secant step (none at the first)
            try:
                out = close_positions(
                    self.robot, self.task, self.par, zt[:, i], x[:, i], guess, tol=1e-10
                )
            except ClosureError as e:
                broken[e.failed] = True
                break
            prev, qm = qm, out[:, m]
        arrived = np.max(np.abs(qm - q[0][cand + 1][:, m]), axis=1) < 1e-6
        return np.asarray(cand[broken | ~arrived])

    def _assemble(self, S: FloatArray) -> FloatArray:
        """Node sensitivities d q / d z^(d), (B, n, 4, r), as d q / d z, shape (B, n, Nz)."""
        B, n = S.shape[:2]
        G = np.zeros((B, n, self.n_nodes, self.r))
        start = 0
        for i, el in enumerate(self.mesh):
            sl = slice(start, start + el.order)
            # dq_b / dZ[j, c] = sum_d S[b, :, d, c] E_d[b, j]
            G[sl, :, self.element_slice(i), :] = np.einsum(
                "bndc,dbj->bnjc", S[sl], self._E_stack[i]
            )
            start += el.order
        return G.reshape(B, n, self.nz)

    def jacobian(self, ev: Evaluation, k: int) -> FloatArray:
        """Return d q^(k) / d z at the Gauss nodes, shape (B, n, Nz), from an evaluation.

        Args:
            ev: An evaluation made with ``gradient=True``.
            k: The derivative: 0 (positions) .. 3 (jerk).
        """
        if ev.dq is None:
            raise ShapeError("the evaluation holds no sensitivities: evaluate with gradient=True")
        if not 0 <= k <= 3:
            raise ShapeError(f"derivative order k = {k} must be 0, 1, 2 or 3")
        if k == 3 and ev.G is not None:
            return ev.G
        return self._assemble(ev.dq[k])

    # ------------------------------------------------------------------ joint limits
    @cached_property
    def _limit_kinds(self) -> list[tuple[int, FloatArray, FloatArray, FloatArray, FloatArray]]:
        """Per derivative k with a finite limit: (k, lower, upper, centre, scale), shape (n,).

        ``lower`` and ``upper`` are the bounds the nodes keep (the limit, ``margins`` inside);
        ``scale`` is the half-stroke or the limit, the unit a violation is counted in.
        Made once: every step's rows and every merit ask for them.
        """
        lim = self.limits
        if lim is None:
            return []
        out = []
        finite = np.isfinite(lim.lower) & np.isfinite(lim.upper)
        if finite.any():
            lo, hi = np.where(finite, lim.lower, -np.inf), np.where(finite, lim.upper, np.inf)
            centre, half = stroke(lo, hi)  # -inf + inf would warn of a NaN
            reach = np.where(finite, half, 0.0)
            m = self.margins[0]
            out.append((0, lo + m[0] * reach, hi - m[1] * reach, centre, half))
        for k, rate in ((1, lim.velocity), (2, lim.acceleration), (3, lim.jerk)):
            if np.isfinite(rate).any():
                m = self.margins[k]
                lower, upper = -rate * (1.0 - m[0]), rate * (1.0 - m[1])
                out.append((k, lower, upper, np.zeros_like(rate), rate))
        return out

    def limit_rows(self, ev: Evaluation) -> tuple[FloatArray, FloatArray] | None:
        """The joint limits at the Gauss nodes, linearized at ``ev``: rows ``G d <= h``.

        Each row is in units of its limit (a violation of 1 is a whole half-stroke or a
        whole rate limit), for the nodes that use more than :data:`NEAR_FRACTION` of it;
        None when there are none. ``ev`` must hold the sensitivities (``gradient=True``).
        """
        if ev.q is None:
            raise ShapeError("the evaluation holds no joint motion: evaluate it first")
        G_parts, h_parts = [], []
        for k, lo, hi, centre, scale in self._limit_kinds:
            v = ev.q[k]  # (B, n)
            near = np.abs(v - centre) > self.NEAR_FRACTION * scale
            near &= np.isfinite(scale)[None, :]
            if not near.any():
                continue
            D = self.jacobian(ev, k)[near]  # (rows, Nz)
            vv = v[near]
            sc = np.broadcast_to(scale, v.shape)[near]
            up, down = np.broadcast_to(hi, v.shape)[near], np.broadcast_to(lo, v.shape)[near]
            G_parts += [D / sc[:, None], -D / sc[:, None]]
            h_parts += [(up - vv) / sc, (vv - down) / sc]
        if not G_parts:
            return None
        return np.vstack(G_parts), np.concatenate(h_parts)

    def violation(self, ev: Evaluation) -> float:
        """How far the nodes are outside the limits (0 inside every limit).

        The sum over nodes and joints of each excess in units of its limit.
        """
        if ev.q is None:
            raise ShapeError("the evaluation holds no joint motion: evaluate it first")
        total = 0.0
        for k, lo, hi, _, scale in self._limit_kinds:
            v = ev.q[k]
            excess = np.maximum(v - hi, 0.0) + np.maximum(lo - v, 0.0)
            ok = np.isfinite(scale)
            total += float(np.sum(excess[:, ok] / scale[ok]))
        return total

    def cost(self, z: FloatArray) -> float:
        """Return the transcribed cost at ``z``."""
        return self.evaluate(z, gradient=False).cost

    def gradient(self, z: FloatArray) -> FloatArray:
        """Return the exact gradient of the transcribed cost at ``z``."""
        g = self.evaluate(z, gradient=True).gradient
        if g is None:  # pragma: no cover - asked for above
            raise RuntimeError("no gradient")
        return g

    def element_costs_at_higher_order(self, z: FloatArray, step: int = 2) -> list[float]:
        """Every element's cost by Gauss quadrature ``step`` orders higher, z interpolated.

        This is eq. 3.3.29's :math:`I_{n+2}`; all elements are closed in one batch.
        """
        rules = [operators(el.order + step) for el in self.mesh]
        t = np.concatenate(
            [el.times(op.nodes[1:]) for el, op in zip(self.mesh, rules, strict=True)]
        )
        phi, _ = self._phi(self.joint_motion(z, t)[3])
        out, start = [], 0
        for el, op in zip(self.mesh, rules, strict=True):
            out.append(float(0.5 * el.h * op.weights @ phi[start : start + op.n]))
            start += op.n
        return out

    # ------------------------------------------------------------------ initial guess
    def initial_guess(self) -> FloatArray:
        """The minimum-jerk interpolant, projected onto the task and onto A z = F.

        The quintic between the boundary states (eqs 3.3.8-3.3.15; for a C3 splice the
        septic that also matches their jerks) is sampled at the nodes, each sample is
        moved onto the task (Algorithm 3.3), and z is then moved, with the least change,
        onto the linear constraints.
        """
        t = self.node_times
        s, e = self.start, self.end
        k = self.continuity
        q = minimum_jerk(s.t, e.t, _jets(s)[:k], _jets(e)[:k], t)
        target = self.trajectory.sample(t)
        q = project_batch(self.robot, self.task, q, target.value, self.Q)
        # the projected poses close (nearly) this z: the closure starts there, not at the
        # nominal's q_m, from which Newton can miss the closure of a z far from the nominal
        self._latest = q[self._gauss_rows]
        z = q[:, list(self.par.z)].reshape(-1)
        return self.project_onto_constraints(z)

    def project_onto_constraints(self, z: FloatArray) -> FloatArray:
        """Return the point of ``A z = F`` nearest to ``z``."""
        A = self.A_dense
        res = A @ z - self.F
        return z - A.T @ np.linalg.lstsq(A @ A.T, res, rcond=None)[0]


#: The third-order Taylor steps of two neighbouring nodes to a time between them must agree
#: this well [rad or m] for the closure there to start from the nearer one (on a smooth
#: window of the tests the nearer step lies 8e-5 from the closure, against 5e-3 for the
#: positions interpolated).
TAYLOR_AGREEMENT = 1e-3


def load_kernels(robot: Robot, task: TaskSpace) -> None:
    """Load the windows' compiled kernels into this process (from numba's cache).

    The closure's (:func:`mjplan.optimize.manifold.load_kernels`), the interpolation's
    (:func:`~mjplan.optimize.operators.vandermonde`) and the closure's warm starts'
    (:func:`_taylor_starts`). A pool's workers forked afterwards share them; otherwise
    each loads them on its first window (60 ms on a slow machine), inside that window's
    time and budget.
    """
    load_closure_kernels(robot, task)
    vandermonde(np.zeros(1), 1)
    right = np.ones(1, dtype=np.intp)
    _taylor_starts(np.zeros(2), np.zeros((4, 2, 1)), np.zeros(1), right, 1.0, np.zeros((1, 1)))


def _positions_at(t: FloatArray, q: FloatArray, at: FloatArray) -> FloatArray:
    """Positions at times ``at`` from positions (N, n) or jets (4, N, n) known at ``t``.

    Jets: the third-order Taylor step from the nearest of ``t`` (off by the fourth
    derivative times (h/2)^4 / 24 for times h apart, against the second times h^2 / 8
    interpolated: a Newton step or two fewer from there), where the steps from both
    neighbours agree to :data:`TAYLOR_AGREEMENT`; elsewhere, and from positions alone,
    the positions interpolated.
    """
    qq = np.asarray(q, dtype=float)
    positions = qq if qq.ndim == 2 else qq[0]
    between = np.stack([np.interp(at, t, positions[:, j]) for j in range(positions.shape[1])], 1)
    if qq.ndim == 2:
        return between
    right = np.clip(np.searchsorted(t, at), 1, t.size - 1)
    _taylor_starts(
        np.ascontiguousarray(t, dtype=float), np.ascontiguousarray(qq),
        np.ascontiguousarray(at, dtype=float), right, TAYLOR_AGREEMENT, between,
    )  # fmt: skip
    return between


@njit
def _taylor_starts(
    t: FloatArray,
    jets: FloatArray,
    at: FloatArray,
    right: NDArray[np.intp],
    agreement: float,
    out: FloatArray,
) -> None:  # pragma: no cover - compiled; tested through _positions_at
    """Put the nearer node's Taylor step into ``out[b]`` where both neighbours' agree.

    ``right[b]`` is the node after ``at[b]`` (at least 1); ``out`` holds the positions
    interpolated, kept where the steps disagree: there the jets do not describe the motion
    between the nodes (a fold of the chart near: Newton started there can land on the
    other branch), and the positions interpolated are the safer start. Compiled: the
    splice's hundreds of samples make the array expression's temporaries cost more than
    the closure it starts (the same operations in the same order: the same bits).
    """
    n = jets.shape[2]
    left_step = np.empty(n)
    right_step = np.empty(n)
    for b in range(at.size):
        r = right[b]
        for side in range(2):
            k = r - 1 + side
            h = at[b] - t[k]
            step = left_step if side == 0 else right_step
            for j in range(n):
                step[j] = jets[0, k, j] + h * (
                    jets[1, k, j] + h / 2.0 * (jets[2, k, j] + h / 3.0 * jets[3, k, j])
                )
        worst = 0.0
        for j in range(n):
            gap = abs(left_step[j] - right_step[j])
            if gap != gap:  # not a number (max() would drop it): no agreement, as np.max
                worst = gap
                break
            worst = max(worst, gap)
        if worst <= agreement:
            nearer = left_step if at[b] - t[r - 1] <= t[r] - at[b] else right_step
            for j in range(n):
                out[b, j] = nearer[j]


@cache
def _end_rows(n: int) -> FloatArray:
    """Rows of derivatives 0 .. 3 at an element's ends from its node values, (2, 4, n + 1).

    Side 0 is the left end (tau = -1), side 1 the right (tau = 1); in tau, as
    :meth:`~mjplan.optimize.operators.Operators.end_row` gives them.
    """
    ops = operators(n)
    out = np.stack([[ops.end_row(tau, d) for d in range(4)] for tau in (-1.0, 1.0)])
    out.setflags(write=False)  # shared by every problem
    return out


@cache
def _snap_at_gauss(n: int) -> FloatArray:
    """The fourth derivative in tau at the Gauss points from the node values, order n."""
    ops = operators(n)
    out = ops.evaluation(ops.nodes[1:], 4)
    out.setflags(write=False)  # shared by every problem
    return out


def _jets(state: BoundaryState) -> tuple[FloatArray, ...]:
    """Position, velocity, acceleration and (where known) jerk of a boundary state."""
    lower = (state.q, state.qd, state.qdd)
    return lower if state.qddd is None else (*lower, state.qddd)


def joint_conditions(left: Element, right: Element) -> int:
    """Derivatives of z continuous where two elements meet: 3 (C2), 4 next to a held one.

    A held end element turns the jerk from the nominal's to the window's (a C3 splice); C2
    there would let the jerk step at its inner end instead, and re-meshing would split the
    neighbour at that step without end.
    """
    return 4 if left.held or right.held else 3


def end_conditions(state: BoundaryState, continuity: int) -> int:
    """How many derivatives of z a window end matches: the splice's, where the state has them."""
    return min(continuity, len(_jets(state)))
