"""Faults: signals and kills mid-run, failed writes, and what mjplan may replace.

A killed or interrupted command must leave no process behind and the previous run as it
was; the next write to the same place cleans up after it. These run the CLI in child
processes (Linux: children are found through /proc).
"""

from __future__ import annotations

import json
import os
import re
import resource
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
import yaml
from conftest import ROOT

from mjplan.cli import main
from mjplan.io import load_run

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="uses /proc")

SRC = str(ROOT / "src")


def _short(tmp: Path, name: str = "short.yaml", **changes: Any) -> Path:
    """The constrained RRRTT run cut to three via points, with ``section__key`` changes."""
    data = yaml.safe_load((ROOT / "configs" / "rrrtt_constrained.yaml").read_text())
    data["robot"]["urdf"] = str(ROOT / "urdf" / "rrrtt.urdf")
    data["trajectory"]["via"] = data["trajectory"]["via"][:3]
    data["trajectory"]["speeds"] = data["trajectory"]["speeds"][:2]
    for dotted, value in changes.items():
        section, key = dotted.split("__")
        data.setdefault(section, {})[key] = value
    path = tmp / name
    path.write_text(yaml.safe_dump(data))
    return path


def _snapshot(folder: Path) -> dict[str, bytes | None]:
    return {
        str(p.relative_to(folder)): (p.read_bytes() if p.is_file() else None)
        for p in sorted(folder.rglob("*"))
    }


def _children(pid: int) -> list[int]:
    """Every descendant of ``pid``, from /proc."""
    parents: dict[int, int] = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        parents[int(entry.name)] = int(stat.rsplit(")", 1)[1].split()[1])
    out, frontier = [], [pid]
    while frontier:
        p = frontier.pop()
        kids = [c for c, pp in parents.items() if pp == p]
        out += kids
        frontier += kids
    return out


def _alive(pid: int) -> bool:
    """A process that exists and is not a zombie."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def _python(code: str) -> subprocess.Popen[str]:
    """``python -c code`` with this checkout's mjplan first on the path."""
    env = {**os.environ, "PYTHONPATH": SRC + os.pathsep + os.environ.get("PYTHONPATH", "")}
    return subprocess.Popen(
        [sys.executable, "-c", code],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )


def _mjplan(*args: str, **kw: Any) -> subprocess.Popen[str]:
    env = {**os.environ, "PYTHONPATH": SRC + os.pathsep + os.environ.get("PYTHONPATH", "")}
    return subprocess.Popen(
        [sys.executable, "-m", "mjplan.cli", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        **kw,
    )


@pytest.fixture
def reap() -> Any:
    """Kill, after the test, every process handed to it that still runs (a failed test)."""
    procs: list[int] = []
    yield procs.append
    for pid in procs:
        if _alive(pid):
            os.kill(pid, signal.SIGKILL)


def _wait_for(predicate: Any, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.05)
    return False


# ---------------------------------------------------------------------------- the pool
@pytest.fixture
def pool_config(tmp_path: Path) -> Path:
    """The constrained RRRRR run with a pool of two workers, its closed path three times.

    Once round (eight windows, 0.3-0.45 s of windows) a signal sent 0.3 s after the pool
    started could find the run writing its output: SIGKILL left its temporary folder in a
    CI run. Three times round the windows take about three times as long.
    """
    data = yaml.safe_load((ROOT / "configs" / "rrrrr_constrained.yaml").read_text())
    data["robot"]["urdf"] = str(ROOT / "urdf" / "rrrrr.urdf")
    data["optimizer"]["workers"] = 2
    traj = data["trajectory"]
    assert traj["via"][0] == traj["via"][-1]  # a closed path: it can go round again
    traj["via"] = traj["via"] + traj["via"][1:] * 2
    traj["speeds"] = traj["speeds"] * 3
    path = tmp_path / "pool.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.parametrize(
    ("sig", "code", "line"),
    [
        (signal.SIGTERM, 143, "mjplan: error: interrupted; nothing was written (terminated)\n"),
        (signal.SIGINT, 130, "mjplan: error: interrupted; nothing was written\n"),
        (signal.SIGKILL, -signal.SIGKILL, ""),  # no handler: the kernel ends the workers
    ],
    ids=["SIGTERM", "SIGINT", "SIGKILL"],
)
def test_a_signal_mid_optimization_leaves_no_process_behind(
    pool_config: Path, tmp_path: Path, sig: signal.Signals, code: int, line: str, reap: Any
) -> None:
    out = tmp_path / "out"
    proc = _mjplan("run", str(pool_config), "--out", str(out))
    reap(proc.pid)
    assert _wait_for(lambda: len(_children(proc.pid)) >= 2, 60), "the pool did not start"
    workers = _children(proc.pid)
    for pid in workers:
        reap(pid)
    time.sleep(0.3)  # into the windows' solves
    sent = time.monotonic()
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=5)
    assert _wait_for(lambda: not any(_alive(w) for w in workers), 5 - (time.monotonic() - sent))
    assert proc.returncode == code
    assert err == line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["pool.yaml"]  # and no temp folder


_SWALLOWS = """
import os, signal, time
from mjplan import cli
cli._GRACE_S = 0.5  # the command's 3 s, shortened for the test
with cli._Interrupts([]):
    sent, end = False, time.monotonic() + 30
    while time.monotonic() < end:  # drops every exception, as Python does in C callbacks
        try:
            if not sent:
                sent = True
                os.kill(os.getpid(), signal.SIGTERM)  # once: the grace period must end it
            time.sleep(0.01)
        except BaseException:
            pass
print("never stopped")
"""


def test_a_signal_whose_exception_is_lost_still_ends_the_command(reap: Any) -> None:
    start = time.monotonic()
    proc = _python(_SWALLOWS)
    reap(proc.pid)
    out, err = proc.communicate(timeout=10)
    assert 0.5 <= time.monotonic() - start < 5  # the grace period, and Python's start-up
    assert proc.returncode == 143 and out == ""
    assert err == "mjplan: error: interrupted; nothing was written (terminated)\n"


_INTERRUPTED_IMPORT = """
import sys

class Interrupt:  # Ctrl-C as the command's modules load: mid-way through its imports
    def find_spec(self, name, path=None, target=None):
        if name == "mjplan.config":
            raise KeyboardInterrupt
        return None

sys.meta_path.insert(0, Interrupt())
sys.argv = ["mjplan", "keys"]
from mjplan.__main__ import console
console()
"""


def test_a_ctrl_c_while_the_command_loads_is_one_line(reap: Any) -> None:
    proc = _python(_INTERRUPTED_IMPORT)
    reap(proc.pid)
    out, err = proc.communicate(timeout=30)
    assert (proc.returncode, out, err) == (
        130,
        "",
        "mjplan: error: interrupted; nothing was written\n",
    )


def test_a_ctrl_c_while_the_arguments_are_parsed_is_one_line(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from mjplan import cli

    def interrupted() -> Any:
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, "_parser", interrupted)
    assert main(["keys"]) == 130
    assert capsys.readouterr().err == "mjplan: error: interrupted; nothing was written\n"


def test_a_signal_the_caller_ignores_stays_ignored(tmp_path: Path, reap: Any) -> None:
    # nohup, or a shell's background job: SIGINT ignored from the start stays ignored
    out = tmp_path / "out"
    proc = _mjplan(
        "run",
        str(_short(tmp_path)),
        "--out",
        str(out),
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN),
    )
    reap(proc.pid)
    sent = 0
    while proc.poll() is None:  # all through the run, from the imports to the last write
        proc.send_signal(signal.SIGINT)
        sent += 1
        time.sleep(0.05)
    _, err = proc.communicate(timeout=60)
    assert sent >= 5  # the run lasted, and was signalled
    assert proc.returncode == 0, err
    assert (out / "report.json").is_file()


# ---------------------------------------------------------------------------- writes
@pytest.fixture
def previous(tmp_path: Path) -> tuple[Path, Path]:
    cfg = _short(tmp_path)
    run = tmp_path / "run"
    assert main(["run", str(cfg), "--out", str(run), "--nominal-only", "--quiet"]) == 0
    return cfg, run


_SLOW_WRITE = """
import sys, time
import mjplan.io as io
write = io._write_csv
def slow(*args):
    write(*args)
    print("writing", flush=True)
    time.sleep(60)
io._write_csv = slow
from mjplan.cli import main
sys.exit(main(sys.argv[1:]))
"""


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM], ids=["SIGKILL", "SIGTERM"])
def test_a_killed_write_leaves_the_previous_run_and_the_next_write_cleans_up(
    previous: tuple[Path, Path],
    sig: signal.Signals,
    capsys: pytest.CaptureFixture[str],
    reap: Any,
) -> None:
    cfg, run = previous
    before = _snapshot(run)
    env = {**os.environ, "PYTHONPATH": SRC + os.pathsep + os.environ.get("PYTHONPATH", "")}
    args = ["run", str(cfg), "--out", str(run), "--nominal-only", "--quiet"]
    proc = subprocess.Popen(
        [sys.executable, "-c", _SLOW_WRITE, *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    reap(proc.pid)
    assert proc.stdout is not None and proc.stdout.readline() == "writing\n"
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=10)
    assert _snapshot(run) == before  # the previous run, byte for byte
    stale = [p for p in run.parent.iterdir() if p.name.startswith(".run.mjplan-tmp-")]
    if sig == signal.SIGKILL:
        assert len(stale) == 1 and (stale[0] / "task.csv").is_file()  # nothing could clean
    else:
        assert proc.returncode == 143 and err.endswith(
            "interrupted; nothing was written (terminated)\n"
        )
        assert stale == []  # the handler's exception removed it on the way out
    assert main(args) == 0
    assert "replaced the run" in capsys.readouterr().err
    assert not [p for p in run.parent.iterdir() if p.name.startswith(".run.")]
    after = _snapshot(run)
    assert after.keys() == before.keys()
    for name in ("task.csv", "nominal.csv", "plan.csv"):  # report.json has new timings
        assert after[name] == before[name]  # the same config plans the same bytes


def test_a_write_that_fails_is_one_line_and_leaves_the_previous_run(
    previous: tuple[Path, Path],
) -> None:
    cfg, run = previous
    (run / "figures").mkdir()
    (run / "figures" / "cost.png").write_bytes(b"png")
    before = _snapshot(run)
    limit = 100_000  # bytes: each CSV is larger, so the first write fails with EFBIG

    def small_files() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    proc = _mjplan(
        "run", str(cfg), "--out", str(run), "--nominal-only", "--quiet", preexec_fn=small_files
    )
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 2
    assert re.fullmatch(
        r"mjplan: error: cannot write '.*run': File too large; nothing there was changed\n",
        err,
    ), err
    assert _snapshot(run) == before
    assert sorted(p.name for p in run.parent.iterdir()) == ["run", "short.yaml"]


def test_an_interrupt_says_what_was_written(
    previous: tuple[Path, Path],
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    cfg, run = previous
    import mjplan.cli as cli

    def interrupt(*args: Any, **kwargs: Any) -> None:
        raise KeyboardInterrupt

    def run_main(args: list[str]) -> int:
        try:
            return main(args)
        except KeyboardInterrupt:  # not caught: it would end the whole test session
            pytest.fail("main let KeyboardInterrupt through")

    monkeypatch.setattr(cli, "_plot_folder", interrupt)
    out = run.parent / "other"
    assert run_main(["run", str(cfg), "--out", str(out), "--nominal-only", "--plots"]) == 130
    err = capsys.readouterr().err
    assert err == f"mjplan: error: interrupted; wrote the run in {str(out)!r}, nothing after\n"
    import mjplan.planner

    monkeypatch.setattr(mjplan.planner, "plan", interrupt)  # what `mjplan run` imports
    before = _snapshot(run)
    assert run_main(["run", str(cfg), "--out", str(run), "--quiet"]) == 130
    assert capsys.readouterr().err == "mjplan: error: interrupted; nothing was written\n"
    assert _snapshot(run) == before


# ---------------------------------------------------------------------------- replacing
def test_force_replaces_a_run_of_another_config_with_its_figures_and_study(
    previous: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    _, run = previous
    (run / "figures").mkdir()
    (run / "figures" / "cost.png").write_bytes(b"old plan")
    (run / "compensate").mkdir()
    (run / "compensate" / "compensate.json").write_text("{}")
    (run / "replay.html").write_text("<html><!-- mjplan replay --></html>")  # mjplan's
    other = _short(tmp_path, "other.yaml", trajectory__blend_radius=0.05)
    args = ["run", str(other), "--out", str(run), "--nominal-only", "--quiet"]
    assert main(args) == 2
    assert "holds a run of another config" in capsys.readouterr().err
    assert main([*args, "--force"]) == 0
    assert capsys.readouterr().err == (
        f"mjplan: replaced the run in {str(run)!r} (made from another config; --force)\n"
    )
    assert sorted(p.name for p in run.iterdir()) == [
        "nominal.csv",
        "plan.csv",
        "report.json",
        "task.csv",
    ]
    assert json.loads((run / "report.json").read_text())["config"] == str(other)


def test_runs_built_in_code_replace_each_other(tmp_path: Path) -> None:
    from mjplan.config import load_config
    from mjplan.io import OutputError, write_run
    from mjplan.planner import build, plan

    result = plan(build(load_config(_short(tmp_path))), optimize=False)
    out = tmp_path / "run"
    write_run(out, result)
    write_run(out, result)  # no config file either time: the caller chose the folder
    with pytest.raises(OutputError, match="holds a run of another config"):
        write_run(out, result, config_path=str(tmp_path / "short.yaml"))


def test_output_folders_get_the_users_umask(tmp_path: Path) -> None:
    cfg = _short(tmp_path)
    old = os.umask(0o027)
    try:
        assert main(["run", str(cfg), "--out", str(tmp_path / "run"), "--nominal-only"]) == 0
    finally:
        os.umask(old)
    assert (tmp_path / "run").stat().st_mode & 0o777 == 0o750  # mkdtemp alone gives 0o700
    assert {p.stat().st_mode & 0o777 for p in (tmp_path / "run").iterdir()} == {0o640}


def test_stale_temporary_folders_of_dead_writers_only_are_removed(
    previous: tuple[Path, Path],
) -> None:
    cfg, run = previous
    dead = run.parent / ".run.mjplan-tmp-999999999-abc"  # beyond any pid
    live = run.parent / f".run.mjplan-tmp-{os.getpid()}-def"  # a concurrent writer's
    user = run.parent / ".run.backup"  # not mjplan's name
    for folder in (dead, live, user):
        folder.mkdir()
        (folder / "x").write_text("x")
    assert main(["run", str(cfg), "--out", str(run), "--nominal-only", "--quiet"]) == 0
    assert not dead.exists() and live.is_dir() and user.is_dir()


def test_a_run_killed_between_two_renames_is_put_back(
    previous: tuple[Path, Path], monkeypatch: pytest.MonkeyPatch
) -> None:
    import mjplan.io as mio

    cfg, run = previous
    before = _snapshot(run)
    # where the system cannot swap in one step, a replacement is two renames; a SIGKILL
    # between them leaves the previous run in .run.mjplan-old-PID-XXXX and no run folder
    trash = run.parent / ".run.mjplan-old-999999999-abc"
    trash.mkdir()
    run.rename(trash / "old")
    target = mio.check_run_target(run, cfg)  # what the next write checks first
    assert target.previous == "same" and _snapshot(run) == before and not trash.exists()
    monkeypatch.setattr(mio, "_exchange", lambda a, b: False)  # the two-rename path itself
    assert main(["run", str(cfg), "--out", str(run), "--nominal-only", "--quiet"]) == 0
    assert sorted(p.name for p in run.parent.iterdir()) == ["run", "short.yaml"]


def test_run_ignores_compensator_settings_that_depend_on_the_period(tmp_path: Path) -> None:
    # the default rate_time_constant (0.01 s) is below this period: only compensate minds
    cfg = _short(tmp_path, planner__period=0.02)
    assert main(["run", str(cfg), "--out", str(tmp_path / "run"), "--nominal-only", "--quiet"]) == 0


# ---------------------------------------------------------------------------- stale results
def test_compensate_reuses_a_plan_only_for_the_same_config_and_urdf(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    urdf = tmp_path / "rrrtt.urdf"
    urdf.write_text((ROOT / "urdf" / "rrrtt.urdf").read_text())
    # no window above this threshold: the plan is the nominal, so planning is quick
    cfg = _short(tmp_path, optimizer__threshold=1e15)
    data = yaml.safe_load(cfg.read_text())
    data["robot"]["urdf"] = str(urdf)
    cfg.write_text(yaml.safe_dump(data))
    out = tmp_path / "run"
    args = ["compensate", str(cfg), "--out", str(out), "--runs", "1"]
    assert main(args) == 0
    assert f"plan written to {out}" in capsys.readouterr().out
    report = json.loads((out / "report.json").read_text())
    assert report["model_sha256"] and report["model_file"] == str(urdf)
    assert main(args) == 0
    assert f"plan reused from {out}" in capsys.readouterr().out
    urdf.write_text(urdf.read_text().replace('origin xyz="1 0 0"', 'origin xyz="1.1 0 0"', 1))
    assert main(args) == 0
    captured = capsys.readouterr()
    assert f"plan written to {out}" in captured.out
    assert "made from the same config, but its URDF has changed since" in captured.err
    assert json.loads((out / "report.json").read_text())["model_sha256"] != report["model_sha256"]


def test_compensate_plans_again_over_a_nominal_only_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cfg = _short(tmp_path, optimizer__threshold=1e15)
    out = tmp_path / "run"
    assert main(["run", str(cfg), "--out", str(out), "--nominal-only", "--quiet"]) == 0
    assert json.loads((out / "report.json").read_text())["nominal_only"] is True
    capsys.readouterr()
    assert main(["compensate", str(cfg), "--out", str(out), "--runs", "1"]) == 0
    captured = capsys.readouterr()
    assert f"plan written to {out}" in captured.out
    assert "made from the same config, but without the optimizer" in captured.err
    assert json.loads((out / "report.json").read_text())["nominal_only"] is False


def test_a_config_edited_since_the_run_is_a_warning(previous: tuple[Path, Path]) -> None:
    cfg, run = previous
    assert load_run(run).warnings == ()
    cfg.write_text(cfg.read_text() + "# a comment changes the bytes, not the run\n")
    (warning,) = load_run(run).warnings
    assert "has changed since run" in warning


# ---------------------------------------------------------------------------- the viewer
def _listening(port: int) -> list[str]:
    """Local addresses (hex, as /proc/net/tcp writes them) listening on ``port``."""
    found = []
    for line in Path("/proc/net/tcp").read_text().splitlines()[1:]:
        local, state = line.split()[1], line.split()[3]
        addr, hex_port = local.split(":")
        if state == "0A" and int(hex_port, 16) == port:
            found.append(addr)
    return found


def test_live_replay_listens_on_loopback_and_sigterm_stops_its_server(
    previous: tuple[Path, Path], reap: Any
) -> None:
    pytest.importorskip("meshcat")
    _, run = previous
    proc = _mjplan("replay", str(run), "--no-browser", "--no-nominal")
    reap(proc.pid)
    assert proc.stdout is not None
    line = proc.stdout.readline()
    match = re.match(r"meshcat viewer: http://127\.0\.0\.1:(\d+)/static/", line)
    assert match, line + (proc.stderr.read() if proc.stderr else "")
    server = _children(proc.pid)
    for pid in server:
        reap(pid)
    assert server, "the meshcat server runs as a child"
    assert _listening(int(match.group(1))) == ["0100007F"]  # 127.0.0.1, not 0.0.0.0
    sent = time.monotonic()
    proc.send_signal(signal.SIGTERM)
    proc.communicate(timeout=5)
    assert proc.returncode == 0
    assert _wait_for(lambda: not any(_alive(p) for p in server), 5 - (time.monotonic() - sent))
