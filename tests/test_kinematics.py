"""Exact kinematics against Pinocchio and against finite differences in time and state.

Every quantity of ``task_kinematics`` is checked at seeded random states on rrrtt, rrrrr
and panda, in all four task spaces, with a relative error of at most 1e-6.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import derivative, random_state, rel_err

from mjplan.kinematics import task_kinematics, task_value_jacobian
from mjplan.tasks import TaskSpace as _TaskSpace
from mjplan.tasks import stereographic

TOL = 1e-6
ROBOTS = ["rrrtt", "rrrrr", "panda"]
TASKS = ["planar", "position", "pose", "axis"]
SEEDS = [0, 1, 2]


def TaskSpace(name):  # the tests build task spaces by name
    """The task space; the axis task with a tool axis and a pole in no special direction."""
    if name == "axis":
        return _TaskSpace("axis", tool_axis=(0.3, -0.2, 0.9), pole=(0.1, 0.2, -0.97))
    return _TaskSpace(name)


def _curve(state: tuple[np.ndarray, ...]):
    """The cubic joint curve through ``state``: its state at time t."""
    q, v, a, j = state

    def at(t: float) -> tuple[np.ndarray, ...]:
        return (q + v * t + a * t**2 / 2 + j * t**3 / 6, v + a * t + j * t**2 / 2, a + j * t, j)

    return at


def _pin_task_velocity(robot, task, q, qd):
    M = robot.placement(q)
    return task.jacobian(robot.frame_jacobian(q), M.rotation) @ qd


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("task_name", TASKS)
@pytest.mark.parametrize("robot_name", ROBOTS)
def test_value_and_jacobian_match_pinocchio(robots, robot_name, task_name, seed):
    robot, task = robots[robot_name], TaskSpace(task_name)
    state = random_state(robot.nq, seed)
    kin = task_kinematics(robot, task, *state)
    M = robot.placement(state[0])
    assert rel_err(kin.value[0], task.value(M)) <= 1e-12
    J_pin = task.jacobian(robot.frame_jacobian(state[0]), M.rotation)
    assert rel_err(kin.J[0, 0], J_pin) <= 1e-12
    assert rel_err(kin.xd[0, 0], J_pin @ state[1]) <= 1e-12
    # the order-0 jets the Newton iterations use give the same value and Jacobian
    value, J = task_value_jacobian(robot, task, state[0][None])
    assert rel_err(value[0], task.value(M)) <= 1e-12
    assert rel_err(J[0], J_pin) <= 1e-12


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("task_name", TASKS)
@pytest.mark.parametrize("robot_name", ROBOTS)
def test_time_derivatives_against_finite_differences(robots, robot_name, task_name, seed):
    robot, task = robots[robot_name], TaskSpace(task_name)
    state = random_state(robot.nq, seed)
    at = _curve(state)
    kin = task_kinematics(robot, task, *state, partials=False)

    def kin_at(t):
        return task_kinematics(robot, task, *at(t), partials=False)

    # x'' and x''' against derivatives of Pinocchio's task velocity J(q(t)) q'(t)
    xdd_fd = derivative(lambda t: _pin_task_velocity(robot, task, *at(t)[:2]))
    assert rel_err(kin.xd[1, 0], xdd_fd) <= TOL
    xddd_fd = derivative(
        lambda t: derivative(lambda s: _pin_task_velocity(robot, task, *at(t + s)[:2]), 1e-3), 1e-3
    )
    assert rel_err(kin.xd[2, 0], xddd_fd) <= TOL
    assert rel_err(kin.xd[2, 0], derivative(lambda t: kin_at(t).xd[1, 0])) <= TOL

    # J', J'', J''' against time derivatives of Pinocchio's Jacobian along the curve
    def J_pin(t):
        q = at(t)[0]
        return task.jacobian(robot.frame_jacobian(q), robot.placement(q).rotation)

    assert rel_err(kin.J[1, 0], derivative(J_pin)) <= TOL
    # J'' includes dJ/dq (q''): the curve has q'' != 0, so a J'' without it fails here
    assert rel_err(kin.J[2, 0], derivative(lambda t: derivative(lambda s: J_pin(t + s)))) <= TOL
    for i in (2, 3):
        assert rel_err(kin.J[i, 0], derivative(lambda t, i=i: kin_at(t).J[i - 1, 0])) <= TOL


@pytest.mark.parametrize("seed", SEEDS[:2])
@pytest.mark.parametrize("task_name", TASKS)
@pytest.mark.parametrize("robot_name", ROBOTS)
def test_partials_against_finite_differences(robots, robot_name, task_name, seed):
    robot, task = robots[robot_name], TaskSpace(task_name)
    state = random_state(robot.nq, seed)
    kin = task_kinematics(robot, task, *state)
    assert kin.partials is not None
    n = robot.nq
    for j in range(4):
        for k in range(1, 4):
            fd = np.zeros((task.m, n))
            for col in range(n):

                def f(eps, col=col, j=j, k=k):
                    s = [x.copy() for x in state]
                    s[j][col] += eps
                    return task_kinematics(robot, task, *s, partials=False).xd[k - 1, 0]

                fd[:, col] = derivative(f)
            assert rel_err(kin.partials[k - 1, j, 0], fd) <= TOL, (k, j)


@pytest.mark.parametrize("task_name", TASKS)
@pytest.mark.parametrize("robot_name", ROBOTS)
def test_the_closures_partials_are_the_kinematics_own(robots, robot_name, task_name):
    """The partials the closure's sensitivity takes (task_partials: no task value, no
    derivatives) are task_kinematics', bit for bit, on a batch of random states; the
    finite-difference test above holds those."""
    from mjplan.kinematics import task_partials

    robot, task = robots[robot_name], TaskSpace(task_name)
    states = [random_state(robot.nq, seed) for seed in range(5)]
    jets = np.stack([np.stack([s[k] for s in states]) for k in range(4)])  # (4, B, n)
    kin = task_kinematics(robot, task, *jets)
    assert kin.partials is not None
    np.testing.assert_array_equal(task_partials(robot, task, jets), kin.partials)


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("robot_name", ["rrrrr", "panda"])
def test_axis_chart_derivatives_against_finite_differences(robots, robot_name, seed):
    """The axis task's x', x'', x''' and J are derivatives of its chart coordinates.

    Independent of the jets: the chart of Pinocchio's tool axis, differenced.
    """
    robot, task = robots[robot_name], TaskSpace("axis")
    state = random_state(robot.nq, seed)
    at = _curve(state)

    def chart_at_q(q):
        M = robot.placement(q)
        n = M.rotation @ np.asarray(task.tool_axis)
        return np.concatenate([M.translation, stereographic(n, task.chart)])

    def chart(t):
        return chart_at_q(at(t)[0])

    kin = task_kinematics(robot, task, *state, partials=False)
    d1 = derivative(chart)
    d2 = derivative(lambda t: derivative(lambda s: chart(t + s), 1e-3), 1e-3)
    d3 = derivative(
        lambda t: derivative(lambda s: derivative(lambda r: chart(t + s + r), 1e-3), 1e-3),
        1e-3,
    )
    assert rel_err(kin.xd[0, 0], d1) <= TOL
    assert rel_err(kin.xd[1, 0], d2) <= TOL
    assert rel_err(kin.xd[2, 0], d3) <= 1e-5  # three nested differences: a digit less
    eye = np.eye(robot.nq)
    fd = np.stack(
        [derivative(lambda e, i=i: chart_at_q(state[0] + e * eye[i])) for i in range(robot.nq)],
        axis=1,
    )
    assert rel_err(kin.J[0, 0], fd) <= TOL


def test_jerk_identity_and_batch(robots):
    """x''' = J q''' + 2 J' q'' + J'' q', and a batch equals its states one by one."""
    robot, task = robots["panda"], TaskSpace("pose")
    states = [random_state(robot.nq, s) for s in range(5)]
    batch = task_kinematics(robot, task, *(np.stack(c) for c in zip(*states, strict=True)))
    for b, st in enumerate(states):
        one = task_kinematics(robot, task, *st)
        _, v, a, j = st
        J, J1, J2 = one.J[0, 0], one.J[1, 0], one.J[2, 0]
        assert rel_err(one.xd[2, 0], J @ j + 2 * J1 @ a + J2 @ v) <= 1e-12
        assert rel_err(batch.xd[:, b], one.xd[:, 0]) <= 1e-12
        assert rel_err(batch.partials[:, :, b], one.partials[:, :, 0]) <= 1e-12


@pytest.mark.parametrize(
    ("robot_name", "task_name", "m"), [("rrrrr", "planar", 3), ("panda", "axis", 5)]
)
def test_one_state_keeps_a_batch_axis(robots, robot_name, task_name, m):
    """The README's shapes: one state gives B = 1 (the axis value is position + unit axis)."""
    robot = robots[robot_name]
    n = robot.nq
    kin = task_kinematics(robot, TaskSpace(task_name), *random_state(n, 3))
    assert kin.value.shape == (1, 6 if task_name == "axis" else m)
    assert kin.xd.shape == (3, 1, m)
    assert kin.J.shape == (4, 1, m, n)
    assert kin.partials.shape == (3, 4, 1, m, n)


def test_shape_errors(robots):
    from mjplan.exceptions import ShapeError

    robot = robots["rrrtt"]
    z = np.zeros(5)
    with pytest.raises(ShapeError, match="shape"):
        task_kinematics(robot, TaskSpace("planar"), np.zeros(4), z, z, z)
    with pytest.raises(ShapeError, match="non-finite"):
        task_kinematics(robot, TaskSpace("planar"), z, z, z, np.full(5, np.nan))


def test_pose_values_and_errors_agree_with_pinocchio_at_every_angle():
    # the vectorized quaternion and rotation log the closure runs on, against Pinocchio's
    # conversion and the rotation vector that made each pair: near 0, 90 degrees, near pi,
    # and the diagonal rotations of pi a tool pointing down has (trace -1, no w branch)
    import pinocchio as pin

    from mjplan.tasks import quaternion_coeffs, rotation_log

    rng = np.random.default_rng(11)
    base = [pin.exp3(rng.standard_normal(3)) for _ in range(300)]
    base += [np.diag([1.0, -1.0, -1.0]), np.diag([-1.0, 1.0, -1.0]), np.diag([-1.0, -1.0, 1.0])]
    Ra = np.array(base)
    ours = quaternion_coeffs(Ra)
    np.testing.assert_allclose(ours, [pin.Quaternion(R).coeffs() for R in Ra], atol=1e-15)
    for angle in (1e-10, 1e-5, 0.3, np.pi / 2, 3.1, np.pi - 1e-7):
        W = rng.standard_normal((len(Ra), 3))
        W *= (angle / np.linalg.norm(W, axis=1))[:, None]
        Rb = np.array([pin.exp3(w) @ R for w, R in zip(W, Ra, strict=True)])
        got = rotation_log(ours, quaternion_coeffs(Rb))
        np.testing.assert_allclose(got, W, rtol=0, atol=1e-13)
        # and the task's error is this rotation vector, from unnormalized quaternions too
        task = _TaskSpace("pose")
        xa = np.concatenate([np.zeros((len(Ra), 3)), 2.0 * ours], axis=1)
        xb = np.concatenate([np.ones((len(Ra), 3)), quaternion_coeffs(Rb)], axis=1)
        e = task.error_batch(xa, xb)
        np.testing.assert_allclose(e[:, :3], 1.0)
        np.testing.assert_allclose(e[:, 3:], W, rtol=0, atol=1e-13)
        np.testing.assert_allclose(task.error(xa[7], xb[7]), e[7], rtol=0, atol=1e-15)


@pytest.mark.parametrize("task_name", TASKS)
@pytest.mark.parametrize("robot_name", ROBOTS)
def test_the_compiled_task_error_is_the_task_spaces(robots, robot_name, task_name):
    """The closure's and the nominal's compiled task error and Jacobian (one state at a time)
    against TaskSpace's batched ones, at random states and desired values up to a radian off.
    """
    from mjplan.kinematics import chain_jets, task_error_jacobian, task_kernel_args

    robot, task = robots[robot_name], TaskSpace(task_name)
    kind, chart, tool_axis = task_kernel_args(task)
    rng = np.random.default_rng(5)
    for _ in range(20):
        q = rng.uniform(-2.0, 2.0, robot.nq)
        x_desired = task.value(robot.placement(q + rng.uniform(-0.5, 0.5, robot.nq)))
        cj = chain_jets(robot, q[None, None])
        e = np.zeros(task.m)
        J = np.zeros((task.m, robot.nq))
        task_error_jacobian(
            kind, cj.R[0, 0], cj.p[0, 0], cj.Jv[0, 0], cj.Jw[0, 0], x_desired, chart, tool_axis,
            e, J,
        )  # fmt: skip
        value, J_task = task_value_jacobian(robot, task, q[None])
        np.testing.assert_allclose(e, task.error_batch(value, x_desired[None])[0], atol=1e-12)
        assert rel_err(J, J_task[0]) <= 1e-12
