"""Bounded inverse kinematics: the start pose and the reachability check."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import URDF

from mjplan.ik import random_configurations, reach, start_pose
from mjplan.robot import Robot
from mjplan.tasks import TaskSpace

PLANAR, POSE = TaskSpace("planar"), TaskSpace("pose")


@pytest.fixture(scope="module")
def planar6() -> Robot:
    return Robot.from_urdf(URDF / "planar6.urdf", "tool")


@pytest.fixture(scope="module")
def gantry() -> Robot:
    return Robot.from_urdf(URDF / "gantry_arm.urdf", "tool")


def _fk_error(robot: Robot, task: TaskSpace, q: np.ndarray, x: np.ndarray) -> float:
    return float(np.linalg.norm(task.error(task.value(robot.placement(q)), x)))


@pytest.mark.parametrize("name", ["rrrrr", "planar6", "gantry_arm", "panda"])
def test_every_point_reached_inside_the_limits_is_found(name, rrrrr, planar6, gantry, panda):
    # points made by forward kinematics of configurations inside the limits are reachable
    # by construction: the solver must find each, inside the limits, from the stroke middle
    robot = {"rrrrr": rrrrr, "planar6": planar6, "gantry_arm": gantry, "panda": panda}[name]
    task = PLANAR if name in ("rrrrr", "planar6") else POSE
    lo, hi = robot.lower, robot.upper
    centre = 0.5 * (lo + hi)
    rng = np.random.default_rng(3)
    for q_true in random_configurations(lo, hi, 6, rng):
        x = task.value(robot.placement(q_true))
        res = reach(robot, task, x, lo, hi, [centre], rng=rng)
        assert res.reached and res.residual <= 1e-10
        assert np.all(res.q >= lo) and np.all(res.q <= hi)
        assert _fk_error(robot, task, res.q, x) <= 1e-10  # independent of the solver's own


def test_a_point_out_of_reach_is_refused_with_its_residual(rrrrr):
    lo, hi = rrrrr.lower, rrrrr.upper
    res = reach(rrrrr, PLANAR, [5.0, 0.0, 0.0], lo, hi, [np.zeros(5)], random_starts=4)
    # 2 + 2 + 0.2 + 0.2 m of links: 0.6 m short
    assert not res.reached
    assert res.residual == pytest.approx(0.6, abs=1e-6)


def test_a_joint_held_at_its_limit_lets_the_others_reach(rrrtt):
    # with joint4 confined to [0, 0.05], the old clip-and-project check pushed it back out
    # at every round; the bounded steps leave it at its bound and move the others
    lo, hi = rrrtt.lower.copy(), rrrtt.upper.copy()
    lo[3], hi[3] = 0.0, 0.05
    x = np.array([1.2, 0.7, 0.3])
    res = reach(rrrtt, PLANAR, x, lo, hi, [np.array([0.0, 0.0, 0.0, 1.0, 0.0])])
    assert res.reached and lo[3] <= res.q[3] <= hi[3]


def test_start_prefers_the_middle_of_the_strokes(planar6):
    lo, hi = planar6.lower, planar6.upper
    centre, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
    w = 1 / half**2
    x = np.array([1.2, 0.3, 0.2])
    rng = np.random.default_rng(0)
    best = start_pose(planar6, PLANAR, x, lo, hi, centre, w, rng=rng)
    assert best.reached
    dist = float(np.sum(w * (best.q - centre) ** 2))
    # no other reached pose (from many random starts) is nearer the middle
    for q0 in random_configurations(lo, hi, 12, rng):
        other = reach(planar6, PLANAR, x, lo, hi, [q0], random_starts=0)
        if other.reached:
            assert dist <= float(np.sum(w * (other.q - centre) ** 2)) + 1e-9


def test_a_revolute_joint_takes_the_turn_nearest_the_preference(rrrrr):
    lo, hi = rrrrr.lower, rrrrr.upper
    seed = np.array([-1.35, 2.11, -0.1, 0.0, -0.6])
    x = PLANAR.value(rrrrr.placement(seed))
    for turns in (0, 1, -1):  # the same tool pose, a preference a whole turn apart
        pref = seed + np.array([0.0, 0.0, 2 * np.pi * turns + 0.05, 0.0, 0.0])
        res = start_pose(rrrrr, PLANAR, x, lo, hi, pref, np.ones(5), polish_starts=1)
        assert res.reached
        assert abs(res.q[2] - pref[2]) < np.pi
        assert np.all(res.q >= lo) and np.all(res.q <= hi)


def test_the_turn_is_chosen_inside_the_limits(rrrrr):
    from mjplan.ik import _nearest_turn

    lo, hi = rrrrr.lower.copy(), rrrrr.upper.copy()
    q = np.array([0.2, 0.3, -0.1 + 2 * np.pi, 0.1, 0.0])
    out = _nearest_turn(rrrrr, q, np.zeros(5), lo, hi)
    np.testing.assert_allclose(out, [0.2, 0.3, -0.1, 0.1, 0.0], atol=1e-12)
    # the preferred turn is outside the joint's limits: the nearest turn inside is taken
    hi[2] = 0.5
    lo[2] = -8.0
    out = _nearest_turn(rrrrr, q, np.array([0, 0, 5.0, 0, 0]), lo, hi)
    assert out[2] == pytest.approx(-0.1)
    # the tool does not move
    x = PLANAR.value(rrrrr.placement(q))
    assert _fk_error(rrrrr, PLANAR, out, x) < 1e-12


def test_dense_to_csc_is_scipys_csc_and_its_upper_triangle():
    """The QPs' matrices written directly equal scipy's conversions, array for array."""
    from scipy import sparse

    from mjplan.qp import dense_to_csc, solve_qp

    rng = np.random.default_rng(0)
    for _ in range(100):
        m, n = rng.integers(0, 12, size=2)
        M = rng.normal(size=(m, n)) * (rng.random((m, n)) < 0.4)
        pairs = [(dense_to_csc(M), sparse.csc_matrix(M))]
        if m == n:
            pairs.append(
                (dense_to_csc(np.triu(M)), sparse.triu(sparse.csc_matrix(M), format="csc"))
            )
        for ours, scipys in pairs:
            assert ours.shape == scipys.shape
            for a, b in ((ours.indptr, scipys.indptr), (ours.indices, scipys.indices)):
                np.testing.assert_array_equal(a, b)
            np.testing.assert_array_equal(ours.data, scipys.data)
    # and Clarabel solves with them: a box QP whose minimizer is known
    x = solve_qp(
        np.diag([2.0, 4.0, 0.0]) + 1e-9, [-2.0, 4.0, 1.0], lower=[-1, -0.5, -1], upper=[2, 1, 3]
    )
    assert x is not None
    np.testing.assert_allclose(x, [1.0, -0.5, -1.0], atol=1e-6)


def test_a_start_at_a_singular_pose_is_found_without_a_linear_algebra_error(rrrrr):
    """The preference SQP's closed-form step meets a singular J W J^T there.

    The first via point of the stretched-out arm is reachable only at the singular pose
    (every link along the line), where the weighted Gram matrix of the task Jacobian loses
    rank: the step is then the least-squares one, and the pose is found on the task.
    """
    q0 = np.zeros(rrrrr.nq)
    x = PLANAR.value(rrrrr.placement(q0))
    lo, hi = rrrrr.lower, rrrrr.upper
    centre = 0.5 * (lo + hi)
    best = start_pose(rrrrr, PLANAR, x, lo, hi, centre, np.ones(rrrrr.nq), [q0])
    assert best.reached
    assert np.linalg.norm(PLANAR.error(PLANAR.value(rrrrr.placement(best.q)), x)) < 1e-9


def test_a_singular_via_point_is_reached_from_the_middle_of_the_strokes():
    """talos's left arm, axis task, the via point with the elbow at full stretch (the task
    Jacobian's smallest singular value there is 1e-4; from a sweep on robots nobody here
    designed). Every start ran out of iterations on the slow, damped approach; the best
    stopped at 6.5e-7 and the path was refused unless planner.seed was given."""
    robot = Robot.from_example("talos_left_arm", "wrist_left_ft_tool_link")
    task = TaskSpace("axis", tool_axis=(1.0, 0.0, 0.0))
    x = np.array([0.323415, 0.333306, -0.31352, 0.362358, -0.446843, 0.817941])
    res = reach(robot, task, x, robot.lower, robot.upper, [(robot.lower + robot.upper) / 2])
    assert res.reached and res.residual <= 1e-10
    # the config's axis is given to 6 digits: the task takes it as a unit vector
    assert _fk_error(robot, task, res.q, task.check_value(x, "x")) < 1e-9
    assert np.all(res.q >= robot.lower) and np.all(res.q <= robot.upper)


def _tilted_rrrtt(tmp_path, roll: float):
    """RRRTT (a robot in its x-y plane) mounted rolled by ``roll`` about the world x axis."""
    text = (URDF / "rrrtt.urdf").read_text()
    head = '<robot name="rrrtt">'
    mount = (
        '<link name="world"/><joint name="mount" type="fixed"><parent link="world"/>'
        f'<child link="base_link"/><origin rpy="{roll!r} 0 0"/></joint>'
    )
    path = tmp_path / "tilted.urdf"
    path.write_text(text.replace(head, head + mount, 1))
    return Robot.from_urdf(path, "tool")


def test_a_task_direction_no_pose_moves_along_is_refused_and_named(tmp_path):
    from mjplan.exceptions import TaskSpaceError
    from mjplan.ik import require_task_rank
    from mjplan.limits import JointLimits

    flat = Robot.from_urdf(URDF / "rrrtt.urdf", "tool")
    lim = JointLimits.of_robot(flat)
    require_task_rank(flat, TaskSpace("planar"), lim.lower, lim.upper)  # its own task: passes
    with pytest.raises(TaskSpaceError, match=r"along z of the position task space .* rank 2 of 3"):
        require_task_rank(flat, TaskSpace("position"), lim.lower, lim.upper)
    # rolled about x, the plane's normal is (0, -sin, cos): no single row is zero
    roll = 0.5
    tilted = _tilted_rrrtt(tmp_path, roll)
    with pytest.raises(TaskSpaceError) as info:
        require_task_rank(tilted, TaskSpace("position"), lim.lower, lim.upper)
    assert f"along {-np.tan(roll):.3g} y + z of the position" in str(info.value)


def test_a_robot_singular_only_somewhere_keeps_its_task_spaces(panda, rrrrr):
    from mjplan.ik import require_task_rank
    from mjplan.limits import JointLimits

    # panda is singular on a set of measure zero (wrist aligned, arm stretched), RRRRR at
    # its stretched elbow: random poses find the full rank
    for robot, tasks in ((panda, ("position", "pose", "axis")), (rrrrr, ("planar",))):
        lim = JointLimits.of_robot(robot)
        for name in tasks:
            require_task_rank(robot, TaskSpace(name), lim.lower, lim.upper)
