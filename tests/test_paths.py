"""Paths from files: dense CAM paths merged into lines and blends, and their bad rows."""

from __future__ import annotations

import json
from itertools import pairwise

import numpy as np
import pytest
import yaml
from conftest import ROOT

from mjplan.cli import main
from mjplan.config import ConfigError, load_config, read_path_file
from mjplan.io import RunMismatchError, config_digest, file_digest, load_run
from mjplan.planner import build
from mjplan.tasks import TaskSpace
from mjplan.trajectory import TaskTrajectory, TrajectoryError

PLANAR = TaskSpace("planar")


def _square(per_side: int) -> np.ndarray:
    corners = np.array([[1.0, 0.0], [1.5, 0.0], [1.5, 0.5], [1.0, 0.5], [1.0, 0.0]])
    pts = [corners[0]]
    for a, b in pairwise(corners):
        for s in np.linspace(0, 1, per_side + 1)[1:]:
            pts.append(a + s * (b - a))
    xy = np.array(pts)
    return np.column_stack([xy, np.zeros(len(xy))])


def test_straight_runs_are_merged_into_their_corners():
    pts = _square(100)  # 401 points, four corners
    traj = TaskTrajectory.from_points(PLANAR, pts, 0.5, 0.05)
    assert traj.fit is not None and traj.fit.points == 401
    assert traj.fit.kept == (0, 100, 200, 300, 400)
    np.testing.assert_allclose(traj.via[:, :2], pts[[0, 100, 200, 300, 400], :2])
    assert traj.fit.reduced == ()
    # the same trajectory as the five corners written as via points
    five = TaskTrajectory.lspb(PLANAR, pts[[0, 100, 200, 300, 400]], [0.5] * 4, 0.05)
    t = np.linspace(0, five.duration, 97)
    np.testing.assert_allclose(traj.sample(t).value, five.sample(t).value, atol=1e-12)


def test_a_turn_of_the_tool_or_a_new_speed_keeps_the_point():
    pts = _square(4)
    pts[2, 2] = 0.1  # the heading turns mid-segment
    speeds = np.full(len(pts), 0.5)
    speeds[6] = 0.3  # and the speed changes at point 6
    traj = TaskTrajectory.from_points(PLANAR, pts, speeds, 0.02)
    assert traj.fit is not None
    assert {2, 6} <= set(traj.fit.kept)


def test_corners_closer_than_two_radii_get_a_smaller_blend():
    pts = np.array([[1.0, 0.0, 0.0], [1.4, 0.0, 0.0], [1.4, 0.06, 0.0], [1.0, 0.06, 0.0]])
    traj = TaskTrajectory.from_points(PLANAR, pts, 0.5, 0.05)
    assert traj.fit is not None and traj.fit.reduced == (1, 2)
    np.testing.assert_allclose(traj.fit.radii, 0.45 * 0.06)
    # still C2 at every primitive boundary
    for tb in traj.breakpoints[1:-1]:
        a, b = traj.sample([tb - 1e-7]), traj.sample([tb + 1e-7])
        assert np.abs(a.xd[0] - b.xd[0]).max() < 1e-5


def test_a_repeated_point_is_named():
    pts = _square(3)
    pts = np.insert(pts, 4, pts[4], axis=0)
    with pytest.raises(TrajectoryError, match="points 4 and 5 have the same position"):
        TaskTrajectory.from_points(PLANAR, pts, 0.5, 0.02)


def _config_with_file(tmp_path, csv: str, **traj):
    (tmp_path / "path.csv").write_text(csv)
    data = yaml.safe_load((ROOT / "configs" / "rrrtt_constrained.yaml").read_text())
    data["robot"]["urdf"] = str(ROOT / "urdf" / "rrrtt.urdf")
    data["trajectory"] = {"file": "path.csv", "blend_radius": 0.05, **traj}
    p = tmp_path / "cfg.yaml"
    p.write_text(yaml.safe_dump(data))
    return load_config(p)


def test_a_path_file_plans_like_its_via_points(tmp_path):
    rows = "\n".join(f"{x:.6f},{y:.6f}" for x, y, _ in _square(20))
    cfg = _config_with_file(tmp_path, "x,y\n" + rows + "\n", speeds=[0.8])
    problem = build(cfg)
    assert problem.trajectory.fit is not None and len(problem.trajectory.fit.kept) == 5
    assert read_path_file(cfg).speeds is None
    # a speed column sets each segment's speed
    rows = "\n".join(f"{x:.6f},{y:.6f},0.0,{0.5 + 0.1 * (i // 20)}" for i, (x, y, _) in
                     enumerate(_square(20)))  # fmt: skip
    cfg = _config_with_file(tmp_path, "x,y,theta,speed\n" + rows + "\n")
    traj = build(cfg).trajectory
    np.testing.assert_allclose(traj.speeds, [0.5, 0.6, 0.7, 0.8])
    # the last row starts no segment: its speed may be left empty (a sweep's CAM file)
    blank = rows.rsplit(",", 1)[0] + ","
    cfg = _config_with_file(tmp_path, "x,y,theta,speed\n" + blank + "\n")
    again = build(cfg).trajectory
    np.testing.assert_allclose(again.speeds, traj.speeds)
    assert again.duration == traj.duration


@pytest.mark.parametrize(
    ("csv", "match"),
    [
        ("x,y\n1,0\n1.2,nan\n1.4,0.1\n", r"line 3: \['y'\] not finite"),
        ("x,y\n1,0\n1.2,0\n1.2,0\n", r"line 4: the same position as the row before"),
        ("x,y,w\n1,0,0\n1.2,0,0\n", r"unknown column\(s\) \['w'\]"),
        ("x,z\n1,0\n1.2,0\n", r"needs the columns \['x', 'y', 'theta'\] or \['x', 'y'\]"),
        ("x,y\n1,0\n1.2\n", r"line 3: 1 values for 2 columns"),
        ("x,y\n1,0\n1.2,abc\n", r"line 3: not a number"),
        ("x,y,speed\n1,0,\n1.2,0,0.5\n1.3,0.1,\n", r"line 2: not a number"),
    ],
)
def test_bad_rows_are_named(tmp_path, csv, match):
    cfg = _config_with_file(tmp_path, csv, speeds=[0.5])
    with pytest.raises(ConfigError, match=match):
        build(cfg)


def test_the_run_reports_what_the_file_became(tmp_path, capsys):
    rows = "x,y\n1.0,0.0\n1.2,0.0\n1.4,0.0\n1.4,0.06\n1.0,0.06\n"
    cfg = _config_with_file(tmp_path, rows, speeds=[0.5])
    out = tmp_path / "run"
    assert main(["run", str(cfg.path), "--out", str(out), "--nominal-only"]) == 0
    line = next(ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("path"))
    assert "5 rows -> 4 via points" in line and "2 corners too close" in line
    report = json.loads((out / "report.json").read_text())
    assert report["path"] == {
        "rows": 5,
        "via_points": 4,
        "reduced_blends": 2,
        "smallest_blend_radius": pytest.approx(0.45 * 0.06),
    }


def test_an_edited_path_file_makes_the_run_stale(tmp_path):
    rows = "x,y\n1.0,0.0\n1.4,0.0\n1.4,0.3\n"
    cfg = _config_with_file(tmp_path, rows, speeds=[0.5])
    before = config_digest(cfg.path)
    assert before != file_digest(cfg.path)  # the path file is covered, not only the YAML
    (tmp_path / "path.csv").write_text(rows.replace("1.4,0.3", "1.4,-0.3"))
    assert config_digest(cfg.path) != before
    # a run of the old path is not drawn with the new one (mirrored: the same sample count,
    # robot and period, so only the task samples tell them apart)
    out = tmp_path / "run"
    (tmp_path / "path.csv").write_text(rows)
    assert main(["run", str(cfg.path), "--out", str(out), "--nominal-only", "--quiet"]) == 0
    assert load_run(out, config=cfg.path).warnings == ()
    (tmp_path / "path.csv").write_text(rows.replace("1.4,0.3", "1.4,-0.3"))
    with pytest.raises(RunMismatchError, match=r"another task trajectory .* 0\.6 off the run"):
        load_run(out, config=cfg.path)


def test_a_run_an_older_mjplan_made_of_this_config_is_told_apart(tmp_path):
    """An older mjplan stopped a path without an end at rest up to a period short of its last
    via point, a sample fewer than this one gives: its run folders are not drawn with the
    config (nor kept by a batch's resume), and the message says to plan them again rather
    than to pass another config."""
    from mjplan.batch import run_batch

    rows = "x,y\n1.0,0.0\n1.4,0.0\n1.4,0.3\n"
    cfg = _config_with_file(tmp_path, rows, speeds=[0.5])
    out = tmp_path / "b"
    (job,) = run_batch([cfg.path], out, optimize=False).jobs
    run = out / job.name
    assert job.status == "planned" and load_run(run, config=cfg.path).warnings == ()
    # as the older mjplan wrote it: the last sample dropped
    report = json.loads((run / "report.json").read_text())
    assert report["samples"] > 5
    for name in ("task.csv", "nominal.csv", "plan.csv"):
        lines = (run / name).read_text().splitlines(keepends=True)
        (run / name).write_text("".join(lines[:-1]))
    report["samples"] -= 1
    report["duration"] = round(report["duration"] - report["T"], 12)
    (run / "report.json").write_text(json.dumps(report, indent=2) + "\n")
    with pytest.raises(RunMismatchError, match=r"an older mjplan made it .*: plan it again"):
        load_run(run, config=cfg.path)
    (job,) = run_batch([cfg.path], out, optimize=False).jobs
    assert job.status == "planned"  # not "up to date"
    assert load_run(run, config=cfg.path).warnings == ()
