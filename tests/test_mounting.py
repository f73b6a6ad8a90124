"""Robots on robots: an arm mounted on a built-in stage or a URDF carrier by Pinocchio."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from conftest import URDF, rel_err

from mjplan.exceptions import ChainError, ShapeError
from mjplan.kinematics import task_kinematics
from mjplan.mounting import Stage, mounted
from mjplan.robot import Robot, example_urdf, frame_index
from mjplan.tasks import TaskSpace


@pytest.fixture(scope="module")
def ur5_on_stage() -> Robot:
    arm, _, share = example_urdf("ur5")
    stage = Stage(("x", "y", "z"), (0.0, -0.4, -0.3), (1.2, 0.4, 0.3), (0.5, 0.5, 0.3))
    return mounted(
        arm, stage, tool_frame="tool0", xyz=(0.0, 0.0, 1.5), rpy=(np.pi, 0.0, 0.0),
        arm_package_dirs=(share,),
    )  # fmt: skip


def test_the_arm_rides_on_the_stage(ur5_on_stage):
    robot = ur5_on_stage
    arm = Robot.from_example("ur5")
    assert robot.joint_names[:3] == ["stage_x", "stage_y", "stage_z"]
    assert robot.joint_names[3:] == arm.joint_names
    np.testing.assert_allclose(robot.lower[:3], [0.0, -0.4, -0.3])
    np.testing.assert_allclose(robot.velocity_limit[:3], [0.5, 0.5, 0.3])
    rng = np.random.default_rng(0)
    base = pin.SE3(pin.rpy.rpyToMatrix(np.pi, 0.0, 0.0), np.array([0.0, 0.0, 1.5]))
    for _ in range(5):
        s, q = rng.uniform(-0.3, 0.3, 3), rng.uniform(-2, 2, 6)
        M = robot.placement(np.concatenate([s, q]))
        expect = pin.SE3(np.eye(3), s) * base * arm.placement(q)
        np.testing.assert_allclose(M.homogeneous, expect.homogeneous, atol=1e-12)


def test_mounted_kinematics_match_pinocchio(ur5_on_stage):
    robot, task = ur5_on_stage, TaskSpace("pose")
    rng = np.random.default_rng(1)
    for _ in range(3):
        q, v, a, j = (rng.uniform(-1, 1, robot.nq) for _ in range(4))
        kin = task_kinematics(robot, task, q, v, a, j, partials=False)
        M = robot.placement(q)
        assert rel_err(kin.J[0, 0], task.jacobian(robot.frame_jacobian(q), M.rotation)) < 1e-12
        pin.computeJointJacobiansTimeVariation(robot.model, robot.data, q, v)
        dJ = pin.getFrameJacobianTimeVariation(
            robot.model, robot.data, robot.tool_frame_id, pin.LOCAL_WORLD_ALIGNED
        )
        assert rel_err(kin.J[1, 0], dJ) < 1e-9


def test_a_urdf_carrier_and_shared_names(tmp_path):
    # planar6's links are named link1..link6 like rrrtt's; frames are renamed, joints refused
    with pytest.raises(ChainError, match=r"both have joints named \['joint1'"):
        mounted(URDF / "rrrtt.urdf", URDF / "planar6.urdf", tool_frame="tool", frame="tool")
    arm, _, share = example_urdf("ur5")
    robot = mounted(arm, URDF / "planar6.urdf", tool_frame="tool0", frame="tool",
                    arm_package_dirs=(share,))  # fmt: skip
    assert robot.nq == 12 and robot.joint_names[:6] == [f"joint{i}" for i in range(1, 7)]
    with pytest.raises(ChainError, match="name the frame"):
        mounted(arm, URDF / "planar6.urdf", tool_frame="tool0")


def test_an_arm_with_a_link_and_a_joint_of_one_name_mounts(tmp_path):
    """anymal's LF_HAA is a link and a joint: Pinocchio's appendModel raised "Several
    frames match the filter" when such an arm was mounted (on a stage or a URDF carrier)."""
    text = (URDF / "rrrtt.urdf").read_text().replace('"link2"', '"joint2"')
    arm = tmp_path / "shared.urdf"
    arm.write_text(text)
    alone = Robot.from_urdf(arm, "tool")
    kinds = {str(f.type) for f in alone.model.frames if f.name.startswith("joint2")}
    assert len(kinds) == 2  # a body and a joint frame named joint2 (the other "joint2[...]")
    stage = Stage(("z",), (-0.5,), (0.5,), (0.3,))
    robot = mounted(arm, stage, tool_frame="tool", xyz=(0.1, 0.2, 0.3), rpy=(0.0, 0.0, 0.4))
    assert robot.joint_names == ["stage_z", *alone.joint_names]
    base = pin.SE3(pin.rpy.rpyToMatrix(0.0, 0.0, 0.4), np.array([0.1, 0.2, 0.3]))
    rng = np.random.default_rng(2)
    for _ in range(5):
        s, q = rng.uniform(-0.4, 0.4, 1), rng.uniform(-1, 1, alone.nq)
        expect = pin.SE3(np.eye(3), np.array([0.0, 0.0, s[0]])) * base * alone.placement(q)
        got = robot.placement(np.concatenate([s, q]))
        np.testing.assert_allclose(got.homogeneous, expect.homogeneous, atol=1e-12)
    # the replay's geometry composes too, each of the arm's visuals on its own link
    names = [g.name for g in robot.geometry(pin.GeometryType.VISUAL).geometryObjects]
    own = [g.name for g in alone.geometry(pin.GeometryType.VISUAL).geometryObjects]
    assert set(own) <= set(names) and len(names) == len(set(names))
    # a link so named is still found as the mount frame of a URDF carrier
    ur5, _, share = example_urdf("ur5")
    carried = mounted(ur5, arm, tool_frame="tool0", frame="joint2", arm_package_dirs=(share,))
    assert carried.joint_names[:2] == ["joint1", "joint2"] and carried.nq == 8
    arm5 = Robot.from_example("ur5")
    q = rng.uniform(-1, 1, 8)
    link2 = frame_index(alone.model, "joint2")  # the link's frame, which the mount names
    assert alone.model.frames[link2].type == pin.FrameType.BODY
    data = alone.model.createData()
    pin.framesForwardKinematics(alone.model, data, np.concatenate([q[:2], np.zeros(3)]))
    expect = data.oMf[link2] * arm5.placement(q[2:])
    np.testing.assert_allclose(carried.placement(q).homogeneous, expect.homogeneous, atol=1e-12)


def test_stage_settings_are_checked():
    with pytest.raises(ShapeError, match=r"axes \['x', 'x'\] must be distinct"):
        Stage(("x", "x"), (0.0, 0.0), (1.0, 1.0), (1.0, 1.0))
    with pytest.raises(ShapeError, match=r"stroke \[1.0, 0.0\] needs lower < upper"):
        Stage(("y",), (1.0,), (0.0,), (1.0,))
    with pytest.raises(ShapeError, match=r"velocity 0.0 must be > 0"):
        Stage(("z",), (0.0,), (1.0,), (0.0,))


def test_the_digest_covers_both_parts(ur5_on_stage, tmp_path):
    arm, _, share = example_urdf("ur5")
    other = mounted(
        arm, Stage(("x", "y", "z"), (0.0, -0.4, -0.3), (1.2, 0.4, 0.25), (0.5, 0.5, 0.3)),
        tool_frame="tool0", arm_package_dirs=(share,),
    )  # fmt: skip
    assert ur5_on_stage.digest() != other.digest()  # a stroke changed
    assert len(ur5_on_stage.geometry(pin.GeometryType.VISUAL).geometryObjects) > 3
