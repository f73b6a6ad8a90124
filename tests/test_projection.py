"""The weighted pseudo-inverse and the Newton projection onto a task value (Algorithm 3.3)."""

from __future__ import annotations

import numpy as np
import pytest

from mjplan.exceptions import ConvergenceError, ShapeError
from mjplan.projection import project_to_task, weight_factor, weighted_pinv
from mjplan.tasks import TaskSpace

Q_THESIS = np.array([100.0, 100.0, 1.0, 1.0, 1.0])


def test_weighted_pinv_is_the_weighted_least_norm_inverse():
    rng = np.random.default_rng(3)
    J = rng.normal(size=(3, 5))
    Qm = np.diag(Q_THESIS)
    P = weighted_pinv(J, weight_factor(Q_THESIS, 5))
    closed = np.linalg.inv(Qm) @ J.T @ np.linalg.inv(J @ np.linalg.inv(Qm) @ J.T)
    np.testing.assert_allclose(P, closed, atol=1e-12)
    np.testing.assert_allclose(J @ P, np.eye(3), atol=1e-12)
    # any other solution of J dq = e has a larger Q-norm
    e = rng.normal(size=3)
    dq = P @ e
    null = np.linalg.svd(J)[2][3:].T
    for _ in range(20):
        other = dq + null @ rng.normal(size=2)
        assert other @ Qm @ other >= dq @ Qm @ dq - 1e-12


def test_weight_factor_checks():
    with pytest.raises(ShapeError, match="> 0"):
        weight_factor([1.0, -1.0, 1.0], 3)
    with pytest.raises(ShapeError, match="must be"):
        weight_factor([1.0, 1.0], 3)
    L = weight_factor([[2.0, 0.5], [0.5, 1.0]], 2)
    np.testing.assert_allclose(L @ L.T, [[2.0, 0.5], [0.5, 1.0]])


@pytest.mark.parametrize(
    ("name", "task_name"),
    [("rrrtt", "planar"), ("rrrrr", "planar"), ("panda", "pose"), ("panda", "position")],
)
def test_projection_reaches_the_target(robots, name, task_name):
    robot, task = robots[name], TaskSpace(task_name)
    rng = np.random.default_rng(11)
    q_true = rng.uniform(-0.8, 0.8, robot.nq)
    if name == "panda":
        q_true[3] = -1.5
    target = task.value(robot.placement(q_true))
    seed = q_true + rng.normal(scale=0.1, size=robot.nq)
    res = project_to_task(robot, task, seed, target, Q=None if name == "panda" else Q_THESIS)
    assert res.residual <= 1e-12
    assert np.linalg.norm(task.error(task.value(robot.placement(res.q)), target)) <= 1e-12
    assert res.iterations >= 1


def test_projection_failure_names_target_and_residual(rrrrr):
    task = TaskSpace("planar")
    with pytest.raises(ConvergenceError, match=r"\[10\.0, 0\.0, 0\.0\].*residual") as info:
        project_to_task(rrrrr, task, np.full(5, 0.3), [10.0, 0.0, 0.0], max_iter=30)
    assert info.value.residual > 5.0


def test_pose_error_uses_the_log_map():
    task = TaskSpace("pose")
    a = np.array([0, 0, 0, 0, 0, 0, 1.0])
    angle = 0.3
    b = np.array([1, 2, 3, 0, 0, np.sin(angle / 2), np.cos(angle / 2)])
    np.testing.assert_allclose(task.error(a, b), [1, 2, 3, 0, 0, angle], atol=1e-12)
    np.testing.assert_allclose(task.error(b, b), np.zeros(6), atol=1e-12)
