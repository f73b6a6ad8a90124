"""Chapter 6: pole placement, the compensator filter, disturbed kinematics, the study."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yaml

from mjplan.cli import main
from mjplan.compensator import (
    Compensator,
    PoleError,
    compensator_gains,
    integrator_chain,
    plan_reference,
    self_motion_poles,
)
from mjplan.config import ConfigError, from_dict, load_config
from mjplan.disturbance import (
    TABLE_6_1_LENGTH_STD,
    TABLE_6_1_OFFSET_STD,
    DisturbanceError,
    KinematicErrors,
    Sensor,
    disturbed_robot,
    perturb,
    sample_errors,
)
from mjplan.exceptions import MjplanError
from mjplan.planner import build, plan
from mjplan.robot import Robot
from mjplan.study import simulate
from mjplan.tasks import TaskSpace

ROOT = Path(__file__).resolve().parents[1]
PLANAR = TaskSpace("planar")
Q5 = np.array([100.0, 100.0, 1.0, 1.0, 1.0])


# ------------------------------------------------------------------------ gains
@pytest.mark.parametrize("T", [0.001, 0.004])
def test_dead_beat_gains_match_the_closed_forms(T: float) -> None:
    g = compensator_gains(T)
    np.testing.assert_allclose(g.task, [-1 / T**3, -2 / T**2, -11 / (6 * T)], rtol=1e-9)
    A, B = integrator_chain(3, T)
    M = A + np.outer(B, g.task)
    # all three poles at zero: the closed loop is nilpotent
    assert np.abs(np.linalg.matrix_power(M, 3)).max() < 1e-9 * np.abs(M).max()


def test_self_motion_defaults_match_the_corrected_reading_notes() -> None:
    T = 0.001
    p = self_motion_poles(T)
    assert p[0] == pytest.approx(complex(0.978, 0.0219), abs=6e-4)
    g = compensator_gains(T)
    # READING-NOTES 7: K_v ~ -9.6e-4 / T^2 and K_a ~ -0.043 / T (the text prints e+4)
    assert g.self_motion[0] * T**2 == pytest.approx(-9.65e-4, rel=5e-3)
    assert g.self_motion[1] * T == pytest.approx(-0.0435, rel=5e-3)


@pytest.mark.parametrize(
    "task_poles, sm",
    [
        ((0.5, 0.2, -0.3), (0.9, 0.8)),
        ((0.6 + 0.3j, 0.6 - 0.3j, 0.1), (0.95 + 0.02j, 0.95 - 0.02j)),
    ],
)
def test_closed_loop_poles_are_the_requested_ones(task_poles: tuple, sm: tuple) -> None:
    T = 0.002
    g = compensator_gains(T, task_poles, sm)
    for order, K, want in ((3, g.task, task_poles), (2, g.self_motion, sm)):
        A, B = integrator_chain(order, T)
        got = np.sort_complex(np.linalg.eigvals(A + np.outer(B, K)))
        np.testing.assert_allclose(got, np.sort_complex(np.array(want)), atol=1e-7)


@pytest.mark.parametrize(
    "task_poles, sm, match",
    [
        ((1.0, 0.0, 0.0), None, "on or outside the unit circle"),
        ((0.0, -1.2, 0.0), None, "on or outside the unit circle"),
        ((0.0, 0.0, 0.0), (0.6 + 0.9j, 0.6 - 0.9j), "on or outside"),
        ((0.5 + 0.1j, 0.5 + 0.1j, 0.0), None, "conjugate pairs"),
        ((0.0, 0.0), None, "need 3 poles"),
    ],
)
def test_unstable_or_malformed_poles_are_refused(
    task_poles: tuple, sm: tuple | None, match: str
) -> None:
    with pytest.raises(PoleError, match=match):
        compensator_gains(0.001, task_poles, sm)


def test_config_with_an_unstable_pole_is_refused_before_planning() -> None:
    cfg = load_config(ROOT / "configs" / "rrrrr_constrained.yaml")
    data = yaml.safe_load((ROOT / "configs" / "rrrrr_constrained.yaml").read_text())
    data["compensator"]["task_poles"] = [0.0, 1.5, 0.0]
    data["robot"]["urdf"] = str(ROOT / "urdf" / "rrrrr.urdf")
    with pytest.raises(ConfigError, match=r"'compensator.task_poles\[1\]'.*1\.5.*\(-1, 1\)"):
        build(from_dict(data))
    assert cfg.compensator.length_std == TABLE_6_1_LENGTH_STD


# ------------------------------------------------------------------------ disturbed robot
def test_offsets_shift_the_joint_values(rrrrr: Robot) -> None:
    rng = np.random.default_rng(3)
    offsets = rng.normal(0, 0.01, 5)
    bad = disturbed_robot(rrrrr, KinematicErrors(offsets, np.zeros(5)))
    for _ in range(5):
        q = rng.uniform(-2, 2, 5)
        a, b = bad.placement(q), rrrrr.placement(q + offsets)
        np.testing.assert_allclose(a.homogeneous, b.homogeneous, atol=1e-13)


def test_length_errors_stretch_the_links(rrrrr: Robot) -> None:
    lengths = np.array([0.03, -0.01, 0.002, -0.004, 0.0])
    bad = disturbed_robot(rrrrr, KinematicErrors(np.zeros(5), lengths))
    q = np.array([0.3, -0.7, 1.1, 0.4, -0.2])

    def origins(robot: Robot) -> np.ndarray:
        pin.forwardKinematics(robot.model, robot.data, q)
        pts = [robot.data.oMi[j].translation.copy() for j in range(1, 6)]
        return np.array([*pts, robot.placement(q).translation])

    d_nom = np.linalg.norm(np.diff(origins(rrrrr), axis=0), axis=1)
    d_bad = np.linalg.norm(np.diff(origins(bad), axis=0), axis=1)
    np.testing.assert_allclose(d_bad - d_nom, lengths, atol=1e-13)
    assert not np.allclose(bad.placement(q).translation, rrrrr.placement(q).translation)


def test_sampled_errors_are_seeded_and_refuse_a_zero_length_link(rrrrr: Robot) -> None:
    a = sample_errors(rrrrr, TABLE_6_1_OFFSET_STD, TABLE_6_1_LENGTH_STD, np.random.default_rng(7))
    b = sample_errors(rrrrr, TABLE_6_1_OFFSET_STD, TABLE_6_1_LENGTH_STD, np.random.default_rng(7))
    np.testing.assert_array_equal(a.offsets, b.offsets)
    assert a.lengths[4] == 0.0 and np.all(a.lengths[:4] != 0.0)
    with pytest.raises(DisturbanceError, match="zero length"):
        sample_errors(rrrrr, TABLE_6_1_OFFSET_STD, [0.02] * 5, np.random.default_rng(0))
    with pytest.raises(DisturbanceError, match="5 finite standard deviations"):
        sample_errors(rrrrr, [0.001] * 4, TABLE_6_1_LENGTH_STD, np.random.default_rng(0))


def test_sensor_delay_and_noise(rrrrr: Robot) -> None:
    qs = [np.full(5, 0.1 * k) for k in range(6)]
    truth = [PLANAR.value(rrrrr.placement(q)) for q in qs]
    sensor = Sensor(rrrrr, PLANAR, delay=2)
    reads = [sensor.read(q) for q in qs]
    for k in range(6):
        np.testing.assert_array_equal(reads[k], truth[max(0, k - 2)])
    noisy = Sensor(rrrrr, PLANAR, noise_std=[1e-3, 2e-3, 0.0], rng=np.random.default_rng(1))
    errs = np.array([PLANAR.error(truth[0], noisy.read(qs[0])) for _ in range(4000)])
    np.testing.assert_allclose(errs.std(axis=0), [1e-3, 2e-3, 0.0], rtol=0.06, atol=1e-15)
    with pytest.raises(DisturbanceError, match="whole number"):
        Sensor(rrrrr, PLANAR, delay=-1)


def test_perturb_inverts_the_task_error(panda: Robot) -> None:
    pose = TaskSpace("pose")
    x = pose.value(panda.placement(np.full(panda.nq, 0.2)))
    e = np.array([1e-3, -2e-3, 5e-4, 1e-3, 2e-3, -3e-3])
    np.testing.assert_allclose(pose.error(x, perturb(pose, x, e)), e, atol=1e-12)


# ------------------------------------------------------------------------ the loop
@pytest.fixture(scope="module")
def nominal_plan() -> tuple[Robot, np.ndarray]:
    """The first 4 s of the constrained RRRRR nominal: three corners, fast to simulate."""
    problem = build(load_config(ROOT / "configs" / "rrrrr_constrained.yaml"))
    result = plan(problem, optimize=False)
    return problem.robot, result.nominal.q[:4000]


def test_zero_disturbance_gives_zero_correction(nominal_plan: tuple[Robot, np.ndarray]) -> None:
    robot, q = nominal_plan
    ref = plan_reference(robot, PLANAR, q, 0.001)
    gains = compensator_gains(0.001)
    sim = simulate(robot, PLANAR, ref, gains, Q5, rate_time_constant=0.01)
    assert sim.max_correction == 0.0  # exactly: the sensor reads what the model predicts
    np.testing.assert_array_equal(sim.q_command, q)
    # a disturbed copy with zero errors differs from the model by rounding only
    same = disturbed_robot(robot, KinematicErrors.zero(5))
    sim = simulate(same, PLANAR, ref, gains, Q5, rate_time_constant=0.01)
    assert sim.max_correction < 1e-12


@pytest.mark.parametrize("rate", [None, 0.01])
def test_corrected_command_puts_the_disturbed_tool_on_the_task(
    nominal_plan: tuple[Robot, np.ndarray], rate: float | None
) -> None:
    robot, q = nominal_plan
    errors = sample_errors(
        robot, TABLE_6_1_OFFSET_STD, TABLE_6_1_LENGTH_STD, np.random.default_rng([0, 2])
    )
    bad = disturbed_robot(robot, errors)
    ref = plan_reference(robot, PLANAR, q, 0.001)
    sim = simulate(bad, PLANAR, ref, compensator_gains(0.001), Q5, rate_time_constant=rate)
    # checked independently: Pinocchio on the disturbed model at the commanded joints
    planned = np.array([PLANAR.value(robot.placement(qk)) for qk in q])
    reached = np.array([PLANAR.value(bad.placement(c)) for c in sim.q_command])
    uncorrected = np.array([PLANAR.value(bad.placement(qk)) for qk in q])
    miss = np.linalg.norm(PLANAR.error_batch(reached, planned), axis=1).max()
    open_loop = np.linalg.norm(PLANAR.error_batch(uncorrected, planned), axis=1).max()
    assert open_loop > 0.01
    assert miss < (4e-4 if rate is None else 1e-4)
    assert miss == pytest.approx(sim.max_error, rel=1e-9)


def test_delayed_sensor_is_stable_with_the_predictor_only(
    nominal_plan: tuple[Robot, np.ndarray],
) -> None:
    robot, q = nominal_plan
    q = q[:1500]
    errors = sample_errors(
        robot, TABLE_6_1_OFFSET_STD, TABLE_6_1_LENGTH_STD, np.random.default_rng([0, 1])
    )
    bad = disturbed_robot(robot, errors)
    ref = plan_reference(robot, PLANAR, q, 0.001)
    gains = compensator_gains(0.001)
    out = {}
    for predict in (True, False):
        sensor = Sensor(bad, PLANAR, delay=3)
        sim = simulate(bad, PLANAR, ref, gains, Q5, sensor=sensor, predict=predict)
        out[predict] = sim
    assert out[True].max_error < 1e-3
    assert out[False].max_error > 1e-2  # dead-beat gains with a 3-period delay diverge


def test_the_delayed_loop_radius_is_the_growth_of_the_loop_it_describes(
    nominal_plan: tuple[Robot, np.ndarray],
) -> None:
    from mjplan.compensator import delayed_loop_radius, integrator_chain

    gains = compensator_gains(0.001)
    radius = {d: delayed_loop_radius(gains, d) for d in (0, 2, 3)}
    assert radius[0] < 1e-4 and radius[2] < 1.0 < radius[3]
    # independently: the chain stepped in time, fed back with the reading d periods late
    A, B = integrator_chain(3, 0.001)
    kxp, kxv, kxa = gains.task
    for d in (2, 3):
        state, past = np.array([1.0, 0.0, 0.0]), [1.0] * (d + 1)
        norms = []
        for _ in range(5000):
            u = kxp * past[0] + kxv * state[1] + kxa * state[2]
            state = A @ state + B * u
            past = [*past[1:], state[0]]
            norms.append(np.abs([*state, *past]).max())
        # the envelope over 200 periods, 2000 apart: a complex pair's phase averages out
        rate = (max(norms[-200:]) / max(norms[-2200:-2000])) ** (1 / 2000)
        assert rate == pytest.approx(radius[d], rel=1e-4)
    # and the robot's loop of the test above: stable at 2, diverging at 3
    robot, q = nominal_plan
    errors = sample_errors(
        robot, TABLE_6_1_OFFSET_STD, TABLE_6_1_LENGTH_STD, np.random.default_rng([0, 1])
    )
    bad = disturbed_robot(robot, errors)
    ref = plan_reference(robot, PLANAR, q[:1500], 0.001)
    miss = {}
    for d in (2, 3):
        sensor = Sensor(bad, PLANAR, delay=d)
        miss[d] = simulate(bad, PLANAR, ref, gains, Q5, sensor=sensor, predict=False).max_error
    assert miss[2] < 1e-3 < 1e-2 < miss[3]


def test_compensator_refuses_bad_state_and_runs_out_cleanly(
    nominal_plan: tuple[Robot, np.ndarray],
) -> None:
    robot, q = nominal_plan
    ref = plan_reference(robot, PLANAR, q[:10], 0.001)
    comp = Compensator(PLANAR, compensator_gains(0.001), ref)
    with pytest.raises(MjplanError, match=r"shape \(5,\) or \(4, 5\)"):
        comp.reset(np.zeros(3))
    comp.reset()
    for _ in range(10):
        comp.command()
        comp.update(ref.x[comp.k])
    with pytest.raises(IndexError, match="10 samples"):
        comp.command()


# ------------------------------------------------------------------------ the command
def _short_config(tmp_path: Path, **compensator: object) -> Path:
    data = yaml.safe_load((ROOT / "configs" / "rrrrr_constrained.yaml").read_text())
    data["robot"]["urdf"] = str(ROOT / "urdf" / "rrrrr.urdf")
    data["trajectory"]["via"] = data["trajectory"]["via"][:3]
    data["trajectory"]["speeds"] = data["trajectory"]["speeds"][:2]
    data["compensator"].update(compensator)
    path = tmp_path / "short.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_mjplan_compensate_writes_the_study_and_reuses_the_plan(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cfg = _short_config(tmp_path)
    out = tmp_path / "run"
    assert main(["compensate", str(cfg), "--out", str(out), "--runs", "2", "--seed", "4"]) == 0
    first = capsys.readouterr().out
    assert "written to" in first and "run 2" in first
    data = json.loads((out / "compensate" / "compensate.json").read_text())
    assert [r["run"] for r in data["runs"]] == [1, 2]
    assert data["gains"]["K_xp"] == pytest.approx(-1e9)
    report = json.loads((out / "report.json").read_text())
    assert data["undisturbed"]["nominal"]["cost"] == pytest.approx(report["nominal"]["cost"])
    assert data["summary"]["outside_limits"] == []  # inside the URDF's ranges
    for run in data["runs"]:
        for plan_name in ("nominal", "optimized"):
            assert set(run[plan_name]["limit_fractions"]) == {
                "position",
                "velocity",
                "acceleration",
                "jerk",
            }
    for key in ("config_sha256", "model_file", "model_sha256"):  # the same config and URDF
        assert data[key] and data[key] == report[key], key
    header = (out / "compensate" / "run_02_optimized.csv").read_text().splitlines()[0]
    assert header == "t,joint1,joint2,joint3,joint4,joint5,e_x,e_y,e_theta"
    rows = np.loadtxt(out / "compensate" / "run_01_nominal.csv", delimiter=",", skiprows=1)
    assert rows.shape[0] == report["samples"]
    assert np.linalg.norm(rows[:, 6:], axis=1).max() == pytest.approx(
        data["runs"][0]["nominal"]["max_error"]
    )
    assert main(["compensate", str(cfg), "--out", str(out), "--runs", "2", "--seed", "4"]) == 0
    second = capsys.readouterr().out
    assert "reused" in second
    again = json.loads((out / "compensate" / "compensate.json").read_text())
    assert again["runs"] == data["runs"]  # seeded: the same disturbed robots


def test_a_compensated_command_outside_the_limits_is_told_and_listed(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The correction is not held inside the limits: on limits that are the plan's own
    range (it touches them), the disturbed runs' commands pass some of them, and
    compensate says so and lists each (a kinova plan riding a joint's limit was commanded
    0.035 rad past it without a word)."""
    cfg = _short_config(tmp_path)
    first = tmp_path / "first"
    assert main(["run", str(cfg), "--out", str(first), "--quiet"]) == 0
    plan = np.loadtxt(first / "plan.csv", delimiter=",", skiprows=1)[:, 1:]
    data = yaml.safe_load(cfg.read_text())
    lo, hi = plan.min(axis=0) - 1e-6, plan.max(axis=0) + 1e-6
    # the micro joints (3 to 5): the macro ones at their extremes leave a via point unreached
    data["limits"] = {
        "position": {f"joint{j + 1}": [float(lo[j]), float(hi[j])] for j in (2, 3, 4)}
    }
    cfg.write_text(yaml.safe_dump(data))
    out = tmp_path / "run"
    assert main(["compensate", str(cfg), "--out", str(out), "--runs", "2", "--quiet"]) == 0
    err = capsys.readouterr().err
    study = json.loads((out / "compensate" / "compensate.json").read_text())
    listed = study["summary"]["outside_limits"]
    # what the command CSVs pass, found independently
    found = set()
    for r in (1, 2):
        for name in ("nominal", "optimized"):
            q = np.loadtxt(
                out / "compensate" / f"run_{r:02d}_{name}.csv", delimiter=",", skiprows=1
            )[:, 3:6]
            span = hi[2:] - lo[2:]
            if ((q < lo[2:] - 1e-9 * span) | (q > hi[2:] + 1e-9 * span)).any():
                found.add((r, name))
    assert found and {(v["run"], v["plan"]) for v in listed} == found
    assert all(v["kind"] == "position" for v in listed)

    def used(v: dict[str, object]) -> float:  # the fraction of the half-stroke from the middle
        j = int(str(v["joint"]).removeprefix("joint")) - 1
        return abs(float(v["value"]) - 0.5 * (lo[j] + hi[j])) / (0.5 * (hi[j] - lo[j]))

    worst = max(listed, key=used)
    assert err.count("warning: ") == 1
    assert f"{len(found)} of the 4 commanded motions (2 runs, each plan) pass a joint limit" in err
    # the bound passed, with its sign, and the value past it
    assert f"limit {worst['limit']:.6g} rad" in err and f"{worst['value']:.6g} rad" in err
    assert worst["joint"] in err


def test_mjplan_compensate_bad_input_leaves_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cfg = _short_config(tmp_path, sensor_noise=[1e-6, 1e-6])
    out = tmp_path / "run"
    assert main(["compensate", str(cfg), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "compensator.sensor_noise" in err and "3 entries" in err
    assert not out.exists()
    assert list(tmp_path.iterdir()) == [cfg]
    # refused by the parser, before any planning
    assert main(["compensate", str(cfg), "--out", str(out), "--runs", "0"]) == 2
    assert "'0' is not a whole number from 1 to 1000" in capsys.readouterr().err
    assert not out.exists()
