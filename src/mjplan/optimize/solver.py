r"""The SQP on Clarabel: each step solves a conic subproblem under :math:`A\,d = F - A z`.

``squared``: a Gauss-Newton model. The cost is :math:`\sum_b c_b \|Q^{1/2} q'''_b\|^2 =
\|\rho(z)\|^2` with residuals :math:`\rho_b = \sqrt{c_b} Q^{1/2} q'''_b`; the step minimizes
:math:`\|\rho + J_\rho d\|^2 + d^T S d` inside an infinity-norm trust region, a quadratic
program. :math:`S` estimates the residuals' own curvature :math:`\sum_i \rho_i \nabla^2
\rho_i`, which Gauss-Newton leaves out and which is not small here (the jerk cannot go to
zero on the manifold): a secant estimate from the steps taken (:class:`Curvature`, the
update of Dennis, Gay and Welsch's NL2SOL), positive part only, so the model stays convex,
and used on a step only when it predicted the last step's decrease better than
Gauss-Newton alone.

``norm``: a quadratic model breaks down where the jerk vanishes, but the cost is a weighted
sum of Euclidean norms, which second-order cones carry exactly. The prox-linear step
minimizes :math:`\sum_b c_b \|Q^{1/2}(q'''_b + G_b d)\| + \|d\|^2 / (2t)`, a second-order
cone program with the linearized jerk inside the cones.

Both accept a step when the actual decrease is at least a tenth of the model's, and widen
or narrow the trust region (or prox parameter) by the ratio. They stop when the model
promises less than ``tol`` relative decrease, or after ``max_iter`` steps. For
``squared``, a bound on that promise comes first (:func:`_relax`, the model under the
equalities alone): when it is below ``tol`` the QP, whose step would be thrown away, is not
solved; when the relaxation's step lies inside the trust region and the limit rows, it is
the QP's solution, and the QP is not solved either. When only the trust region stops it,
the step is the model's exact minimizer in a ball of the box's reach (:func:`_ball_step`,
the model diagonalized once per iterate, so that a retry at a smaller radius costs a
scalar equation), and Clarabel solves the box QP only where a limit row binds.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import NamedTuple

import clarabel
import numpy as np
from numpy.typing import NDArray

from mjplan.exceptions import MjplanError
from mjplan.optimize.manifold import ClosureError
from mjplan.optimize.problem import Evaluation, WindowProblem
from mjplan.qp import CscMatrix, coo_to_csc

FloatArray = NDArray[np.float64]
#: A unit of joint-limit violation (a whole half-stroke or rate limit, summed over the
#: nodes) costs this many times the window's starting cost in the SQP's merit: the exact
#: penalty that keeps the optimum inside the limits.
LIMIT_PRICE = 100.0
#: Added to the diagonal of the Gauss-Newton QP's Hessian (unit diagonal in its scaled
#: variables): Clarabel stalls on Hessians with null directions.
_RIDGE = 1e-12
#: Whether a step that only the trust box stops is the largest ball step inside the box
#: (:func:`_ball_in_box`, no QP) rather than Clarabel's solution of the box QP.
BALL_STEPS = True


class SolverError(MjplanError):
    """Clarabel failed on a subproblem; carries its status and the subproblem for replay.

    Attributes:
        status: Clarabel's status string.
        subproblem: The conic subproblem that failed (None when none was built).
    """

    def __init__(
        self, message: str, status: str, subproblem: ConicSubproblem | None = None
    ) -> None:
        super().__init__(message)
        self.status = status
        self.subproblem = subproblem


@dataclass
class SolveResult:
    """Outcome of :func:`solve`.

    Attributes:
        z: The final point. cost: Its cost. status: ``converged`` or ``max_iter``.
        iterations: Accepted and rejected steps. qp_solves: Clarabel solves.
        relaxed_steps: Steps taken from the equality-only relaxation without Clarabel
            (:func:`_relaxed_step`). ball_steps: Steps that only the trust box stopped,
            taken inside it without Clarabel (:func:`_ball_in_box`).
        time_s: Wall time [s].
    """

    z: FloatArray
    cost: float
    status: str
    iterations: int = 0
    qp_solves: int = 0
    relaxed_steps: int = 0
    ball_steps: int = 0
    time_s: float = 0.0
    history: list[float] = field(default_factory=list)


@dataclass(frozen=True)
class StepRows:
    """Linear inequality rows on the SQP step d: ``G d <= h``.

    What a constraint linearized at the iterate contributes (for instance a joint limit at
    the nodes, through :meth:`WindowProblem.jacobian`); :func:`build_subproblem` stacks
    them.

    Attributes:
        G: Row matrix, shape (k, Nz).
        h: Right-hand side, shape (k,).
    """

    G: FloatArray
    h: FloatArray


@dataclass(frozen=True)
class ConicSubproblem:
    """One SQP step as Clarabel takes it: min x'Px/2 + q'x s.t. b - A x in ``cones``.

    The first ``nz`` variables are the step, each in its own unit (d = x[:nz] *
    step_scale). The rows are the equalities ``A d = F - A z``, the nonnegative rows (the
    trust region of ``squared``, then the stacked inequality rows), then the second-order
    cones of the ``norm`` model.

    Attributes:
        P: The upper triangle of the objective's Hessian, CSC (what Clarabel takes).
        q, A, b, cones: The rest of the data Clarabel takes (A in CSC).
        nz: Length of the step.
        step_scale: Unit of each step variable, shape (nz,).
        equilibrate: Let Clarabel equilibrate the data (off for the Gauss-Newton QP, which
            comes scaled: on top of that scaling, Clarabel's stalled on Hessians with null
            directions; the prox-linear SOCP needs it).
        slack: The elastic rows' slack variables: (offset, count) in x.
    """

    P: CscMatrix
    q: FloatArray
    A: CscMatrix
    b: FloatArray
    cones: list[object]
    nz: int
    step_scale: FloatArray
    equilibrate: bool = True
    slack: tuple[int, int] = (0, 0)

    def step(self, x: FloatArray) -> FloatArray:
        """Return the step d of a solution x."""
        return x[: self.nz] * self.step_scale

    def slacks(self, x: FloatArray) -> FloatArray:
        """Return the elastic rows' slacks of a solution x (what the step leaves violated)."""
        offset, count = self.slack
        return np.maximum(x[offset : offset + count], 0.0)


@dataclass(frozen=True)
class _Model:
    """The objective's part of a subproblem, as dense blocks.

    :func:`_assemble` takes their nonzeros as coordinates.

    Attributes:
        P: Hessian of the model, shape (w, w): the step's variables, then the model's own
            (the ``norm`` model's epigraph variables).
        q: Its linear term, shape (w,).
        step_scale: Unit of each step variable, shape (nz,).
        box: Trust-region radius of each step variable in its unit (rows ``|x| <= box``),
            or None.
        cone_rows: The second-order cones' rows, shape (m, w), and their right-hand side.
        predicted: The model's decrease for a step d (in cost units, before the limits).
        unit: The subproblem's objective unit, in cost units.
        lift: The curvature term's factor W in the step's units (the model adds
            ``|W^T x|^2``), shape (nz, k), or None. Kept out of P: P is banded (an element's
            nodes reach only its own Gauss points) and W W^T is dense, so the subproblem
            carries ``u = W^T x`` as k variables more, which keeps its KKT system sparse.
    """

    P: FloatArray
    q: FloatArray
    step_scale: FloatArray
    box: FloatArray | None
    cone_rows: FloatArray | None
    cone_rhs: FloatArray
    cones: list[object]
    predicted: Callable[[FloatArray], float]
    unit: float
    lift: FloatArray | None = None

    def hessian(self) -> FloatArray:
        """The model's whole Hessian in the step's units, lift included (dense)."""
        if self.lift is None:
            return self.P
        P = self.P.copy()
        P[: self.lift.shape[0], : self.lift.shape[0]] += 2.0 * (self.lift @ self.lift.T)
        return P


def _settings(equilibrate: bool) -> clarabel.DefaultSettings:
    s = clarabel.DefaultSettings()
    s.verbose = False
    s.max_iter = 200
    s.equilibrate_enable = equilibrate
    return s


def _solve_conic(sub: ConicSubproblem) -> FloatArray:
    """Solve a subproblem.

    A prox-linear SOCP with limit rows can stall with Clarabel's equilibration
    (``InsufficientProgress`` on rrrtt_constrained's speed limits) and solve without it:
    then it is solved again without.
    """
    sol = clarabel.DefaultSolver(
        sub.P, sub.q, sub.A, sub.b, sub.cones, _settings(sub.equilibrate)
    ).solve()
    status = str(sol.status)
    if status not in ("Solved", "AlmostSolved") and sub.equilibrate:
        sol = clarabel.DefaultSolver(
            sub.P, sub.q, sub.A, sub.b, sub.cones, _settings(False)
        ).solve()
        status = str(sol.status)
    if status not in ("Solved", "AlmostSolved"):
        raise SolverError(f"Clarabel subproblem ended with status {status}", status, sub)
    return np.asarray(sol.x)


def build_subproblem(
    problem: WindowProblem,
    ev: Evaluation,
    z: FloatArray,
    *,
    radius: float | None = None,
    t_prox: float | None = None,
    inequalities: Sequence[StepRows] = (),
    elastic: float | None = None,
    curvature: Curvature | None = None,
) -> ConicSubproblem:
    """Build the conic subproblem of one SQP step at ``z``, for either objective.

    ``squared``: the Gauss-Newton QP inside the infinity-norm trust region ``radius``;
    ``norm``: the prox-linear SOCP with prox parameter ``t_prox``. Both keep ``A z = F``
    exactly and take any inequality rows on the step.

    Args:
        problem: The transcribed window.
        ev: Its evaluation at ``z``, with the Jacobian of the jerk.
        z: The iterate.
        radius: Trust-region radius (``squared``).
        t_prox: Prox parameter (``norm``).
        inequalities: Rows ``G d <= h`` to stack.
        elastic: When given, the rows are elastic (``G d - s <= h``, ``s >= 0``) and each
            unit of slack costs this much in the subproblem's objective units.
        curvature: The secant curvature of ``squared``'s residuals (None: Gauss-Newton).

    Raises:
        SolverError: The evaluation has no Jacobian, or the step's parameter is missing.
    """
    model = _model(problem, ev, radius, t_prox, curvature)
    return _assemble(problem, model, z, inequalities, elastic)


def _model(
    problem: WindowProblem,
    ev: Evaluation,
    radius: float | None,
    t_prox: float | None,
    curvature: Curvature | None = None,
    bend: bool = True,
) -> _Model:
    if ev.G is None:
        raise SolverError("the step needs the Jacobian of the jerk", "no gradient")
    if problem.objective == "squared":
        if radius is None:
            raise SolverError("the squared step needs a trust-region radius", "no radius")
        return _gauss_newton(problem, ev, radius, curvature, bend)
    if t_prox is None:
        raise SolverError("the norm step needs a prox parameter t_prox", "no t_prox")
    return _prox_linear(problem, ev, t_prox)


def _assemble(
    problem: WindowProblem,
    model: _Model,
    z: FloatArray,
    inequalities: Sequence[StepRows],
    elastic: float | None,
    equalities: tuple[FloatArray, FloatArray] | None = None,
) -> ConicSubproblem:
    """Stack a model, the equalities and the inequality rows into one subproblem.

    ``equalities``: :func:`_equalities` of this step, when the caller has them.

    The subproblems are small but their rows are not dense (the trust box and the slacks
    are identities): the dense blocks and the identities are written as coordinates and
    converted to CSC in one call, not stacked block by block.
    """
    nz = problem.nz
    squared = problem.objective == "squared"
    scale = model.step_scale
    model_width = model.P.shape[0]
    G = np.vstack(
        [np.zeros((0, nz))] + [np.asarray(r.G, dtype=float) * scale[None, :] for r in inequalities]
    )
    h = np.concatenate([np.zeros(0)] + [np.asarray(r.h, dtype=float) for r in inequalities])
    if model.box is not None and G.shape[0]:
        # a row the trust region cannot reach (the largest G x over the box is below h)
        # never binds and its slack stays 0: left out, the subproblem's optimum is the same
        keep = np.abs(G) @ model.box > h
        G, h = G[keep], h[keep]
    n_ineq = G.shape[0]
    n_slack = n_ineq if elastic is not None else 0
    n_lift = model.lift.shape[1] if model.lift is not None else 0
    lift0 = model_width + n_slack  # the curvature's variables u = W^T x come last
    width = lift0 + n_lift
    rows: list[NDArray[np.intp]] = []
    cols: list[NDArray[np.intp]] = []
    vals: list[FloatArray] = []

    def dense(block: FloatArray, row0: int, col0: int = 0) -> None:
        r, c = np.nonzero(block)
        rows.append(r + row0)
        cols.append(c + col0)
        vals.append(block[r, c])

    def diagonal(n: int, row0: int, col0: int, value: float) -> None:
        i = np.arange(n)
        rows.append(i + row0)
        cols.append(i + col0)
        vals.append(np.full(n, value))

    n_eq = problem.A.shape[0]
    Aeq, beq = _equalities(problem, model, z) if equalities is None else equalities
    dense(Aeq, 0)
    b = [beq]
    row = n_eq
    if model.lift is not None:  # u - W^T x = 0, with the equalities
        dense(-model.lift.T, row)
        diagonal(n_lift, row, lift0, 1.0)
        b.append(np.zeros(n_lift))
        row += n_lift
    n_zero = row
    if model.box is not None:  # the trust region |x| <= box
        diagonal(nz, row, 0, 1.0)
        diagonal(nz, row + nz, 0, -1.0)
        b.append(np.tile(model.box, 2))
        row += 2 * nz
    if n_ineq:
        if elastic is None:
            _unit_rows(G, h)
        dense(G, row)
        b.append(h)
        if elastic is not None:
            # elastic rows G d - s <= h with s >= 0, each unit of s priced ``elastic``:
            # always feasible, so a start outside a limit is brought inside by the steps
            diagonal(n_slack, row, model_width, -1.0)
            diagonal(n_slack, row + n_ineq, model_width, -1.0)
            b.append(np.zeros(n_slack))
        row += n_ineq + n_slack
    n_nonneg = row - n_zero
    if model.cone_rows is not None:
        dense(model.cone_rows, row)
        b.append(model.cone_rhs)
        row += model.cone_rows.shape[0]
    # every block has rows of its own, so no (row, col) repeats
    A = coo_to_csc(np.concatenate(vals), np.concatenate(rows), np.concatenate(cols), (row, width))
    Pr, Pc = np.nonzero(np.triu(model.P))
    Pv = model.P[Pr, Pc]
    if n_lift:  # |u|^2 is the curvature's term
        Pr = np.concatenate([Pr, lift0 + np.arange(n_lift)])
        Pc = np.concatenate([Pc, lift0 + np.arange(n_lift)])
        Pv = np.concatenate([Pv, np.full(n_lift, 2.0)])
    P = coo_to_csc(Pv, Pr, Pc, (width, width))
    qv = np.concatenate(
        [model.q, np.full(n_slack, elastic if elastic is not None else 0.0), np.zeros(n_lift)]
    )
    cones: list[object] = [clarabel.ZeroConeT(n_zero)]
    if n_nonneg:
        cones.append(clarabel.NonnegativeConeT(n_nonneg))
    return ConicSubproblem(
        P,
        qv,
        A,
        np.concatenate(b),
        cones + model.cones,
        nz,
        scale,
        not squared,
        slack=(model_width, n_slack),
    )


def _equalities(
    problem: WindowProblem, model: _Model, z: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """The equalities of a step, ``A d = F - A z``, in the model's step units.

    For ``squared`` each row has unit norm: in the Jacobi-scaled units an equality row can
    be 1e-10 small.
    """
    Aeq = problem.A_dense * model.step_scale[None, :]
    beq = problem.F - problem.A @ z
    if problem.objective == "squared":
        _unit_rows(Aeq, beq)
    return Aeq, beq


def _unit_rows(M: FloatArray, rhs: FloatArray) -> None:
    """Scale the rows of ``M x (=, <=) rhs`` to unit norm in place (the same constraints)."""
    norms = np.sqrt(np.einsum("ij,ij->i", M, M))
    inv = 1.0 / np.where(norms > 0, norms, 1.0)
    M *= inv[:, None]
    rhs *= inv


def _residuals(problem: WindowProblem, ev: Evaluation) -> tuple[FloatArray, FloatArray]:
    """The residuals of ``squared`` and their Jacobian in z.

    sqrt(c_b) Q^(1/2) q'''_b at every Gauss node, stacked, then the snap penalty's rows
    (:meth:`WindowProblem._snap_rows`, linear in z).
    """
    if ev.G is None:  # pragma: no cover - the callers check
        raise SolverError("the step needs the Jacobian of the jerk", "no gradient")
    sq = np.sqrt(problem.quad_weights)[:, None] * np.sqrt(problem.Q)[None, :]
    res = np.concatenate([(sq * ev.qddd).reshape(-1), ev.penalty])
    J = (sq[:, :, None] * ev.G).reshape(-1, problem.nz)
    return res, np.vstack([J, problem.penalty_dense])


def _gauss_newton(
    problem: WindowProblem,
    ev: Evaluation,
    radius: float,
    curvature: Curvature | None = None,
    bend: bool = True,
) -> _Model:
    """The Gauss-Newton model of ``squared``, in its trust region ``|d| <= radius``.

    With ``curvature`` (and ``bend``), its positive part is added: ``|res + Jr d|^2 +
    |W^T d|^2``; without ``bend`` it only supplies the residuals it holds.

    Each step variable is in units of its column of the residual Jacobian, times the
    residual's norm (Jacobi scaling): a node of a short element moves the jerk by ~ 1/h^3,
    so the columns of a 50 ms element and of a 0.5 s one differ a thousandfold, and
    unscaled, Clarabel resolves the weak directions so poorly that the steps crawl. In
    these units the model's Hessian has a unit diagonal and the step is of order one.
    """
    res, Jr = curvature.residuals(problem, ev) if curvature is not None else _residuals(problem, ev)
    nz = problem.nz
    norms = np.linalg.norm(Jr, axis=0)
    norms = np.maximum(norms, 1e-12 * max(float(norms.max()), 1.0))
    size = max(float(np.linalg.norm(res)), 1e-12)
    unit = size / norms
    Js = Jr / norms[None, :]
    # the model ||res + Jr d||^2 divided by ||res||^2: the minimizer is unchanged
    P = 2.0 * (Js.T @ Js)
    P[np.diag_indices(nz)] += _RIDGE
    qv = 2.0 * (Js.T @ res) / size
    now = float(res @ res)
    W = curvature.factor() if curvature is not None and bend else None
    if W is not None and not W.shape[1]:
        W = None  # no positive curvature yet: Gauss-Newton's model, no lifted variables

    def predicted(d: FloatArray) -> float:
        curve = float(np.sum((W.T @ d) ** 2)) if W is not None else 0.0
        return now - float(np.sum((res + Jr @ d) ** 2)) - curve

    # in the step's units x = d / unit, scaled like the rest by 1 / size^2
    lift = W * (unit / size)[:, None] if W is not None else None
    return _Model(
        P, qv, unit, radius / unit, None, np.zeros(0), [], predicted, max(now, 1e-300), lift
    )


def _prox_linear(problem: WindowProblem, ev: Evaluation, t_prox: float) -> _Model:
    """The prox-linear model of ``norm``: variables [d / sd (nz), epigraph s (B)]."""
    if ev.G is None:  # pragma: no cover - the callers check
        raise SolverError("the step needs the Jacobian of the jerk", "no gradient")
    B, n = ev.qddd.shape
    nz = problem.nz
    sQ = np.sqrt(problem.Q)
    a = sQ[None, :] * ev.qddd  # (B, n)
    M = sQ[None, :, None] * ev.G  # (B, n, nz)
    c = problem.quad_weights
    p = ev.penalty
    current = float(c @ np.linalg.norm(a, axis=1) + p @ p)
    # Clarabel sees O(1) data: jerk in units of its largest value, cost in units of the
    # current cost, step in units of its natural size |a| / |M|; the minimizer is unchanged
    sa = max(float(np.max(np.abs(a))), 1e-12)
    sd = sa / max(float(np.max(np.abs(M))), 1e-12)
    scale = max(current, 1e-300)
    cs = c * sa / scale
    a_s, M_s = a / sa, M * (sd / sa)
    prox = sd**2 / (t_prox * scale)
    R = problem.penalty_dense
    # the snap penalty ||p + R d||^2 is quadratic in the step
    P = np.zeros((nz + B, nz + B))
    P[:nz, :nz] = (2.0 * sd**2 / scale) * (R.T @ R)
    P[np.arange(nz), np.arange(nz)] += prox
    qv = np.concatenate([(2.0 * sd / scale) * (R.T @ p), cs])
    # each cone: slack (s_b, a_b + M_b d) = b - A x, so its rows are (-e_b, 0) and (0, -M_b)
    rows = np.zeros((B, n + 1, nz + B))
    rows[np.arange(B), 0, nz + np.arange(B)] = -1.0
    rows[:, 1:, :nz] = -M_s
    rhs = np.concatenate([np.zeros((B, 1)), a_s], axis=1).reshape(-1)
    cones: list[object] = [clarabel.SecondOrderConeT(n + 1)] * B

    def predicted(d: FloatArray) -> float:
        p_new = p + problem.penalty_rows @ d
        return current - float(c @ np.linalg.norm(a + M @ d, axis=1) + p_new @ p_new)

    return _Model(
        P,
        qv,
        np.full(nz, sd),
        None,
        rows.reshape(B * (n + 1), nz + B),
        rhs,
        cones,
        predicted,
        scale,
    )


class Curvature:
    r"""A secant estimate of the residuals' curvature, what Gauss-Newton leaves out.

    That is :math:`S \approx \sum_i \rho_i \nabla^2 \rho_i`: the cost's Hessian is
    :math:`2 (J^T J + S)`. Where the residuals stay large (the jerk on the manifold cannot
    vanish) S is not small, the Gauss-Newton model mispredicts the decrease, and the trust
    region closes in on steps that gain less and less: the tail of a solve, most of its
    steps (each a Clarabel QP) on rrrrr's windows. After each accepted step s the estimate
    takes the update of Dennis, Gay and Welsch (NL2SOL, ACM TOMS 7(3), 1981): sized down
    first by :math:`\min(1, |s^T y^\#| / |s^T S s|)`, then the least change (in the
    metric of :math:`y = J_+^T \rho_+ - J^T \rho`, half the gradient's change) that makes
    :math:`S s = y^\# = (J_+ - J)^T \rho_+`. It is kept in its eigenbasis, of rank two per
    step taken up to :attr:`RANK`, so the subproblem takes its positive part
    as a few lifted variables (:class:`_Model`'s ``lift``), not a dense Hessian. Its
    negative part is left out: the model stays convex, and in those directions it is
    Gauss-Newton's. Where S is mostly negative that makes the model too curved, so
    :func:`solve` takes NL2SOL's choice: each step's model is the one that predicted the
    last step's actual decrease better.

    Attributes:
        U: Orthonormal eigenvectors, shape (nz, k). lam: Their eigenvalues, shape (k,).
    """

    #: The most eigenpairs kept (the largest in magnitude).
    RANK = 40

    def __init__(self, nz: int) -> None:
        self.U = np.zeros((nz, 0))
        self.lam = np.zeros(0)
        # the residuals of the latest evaluations: the model and the update both need them
        self._residuals: list[tuple[Evaluation, FloatArray, FloatArray]] = []

    def residuals(self, problem: WindowProblem, ev: Evaluation) -> tuple[FloatArray, FloatArray]:
        """Return :func:`_residuals` of ``ev``, computed once per evaluation."""
        for old, res, J in self._residuals:
            if old is ev:
                return res, J
        res, J = _residuals(problem, ev)
        self._residuals = [*self._residuals[-1:], (ev, res, J)]
        return res, J

    def times(self, s: FloatArray) -> FloatArray:
        """Return S s."""
        return self.U @ (self.lam * (self.U.T @ s))

    def bend(self, s: FloatArray) -> float:
        """Return the curvature term's part of the model's change on s, |W^T s|^2."""
        return float(np.sum((self.factor().T @ s) ** 2))

    def factor(self) -> FloatArray:
        """Return W with W W^T the positive part of S, shape (nz, k+)."""
        keep = self.lam > 0.0
        return self.U[:, keep] * np.sqrt(self.lam[keep])[None, :]

    def update(
        self, problem: WindowProblem, before: Evaluation, after: Evaluation, s: FloatArray
    ) -> None:
        """Take the accepted step ``s`` from ``before`` to ``after`` (both with gradients)."""
        r0, J0 = self.residuals(problem, before)
        r1, J1 = self.residuals(problem, after)
        sharp = (J1 - J0).T @ r1
        y = J1.T @ r1 - J0.T @ r0
        ys = float(y @ s)
        if not ys > 1e-12 * float(np.linalg.norm(y) * np.linalg.norm(s)):
            return  # no curvature along s to learn from
        Ss = self.times(s)
        sSs = float(s @ Ss)
        if sSs > 0.0:
            tau = min(1.0, abs(float(s @ sharp)) / sSs)
            self.lam = tau * self.lam
            Ss = tau * Ss
        w = sharp - Ss
        # S + (w y' + y w')/ys - (w's) y y'/ys^2, written in the basis [U, y, w]
        B = np.column_stack([self.U, y, w])
        k = self.lam.size
        M = np.zeros((k + 2, k + 2))
        M[np.arange(k), np.arange(k)] = self.lam
        M[k, k] = -float(w @ s) / ys**2
        M[k, k + 1] = M[k + 1, k] = 1.0 / ys
        Qb, R = np.linalg.qr(B)
        lam, V = np.linalg.eigh(R @ M @ R.T)
        big = np.abs(lam)
        order = np.argsort(-big)[: self.RANK]
        order = order[big[order] > 1e-12 * max(float(big.max()), 1e-300)]
        self.U = Qb @ V[:, order]
        self.lam = lam[order]


class _StepOutcome(NamedTuple):
    """What :func:`_step` returns.

    Attributes:
        d: The step, or None when the SQP has converged (the bound was enough).
        predicted: The model's (or the merit's) predicted decrease [cost units].
        solved: Whether Clarabel solved a subproblem for it.
        exact: Whether d is the subproblem's solution (False for a ball step, which is
            only inside its trust box: its decrease proves nothing about convergence).
    """

    d: FloatArray | None
    predicted: float
    solved: bool
    exact: bool = True


@dataclass(frozen=True)
class _Relaxation:
    """The Gauss-Newton model minimized under its equalities alone (:func:`_relax`).

    Attributes:
        bound: The most the subproblem's step can promise, in cost units (inf when the
            KKT solve is not accurate enough to bound anything).
        x: The relaxation's minimizer in the model's step units, or None with an inf bound.
    """

    bound: float
    x: FloatArray | None


def _relax(model: _Model, equalities: tuple[FloatArray, FloatArray]) -> _Relaxation:
    """The Gauss-Newton subproblem without its trust region and limit rows: bound and step.

    The model minimized under its equalities alone, without the trust region and the limit
    rows, is a relaxation: one dense KKT solve, against an interior-point solve. Its
    decrease bounds the subproblem's up to the ridge (the ``_RIDGE`` the QP's Hessian
    carries and the predicted decrease does not); the ridge makes the model ridge-strongly
    convex, and the zero step is feasible, so the subproblem's solution lies within
    ``sqrt(2 decrease / ridge)`` of the relaxation's and the ridge's share is bounded
    from there. Call it only where the zero step is feasible (no limit violated, no other
    rows). ``equalities``: the step's (:func:`_equalities`). Returns inf when the KKT solve
    is not accurate enough to bound anything.
    """
    H = model.hessian()
    n = H.shape[0]
    Aeq, beq = equalities
    m = Aeq.shape[0]
    K = np.zeros((n + m, n + m))
    K[:n, :n] = H
    K[:n, n:] = Aeq.T
    K[n:, :n] = Aeq
    try:
        sol = np.linalg.solve(K, np.concatenate([-model.q, beq]))
    except np.linalg.LinAlgError:  # redundant equalities: Clarabel decides
        return _Relaxation(np.inf, None)
    x, lam = sol[:n], sol[n:]
    stationarity = float(np.linalg.norm(H @ x + model.q + Aeq.T @ lam))
    primal = float(np.linalg.norm(Aeq @ x - beq))
    if not (stationarity <= 1e-9 and primal <= 1e-9):
        return _Relaxation(np.inf, None)
    # in units of the model's value, 1 + q'x + x'Px/2 (see _gauss_newton); what the solve
    # leaves open: |s|^2 / (2 ridge) for the stationarity residual s, |lambda| |Aeq x - beq|
    # to first order for the primal one
    decrease = -(float(model.q @ x) + 0.5 * float(x @ H @ x))
    decrease += 0.5 * stationarity**2 / _RIDGE + float(np.linalg.norm(lam)) * primal
    decrease = max(decrease, 0.0)
    size = float(np.linalg.norm(x))
    ridge = 0.5 * _RIDGE * size**2 + size * np.sqrt(2.0 * _RIDGE * decrease)
    return _Relaxation((decrease + ridge) * model.unit, x)


def _relaxed_step(
    model: _Model, relaxation: _Relaxation, rows: tuple[FloatArray, FloatArray] | None
) -> FloatArray | None:
    """The relaxation's step d when it is the subproblem's own solution, else None.

    Inside the trust region and the limit rows, the relaxation's minimizer is feasible for
    the subproblem (with zero slacks), whose objective is at least the relaxation's on
    every feasible point: it is the subproblem's minimizer, exactly (Clarabel's
    interior-point step only approaches it). Every step the trust region does not bind
    and no limit row stops is such a step.
    """
    x = relaxation.x
    if x is None or (model.box is not None and bool(np.any(np.abs(x) > model.box))):
        return None
    d = x * model.step_scale
    return d if rows is None or _keeps(rows, d) else None


def _inside_rows(
    relaxation: _Relaxation, model: _Model, rows: tuple[FloatArray, FloatArray] | None
) -> bool:
    """Whether the relaxation has a step and it keeps every limit row."""
    if relaxation.x is None:
        return False
    return rows is None or _keeps(rows, relaxation.x * model.step_scale)


def _keeps(rows: tuple[FloatArray, FloatArray], d: FloatArray) -> bool:
    """Whether the step d keeps every row ``G d <= h``."""
    return not bool(np.any(rows[0] @ d > rows[1]))


@dataclass(frozen=True)
class _Ball:
    """The Gauss-Newton model on its equalities' solutions, diagonalized once per iterate.

    The steps with ``Aeq x = beq`` are ``x = x0 + N y`` (``N`` an orthonormal basis of
    the null space, k wide); in ``w = M^(1/2) y``, with ``M = N^T D^2 N`` for the step
    units D, the model is ``w^T diag(eig) w / 2 + g^T w`` and ``|w| = |D (x - x0)|``, the
    step's length in joint units. A ball of any radius then costs one scalar equation.

    Attributes:
        dim: k, the number of free directions. offset: ``x0``, the least-norm solution
            of the equalities (their round-off, ~1e-12). offset_size: ``|D x0|``.
        back: The map from w to ``x - x0``, shape (nz, k). eig: The eigenvalues, (k,).
        g: The linear term in the eigenbasis, (k,).
    """

    dim: int
    offset: FloatArray
    offset_size: float
    back: FloatArray
    eig: FloatArray
    g: FloatArray


def _ball(model: _Model, equalities: tuple[FloatArray, FloatArray]) -> _Ball | None:
    """Diagonalize the model on the null space of its equalities (:class:`_Ball`).

    None when the equalities are rank-deficient: Clarabel decides.
    """
    H = model.hessian()
    Aeq, beq = equalities
    nz, m = H.shape[0], Aeq.shape[0]
    if m >= nz:
        return None
    Qf, R = np.linalg.qr(Aeq.T, mode="complete")
    diag = np.abs(np.diag(R[:m]))
    if m and not diag.min() > 1e-10 * max(float(diag.max()), 1.0):
        return None
    N = Qf[:, m:]
    x0 = Qf[:, :m] @ np.linalg.solve(R[:m].T, beq) if m else np.zeros(nz)
    D = model.step_scale
    # M^(-1/2) for M = N^T D^2 N (positive definite: D > 0, N orthonormal)
    s2, U = np.linalg.eigh(N.T @ ((D * D)[:, None] * N))
    if not s2[0] > 0.0:  # pragma: no cover - D > 0 and N orthonormal
        return None
    root = (U / np.sqrt(s2)[None, :]) @ U.T
    Hn = root @ (N.T @ H @ N) @ root
    eig, V = np.linalg.eigh(0.5 * (Hn + Hn.T))  # symmetrized against round-off
    back = N @ root @ V
    g = back.T @ (model.q + H @ x0)
    return _Ball(nz - m, x0, float(np.linalg.norm(D * x0)), back, eig, g)


def _ball_step(model: _Model, ball: _Ball, radius: float) -> FloatArray | None:
    """The model's minimizer in the ball ``|d| <= sqrt(k) radius``, exactly.

    None when the equalities' round-off leaves no room, or round-off took the convexity.
    The ball's radius is the half-diagonal of a k-dimensional box of half-width
    ``radius``: a step of the box's reach, found by More and Sorensen's scalar equation on
    the diagonalized model instead of an interior-point solve (no hard case: the model is
    convex). ``w`` at the root is scaled onto the ball against the last step's round-off.
    """
    rho = np.sqrt(ball.dim) * radius - ball.offset_size
    eig, g = ball.eig, ball.g
    if not (rho > 0.0 and eig[0] > 0.0):  # no room, or round-off took the convexity
        return None
    w = -g / eig
    if float(np.linalg.norm(w)) > rho:
        # Newton on 1/|w(lam)| - 1/rho, increasing and concave in lam > 0: from the left
        # (lam = 0, where |w| > rho) its steps rise to the root monotonically
        lam = 0.0
        for _ in range(100):
            w = -g / (eig + lam)
            size = float(np.linalg.norm(w))
            if size <= rho * (1.0 + 1e-10):
                break
            slope = float(np.sum(g * g / (eig + lam) ** 3)) / size**3
            lam += (1.0 / rho - 1.0 / size) / slope
        w = w * min(1.0, rho / max(size, 1e-300))
    return (ball.offset + ball.back @ w) * model.step_scale


def _ball_in_box(
    model: _Model,
    equalities: tuple[FloatArray, FloatArray],
    balls: list[_Ball | None],
    radius: float,
) -> FloatArray | None:
    """The ball step of the largest ball whose step keeps ``|d_i| <= radius``.

    The ball of radius ``radius`` lies inside the box, and one of the box's half-diagonal
    ``sqrt(k) radius`` holds it; between the two, bisection on the ball's radius (its
    step costs a scalar equation) finds the largest step inside the box to 1/64 of the
    interval. Not the box QP's solution, but a step of the box's reach along the model's
    own path of minimizers, at a small fraction of an interior-point solve. ``balls``
    holds the iterate's :func:`_ball`, made here at its first use.
    """
    if not balls:
        balls.append(_ball(model, equalities))
    ball = balls[0]
    if ball is None:
        return None

    def inside(d: FloatArray | None) -> bool:
        return d is not None and float(np.max(np.abs(d))) <= radius

    lo, hi = 1.0 / np.sqrt(ball.dim), 1.0
    d = _ball_step(model, ball, radius)
    if inside(d):
        return d
    best = _ball_step(model, ball, radius * lo)
    if not inside(best):  # pragma: no cover - |d_i| <= |d| <= radius there
        return None
    for _ in range(6):
        mid = 0.5 * (lo + hi)
        d = _ball_step(model, ball, radius * mid)
        if inside(d):
            lo, best = mid, d
        else:
            hi = mid
    return best


@dataclass(frozen=True)
class _StepParts:
    """What a ``squared`` step takes from its iterate whatever the trust region's radius.

    After a rejected step the SQP tries again from the same iterate with a smaller radius:
    the model's Hessian and linear term, the equalities, the relaxation and the limit
    rows are the same, so :func:`_step` keeps them here and only the trust box changes
    (3 of 12 steps on rrrrr's QP-heavy windows).

    Attributes:
        ev: The iterate's evaluation. bend: Whether the model has the curvature term.
        model: The model, with the box of the radius it was made for.
        equalities: :func:`_equalities`. relaxation: :func:`_relax`, or None when the step
            had none to make. rows: The limit rows, or None. ball: :func:`_ball`, made
            at the first ball step (a one-element list), empty before.
    """

    ev: Evaluation
    bend: bool
    model: _Model
    equalities: tuple[FloatArray, FloatArray]
    relaxation: _Relaxation | None
    rows: tuple[FloatArray, FloatArray] | None
    ball: list[_Ball | None] = field(default_factory=list)


def _step(
    problem: WindowProblem,
    ev: Evaluation,
    z: FloatArray,
    radius: float,
    t_prox: float,
    inequalities: Sequence[StepRows] = (),
    weight: float | None = None,
    enough: float | None = None,
    curvature: Curvature | None = None,
    bend: bool = True,
    reuse: list[_StepParts] | None = None,
) -> _StepOutcome:
    """Solve one step's subproblem: the step d, the model's predicted decrease, and how.

    With ``weight`` (the price of a unit of limit violation in the merit, see
    :func:`solve`), the joint limits at the nodes enter as elastic rows and the predicted
    decrease is the merit's: the cost's model and the violation the rows say is removed.

    With ``enough`` (``squared``, at an iterate inside the limits): when no step can
    promise more than ``enough`` (:func:`_relax`), the SQP has converged whatever
    the subproblem's solution, and no step (d None, the bound as the prediction) is
    returned without solving it. Most meshes end on such a step, whose d would be thrown
    away. Otherwise, when the bound's step lies inside the trust region and the limit rows,
    it is the subproblem's solution (:func:`_relaxed_step`), and Clarabel is not called
    either.

    ``reuse``: a one-element list the caller keeps between steps (:class:`_StepParts`): a
    ``squared`` step from the iterate of the step before it (``enough`` and ``weight`` the
    same) takes its parts from there.
    """
    squared = problem.objective == "squared"
    kept = reuse[0] if reuse else None
    if squared and not inequalities and kept is not None and kept.ev is ev and kept.bend == bend:
        # the same model in a smaller trust box: _gauss_newton's box, radius / unit (its
        # relaxation's bound was above ``enough`` there, or the step had returned, not kept)
        model = replace(kept.model, box=radius / kept.model.step_scale)
        equalities, relaxation, rows = kept.equalities, kept.relaxation, kept.rows
        balls = kept.ball
    else:
        balls = []
        model = _model(problem, ev, radius, t_prox, curvature, bend)
        equalities = _equalities(problem, model, z)
        zero_feasible = not inequalities and (weight is None or problem.violation(ev) == 0.0)
        relaxation = None
        if enough is not None and squared and zero_feasible:
            relaxation = _relax(model, equalities)
            if relaxation.bound <= enough:
                return _StepOutcome(None, relaxation.bound, False)
        rows = problem.limit_rows(ev) if weight is not None else None
        if reuse is not None and squared and not inequalities:
            reuse[:] = [_StepParts(ev, bend, model, equalities, relaxation, rows, balls)]
    if relaxation is not None:
        d = _relaxed_step(model, relaxation, rows)
        if d is not None:  # inside the limits at the iterate, so nothing is violated
            return _StepOutcome(d, model.predicted(d), False)
        if BALL_STEPS and _inside_rows(relaxation, model, rows):
            # only the trust box stops the relaxation's step: the ball's step inside it,
            # unless a limit row stops that (a row the relaxation's step crosses, the
            # ball's mostly does too: Clarabel then, without the ball's eigensolves) or it
            # promises too little to go on with (Clarabel's step then decides)
            d = _ball_in_box(model, equalities, balls, radius)
            if (
                d is not None
                and (enough is None or model.predicted(d) > enough)
                and (rows is None or _keeps(rows, d))
            ):
                return _StepOutcome(d, model.predicted(d), False, exact=False)
    extra = list(inequalities)
    if rows is not None:
        extra.append(StepRows(rows[0], rows[1]))
    elastic = weight / model.unit if weight is not None and rows is not None else None
    sub = _assemble(problem, model, z, extra, elastic, equalities)
    x = _solve_conic(sub)
    d = sub.step(x)
    violated = 0.0
    if elastic is not None and rows is not None and weight is not None:
        violated = weight * (float(np.sum(np.maximum(-rows[1], 0.0))) - float(sub.slacks(x).sum()))
    return _StepOutcome(d, model.predicted(d) + violated, True)


def solve(
    problem: WindowProblem,
    z0: FloatArray,
    *,
    tol: float = 1e-5,
    max_iter: int = 60,
    deadline: float | None = None,
    secant: bool = True,
    initial_radius: float = 0.1,
) -> SolveResult:
    """Minimize the window's transcribed cost from ``z0`` (feasible for A z = F).

    Args:
        problem: The transcribed window.
        z0: Starting point.
        tol: Stop when the model's predicted relative decrease, or an accepted step's
            actual relative decrease, falls below this, or when an accepted step that was
            its model's own minimizer (no QP) missed its prediction by less than this.
        max_iter: Cap on steps (accepted or rejected).
        deadline: Wall time (:func:`time.time`) to end by: no step is started that would
            end after it (by the last step's duration), with time left to evaluate the
            result a few times; the current iterate is returned with status ``time_budget``.
        secant: For ``squared``, add the secant estimate of the residuals' curvature to
            the Gauss-Newton model (:class:`Curvature`); False: Gauss-Newton alone.
        initial_radius: The first step's trust region (``squared``), as a fraction of
            ``1 + max |z0|`` [rad or m]. Larger first steps reach other basins, more
            often higher ones: of 209 windows (the shipped configs and bench_random's
            paths), 0.3 ends 1 more than 1 % lower (rrrrr_unconstrained's 6.18 s) and 2
            higher, an unbounded first step 2 lower and 15 higher
            (``bench/bench_basins.py --radius``).
    """
    start = time.perf_counter()
    z = z0.copy()
    ev = problem.evaluate(z)
    eval_s = time.perf_counter() - start  # what measuring the result will cost, roughly
    step_s = 0.0
    # joint limits: an exact penalty, the merit = cost + weight * violation (in units of
    # each limit), with the steps' rows elastic, so a start outside a limit is brought in
    weight = (
        LIMIT_PRICE * problem.price_scale * max(ev.cost, 1e-12)
        if problem.limits is not None
        else None
    )

    def merit(e: Evaluation) -> float:
        return e.cost + (weight * problem.violation(e) if weight is not None else 0.0)

    current = merit(ev)
    result = SolveResult(z=z, cost=ev.cost, status="max_iter", history=[ev.cost])
    squared = problem.objective == "squared"
    curvature = Curvature(problem.nz) if squared and secant else None
    # NL2SOL's choice of model: the next step's model is the one (with the curvature or
    # Gauss-Newton's) whose prediction of the last step's actual decrease was nearer
    bend_in = False
    radius = max(1e-3, initial_radius * float(np.max(np.abs(z)) + 1.0))
    t_prox = 1.0  # prox weight: 1/(2t) ||d||^2 relative to the cost; adapted by the ratio
    failures = 0
    t_step: float | None = None
    reuse: list[_StepParts] = []  # the parts of the latest step, for a retry from its iterate
    for _ in range(max_iter):
        if t_step is not None:  # the previous step's duration
            step_s = time.perf_counter() - t_step
        if deadline is not None and time.time() + step_s + 5.0 * eval_s >= deadline:
            result.status = "time_budget"
            break
        t_step = time.perf_counter()
        result.iterations += 1
        enough = tol * max(current, 1e-12)
        try:
            d, predicted, solved, exact = _step(
                problem,
                ev,
                z,
                radius,
                t_prox,
                weight=weight,
                enough=enough,
                curvature=curvature,
                bend=bend_in,
                reuse=reuse,
            )
        except SolverError as e:
            # a subproblem Clarabel cannot finish: retry with a smaller step, then give up
            result.qp_solves += 1
            radius, t_prox = 0.25 * radius, 0.25 * t_prox
            failures += 1
            if failures > 5:
                result.status = f"stopped: {e}"
                break
            continue
        if solved:  # Clarabel solved a QP (the step was not only bounded or relaxed)
            result.qp_solves += 1
        if d is not None:
            result.relaxed_steps += exact and not solved
            result.ball_steps += not exact
        if d is None or predicted <= enough:
            result.status = "converged"
            break
        try:
            # without its gradient: a step rejected, or the last one, would throw it away
            trial = problem.evaluate(z + d, gradient=False)
            trial_merit = merit(trial)
            actual = current - trial_merit
        except ClosureError:
            actual, trial, trial_merit = -np.inf, ev, current
        ratio = actual / predicted
        if curvature is not None and np.isfinite(actual):
            bend = curvature.bend(d)  # what the curvature's term predicts on d
            with_bend = predicted - (0.0 if bend_in else bend)
            bend_in = abs(actual - with_bend) <= abs(actual - (with_bend + bend))
        if ratio > 0.1:
            before = ev
            z, ev, current = z + d, trial, trial_merit
            result.history.append(ev.cost)
            if actual <= tol * max(current, 1e-12):  # the step no longer pays
                result.status = "converged"
                break
            # a step that was its model's own minimizer (inside the trust region and the
            # limit rows: no QP) and did what the model said, to within the tolerance of
            # the merit it reached: the next model could promise only what this one
            # missed, to second order, and its gradient (the closure's sensitivity) would
            # only confirm that
            if exact and not solved and abs(actual - predicted) <= tol * max(current, 1e-12):
                result.status = "converged"
                break
            ev = problem.evaluate(z)  # the next step's model: the trial's closure differentiated
            if curvature is not None:
                curvature.update(problem, before, ev, d)
            step = float(np.max(np.abs(d)))
            if squared:
                radius = max(radius, 2.0 * step) if ratio > 0.75 else radius
            else:
                t_prox = t_prox * 2.0 if ratio > 0.75 else t_prox
        else:
            if squared:
                radius = 0.25 * float(np.max(np.abs(d)))
            else:
                t_prox *= 0.25
            if (squared and radius < 1e-12) or (not squared and t_prox < 1e-16):
                result.status = "converged"
                break
    result.z, result.cost = z, ev.cost
    result.time_s = time.perf_counter() - start
    return result
