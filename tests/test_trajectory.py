"""LSPB task trajectories: C2 everywhere, blends inside their radius, speeds and durations."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from conftest import derivative, rel_err

from mjplan.tasks import TaskSpace, axis_pole, stereographic
from mjplan.trajectory import TaskTrajectory, TrajectoryError

RRRTT_VIA = [(1, 0, 0), (1, 1.5, 0), (0.1, 1.5, 0), (0.1, -0.8, 0), (1, -0.8, 0), (1, 0, 0)]


def _rpy(x, y, z, r, p, yaw):
    return np.concatenate([[x, y, z], pin.Quaternion(pin.rpy.rpyToMatrix(r, p, yaw)).coeffs()])


POSE_VIA = [
    _rpy(0.3, -0.2, 0.4, np.pi, 0.0, 0.0),
    _rpy(0.6, -0.2, 0.45, np.pi, 0.2, 0.3),
    _rpy(0.6, 0.2, 0.4, 2.8, -0.1, 0.6),
    _rpy(0.3, 0.25, 0.4, np.pi, 0.0, 1.0),
]


def _trajectories():
    planar = TaskSpace("planar")
    yield "planar", TaskTrajectory.lspb(planar, RRRTT_VIA, [1] * 5, 0.075)
    theta_via = [(1, 0, 0), (1, 1.5, 0.5), (0.1, 1.5, -0.3), (0.2, -0.8, 0.2)]
    yield "planar-theta-speeds", TaskTrajectory.lspb(planar, theta_via, [1.0, 0.7, 1.3], 0.1)
    yield (
        "planar-rest",
        TaskTrajectory.lspb(
            planar, RRRTT_VIA, [1] * 5, 0.075, start_at_rest=True, end_at_rest=True
        ),
    )
    pos_via = [(0, 0, 0), (1, 0, 0.2), (1, 1, 0.0), (0, 1, 0.5)]
    yield "position", TaskTrajectory.lspb(TaskSpace("position"), pos_via, [0.5, 1.0, 0.8], 0.1)
    yield (
        "pose",
        TaskTrajectory.lspb(
            TaskSpace("pose"), POSE_VIA, [0.2, 0.3, 0.2], 0.05, start_at_rest=True, end_at_rest=True
        ),
    )

    axes = np.array([[0, 0, -1], [0.3, 0, -1], [0.3, 0.3, -1], [-0.2, 0.1, -1.0]], dtype=float)
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    pts = np.column_stack([np.array([[0.3, -0.2, 0.4], [0.6, -0.2, 0.45], [0.6, 0.2, 0.4],
                                     [0.3, 0.25, 0.4]]), axes])  # fmt: skip
    axis = TaskSpace("axis", tool_axis=(0.0, 0.0, 1.0), pole=axis_pole(axes))
    yield (
        "axis",
        TaskTrajectory.lspb(axis, pts, [0.2, 0.3, 0.2], 0.05, start_at_rest=True),
    )


TRAJ = dict(_trajectories())


def _chart_value(traj, t):
    """A smooth vector of the task value: orientation as the rotation matrix entries."""
    v = traj.sample(t).value[0]
    if traj.task.name == "axis":  # the chart coordinates the velocity differentiates
        return np.concatenate([v[:3], stereographic(v[3:6], traj.task.chart)])
    if traj.task.name != "pose":
        return v
    R = pin.Quaternion(v[6], v[3], v[4], v[5]).toRotationMatrix()
    return np.concatenate([v[:3], R.ravel()])


@pytest.mark.parametrize("name", list(TRAJ))
def test_c2_at_every_boundary(name):
    traj = TRAJ[name]
    eps = 1e-7
    for tb in traj.breakpoints[1:-1]:
        left, right = traj.sample([tb - eps]), traj.sample([tb + eps])
        # position, velocity and acceleration continuous (jerk may jump)
        assert np.max(np.abs(left.value - right.value)) < 1e-6
        assert np.max(np.abs(left.xd[0] - right.xd[0])) < 1e-5
        assert np.max(np.abs(left.xd[1] - right.xd[1])) < 1e-4 * max(1.0, np.abs(left.xd[1]).max())


@pytest.mark.parametrize("name", list(TRAJ))
def test_the_chart_is_each_primitives_polynomial_bit_for_bit(name):
    """The compiled evaluation of the chart and its three derivatives, at unsorted times
    across every primitive, is numpy's polyval of that time's own primitive's polynomial
    and its derivatives, every bit (the coefficients' zero padding adds exact zeros)."""
    traj = TRAJ[name]
    rng = np.random.default_rng(1)
    t = rng.permutation(np.concatenate([rng.uniform(0.0, traj.duration, 200), traj.breakpoints]))
    y, idx = traj._chart_jet(t)
    for b, k in enumerate(idx):
        prim = traj.primitives[k]
        assert prim.t0 <= t[b] <= prim.t1 or t[b] == traj.duration
        for d in range(4):
            c = np.polynomial.polynomial.polyder(prim.coef, d, axis=0)
            want = np.polynomial.polynomial.polyval(t[b] - prim.t0, c)
            np.testing.assert_array_equal(y[d, b], want, err_msg=f"{prim.kind} d={d}")


def test_the_rotation_series_are_numpys_polyval_bit_for_bit():
    """The compiled polynomial evaluation behind the pose charts' exp map (its series and
    their derivatives, at rotations up to a turn and beyond) is numpy's polyval, every bit;
    and the series are what they stand for, sin(sqrt u) / sqrt u and (1 - cos(sqrt u)) / u."""
    from mjplan.jets import _COSC, _SINC, _polyval

    rng = np.random.default_rng(2)
    u = np.concatenate([[0.0], rng.uniform(0.0, (2 * np.pi) ** 2, 300)])
    for coef in (_SINC, _COSC):
        c = coef.copy()
        for _ in range(4):
            want = np.polynomial.polynomial.polyval(u, c)
            np.testing.assert_array_equal(_polyval(u, c), want)
            c = c[1:] * np.arange(1, len(c))
    s = np.sqrt(u[1:])
    np.testing.assert_allclose(_polyval(u[1:], _SINC), np.sin(s) / s, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(
        _polyval(u[1:], _COSC), (1 - np.cos(s)) / u[1:], rtol=1e-10, atol=1e-14
    )


@pytest.mark.parametrize("name", list(TRAJ))
def test_derivatives_against_finite_differences(name):
    traj = TRAJ[name]
    rng = np.random.default_rng(0)
    # one time inside every primitive
    for prim in traj.primitives:
        tm = prim.t0 + rng.uniform(0.2, 0.8) * (prim.t1 - prim.t0)
        s = traj.sample([tm])
        h = min(1e-3, 0.1 * (prim.t1 - prim.t0))
        if traj.task.name == "pose":
            # x' = (p', w): compare p' and, through R' = [w] R, the angular velocity
            R = pin.Quaternion(*np.roll(s.value[0, 3:], 1)).toRotationMatrix()
            dchart = derivative(lambda d, tm=tm: _chart_value(traj, tm + d), h)
            assert rel_err(s.xd[0, 0, :3], dchart[:3]) <= 1e-6
            dR = dchart[3:].reshape(3, 3)
            w = s.xd[0, 0, 3:]
            assert rel_err(pin.skew(w) @ R, dR) <= 1e-6
        else:
            dchart = derivative(lambda d, tm=tm: _chart_value(traj, tm + d), h)
            assert rel_err(s.xd[0, 0], dchart) <= 1e-6
        for k in (1, 2):
            fd = derivative(lambda d, tm=tm, k=k: traj.sample([tm + d]).xd[k - 1, 0], h)
            assert rel_err(s.xd[k, 0], fd) <= 1e-6, (name, prim.kind, k)


@pytest.mark.parametrize("name", ["planar", "planar-theta-speeds", "position", "pose"])
def test_blends_stay_within_delta(name):
    traj = TRAJ[name]
    delta = {"planar": 0.075, "planar-theta-speeds": 0.1, "position": 0.1, "pose": 0.05}[name]
    blends = [p for p in traj.primitives if p.kind == "blend"]
    assert len(blends) == len(traj.via) - 2
    dims = 2 if traj.task.name == "planar" else 3
    for i, prim in enumerate(blends):
        ts = np.linspace(prim.t0, prim.t1, 201)
        pos = traj.sample(ts).value[:, :dims]
        dist = np.linalg.norm(pos - traj.via[i + 1, :dims], axis=1)
        assert dist.max() <= delta + 1e-12
        assert dist.min() > 0  # the corner is cut, not passed through


@pytest.mark.parametrize("name", ["planar", "planar-theta-speeds", "position"])
def test_speed_on_straight_parts_and_duration(name):
    traj = TRAJ[name]
    speeds = {
        "planar": [1] * 5,
        "planar-theta-speeds": [1.0, 0.7, 1.3],
        "position": [0.5, 1.0, 0.8],
    }[name]
    dims = 2 if traj.task.name == "planar" else 3
    lines = [p for p in traj.primitives if p.kind == "line"]
    for seg, prim in enumerate(lines):
        ts = np.linspace(prim.t0, prim.t1, 11)
        speed = np.linalg.norm(traj.sample(ts).xd[0, :, :dims], axis=1)
        np.testing.assert_allclose(speed, speeds[seg], rtol=1e-12)
        np.testing.assert_allclose(traj.sample(ts).xd[1], 0.0, atol=1e-9)
    # duration: straight parts at their speeds plus the blends' durations
    lengths = np.linalg.norm(np.diff(traj.via[:, :dims], axis=0), axis=1)
    straight = sum(p.t1 - p.t0 for p in lines)
    geometric = 0.0
    for seg, length in enumerate(lengths):
        cut = (0.0 if seg == 0 else 1.0) + (0.0 if seg == len(lengths) - 1 else 1.0)
        r = {"planar": 0.075, "planar-theta-speeds": 0.1, "position": 0.1}[name]
        geometric += (length - cut * r) / speeds[seg]
    assert straight == pytest.approx(geometric, rel=1e-12)
    blends = sum(p.t1 - p.t0 for p in traj.primitives if p.kind == "blend")
    assert traj.duration == pytest.approx(straight + blends, rel=1e-12)


def test_equal_speeds_keep_the_unblended_duration():
    traj = TRAJ["planar"]
    length = np.linalg.norm(np.diff(traj.via[:, :2], axis=0), axis=1).sum()
    assert traj.duration == pytest.approx(length / 1.0, rel=1e-12)


def test_start_and_end_at_rest():
    traj = TRAJ["planar-rest"]
    for t in (0.0, traj.duration):
        _, v, a, _ = traj.at(t)
        np.testing.assert_allclose(v, 0.0, atol=1e-12)
        np.testing.assert_allclose(a, 0.0, atol=1e-12)
    assert traj.duration > TRAJ["planar"].duration
    # the path is the same: the ramps reach the via points
    np.testing.assert_allclose(traj.at(traj.duration)[0], RRRTT_VIA[-1], atol=1e-12)


def test_pose_follows_geodesics_between_via_points():
    traj = TRAJ["pose"]
    np.testing.assert_allclose(traj.at(0.0)[0], POSE_VIA[0], atol=1e-12)
    end = traj.at(traj.duration)[0]
    np.testing.assert_allclose(end[:3], POSE_VIA[-1][:3], atol=1e-12)
    assert abs(abs(end[3:] @ POSE_VIA[-1][3:]) - 1.0) < 1e-12
    # on a line, the angular velocity is constant and along the segment's rotation axis
    line = next(p for p in traj.primitives if p.kind == "line")
    s = traj.sample(np.linspace(line.t0, line.t1, 5))
    w = s.xd[0, :, 3:]
    np.testing.assert_allclose(w, np.broadcast_to(w[0], w.shape), atol=1e-12)


def test_the_axis_turns_on_great_circles_and_keeps_unit_length():
    traj = TRAJ["axis"]
    for prim in traj.primitives:
        ts = np.linspace(prim.t0, prim.t1, 50)
        n = traj.sample(ts).value[:, 3:6]
        np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-12)
        if prim.kind in ("line", "ramp_up", "ramp_down"):
            # on a segment the axis stays in the plane of its two via directions
            a, b = traj.via[prim.segment, 3:6], traj.via[prim.segment + 1, 3:6]
            normal = np.cross(a, b) / np.linalg.norm(np.cross(a, b))
            assert np.abs(n @ normal).max() < 1e-9
    ends = traj.sample([0.0, traj.duration]).value
    np.testing.assert_allclose(ends[0, 3:6], traj.via[0, 3:6], atol=1e-12)
    np.testing.assert_allclose(ends[1, 3:6], traj.via[-1, 3:6], atol=1e-9)


def test_breakpoints_are_primitive_boundaries():
    traj = TRAJ["planar"]
    bp = traj.breakpoints
    assert bp[0] == 0.0 and bp[-1] == traj.duration
    assert np.all(np.diff(bp) > 0)
    assert len(bp) == len(traj.primitives) + 1


# --------------------------------------------------------------------------- bad input
def test_equal_consecutive_via_points():
    with pytest.raises(TrajectoryError, match="via points 1 and 2 are equal"):
        TaskTrajectory.lspb(TaskSpace("planar"), [(0, 0, 0), (1, 0, 0), (1, 0, 0)], [1, 1], 0.1)


def test_speed_not_positive():
    with pytest.raises(TrajectoryError, match=r"speed 1 is 0\.0; speeds must be > 0"):
        TaskTrajectory.lspb(TaskSpace("planar"), [(0, 0, 0), (1, 0, 0), (1, 1, 0)], [1, 0], 0.1)
    with pytest.raises(TrajectoryError, match="need 2 speeds"):
        TaskTrajectory.lspb(TaskSpace("planar"), [(0, 0, 0), (1, 0, 0), (1, 1, 0)], [1], 0.1)


def test_blend_radius_larger_than_half_a_segment():
    with pytest.raises(TrajectoryError, match=r"larger than half of segment 1 \(length 0\.4"):
        TaskTrajectory.lspb(TaskSpace("planar"), [(0, 0, 0), (1, 0, 0), (1, 0.4, 0)], [1, 1], 0.25)


@pytest.mark.parametrize("name", list(TRAJ))
def test_with_speeds_is_the_same_path_at_other_speeds(name):
    # the same via points, blends and rests: at half the speeds every time doubles, so each
    # value comes at twice the time (LSPB scales uniformly); at the same speeds, the same
    traj = TRAJ[name]
    assert traj.speeds is not None
    same = traj.with_speeds(traj.speeds)
    t = np.linspace(0.0, traj.duration, 41)
    assert np.array_equal(same.sample(t).value, traj.sample(t).value)
    slow = traj.with_speeds(0.5 * traj.speeds)
    assert slow.duration == pytest.approx(2.0 * traj.duration, rel=1e-12)
    assert np.allclose(slow.sample(2.0 * t).value, traj.sample(t).value, atol=1e-12)
    assert (slow.start_at_rest, slow.end_at_rest) == (traj.start_at_rest, traj.end_at_rest)


def test_with_speeds_needs_an_lspb_trajectory():
    traj = TRAJ["planar"]
    bare = TaskTrajectory(traj.task, list(traj.primitives), traj.via, traj.speeds)
    with pytest.raises(TrajectoryError, match=r"only an LSPB trajectory"):
        bare.with_speeds(traj.speeds)


def test_held_to_caps_only_the_segments_named():
    traj = TRAJ["planar"]
    assert traj.speeds is not None and len(traj.speeds) >= 2
    low = 0.5 * float(min(traj.speeds))
    held = traj.held_to([1], low)
    expected = np.array(traj.speeds, dtype=float)
    expected[1] = low
    assert np.array_equal(held.speeds, expected)
    # a cap above a segment's speed leaves it as it is
    assert np.array_equal(traj.held_to([0, 1], 10 * max(traj.speeds)).speeds, traj.speeds)


def test_a_speed_hint_names_only_the_speeds_above_it():
    # mobile base + UR5 (a sweep): "lower trajectory.speeds[1] and trajectory.speeds[2]"
    # to 0.204 m/s, with speeds[1] at 0.165 already
    traj = TaskTrajectory.lspb(
        TaskSpace("position"),
        [[0, 0, 0], [0.3, 0, 0], [0.3, 0.3, 0], [0.6, 0.3, 0]],
        [0.165, 0.165, 0.4],
        0.05,
    )
    assert traj.speed_keys((1, 2), 0.204) == "trajectory.speeds[2]"
    assert traj.speed_keys((1, 2), 0.1) == "trajectory.speeds[1] and trajectory.speeds[2]"
    assert traj.speed_keys((1, 2)) == "trajectory.speeds[1] and trajectory.speeds[2]"
    assert traj.speed_keys((0, 1), 0.3) == "trajectory.speeds[0] and trajectory.speeds[1]"
    # and what held_to does at that speed is what the hint says to do
    held = traj.held_to((1, 2), 0.204)
    changed = [i for i, (a, b) in enumerate(zip(traj.speeds, held.speeds, strict=True)) if a != b]
    assert [f"trajectory.speeds[{i}]" for i in changed] == ["trajectory.speeds[2]"]


def test_a_path_that_does_not_end_at_rest_ends_on_a_sample_at_its_last_via_point():
    # sampled at k T, a flying end stopped up to a period short of its last via point
    # (0.2 mm on a sweep's fingertip path); now its speeds are lowered by a factor within
    # T / duration of 1, so that it lasts a whole number of periods
    task = TaskSpace("position")
    via = [[0, 0, 0], [0.3, 0.1, 0], [0.35, 0.4, 0.1]]
    T = 0.001
    plain = TaskTrajectory.lspb(task, via, [0.36, 0.29], 0.05)
    k = plain.duration / T
    assert 0.2 < k - np.floor(k) < 0.8  # the plain one ends between two samples
    traj = TaskTrajectory.lspb(task, via, [0.36, 0.29], 0.05, period=T)
    n = round(traj.duration / T)
    assert abs(traj.duration - n * T) < 1e-12 and n == np.ceil(k)
    np.testing.assert_allclose(traj.speeds, [0.36, 0.29])  # as asked for
    assert 1.0 - T / plain.duration < traj.speed_factor < 1.0
    np.testing.assert_allclose(traj.duration, plain.duration / traj.speed_factor, rtol=1e-12)
    last = traj.sample(np.array([n * T])).value[0]
    np.testing.assert_allclose(last, via[-1], atol=1e-12)
    short = plain.sample(np.array([np.floor(k) * T])).value[0]
    assert np.linalg.norm(short - np.array(via[-1])) > 1e-5  # what it was
    # the tool's speed on the straight part is the asked-for speed times the factor
    t_mid = 0.25 * traj.duration
    _, xd, _, _ = traj.at(t_mid)
    np.testing.assert_allclose(np.linalg.norm(xd), 0.36 * traj.speed_factor, rtol=1e-9)
    # it is kept through a change of speeds, and a path that ends at rest is as it was
    slower = traj.with_speeds([0.2, 0.29])
    assert abs(slower.duration / T - round(slower.duration / T)) < 1e-9
    rest = TaskTrajectory.lspb(task, via, [0.36, 0.29], 0.05, end_at_rest=True, period=T)
    assert rest.speed_factor == 1.0
    assert (
        rest.duration
        == TaskTrajectory.lspb(task, via, [0.36, 0.29], 0.05, end_at_rest=True).duration
    )
