"""Splicing an optimized window into the nominal: its samples, the fade, their measure.

The window's closed motion sits exactly on the task, the nominal filter a few 1e-6 off it;
near each end the nominal's offset from the manifold is added back and faded out, so the
spliced samples join the nominal with the continuity the window's boundary conditions
give (C2 or C3). What is measured is what is written: the five-point jerk of the spliced
samples, with the nominal around them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from mjplan.metrics import Window, instantaneous_cost
from mjplan.optimize.manifold import BRANCH_FLOOR, BRANCH_SIZES, ClosureError, close_positions
from mjplan.optimize.problem import WindowProblem
from mjplan.trajectory import TaskSample

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Fade:
    """Where and how much of the nominal's offset from the manifold to add back.

    Attributes:
        near: Which of the window's samples lie in a fade, shape (N,).
        weight: The fade weight at those samples (1 at the window's ends), shape (K,).
        offset: The nominal's offset from the manifold there, shape (K, n).
    """

    near: NDArray[np.bool_]
    weight: FloatArray
    offset: FloatArray


def smoothstep_down(u: FloatArray, continuity: int) -> FloatArray:
    """Return 1 - s(u) for a smoothstep s whose first derivatives vanish at both ends.

    Args:
        u: Points of [0, 1].
        continuity: 3: the quintic smoothstep (q, q', q'' continuous: C2); 4: the septic
            one, whose third derivative vanishes at both ends too (C3: it adds no jerk step).
    """
    if continuity == 3:
        return 1.0 - u**3 * (10.0 - 15.0 * u + 6.0 * u**2)
    return 1.0 - u**4 * (35.0 - 84.0 * u + 70.0 * u**2 - 20.0 * u**3)


def nominal_offset(
    problem: WindowProblem,
    window: Window,
    reference: tuple[FloatArray, FloatArray],
    target: TaskSample,
    ramp: float = 0.05,
) -> Fade:
    """Return the nominal's offset from the manifold near the window's ends, and its fade.

    The nominal filter sits off the task by a few 1e-6 (it steps with the velocity at the
    start of each period), while the closed window sits on it exactly; left alone, that
    step between two samples reads as a jerk of thousands in the five-point measure. So
    near each end the nominal's offset from the manifold, ``d = q_nom - closure(z_nom)``, is
    added back and faded out over ``ramp`` seconds with a smoothstep of the splice's
    continuity (:func:`smoothstep_down`): the spliced plan then matches the nominal's
    derivatives at the ends as far as z does, and the fade adds a jerk of order
    ``|d| / ramp^3``. The offset has no z components, so it depends on the choice of z.
    ``target`` is the task at the window's samples, which the caller samples once for every
    pass: the closure near the ends takes its rows.
    """
    ts, qs = reference
    t = ts[window.i0 : window.i_f + 1]
    q_nom = qs[window.i0 : window.i_f + 1]
    length = min(ramp, 0.25 * (window.tf - window.t0))
    u = np.minimum(t - window.t0, window.tf - t) / length
    near = u < 1.0
    if not near.any():
        return Fade(near, np.zeros(0), np.zeros((0, q_nom.shape[1])))
    z_nom = q_nom[near][:, list(problem.par.z)]
    x = TaskSample(t=target.t[near], value=target.value[near], xd=target.xd[:, near])
    closed = _close_positions(problem, z_nom, x, q_nom[near])
    w = smoothstep_down(u[near], problem.continuity)
    return Fade(near, w, q_nom[near] - closed)


def splice_samples(
    problem: WindowProblem,
    z: FloatArray,
    window: Window,
    reference: tuple[FloatArray, FloatArray],
    fade: Fade,
    target: TaskSample | None = None,
) -> FloatArray:
    """Sample the optimized window's positions at the nominal's sample times, to splice.

    Positions only: the five-point measure and the splice need no more. The closure starts
    from the problem's latest closure (:meth:`WindowProblem.warm_start`), and the nominal's
    offset (:func:`nominal_offset`) is faded in at the ends. ``target`` is the task at
    those times when the caller keeps it (every pass of a window samples the same times).

    Raises:
        ClosureError: The closure failed at some sample, or changed branch between two
            (:func:`sample_jumps`).
    """
    ts = reference[0]
    t = ts[window.i0 : window.i_f + 1]
    z_t = problem.z_at(z, t, 1)[0]
    if target is None:
        target = problem.trajectory.sample(t)
    out = _close_positions(problem, z_t, target, problem.warm_start(t))
    jumps = sample_jumps(out)
    if jumps.size:
        raise ClosureError(
            f"closure of q_m changed branch between samples at t = "
            f"{', '.join(f'{t[k]:.3f}' for k in jumps[:3])} s",
            failed=np.unique(np.concatenate([jumps, jumps + 1])),
        )
    out[fade.near] += fade.weight[:, None] * fade.offset
    return out


def sample_jumps(q: FloatArray) -> NDArray[np.intp]:
    """The samples after which the closed positions ``q`` (N, n) jump to another branch.

    The samples are one period apart, so a smooth motion steps between them by nearly what
    its neighbouring samples step; a closure started between the nodes on the other branch
    of q_m (near a fold the interpolated warm start can lie there) steps by the distance
    between the branches at once. A step that differs from both neighbouring steps by
    more than ``BRANCH_SIZES`` times their size plus ``BRANCH_FLOOR`` is such a jump (the
    test :func:`~mjplan.optimize.manifold.branch_changes` makes between nodes, with the
    neighbouring steps as the prediction). The first and last steps, which have one
    neighbour each, are not tested: the window's boundary conditions pin the samples there
    to the nominal's.

    Args:
        q: Joint positions one period apart, shape (N, n) [rad or m].

    Returns:
        The indices k (ascending) for which samples k and k + 1 lie on different branches.
    """
    if len(q) < 4:
        return np.zeros(0, dtype=np.intp)
    d = np.diff(q, axis=0)
    mid = d[1:-1]
    miss = np.minimum(
        np.abs(mid - d[:-2]) - BRANCH_SIZES * np.abs(d[:-2]),
        np.abs(mid - d[2:]) - BRANCH_SIZES * np.abs(d[2:]),
    )
    return np.flatnonzero((miss > BRANCH_FLOOR).any(axis=1)) + 1


def _close_positions(
    problem: WindowProblem, z: FloatArray, target: TaskSample, q_guess: FloatArray
) -> FloatArray:
    """Positions on the manifold for given z, shape (B, r) (warm-started at ``q_guess``)."""
    return close_positions(
        problem.robot, problem.task, problem.par, z, target.value, q_guess[:, list(problem.par.m)]
    )


def measured_cost(
    samples: FloatArray,
    window: Window,
    reference: tuple[FloatArray, FloatArray],
    Q: FloatArray,
    objective: str,
) -> tuple[float, float]:
    """Five-point integrals over the window and the stencil's reach, nominal around it.

    Returns:
        The integral of the jerk norm, and the integral of the objective's integrand.
    """
    ts, qs = reference
    lo, hi = max(window.i0 - 4, 0), min(window.i_f + 5, len(ts))
    local = qs[lo:hi].copy()
    local[window.i0 - lo : window.i_f + 1 - lo] = samples
    T = float(ts[1] - ts[0])
    inst = instantaneous_cost(local, T, Q)
    a, b = max(window.i0 - 2, 2) - lo, min(window.i_f + 3, len(ts) - 2) - lo
    part = inst[a:b]
    integrand = part**2 if objective == "squared" else part
    return float(T * part.sum()), float(T * integrand.sum())
