r"""Jerk measured on joint samples, as the thesis measures it, and the high-jerk windows.

The jerk at sample k is the third-order five-point central difference

.. math:: q'''_k = (q_{k+2} - 2 q_{k+1} + 2 q_{k-1} - q_{k-2}) / (2 T^3),

defined for k = 2 .. N-3. The instantaneous cost is :math:`\|q'''_k\|_Q =
\sqrt{q'''^T_k Q q'''_k}`, the integral cost :math:`T \sum_k \|q'''_k\|_Q`, and the peak
:math:`\max_k \|q'''_k\|_Q`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mjplan.exceptions import ShapeError

FloatArray = NDArray[np.float64]


def jerk_samples(q: ArrayLike, period: float) -> FloatArray:
    """Return the five-point jerk at samples 2 .. N-3, shape (N-4, n) [per s^3]."""
    qq = np.asarray(q, dtype=float)
    if qq.ndim != 2 or qq.shape[0] < 5:
        raise ShapeError(f"need at least 5 samples of shape (N, n); got {qq.shape}")
    return (qq[4:] - 2 * qq[3:-1] + 2 * qq[1:-3] - qq[:-4]) / (2 * period**3)


def instantaneous_cost(q: ArrayLike, period: float, Q: ArrayLike) -> FloatArray:
    r"""Return :math:`\|q'''_k\|_Q` at every sample; the two samples at each end are 0."""
    jerk = jerk_samples(q, period)
    w = np.asarray(Q, dtype=float)
    if w.shape != (jerk.shape[1],):
        raise ShapeError(f"Q has {w.size} entries; the samples have {jerk.shape[1]} joints")
    out = np.zeros(jerk.shape[0] + 4)
    out[2:-2] = np.sqrt(np.einsum("kn,n,kn->k", jerk, w, jerk))
    return out


@dataclass(frozen=True)
class JerkCost:
    r"""Integral, peak and squared integral of the instantaneous jerk cost.

    Attributes:
        cost: :math:`T \sum_k \|q'''_k\|_Q`, the thesis's measure [rad/s^2, m/s^2 for
            prismatic joints].
        peak: :math:`\max_k \|q'''_k\|_Q` [rad/s^3].
        squared: :math:`T \sum_k \|q'''_k\|_Q^2`, the classic minimum-jerk measure
            [rad^2/s^5].
    """

    cost: float
    peak: float
    squared: float = 0.0


def jerk_cost(inst: ArrayLike, period: float, sl: slice = slice(None)) -> JerkCost:
    """Return the integral, peak and squared integral of an instantaneous cost."""
    part = np.asarray(inst, dtype=float)[sl]
    return JerkCost(
        cost=float(period * part.sum()),
        peak=float(part.max()) if part.size else 0.0,
        squared=float(period * np.dot(part, part)),
    )


@dataclass(frozen=True)
class BoundaryState:
    """A joint state at a sample, from central differences of the samples.

    Attributes:
        index: Sample index.
        t: Time [s].
        q: Position. qd: velocity. qdd: acceleration.
    """

    index: int
    t: float
    q: FloatArray
    qd: FloatArray
    qdd: FloatArray


@dataclass(frozen=True)
class Window:
    """A window of high jerk, widened by the lead-in and lead-out time.

    Attributes:
        t0: Start [s]. tf: End [s].
        i0: Start sample index. i_f: End sample index (inclusive).
        start: Boundary state at t0. end: Boundary state at tf.
        nominal: Nominal integral cost and peak over samples i0 .. i_f.
    """

    t0: float
    tf: float
    i0: int
    i_f: int
    start: BoundaryState
    end: BoundaryState
    nominal: JerkCost


def boundary_state(q: FloatArray, t: FloatArray, index: int) -> BoundaryState:
    """Return q, q', q'' at a sample from five-point central differences (2 <= index <= N-3).

    Fourth-order differences: a window that starts from these states joins the samples
    around it with an acceleration mismatch of order T^4, which the five-point jerk measure
    (it divides by T^3) does not see.
    """
    T = float(t[1] - t[0])
    m2, m1, p1, p2 = q[index - 2], q[index - 1], q[index + 1], q[index + 2]
    qd = (m2 - 8 * m1 + 8 * p1 - p2) / (12 * T)
    qdd = (-m2 + 16 * m1 - 30 * q[index] + 16 * p1 - p2) / (12 * T**2)
    return BoundaryState(index=index, t=float(t[index]), q=q[index].copy(), qd=qd, qdd=qdd)


def find_windows(
    t: FloatArray, q: FloatArray, inst: FloatArray, threshold: float, lead: float
) -> list[Window]:
    """Find the windows where the instantaneous cost exceeds a threshold.

    Each run of samples above ``threshold`` is widened by ``lead`` seconds on both sides,
    overlapping windows are merged, and the result is clipped to the samples where the
    boundary states and the five-point measure are defined (index 2 .. N-3).

    Args:
        t: Sample times [s].
        q: Joint samples, shape (N, n).
        inst: Instantaneous cost per sample (see :func:`instantaneous_cost`).
        threshold: Cost threshold (500 in the thesis).
        lead: Lead-in and lead-out time [s] (0.150; 0.250 for RRRRR).
    """
    T = float(t[1] - t[0])
    above = inst > threshold
    if not above.any():
        return []
    edges = np.flatnonzero(np.diff(np.concatenate([[0], above.astype(int), [0]])))
    runs = edges.reshape(-1, 2)  # [start, stop) of each run
    pad = round(lead / T)
    lo_lim, hi_lim = 2, len(t) - 3
    merged: list[list[int]] = []
    for a, b in runs:
        lo, hi = max(a - pad, lo_lim), min(b - 1 + pad, hi_lim)
        if merged and lo <= merged[-1][1]:
            merged[-1][1] = max(merged[-1][1], hi)
        else:
            merged.append([lo, hi])
    return [
        Window(
            t0=float(t[lo]),
            tf=float(t[hi]),
            i0=lo,
            i_f=hi,
            start=boundary_state(q, t, lo),
            end=boundary_state(q, t, hi),
            nominal=jerk_cost(inst, T, slice(lo, hi + 1)),
        )
        for lo, hi in merged
    ]
