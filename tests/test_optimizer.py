"""The segment optimizer: operators, analytic gradient, constraints, solve and splice."""

from __future__ import annotations

import dataclasses
import itertools
import json
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT, derivative

from mjplan.cli import main
from mjplan.config import load_config
from mjplan.io import read_csv
from mjplan.kinematics import task_kinematics
from mjplan.metrics import find_windows, instantaneous_cost, jerk_cost
from mjplan.nominal import NominalSettings, plan_nominal
from mjplan.optimize.manifold import ClosureError, branch_changes, choose_z
from mjplan.optimize.mesh import Element, initial_mesh
from mjplan.optimize.operators import operators
from mjplan.optimize.problem import WindowProblem
from mjplan.optimize.solver import solve
from mjplan.planner import build, plan
from mjplan.robot import Robot
from mjplan.tasks import TaskSpace
from mjplan.trajectory import TaskTrajectory


def test_first_mesh_on_a_dense_polyline_keeps_its_element_cap():
    """A window over thousands of primitives starts with at most the cap, elements that span
    several primitives at order 5; a window over few primitives keeps one element each."""
    dense = np.arange(0.0, 1.0, 4e-4)  # a primitive boundary every 0.4 ms
    mesh = initial_mesh(0.002, 0.569, dense, lambda t: False, max_elements=20)
    assert 10 <= len(mesh) <= 20
    assert mesh[0].t0 == 0.002 and mesh[-1].t1 == 0.569
    assert all(a.t1 == b.t0 for a, b in itertools.pairwise(mesh))
    assert all(e.order == 5 for e in mesh)
    few = initial_mesh(0.0, 1.0, np.array([0.2, 0.5]), lambda t: 0.2 < t < 0.5, max_elements=20)
    assert [(e.t0, e.t1, e.order) for e in few] == [(0.0, 0.2, 3), (0.2, 0.5, 5), (0.5, 1.0, 3)]


# --------------------------------------------------------------------------- operators
@pytest.mark.parametrize("n", [3, 4, 5, 6, 8, 10])
def test_operators_are_exact_on_polynomials(n):
    ops = operators(n)
    t = ops.nodes
    rng = np.random.default_rng(n)
    c = rng.normal(size=n + 1)  # degree n: represented exactly
    p = np.polynomial.Polynomial(c)
    np.testing.assert_allclose(ops.D @ p(t), p.deriv()(t), atol=1e-10 * max(1, abs(c).max()) * n**2)
    tau = np.linspace(-1, 1, 7)
    for d in range(4):
        np.testing.assert_allclose(
            ops.evaluation(tau, d) @ p(t), p.deriv(d)(tau), atol=1e-8 * 10**d
        )
    # Gauss quadrature: exact up to degree 2n - 1, not beyond
    for deg in range(2 * n):
        assert ops.weights @ t[1:] ** deg == pytest.approx(
            (1 - (-1) ** (deg + 1)) / (deg + 1), abs=1e-13
        )
    assert ops.weights @ t[1:] ** (2 * n) != pytest.approx(2 / (2 * n + 1), abs=1e-13)
    np.testing.assert_allclose(
        np.linalg.inv(ops.Linv), np.polynomial.legendre.legvander(t, n), atol=1e-12
    )


def test_the_compiled_vandermonde_is_numpys_bit_for_bit():
    """The interpolation's Legendre Vandermonde matrix (compiled) is numpy's legvander,
    every bit, at every order a mesh uses and at points inside, on and beyond [-1, 1]."""
    from mjplan.optimize.operators import vandermonde

    rng = np.random.default_rng(3)
    for n in range(0, 15):
        x = np.concatenate([rng.uniform(-1.0, 1.0, 40), [-1.0, 0.0, 1.0, -1.5, 2.0]])
        np.testing.assert_array_equal(vandermonde(x, n), np.polynomial.legendre.legvander(x, n))


def test_the_constraint_matrix_is_scipys_own_construction():
    """The CSC matrices of a window problem and of an SQP step, built from their sorted
    entries, are what scipy's construction from (row, col) pairs makes: the same entries
    in the same order, with empty columns and rows kept; and mjplan's own sparse matrices
    multiply and densify to scipy's bits (the plans stay what they were with scipy's)."""
    from scipy import sparse

    from mjplan.qp import CsrMatrix, coo_to_csc

    rng = np.random.default_rng(4)
    shape = (30, 90)
    key = rng.choice(shape[0] * shape[1], 240, replace=False)  # distinct (row, col)
    rows, cols = key // shape[1], key % shape[1]
    data = rng.normal(size=key.size)
    ours, theirs = (
        coo_to_csc(data, rows, cols, shape),
        sparse.csc_matrix((data, (rows, cols)), shape),
    )
    for a, b in ((ours.data, theirs.data), (ours.indices, theirs.indices)):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(ours.indptr, theirs.indptr)
    assert np.any(np.diff(ours.indptr) == 0)  # some columns are empty
    z, y = rng.normal(size=shape[1]), rng.normal(size=shape[0])
    np.testing.assert_array_equal(ours @ z, theirs @ z)
    np.testing.assert_array_equal(ours.T @ y, theirs.T @ y)
    # densified in scipy's memory order too: BLAS rounds a product by the layout
    dense, reference = ours.toarray(), theirs.toarray()
    np.testing.assert_array_equal(dense, reference)
    assert dense.flags.f_contiguous == reference.flags.f_contiguous
    # the rows of the snap penalty: row by row
    csr = theirs.tocsr()
    rows = CsrMatrix(csr.data, csr.indices, csr.indptr, csr.shape)
    np.testing.assert_array_equal(rows @ z, csr @ z)
    np.testing.assert_array_equal(rows.T @ y, csr.T @ y)
    np.testing.assert_array_equal(rows.toarray(), csr.toarray())
    assert rows.toarray().flags.c_contiguous == csr.toarray().flags.c_contiguous


# --------------------------------------------------------------------------- window problems
SIX = """<?xml version="1.0"?>
<robot name="planar6">
  <link name="base"/>
{links}
{joints}
  <joint name="tool_joint" type="fixed"><parent link="l6"/><child link="tool"/>
    <origin xyz="0.4 0 0"/></joint>
  <link name="tool"/>
</robot>
"""


def planar6(tmp_path: Path) -> Robot:
    links = "\n".join(f'  <link name="l{i}"/>' for i in range(1, 7))
    joints = []
    for i in range(1, 7):
        parent = "base" if i == 1 else f"l{i - 1}"
        x = 0.0 if i == 1 else 0.4
        joints.append(
            f'  <joint name="j{i}" type="revolute"><parent link="{parent}"/><child link="l{i}"/>'
            f'<origin xyz="{x} 0 0"/><axis xyz="0 0 1"/>'
            '<limit lower="-6.3" upper="6.3" effort="1" velocity="1"/></joint>'
        )
    path = tmp_path / "planar6.urdf"
    path.write_text(SIX.format(links=links, joints="\n".join(joints)))
    return Robot.from_urdf(path, "tool")


def _window_problem(robot, task, via, speeds, seed, objective, Q=None, delta=0.05):
    traj = TaskTrajectory.lspb(task, via, speeds, delta)
    Q = np.ones(robot.nq) if Q is None else np.asarray(Q)
    nom = plan_nominal(robot, task, traj, seed, NominalSettings(0.001, tuple(Q)))
    inst = instantaneous_cost(nom.q, 0.001, Q)
    # merge_gap=0: the windows as first written (the panda's two corners stay apart), so the
    # gradient checks keep the problems and points they were written for
    wins = find_windows(nom.t, nom.q, inst, 0.3 * inst.max(), 0.1, merge_gap=0.0)
    w = max(wins, key=lambda w: w.nominal.cost)
    zero = np.zeros(robot.nq)
    J = task_kinematics(robot, task, w.start.q, zero, zero, zero, partials=False).J[0, 0]
    par = choose_z(J, robot.nq - task.m)
    mesh = initial_mesh(w.t0, w.tf, traj.breakpoints, lambda t: traj.kind_at(t) == "blend")
    mesh = [Element(e.t0, e.t1, e.order + 2, e.blend) for e in mesh]  # some freedom
    return WindowProblem(robot, task, traj, mesh, par, w.start, w.end, Q, objective, (nom.t, nom.q))


def _cases(tmp_path):
    rrrtt = Robot.from_urdf(ROOT / "urdf" / "rrrtt.urdf", "tool")
    rrrrr = Robot.from_urdf(ROOT / "urdf" / "rrrrr.urdf", "tool")
    panda = Robot.from_example("panda")
    six = planar6(tmp_path)
    planar, pose = TaskSpace("planar"), TaskSpace("planar")
    del pose
    sq = [np.pi, 0, 0]
    return {
        "rrrtt": (
            rrrtt,
            planar,
            [(1, 0, 0), (1, 0.6, 0), (0.5, 0.6, 0)],
            [1, 1],
            [1.05, -2.09, 1.05, 0, 0],
            [100, 100, 1, 1, 1],
        ),
        "rrrrr": (
            rrrrr,
            planar,
            [(2.2, -0.35, 0), (1.5, 0.5, 0), (0.8, 0.5, 0)],
            [1, 1],
            [-0.2, 0.3, -0.1, 0, 0],
            [100, 100, 1, 1, 1],
        ),
        "panda": (
            panda,
            TaskSpace("pose"),
            [_pose(0.4, -0.1, 0.4, sq), _pose(0.55, -0.1, 0.4, sq), _pose(0.55, 0.1, 0.45, sq)],
            [0.3, 0.3],
            [0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8],
            None,
        ),
        "planar6": (
            six,
            planar,
            [(1.5, 0.0, 0.0), (1.5, 0.5, 0.3), (1.0, 0.6, 0.0)],
            [1, 1],
            [0.3, 0.3, 0.3, 0.3, 0.3, 0.3],
            None,
        ),
    }


def _pose(x, y, z, rpy):
    import pinocchio as pin

    return np.concatenate([[x, y, z], pin.Quaternion(pin.rpy.rpyToMatrix(*rpy)).coeffs()])


@pytest.fixture(scope="module")
def problems(tmp_path_factory):
    cases = _cases(tmp_path_factory.mktemp("robots"))
    out = {}
    for name, (robot, task, via, speeds, seed, Q) in cases.items():
        for objective in ("squared", "norm"):
            out[name, objective] = _window_problem(robot, task, via, speeds, seed, objective, Q)
    return out


@pytest.mark.parametrize("objective", ["squared", "norm"])
@pytest.mark.parametrize("name", ["rrrtt", "rrrrr", "panda", "planar6"])
def test_gradient_against_finite_differences(problems, name, objective):
    prob = problems[name, objective]
    assert prob.r == {"rrrtt": 2, "rrrrr": 2, "panda": 1, "planar6": 3}[name]
    rng = np.random.default_rng(0)
    # a generic point: the guess is nearly jerk-free on straight parts, where the norm
    # objective has its kink; 1e-3 rad of noise gives the nodes a jerk of order 1e3, and
    # a draw that leaves some node near zero jerk is drawn again
    for _ in range(10):
        z = prob.initial_guess() + 1e-3 * rng.normal(size=prob.nz)
        jerk = prob.evaluate(z, gradient=False).qddd
        if np.sqrt(np.einsum("bn,n,bn->b", jerk, prob.Q, jerk)).min() > 10.0:
            break
    assert np.sqrt(np.einsum("bn,n,bn->b", jerk, prob.Q, jerk)).min() > 10.0
    g = prob.gradient(z)
    for i in rng.choice(prob.nz, size=min(12, prob.nz), replace=False):
        e = np.zeros(prob.nz)
        e[i] = 1.0
        fd = derivative(lambda h, e=e: np.array(prob.cost(z + h * e)), 1e-6)
        assert abs(g[i] - fd) <= 1e-6 * max(abs(fd), 1.0), (i, g[i], fd)


@pytest.mark.parametrize("name", ["rrrtt", "panda"])
def test_a_z_evaluated_lately_is_answered_without_closing_again(problems, name, tmp_path):
    """The same z, asked again, gives what a new closure gives, without one; a new warm
    start (which may lead a closure to another branch) forgets what was kept."""
    prob = problems[name, "squared"]
    rng = np.random.default_rng(1)
    z = prob.initial_guess() + 1e-4 * rng.normal(size=prob.nz)
    first = prob.evaluate(z, gradient=False)
    n, g = prob.n_evaluations, prob.n_gradients
    assert prob.evaluate(z.copy(), gradient=False) is first and prob.n_evaluations == n
    # no gradient kept: asked for one, it is derived from the closure kept, not closed again
    full = prob.evaluate(z)
    assert prob.n_evaluations == n and prob.n_gradients == g + 1 and full.G is not None
    assert full.cost == first.cost and full.q is first.q
    assert prob.evaluate(z, gradient=False) is full and prob.evaluate(z) is full
    # the kept answer is the one a closure gives: against a problem that never saw z
    robot, task, via, speeds, seed, Q = _cases(tmp_path)[name]
    fresh = _window_problem(robot, task, via, speeds, seed, "squared", Q)
    again = fresh.evaluate(z)
    assert again.cost == pytest.approx(full.cost, rel=1e-12)
    np.testing.assert_allclose(again.G, full.G, rtol=1e-9, atol=1e-9 * np.abs(full.G).max())
    # others evaluated since: the latest RECENT are kept, older ones are closed again
    others = [z + 1e-6 * (k + 1) for k in range(prob.RECENT)]
    for other in others:
        prob.evaluate(other, gradient=False)
    n = prob.n_evaluations
    prob.evaluate(others[0], gradient=False)
    assert prob.n_evaluations == n
    prob.evaluate(z, gradient=False)
    assert prob.n_evaluations == n + 1
    prob.set_warm_start(*prob.latest_closure)
    prob.evaluate(z, gradient=False)
    assert prob.n_evaluations == n + 2


@pytest.mark.parametrize("name", ["rrrtt", "rrrrr", "panda", "planar6"])
def test_the_closure_between_the_nodes_starts_from_their_taylor_steps(problems, name):
    """Between the Gauss nodes (the samples, the check's nodes) the closure starts from the
    nearest node's third-order Taylor step: far nearer the closure than the node positions
    interpolated, and Newton lands from it where it lands from those."""
    prob = problems[name, "squared"]
    rng = np.random.default_rng(6)
    z = prob.project_onto_constraints(prob.initial_guess() + 1e-3 * rng.normal(size=prob.nz))
    prob.evaluate(z)
    t = np.linspace(prob.mesh[0].t0, prob.mesh[-1].t1, 301)
    g, q_nodes = prob.latest_closure
    interpolated = np.stack([np.interp(t, g, q_nodes[:, j]) for j in range(q_nodes.shape[1])], 1)
    taylor = prob.warm_start(t)
    closed = prob.joint_motion(z, t)[0]
    np.testing.assert_allclose(prob.joint_motion(z, t, interpolated)[0], closed, atol=1e-9)
    off_taylor = float(np.max(np.abs(taylor - closed)))
    off_interpolated = float(np.max(np.abs(interpolated - closed)))
    assert off_taylor < 0.1 * off_interpolated, (off_taylor, off_interpolated)


def test_a_taylor_start_is_taken_only_where_both_neighbours_agree():
    """Between two nodes the start is the nearer node's Taylor step where the steps from
    both agree (a cubic motion: exact, where interpolation is 0.27 off), and the positions
    interpolated where they do not (jets that do not describe the motion between)."""
    from mjplan.optimize.problem import _positions_at

    t = np.array([0.0, 1.0])
    at = np.array([0.3, 0.8])
    cubic = np.array([[[0.0], [1.0]], [[0.0], [3.0]], [[0.0], [6.0]], [[6.0], [6.0]]])
    np.testing.assert_allclose(_positions_at(t, cubic, at)[:, 0], at**3, atol=1e-12)
    np.testing.assert_allclose(_positions_at(t, cubic[0], at)[:, 0], at, atol=1e-12)
    off = cubic.copy()
    off[1, 1, 0] = -50.0  # the right node's speed says the motion turns back between
    np.testing.assert_allclose(_positions_at(t, off, at)[:, 0], at, atol=1e-12)


def test_taylor_starts_match_each_time_worked_out_alone():
    """Many joints, unsorted times, times on and beyond the nodes, steps that agree and
    steps that do not: each start is the one the rule gives for that time alone."""
    from mjplan.optimize.problem import TAYLOR_AGREEMENT, _positions_at

    rng = np.random.default_rng(5)
    t = np.sort(rng.uniform(0.0, 0.2, 12))
    w = np.array([1.0, 2.0, 3.0, 5.0])  # q_j = sin(w_j t + j) and its derivatives
    phase = w[None, :] * t[:, None] + np.arange(4)
    jets = np.stack([np.sin(phase), w * np.cos(phase), -(w**2) * np.sin(phase)])
    jets = np.concatenate([jets, [-(w**3) * np.cos(phase)]])
    jets[1, 6] += 0.5  # the steps from node 6 disagree with its neighbours'
    at = rng.permutation(np.concatenate([rng.uniform(-0.02, 0.22, 80), t[[0, 3, 11]]]))
    got = _positions_at(t, jets, at)
    taken = set()
    for b, tb in enumerate(at):
        r = min(max(int(np.searchsorted(t, tb)), 1), t.size - 1)
        steps = []
        for k in (r - 1, r):
            h = tb - t[k]
            taylor = jets[0, k] + h * jets[1, k] + h**2 / 2 * jets[2, k] + h**3 / 6 * jets[3, k]
            steps.append(taylor)
        agree = bool(np.abs(steps[0] - steps[1]).max() <= TAYLOR_AGREEMENT)
        taken.add(agree)
        if agree:
            want = steps[0] if tb - t[r - 1] <= t[r] - tb else steps[1]
        else:
            want = np.array([np.interp(tb, t, jets[0, :, j]) for j in range(4)])
        np.testing.assert_allclose(got[b], want, rtol=0, atol=1e-12, err_msg=f"time {tb}")
    assert taken == {True, False}  # both rules were exercised
    # a jet that is not a number agrees with nothing: its neighbourhood is interpolated
    broken = jets.copy()
    broken[2, 3, 1] = np.nan
    near = np.array([0.5 * (t[2] + t[3]), 0.5 * (t[3] + t[4])])
    interpolated = np.stack([np.interp(near, t, jets[0, :, j]) for j in range(4)], 1)
    np.testing.assert_array_equal(_positions_at(t, broken, near), interpolated)


@pytest.mark.parametrize("name", ["rrrtt", "rrrrr", "panda", "planar6"])
def test_a_closure_that_changes_branch_between_nodes_is_refused(problems, name):
    """A closure on one branch of q_m passes; one whose nodes lie on two branches (a flip
    between two neighbouring nodes) is found where it is, and the evaluation refuses it."""
    problem = problems[name, "squared"]
    z = problem.initial_guess()
    on_one = problem.evaluate(z, gradient=False)
    t, q_one = problem.latest_closure
    assert branch_changes(t, on_one.q).size == 0
    # the same z closed from far-off warm starts: another branch at every node
    rng = np.random.default_rng(0)
    m = list(problem.par.m)
    other = None
    for _ in range(20):
        guess = q_one.copy()
        guess[:, m] += rng.uniform(-np.pi, np.pi, len(m))
        problem.set_warm_start(t, guess)
        try:
            ev = problem.evaluate(z, gradient=False)
        except ClosureError:
            continue
        if np.abs(ev.q[0] - on_one.q[0]).max(axis=1).min() > 0.3:
            other, q_other = ev, problem.latest_closure[1]
            break
    assert other is not None, "no second branch found to flip to"
    assert branch_changes(t, other.q).size == 0  # smooth on its own branch too
    k = t.size // 2
    mixed = np.concatenate([on_one.q[:, : k + 1], other.q[:, k + 1 :]], axis=1)
    assert branch_changes(t, mixed).tolist() == [k]
    # closed from warm starts on the two branches, the evaluation refuses the motion
    problem.set_warm_start(t, np.concatenate([q_one[: k + 1], q_other[k + 1 :]]))
    with pytest.raises(ClosureError, match="changed branch between nodes"):
        problem.evaluate(z, gradient=False)
    problem.set_warm_start(t, q_one)


@pytest.mark.parametrize("name", ["rrrtt", "rrrrr", "planar6"])
def test_a_change_of_branch_between_two_samples_is_found_where_it_is(problems, name):
    """The window's samples, closed one period apart on each of two branches of q_m, are
    smooth on each (however fast the motion: the steps, not the positions, are compared),
    and joined at one sample the jump is found there, and only there."""
    from mjplan.optimize.manifold import close_positions
    from mjplan.optimize.splice import sample_jumps

    problem = problems[name, "squared"]
    z = problem.initial_guess()
    problem.evaluate(z, gradient=False)
    t = np.arange(problem.mesh[0].t0, problem.mesh[-1].t1, 1e-3)
    zt = problem.z_at(z, t, 1)[0]
    x = problem.trajectory.sample(t).value
    m = list(problem.par.m)
    one = close_positions(
        problem.robot, problem.task, problem.par, zt, x, problem.warm_start(t)[:, m]
    )
    assert sample_jumps(one).size == 0
    rng = np.random.default_rng(1)
    other = None
    for _ in range(40):
        guess = one[:, m] + rng.uniform(-np.pi, np.pi, len(m))
        try:
            cand = close_positions(problem.robot, problem.task, problem.par, zt, x, guess)
        except ClosureError:
            continue
        far = np.abs(cand - one).max(axis=1)
        if far.min() > 0.1 and sample_jumps(cand).size == 0:
            other = cand
            break
    assert other is not None, "no second branch found"
    k = t.size // 3
    joined = np.concatenate([one[: k + 1], other[k + 1 :]])
    assert sample_jumps(joined).tolist() == [k]
    # a step below the floor (1e-2) is a motion, not a jump
    nudged = one.copy()
    nudged[k + 1 :] += 0.5e-2
    assert sample_jumps(nudged).size == 0


@pytest.mark.parametrize("name", ["rrrtt", "rrrrr", "panda", "planar6"])
def test_a_suspected_branch_change_on_one_branch_is_followed_and_accepted(
    problems, name, monkeypatch
):
    """The Taylor test only suspects; continuation decides: with every pair of neighbouring
    nodes suspected, a closure on one branch is followed from node to node and accepted,
    with the same cost as without the suspicion."""
    import mjplan.optimize.problem as problem_module

    problem = problems[name, "squared"]
    z = problem.initial_guess()
    clean = problem.evaluate(z, gradient=False).cost
    t, q_one = problem.latest_closure
    every = np.arange(t.size - 1)
    monkeypatch.setattr(problem_module, "branch_changes", lambda *_: every)
    problem.set_warm_start(t, q_one)
    assert problem.evaluate(z, gradient=False).cost == pytest.approx(clean, rel=1e-9)


@pytest.mark.parametrize("name", ["rrrtt", "panda", "planar6"])
def test_initial_guess_is_feasible_and_c2(problems, name):
    prob = problems[name, "squared"]
    z = prob.initial_guess()
    assert np.max(np.abs(prob.constraint_residual(z))) < 1e-8
    # C2 between elements: z, z', z'' from both sides agree
    for a, b in zip(prob.mesh[:-1], prob.mesh[1:], strict=True):
        left = prob.z_at(z, np.array([a.t1 - 1e-9]))
        right = prob.z_at(z, np.array([b.t0 + 1e-9]))
        np.testing.assert_allclose(left[:3], right[:3], atol=1e-5)
    # and the window ends match the nominal's boundary states
    zi = list(prob.par.z)
    start = prob.z_at(z, np.array([prob.mesh[0].t0]))
    np.testing.assert_allclose(start[0, 0], prob.start.q[zi], atol=1e-9)
    np.testing.assert_allclose(
        start[2, 0], prob.start.qdd[zi], atol=1e-6 * max(1, abs(prob.start.qdd).max())
    )


@pytest.mark.parametrize("name", ["rrrtt", "panda"])
def test_z_between_the_nodes_does_not_depend_on_the_order_of_the_times(problems, name):
    """z and its derivatives at a time are the same whether the times come in order (each
    element's a run), shuffled, or one at a time, on element boundaries and beyond the
    window's ends too (clamped to the end elements)."""
    prob = problems[name, "squared"]
    z = prob.initial_guess()
    t0, t1 = prob.mesh[0].t0, prob.mesh[-1].t1
    rng = np.random.default_rng(7)
    bounds = [e.t0 for e in prob.mesh] + [t1]
    t = np.sort(np.concatenate([rng.uniform(t0 - 0.01, t1 + 0.01, 60), bounds]))
    ordered = prob.z_at(z, t)
    # to round-off: BLAS sums a product's rows in blocks, so a time's rounding depends on
    # which others share its product (the jerk rows sum terms far larger than the sum)
    scale = np.abs(ordered).max(axis=(1, 2))[:, None, None]
    shuffle = rng.permutation(t.size)
    shuffled = prob.z_at(z, t[shuffle])
    assert np.all(np.abs(shuffled - ordered[:, shuffle]) <= 1e-9 * scale)
    for k in rng.choice(t.size, 8, replace=False):
        alone = prob.z_at(z, t[k : k + 1])[:, 0]
        assert np.all(np.abs(alone - ordered[:, k]) <= 1e-9 * scale[:, 0])


@pytest.mark.parametrize("objective", ["squared", "norm"])
def test_solve_lowers_the_cost_and_keeps_the_constraints(problems, objective):
    prob = problems["rrrtt", objective]
    rng = np.random.default_rng(1)
    # a feasible start away from the optimum (the minimum-jerk guess is close to it here)
    z0 = prob.project_onto_constraints(prob.initial_guess() + 1e-3 * rng.normal(size=prob.nz))
    res = solve(prob, z0)
    assert res.status == "converged"
    assert res.cost < prob.cost(z0)
    assert np.max(np.abs(prob.constraint_residual(res.z))) < 1e-6
    # the joint motion stays on the task at arbitrary times
    t = np.linspace(prob.mesh[0].t0, prob.mesh[-1].t1, 37)
    q = prob.joint_motion(res.z, t)[0]
    task = prob.task
    for qq, x in zip(q, prob.trajectory.sample(t).value, strict=True):
        assert np.linalg.norm(task.error(task.value(prob.robot.placement(qq)), x)) < 1e-10


@pytest.mark.parametrize("objective", ["squared", "norm"])
@pytest.mark.parametrize("name", ["rrrtt", "rrrrr", "panda", "planar6"])
def test_the_sqp_differentiates_only_the_iterates_it_steps_from(
    problems, name, objective, monkeypatch
):
    """A trial point is closed without its sensitivity and differentiated only once its
    step is accepted and the SQP goes on from it: a rejected step, or the step that ends
    the SQP, costs no gradient. Each gradient it steps with is the one a closure made with
    its sensitivity gives."""
    from mjplan.optimize import solver

    prob = problems[name, objective]
    rng = np.random.default_rng(5)
    z0 = prob.project_onto_constraints(prob.initial_guess() + 1e-3 * rng.normal(size=prob.nz))
    stepped = []
    step = solver._step

    def recording(problem, ev, z, *args, **kwargs):
        stepped.append((z.copy(), ev))
        out = step(problem, ev, z, *args, **kwargs)
        if len(stepped) == 1 and out.d is not None:  # overshot, so that it is rejected
            out = out._replace(d=6.0 * out.d)
        return out

    monkeypatch.setattr(solver, "_step", recording)
    prob.set_warm_start(*prob.latest_closure)  # nothing kept from the other tests
    g0, e0 = prob.n_gradients, prob.n_evaluations
    res = solve(prob, z0)
    assert res.status == "converged" and res.cost < prob.cost(z0)
    froms = {z.tobytes() for z, _ in stepped}
    closures = prob.n_evaluations - e0
    assert prob.n_gradients - g0 == len(froms)
    assert closures > len(froms)  # trials closed and not stepped from: not differentiated
    for z, ev in stepped:
        prob.set_warm_start(*prob.latest_closure)  # forgets z: closed anew, with sensitivity
        again = prob.evaluate(z)
        assert ev.G is not None and again.G is not None
        np.testing.assert_allclose(ev.G, again.G, rtol=1e-8, atol=1e-8 * np.abs(again.G).max())
        np.testing.assert_allclose(
            ev.gradient, again.gradient, rtol=1e-8, atol=1e-8 * np.abs(again.gradient).max()
        )


@pytest.mark.parametrize("name", ["rrrtt", "rrrrr", "panda", "planar6"])
def test_the_equality_bound_bounds_every_gauss_newton_step(problems, name):
    """The KKT relaxation's decrease is at least what Clarabel's step promises, at any
    trust radius, and at least the model's least-squares minimum; at the optimum it is
    that minimum to far below the SQP's tolerance."""
    from scipy.linalg import null_space

    from mjplan.optimize.solver import _equalities, _gauss_newton, _relax, _residuals, _step

    prob = problems[name, "squared"]
    rng = np.random.default_rng(2)
    z = prob.project_onto_constraints(prob.initial_guess() + 1e-3 * rng.normal(size=prob.nz))
    N = null_space(prob.A_dense)
    # away from the optimum, along the SQP's iterates, and at its end
    for steps in (0, 1, 1, 60):
        z = solve(prob, z, max_iter=steps).z if steps else z
        ev = prob.evaluate(z)
        # independently: the model's largest decrease over A d = F - A z by least squares
        res, Jr = _residuals(prob, ev)
        d0 = np.linalg.lstsq(prob.A_dense, prob.F - prob.A @ z, rcond=None)[0]
        y = np.linalg.lstsq(Jr @ N, -(res + Jr @ d0), rcond=None)[0]
        most = float(res @ res - np.sum((res + Jr @ (d0 + N @ y)) ** 2))
        for radius in (1e-4, 1e-2, 1.0):
            model = _gauss_newton(prob, ev, radius)
            bound = _relax(model, _equalities(prob, model, z)).bound
            predicted = _step(prob, ev, z, radius, 1.0).predicted
            assert predicted <= bound * (1 + 1e-9) + 1e-12 * ev.cost, (radius, predicted, bound)
            assert most <= bound * (1 + 1e-9) + 1e-12 * ev.cost
    # converged: what the bound adds to the minimum (the ridge's share) is negligible
    assert bound <= 1e-5 * ev.cost
    assert bound - most <= 1e-8 * ev.cost, (bound, most)


@pytest.mark.parametrize("name", ["rrrtt", "rrrrr", "panda", "planar6"])
def test_stopping_on_the_bound_ends_where_clarabel_ends(problems, name, monkeypatch):
    """The SQP stopped by the bound ends at the z it ends at when every step is solved."""
    from mjplan.optimize import solver

    prob = problems[name, "squared"]
    rng = np.random.default_rng(3)
    z0 = prob.project_onto_constraints(prob.initial_guess() + 1e-3 * rng.normal(size=prob.nz))
    # every step from Clarabel, so that the two runs differ in the stop alone
    monkeypatch.setattr(solver, "_relaxed_step", lambda *a: None)
    monkeypatch.setattr(solver, "BALL_STEPS", False)
    bounded = solve(prob, z0)
    monkeypatch.setattr(solver, "_relax", lambda *a: solver._Relaxation(np.inf, None))
    solved = solve(prob, z0)
    assert bounded.status == solved.status == "converged"
    np.testing.assert_array_equal(bounded.z, solved.z)
    assert bounded.qp_solves == solved.qp_solves - 1  # the last, confirming one


@pytest.mark.parametrize("name", ["rrrtt", "rrrrr", "panda", "planar6"])
def test_a_relaxed_step_is_the_step_clarabel_takes(problems, name, monkeypatch):
    """Where the trust region and the limit rows do not bind, the equality-only relaxation's
    step is the subproblem's solution: Clarabel's own step agrees with it to Clarabel's
    accuracy, and an SQP that takes such steps ends at the optimum Clarabel's steps end at
    with fewer Clarabel solves."""
    from mjplan.optimize import solver

    prob = problems[name, "squared"]
    rng = np.random.default_rng(4)
    z0 = prob.project_onto_constraints(prob.initial_guess() + 1e-3 * rng.normal(size=prob.nz))
    z = z0
    for _ in range(2):  # the first steps, while the step is far from round-off
        ev = prob.evaluate(z)
        model = solver._gauss_newton(prob, ev, 1e3)  # a trust region that cannot bind
        relaxation = solver._relax(model, solver._equalities(prob, model, z))
        d = solver._relaxed_step(model, relaxation, None)
        assert d is not None
        clarabel_d = solver._step(prob, ev, z, 1e3, 1.0).d
        assert clarabel_d is not None
        assert float(np.max(np.abs(d - clarabel_d))) <= 1e-4 * float(np.max(np.abs(d)))
        assert model.predicted(d) >= model.predicted(clarabel_d) * (1 - 1e-9)
        z = z + d
    monkeypatch.setattr(solver, "BALL_STEPS", False)  # the box QPs where the region binds
    relaxed = solve(prob, z0)
    monkeypatch.setattr(solver, "_relaxed_step", lambda *a: None)
    clarabel_only = solve(prob, z0)
    assert relaxed.status == clarabel_only.status == "converged"
    assert relaxed.relaxed_steps >= 1
    assert relaxed.qp_solves < clarabel_only.qp_solves
    assert abs(relaxed.cost - clarabel_only.cost) <= 1e-6 * clarabel_only.cost


def _clarabel_ball_step(model, equalities, rho):
    """Clarabel's minimizer of the model under the equalities in |D x| <= rho (a cone)."""
    import clarabel
    from scipy import sparse

    H = model.hessian()
    Aeq, beq = equalities
    nz, m = H.shape[0], Aeq.shape[0]
    A = sparse.vstack(
        [sparse.csc_matrix(Aeq), sparse.csc_matrix((1, nz)), -sparse.diags(model.step_scale)]
    ).tocsc()
    b = np.concatenate([beq, [rho], np.zeros(nz)])
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = 1e-12
    sol = clarabel.DefaultSolver(
        sparse.triu(sparse.csc_matrix(H)).tocsc(), model.q, A, b,
        [clarabel.ZeroConeT(m), clarabel.SecondOrderConeT(nz + 1)], settings,
    )  # fmt: skip
    out = sol.solve()
    assert str(out.status) in ("Solved", "AlmostSolved"), out.status
    return np.asarray(out.x) * model.step_scale


@pytest.mark.parametrize("name", ["rrrtt", "rrrrr", "panda", "planar6"])
def test_a_ball_step_is_the_ball_subproblems_solution(problems, name):
    """Where the trust region binds and no limit row does, the step is the model's
    minimizer under the equalities in the ball |d| <= sqrt(k) radius (k the free
    directions): the diagonalized model's scalar equation gives what Clarabel gives on the
    same subproblem written as a second-order cone, at every radius from one made per
    iterate, and its size is the radius when the ball binds."""
    from mjplan.optimize import solver

    prob = problems[name, "squared"]
    rng = np.random.default_rng(5)
    z = prob.project_onto_constraints(prob.initial_guess() + 1e-3 * rng.normal(size=prob.nz))
    ev = prob.evaluate(z)
    curvature = solver.Curvature(prob.nz)
    model = solver._gauss_newton(prob, ev, 1.0, curvature)
    equalities = solver._equalities(prob, model, z)
    ball = solver._ball(model, equalities)
    assert ball is not None and ball.dim == prob.nz - np.linalg.matrix_rank(prob.A_dense)
    free = solver._relax(model, equalities).x * model.step_scale
    reach = float(np.linalg.norm(free)) / np.sqrt(ball.dim)
    for radius in (1e-2 * reach, 0.3 * reach, 0.9 * reach, 2.0 * reach):
        d = solver._ball_step(model, ball, radius)
        assert d is not None
        ref = _clarabel_ball_step(model, equalities, np.sqrt(ball.dim) * radius)
        # the model is ill-conditioned (eigenvalues 1 .. 1e6): the steps agree in its own
        # metric, and the decreases to round-off
        H, x, e = model.hessian(), d / model.step_scale, (d - ref) / model.step_scale
        assert np.sqrt(e @ H @ e) <= 1e-5 * np.sqrt(x @ H @ x), radius
        assert model.predicted(d) == pytest.approx(model.predicted(ref), rel=1e-8)
        Aeq, beq = equalities
        np.testing.assert_allclose(Aeq @ (d / model.step_scale), beq, atol=1e-9)
        if radius < reach:  # the ball binds
            assert float(np.linalg.norm(d)) == pytest.approx(np.sqrt(ball.dim) * radius, rel=1e-8)
        else:  # the model's own minimizer is inside: the relaxation's step
            f = (d - free) / model.step_scale
            assert np.sqrt(f @ H @ f) <= 1e-7 * np.sqrt(x @ H @ x)


@pytest.mark.parametrize("name", ["rrrtt", "rrrrr", "panda", "planar6"])
def test_ball_steps_end_at_the_optimum_box_steps_end_at(problems, name, monkeypatch):
    """An SQP whose bound trust region takes the ball's steps (no Clarabel solve) ends
    where one that solves every such step's box QP with Clarabel ends, to the SQP's
    tolerance."""
    from mjplan.optimize import solver

    prob = problems[name, "squared"]
    rng = np.random.default_rng(6)
    z0 = prob.project_onto_constraints(prob.initial_guess() + 1e-2 * rng.normal(size=prob.nz))
    balls = solve(prob, z0)
    monkeypatch.setattr(solver, "BALL_STEPS", False)
    boxes = solve(prob, z0)
    assert balls.status == boxes.status == "converged"
    assert abs(balls.cost - boxes.cost) <= 1e-4 * boxes.cost
    assert balls.qp_solves <= boxes.qp_solves


def test_a_step_that_did_what_its_model_said_ends_the_solve_without_its_gradient(problems):
    """An accepted relaxed step whose decrease matched its model's prediction to within
    the tolerance of the merit it reached ends the solve, its trial point closed without
    the sensitivity. Wherever a solve ends so (on the four windows, at the tolerance a
    window's solves take and at a tenth of it), the next model, had it been built from
    the gradient there, promises less than the tolerance: the solve ends where it would
    have ended one gradient later."""
    from mjplan.optimize import solver
    from mjplan.optimize.window import OptimizerSettings

    ended_so = []
    for name in ("rrrtt", "rrrrr", "panda", "planar6"):
        prob = problems[name, "squared"]
        rng = np.random.default_rng(5)
        z0 = prob.initial_guess() + 1e-3 * rng.normal(size=prob.nz)
        z0 = prob.project_onto_constraints(z0)
        for tol in (OptimizerSettings().sqp_tol, 0.1 * OptimizerSettings().sqp_tol):
            asked: list[bool] = []
            evaluate = prob.evaluate

            def recording(z, gradient=True, asked=asked, evaluate=evaluate):
                asked.append(gradient)
                return evaluate(z, gradient=gradient)

            prob.evaluate = recording
            try:
                result = solve(prob, z0, tol=tol)
            finally:
                del prob.evaluate  # the instance attribute; the method again
            assert result.status == "converged"
            paid = result.history[-2] - result.history[-1] > tol * result.history[-1]
            if asked[-1] or not paid:  # ended on a bound, or on a step that no longer paid
                continue
            ended_so.append((name, tol))
            ev = prob.evaluate(result.z)  # the gradient the solve did not ask for
            model = solver._gauss_newton(prob, ev, 1e3)
            bound = solver._relax(model, solver._equalities(prob, model, result.z)).bound
            assert bound <= tol * ev.cost, (name, tol, bound / ev.cost)
    assert len(ended_so) >= 2, ended_so


# --------------------------------------------------------------------------- whole runs
def _curvature_after_steps(prob, steps, seed):
    """A Curvature updated along ``steps`` Gauss-Newton steps of the SQP from a perturbed
    guess; returns it, the last step and the evaluations around it."""
    from mjplan.optimize.solver import Curvature

    rng = np.random.default_rng(seed)
    z = prob.project_onto_constraints(prob.initial_guess() + 0.1 * rng.normal(size=prob.nz))
    curv = Curvature(prob.nz)
    taken = []
    while len(taken) < steps:
        before = prob.evaluate(z)
        z_next = solve(prob, z, max_iter=1, secant=False).z
        s = z_next - z
        if not np.any(s):  # a step rejected: the trust region shrank; try again from z
            continue
        after = prob.evaluate(z_next)
        curv.update(prob, before, after, s)
        taken.append(s)
        z = z_next
    return curv, s, before, after, z


@pytest.mark.parametrize("name", ["rrrtt", "rrrrr", "planar6"])
def test_the_secant_update_meets_the_secant_condition(problems, name):
    """After each accepted step s, the estimate maps s to y# = (J+ - J)^T rho+ (Dennis, Gay
    and Welsch's condition, to round-off), and the factor the model takes is its positive
    part: W W^T - S is positive semidefinite and so is W W^T."""
    from mjplan.optimize.solver import _residuals

    prob = problems[name, "squared"]
    curv, s, before, after, _ = _curvature_after_steps(prob, 3, 5)
    assert np.linalg.norm(s) > 0 and curv.lam.size > 0
    _, J0 = _residuals(prob, before)
    r1, J1 = _residuals(prob, after)
    sharp = (J1 - J0).T @ r1
    np.testing.assert_allclose(curv.times(s), sharp, atol=1e-9 * np.abs(sharp).max())
    S = curv.U @ np.diag(curv.lam) @ curv.U.T
    np.testing.assert_allclose(curv.U.T @ curv.U, np.eye(curv.lam.size), atol=1e-10)
    W = curv.factor()
    scale = float(np.abs(curv.lam).max())
    assert np.linalg.eigvalsh(W @ W.T - S).min() >= -1e-9 * scale
    assert np.linalg.eigvalsh(W @ W.T).min() >= -1e-9 * scale


@pytest.mark.parametrize("name", ["rrrtt", "rrrrr", "planar6"])
def test_the_lifted_curvature_is_the_dense_models_subproblem(problems, name):
    """The subproblem carries the curvature as lifted variables u = W^T x with |u|^2 in the
    objective: Clarabel's step is the step of the same subproblem with the dense Hessian
    J^T J + W W^T, inside a trust region that binds, and the model's prediction counts
    the curvature's term."""
    from mjplan.optimize import solver

    prob = problems[name, "squared"]
    curv, _, _, ev, z = _curvature_after_steps(prob, 3, 6)
    free = solver._gauss_newton(prob, ev, 1e3, curv)
    relaxed = solver._relax(free, solver._equalities(prob, free, z)).x
    assert relaxed is not None
    # a third of the relaxed step: the box binds, a genuine QP and not the relaxed step
    radius = 0.3 * float(np.max(np.abs(relaxed * free.step_scale)))
    model = solver._gauss_newton(prob, ev, radius, curv)
    assert model.lift is not None and model.lift.shape[1] > 0
    lifted = solver._assemble(prob, model, z, (), None)
    assert lifted.P.shape[0] == prob.nz + model.lift.shape[1]
    dense = dataclasses.replace(model, P=model.hessian(), lift=None)
    plain = solver._assemble(prob, dense, z, (), None)
    d_lifted = lifted.step(solver._solve_conic(lifted))
    d_dense = plain.step(solver._solve_conic(plain))
    assert float(np.max(np.abs(d_dense))) == pytest.approx(radius, rel=1e-3)  # it binds
    np.testing.assert_allclose(d_lifted, d_dense, atol=1e-6 * float(np.max(np.abs(d_dense))))
    bend = curv.bend(d_lifted)
    assert bend > 0
    gauss_newton = solver._gauss_newton(prob, ev, radius)
    assert model.predicted(d_lifted) == pytest.approx(
        gauss_newton.predicted(d_lifted) - bend, rel=1e-9, abs=1e-9 * ev.cost
    )


@pytest.fixture(scope="module")
def constrained_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("opt") / "rrrtt_constrained"
    assert (
        main(
            ["run", str(ROOT / "configs" / "rrrtt_constrained.yaml"), "--out", str(out), "--quiet"]
        )
        == 0
    )
    return out


def test_plan_tracks_the_task_from_the_files(constrained_run):
    report = json.loads((constrained_run / "report.json").read_text())
    robot = build(load_config(report["config"])).robot
    task = TaskSpace(report["task_space"])
    _, x = read_csv(constrained_run / "task.csv")
    header, q = read_csv(constrained_run / "plan.csv")
    assert header == ["t", *report["joints"]]
    worst = max(
        np.linalg.norm(task.error(task.value(robot.placement(qq[1:])), xx[1:]))
        for qq, xx in zip(q, x, strict=True)
    )
    assert worst <= 1e-5


def test_plan_is_never_worse_and_junctions_are_smooth(constrained_run):
    report = json.loads((constrained_run / "report.json").read_text())
    T, Q = report["T"], np.array(report["Q"])
    _, nom = read_csv(constrained_run / "nominal.csv")
    _, pl = read_csv(constrained_run / "plan.csv")
    inst_n = instantaneous_cost(nom[:, 1:], T, Q)
    inst_p = instantaneous_cost(pl[:, 1:], T, Q)
    c = jerk_cost(inst_p, T)
    assert c.cost == pytest.approx(report["optimized"]["cost"], rel=1e-9)
    assert report["optimized"]["cost"] < 0.5 * report["nominal"]["cost"]
    assert report["optimized"]["peak"] < 0.1 * report["nominal"]["peak"]
    spliced = 0
    for w in report["windows"]:
        i0, i_f = round(w["t0"] / T), round(w["tf"] / T)
        lo, hi = max(i0 - 2, 2), i_f + 3
        assert (
            jerk_cost(inst_p, T, slice(lo, hi)).cost
            <= jerk_cost(inst_n, T, slice(lo, hi)).cost + 1e-9
        )
        if not w["spliced"]:
            np.testing.assert_array_equal(pl[i0 : i_f + 1], nom[i0 : i_f + 1])
            continue
        spliced += 1
        # the window's own peak: its exact jerk, or the five-point measure inside it
        interior = max(w["measured"]["optimized_exact_peak"], inst_p[i0 + 3 : i_f - 2].max())
        for j in (i0, i_f):
            around = slice(max(j - 2, 2), j + 3)
            bound = max(interior, inst_n[around].max())
            assert inst_p[around].max() <= bound, (w["t0"], j)
    assert spliced >= 5


def test_parallel_equals_serial():
    cfg = load_config(ROOT / "configs" / "rrrtt_constrained.yaml")
    import dataclasses

    problem = build(cfg)
    serial = plan(dataclasses.replace(problem, workers=1))
    parallel = plan(dataclasses.replace(problem, workers=2))
    np.testing.assert_array_equal(serial.q, parallel.q)
    assert [r.status for r in serial.window_results] == [r.status for r in parallel.window_results]


@pytest.mark.parametrize("name", ["rrrtt", "rrrrr", "panda", "planar6"])
def test_a_retry_from_the_same_iterate_takes_the_step_a_fresh_build_takes(problems, name):
    """After a rejected step the SQP retries from the same iterate with a smaller radius and
    keeps the model, equalities, relaxation and limit rows of the step before: the retry's
    step and predicted decrease are those of a step built from nothing at that radius, and
    a new iterate (or the other model) is built anew, not taken from the kept parts."""
    from mjplan.optimize import solver

    prob = problems[name, "squared"]
    rng = np.random.default_rng(11)
    z = prob.project_onto_constraints(prob.initial_guess() + 1e-3 * rng.normal(size=prob.nz))
    ev = prob.evaluate(z)
    weight = 1.0 if prob.violation(ev) == 0.0 else None
    kept: list = []
    first = solver._step(prob, ev, z, 1e-2, 1.0, weight=weight, reuse=kept)
    assert first.d is not None and len(kept) == 1 and kept[0].ev is ev
    parts = kept[0]
    for radius in (2.5e-3, 1e-4):
        fresh = solver._step(prob, ev, z, radius, 1.0, weight=weight)
        again = solver._step(prob, ev, z, radius, 1.0, weight=weight, reuse=kept)
        assert kept[0] is parts  # taken, not rebuilt
        assert fresh.d is not None and again.d is not None
        assert float(np.max(np.abs(again.d))) <= radius * (1 + 1e-6)
        np.testing.assert_array_equal(again.d, fresh.d)
        assert again.predicted == fresh.predicted
    other = solver._step(prob, ev, z, 1e-4, 1.0, weight=weight, bend=False, reuse=kept)
    assert kept[0] is not parts and kept[0].bend is False and other.d is not None
    moved = prob.evaluate(z + first.d)
    solver._step(prob, moved, z + first.d, 1e-4, 1.0, weight=weight, reuse=kept)
    assert kept[0].ev is moved
