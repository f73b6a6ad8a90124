"""End to end: configs -> `mjplan run` -> files, checked from the files alone."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yaml
from conftest import ROOT

from mjplan.cli import main
from mjplan.config import ConfigError, load_config
from mjplan.exceptions import MjplanError, ShapeError
from mjplan.io import read_csv
from mjplan.nominal import SingularityError
from mjplan.planner import UnreachableError, build, plan
from mjplan.robot import Robot
from mjplan.tasks import TaskSpace
from mjplan.trajectory import TrajectoryError

CONFIGS = sorted((ROOT / "configs").glob("*.yaml"))


def test_five_configs_exist():
    names = {p.stem for p in CONFIGS}
    assert names >= {
        "rrrtt_unconstrained",
        "rrrtt_constrained",
        "rrrrr_unconstrained",
        "rrrrr_constrained",
        "panda_pose",
    }


@pytest.fixture(scope="module", params=[p.stem for p in CONFIGS])
def run_dir(request, tmp_path_factory):
    out = tmp_path_factory.mktemp("runs") / request.param
    assert (
        main(["run", str(ROOT / "configs" / f"{request.param}.yaml"), "--out", str(out), "--quiet"])
        == 0
    )
    return out


def _robot_from_report(report):
    cfg = load_config(report["config"])
    return build(cfg).robot


def test_tool_tracks_task_csv_by_forward_kinematics(run_dir):
    report = json.loads((run_dir / "report.json").read_text())
    task = TaskSpace(report["task_space"])
    task_header, task_rows = read_csv(run_dir / "task.csv")
    nom_header, nom_rows = read_csv(run_dir / "nominal.csv")
    assert task_header == ["t", *task.value_names]
    assert nom_header == ["t", *report["joints"]]
    np.testing.assert_array_equal(task_rows[:, 0], nom_rows[:, 0])
    robot = _robot_from_report(report)
    assert robot.joint_names == report["joints"]
    worst = 0.0
    for x_row, q_row in zip(task_rows, nom_rows, strict=True):
        x = task.value(robot.placement(q_row[1:]))
        if task.name == "axis":  # position, and the angle between the tool axes [rad]
            n, n_d = x[3:], x_row[4:]
            angle = np.arctan2(np.linalg.norm(np.cross(n, n_d)), n @ n_d)
            d = float(np.hypot(np.linalg.norm(x[:3] - x_row[1:4]), angle))
        else:
            d = float(np.linalg.norm(task.error(x, x_row[1:])))
        assert np.isfinite(d)
        worst = max(worst, d)
    assert worst <= 1e-5


def test_report_contents(run_dir):
    report = json.loads((run_dir / "report.json").read_text())
    for key in (
        "config",
        "robot",
        "joints",
        "T",
        "Q",
        "task_space",
        "tool_frame",
        "nominal",
        "windows",
        "timings",
    ):
        assert key in report
    assert set(report["nominal"]) >= {"cost", "peak"}
    assert set(report["timings"]) >= {"nominal_s", "total_s"}
    assert len(report["Q"]) == len(report["joints"])
    _, nom_rows = read_csv(run_dir / "nominal.csv")
    # the report's cost is the five-point measure of the written samples
    from mjplan.metrics import instantaneous_cost, jerk_cost

    c = jerk_cost(instantaneous_cost(nom_rows[:, 1:], report["T"], report["Q"]), report["T"])
    assert c.cost == pytest.approx(report["nominal"]["cost"], rel=1e-6)
    assert c.peak == pytest.approx(report["nominal"]["peak"], rel=1e-6)
    for w in report["windows"]:
        assert 0 <= w["t0"] < w["tf"] <= nom_rows[-1, 0]


# --------------------------------------------------------------------------- bad input
def _config(tmp_path, name="rrrtt_constrained", **changes):
    data = yaml.safe_load((ROOT / "configs" / f"{name}.yaml").read_text())
    data["robot"]["urdf"] = (
        str(ROOT / "urdf" / Path(data["robot"]["urdf"]).name) if "urdf" in data["robot"] else None
    )
    if data["robot"]["urdf"] is None:
        del data["robot"]["urdf"]
    for path, value in changes.items():
        node = data
        keys = path.split("__")
        for k in keys[:-1]:
            node = node[k]
        node[keys[-1]] = value
    p = tmp_path / "cfg.yaml"
    p.write_text(yaml.safe_dump(data))
    return p


def _plan(path):
    return plan(build(load_config(path)))


def test_unknown_key_names_key_and_file(tmp_path):
    p = _config(tmp_path, trajectory__speedz=[1])
    with pytest.raises(ConfigError, match=r"\['trajectory.speedz'\] in .*cfg.yaml.*valid keys"):
        load_config(p)


def test_wrong_type_names_key_and_file(tmp_path):
    p = _config(tmp_path, planner__period="fast")
    with pytest.raises(ConfigError, match=r"key 'planner.period' in .*cfg.yaml: expected a number"):
        load_config(p)
    p = _config(tmp_path, task_space="joint")
    with pytest.raises(
        ConfigError, match=r"'joint' is not one of \['planar', 'position', 'pose', 'axis'\]"
    ):
        load_config(p)


def test_unreachable_via_point(tmp_path):
    via = [[1, 0, 0], [1, 1.5, 0], [8.0, 1.5, 0], [1, 0, 0]]  # 2 m of arm + 3 m strokes
    p = _config(tmp_path, trajectory__via=via, trajectory__speeds=[1, 1, 1])
    with pytest.raises(
        UnreachableError,
        match=r"via point 2 \[8\.0, 1\.5, 0\.0\] is out of reach.*within its joint limits.*"
        r"task error of 1\.98\de\+00 with \['joint4', 'joint5'\] at their limits",
    ) as e:
        _plan(p)
    # 2 m of arm and both 3 m strokes at their ends reach 2 + 3 sqrt(2) = 6.24 m of 8.14 m
    assert e.value.index == 2 and e.value.residual > 1.9
    assert e.value.pinned == ("joint4", "joint5")
    # beyond any joint values: the projection itself fails
    via = [[3.0, 0.0, 0.0], [10.0, 0.0, 0.0]]
    p = _config(tmp_path, name="rrrrr_unconstrained", trajectory__via=via, trajectory__speeds=[1.0])
    with pytest.raises(
        UnreachableError, match=r"via point 1 \[10\.0, 0\.0, 0\.0\].*task error of 5\.6"
    ):
        _plan(p)


def test_period_not_positive(tmp_path):
    with pytest.raises(ConfigError, match=r"'planner.period' .*0\.0 is out of range.* in \(0, 1\]"):
        _plan(_config(tmp_path, planner__period=0.0))


def test_bad_Q(tmp_path):
    with pytest.raises(ShapeError, match=r"planner.Q = \[1.0, 1.0\] must have 5 entries"):
        _plan(_config(tmp_path, planner__Q=[1.0, 1.0]))
    with pytest.raises(ConfigError, match=r"'planner.Q\[2\]' .*-1\.0 is out of range.*> 0"):
        _plan(_config(tmp_path, planner__Q=[1.0, 1.0, -1.0, 1.0, 1.0]))
    with pytest.raises(ConfigError, match=r"'planner.Q.joint2' .*-1\.0 is out of range.*> 0"):
        _plan(_config(tmp_path, planner__Q={"joint2": -1.0}))
    with pytest.raises(ShapeError, match=r"planner.Q names 'stage_\*', which matches no chain"):
        _plan(_config(tmp_path, planner__Q={"stage_*": 20.0}))
    with pytest.raises(ConfigError, match=r"'planner.Q' .*expected a list of a number or a map"):
        _plan(_config(tmp_path, planner__Q=5.0))


def test_Q_by_joint_name_and_pattern(tmp_path):
    """A mapping weighs joints by name or pattern, later entries winning, the rest 1."""
    from mjplan.planner import joint_weights

    problem = build(load_config(_config(tmp_path, planner__Q={"joint*": 100.0, "joint4": 1.0})))
    assert problem.settings.Q == (100.0, 100.0, 100.0, 1.0, 100.0)
    robot = problem.robot
    assert joint_weights(robot, {"joint[45]": 2.0}) == (1.0, 1.0, 1.0, 2.0, 2.0)
    assert joint_weights(robot, [3.0] * 5) == (3.0,) * 5


def test_penalty_joint_missing(tmp_path):
    with pytest.raises(ShapeError, match=r"penalty names joint 'joint9'.*\['joint1'"):
        _plan(_config(tmp_path, planner__penalty={"joint9": [-0.1, 0.1]}))


def test_trajectory_errors_through_the_config(tmp_path):
    with pytest.raises(ConfigError, match=r"'trajectory.speeds\[0\]' .*-1\.0 is out of range"):
        _plan(_config(tmp_path, trajectory__speeds=[-1.0, 1, 1, 1, 1]))
    with pytest.raises(TrajectoryError, match="larger than half of segment"):
        _plan(_config(tmp_path, trajectory__blend_radius=0.5))


def test_singularity_is_named(tmp_path):
    # RRRRR reaches 4.4 m stretched out; at 4.39 m from the base the macro arm is straight
    # and the smallest singular value falls to about 0.24, below the configured 0.3
    via = [[3.0, 0.0, 0.0], [4.39, 0.0, 0.0], [3.0, 0.5, 0.0]]
    p = _config(
        tmp_path,
        name="rrrrr_unconstrained",
        trajectory__via=via,
        trajectory__speeds=[1.0, 1.0],
        planner__sigma_min=0.3,
        planner__seed=[0.3, -0.6, 0.3, 0.0, 0.0],
    )
    with pytest.raises(
        SingularityError,
        match=r"singularity at t = \d+\.\d+ s \(the blend at via point 1\): smallest singular",
    ) as e:
        _plan(p)
    assert 1.0 < e.value.time < 1.5 and 0.2 < e.value.sigma_min < 0.3


def test_failed_run_writes_nothing(tmp_path, capsys):
    out = tmp_path / "out"
    p = _config(tmp_path, trajectory__blend_radius=0.5)
    assert main(["run", str(p), "--out", str(out)]) == 2
    assert "larger than half of segment" in capsys.readouterr().err
    assert not out.exists()
    assert list(tmp_path.iterdir()) == [p]  # no temporary folder left behind


def test_rerun_replaces_the_folder_whole(tmp_path):
    out = tmp_path / "out"
    p = _config(tmp_path)
    assert main(["run", str(p), "--out", str(out), "--quiet"]) == 0
    (out / "figures").mkdir()  # figures of the old plan: they go with it
    (out / "figures" / "cost.png").write_bytes(b"old")
    assert main(["run", str(p), "--out", str(out), "--quiet"]) == 0
    assert sorted(f.name for f in out.iterdir()) == [
        "nominal.csv",
        "plan.csv",
        "report.json",
        "task.csv",
    ]
    assert sorted(f.name for f in tmp_path.iterdir()) == ["cfg.yaml", "out"]


def test_errors_are_mjplan_errors():
    for cls in (ConfigError, UnreachableError, SingularityError, TrajectoryError):
        assert issubclass(cls, MjplanError)


def test_keys_reference_is_in_the_readme(capsys):
    assert main(["keys"]) == 0
    table = capsys.readouterr().out.strip()
    assert table in (ROOT / "README.md").read_text()


def test_panda_pose_runs_with_r_equal_one():
    cfg = load_config(ROOT / "configs" / "panda_pose.yaml")
    problem = build(cfg)
    assert isinstance(problem.robot, Robot)
    assert problem.task.redundancy(problem.robot.nq) == 1
    R = pin.Quaternion(*np.roll(problem.trajectory.via[0, 3:], 1)).toRotationMatrix()
    np.testing.assert_allclose(R[:, 2], [0, 0, -1], atol=1e-6)  # tool z axis points down


@pytest.mark.parametrize("config", CONFIGS, ids=lambda p: p.stem)
def test_every_config_plans_without_its_seed(config, tmp_path):
    # the start is found inside the limits: a seed is a preference, never a requirement
    data = yaml.safe_load(config.read_text())
    data.get("planner", {}).pop("seed", None)
    p = tmp_path / config.name
    if "urdf" in data["robot"]:
        data["robot"]["urdf"] = str(config.parent / data["robot"]["urdf"])
    if "file" in data["trajectory"]:
        data["trajectory"]["file"] = str(config.parent / data["trajectory"]["file"])
    p.write_text(yaml.safe_dump(data))
    result = _plan(p)
    problem = result.problem
    assert problem.seed is None
    lim = problem.settings.limits_of(problem.robot)
    start = result.nominal.q_start
    assert np.all(start >= lim.lower) and np.all(start <= lim.upper)
    task = problem.task
    x0 = task.value(problem.robot.placement(result.q[0]))
    assert np.linalg.norm(task.error(x0, problem.trajectory.via[0])) <= 1e-10
    assert result.plan_tracking_error <= 1e-5
    assert not result.usage_plan.violations


def test_csv_numbers_are_python_reprs_and_read_back_exactly(tmp_path):
    """Every number in a run CSV is repr's text, also where orjson's differs from it."""
    from mjplan.io import csv_rows

    rng = np.random.default_rng(7)
    bits = rng.integers(0, 2**63, size=(4000, 5), dtype=np.int64).view(np.float64)
    bits[~np.isfinite(bits)] = 1.5
    scaled = rng.normal(size=(4000, 5)) * 10.0 ** rng.integers(-12, 20, size=(4000, 5))
    special = np.array(
        [
            [0.0, -0.0, 1e16, 9999999999999998.0, 1e15],
            [1e-4, 9.999999999999999e-05, 5e-05, 1e-07, -3.2e-09],
            [5e-324, 2.2250738585072014e-308, 1.7976931348623157e308, 0.1 + 0.2, 0.003],
            [np.nan, np.inf, -np.inf, 1.0, -123.0],
        ]
    )
    a = np.vstack([bits, -bits, scaled, special])
    text = csv_rows(a)
    expected = "".join(",".join(map(repr, row)) + "\n" for row in a.tolist()).encode()
    assert text == expected
    assert csv_rows(a[:, :0][:0]) == b""
    path = tmp_path / "a.csv"
    path.write_bytes(b"a,b,c,d,e\n" + csv_rows(a[:-1]))  # loadtxt reads the finite ones back
    np.testing.assert_array_equal(np.loadtxt(path, delimiter=",", skiprows=1), a[:-1])


def test_a_problem_made_in_code_refuses_what_a_config_would(rrrtt):
    """Problem.create checks the settings a config's ranges check, naming each value."""
    from mjplan.exceptions import ShapeError, TaskSpaceError
    from mjplan.planner import Problem
    from mjplan.tasks import TaskSpace
    from mjplan.trajectory import TaskTrajectory

    planar = TaskSpace("planar")
    traj = TaskTrajectory.lspb(planar, [(1, 0, 0), (1, 0.5, 0), (0.6, 0.5, 0)], [1, 1], 0.05)
    Problem.create(rrrtt, planar, traj, lead=0.0, threshold=0.0, workers=1)  # the edges pass
    for bad, match in (
        ({"lead": -1.0}, "lead = -1.0 must be a finite number >= 0"),
        ({"lead": float("nan")}, "lead = nan"),
        ({"threshold": float("nan")}, "threshold = nan"),
        ({"threshold": "a"}, "threshold = 'a' must be a number"),
        ({"workers": 0}, "workers = 0 must be None"),
        ({"workers": 2.5}, "workers = 2.5"),
        ({"workers": True}, "workers = True"),
    ):
        with pytest.raises(ShapeError, match=match):
            Problem.create(rrrtt, planar, traj, **bad)
    with pytest.raises(ShapeError, match="built for the 'planar' task space, the problem's is"):
        Problem.create(rrrtt, TaskSpace("position"), traj)
    # what build() refuses or makes of a config: a task direction RRRTT cannot move along,
    # and a path without an end at rest lasting whole periods
    position = TaskSpace("position")
    line = TaskTrajectory.lspb(position, [(1, 0, 0), (1, 0.5, 0)], [1.0], 0.05)
    with pytest.raises(TaskSpaceError, match="along z of the position task space"):
        Problem.create(rrrtt, position, line)
    flying = TaskTrajectory.lspb(planar, [(1, 0, 0), (1, 0.5, 0), (0.6, 0.5, 0)], [0.7, 1], 0.05)
    assert abs(flying.duration / 0.001 - round(flying.duration / 0.001)) > 0.1
    made = Problem.create(rrrtt, planar, flying, period=0.001).trajectory
    assert made.period == 0.001 and made.speed_factor < 1.0
    assert abs(made.duration / 0.001 - round(made.duration / 0.001)) < 1e-9
    np.testing.assert_array_equal(made.speeds, flying.speeds)
