"""Loading robots: URDF files, example-robot-data names, sub-chains, and every bad input."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from conftest import URDF

from mjplan.exceptions import (
    ChainError,
    FrameNotFoundError,
    MjplanError,
    TaskSpaceError,
    UnknownRobotError,
    UnsupportedJointError,
    UrdfNotFoundError,
    UrdfParseError,
    UrdfStructureError,
)
from mjplan.robot import Robot, example_robot_names
from mjplan.tasks import TaskSpace, task_space

RRRTT = (URDF / "rrrtt.urdf").read_text()


def _write(tmp_path, text, name="robot.urdf"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_thesis_robots_joint_names_and_limits(rrrtt, rrrrr):
    assert rrrtt.joint_names == [f"joint{i}" for i in range(1, 6)]
    assert [j.kind for j in rrrtt.chain] == ["revolute"] * 3 + ["prismatic"] * 2
    assert [j.kind for j in rrrrr.chain] == ["revolute"] * 5
    np.testing.assert_allclose(rrrtt.upper[3:], [3.0, 3.0])
    assert np.all(rrrtt.lower < rrrtt.upper)
    assert rrrtt.tool_frame == "tool"


def test_example_robot_by_name(panda):
    assert panda.nq == 7
    assert panda.joint_names == [f"panda_joint{i}" for i in range(1, 8)]
    # the fingers do not move the hand: they are locked out of the chain
    assert "panda_finger_joint1" not in panda.joint_names
    assert panda.lower[3] < panda.upper[3] < 0.0  # the panda's elbow range is negative


def test_xarm7_and_ur5_load():
    assert Robot.from_example("xarm7").nq == 7
    assert Robot.from_example("ur5").nq == 6


def test_sub_chain_locks_other_joints(panda):
    sub = Robot.from_example(
        "panda",
        joints=["panda_joint2", "panda_joint4", "panda_joint6"],
        q_locked={
            "panda_joint1": 0.3,
            "panda_joint3": 0.0,
            "panda_joint5": 0.0,
            "panda_joint7": 0.0,
        },
    )
    assert sub.joint_names == ["panda_joint2", "panda_joint4", "panda_joint6"]
    q_full = np.array([0.3, 0.1, 0.0, -1.2, 0.0, 1.0, 0.0])
    M_full = panda.placement(q_full)
    M_sub = sub.placement(q_full[[1, 3, 5]])
    np.testing.assert_allclose(M_sub.homogeneous, M_full.homogeneous, atol=1e-12)


# --------------------------------------------------------------------------- bad input
def test_missing_file(tmp_path):
    with pytest.raises(UrdfNotFoundError, match="does not exist"):
        Robot.from_urdf(tmp_path / "nope.urdf", "tool")


def test_malformed_xml(tmp_path):
    path = _write(tmp_path, RRRTT.replace("</robot>", ""))
    with pytest.raises(UrdfParseError, match="not well-formed XML"):
        Robot.from_urdf(path, "tool")


def test_not_a_robot_document(tmp_path):
    with pytest.raises(UrdfParseError, match="root is <robot>"):
        Robot.from_urdf(_write(tmp_path, "<sdf/>"), "tool")


def test_link_named_twice(tmp_path):
    path = _write(tmp_path, RRRTT.replace('<link name="link4">', '<link name="link3">'))
    with pytest.raises(
        UrdfStructureError, match=r"link name\(s\) \['link3'\] appear more than once"
    ):
        Robot.from_urdf(path, "tool")


def test_joint_named_twice(tmp_path):
    path = _write(tmp_path, RRRTT.replace('<joint name="joint5"', '<joint name="joint4"'))
    with pytest.raises(UrdfStructureError, match=r"joint name\(s\) \['joint4'\]"):
        Robot.from_urdf(path, "tool")


def test_two_root_links(tmp_path):
    path = _write(tmp_path, RRRTT.replace("</robot>", '  <link name="floating_extra"/>\n</robot>'))
    with pytest.raises(UrdfStructureError, match="2 root links"):
        Robot.from_urdf(path, "tool")


def test_missing_limits(tmp_path):
    limit = '<limit lower="-3.0" upper="3.0" effort="20" velocity="5"/>'
    text = RRRTT.replace(
        f'{limit}\n  </joint>\n  <joint name="joint5"', '</joint>\n  <joint name="joint5"'
    )
    assert text != RRRTT
    with pytest.raises(UrdfStructureError, match="prismatic joint 'joint4' has no <limit>"):
        Robot.from_urdf(_write(tmp_path, text), "tool")


def test_lower_not_below_upper(tmp_path):
    text = RRRTT.replace('lower="-3.0" upper="3.0"', 'lower="0.5" upper="0.5"', 1)
    with pytest.raises(UrdfStructureError, match=r"lower=0\.5 >= upper=0\.5"):
        Robot.from_urdf(_write(tmp_path, text), "tool")


@pytest.mark.parametrize("axis", ["0 0 0", "0 nan 1", "1 0"])
def test_bad_axis(tmp_path, axis):
    text = RRRTT.replace('<axis xyz="1 0 0"/>', f'<axis xyz="{axis}"/>', 1)
    with pytest.raises(UrdfStructureError, match=r"joint 'joint4' has (a zero )?axis"):
        Robot.from_urdf(_write(tmp_path, text), "tool")


def test_unknown_tool_frame(rrrtt):
    with pytest.raises(FrameNotFoundError, match=r"'wrist' is not a frame.*'link3'"):
        Robot.from_urdf(rrrtt.urdf_path, "wrist")


def test_sub_chain_that_does_not_reach_the_tool():
    with pytest.raises(ChainError, match=r"\['panda_finger_joint1'\] do not move tool frame"):
        Robot.from_example("panda", joints=["panda_joint1", "panda_finger_joint1"])
    with pytest.raises(ChainError, match="'elbow' is not a joint"):
        Robot.from_example("panda", joints=["elbow"])


def test_unknown_example_robot():
    with pytest.raises(UnknownRobotError, match=r"'pandaa' is not an example-robot-data.*'panda'"):
        Robot.from_example("pandaa")
    assert "xarm7" in example_robot_names()


def test_continuous_joint_is_refused(tmp_path):
    text = RRRTT.replace(
        '<joint name="joint1" type="revolute">', '<joint name="joint1" type="continuous">'
    )
    with pytest.raises(UnsupportedJointError, match="joint 'joint1' is a continuous joint"):
        Robot.from_urdf(_write(tmp_path, text), "tool")
    # locked out of the chain it is fine
    robot = Robot.from_urdf(
        _write(tmp_path, text), "tool", joints=[f"joint{i}" for i in range(2, 6)]
    )
    assert robot.nq == 4


def test_mimic_joint_is_refused(tmp_path):
    text = RRRTT.replace(
        '<joint name="joint5" type="prismatic">',
        '<joint name="joint5" type="prismatic">\n    <mimic joint="joint4"/>',
    )
    with pytest.raises(UnsupportedJointError, match="'joint5' mimics 'joint4'"):
        Robot.from_urdf(_write(tmp_path, text), "tool")


def test_unknown_task_space():
    with pytest.raises(TaskSpaceError, match=r"unknown task space 'orientation'.*'pose'"):
        task_space("orientation")
    with pytest.raises(TaskSpaceError):
        TaskSpace("joint")  # type: ignore[arg-type]


def test_redundancy(rrrtt, panda):
    assert TaskSpace("planar").require_redundancy(rrrtt.nq) == 2
    assert TaskSpace("pose").require_redundancy(panda.nq) == 1
    with pytest.raises(TaskSpaceError, match="r = -1"):
        TaskSpace("pose").require_redundancy(rrrtt.nq)


def test_every_error_is_an_mjplan_error():
    for cls in (UrdfNotFoundError, UrdfParseError, ChainError, TaskSpaceError, UnknownRobotError):
        assert issubclass(cls, MjplanError)


def test_import_does_not_load_viewers():
    code = (
        "import sys, mjplan; "
        "print(any(m.split('.')[0] in ('meshcat', 'matplotlib') for m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
