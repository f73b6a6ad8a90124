"""The shipped real-cell examples (README "Real cells"): each plans with its config as
shipped, keeps the tool on its path (checked with Pinocchio's forward kinematics, not
mjplan's task error), stays inside its joint limits, and is not worse than its nominal in
the objective the optimizer minimized."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from conftest import ROOT

from mjplan.config import load_config
from mjplan.limits import motion_rates
from mjplan.planner import build, plan

EXAMPLES = {  # config: (task space, joints, redundancy r)
    "cell_stage_pose": ("pose", 9, 3),
    "rail_raster_axis": ("axis", 7, 2),
    "panda_raster_axis": ("axis", 7, 2),
}


@pytest.fixture(scope="module", params=list(EXAMPLES))
def example(request):
    name = request.param
    return name, plan(build(load_config(ROOT / "configs" / f"{name}.yaml")))


def _tool_errors(result) -> tuple[float, float]:
    """Largest position error [m] and angle error [rad] of the plan's samples, from
    Pinocchio's placement of the tool frame against the trajectory sampled at their times."""
    problem = result.problem
    robot, task = problem.robot, problem.task
    model, data = robot.model, robot.model.createData()
    want = problem.trajectory.sample(result.nominal.t).value
    pos, ang = 0.0, 0.0
    for q, x in zip(result.q, want, strict=True):
        pin.framesForwardKinematics(model, data, q)  # no continuous joints here
        M = data.oMf[robot.tool_frame_id]
        pos = max(pos, float(np.linalg.norm(M.translation - x[:3])))
        if task.name == "axis":
            n = M.rotation @ np.asarray(task.tool_axis)
            ang = max(ang, float(np.arctan2(np.linalg.norm(np.cross(n, x[3:])), n @ x[3:])))
        else:  # pose: the rotation between the tool's and the path's orientation
            R = pin.Quaternion(np.asarray(x[3:7])).toRotationMatrix()
            ang = max(ang, float(np.linalg.norm(pin.log3(R @ M.rotation.T))))
    return pos, ang


def test_the_example_is_the_cell_it_says(example):
    name, result = example
    task, n, r = EXAMPLES[name]
    assert result.problem.task.name == task
    assert result.problem.robot.nq == n and n - result.problem.task.m == r


def test_the_tool_stays_on_its_path(example):
    _, result = example
    pos, ang = _tool_errors(result)
    assert pos <= 1e-5 and ang <= 1e-5


def test_inside_the_limits_at_every_sample(example):
    _, result = example
    lim = result.problem.settings.limits
    q = result.q
    assert np.all(q >= lim.lower - 1e-9) and np.all(q <= lim.upper + 1e-9)
    v = motion_rates(q, result.problem.settings.period)[0]
    assert np.all(np.abs(v) <= lim.velocity * (1 + 1e-9))
    assert not result.usage_plan.violations


def test_not_worse_than_the_nominal(example):
    _, result = example
    assert result.problem.optimizer.objective == "squared"  # the default
    assert result.window_results, "an example without high-jerk windows shows nothing"
    assert result.plan_cost.squared <= result.nominal_cost.squared
    assert result.plan_cost.peak <= result.nominal_cost.peak * (1 + 1e-9)
