"""Arithmetic on jets: a quantity with its first K time derivatives, along a batch of states.

A jet of order K is an array whose leading axis holds ``(f, f', ..., f^(K))``; the axes
after it are a batch axis and the quantity's own shape. Products follow Leibniz's rule
``(fg)^(k) = sum_i C(k, i) f^(i) g^(k-i)``, so every result is exact, not approximated.
"""

from __future__ import annotations

from functools import cache
from math import comb

import numpy as np
from numpy.typing import NDArray

from mjplan._jit import njit

FloatArray = NDArray[np.float64]


@cache
def _leibniz(order: int) -> FloatArray:
    """Coefficients ``C[k, i, j] = binom(k, i)`` where ``i + j = k``, else 0."""
    c = np.zeros((order + 1, order + 1, order + 1))
    for k in range(order + 1):
        for i in range(k + 1):
            c[k, i, k - i] = comb(k, i)
    return c


def _combine(products: FloatArray) -> FloatArray:
    """Sum the table ``products[i, j] = f^(i) * g^(j)`` into the jet of the product."""
    k1 = products.shape[0]
    coef = _leibniz(k1 - 1).reshape(k1, k1 * k1)
    # one matrix product; tensordot's axis handling costs more than the arithmetic here
    out = coef @ products.reshape(k1 * k1, -1)
    return out.reshape(k1, *products.shape[2:])


def _cross3(a: FloatArray, b: FloatArray) -> FloatArray:
    # np.cross spends most of its time normalizing axes; small batches need this form.
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack((a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0), axis=-1)


def mul(a: FloatArray, b: FloatArray) -> FloatArray:
    """Return the jet of the elementwise product (broadcasting after the jet axis)."""
    return _combine(a[:, None] * b[None, :])


def matmul(a: FloatArray, b: FloatArray) -> FloatArray:
    """Return the jet of the matrix product ``a @ b``."""
    return _combine(a[:, None] @ b[None, :])


def cross(a: FloatArray, b: FloatArray) -> FloatArray:
    """Return the jet of the cross product of 3-vectors (last axis)."""
    return _combine(_cross3(a[:, None], b[None, :]))


def div(a: FloatArray, b: FloatArray) -> FloatArray:
    """Return the jet of the elementwise quotient ``a / b`` (``b[0]`` nonzero)."""
    order = a.shape[0] - 1
    shape = np.broadcast_shapes(a.shape[1:], b.shape[1:])
    out = np.zeros((order + 1, *shape))
    for k in range(order + 1):
        acc = np.broadcast_to(a[k], shape).copy()
        for i in range(1, k + 1):
            acc -= comb(k, i) * b[i] * out[k - i]
        out[k] = acc / b[0]
    return out


def sin_cos(theta: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Return the jets of ``sin(theta)`` and ``cos(theta)`` for a jet ``theta`` of order <= 3."""
    order = theta.shape[0] - 1
    if order > 3:
        raise ValueError(f"sin_cos supports jets of order <= 3, got {order}")
    s0, c0 = np.sin(theta[0]), np.cos(theta[0])
    s = np.zeros_like(theta)
    c = np.zeros_like(theta)
    s[0], c[0] = s0, c0
    if order >= 1:
        t1 = theta[1]
        s[1], c[1] = c0 * t1, -s0 * t1
    if order >= 2:
        t2 = theta[2]
        s[2] = -s0 * t1 * t1 + c0 * t2
        c[2] = -c0 * t1 * t1 - s0 * t2
    if order >= 3:
        t3 = theta[3]
        s[3] = -c0 * t1**3 - 3.0 * s0 * t1 * t2 + c0 * t3
        c[3] = s0 * t1**3 - 3.0 * c0 * t1 * t2 - s0 * t3
    return s, c


def skew(v: FloatArray) -> FloatArray:
    """Return the skew-symmetric matrices ``[v]x`` of 3-vectors (last axis -> 3x3)."""
    out = np.zeros((*v.shape, 3))
    out[..., 0, 1], out[..., 0, 2] = -v[..., 2], v[..., 1]
    out[..., 1, 0], out[..., 1, 2] = v[..., 2], -v[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -v[..., 1], v[..., 0]
    return out


def vee(m: FloatArray) -> FloatArray:
    """Return the 3-vector of the skew part of 3x3 matrices (inverse of :func:`skew`)."""
    return 0.5 * np.stack(
        (m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]),
        axis=-1,
    )


def _series_coefficients(offset: int, terms: int = 30) -> FloatArray:
    """Power-series coefficients in u of sum_k (-1)^k u^k / (2k + offset)!."""
    from math import factorial

    return np.array([(-1.0) ** k / factorial(2 * k + offset) for k in range(terms)])


_SINC = _series_coefficients(1)  # sin(sqrt u) / sqrt u
_COSC = _series_coefficients(2)  # (1 - cos(sqrt u)) / u


def _series_derivatives(coef: FloatArray, u: FloatArray, order: int) -> list[FloatArray]:
    out: list[FloatArray] = []
    c = coef.copy()
    flat = np.ascontiguousarray(u, dtype=float).reshape(-1)
    for _ in range(order + 1):
        out.append(_polyval(flat, c).reshape(np.shape(u)))
        c = c[1:] * np.arange(1, len(c))
    return out


@njit
def _polyval(x: FloatArray, c: FloatArray) -> FloatArray:  # pragma: no cover - compiled
    """Evaluate the polynomial ``c`` at a flat x: numpy's ``polyval``, compiled.

    Horner's rule with the same operations in the same order, so the same bits (a test
    holds it to that). The series have 30 terms, and numpy runs each as an array
    operation; a pose trajectory's sample takes 8 of them (A, B and their derivatives),
    and gantry_arm_pose's windows spent 8 % of their time there.
    """
    out = np.empty(x.size)
    for b in range(x.size):
        acc = c[-1] + x[b] * 0.0
        for i in range(2, c.size + 1):
            acc = c[-i] + acc * x[b]
        out[b] = acc
    return out


def compose(f_derivs: list[FloatArray], u: FloatArray) -> FloatArray:
    """Return the jet of ``f(u(t))`` from ``f, f', f'', f'''`` at ``u[0]`` and the jet ``u``."""
    order = u.shape[0] - 1
    if order > 3:
        raise ValueError(f"compose supports jets of order <= 3, got {order}")
    if len(f_derivs) < order + 1:
        raise ValueError(f"need {order + 1} derivatives of f, got {len(f_derivs)}")
    f0, f1, f2, f3 = [*f_derivs, *[np.zeros_like(u[0])] * (4 - len(f_derivs))][:4]
    out = np.zeros_like(u)
    out[0] = f0
    if order >= 1:
        out[1] = f1 * u[1]
    if order >= 2:
        out[2] = f2 * u[1] ** 2 + f1 * u[2]
    if order >= 3:
        out[3] = f3 * u[1] ** 3 + 3.0 * f2 * u[1] * u[2] + f1 * u[3]
    return out


def exp_so3(phi: FloatArray) -> FloatArray:
    r"""Return the jet of the rotation :math:`\exp([\varphi]_\times)` from a jet of ``phi``.

    Uses :math:`\exp([\varphi]_\times) = I + A(u)[\varphi]_\times + B(u)[\varphi]_\times^2`
    with :math:`u = \varphi\cdot\varphi`, where A and B are entire functions of u evaluated
    by their power series, so the jet is exact and smooth through :math:`\varphi = 0`.

    Args:
        phi: Jet of rotation vectors, shape (K+1, B, 3) with K <= 3 and ``|phi| <= 2 pi``.

    Returns:
        The rotation's jet, shape (K+1, B, 3, 3).
    """
    order = phi.shape[0] - 1
    u = mul(phi, phi).sum(axis=-1)
    A = compose(_series_derivatives(_SINC, u[0], order), u)
    B = compose(_series_derivatives(_COSC, u[0], order), u)
    P = skew(phi)
    P2 = matmul(P, P)
    out = mul(A[..., None, None], P) + mul(B[..., None, None], P2)
    out[0] += np.eye(3)
    return out


def angular_velocity(R: FloatArray) -> FloatArray:
    r"""Return the jet of the world angular velocity :math:`\omega` of a rotation jet.

    :math:`[\omega]_\times = R' R^T`, so :math:`\omega^{(k)} = \mathrm{vee}\sum_i
    \binom{k}{i} R^{(i+1)} (R^{(k-i)})^T`.

    Args:
        R: Rotation jet of order K, shape (K+1, B, 3, 3).

    Returns:
        The jet of omega of order K-1, shape (K, B, 3).
    """
    order = R.shape[0] - 1
    Rt = np.swapaxes(R, -1, -2)
    out = np.zeros((order, *R.shape[1:-1]))
    for k in range(order):
        acc = np.zeros(R.shape[1:])
        for i in range(k + 1):
            acc += comb(k, i) * (R[i + 1] @ Rt[k - i])
        out[k] = vee(acc)
    return out
