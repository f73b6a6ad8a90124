r"""Mesh elements, the convergence test (eq. 3.3.29) and re-meshing (Algorithm 3.4).

An element is converged when the cost estimated at its order n and at order n + 2 agree:
:math:`|(I_{n+2} - I_n)/I_{n+2}| < \epsilon`. A non-converged element is refined in one
of two ways (after Darby, Hager and Rao): the instantaneous cost at the midpoints between
its nodes (and its ends) is compared with the polynomial interpolating the cost at the
nodes; the errors, normalized by their mean, stay within :math:`\rho` when the error is
smooth, and the order is raised by ``order_step`` (up to ``max_order``); otherwise the
element is split at the worst midpoint. An element already at the maximum order whose error
is smooth is split in two.

The thesis gives each part the nodes on its own side (at least order 3). mjplan gives both
parts the parent's order instead: the thesis's rule can drop a part to a cubic, the split
mesh then cannot hold the motion the parent had, and the solver restarts far from it and
settles in a worse local minimum (seen on the `norm` objective, where a window's cost rose
by a third after such a split and stayed there; `bench/bench_optimum.py` shows the levels).
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import pairwise

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

MIN_ORDER = 3  # C2 continuity between elements needs at least cubic z
MIN_LENGTH = 1e-3  # shortest element [s]: the sample period of the thesis's runs


@dataclass(frozen=True)
class Element:
    """One mesh element.

    Attributes:
        t0: Start time [s]. t1: End time [s].
        order: Number of Gauss points n (the interpolant has degree n).
        blend: Whether the element lies on a blend of the task trajectory.
        held: Kept as it is by re-meshing (see :func:`hold_ends`).
    """

    t0: float
    t1: float
    order: int
    blend: bool = False
    held: bool = False

    @property
    def h(self) -> float:
        """Length [s]."""
        return self.t1 - self.t0

    def times(self, tau: FloatArray) -> FloatArray:
        """Map points of [-1, 1] to times in the element [s]."""
        return self.t0 + 0.5 * (tau + 1.0) * self.h


def initial_mesh(
    t0: float,
    tf: float,
    breakpoints: FloatArray,
    is_blend,
    min_length: float = 1e-3,
    line_order: int = MIN_ORDER,
    max_elements: int | None = None,
) -> list[Element]:
    """The first mesh: element boundaries at the task primitives' boundaries in (t0, tf).

    Blend elements start at order 5, the others at ``line_order`` (section 3.3: 3).
    Breakpoints closer than ``min_length`` [s] to a neighbour are skipped. A path of many
    short primitives (a CAM polyline of thousands of points) would put hundreds of elements
    into a window; with ``max_elements``, breakpoints closer than the window's length over
    ``max_elements`` are skipped instead, and an element that spans several primitives
    starts at order 5 like a blend (refinement splits it where the jerk needs it).

    Args:
        t0: Window start [s].
        tf: Window end [s].
        breakpoints: Primitive boundary times [s].
        is_blend: Function of a time telling whether it lies on a blend.
        min_length: Shortest element [s].
        line_order: Starting order of the elements off the blends, at least 3.
        max_elements: Most elements (default: no cap).
    """
    if line_order < MIN_ORDER:
        raise ValueError(f"line_order must be >= {MIN_ORDER}; got {line_order}")
    inside = breakpoints[(breakpoints > t0) & (breakpoints < tf)]
    coarse = max_elements is not None and len(inside) + 1 > max_elements
    if coarse:
        min_length = max(min_length, (tf - t0) / max_elements)  # type: ignore[operator]
    cuts = [t0]
    for b in inside:
        if t0 + min_length < b < tf - min_length and b - cuts[-1] >= min_length:
            cuts.append(float(b))
    cuts.append(tf)
    elements = []
    for a, b in pairwise(cuts):
        spans = coarse and bool(np.any((inside > a) & (inside < b)))
        blend = bool(is_blend(0.5 * (a + b))) or spans
        elements.append(Element(a, b, 5 if blend else line_order, blend))
    return elements


def hold_ends(
    mesh: list[Element], length: float, order: int, ends: tuple[bool, bool] = (True, True)
) -> list[Element]:
    """Cut an element of ``length`` [s] and ``order`` off the ends, held by re-meshing.

    A window that matches the nominal's jerk at its ends (a C3 splice) makes the jerk go
    from the nominal's value to its own inside the end elements. The integral of the
    squared jerk does not price how fast it goes (the value of a jerk at a point is not
    controlled by that integral), so refining an end element lets the optimum sharpen the
    transition without limit: each refinement lowers the cost a little, the mesh never
    settles, and a transition thinner than the sample period reads as a jerk spike in the
    five-point measure. Held elements of a fixed length and order bound it: the jerk turns
    over ``length`` with a polynomial of degree ``order - 3``.

    Args:
        mesh: Contiguous elements.
        length: Length of each end element [s]; at most a quarter of the mesh.
        order: Their order.
        ends: Which ends to hold (start, end).
    """
    t0, t1 = mesh[0].t0, mesh[-1].t1
    length = min(length, 0.25 * (t1 - t0))
    lo, hi = t0 + length * ends[0], t1 - length * ends[1]
    inner: list[Element] = []
    for el in mesh:
        a, b = max(el.t0, lo), min(el.t1, hi)
        if b - a > 1e-9:
            inner.append(Element(a, b, el.order, el.blend))
    first = [Element(t0, lo, order, mesh[0].blend, held=True)] if ends[0] else []
    last = [Element(hi, t1, order, mesh[-1].blend, held=True)] if ends[1] else []
    return [*first, *inner, *last]


def converged(I_n: float, I_n2: float, eps: float) -> bool:
    """Eq. 3.3.29: the relative change of the element cost from order n to n + 2."""
    scale = max(abs(I_n2), 1e-12)
    return abs(I_n2 - I_n) / scale < eps


def refine(
    element: Element,
    midpoint_errors: FloatArray,
    midpoint_times: FloatArray,
    rho: float,
    order_step: int,
    max_order: int,
    min_length: float = MIN_LENGTH,
) -> list[Element]:
    """Refine a non-converged element (Algorithm 3.4).

    No part is made shorter than ``min_length``: where the cost is not smooth at a point
    (a kink the optimum keeps), splitting at the worst midpoint again and again otherwise
    shrinks elements without end, down to zero length. An element too short to split
    whose order is at the maximum is returned as it is.

    Args:
        element: The element.
        midpoint_errors: Absolute cost interpolation errors at the midpoints between
            consecutive nodes and the element's right end, in time order.
        midpoint_times: Their times [s].
        rho: Threshold on the mean-normalized error.
        order_step: Orders added when the order is raised.
        max_order: Largest order.
        min_length: Shortest part [s].

    Returns:
        The element(s) replacing it.
    """
    mean = float(np.mean(midpoint_errors))
    normalized = midpoint_errors / mean if mean > 0 else np.zeros_like(midpoint_errors)
    smooth = bool(np.max(normalized) < rho)
    if smooth and element.order + order_step <= max_order:
        return [Element(element.t0, element.t1, element.order + order_step, element.blend)]
    if smooth:
        cut_index = len(midpoint_times) // 2
    else:
        cut_index = int(np.argmax(normalized))
    t_cut = float(midpoint_times[cut_index])
    if not element.t0 + min_length <= t_cut <= element.t1 - min_length:
        t_cut = 0.5 * (element.t0 + element.t1)
    if element.h < 2 * min_length:
        if element.order + order_step <= max_order:
            return [Element(element.t0, element.t1, element.order + order_step, element.blend)]
        return [element]
    # both parts keep the parent's order (see the module docstring)
    left = right = max(MIN_ORDER, element.order)
    return [
        Element(element.t0, t_cut, min(left, max_order), element.blend),
        Element(t_cut, element.t1, min(right, max_order), element.blend),
    ]
