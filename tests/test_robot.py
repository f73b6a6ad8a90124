"""Loading robots: URDF files, example-robot-data names, sub-chains, and every bad input."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pinocchio as pin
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
from mjplan.robot import Robot, example_robot_names, frame_index
from mjplan.tasks import TaskSpace, task_space
from mjplan.urdf_checks import yourdfpy_errors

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


def test_an_example_robot_named_by_its_file_finds_its_meshes():
    """package://example-robot-data/... resolves from the URDF's own folders, here ur5's
    file given by its path with no package dirs (romeo's, so given, could not be
    replayed)."""
    from mjplan.robot import example_urdf

    path, tool, share = example_urdf("ur5")
    by_path = Robot.from_urdf(path, str(tool))
    by_name = Robot.from_example("ur5")
    assert by_path.package_dirs == ()
    visual = by_path.geometry(pin.GeometryType.VISUAL)
    meshes = [g.meshPath for g in visual.geometryObjects]
    assert meshes == [g.meshPath for g in by_name.geometry(pin.GeometryType.VISUAL).geometryObjects]
    assert len(meshes) > 3 and all(m.startswith(str(share)) for m in meshes)


def _ur5_base_mesh(into):
    """Copy ur5's base mesh (example-robot-data) to the file ``into``."""
    import shutil

    from mjplan.robot import example_urdf

    _, _, share = example_urdf("ur5")
    mesh = share / "example-robot-data/robots/ur_description/meshes/ur5/visual/base.dae"
    into.parent.mkdir(parents=True, exist_ok=True)
    shutil.copy(mesh, into)


def _rrrtt_with_mesh(path, filename: str) -> None:
    """Write rrrtt.urdf to ``path`` with a visual mesh ``filename`` on link1."""
    text = (URDF / "rrrtt.urdf").read_text()
    at = text.index(">", text.index('<link name="link1"')) + 1
    mesh = f'<visual><geometry><mesh filename="{filename}"/></geometry></visual>'
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text[:at] + mesh + text[at:])


def test_a_mesh_given_relative_to_the_urdf_is_found_from_another_folder(tmp_path, monkeypatch):
    """A mesh filename relative to the URDF resolves in the URDF's folder, whatever the
    current folder (it could not be replayed: "Mesh meshes/base.dae could not be found")."""
    _ur5_base_mesh(tmp_path / "robot" / "meshes" / "base.dae")
    path = tmp_path / "robot" / "r.urdf"
    _rrrtt_with_mesh(path, "meshes/base.dae")
    (tmp_path / "elsewhere").mkdir()
    monkeypatch.chdir(tmp_path / "elsewhere")
    visual = Robot.from_urdf(path, "tool").geometry(pin.GeometryType.VISUAL)
    assert str(tmp_path / "robot" / "meshes" / "base.dae") in [
        g.meshPath for g in visual.geometryObjects
    ]


def test_ros_package_path_comes_before_the_urdfs_own_folders(tmp_path, monkeypatch):
    """package://NAME resolves in ROS_PACKAGE_PATH before the URDF's ancestor folders,
    which are only a guess (Pinocchio searches every given folder before its
    ROS_PACKAGE_PATH: the copy beside the URDF won)."""
    for root in ("beside", "ros"):
        _ur5_base_mesh(tmp_path / root / "pk" / "meshes" / "base.dae")
    path = tmp_path / "beside" / "pk" / "urdf" / "r.urdf"
    _rrrtt_with_mesh(path, "package://pk/meshes/base.dae")

    def meshes() -> list[str]:
        visual = Robot.from_urdf(path, "tool").geometry(pin.GeometryType.VISUAL)
        return [g.meshPath for g in visual.geometryObjects if g.meshPath.endswith(".dae")]

    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)
    assert meshes() == [str(tmp_path / "beside" / "pk" / "meshes" / "base.dae")]
    monkeypatch.setenv("ROS_PACKAGE_PATH", f"{tmp_path / 'nowhere'}:{tmp_path / 'ros'}")
    assert meshes() == [str(tmp_path / "ros" / "pk" / "meshes" / "base.dae")]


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
    with pytest.raises(ChainError, match=r"joints is empty.*'panda_joint1'"):
        Robot.from_example("panda", joints=[])


def test_unknown_example_robot():
    with pytest.raises(UnknownRobotError, match=r"'pandaa' is not an example-robot-data.*'panda'"):
        Robot.from_example("pandaa")
    assert "xarm7" in example_robot_names()


def _continuous(text: str, joint: str = "joint1") -> str:
    out = text.replace(
        f'<joint name="{joint}" type="revolute">', f'<joint name="{joint}" type="continuous">'
    )
    assert out != text
    return out


def test_continuous_joint_is_planned_as_an_unbounded_revolute_joint(tmp_path, rrrtt):
    robot = Robot.from_urdf(_write(tmp_path, _continuous(RRRTT)), "tool")
    # Pinocchio stores the continuous joint as (cos, sin); mjplan's q keeps one angle
    assert robot.full_model.nq == 6 and robot.full_model.nv == 5
    assert robot.model.nq == robot.model.nv == robot.nq == 5
    assert robot.continuous == (True, False, False, False, False)
    assert robot.lower[0] == -np.inf and robot.upper[0] == np.inf
    # the URDF's limits of a continuous joint are ignored; the others are kept
    np.testing.assert_array_equal(robot.lower[1:], rrrtt.lower[1:])
    np.testing.assert_array_equal(robot.velocity_limit, rrrtt.velocity_limit)
    q = np.array([2.5, -0.4, 1.1, 0.3, -0.2])
    M = robot.placement(q).homogeneous
    np.testing.assert_allclose(M, rrrtt.placement(q).homogeneous, atol=1e-14)
    for turns in (-3, 1, 7):  # any turn is the same pose: no position limit
        shifted = q + np.array([2 * np.pi * turns, 0, 0, 0, 0])
        np.testing.assert_allclose(robot.placement(shifted).homogeneous, M, atol=1e-12)
    # the replay's full configuration holds (cos, sin) of the angle
    qf = robot.full_configuration(q)
    np.testing.assert_allclose(qf[:2], [np.cos(2.5), np.sin(2.5)], atol=0)
    np.testing.assert_array_equal(qf[2:], q[1:])
    full, data = robot.full_model, robot.full_model.createData()
    pin.forwardKinematics(full, data, qf)
    tool = pin.updateFramePlacement(full, data, frame_index(full, "tool"))
    np.testing.assert_allclose(tool.homogeneous, M, atol=1e-14)


def test_rebuilt_model_keeps_everything_but_the_continuous_coordinates(tmp_path):
    text = _continuous(_continuous(RRRTT), "joint3").replace(
        '<link name="base_link">',
        '<link name="base_link"><inertial><mass value="3"/>'
        '<inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial>',
    )
    full = pin.buildModelFromUrdf(str(_write(tmp_path, text)))
    model = Robot.from_urdf(_write(tmp_path, text), "tool").model
    kinds = ["RUBZ", "RZ", "RUBZ"]
    assert [j.shortname() for j in full.joints[1:4]] == [f"JointModel{k}" for k in kinds]
    assert [j.shortname() for j in model.joints[1:4]] == ["JointModelRZ"] * 3
    assert list(model.names) == list(full.names)
    assert list(model.parents) == list(full.parents)
    for a, b in zip(model.jointPlacements, full.jointPlacements, strict=True):
        np.testing.assert_array_equal(a.homogeneous, b.homogeneous)
    for a, b in zip(model.inertias, full.inertias, strict=True):
        np.testing.assert_array_equal(a.matrix(), b.matrix())
    assert len(model.frames) == len(full.frames)
    for a, b in zip(model.frames, full.frames, strict=True):
        assert (a.name, a.type, a.parentJoint, a.parentFrame) == (
            b.name,
            b.type,
            b.parentJoint,
            b.parentFrame,
        )
        np.testing.assert_array_equal(a.placement.homogeneous, b.placement.homogeneous)
        np.testing.assert_array_equal(a.inertia.matrix(), b.inertia.matrix())
    for attr in ("velocityLimit", "effortLimit", "friction", "damping", "armature"):
        np.testing.assert_array_equal(getattr(model, attr), getattr(full, attr))
    # one coordinate per joint; the bounded joints keep their limits
    np.testing.assert_array_equal(
        model.lowerPositionLimit[[1, 3, 4]], full.lowerPositionLimit[[2, 5, 6]]
    )
    np.testing.assert_array_equal(model.lowerPositionLimit[[0, 2]], [-np.inf, -np.inf])
    np.testing.assert_array_equal(model.upperPositionLimit[[0, 2]], [np.inf, np.inf])


def test_locked_continuous_joint_takes_an_angle(tmp_path, rrrtt):
    path = _write(tmp_path, _continuous(RRRTT))
    sub = Robot.from_urdf(path, "tool", joints=[f"joint{i}" for i in range(2, 6)])
    assert sub.nq == 4 and sub.continuous == (False,) * 4
    locked = Robot.from_urdf(
        path, "tool", joints=[f"joint{i}" for i in range(2, 6)], q_locked={"joint1": 0.7}
    )
    q = np.array([-0.4, 1.1, 0.3, -0.2])
    np.testing.assert_allclose(
        locked.placement(q).homogeneous,
        rrrtt.placement(np.concatenate([[0.7], q])).homogeneous,
        atol=1e-14,
    )
    np.testing.assert_allclose(locked.full_configuration(q)[:2], [np.cos(0.7), np.sin(0.7)])


def test_velocity_limit_is_inf_where_the_urdf_gives_none(tmp_path, rrrtt):
    np.testing.assert_array_equal(rrrtt.velocity_limit, [2, 2, 10, 5, 5])
    text = RRRTT.replace('effort="20" velocity="10"', 'effort="20" velocity="0"')
    robot = Robot.from_urdf(_write(tmp_path, text), "tool")
    np.testing.assert_array_equal(robot.velocity_limit, [2, 2, np.inf, 5, 5])
    # a continuous joint may have no <limit> at all: no velocity limit either
    text = _continuous(RRRTT).replace(
        '<limit lower="-6.283185307" upper="6.283185307" effort="100" velocity="2"/>', "", 1
    )
    robot = Robot.from_urdf(_write(tmp_path, text), "tool")
    np.testing.assert_array_equal(robot.velocity_limit, [np.inf, 2, 10, 5, 5])


def _with_branch(jtype: str, axis: str = "0 0 1", limit: str = "") -> str:
    """RRRTT with a second branch off the base: joint ``wheel_joint`` to link ``wheel``."""
    branch = (
        '  <link name="wheel"/>\n'
        f'  <joint name="wheel_joint" type="{jtype}">\n'
        '    <parent link="base_link"/>\n    <child link="wheel"/>\n'
        f'    <origin xyz="0 1 0"/>\n    <axis xyz="{axis}"/>\n    {limit}\n  </joint>\n'
    )
    return RRRTT.replace("</robot>", branch + "</robot>")


@pytest.mark.parametrize(
    ("jtype", "axis", "limit"),
    [
        ("revolute", "0 0 1", '<limit effort="1" velocity="0"/>'),  # no lower, upper
        ("revolute", "0 0 1", '<limit lower="1" upper="-1" effort="1" velocity="0"/>'),
        ("prismatic", "1 0 0", '<limit lower="0" upper="0" effort="1" velocity="0"/>'),
        ("continuous", "0 0 1", ""),
        ("revolute", "0 0 0", '<limit lower="-1" upper="1" effort="1" velocity="1"/>'),
    ],
)
def test_joints_off_the_chain_are_not_checked_for_limits_or_axes(
    tmp_path, rrrtt, jtype, axis, limit
):
    path = _write(tmp_path, _with_branch(jtype, axis, limit))
    robot = Robot.from_urdf(path, "tool")
    assert robot.joint_names == rrrtt.joint_names
    q = np.array([0.3, -0.4, 1.1, 0.3, -0.2])
    np.testing.assert_allclose(robot.placement(q).homogeneous, rrrtt.placement(q).homogeneous)
    # the same joint on the chain is refused, by a message that says so
    if jtype == "continuous":
        assert Robot.from_urdf(path, "wheel").continuous == (True,)
        return
    match = "zero axis.*moves the tool frame" if axis == "0 0 0" else "on the planning chain"
    with pytest.raises(UrdfStructureError, match=rf"'wheel_joint'.*{match}"):
        Robot.from_urdf(path, "wheel")


@pytest.mark.parametrize(
    ("limit", "match"),
    [
        ("", "revolute joint 'wheel_joint' has no <limit>.*urdfdom refuses the file"),
        ('<limit lower="-1" upper="1" effort="1"/>', "<limit> without velocity"),
        ('<limit lower="-1" upper="1" velocity="1"/>', "<limit> without effort"),
        ('<limit lower="-1" upper="1" effort="1" velocity="-2"/>', "velocity='-2'.*>= 0"),
        ('<limit lower="abc" upper="1" effort="1" velocity="1"/>', "lower='abc'.*finite"),
        ('<limit lower="-inf" upper="1" effort="1" velocity="1"/>', "lower='-inf'.*finite"),
    ],
)
def test_what_urdfdom_refuses_anywhere_is_named(tmp_path, limit, match):
    # off the chain too: urdfdom refuses the whole file, with its details on C stderr
    path = _write(tmp_path, _with_branch("revolute", limit=limit))
    with pytest.raises(UrdfStructureError, match=match):
        Robot.from_urdf(path, "tool")


def test_yourdfpy_is_asked_about_the_chain_only(tmp_path):
    path = _write(tmp_path, _with_branch("revolute", limit='<limit effort="1" velocity="0"/>'))
    assert any("missing attribute 'upper'" in e for e in yourdfpy_errors(path))
    assert yourdfpy_errors(path, joints=[f"joint{i}" for i in range(1, 6)]) == []


def test_yourdfpy_verdicts_are_kept_per_file_bytes_and_chain(tmp_path, monkeypatch):
    monkeypatch.setenv("MJPLAN_CACHE_DIR", str(tmp_path / "cache"))
    path = _write(tmp_path, _with_branch("revolute", limit='<limit effort="1" velocity="0"/>'))
    chain = [f"joint{i}" for i in range(1, 6)]
    full, mine = yourdfpy_errors(path), yourdfpy_errors(path, joints=chain)
    assert full and mine == []
    assert len(list((tmp_path / "cache" / "urdf-verdicts").glob("*.json"))) == 2

    # read back, yourdfpy is not asked again: the same verdicts with its loader broken
    import yourdfpy

    def broken(*args, **kwargs):
        raise AssertionError("yourdfpy was asked again")

    monkeypatch.setattr(yourdfpy.URDF, "load", broken)
    assert yourdfpy_errors(path) == full
    assert yourdfpy_errors(path, joints=chain) == []
    # an edited file is validated afresh (here by the broken loader, which says so)
    path.write_text(path.read_text().replace('velocity="0"', 'velocity="1"'))
    assert yourdfpy_errors(path) == ["yourdfpy cannot read it: yourdfpy was asked again"]
    monkeypatch.undo()

    # a cache that cannot be written costs time only: the verdict is the same
    monkeypatch.setenv("MJPLAN_CACHE_DIR", str(path))  # a file, not a folder
    assert yourdfpy_errors(path) == _validate_fresh(path)


def _validate_fresh(path):
    from mjplan.urdf_checks import _validate_with_yourdfpy

    return _validate_with_yourdfpy(path, None)


def test_planar_joint_on_the_chain_is_refused_with_a_true_message(tmp_path):
    path = _write(tmp_path, _with_branch("planar"))
    with pytest.raises(UnsupportedJointError, match=r"'wheel_joint' is a planar joint") as e:
        Robot.from_urdf(path, "wheel")
    assert "limits" not in str(e.value)  # the fix is to lock it, not to give it limits


def _clashing() -> str:
    """RRRTT whose fixed tool joint is named like its link, and joint5 like link5."""
    text = RRRTT.replace('<joint name="tool_joint"', '<joint name="tool"')
    return text.replace('<joint name="joint5"', '<joint name="link5"')


def test_frame_names_shared_by_a_joint_and_a_link(tmp_path, rrrtt):
    path = _write(tmp_path, _clashing())
    full = pin.buildModelFromUrdf(str(path))
    with pytest.raises(ValueError, match="Several frames match"):  # what Pinocchio does
        full.getFrameId("link5")
    assert full.frames[frame_index(full, "link5")].type == pin.FrameType.BODY
    assert full.frames[frame_index(full, "tool")].type == pin.FrameType.BODY
    with pytest.raises(FrameNotFoundError, match=r"'wrist' is not a frame of the model.*'tool'"):
        frame_index(full, "wrist")
    # locking joint "link5" makes Pinocchio's reduction look frames up by that name
    sub = Robot.from_urdf(path, "tool", joints=[f"joint{i}" for i in range(1, 5)])
    q = np.array([0.3, -0.4, 1.1, 0.3])
    M = rrrtt.placement(np.concatenate([q, [0.0]])).homogeneous
    np.testing.assert_allclose(sub.placement(q).homogeneous, M, atol=1e-14)
    names = [f.name for f in sub.model.frames]
    assert len(names) == len(set(names))
    assert sub.model.frames[sub.tool_frame_id].name == "tool"
    assert sub.model.frames[sub.tool_frame_id].type == pin.FrameType.BODY
    assert {"tool[fixed_joint]", "link5[fixed_joint]"} <= set(names)
    # a model handed to Robot finds the same tool frame by its (now unique) name
    again = Robot(sub.model, "tool", name="again", urdf_path=path)
    assert again.tool_frame_id == sub.tool_frame_id
    # on the chain, the joint's frame keeps the joint's name; the link is the tool
    robot = Robot.from_urdf(path, "link5")
    assert robot.joint_names == ["joint1", "joint2", "joint3", "joint4", "link5"]
    q5 = np.concatenate([q, [0.25]])
    np.testing.assert_allclose(
        robot.placement(q5).homogeneous, rrrtt.placement(q5).homogeneous, atol=1e-14
    )


def test_tool_frame_id_must_name_the_tool(rrrtt):
    with pytest.raises(FrameNotFoundError, match="tool_frame_id 1 is not a frame named 'tool'"):
        Robot(rrrtt.model, "tool", name="x", urdf_path=rrrtt.urdf_path, tool_frame_id=1)


def test_single_joint_chain_keeps_a_jacobian_column(rrrtt):
    one = Robot.from_urdf(rrrtt.urdf_path, "tool", joints=["joint3"])
    J = one.frame_jacobian([0.4])
    assert J.shape == (6, 1)
    np.testing.assert_allclose(J[5], [1.0])  # joint3 turns the tool about world z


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
