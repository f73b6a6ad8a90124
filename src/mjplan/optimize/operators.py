r"""Gauss-Legendre operators of one mesh element, cached per order (section 3.3).

An element of order n has n + 1 nodes on [-1, 1]: its left end :math:`\tau_0 = -1` and the
n Gauss-Legendre points. The polynomial of degree n through the node values :math:`z` has
Legendre coefficients :math:`L_n^{-1} z`, where :math:`(L_n)_{jk} = P_k(\tau_j)` is the
Legendre Vandermonde matrix; any derivative at any point follows from them.
:math:`D_n` maps node values to derivative values at the nodes. The Gauss weights
integrate polynomials of degree up to 2n - 1 exactly.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np
import numpy.polynomial.legendre as leg
from numpy.typing import NDArray

from mjplan._jit import njit

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Operators:
    """Nodes, weights and interpolation operators of order n.

    Attributes:
        n: Order (number of Gauss points); the interpolant has degree n.
        nodes: The n + 1 nodes, left end first, shape (n+1,).
        weights: Gauss weights of nodes[1:], shape (n,).
        Linv: Inverse Legendre Vandermonde matrix, shape (n+1, n+1).
        D: Derivative operator at the nodes, shape (n+1, n+1).
    """

    n: int
    nodes: FloatArray
    weights: FloatArray
    Linv: FloatArray
    D: FloatArray

    def evaluation(self, tau: FloatArray, derivative: int = 0) -> FloatArray:
        """Matrix mapping node values to the ``derivative``-th derivative at points ``tau``.

        Derivatives are with respect to tau; divide by (h/2)^d for time.
        """
        V = vandermonde(np.ascontiguousarray(np.atleast_1d(tau), dtype=float), self.n)
        return V @ _derivative_of_coefficients(self.n, derivative) @ self.Linv

    def evaluations(self, tau: FloatArray, count: int = 4) -> list[FloatArray]:
        """Return :meth:`evaluation` for derivatives 0 .. count-1 (one Vandermonde), count <= 4."""
        if not 1 <= count <= 4:
            raise ValueError(f"evaluations of derivatives 0 .. 3 only; got count {count}")
        V = vandermonde(np.ascontiguousarray(np.atleast_1d(tau), dtype=float), self.n)
        return [V @ M for M in _node_maps(self.n)[:count]]

    def at_gauss(self) -> tuple[FloatArray, ...]:
        """:meth:`evaluations` at the Gauss points (cached: every transcription asks)."""
        return _at_gauss(self.n)

    def end_row(self, tau: float, derivative: int) -> FloatArray:
        """Row of :meth:`evaluation` at a single point (cached: the element ends recur)."""
        return _end_row(self.n, float(tau), derivative)


@njit
def vandermonde(x: FloatArray, n: int) -> FloatArray:  # pragma: no cover - compiled
    """The Legendre Vandermonde matrix ``V[k, i] = P_i(x[k])``, shape (len(x), n + 1).

    numpy's ``legvander``, compiled: the same forward recurrence in the same order, so the
    same bits (a test holds it to that). numpy's runs each degree as a few array
    operations, 42 us for 112 points at order 8 against 3.4 us here, and every evaluation of
    z between the nodes (the splice's samples, the mesh test's points) asks for one per
    element.
    """
    k = x.size
    v = np.empty((k, n + 1))
    for j in range(k):
        v[j, 0] = 1.0
        if n > 0:
            v[j, 1] = x[j]
        for i in range(2, n + 1):
            v[j, i] = (v[j, i - 1] * x[j] * (2 * i - 1) - v[j, i - 2] * (i - 1)) / i
    return v


@cache
def _end_row(n: int, tau: float, d: int) -> FloatArray:
    return operators(n).evaluation(np.array([tau]), d)[0]


@cache
def _at_gauss(n: int) -> tuple[FloatArray, ...]:
    ops = operators(n)
    out = tuple(ops.evaluations(ops.nodes[1:]))
    for E in out:
        E.setflags(write=False)  # shared by every caller
    return out


@cache
def _node_maps(n: int) -> tuple[FloatArray, ...]:
    """Maps from node values to the Legendre coefficients of derivatives 0 .. 3.

    Cached: every evaluation of z between the nodes takes them.
    """
    ops = operators(n)
    out = tuple(_derivative_of_coefficients(n, d) @ ops.Linv for d in range(4))
    for M in out:
        M.setflags(write=False)  # shared by every caller
    return out


@cache
def _derivative_of_coefficients(n: int, d: int) -> FloatArray:
    """Matrix taking Legendre coefficients to those of the d-th derivative."""
    eye = np.eye(n + 1)
    if d == 0:
        return eye
    out = np.zeros((n + 1, n + 1))
    for k in range(n + 1):
        c = leg.legder(eye[k], d)
        out[: c.size, k] = c
    return out


@cache
def operators(n: int) -> Operators:
    """Return the operators of order ``n`` (cached)."""
    if n < 1:
        raise ValueError(f"element order must be >= 1, got {n}")
    gauss, weights = leg.leggauss(n)
    nodes = np.concatenate([[-1.0], gauss])
    L = leg.legvander(nodes, n)
    Linv = np.linalg.inv(L)
    ops = Operators(n=n, nodes=nodes, weights=weights, Linv=Linv, D=np.zeros((n + 1, n + 1)))
    D = ops.evaluation(nodes, 1)
    return Operators(n=n, nodes=nodes, weights=weights, Linv=Linv, D=D)
