"""The thesis robots' URDFs against the dissertation's closed forms (eqs 2.1.1-2.1.6, 5.0.1)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from mjplan.tasks import TaskSpace

RNG_SEEDS = range(10)


def _tool_jacobian(robot, q):
    """Jacobian in tool coordinates as the thesis writes it: rows (v_x, v_y, w_z) in LOCAL."""
    return robot.frame_jacobian(q, pin.LOCAL)[[0, 1, 5]]


def rrrtt_fk(q):
    """Eqs 2.1.1-2.1.3, returned as (x, y, theta)."""
    x1 = q[0] + q[1] + q[2]
    x2 = np.cos(q[0]) + np.cos(q[0] + q[1]) + q[3] * np.cos(x1) - q[4] * np.sin(x1)
    x3 = np.sin(q[0]) + np.sin(q[0] + q[1]) + q[3] * np.sin(x1) + q[4] * np.cos(x1)
    return np.array([x2, x3, x1])


def rrrtt_jacobian(q):
    """Eq. 2.1.6."""
    _, q2, q3, q4, q5 = q
    return np.array(
        [
            [np.sin(q3) + np.sin(q2 + q3) - q5, np.sin(q3) - q5, -q5, 1, 0],
            [np.cos(q3) + np.cos(q2 + q3) + q4, np.cos(q3) + q4, q4, 0, 1],
            [1, 1, 1, 0, 0],
        ]
    )


def rrrrr_jacobian(q):
    """Eq. 5.0.1."""
    _, q2, q3, q4, q5 = q
    s, c = np.sin, np.cos
    micro_s, micro_c = (s(q4 + q5) + s(q5)) / 5, (c(q4 + q5) + c(q5)) / 5
    return np.array(
        [
            [
                2 * (s(q2 + q3 + q4 + q5) + s(q3 + q4 + q5)) + micro_s,
                2 * s(q3 + q4 + q5) + micro_s,
                micro_s,
                s(q5) / 5,
                0,
            ],
            [
                2 * (c(q2 + q3 + q4 + q5) + c(q3 + q4 + q5)) + micro_c,
                2 * c(q3 + q4 + q5) + micro_c,
                micro_c,
                c(q5) / 5,
                0,
            ],
            [1, 1, 1, 1, 1],
        ]
    )


def _wrap(a):
    return np.arctan2(np.sin(a), np.cos(a))


@pytest.mark.parametrize("seed", RNG_SEEDS)
def test_rrrtt_forward_kinematics(rrrtt, seed):
    rng = np.random.default_rng(seed)
    q = np.concatenate([rng.uniform(-np.pi, np.pi, 3), rng.uniform(-0.5, 0.5, 2)])
    x = TaskSpace("planar").value(rrrtt.placement(q))
    ref = rrrtt_fk(q)
    np.testing.assert_allclose(x[:2], ref[:2], atol=1e-12)
    assert abs(_wrap(x[2] - ref[2])) < 1e-12


@pytest.mark.parametrize("seed", RNG_SEEDS)
def test_rrrtt_jacobian_in_tool_coordinates(rrrtt, seed):
    rng = np.random.default_rng(seed)
    q = np.concatenate([rng.uniform(-np.pi, np.pi, 3), rng.uniform(-0.5, 0.5, 2)])
    np.testing.assert_allclose(_tool_jacobian(rrrtt, q), rrrtt_jacobian(q), atol=1e-12)


@pytest.mark.parametrize("seed", RNG_SEEDS)
def test_rrrrr_jacobian_in_tool_coordinates(rrrrr, seed):
    q = np.random.default_rng(seed).uniform(-np.pi, np.pi, 5)
    np.testing.assert_allclose(_tool_jacobian(rrrrr, q), rrrrr_jacobian(q), atol=1e-12)


@pytest.mark.parametrize("name", ["rrrtt", "rrrrr"])
def test_world_planar_jacobian_is_the_rotated_tool_jacobian(robots, name):
    """mjplan's planar Jacobian (world axes) is R(theta) applied to the thesis's one."""
    robot = robots[name]
    q = np.random.default_rng(7).uniform(-1, 1, 5)
    M = robot.placement(q)
    J = TaskSpace("planar").jacobian(robot.frame_jacobian(q), M.rotation)
    ref = rrrtt_jacobian(q) if name == "rrrtt" else rrrrr_jacobian(q)
    th = np.arctan2(M.rotation[1, 0], M.rotation[0, 0])
    rot = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    np.testing.assert_allclose(J[:2], rot @ ref[:2], atol=1e-12)
    np.testing.assert_allclose(J[2], ref[2], atol=1e-12)


def test_rrrrr_link_lengths(rrrrr):
    """Macro links 2 and 2, micro links 0.2 and 0.2, last axis at the tool (zero length)."""
    x = TaskSpace("planar").value(rrrrr.placement(np.zeros(5)))
    np.testing.assert_allclose(x, [4.4, 0.0, 0.0], atol=1e-12)
    q = np.array([0.0, 0.0, 0.0, 0.0, 1.0])  # turning the last axis moves only the angle
    np.testing.assert_allclose(
        TaskSpace("planar").value(rrrrr.placement(q)), [4.4, 0, 1], atol=1e-12
    )
