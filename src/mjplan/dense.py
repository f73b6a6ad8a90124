"""Small dense linear algebra for the compiled per-state kernels (numba).

The nominal's filter and the closure's Newton iteration solve systems of a few unknowns
(m <= 6) once per state, tens of thousands of times. numba compiles ``@`` and
``np.linalg`` to calls of SciPy's BLAS and LAPACK: at these sizes a call costs more than
the loops, and loading such a kernel from numba's cache imports ``scipy.linalg`` (about
0.08 s of a fresh process). These are the loops.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from mjplan._jit import njit

FloatArray = NDArray[np.float64]


@njit
def chol(A: FloatArray, L: FloatArray) -> bool:  # pragma: no cover - compiled
    """Cholesky factor of a symmetric positive definite A into L; False when near singular.

    Near singular means a pivot below 1e-12 of A's largest diagonal entry: the smallest
    singular value of the Jacobian behind A is then below 1e-6 of its largest.
    """
    m = A.shape[0]
    big = 0.0
    for i in range(m):
        big = max(big, A[i, i])
    for j in range(m):
        d = A[j, j]
        for k in range(j):
            d -= L[j, k] * L[j, k]
        if not d > 1e-12 * big:
            return False
        L[j, j] = np.sqrt(d)
        for i in range(j + 1, m):
            acc = A[i, j]
            for k in range(j):
                acc -= L[i, k] * L[j, k]
            L[i, j] = acc / L[j, j]
    return True


@njit
def chol_apply(L: FloatArray, B: FloatArray, X: FloatArray) -> None:  # pragma: no cover
    """Solve ``L L^T X = B`` column by column, into X."""
    m = L.shape[0]
    for c in range(B.shape[1]):
        for i in range(m):
            acc = B[i, c]
            for k in range(i):
                acc -= L[i, k] * X[k, c]
            X[i, c] = acc / L[i, i]
        for i in range(m - 1, -1, -1):
            acc = X[i, c]
            for k in range(i + 1, m):
                acc -= L[k, i] * X[k, c]
            X[i, c] = acc / L[i, i]


@njit
def chol_solve(A: FloatArray, B: FloatArray) -> tuple[bool, FloatArray]:  # pragma: no cover
    """Solve ``A X = B`` for a symmetric positive definite A; False when near singular."""
    m = A.shape[0]
    L = np.zeros((m, m))
    X = np.zeros(B.shape)
    if not chol(A, L):
        return False, X
    chol_apply(L, B, X)
    return True, X


@njit
def lu_solve(A: FloatArray, b: FloatArray, x: FloatArray) -> bool:  # pragma: no cover
    """Solve the square ``A x = b`` into x by Gaussian elimination with partial pivoting.

    A is overwritten by its elimination (the callers pass scratch: no allocation per
    solve); b is not modified. False when a pivot is zero (A singular to working precision,
    where LAPACK's ``gesv`` reports the same).
    """
    m = A.shape[0]
    U = A
    for i in range(m):
        x[i] = b[i]
    for k in range(m):
        p = k
        for i in range(k + 1, m):
            if abs(U[i, k]) > abs(U[p, k]):
                p = i
        if U[p, k] == 0.0:
            return False
        if p != k:
            for j in range(m):
                U[k, j], U[p, j] = U[p, j], U[k, j]
            x[k], x[p] = x[p], x[k]
        for i in range(k + 1, m):
            f = U[i, k] / U[k, k]
            for j in range(k + 1, m):
                U[i, j] -= f * U[k, j]
            x[i] -= f * x[k]
    for i in range(m - 1, -1, -1):
        acc = x[i]
        for j in range(i + 1, m):
            acc -= U[i, j] * x[j]
        x[i] = acc / U[i, i]
    return True


@njit
def mul_bt(A: FloatArray, B: FloatArray) -> FloatArray:  # pragma: no cover - compiled
    """``A @ B.T``."""
    C = np.zeros((A.shape[0], B.shape[0]))
    for i in range(A.shape[0]):
        for j in range(B.shape[0]):
            acc = 0.0
            for k in range(A.shape[1]):
                acc += A[i, k] * B[j, k]
            C[i, j] = acc
    return C


@njit
def sym_bt(A: FloatArray, B: FloatArray, G: FloatArray) -> None:  # pragma: no cover
    """``G = A @ B.T`` into G where the product is symmetric (``J W J^T``, ``J J^T``).

    The lower triangle is computed and mirrored.
    """
    for r in range(A.shape[0]):
        for c in range(r + 1):
            acc = 0.0
            for j in range(A.shape[1]):
                acc += A[r, j] * B[c, j]
            G[r, c] = acc
            G[c, r] = acc
