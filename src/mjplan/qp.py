r"""Small dense quadratic programs on Clarabel: equality rows and box bounds.

.. math:: \min_x \tfrac12 x^T P x + c^T x \quad \text{s.t.} \quad A x = b,\ l \le x \le u

Clarabel takes the constraints as :math:`A x + s = b,\ s \in K` with CSC matrices and only
the upper triangle of P (a CSR matrix or a full P gives wrong answers without a clear
message), so this module is the one place that builds them for the small problems of the
start-pose search and the nominal planner.
"""

from __future__ import annotations

import clarabel
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import sparse

from mjplan.exceptions import MjplanError

FloatArray = NDArray[np.float64]


class QpError(MjplanError):
    """Clarabel could not solve a quadratic program (other than by proving it infeasible).

    Attributes:
        status: Clarabel's status string.
    """

    def __init__(self, message: str, status: str) -> None:
        super().__init__(message)
        self.status = status


def coo_to_csc(
    data: FloatArray, rows: NDArray[np.intp], cols: NDArray[np.intp], shape: tuple[int, int]
) -> sparse.csc_matrix:
    """The CSC matrix of distinct (row, col) entries, sorted as scipy sorts them itself.

    Column by column, rows ascending in each: what ``csc_matrix((data, (rows, cols)))``
    makes, without its COO conversion (half a window problem's construction time, and a
    fifth of building an SQP subproblem).
    """
    order = np.lexsort((rows, cols))
    indptr = np.concatenate([[0], np.cumsum(np.bincount(cols, minlength=shape[1]))])
    return sparse.csc_matrix((data[order], rows[order], indptr), shape=shape)


def dense_to_csc(M: FloatArray) -> sparse.csc_matrix:
    """The nonzeros of a dense matrix as a CSC matrix, written directly.

    The nonzeros of the transpose come in CSC order (column by column, rows ascending):
    for the few-variable QPs of the start-pose search, scipy's conversions (dense to
    COO to CSC, and ``sparse.triu`` through COO) cost ten times Clarabel's solve.
    """
    cols, rows = np.nonzero(M.T)
    indptr = np.zeros(M.shape[1] + 1, dtype=np.int64)
    np.cumsum(np.bincount(cols, minlength=M.shape[1]), out=indptr[1:])
    return sparse.csc_matrix((M.T[cols, rows], rows, indptr), shape=M.shape)


def _settings(tol: float) -> clarabel.DefaultSettings:
    s = clarabel.DefaultSettings()
    s.verbose = False
    s.max_iter = 100
    s.tol_gap_abs = tol
    s.tol_gap_rel = tol
    s.tol_feas = tol
    return s


def solve_qp(
    P: ArrayLike,
    c: ArrayLike,
    *,
    lower: ArrayLike | None = None,
    upper: ArrayLike | None = None,
    A: ArrayLike | None = None,
    b: ArrayLike | None = None,
    tol: float = 1e-10,
) -> FloatArray | None:
    """Solve a convex QP with optional equality rows and box bounds.

    Args:
        P: Symmetric positive semidefinite Hessian, shape (n, n).
        c: Linear term, shape (n,).
        lower: Lower bounds, shape (n,); ``-inf`` entries are unbounded.
        upper: Upper bounds, shape (n,); ``inf`` entries are unbounded.
        A: Equality rows, shape (k, n).
        b: Right-hand side, shape (k,).
        tol: Clarabel's gap and feasibility tolerances.

    Returns:
        The minimizer, or None when Clarabel proves the constraints infeasible.

    Raises:
        QpError: Clarabel stopped for another reason (iteration limit, numerical trouble).
    """
    Pm = np.asarray(P, dtype=float)
    n = Pm.shape[0]
    rows: list[FloatArray] = []
    rhs: list[FloatArray] = []
    cones: list[object] = []
    if A is not None and b is not None:
        Am = np.atleast_2d(np.asarray(A, dtype=float))
        rows.append(Am)
        rhs.append(np.asarray(b, dtype=float).reshape(-1))
        cones.append(clarabel.ZeroConeT(Am.shape[0]))
    eye = np.eye(n)
    box_rows, box_rhs = [], []
    if upper is not None:
        u = np.asarray(upper, dtype=float)
        keep = np.isfinite(u)
        box_rows.append(eye[keep])
        box_rhs.append(u[keep])
    if lower is not None:
        lo = np.asarray(lower, dtype=float)
        keep = np.isfinite(lo)
        box_rows.append(-eye[keep])
        box_rhs.append(-lo[keep])
    if box_rows:
        rows.append(np.vstack(box_rows))
        rhs.append(np.concatenate(box_rhs))
        cones.append(clarabel.NonnegativeConeT(int(rhs[-1].size)))
    Ac = dense_to_csc(np.vstack(rows) if rows else np.zeros((0, n)))
    bc = np.concatenate(rhs) if rhs else np.zeros(0)
    Pu = dense_to_csc(np.triu(Pm))
    cv = np.asarray(c, dtype=float)
    sol = clarabel.DefaultSolver(Pu, cv, Ac, bc, cones, _settings(tol)).solve()
    status = str(sol.status)
    if status in ("Solved", "AlmostSolved"):
        return np.asarray(sol.x, dtype=float)
    if "Infeasible" in status:
        return None
    raise QpError(f"Clarabel ended a {n}-variable QP with status {status}", status)
