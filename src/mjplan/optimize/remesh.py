"""Re-meshing a solved window: Algorithm 3.4 on its transcription, and the meshes around it.

:func:`remesh` refines the elements that failed eq. 3.3.29 (raise the order where the cost
is smooth, split where it is not), :func:`refine_all` refines every element once (the
confirmation that the optimum stays put), :func:`split_at` splits where the closure failed
between nodes, :func:`ensure_freedom` keeps a free variable per z joint, and
:func:`interpolate` carries z from one mesh onto another.
"""

from __future__ import annotations

from itertools import pairwise

import numpy as np
from numpy.typing import NDArray

from mjplan.optimize.mesh import MIN_LENGTH, Element, refine
from mjplan.optimize.operators import operators
from mjplan.optimize.problem import WindowProblem, joint_conditions

FloatArray = NDArray[np.float64]


def ensure_freedom(mesh: list[Element], ends: tuple[int, int], max_order: int) -> list[Element]:
    """Raise orders (or split) until the mesh leaves a free variable per z joint.

    Each z joint has ``ends`` conditions at the start and the end and
    :func:`~mjplan.optimize.problem.joint_conditions` at each inner boundary.
    """
    mesh = list(mesh)

    def conditions() -> int:
        return sum(ends) + sum(joint_conditions(a, b) for a, b in pairwise(mesh))

    while sum(e.order + 1 for e in mesh) - conditions() < 1:
        room = [e.h if e.order < max_order and not e.held else -1.0 for e in mesh]
        if max(room) < 0:  # every free element at the maximum order: split the longest
            room = [e.h if not e.held else -1.0 for e in mesh]
        i = int(np.argmax(room))
        e = mesh[i]
        if e.order < max_order:
            mesh[i] = Element(e.t0, e.t1, e.order + 1, e.blend)
        else:
            mid = 0.5 * (e.t0 + e.t1)
            halves = [Element(e.t0, mid, e.order, e.blend), Element(mid, e.t1, e.order, e.blend)]
            mesh[i : i + 1] = halves
    return mesh


def refine_all(mesh: list[Element], order_step: int, max_order: int) -> list[Element]:
    """Raise every free element's order by ``order_step``; halve those that cannot rise.

    Every new mesh holds every motion the old one held: an element that cannot take
    ``order_step`` more is split into two halves of its own order (a polynomial of that
    order is one on each half, and the C2 joins hold it), so the confirmation compares an
    optimum with one over a larger space. Halves of half the order, which keep the node
    count, hold less: their optimum rose above the parent's, the confirmation failed on the
    jump, and the next two meshes only raised the orders back (14 mesh iterations on one
    RRRTT window, whose optimum moved 0.03% after the sixth).
    """
    out: list[Element] = []
    for el in mesh:
        if el.held:
            out.append(el)
        elif el.order + order_step <= max_order:
            out.append(Element(el.t0, el.t1, el.order + order_step, el.blend))
        elif el.h < 2 * MIN_LENGTH:
            out.append(el)
        else:
            mid = 0.5 * (el.t0 + el.t1)
            out += [
                Element(el.t0, mid, el.order, el.blend),
                Element(mid, el.t1, el.order, el.blend),
            ]
    return out


def interpolate(problem: WindowProblem, z: FloatArray, mesh: list[Element]) -> FloatArray:
    """z(t) of the old mesh evaluated at the new mesh's nodes."""
    times = np.concatenate([el.times(operators(el.order).nodes) for el in mesh])
    return problem.z_at(z, times, 1)[0].reshape(-1)


def remesh(
    problem: WindowProblem,
    z: FloatArray,
    ok: list[bool],
    rho: float,
    order_step: int,
    max_order: int,
) -> list[Element]:
    """Algorithm 3.4 on every non-converged element (their costs closed in one batch).

    Raises:
        ClosureError: The cost between the nodes did not close.
    """
    todo = [i for i, good in enumerate(ok) if not good]
    plans = []
    for i in todo:
        el = problem.mesh[i]
        ops = operators(el.order)
        mid_tau = np.concatenate(
            [0.5 * (ops.nodes[:-1] + ops.nodes[1:]), [0.5 * (ops.nodes[-1] + 1)]]
        )
        plans.append((el, ops, mid_tau, el.times(ops.nodes), el.times(mid_tau)))
    times = np.concatenate([np.concatenate([p[3], p[4]]) for p in plans]) if plans else None
    phi = problem.instantaneous_cost(z, times) if times is not None else np.zeros(0)
    refined: dict[int, list[Element]] = {}
    start = 0
    for i, (el, ops, mid_tau, node_t, mid_t) in zip(todo, plans, strict=True):
        phi_nodes = phi[start : start + node_t.size]
        phi_mid = phi[start + node_t.size : start + node_t.size + mid_t.size]
        start += node_t.size + mid_t.size
        interp = ops.evaluation(mid_tau, 0) @ phi_nodes
        refined[i] = refine(
            el,
            np.abs(phi_mid - interp),
            mid_t,
            rho,
            order_step,
            max_order,
        )
    new: list[Element] = []
    for i, el in enumerate(problem.mesh):
        new.extend(refined.get(i, [el]))
    return new


def split_at(mesh: list[Element], times: FloatArray) -> list[Element]:
    """Split every free element holding some of ``times`` at their middle."""
    out: list[Element] = []
    for el in mesh:
        inside = times[(times > el.t0) & (times < el.t1)]
        cut = float(np.median(inside)) if inside.size else el.t0
        if el.held or not el.t0 + MIN_LENGTH < cut < el.t1 - MIN_LENGTH:
            out.append(el)
            continue
        out += [Element(el.t0, cut, el.order, el.blend), Element(cut, el.t1, el.order, el.blend)]
    return out


def check_times(problem: WindowProblem) -> FloatArray:
    """The times :meth:`WindowProblem.element_costs_at_higher_order` closes at [s]."""
    return np.concatenate([el.times(operators(el.order + 2).nodes[1:]) for el in problem.mesh])


def split_ends(mesh: list[Element], length: float) -> list[Element]:
    """Cut an element of ``length`` [s] off each end of the mesh (held ends stay as they are).

    The boundary conditions then bend a short element instead of a long one: where the
    nominal's derivatives at an end are extreme (a start transient), a long end element
    bent to meet them swings z out of the region any q_m closes.
    """
    t0, t1 = mesh[0].t0, mesh[-1].t1
    out = list(mesh)
    for cut, k in ((t0 + length, 0), (t1 - length, -1)):
        el = out[k]
        if el.held or not el.t0 + 0.5 * length < cut < el.t1 - 0.5 * length:
            continue
        halves = [Element(el.t0, cut, el.order, el.blend), Element(cut, el.t1, el.order, el.blend)]
        out[k : (k + 1) or None] = halves
    return out
