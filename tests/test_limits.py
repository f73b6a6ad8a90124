"""Joint limits: the measure, the config, and plans that keep them at every sample."""

from __future__ import annotations

import re

import numpy as np
import pinocchio as pin
import pytest
from conftest import ROOT, URDF, bench_random_config, build_config
from test_runs import _config, _plan

from mjplan.cli import main
from mjplan.config import load_config
from mjplan.exceptions import ShapeError
from mjplan.limits import (
    CHECK_SLACK,
    JointLimits,
    LimitError,
    limit_usage,
    motion_rates,
    onto_position_limits,
)
from mjplan.nominal import JointLimitPenalty, NominalSettings, plan_nominal
from mjplan.planner import build, plan
from mjplan.robot import Robot
from mjplan.tasks import TaskSpace
from mjplan.trajectory import TaskTrajectory

PLANAR = TaskSpace("planar")


def _fk_errors(robot: Robot, task: TaskSpace, q: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Pinocchio's forward kinematics of every sample against the task values."""
    out = []
    for qk, xk in zip(q, x, strict=True):
        pin.framesForwardKinematics(robot.model, robot.data, qk)
        out.append(np.linalg.norm(task.error(task.value(robot.data.oMf[robot.tool_frame_id]), xk)))
    return np.array(out)


def _inside(robot: Robot, q: np.ndarray, T: float, limits: JointLimits) -> None:
    """Every sample inside the position range; every central difference under the speeds."""
    assert np.all(q >= limits.lower - 1e-12) and np.all(q <= limits.upper + 1e-12)
    vel = (q[2:] - q[:-2]) / (2 * T)
    assert np.all(np.abs(vel) <= limits.velocity * (1 + 1e-9))


def _preferred_start_pinned(problem):
    """``problem`` with its preferred start as ``planner.seed``: the nominal is planned
    from that start alone (without a seed, other starts are tried where it fails)."""
    import dataclasses

    from mjplan.nominal import find_start

    robot, traj = problem.robot, problem.trajectory
    start = find_start(robot, problem.task, traj.via[0], problem.settings, None)
    return dataclasses.replace(problem, seed=start)


def _two_joints() -> JointLimits:
    """Joint a: position, speed limits; joint b (prismatic): speed and acceleration only."""
    return JointLimits(
        ("a", "b"),
        np.array([-1.0, -np.inf]),
        np.array([0.5, np.inf]),
        np.array([2.0, 3.0]),
        np.array([np.inf, 40.0]),
        np.array([np.inf, np.inf]),
        (False, True),
    )


def test_round_off_past_a_position_limit_is_put_on_it_and_nothing_else_moves():
    lim = _two_joints()
    slack = CHECK_SLACK * 0.75  # of a's half-stroke
    q = np.array(
        [
            [0.5 + 0.5 * slack, 1e9],  # past a's upper limit by round-off; b has none
            [-1.0 - 0.9 * slack, -1e9],  # past a's lower one by round-off
            [0.5 + 2.0 * slack, 0.0],  # farther: left for the checks to find
            [0.2, 0.3],  # inside: untouched
        ]
    )
    out = onto_position_limits(q, lim)
    assert out[0, 0] == 0.5 and out[1, 0] == -1.0
    assert (
        out[2, 0] == q[2, 0] and np.array_equal(out[3], q[3]) and np.array_equal(out[:, 1], q[:, 1])
    )
    assert q[0, 0] > 0.5  # the input is not written


def test_a_random_gantry_plan_riding_a_position_limit_stays_inside_it():
    """bench_random's gantry_arm path 28 (seed 0): the nominal holds shoulder_pan_joint on
    its lower limit, and the closure of a window riding it landed 2.1e-9 rad past it
    (inside the checks' relative slack, outside the URDF limit). The spliced plan is inside
    every position limit exactly, and on the path."""
    from conftest import bench_random_problem

    problem = bench_random_problem("gantry_arm", 0, 28)
    result = plan(problem)
    robot = problem.robot
    assert any(r.samples is not None for r in result.window_results)
    assert np.all(result.q >= robot.lower) and np.all(result.q <= robot.upper)
    assert result.plan_tracking_error < 1e-8
    assert not result.usage_plan.violations


def test_usage_against_a_direct_computation():
    rng = np.random.default_rng(0)
    T = 0.01
    q = np.cumsum(rng.normal(size=(50, 2)), axis=0) * 0.01
    lim = _two_joints()
    use = limit_usage(q, T, lim)
    vel = np.array([(q[k + 1] - q[k - 1]) / (2 * T) for k in range(1, 49)])
    acc = np.array([(q[k + 1] - 2 * q[k] + q[k - 1]) / T**2 for k in range(1, 49)])
    assert use.fraction["position"][0] == pytest.approx(np.max(np.abs(q[:, 0] + 0.25) / 0.75))
    assert np.isnan(use.fraction["position"][1])  # joint b has no position limit
    assert use.fraction["velocity"][1] == pytest.approx(
        max(np.abs(vel[:, 1]).max(), abs(q[1, 1] - q[0, 1]) / T, abs(q[-1, 1] - q[-2, 1]) / T) / 3.0
    )
    assert use.fraction["acceleration"][1] == pytest.approx(np.abs(acc[:, 1]).max() / 40.0)
    assert use.worst["jerk"] is None
    v, a, j = motion_rates(q, T)
    assert v.shape == a.shape == j.shape == q.shape


def test_config_limits_may_only_narrow_the_urdf(rrrtt):
    base = JointLimits.of_robot(rrrtt)
    assert base.velocity.tolist() == [2.0, 2.0, 10.0, 5.0, 5.0]  # from the URDF
    tight = base.tightened({"joint4": (-0.1, 0.1)}, {"joint1": 1.0}, {"joint2": 3.0})
    assert tight.upper[3] == 0.1 and tight.velocity[0] == 1.0 and tight.acceleration[1] == 3.0
    with pytest.raises(ShapeError, match=r"limits.position.joint4 = \[-4.0, 0.1\] leaves"):
        base.tightened({"joint4": (-4.0, 0.1)})
    with pytest.raises(ShapeError, match=r"limits.velocity.joint1 = 3.0 is above the URDF's 2"):
        base.tightened(velocity={"joint1": 3.0})
    with pytest.raises(ShapeError, match=r"'joint9' is not a chain joint"):
        base.tightened(jerk={"joint9": 3.0})
    with pytest.raises(ShapeError, match=r"limits.acceleration.joint1 = -1.0 must be"):
        base.tightened(acceleration={"joint1": -1.0})


def test_a_speed_limit_is_held_by_the_other_joints(tmp_path):
    # joint1 may move at half its URDF speed: the nominal holds it there and the other
    # joints carry the task, on the path at every sample
    result = _plan(_config(tmp_path, limits={"velocity": {"joint1": 1.0}}))
    p = result.problem
    lim = p.settings.limits_of(p.robot)
    assert result.nominal.saturated > 100  # the limit did bind
    assert result.usage_nominal.fraction["velocity"][0] == pytest.approx(1.0, abs=2e-3)
    for q in (result.nominal.q, result.q):
        _inside(p.robot, q, p.settings.period, lim)
        assert _fk_errors(p.robot, p.task, q[::7], result.nominal.x[::7]).max() <= 1e-5


def test_a_path_too_fast_for_the_limits_says_what_speed_fits(tmp_path):
    # joint4 (a slide) at 0.1 m/s: the blend at via point 1 needs it near 1 m/s, and the
    # other joints, joint1 and joint2 held to 0.3 rad/s, cannot take it over
    limits = {"velocity": {"joint1": 0.3, "joint2": 0.3, "joint4": 0.1}}
    with pytest.raises(
        LimitError,
        match=r"too fast .* t = \d+\.\d+ s \(the blend at via point 1\).*joint4.*"
        r"limit 0\.1.*it fits there at (0\.\d+) m/s instead of 1 m/s \(lower "
        r"trajectory\.speeds\[0\] and trajectory\.speeds\[1\]; planned again at that speed\), "
        r"but then the path is too fast for the joint speed limits at t = \d+\.\d+ s \(the "
        r"blend at via point 3\)",
    ) as e:
        _plan(_config(tmp_path, limits=limits))
    fit = e.value.fit_speed
    assert fit is not None and 0.05 < fit < 1.0
    # and at that speed it does fit, inside the limits at every sample
    result = _plan(_config(tmp_path, limits=limits, trajectory__speeds=[fit] * 5))
    lim = result.problem.settings.limits_of(result.problem.robot)
    _inside(result.problem.robot, result.q, 0.001, lim)


def test_a_speed_error_names_a_need_only_where_it_passes_the_speed_limit():
    # a random path on so100's arm (example-robot-data, position task; from a sweep on
    # robots nobody here designed), slowed to 0.005 m/s: shoulder_pan is held at its
    # position limit, and no joint's need passes its speed limit. The error said
    # "shoulder_lift would need 0.01051 rad/s (limit 1)"
    data = {
        "robot": {"example": "so100"},
        "task_space": "position",
        "trajectory": {
            "via": [
                [0.0506049, -0.0597851, 0.3329164],
                [-0.0207739, -0.0322647, 0.3378139],
                [0.0454155, -0.0701671, 0.3370324],
                [-0.0101968, -0.0358791, 0.352682],
            ],
            "speeds": [0.005, 0.1, 0.1],
            "blend_radius": 0.02,
            "start_at_rest": True,
            "end_at_rest": True,
        },
        "planner": {"period": 0.001},
    }
    with pytest.raises(LimitError, match="too fast for the joint speed limits") as e:
        plan(build_config(data, ROOT / "configs" / "cfg.yaml"), optimize=False)
    assert e.value.violation.ratio <= 1.0 and e.value.held == ("shoulder_pan",)
    head = str(e.value).split("; ")[0]
    assert "would need" not in head
    assert head.endswith(
        "with ['shoulder_pan'] held at their position limits, the joints cannot carry the "
        "path within their speed limits and the position limits they would reach within one "
        "period"
    )


def test_the_speed_a_speed_limit_error_names_is_checked_where_its_estimate_is_local():
    # a random path on tiago's arm and torso (example-robot-data, pose task, 8 joints): the
    # torso (0.07 m/s) falls behind in the blend at via point 1. The run without speed
    # limits that sharpens the estimate stops at the torso's stroke end, so the estimate
    # was the failing sample's alone: "it would fit at about 0.1766 m/s instead of
    # 0.1767 m/s", and at 0.1766 m/s it failed the same way
    via = [
        [0.742109, -0.171305, 0.504057, 0.378181, 0.274974, -0.451002, 0.760241],
        [0.700384, -0.283281, 0.49583, 0.377469, 0.286424, -0.438611, 0.763609],
        [0.439072, -0.28002, 0.550629, 0.462948, 0.185104, -0.437367, 0.748416],
    ]
    data = {
        "robot": {"example": "tiago_no_hand", "tool_frame": "arm_tool_link"},
        "task_space": "pose",
        "trajectory": {
            "orientation": "quaternion",
            "via": via,
            "speeds": [0.1767, 0.0696],
            "blend_radius": 0.0198,
            "start_at_rest": True,
            "end_at_rest": True,
        },
        "planner": {"period": 0.001},
    }
    cfg = ROOT / "configs" / "cfg.yaml"
    # speeds[1] (0.0696 m/s) is below the speed named already: only speeds[0] is to lower
    with pytest.raises(
        LimitError,
        match=r"too fast .* \(the blend at via point 1\): torso_lift_joint would need .* it fits "
        r"at (0\.\d+) m/s instead of 0\.177 m/s \(lower trajectory\.speeds\[0\]; planned "
        r"again at that speed: the nominal keeps the position and speed limits\)",
    ) as e:  # from the middle of the strokes (other starts, tried without a seed, plan it)
        plan(_preferred_start_pinned(build_config(data, cfg)), optimize=False)
    fit = e.value.fit_speed
    assert fit is not None and fit < 0.95 * 0.1767
    # what it says holds: with segment 0 at that speed every sample keeps the speed limits
    data["trajectory"]["speeds"][0] = fit
    result = plan(_preferred_start_pinned(build_config(data, cfg)), optimize=False)
    lim = result.problem.settings.limits_of(result.problem.robot)
    _inside(result.problem.robot, result.q, 0.001, lim)
    assert (
        _fk_errors(
            result.problem.robot, result.problem.task, result.q[::50], result.nominal.x[::50]
        ).max()
        < 1e-9
    )


def test_joints_held_at_their_speed_limit_are_carried_by_the_others(tmp_path):
    # joint1 and joint2 at 0.3 rad/s, against the 1.7 and 1.5 rad/s the unlimited nominal
    # moves them at: the other three joints carry the planar task where they are held. It
    # was refused as too fast while the joint-limit penalty's null-space term held the free
    # joints to it
    limits = {"velocity": {"joint1": 0.3, "joint2": 0.3}}
    result = _plan(_config(tmp_path, limits=limits))
    lim = result.problem.settings.limits_of(result.problem.robot)
    assert result.usage_nominal.fraction["velocity"][:2] == pytest.approx([1.0, 1.0], abs=2e-3)
    for q in (result.nominal.q, result.q):
        _inside(result.problem.robot, q, 0.001, lim)
    assert result.plan_tracking_error < 1e-9


def test_a_position_limit_is_held_at_every_sample(tmp_path):
    # the penalty alone lets joint4 reach 0.14 m; the limit holds it within 0.141
    tight = {"joint4": [-0.141, 0.141], "joint5": [-0.12, 0.12]}
    result = _plan(_config(tmp_path, limits={"position": tight}))
    for q in (result.nominal.q, result.q):
        assert np.abs(q[:, 3]).max() <= 0.141 and np.abs(q[:, 4]).max() <= 0.12
    # an optimized window that would pass the limit is not spliced, and says so
    kept = [r.status for r in result.window_results if "passes the position limit" in r.status]
    assert all(s.startswith("kept nominal: the optimized window passes") for s in kept)
    # windows whose samples passed it by a hair were solved again with their nodes kept
    # further inside, and spliced
    again = [r for r in result.window_results if "solved again with the nodes kept" in r.status]
    assert again and all(r.samples is not None for r in again)


def test_an_acceleration_limit_the_plan_passes_says_a_speed_it_checked(tmp_path):
    checks: list[str] = []
    with pytest.raises(
        LimitError,
        match=r"joint joint1 passes its acceleration limit 5 rad/s\^2 at t = \d\.\d+ s "
        r"\(segment 0 .*it fits at (0\.\d+) m/s instead of 1 m/s \(lower "
        r"trajectory\.speeds\[0\]; planned again at that speed: inside every limit\)",
    ) as e:
        plan(
            build(load_config(_config(tmp_path, limits={"acceleration": {"joint1": 5.0}}))),
            notice=checks.append,
        )
    fit = e.value.fit_speed
    assert fit is not None and 0.5 < fit < 1.0
    # each plan made to check it was announced, the one at the speed named among them
    assert checks and all(
        line.startswith("the plan passes joint1's acceleration limit") for line in checks
    )
    assert f"planning again at {fit:.3g} m/s to check what fits" in "\n".join(checks)
    assert [int(re.search(r"\(check (\d+)\)", line).group(1)) for line in checks] == list(
        range(1, len(checks) + 1)
    )
    # what it says holds: with segment 0 at that speed the plan keeps the limit everywhere
    result = _plan(
        _config(
            tmp_path, limits={"acceleration": {"joint1": 5.0}}, trajectory__speeds=[fit] + [1.0] * 4
        )
    )
    acc = motion_rates(result.q, result.problem.settings.period)[1][:, 0]
    assert np.abs(acc).max() <= 5.0 * (1 + 1e-9)
    assert result.plan_tracking_error < 1e-9


def test_a_checked_speed_is_the_place_s_and_following_the_hints_plans():
    # a random path on the Unitree z1 (example-robot-data, position task, 6 joints) with
    # speed limits at 0.8 of its own plan's: lowering segment 0 to the speed named makes
    # segment 0 fit, and the plan then passes in the blend at via point 1, which keeps
    # segment 1's speed. Judged by the segments, the check counted that as segment 0 still
    # too fast and said "it fits only below 0.112 m/s" after four plans
    v0 = [0.4075, 0.3964, 0.4361, 0.239, 0.0922]
    data = {
        "robot": {"example": "z1", "tool_frame": "gripperStator"},
        "task_space": "position",
        "trajectory": {
            "via": [
                [0.058513, 0.550026, 0.283631],
                [-0.057911, 0.480626, 0.361833],
                [0.156694, 0.310799, 0.314852],
            ],
            "speeds": [0.2742, 0.2128],
            "blend_radius": 0.0274,
            "start_at_rest": True,
            "end_at_rest": True,
        },
        "planner": {"period": 0.001},
        "limits": {
            "velocity": {f"joint{i + 1}": 0.8 * v for i, v in enumerate(v0)} | {"joint6": 1e-3}
        },
    }
    tpath = ROOT / "configs" / "cfg.yaml"
    places = []
    for _ in range(4):  # what a user does: lower the speeds the error names, to its speed
        try:
            result = plan(build_config(data, tpath), optimize=False)
            break
        except LimitError as e:
            assert e.fit_speed is not None, str(e)
            head, hint = str(e).split("; ", 1)
            places.append(re.search(r"\((segment \d|the blend at via point \d)", head).group(1))
            lower = re.search(r"\(lower ([^;]+);", hint).group(1)
            for i in map(int, re.findall(r"trajectory\.speeds\[(\d)\]", lower)):
                data["trajectory"]["speeds"][i] = min(data["trajectory"]["speeds"][i], e.fit_speed)
    else:
        pytest.fail(f"not planned after following the hints at {places}")
    assert places[:2] == ["segment 0", "the blend at via point 1"], places
    lim = result.problem.settings.limits_of(result.problem.robot)
    _inside(result.problem.robot, result.q, 0.001, lim)


def test_the_cli_says_when_it_plans_again_to_check_a_hint(tmp_path, capsys):
    # the checks take seconds to tens of seconds: the user sees each plan start, on stderr.
    # The nominal alone passes joint1's acceleration limit 7.2 times in segment 1, where the
    # joint-limit penalty's null-space term moves it: at 0.372 m/s it still passes 2.6
    # times there (4.8 at the start), and with a third of the gain 2.1 times; the error
    # said so and stopped, where without the term (planner.gain = 0) it fits
    out = tmp_path / "out"
    p = _config(tmp_path, limits={"acceleration": {"joint1": 5.0}})
    assert main(["run", str(p), "--out", str(out), "--nominal-only"]) == 2
    err = capsys.readouterr().err.splitlines()
    checks = [line for line in err if "to check what fits" in line]
    assert len(checks) >= 2, err
    assert all(
        line.startswith("mjplan: the plan passes joint1's acceleration limit") for line in checks
    )
    assert err[-1].startswith("mjplan: error: joint joint1 passes its acceleration limit")
    assert re.search(
        r"it fits with planner\.gain = 0 \(planned again: inside every limit\)$", err[-1]
    )
    assert checks[-1].endswith(
        f"planning again with planner.gain = 0 to check what fits (check {len(checks)})"
    )
    assert not out.exists()
    # quiet: the error alone
    assert main(["run", str(p), "--out", str(out), "--nominal-only", "--quiet"]) == 2
    assert capsys.readouterr().err.splitlines() == err[-1:]
    # what it says holds
    p = _config(tmp_path, limits={"acceleration": {"joint1": 5.0}}, planner__gain=0.0)
    assert main(["run", str(p), "--out", str(out), "--nominal-only", "--quiet"]) == 0
    q = np.loadtxt(out / "plan.csv", delimiter=",", skiprows=1)
    T = float(load_config(p).planner.period)
    assert np.abs(motion_rates(q[:, 1:6], T)[1][:, 0]).max() <= 5.0 * (1 + 1e-9)


def test_where_no_speed_helps_the_error_says_what_does_and_checked_it():
    # a random path on rrrtt (bench_random's ranges, seed [21, 0], at 3/4 of its speeds)
    # with joint2's jerk held to 3.48 rad/s^3: the plan passes it in the first samples, where
    # the joint-limit penalty's null-space term fades in, the same at any tool speed. The
    # error said "it would fit at about 0.603 m/s instead of 0.621 m/s", and at 0.603 m/s
    # (and lower) it failed the same way
    config, tpath = bench_random_config("rrrtt", 21, 0)
    config["trajectory"]["speeds"] = [round(0.75 * v, 3) for v in config["trajectory"]["speeds"]]
    config["limits"] = {"jerk": {"joint2": 3.48}}

    with pytest.raises(
        LimitError,
        match=r"joint joint2 passes its jerk limit 3\.48 rad/s\^3 at t = 0\.0\d+ s .*"
        r"lowering the speed does not help there \(planned again at (0\.\d+ m/s: 1\.\d+(, )?)+ of "
        r"the limit\); the null-space term .* it fits with planner\.ramp = ([\d.]+) s \(planned "
        r"again: inside every limit\)",
    ) as e:
        plan(build_config(config, tpath))
    assert e.value.fit_speed is None
    ramp = float(re.search(r"planner\.ramp = ([\d.]+) s \(planned", str(e.value)).group(1))
    # what it says holds: with that ramp, at the same speeds, the plan keeps the limit
    config["planner"]["ramp"] = ramp
    result = plan(build_config(config, tpath))
    jerk = motion_rates(result.q, result.problem.settings.period)[2][:, 1]
    assert np.abs(jerk).max() <= 3.48 * (1 + 1e-9)
    assert result.plan_tracking_error < 1e-9


def test_samples_are_on_the_path_where_the_explicit_step_is_not(rrrtt):
    # 1.5 m/s through 0.03 m blends: the explicit step alone is 4e-5 off the task there
    via = [(1.0, 0.0, 0.0), (1.0, 0.6, 0.0), (0.6, 0.6, 0.0), (0.6, 0.2, 0.0)]
    traj = TaskTrajectory.lspb(PLANAR, via, [1.5] * 3, 0.03)
    seed = [np.pi / 3, -2 * np.pi / 3, np.pi / 3, 0.0, 0.0]
    nom = plan_nominal(rrrtt, PLANAR, traj, seed, NominalSettings(0.001, (1.0,) * 5))
    assert nom.filter_error > 1e-5
    assert _fk_errors(rrrtt, PLANAR, nom.q, nom.x).max() <= 1e-8


def test_the_penalty_fades_in_without_an_impulse(rrrtt):
    # a path that starts at rest, from a pose whose micro joints are outside the penalty's
    # dead zone: applied in full from the first sample, the null-space term makes the
    # joints start at 1.7 m/s while the tool is at rest; faded in, they start at rest
    via = [(1.0, 0.0, 0.0), (1.0, 0.6, 0.0), (0.6, 0.6, 0.0)]
    traj = TaskTrajectory.lspb(PLANAR, via, [0.5, 0.5], 0.05, start_at_rest=True)
    pen = JointLimitPenalty((3, 4), (-0.1, -0.1), (0.1, 0.1))
    q1, q2 = np.pi / 3 + 0.1, -2 * np.pi / 3
    elbow = np.array([np.cos(q1) + np.cos(q1 + q2), np.sin(q1) + np.sin(q1 + q2)])
    q0 = np.array([q1, q2, -(q1 + q2), *(np.array([1.0, 0.0]) - elbow)])  # tool on via 0
    assert np.abs(q0[3:]).max() > 0.05  # outside the dead zone (+-0.05 m)
    out = {}
    for ramp in (0.0, 0.1, 0.3):
        s = NominalSettings(0.001, (100.0, 100.0, 1.0, 1.0, 1.0), 0.25, pen, ramp=ramp)
        nom = plan_nominal(rrrtt, PLANAR, traj, None, s, q_start=q0)
        v, a, j = motion_rates(nom.q[:600], 0.001)
        out[ramp] = (np.abs(v[:3]).max(), np.abs(a[1:5]).max(), np.abs(j).max())
    assert out[0.0][0] > 1.0 and out[0.1][0] < 1e-3  # start speed [m/s]
    assert out[0.1][1] < 0.02 * out[0.0][1]  # start acceleration
    assert out[0.3][2] < out[0.1][2] < out[0.0][2]  # a longer fade, a smaller jerk


def test_planar6_and_the_gantry_arm_plan_inside_their_limits(tmp_path):
    for name in ("planar6_square", "gantry_arm_pose"):
        result = _plan(_config(tmp_path, name=name))
        p = result.problem
        lim = JointLimits.of_robot(p.robot)
        _inside(p.robot, result.q, p.settings.period, lim)
        assert _fk_errors(p.robot, p.task, result.q[::5], result.nominal.x[::5]).max() <= 1e-5
        assert result.plan_cost.cost <= result.nominal_cost.cost * 1.05
        assert p.robot.name == {"planar6_square": "planar6", "gantry_arm_pose": "gantry_arm"}[name]
        assert (URDF / f"{p.robot.name}.urdf").is_file()


def test_a_continuous_joint_turns_past_a_full_circle():
    # kinova's base joint is continuous: the path circles the base one and a quarter times
    robot = Robot.from_example("kinova")
    assert robot.continuous[0] and robot.lower[0] == -np.inf
    task = TaskSpace("position")
    p0 = robot.placement(np.array([0.0, 3.0, 1.5, 0.0, 3.0, 0.0])).translation
    rad, a0 = np.hypot(p0[0], p0[1]), np.arctan2(p0[1], p0[0])
    via = [[rad * np.cos(a0 + a), rad * np.sin(a0 + a), p0[2]] for a in np.linspace(0, 7.85, 11)]
    traj = TaskTrajectory.lspb(task, via, [0.1] * 10, 0.02)
    nom = plan_nominal(robot, task, traj, None, NominalSettings(0.001, (1.0,) * 6))
    assert np.ptp(nom.q[:, 0]) > 2 * np.pi  # more than a whole turn, no limit in the way
    assert _fk_errors(robot, task, nom.q[::5], nom.x[::5]).max() <= 1e-5
    lim = JointLimits.of_robot(robot)
    bounded = np.isfinite(lim.lower)
    assert np.all(nom.q[:, bounded] >= lim.lower[bounded])
    assert np.all(nom.q[:, bounded] <= lim.upper[bounded])


@pytest.mark.parametrize("seed, index", [(1, 24), (0, 10), (2, 71)])
def test_a_path_too_fast_from_the_preferred_start_plans_from_another(seed, index):
    """Three of the gantry paths below, refused from the middle of the strokes (a stage
    held at its stroke end), plan from another start pose on their first via point: on
    the path at every sample and inside the limits."""
    from conftest import bench_random_problem

    result = plan(bench_random_problem("gantry_arm", seed, index), optimize=False)
    assert result.nominal.starts_tried > 1
    p = result.problem
    lim = p.settings.limits_of(p.robot)
    _inside(p.robot, result.q, p.settings.period, lim)
    assert _fk_errors(p.robot, p.task, result.q, result.nominal.x).max() <= 1e-8


@pytest.mark.parametrize("seed, index", [(1, 14), (1, 24), (0, 10), (2, 71)])
def test_a_speed_error_names_a_joint_that_needs_more_than_its_limit(seed, index):
    """bench_random's gantry paths that are too fast where a stage is held at its stroke
    end. The joint the error names needs more than its speed limit with the held joints
    standing still (path 14 named wrist_2 at 0.07 rad/s against 3.2, where elbow_joint
    needs 6.3 against 3.15; path 71 (seed 2) named stage_y at 0.26 m/s against 0.5, 4e-5 m
    from its stroke end), is not one of them, and the two speeds it gives differ."""
    import re

    from conftest import bench_random_problem

    problem = _preferred_start_pinned(bench_random_problem("gantry_arm", seed, index))
    with pytest.raises(LimitError, match="too fast for the joint speed limits") as e:
        plan(problem, optimize=False)
    v = e.value.violation
    assert e.value.held and v.name not in e.value.held
    assert abs(v.value) > v.limit and v.ratio > 1.0
    # the speed it names was planned again: it fits there, or does not at any speed tried
    traj = problem.trajectory
    now = max(traj.speeds[s] for s in traj.where(e.value.time)[1])
    said = re.search(
        r"it fits (?:there )?at (\S+) m/s instead of (\S+) m/s|it fits only below (\S+) m/s "
        r"\(lower trajectory\.speeds\[\d\]; planned again at .* m/s: too fast there each time\); "
        r"with \[.*\] at their position limits",
        str(e.value),
    )
    assert said is not None, str(e.value)
    fit, shown, below = said.groups()
    assert float(fit or below) < 0.8 * now and (shown is None or float(shown) == round(now, 3))
    assert (e.value.fit_speed is None) == (fit is None)


def test_the_null_space_term_gives_way_where_it_blocks_the_path():
    """bench_random's gantry path 78 (seed 2): at 10.8 s, with stage_x and stage_y at their
    stroke ends, the joint-limit penalty's null-space term pushes the joints that are left
    to their speed bounds and the others could no longer carry the path: it was refused as
    too fast, although it fits at its full speed without the term. Now the term gives way
    there and the path is planned, on the path and inside the limits at every sample."""
    from conftest import bench_random_problem

    result = plan(bench_random_problem("gantry_arm", 2, 78), optimize=False)
    assert result.nominal.saturated > 0  # the bounds did bind
    assert not result.usage_nominal.violations
    assert result.plan_tracking_error < 1e-9  # optimize=False: the plan is the nominal


@pytest.mark.parametrize("power", [1, 2, 3])
@pytest.mark.parametrize("b", [0.0, 0.5, 0.985, 0.999])
def test_the_next_speed_lands_a_rate_a_v_p_plus_b_inside(power, b):
    # the hint's model: a fraction a v^p + b (b: null-space motion, the same at any speed);
    # from two measured points the speed found brings it inside, at 0.99 or, for a b near
    # the limit, halfway from b to it; a b at or past the limit, or a rate that does not
    # fall with the speed, has no speed
    from mjplan.planner import _between, _next_speed

    a = (1.3 - b) / 1.0**power  # 1.3 of the limit at 1 m/s

    def rate(v):
        return a * v**power + b

    points = [(1.0, rate(1.0)), (0.97, rate(0.97))]  # both outside the limit
    assert rate(0.97) > 1.0
    v = _next_speed(points, power)
    assert v is not None and 0.0 < v < 0.97
    assert rate(v) == pytest.approx(0.5 * (1 + b) if b > 0.98 else 0.99, abs=1e-12)
    assert rate(v) < 1.0
    # from one point it is the v^p scaling alone (b = 0)
    v1 = _next_speed(points[:1], power)
    assert v1 == pytest.approx((0.99 / 1.3) ** (1 / power), rel=1e-12)
    # between a speed that fits and one that does not, on the same model: the fraction
    # 0.99 (or where it fits already, where it fits)
    slow = 0.5 * v
    mid = _between((0.97, rate(0.97)), (slow, rate(slow)), power)
    assert slow <= mid < 0.97
    assert rate(mid) == pytest.approx(max(0.99, rate(slow)), abs=1e-12)
    assert _next_speed([(1.0, 1.2), (0.9, 1.2)], power) is None  # does not fall
    assert _next_speed([(1.0, 1.2 + 0.1), (0.9, 1.2 + 0.1 * 0.9**power)], power) is None  # b 1.2


def test_a_window_ending_on_a_held_position_limit_is_spliced_on_it():
    # a random planar6 path (bench_random's ranges, seed [22, 3]) with acceleration and jerk
    # limits at 0.95 and 0.6 of what its unlimited plan uses: the window ending at 2.064 s
    # joins the nominal where joint3 is held at its upper stroke end, and its samples there
    # landed 2.4e-8 of the half-stroke past it, which no raised margin moved; the plan was
    # refused with "joint3 passes its position limit 0.4 m ...: 0.4 m"
    config, tpath = bench_random_config("planar6", 22, 3)
    config["limits"] = {
        "acceleration": {"joint1": 4.678, "joint2": 1.901, "joint3": 4.272, "joint4": 8.279,
                         "joint5": 4.001, "joint6": 8.997},
        "jerk": {"joint1": 124.2, "joint2": 52.75, "joint3": 106.8, "joint4": 212.6,
                 "joint5": 112.8, "joint6": 246.4},
    }  # fmt: skip
    result = plan(build_config(config, tpath))
    lim = result.problem.settings.limits_of(result.problem.robot)
    assert (result.q >= lim.lower).all() and (result.q <= lim.upper).all()
    assert (result.q[:, 2] == lim.upper[2]).any()  # it rides the limit, exactly on it
    _, acc, jerk = motion_rates(result.q, result.problem.settings.period)
    assert (np.abs(acc) <= lim.acceleration * (1 + 1e-9)).all()
    assert (np.abs(jerk) <= lim.jerk * (1 + 1e-9)).all()
    # on the path but for the joint's share of the snap: 2.4e-8 of its 0.2 m half-stroke
    assert result.plan_tracking_error < 1e-8


def test_the_checks_of_a_hint_stop_at_their_time(monkeypatch):
    # the rrrtt path of the test above, with no time for checks: only the first plan of
    # each kind is made, the speed estimate's and the first remedy's (a ramp three times
    # as long), and the error still says only what those plans showed
    import mjplan.planner as planner

    config, tpath = bench_random_config("rrrtt", 21, 0)
    config["trajectory"]["speeds"] = [round(0.75 * v, 3) for v in config["trajectory"]["speeds"]]
    config["limits"] = {"jerk": {"joint2": 3.48}}
    problem = build_config(config, tpath)
    calls = []
    once = planner._plan_once

    def counted(*args, **kwargs):
        calls.append(args[0])
        return once(*args, **kwargs)

    monkeypatch.setattr(planner, "_plan_once", counted)
    monkeypatch.setattr(planner, "HINT_TIMES", 0.0)
    monkeypatch.setattr(planner, "_HINT_MIN_S", 0.0)
    with pytest.raises(
        LimitError,
        match=r"lowering the speed does not help there \(planned again at 0\.\d+ m/s: 1\.\d+ of "
        r"the limit\); .*: it fits with planner\.ramp = 0\.3 s \(planned again: inside every "
        r"limit\)$",
    ):
        plan(problem)
    assert len(calls) == 3  # the plan, the speed's first check and the ramp's


def test_a_splice_may_not_pass_a_limit_of_a_joint_the_plan_keeps_there():
    # each joint and kind of limit on its own: the plan passes a's jerk limit 1.7 times
    # around the window; a window that keeps a's but passes b's stroke end, or b's jerk
    # limit (which the plan keeps there), is refused. With one allowance for every limit
    # (the plan's worst, 1.7) both were spliced: a random planar6 path with jerk limits was
    # spliced 3.9 % past a stroke end
    from mjplan.planner import _splice_refusal

    lim = JointLimits(
        ("a", "b"),
        np.array([-1.0, -1.0]),
        np.array([1.0, 1.0]),
        np.array([np.inf, np.inf]),
        np.array([np.inf, np.inf]),
        np.array([1000.0, 1000.0]),
        (False, False),
    )
    T = 0.01
    t = np.arange(40) * T
    smooth = np.column_stack([0.1 * np.sin(t), np.full(t.size, 0.95)])
    old = smooth.copy()
    old[20, 0] += 1.7 * 1000.0 * T**3  # a one-sample bump: a's jerk 1.7 times its limit
    usage = limit_usage(old, T, lim)
    assert usage.fraction["jerk"][0] == pytest.approx(1.7, rel=1e-2)
    past_stroke = smooth.copy()  # b through 1.04, smoothly: its jerk well inside
    past_stroke[:, 1] += 0.09 * np.exp(-(((t - 0.2) / 0.1) ** 2))
    jerky = smooth.copy()
    jerky[20, 1] += 1.2 * 1000.0 * T**3
    for trial, kind in ((past_stroke, "position"), (jerky, "jerk")):
        new = limit_usage(trial, T, lim)
        assert new.worst_ratio() < usage.worst_ratio()  # what the one allowance let through
        why = _splice_refusal(None, None, trial, None, usage, new, lim)
        assert why is not None and why.startswith(
            f"kept nominal: the optimized window passes the {kind} limit of b"
        ), why
