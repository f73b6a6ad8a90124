r"""Small dense quadratic programs on Clarabel: equality rows and box bounds.

.. math:: \min_x \tfrac12 x^T P x + c^T x \quad \text{s.t.} \quad A x = b,\ l \le x \le u

Clarabel takes the constraints as :math:`A x + s = b,\ s \in K` with CSC matrices and only
the upper triangle of P (a CSR matrix or a full P gives wrong answers without a clear
message), so this module is the one place that builds them: for the small problems of the
start-pose search and the nominal planner here, and (:func:`coo_to_csc`) for the windows'
constraints and SQP steps.

The sparse matrices are mjplan's own (:class:`CscMatrix`, :class:`CsrMatrix`): Clarabel
reads scipy's attribute names from any object, and importing ``scipy.sparse`` costs a fresh
process about 0.2 s (scipy 1.17's array-API layer imports ``numpy.f2py``, ``numpy.testing``
and more), an eighth of a run's wall time, for what mjplan does with them: hold three
arrays, multiply a vector, and densify.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import ClassVar

import clarabel
import numpy as np
from numpy.typing import ArrayLike, NDArray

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


@dataclass(frozen=True)
class _Compressed:
    """A sparse matrix compressed along one axis: scipy's three arrays and its shape.

    Attributes:
        data: The entries, slice by slice of the compressed axis, ascending in each.
        indices: The other axis's index of each entry.
        indptr: Where each slice's entries start.
        shape: (rows, columns).
    """

    data: FloatArray
    indices: NDArray[np.intp]
    indptr: NDArray[np.intp]
    shape: tuple[int, int]

    @property
    def nnz(self) -> int:
        """Number of stored entries."""
        return int(self.indptr[-1])

    @cached_property
    def _slices(self) -> NDArray[np.intp]:
        """The compressed axis's index of each entry."""
        return np.repeat(np.arange(self.indptr.size - 1), np.diff(self.indptr))

    def _rows_cols(self) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
        raise NotImplementedError

    def __matmul__(self, x: FloatArray) -> FloatArray:
        """The product with a vector x, shape (n,) -> (m,), with scipy's bits.

        ``np.add.at`` is unbuffered and goes in the entries' order: each row's products are
        summed in the order scipy's own product sums them, so the result is the same to
        the bit (CSC: column by column; CSR: along the row).
        """
        rows, cols = self._rows_cols()
        y = np.zeros(self.shape[0])
        np.add.at(y, rows, self.data * np.asarray(x)[cols])
        return y


@dataclass(frozen=True)
class CscMatrix(_Compressed):
    """Compressed sparse columns (``indices`` are rows, ``indptr`` column starts).

    What Clarabel takes: it reads ``data``, ``indices``, ``indptr``, ``shape`` (and, in
    older versions, ``nnz``) and ``has_canonical_format`` by scipy's names.
    """

    #: rows ascending in every column and no (row, column) twice: how every one is built
    has_canonical_format: ClassVar[bool] = True

    def _rows_cols(self) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
        return self.indices, self._slices

    @property
    def T(self) -> CsrMatrix:
        """The transpose: the same arrays read row by row."""
        return CsrMatrix(self.data, self.indices, self.indptr, (self.shape[1], self.shape[0]))

    def toarray(self) -> FloatArray:
        """The dense matrix, in Fortran order as scipy's (BLAS rounds by the layout)."""
        out = np.zeros(self.shape, order="F")
        out[self.indices, self._slices] = self.data
        return out


@dataclass(frozen=True)
class CsrMatrix(_Compressed):
    """Compressed sparse rows (``indices`` are columns, ``indptr`` row starts)."""

    @classmethod
    def empty(cls, shape: tuple[int, int]) -> CsrMatrix:
        """A matrix of zeros (no entries stored)."""
        return cls(np.zeros(0), np.zeros(0, dtype=np.intp), np.zeros(shape[0] + 1, np.intp), shape)

    def _rows_cols(self) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
        return self._slices, self.indices

    @property
    def T(self) -> CscMatrix:
        """The transpose: the same arrays read column by column."""
        return CscMatrix(self.data, self.indices, self.indptr, (self.shape[1], self.shape[0]))

    def toarray(self) -> FloatArray:
        """The dense matrix (C order, as scipy's)."""
        out = np.zeros(self.shape)
        out[self._slices, self.indices] = self.data
        return out


def coo_to_csc(
    data: FloatArray, rows: NDArray[np.intp], cols: NDArray[np.intp], shape: tuple[int, int]
) -> CscMatrix:
    """The CSC matrix of distinct (row, col) entries, sorted as scipy sorts them itself.

    Column by column, rows ascending in each: what scipy's ``csc_matrix((data, (rows,
    cols)))`` makes (the same arrays), without its COO conversion.
    """
    order = np.lexsort((rows, cols))
    indptr = np.concatenate([[0], np.cumsum(np.bincount(cols, minlength=shape[1]))])
    return CscMatrix(data[order], rows[order], indptr, shape)


def dense_to_csc(M: FloatArray) -> CscMatrix:
    """The nonzeros of a dense matrix as a CSC matrix.

    The nonzeros of the transpose come in CSC order (column by column, rows ascending).
    """
    cols, rows = np.nonzero(M.T)
    indptr = np.zeros(M.shape[1] + 1, dtype=np.intp)
    np.cumsum(np.bincount(cols, minlength=M.shape[1]), out=indptr[1:])
    return CscMatrix(M.T[cols, rows], rows, indptr, (int(M.shape[0]), int(M.shape[1])))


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
