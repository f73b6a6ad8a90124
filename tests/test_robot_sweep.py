"""Every robot of example-robot-data loads and matches Pinocchio, or is refused for a reason.

The sweep (``robot_sweep``, shared with ``tools/sweep_robots.py``) covers each distinct
chain to a leaf link of every URDF of the wheel; the named robots below are those the
issues and the README name.
"""

from __future__ import annotations

import re

import numpy as np
import pinocchio as pin
import pytest
import robot_sweep
from conftest import ROOT

from mjplan.robot import EXAMPLE_ROBOTS, Robot, frame_index

FILES = robot_sweep.urdf_files()


@pytest.mark.parametrize(
    "urdf", FILES, ids=[str(f.relative_to(robot_sweep.robots_dir())) for f in FILES]
)
def test_every_chain_loads_and_matches_pinocchio_or_is_refused_for_a_known_reason(urdf):
    for case in robot_sweep.cases_of(urdf):
        outcome = robot_sweep.run_case(case)  # any other exception than MjplanError fails
        if outcome.reason is not None:
            assert outcome.reason in robot_sweep.REASONS, f"{case.label}: {outcome.reason}"
            continue
        worst = max(outcome.errors.values())
        assert worst <= robot_sweep.TOL, f"{case.label}: {outcome.errors}"


def test_the_wheel_has_robots_to_sweep():
    assert len(FILES) >= 60  # example-robot-data 6.0.0 ships 69 URDF files


def _check(robot: Robot, seed: int = 0) -> None:
    errors = robot_sweep.compare_with_pinocchio(robot, np.random.default_rng(seed))
    assert max(errors.values()) <= robot_sweep.TOL, errors


def test_readme_lists_the_curated_robots_and_each_loads():
    text = (ROOT / "README.md").read_text()
    section = text[text.index("### Robots") : text.index("The planning chain is")]
    rows = re.findall(r"^\| `(\w+)` \| `([^`]+)` \| `([^`]+)`", section, re.M)
    assert {name: (urdf, tool) for name, urdf, tool in rows} == EXAMPLE_ROBOTS
    for name, _, tool in rows:
        robot = Robot.from_example(name)
        assert robot.tool_frame == tool
        _check(robot)


def _frame_type(robot: Robot) -> pin.FrameType:
    return robot.model.frames[robot.tool_frame_id].type


def test_so100_tool_is_the_gripper_link_not_its_jaw_joint():
    robot = Robot.from_example("so100")
    assert robot.tool_frame == "gripper" and _frame_type(robot) == pin.FrameType.BODY
    # the jaw joint, also called "gripper", is locked off the chain
    assert robot.joint_names == [
        "shoulder_pan",
        "shoulder_lift",
        "elbow_flex",
        "wrist_flex",
        "wrist_roll",
    ]
    _check(robot)
    with_jaw = Robot.from_example("so100", "jaw")
    assert with_jaw.joint_names[-1] == "gripper"
    _check(with_jaw)


def test_kinova_plans_its_continuous_joints():
    robot = Robot.from_example("kinova")
    assert robot.continuous == (True, False, False, True, False, True)
    assert np.all(np.isinf(robot.lower[[0, 3, 5]])) and np.all(np.isinf(robot.upper[[0, 3, 5]]))
    assert np.all(np.isfinite(robot.lower[[1, 2, 4]]))
    np.testing.assert_allclose(robot.velocity_limit, [0.6283185307] * 3 + [0.837758041] * 3)
    _check(robot)


def test_anymal_c_leg_loads_though_its_joints_share_names_with_links():
    urdf = robot_sweep.robots_dir() / "anymal_c_simple_description/urdf/anymal.urdf"
    leg = Robot.from_urdf(urdf, "LF_FOOT")
    assert leg.joint_names == ["LF_HAA", "LF_HFE", "LF_KFE"]
    _check(leg)
    # the link LF_KFE, not the joint of that name, and only the joints that move it
    shank = Robot.from_urdf(urdf, "LF_KFE")
    assert _frame_type(shank) == pin.FrameType.BODY
    assert shank.joint_names == ["LF_HAA", "LF_HFE"]
    _check(shank)


def test_centauro_arm_loads_with_its_wheels_locked():
    urdf = robot_sweep.robots_dir() / "centauro_description/urdf/centauro.urdf"
    arm = Robot.from_urdf(urdf, "arm1_8")
    assert arm.joint_names == ["torso_yaw"] + [f"j_arm1_{i}" for i in range(1, 7)]
    assert "j_wheel_1" in [arm.full_model.names[i] for i in range(1, arm.full_model.njoints)]
    _check(arm)


@pytest.mark.parametrize("urdf", ["z1_description/urdf/z1.urdf", "b1_description/urdf/b1-z1.urdf"])
def test_z1_gripper_mount_is_the_tool(urdf):
    robot = Robot.from_urdf(robot_sweep.robots_dir() / urdf, "gripperStator")
    assert robot.joint_names[-6:] == [f"joint{i}" for i in range(1, 7)]
    _check(robot)
    # 5.1 cm along joint 6's x axis beyond its origin (link06)
    full = robot.full_model
    data = full.createData()
    pin.forwardKinematics(full, data, pin.neutral(full))
    mount = pin.updateFramePlacement(full, data, frame_index(full, "gripperStator"))
    link06 = pin.updateFramePlacement(full, data, frame_index(full, "link06"))
    np.testing.assert_allclose(link06.actInv(mount).translation, [0.051, 0, 0], atol=1e-12)
