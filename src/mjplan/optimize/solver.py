r"""The SQP on Clarabel: each step solves a conic subproblem under :math:`A\,d = F - A z`.

``squared``: a Gauss-Newton model. The cost is :math:`\sum_b c_b \|Q^{1/2} q'''_b\|^2 =
\|\rho(z)\|^2` with residuals :math:`\rho_b = \sqrt{c_b} Q^{1/2} q'''_b`; the step minimizes
:math:`\|\rho + J_\rho d\|^2` (positive semidefinite by construction) inside an infinity-norm
trust region, a quadratic program.

``norm``: a quadratic model breaks down where the jerk vanishes, but the cost is a weighted
sum of Euclidean norms, which second-order cones carry exactly. The prox-linear step
minimizes :math:`\sum_b c_b \|Q^{1/2}(q'''_b + G_b d)\| + \|d\|^2 / (2t)`, a second-order
cone program with the linearized jerk inside the cones.

Both accept a step when the actual decrease is at least a tenth of the model's, and widen
or narrow the trust region (or prox parameter) by the ratio. They stop when the model
promises less than ``tol`` relative decrease, or after ``max_iter`` steps.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import clarabel
import numpy as np
from numpy.typing import NDArray
from scipy import sparse

from mjplan.exceptions import MjplanError
from mjplan.optimize.manifold import ClosureError
from mjplan.optimize.problem import Evaluation, WindowProblem

FloatArray = NDArray[np.float64]


class SolverError(MjplanError):
    """Clarabel failed on a subproblem; carries its status for inspection.

    Attributes:
        status: Clarabel's status string.
    """

    def __init__(self, message: str, status: str) -> None:
        super().__init__(message)
        self.status = status


@dataclass
class SolveResult:
    """Outcome of :func:`solve`.

    Attributes:
        z: The final point. cost: Its cost. status: ``converged`` or ``max_iter``.
        iterations: Accepted and rejected steps. qp_solves: Clarabel solves.
        time_s: Wall time [s].
    """

    z: FloatArray
    cost: float
    status: str
    iterations: int = 0
    qp_solves: int = 0
    time_s: float = 0.0
    history: list[float] = field(default_factory=list)


def _settings() -> clarabel.DefaultSettings:
    s = clarabel.DefaultSettings()
    s.verbose = False
    s.max_iter = 200
    return s


def _solve_conic(
    P: sparse.csc_matrix,
    q: FloatArray,
    A: sparse.csc_matrix,
    b: FloatArray,
    cones: list[object],
) -> FloatArray:
    """Solve min x'Px/2 + q'x s.t. b - A x in cones (Clarabel wants CSC and P's upper part)."""
    Pu = sparse.triu(P, format="csc")
    sol = clarabel.DefaultSolver(Pu, q, sparse.csc_matrix(A), b, cones, _settings()).solve()
    status = str(sol.status)
    if status not in ("Solved", "AlmostSolved"):
        raise SolverError(f"Clarabel subproblem ended with status {status}", status)
    return np.asarray(sol.x)


def _gn_step(
    problem: WindowProblem, ev: Evaluation, z: FloatArray, radius: float
) -> tuple[FloatArray, float]:
    """Gauss-Newton trust-region step; returns (d, predicted decrease)."""
    if ev.G is None:
        raise SolverError("the step needs the Jacobian of the jerk", "no gradient")
    sq = np.sqrt(problem.quad_weights)[:, None] * np.sqrt(problem.Q)[None, :]
    res = (sq * ev.qddd).reshape(-1)
    Jr = (sq[:, :, None] * ev.G).reshape(-1, problem.nz)
    nz = problem.nz
    scale = max(1.0, float(np.max(np.abs(Jr))))
    # scaled so Clarabel sees O(1) data; the minimizer is unchanged
    P = sparse.csc_matrix(2.0 * (Jr.T @ Jr) / scale**2 + 1e-12 * np.eye(nz))
    qv = 2.0 * (Jr.T @ res) / scale**2
    eye = sparse.identity(nz, format="csc")
    Aeq = problem.A
    A = sparse.vstack([Aeq, eye, -eye], format="csc")
    b = np.concatenate([problem.F - Aeq @ z, np.full(nz, radius), np.full(nz, radius)])
    cones = [clarabel.ZeroConeT(Aeq.shape[0]), clarabel.NonnegativeConeT(2 * nz)]
    d = _solve_conic(P, qv, A, b, cones)
    model = float(np.sum((res + Jr @ d) ** 2))
    return d, float(np.sum(res**2)) - model


def _socp_step(
    problem: WindowProblem, ev: Evaluation, z: FloatArray, t_prox: float
) -> tuple[FloatArray, float]:
    """Prox-linear SOCP step for the norm objective; returns (d, predicted decrease)."""
    if ev.G is None:
        raise SolverError("the step needs the Jacobian of the jerk", "no gradient")
    B, n = ev.qddd.shape
    nz = problem.nz
    sQ = np.sqrt(problem.Q)
    a = sQ[None, :] * ev.qddd  # (B, n)
    M = sQ[None, :, None] * ev.G  # (B, n, nz)
    c = problem.quad_weights
    current = float(c @ np.linalg.norm(a, axis=1))
    # Clarabel sees O(1) data: jerk in units of its largest value, cost in units of the
    # current cost, step in units of its natural size |a| / |M|; the minimizer is unchanged
    sa = max(float(np.max(np.abs(a))), 1e-12)
    sd = sa / max(float(np.max(np.abs(M))), 1e-12)
    cs = c * sa / max(current, 1e-300)
    a_s, M_s = a / sa, M * (sd / sa)
    prox = sd**2 / (t_prox * max(current, 1e-300))
    # variables x = [d / sd (nz), s (B)]
    P = sparse.block_diag(
        [prox * sparse.identity(nz, format="csc"), sparse.csc_matrix((B, B))], format="csc"
    )
    qv = np.concatenate([np.zeros(nz), cs])
    Aeq = sparse.hstack([problem.A * sd, sparse.csc_matrix((problem.A.shape[0], B))], format="csc")
    beq = problem.F - problem.A @ z
    # each cone: slack (s_b, a_b + M_b d) = b - A x, so its rows are (-e_b, 0) and (0, -M_b)
    blocks = []
    for k in range(B):
        top = sparse.csc_matrix(([-1.0], ([0], [nz + k])), shape=(1, nz + B))
        body = sparse.hstack([sparse.csc_matrix(-M_s[k]), sparse.csc_matrix((n, B))])
        blocks += [top, body]
    A = sparse.vstack([Aeq, *blocks], format="csc")
    b = np.concatenate([beq, *[np.concatenate([[0.0], a_s[k]]) for k in range(B)]])
    cones = [clarabel.ZeroConeT(problem.A.shape[0])] + [clarabel.SecondOrderConeT(n + 1)] * B
    x = _solve_conic(P, qv, A, b, cones)
    d = x[:nz] * sd
    model = float(c @ np.linalg.norm(a + M @ d, axis=1))
    return d, current - model


def solve(
    problem: WindowProblem,
    z0: FloatArray,
    *,
    tol: float = 1e-5,
    max_iter: int = 60,
) -> SolveResult:
    """Minimize the window's transcribed cost from ``z0`` (feasible for A z = F).

    Args:
        problem: The transcribed window.
        z0: Starting point.
        tol: Stop when the model's predicted relative decrease, or an accepted step's
            actual relative decrease, falls below this.
        max_iter: Cap on steps (accepted or rejected).
    """
    start = time.perf_counter()
    z = z0.copy()
    ev = problem.evaluate(z)
    result = SolveResult(z=z, cost=ev.cost, status="max_iter", history=[ev.cost])
    squared = problem.objective == "squared"
    radius = max(1e-3, 0.1 * float(np.max(np.abs(z)) + 1.0))
    t_prox = 1.0  # prox weight: 1/(2t) ||d||^2 relative to the cost; adapted by the ratio
    failures = 0
    for _ in range(max_iter):
        result.iterations += 1
        try:
            if squared:
                d, predicted = _gn_step(problem, ev, z, radius)
            else:
                d, predicted = _socp_step(problem, ev, z, t_prox)
        except SolverError as e:
            # a subproblem Clarabel cannot finish: retry with a smaller step, then give up
            result.qp_solves += 1
            radius, t_prox = 0.25 * radius, 0.25 * t_prox
            failures += 1
            if failures > 5:
                result.status = f"stopped: {e}"
                break
            continue
        result.qp_solves += 1
        if predicted <= tol * max(ev.cost, 1e-12):
            result.status = "converged"
            break
        try:
            trial = problem.evaluate(z + d)
            actual = ev.cost - trial.cost
        except ClosureError:
            actual, trial = -np.inf, ev
        ratio = actual / predicted
        if ratio > 0.1:
            z, ev = z + d, trial
            result.history.append(ev.cost)
            if actual <= tol * max(ev.cost, 1e-12):  # the step no longer pays
                result.status = "converged"
                break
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
