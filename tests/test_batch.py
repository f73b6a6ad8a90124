"""Batches on Dask: a real scheduler and two worker processes against one process, file for
file; failures recorded, resume, and the compensate study distributed the same way."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import ROOT

from mjplan.batch import BatchError, collect_configs, run_batch
from mjplan.cli import main
from mjplan.random_paths import path_config, random_path

RUN_FILES = ("task.csv", "nominal.csv", "plan.csv", "report.json")


def _configs(folder: Path, count: int) -> list[Path]:
    """Seeded random paths on rrrtt (the constrained template), short so the batch is quick."""
    from mjplan.config import from_dict
    from mjplan.planner import build

    tpath = ROOT / "configs" / "rrrtt_constrained.yaml"
    data = yaml.safe_load(tpath.read_text())
    data["robot"]["urdf"] = str(ROOT / "urdf" / "rrrtt.urdf")
    base = build(from_dict(data, str(tpath)))
    out = []
    for i in range(count):
        rng = np.random.default_rng([11, i])
        path = random_path(base.robot, base.task, rng, corners=(3, 3), length=(0.3, 0.6))
        p = folder / f"job{i}.yaml"
        p.write_text(yaml.safe_dump(path_config(data, path, f"job{i}")))
        out.append(p)
    return out


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """A Dask scheduler and two single-threaded worker processes on localhost."""
    folder = tmp_path_factory.mktemp("dask")
    sched_file = folder / "scheduler.json"
    env = {**os.environ, "DASK_DISTRIBUTED__WORKER__DAEMON": "False"}
    scheduler = subprocess.Popen(
        [sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
         "--port", "0", "--no-dashboard", "--scheduler-file", str(sched_file)],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env, start_new_session=True,
    )  # fmt: skip
    workers = None
    try:
        deadline = time.monotonic() + 60
        while not sched_file.is_file() and time.monotonic() < deadline:
            time.sleep(0.2)
        address = json.loads(sched_file.read_text())["address"]
        workers = subprocess.Popen(
            [sys.executable, "-m", "distributed.cli.dask_worker", address, "--nworkers", "2",
             "--nthreads", "1", "--no-dashboard", "--local-directory", str(folder)],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env,
            start_new_session=True,
        )  # fmt: skip
        from distributed import Client

        with Client(address, timeout="30s") as client:
            client.wait_for_workers(2, timeout=60)
        yield address
    finally:
        for proc in (workers, scheduler):
            if proc is not None and proc.poll() is None:
                os.killpg(proc.pid, signal.SIGTERM)
        for proc in (workers, scheduler):
            if proc is not None:
                try:
                    proc.wait(timeout=20)
                except subprocess.TimeoutExpired:
                    os.killpg(proc.pid, signal.SIGKILL)


def test_a_batch_on_two_workers_matches_one_process_byte_for_byte(tmp_path, cluster):
    configs = _configs(tmp_path, 6)
    bad = tmp_path / "bad.yaml"
    bad.write_text(configs[0].read_text().replace("job0", "bad").replace("speeds:", "speedz:"))
    serial, dist = tmp_path / "serial", tmp_path / "dist"
    assert main(["batch", *map(str, configs), str(bad), "--out", str(serial),
                 "--scheduler", "none", "--quiet"]) == 1  # fmt: skip
    assert main(["batch", *map(str, configs), str(bad), "--out", str(dist),
                 "--scheduler", cluster, "--quiet"]) == 1  # fmt: skip
    for i in range(6):
        for name in RUN_FILES:
            a = (serial / f"job{i}" / name).read_bytes()
            b = (dist / f"job{i}" / name).read_bytes()
            assert a == b, (i, name)
    report = json.loads((dist / "batch.json").read_text())
    assert report["summary"] == {"jobs": 7, "planned": 6, "up_to_date": 0, "failed": 1}
    failed = [j for j in report["jobs"] if j["status"] == "failed"]
    assert "speedz" in failed[0]["error"] and "\n" not in failed[0]["error"]
    assert "Dask cluster" in report["where"]
    # a second batch skips what is up to date, and plans a changed config again
    configs[2].write_text(configs[2].read_text().replace("blend_radius: ", "blend_radius: 0"))
    result = run_batch(configs, dist)
    assert [j.status for j in result.jobs] == ["up to date"] * 2 + ["planned"] + ["up to date"] * 3


def test_the_compensate_study_on_two_workers_matches_one_process(tmp_path, cluster):
    cfg = ROOT / "configs" / "rrrtt_constrained.yaml"
    outs = {}
    for name, sched in (("serial", "none"), ("dist", cluster)):
        out = tmp_path / name
        assert main(["compensate", str(cfg), "--out", str(out), "--runs", "6",
                     "--scheduler", sched, "--quiet"]) == 0  # fmt: skip
        outs[name] = out / "compensate"
    files = sorted(p.name for p in outs["serial"].iterdir())
    assert len(files) == 13  # compensate.json and two CSVs per run
    for name in files:
        assert (outs["serial"] / name).read_bytes() == (outs["dist"] / name).read_bytes(), name


def test_configs_and_names(tmp_path):
    with pytest.raises(BatchError, match="neither a config file nor a folder"):
        collect_configs([tmp_path / "nope"])
    with pytest.raises(BatchError, match="no config files"):
        collect_configs([tmp_path])
    a = _configs(tmp_path, 1)[0]
    b = tmp_path / "copy.yaml"
    b.write_text(a.read_text())  # the same run name, job0
    with pytest.raises(BatchError, match=r"run names \['job0'\] are used by more than one"):
        run_batch([a, b], tmp_path / "out")
    assert collect_configs([tmp_path]) == [b, a]


def test_a_batch_writes_only_inside_its_folder_and_never_over_the_users_files(tmp_path):
    from mjplan.io import OutputError

    (cfg,) = _configs(tmp_path, 1)
    escape = tmp_path / "bad.yaml"
    escape.write_text(cfg.read_text().replace("name: job0", "name: ../escape"))
    out = tmp_path / "runs" / "b"
    old = os.umask(0o022)
    try:
        result = run_batch([cfg, escape], out, optimize=False)
    finally:
        os.umask(old)
    assert [j.status for j in result.jobs] == ["planned", "failed"]
    assert "is not a plain folder name" in (result.jobs[1].error or "")
    assert not (tmp_path / "runs" / "escape").exists()
    assert sorted(os.listdir(out)) == ["batch.json", "job0"]
    assert (out / "batch.json").stat().st_mode & 0o777 == 0o644  # the umask, not 0600
    # a folder holding the user's batch.json, or any file of theirs, is refused unchanged
    for name, text in (("batch.json", "my notes\n"), ("notes.txt", "mine\n")):
        user = tmp_path / f"user_{name}"
        user.mkdir()
        (user / name).write_text(text)
        with pytest.raises(OutputError, match=f"holds files mjplan did not write .'{name}'"):
            run_batch([cfg], user, optimize=False)
        assert os.listdir(user) == [name] and (user / name).read_text() == text
    cwd = os.getcwd()
    os.chdir(out)
    try:
        with pytest.raises(OutputError, match="is the current folder"):
            run_batch([cfg], ".", optimize=False)
    finally:
        os.chdir(cwd)


def test_a_nominal_only_run_does_not_pass_for_an_optimized_one(tmp_path):
    (cfg,) = _configs(tmp_path, 1)
    out = tmp_path / "b"
    (job,) = run_batch([cfg], out, optimize=False).jobs
    report = json.loads((out / "job0" / "report.json").read_text())
    assert job.status == "planned" and report["nominal_only"] is True
    assert report["optimized"]["cost"] == report["nominal"]["cost"]
    (job,) = run_batch([cfg], out, optimize=False).jobs
    assert job.status == "up to date"
    (job,) = run_batch([cfg], out).jobs  # asked optimized: planned again, not "up to date"
    report = json.loads((out / "job0" / "report.json").read_text())
    assert job.status == "planned" and report["nominal_only"] is False
    assert report["windows"] and report["optimized"]["cost"] < report["nominal"]["cost"]
    (job,) = run_batch([cfg], out).jobs
    assert job.status == "up to date"


def test_an_error_with_attributes_pickles_as_itself():
    """A plan refused on a worker comes back pickled: pickle's default called the class
    with ``args`` alone, and a LimitError or SingularityError did not unpickle at all
    (``TypeError: missing ... required positional arguments``)."""
    import pickle

    from mjplan.exceptions import ConvergenceError
    from mjplan.ik import UnreachableError
    from mjplan.limits import LimitError, LimitViolation
    from mjplan.nominal import SingularityError, TrackingError
    from mjplan.optimize.manifold import ClosureError
    from mjplan.qp import QpError

    v = LimitViolation("velocity", 1, "joint2", 7, 3.0, 2.0, 1.5)
    for e in (
        LimitError("too fast", v, 0.5, 0.3, ("joint1",)),
        UnreachableError("out of reach", 2, 0.1, ("joint3",)),
        SingularityError("singular", 1.0, 2e-5),
        TrackingError("off the path", 1.0, 1e-4, 2e-5),
        ConvergenceError("no convergence", 1e-3),
        QpError("infeasible", "PrimalInfeasible"),
        ClosureError("closure", np.array([3, 4])),
    ):
        back = pickle.loads(pickle.dumps(e))
        assert type(back) is type(e) and str(back) == str(e) and back.args == e.args
        assert back.__dict__.keys() == e.__dict__.keys()
        for key, value in e.__dict__.items():
            assert np.array_equal(back.__dict__[key], value) or back.__dict__[key] == value


def test_a_plan_refused_in_a_worker_process_is_reported_as_in_this_one(tmp_path):
    from concurrent.futures import ProcessPoolExecutor

    (cfg,) = _configs(tmp_path, 1)
    data = yaml.safe_load(cfg.read_text())
    data["limits"] = {"velocity": {f"joint{i}": 0.01 for i in range(1, 6)}}  # far too slow
    cfg.write_text(yaml.safe_dump(data))
    (here,) = run_batch([cfg], tmp_path / "here", optimize=False).jobs
    assert here.status == "failed" and "speed limits" in here.error
    with ProcessPoolExecutor(1) as pool:
        (there,) = run_batch([cfg], tmp_path / "there", optimize=False, executor=pool).jobs
    assert (there.status, there.error) == (here.status, here.error)
