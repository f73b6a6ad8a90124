"""Seeded random paths on robots nobody tuned for: each plans on the path inside the
limits, or is refused with a reason that holds (bench/bench_random.py runs hundreds)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest
import yaml
from conftest import ROOT
from scipy.optimize import least_squares

from mjplan.config import from_dict
from mjplan.exceptions import TaskSpaceError
from mjplan.ik import UnreachableError
from mjplan.limits import JointLimits, LimitError
from mjplan.nominal import SingularityError, TrackingError
from mjplan.planner import build, plan
from mjplan.random_paths import path_config, position_template, random_path

CASES = {  # robot: (template config, segment lengths [m], speeds [m/s])
    "rrrtt": ("rrrtt_constrained", (0.3, 1.2), (0.3, 1.2)),
    "rrrrr": ("rrrrr_constrained", (0.3, 1.5), (0.3, 1.2)),
    "planar6": ("planar6_square", (0.1, 0.4), (0.1, 0.5)),
    "gantry_arm": ("gantry_arm_pose", (0.05, 0.3), (0.05, 0.25)),
    # a UR5 on a rail following a tool axis: random_path drew pose rows for it (7 values,
    # refused by the axis task) until it took each via point as the task's own value
    "rail_axis": ("rail_raster_axis", (0.05, 0.3), (0.05, 0.25)),
    # the position task space, which no shipped config uses: the panda's tool point alone
    # (m = 3 on 7 joints, r = 4)
    "panda_position": ("panda_pose", (0.05, 0.3), (0.05, 0.25)),
}
TASK_SPACE = {"panda_position": "position"}  # the template's task space replaced


def _template(name: str) -> dict:
    data = yaml.safe_load((ROOT / "configs" / f"{CASES[name][0]}.yaml").read_text())
    return position_template(data) if TASK_SPACE.get(name) == "position" else data


def _fk_errors(robot, task, q, x):
    fid = robot.tool_frame_id
    out = np.empty(len(q))
    for k in range(len(q)):
        pin.framesForwardKinematics(robot.model, robot.data, q[k])
        out[k] = np.linalg.norm(task.error(task.value(robot.data.oMf[fid]), x[k]))
    return out


def _really_unreachable(robot, task, x, lo, hi) -> bool:
    """No bounded least-squares solve from 16 random starts reaches x to 1e-9."""
    rng = np.random.default_rng(0)
    fid = robot.tool_frame_id

    def res(q):
        pin.framesForwardKinematics(robot.model, robot.data, q)
        return task.error(task.value(robot.data.oMf[fid]), x)

    for _ in range(16):
        sol = least_squares(res, rng.uniform(lo, hi), bounds=(lo, hi), xtol=1e-15, ftol=1e-15)
        if np.linalg.norm(res(sol.x)) < 1e-9:
            return False
    return True


@pytest.mark.parametrize("index", [0, 1])
@pytest.mark.parametrize("name", list(CASES))
def test_random_path_plans_on_the_path_inside_the_limits(name, index):
    template, length, speed = CASES[name]
    tpath = ROOT / "configs" / f"{template}.yaml"
    data = _template(name)
    data.setdefault("optimizer", {})["workers"] = 1
    base = build(dataclasses.replace(from_dict(data, str(tpath)), path=tpath))
    rng = np.random.default_rng([7, index])
    path = random_path(base.robot, base.task, rng, corners=(3, 4), length=length, speed=speed)
    cfg = from_dict(path_config(data, path, f"{name}_{index}"), str(tpath))
    problem = build(dataclasses.replace(cfg, path=tpath))
    robot, task = problem.robot, problem.task
    urdf = JointLimits.of_robot(robot)
    assert task.name == TASK_SPACE.get(name, task.name)
    try:
        result = plan(problem)
    except UnreachableError as e:
        # a refusal must hold: the point is out of reach for an independent solver too
        assert e.residual > 1e-9
        via = problem.trajectory.via[e.index]
        assert _really_unreachable(robot, task, via, urdf.lower, urdf.upper)
        return
    except (LimitError, SingularityError, TrackingError) as e:
        assert " at t = " in str(e)  # names the time, and (tested elsewhere) what to change
        return
    T = problem.settings.period
    for q in (result.nominal.q, result.q):
        assert _fk_errors(robot, task, q, result.nominal.x).max() <= 1e-5
        assert np.all(q >= urdf.lower) and np.all(q <= urdf.upper)
        vel = (q[2:] - q[:-2]) / (2 * T)
        assert np.all(np.abs(vel) <= urdf.velocity)
    # the plan starts at the start pose found, on the first via point
    np.testing.assert_allclose(result.q[0], result.nominal.q_start, atol=1e-9)
    assert _fk_errors(robot, task, result.q[:1], problem.trajectory.via[:1])[0] <= 1e-10


def test_a_position_template_keeps_the_poses_positions_and_refuses_a_planar_one():
    pose = yaml.safe_load((ROOT / "configs" / "panda_pose.yaml").read_text())
    position = position_template(pose)
    assert position["task_space"] == "position" and "orientation" not in position["trajectory"]
    assert position["trajectory"]["via"] == [row[:3] for row in pose["trajectory"]["via"]]
    assert pose["task_space"] == "pose" and len(pose["trajectory"]["via"][0]) == 6  # a copy
    planar = yaml.safe_load((ROOT / "configs" / "rrrtt_constrained.yaml").read_text())
    with pytest.raises(TaskSpaceError, match="'planar' template"):
        position_template(planar)
