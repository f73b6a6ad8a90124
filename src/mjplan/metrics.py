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
        qddd: Jerk; None at the second and the last-but-one sample, where the seven-point
            difference does not reach (the trajectory's ends: nothing lies beyond them to
            join with a continuous jerk).
    """

    index: int
    t: float
    q: FloatArray
    qd: FloatArray
    qdd: FloatArray
    qddd: FloatArray | None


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
    """Return q, q', q'', q''' at a sample from central differences (2 <= index <= N-3).

    Fourth-order differences: a window that starts from these states joins the samples
    around it with an acceleration mismatch of order T^4, which the five-point jerk measure
    (it divides by T^3) does not see. The jerk takes the seven-point fourth-order
    difference, where three samples exist on each side.
    """
    T = float(t[1] - t[0])
    m2, m1, p1, p2 = q[index - 2], q[index - 1], q[index + 1], q[index + 2]
    qd = (m2 - 8 * m1 + 8 * p1 - p2) / (12 * T)
    qdd = (-m2 + 16 * m1 - 30 * q[index] + 16 * p1 - p2) / (12 * T**2)
    qddd = None
    if 3 <= index <= len(q) - 4:
        m3, p3 = q[index - 3], q[index + 3]
        qddd = (m3 - 8 * m2 + 13 * m1 - 13 * p1 + 8 * p2 - p3) / (8 * T**3)
    return BoundaryState(
        index=index, t=float(t[index]), q=q[index].copy(), qd=qd, qdd=qdd, qddd=qddd
    )


def find_windows(
    t: FloatArray,
    q: FloatArray,
    inst: FloatArray,
    threshold: float,
    lead: float,
    merge_gap: float | None = None,
    also: NDArray[np.bool_] | None = None,
) -> list[Window]:
    """Find the windows where the instantaneous cost exceeds a threshold.

    Each run of samples above ``threshold`` is widened by ``lead`` seconds on both sides;
    windows that overlap, or leave fewer than ``merge_gap`` seconds of nominal between
    them, are merged; the result is clipped to the samples where the boundary states have
    a jerk (index 3 .. N-4, the seven-point difference's reach), so that a C3 splice
    matches the jerk at both ends also at the trajectory's first and last samples.

    Two windows a few samples apart each join the nominal in between: the five-point
    stencils of both splices overlap there, and each window was optimized against a
    nominal neighbour that the other one replaces (junction spikes of 30x the window's
    peak were seen on random paths). Merged, they are optimized as one.

    Args:
        t: Sample times [s].
        q: Joint samples, shape (N, n).
        inst: Instantaneous cost per sample (see :func:`instantaneous_cost`).
        threshold: Cost threshold (500 in the thesis).
        lead: Lead-in and lead-out time [s] (0.150; 0.250 for RRRRR).
        merge_gap: Windows with fewer than this many seconds of nominal between them merge
            (default: ``lead``).
        also: Further samples a window must cover, shape (N,) (for example where the
            nominal passes a joint limit, for the optimizer to repair).
    """
    T = float(t[1] - t[0])
    above = inst > threshold
    if also is not None:
        above = above | np.asarray(also, dtype=bool)
    if not above.any():
        return []
    edges = np.flatnonzero(np.diff(np.concatenate([[0], above.astype(int), [0]])))
    runs = edges.reshape(-1, 2)  # [start, stop) of each run
    pad = round(lead / T)
    gap = pad if merge_gap is None else round(merge_gap / T)
    # at 2 and N-3 the state has no jerk: a window ending there is C2, and its optimum could
    # end the trajectory on a jerk step (4.5x the nominal's on a random planar6 path)
    lo_lim, hi_lim = 3, len(t) - 4
    merged: list[list[int]] = []
    for a, b in runs:
        lo, hi = max(a - pad, lo_lim), min(b - 1 + pad, hi_lim)
        # lo - hi_prev - 1 nominal samples lie strictly between the two (negative: overlap)
        if merged and lo - merged[-1][1] - 1 < max(gap, 1):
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


def junction_samples(i0: int, i_f: int, n_samples: int) -> tuple[list[int], list[int]]:
    """Samples whose five-point stencil holds samples from both sides of a splice.

    A window replaces samples i0 .. i_f (its end samples keep their nominal values): the
    stencil of sample k spans k - 2 .. k + 2, so the samples i0 - 1 .. i0 + 1 and
    i_f - 1 .. i_f + 1 see both the nominal and the window.

    Returns:
        The junction samples at the start and at the end, clipped to 2 .. N-3.
    """

    def clip(ks: range) -> list[int]:
        return [k for k in ks if 2 <= k <= n_samples - 3]

    return clip(range(i0 - 1, i0 + 2)), clip(range(i_f - 1, i_f + 2))


@dataclass(frozen=True)
class JunctionStep:
    r"""How one end of a splice changes the jerk (five-point measure).

    Attributes:
        t: Time of the window end [s].
        jerk_step: Largest :math:`\|q'''_{plan} - q'''_{nominal}\|_Q` over the junction
            samples (:func:`junction_samples`).
        plan_peak: Largest instantaneous cost of the plan there.
        nominal_level: Largest instantaneous cost of the nominal there.
    """

    t: float
    jerk_step: float
    plan_peak: float
    nominal_level: float


def junction_steps(
    q_plan: FloatArray, q_nominal: FloatArray, t: FloatArray, Q: ArrayLike, i0: int, i_f: int
) -> tuple[JunctionStep, JunctionStep]:
    """Return the jerk step at the start and at the end of the window i0 .. i_f.

    Args:
        q_plan: The plan's samples, shape (N, n).
        q_nominal: The nominal's samples, shape (N, n).
        t: Sample times [s].
        Q: Joint weight diagonal.
        i0: First sample of the window.
        i_f: Last sample of the window.
    """
    T = float(t[1] - t[0])
    w = np.asarray(Q, dtype=float)

    def norm(j: FloatArray) -> FloatArray:
        return np.sqrt(np.einsum("kn,n,kn->k", j, w, j))

    out = []
    for end, ks in zip((i0, i_f), junction_samples(i0, i_f, len(t)), strict=True):
        if not ks:
            out.append(JunctionStep(float(t[end]), 0.0, 0.0, 0.0))
            continue
        lo, hi = ks[0] - 2, ks[-1] + 3
        jp, jn = jerk_samples(q_plan[lo:hi], T), jerk_samples(q_nominal[lo:hi], T)
        out.append(
            JunctionStep(
                float(t[end]),
                float(norm(jp - jn).max()),
                float(norm(jp).max()),
                float(norm(jn).max()),
            )
        )
    return out[0], out[1]
