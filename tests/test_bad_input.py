"""The bad-input corpus: every case is one line ``mjplan: error: ...``, exit 2, nothing lost.

Each case sets up one bad input (an argument, a setting, a URDF, an output folder, a
damaged run) next to a previous run, runs the CLI in this process, and checks that the
exit status is 2, stderr is a single line naming the bad value, nothing was printed on
stdout, no traceback appeared, and the previous run and its folder are byte for byte as
they were (no file changed, none added, no temporary folder left beside them).
"""

from __future__ import annotations

import itertools
import json
import os
import shutil
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
import yaml
from conftest import ROOT

from mjplan.cli import main

BASE = ROOT / "configs" / "rrrtt_constrained.yaml"


def _base_data() -> dict[str, Any]:
    """The constrained RRRTT run cut to three via points (one corner): a second to plan."""
    data = yaml.safe_load(BASE.read_text())
    data["robot"]["urdf"] = str(ROOT / "urdf" / "rrrtt.urdf")
    data["trajectory"]["via"] = data["trajectory"]["via"][:3]
    data["trajectory"]["speeds"] = data["trajectory"]["speeds"][:2]
    return data


@pytest.fixture(scope="module")
def previous(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """A run of the base config, made once: (its config, its folder)."""
    tmp = tmp_path_factory.mktemp("previous")
    cfg = tmp / "base.yaml"
    cfg.write_text(yaml.safe_dump(_base_data()))
    out = tmp / "run"
    assert main(["run", str(cfg), "--out", str(out), "--nominal-only", "--quiet"]) == 0
    return cfg, out


@dataclass
class Ctx:
    """One case's world: a folder holding the base config and a copy of the previous run."""

    tmp: Path
    base: Path
    run: Path
    monkeypatch: pytest.MonkeyPatch

    def config(self, text: str | None = None, name: str = "bad.yaml", **changes: Any) -> str:
        """Write a config: raw ``text``, or the base with ``a__b=value`` changes."""
        path = self.tmp / name
        if text is None:
            data = _base_data()
            for dotted, value in changes.items():
                node = data
                *parents, last = dotted.split("__")
                for k in parents:
                    node = node.setdefault(k, {})
                node[last] = value
            text = yaml.safe_dump(data)
        path.write_text(text)
        return str(path)

    def urdf(self, old: str, new: str) -> str:
        """A copy of rrrtt.urdf with one text replaced."""
        text = (ROOT / "urdf" / "rrrtt.urdf").read_text()
        assert old in text
        path = self.tmp / "bad.urdf"
        path.write_text(text.replace(old, new, 1))
        return str(path)

    def damage(self, name: str, text: str) -> None:
        """Overwrite one file of the previous run (the damaged run is then the 'previous')."""
        (self.run / name).write_text(text)

    def damage_row(self, name: str, row: int, column: int, value: str | None) -> None:
        """Put ``value`` in one cell of a CSV of the previous run (None: remove the cell)."""
        lines = (self.run / name).read_text().splitlines()
        cells = lines[row + 1].split(",")  # row 0 is the first sample, under the header
        if value is None:
            del cells[column]
        else:
            cells[column] = value
        lines[row + 1] = ",".join(cells)
        self.damage(name, "\n".join(lines) + "\n")


def _base_text() -> str:
    return yaml.safe_dump(_base_data())


def _without(section: str, key: str) -> str:
    """The base config without one key (the base gives it)."""
    data = _base_data()
    del data[section][key]
    return yaml.safe_dump(data)


def _bomb() -> str:
    """A YAML alias bomb: nine anchors that expand to 9^9 strings if anything walks them.

    They are anchored inside ``planner.seed`` (read after the trajectory) and the bomb is
    the value of ``trajectory.blend_radius``, so the error message quotes it.
    """
    names = "abcdefghi"
    anchors = ['&a ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]']
    for prev, name in itertools.pairwise(names):
        anchors.append(f"&{name} [{', '.join([f'*{prev}'] * 9)}]")
    return (
        "robot: {urdf: rrrtt.urdf, tool_frame: tool}\n"
        "task_space: planar\n"
        f"planner: {{seed: [{', '.join(anchors)}]}}\n"
        "trajectory: {via: [[1, 0, 0], [1, 1, 0]], speeds: [1.0], blend_radius: *i}\n"
    )


Case = Callable[[Ctx], list[str]]


def _out(ctx: Ctx) -> list[str]:
    return ["--out", str(ctx.run)]


CASES: dict[str, tuple[Case, str | tuple[str, ...]]] = {
    # ---------------------------------------------------------------- --out and arguments
    "an argument the command does not take": (
        lambda c: ["run", str(c.base), *_out(c), "--bogus"],
        "run: unrecognized arguments: --bogus (see mjplan run --help)",
    ),
    "an option before the command": (
        lambda c: ["--bogus", "run", str(c.base), *_out(c)],
        "mjplan: error: unrecognized arguments: --bogus (see mjplan --help)",
    ),
    "an abbreviated option": (
        lambda c: ["run", str(c.base), "--ou", str(c.run)],
        "run: the following arguments are required: --out",
    ),
    "out is a file": (
        lambda c: ["run", str(c.base), "--out", str(c.run / "report.json")],
        "is a file",
    ),
    "out is the cwd": (
        lambda c: (c.monkeypatch.chdir(c.run), ["run", str(c.base), "--out", "."])[1],
        "is the current folder",
    ),
    "out is a parent of the cwd": (
        lambda c: (c.monkeypatch.chdir(c.run), ["run", str(c.base), "--out", ".."])[1],
        "is the current folder or one of its parents",
    ),
    "out is empty": (lambda c: ["run", str(c.base), "--out", ""], "empty --out"),
    "out holds the config": (
        lambda c: (
            (c.tmp / "cfgs").mkdir(),
            ["run", c.config(name="cfgs/c.yaml"), "--out", str(c.tmp / "cfgs")],
        )[1],
        "holds the config",
    ),
    "out is above the config": (
        lambda c: (
            (c.tmp / "a" / "b").mkdir(parents=True),
            ["run", c.config(name="a/b/c.yaml"), "--out", str(c.tmp / "a")],
        )[1],
        "holds the config",
    ),
    "out holds a user's files": (
        lambda c: (
            (c.tmp / "thesis").mkdir(),
            (c.tmp / "thesis" / "thesis.tex").write_text("x"),
            (c.tmp / "thesis" / "sub").mkdir(),
            ["run", str(c.base), "--out", str(c.tmp / "thesis")],
        )[-1],
        "'sub', 'thesis.tex'",
    ),
    "out holds a run plus a user's file": (
        lambda c: ((c.run / "notes.txt").write_text("mine"), ["run", str(c.base), *_out(c)])[1],
        "'notes.txt'",
    ),
    "out holds a run of another config": (
        lambda c: ["run", c.config(trajectory__blend_radius=0.05), *_out(c)],
        "another config",
    ),
    "a planar robot given the position task": (
        lambda c: ["run", c.config(task_space="position"), *_out(c)],
        "cannot move its tool frame 'tool' along z of the position task space in any pose",
    ),
    "compensate --seed -1": (
        lambda c: ["compensate", str(c.base), *_out(c), "--seed", "-1"],
        "'-1' is not a whole number >= 0",
    ),
    "compensate --runs 0": (
        lambda c: ["compensate", str(c.base), *_out(c), "--runs", "0"],
        "'0' is not a whole number from 1 to 1000",
    ),
    "replay --fps nan": (
        lambda c: ["replay", str(c.run), "--html", str(c.tmp / "r.html"), "--fps", "nan"],
        "'nan' is not a frame rate",
    ),
    "replay --host ipv6": (
        lambda c: ["replay", str(c.run), "--host", "::1"],
        "'::1' is not a host name",
    ),
    "replay --html over a user's file": (
        lambda c: (
            (c.tmp / "notes.html").write_text("<html>mine</html>"),
            ["replay", str(c.run), "--html", str(c.tmp / "notes.html")],
        )[1],
        "is not an mjplan replay",
    ),
    # ---------------------------------------------------------------- settings
    "threshold nan": (
        lambda c: ["run", c.config(optimizer__threshold=float("nan")), *_out(c)],
        ("'optimizer.threshold' in ", ": nan is out of range", ">= 0"),
    ),
    "eps nan": (
        lambda c: ["run", c.config(optimizer__eps=float("nan")), *_out(c)],
        ("'optimizer.eps' in ", ": nan is out of range", "in (0, 1)"),
    ),
    "rho negative": (
        lambda c: ["run", c.config(optimizer__rho=-3.0), *_out(c)],
        ("'optimizer.rho' in ", ": -3.0 is out of range", "> 0"),
    ),
    "sigma_min negative": (
        lambda c: ["run", c.config(planner__sigma_min=-1.0), *_out(c)],
        ("'planner.sigma_min' in ", ": -1.0 is out of range", "> 0"),
    ),
    "a penalty without a gain": (
        lambda c: ["run", c.config(_without("planner", "gain")), *_out(c)],
        ("'planner.penalty' in ", "planner.gain is not given", "set planner.gain > 0"),
    ),
    "sigma_min nan": (
        lambda c: ["run", c.config(planner__sigma_min=float("nan")), *_out(c)],
        ("'planner.sigma_min' in ", ": nan is out of range"),
    ),
    "lead negative": (
        lambda c: ["run", c.config(optimizer__lead=-0.1), *_out(c)],
        ("'optimizer.lead' in ", ": -0.1 is out of range", ">= 0"),
    ),
    "lead infinite": (
        lambda c: ["run", c.config(optimizer__lead=float("inf")), *_out(c)],
        ("'optimizer.lead' in ", ": inf is out of range"),
    ),
    "period 1e-9: too many samples": (
        lambda c: ["run", c.config(planner__period=1e-9), *_out(c)],
        ("planner.period = 1e-09 s", "2.4e+09 samples", "at most 1,000,000"),
    ),
    "period 1e300": (
        lambda c: ["run", c.config(planner__period=1e300), *_out(c)],
        ("'planner.period' in ", ": 1e+300 is out of range", "in (0, 1]"),
    ),
    "speed 1e-300: too many samples": (
        lambda c: ["run", c.config(trajectory__speeds=[1e-300, 1.0]), *_out(c)],
        ("trajectory.speeds", "e+303 samples", "at most 1,000,000"),
    ),
    "sensor_delay 1e9": (
        lambda c: ["compensate", c.config(compensator__sensor_delay=10**9), *_out(c)],
        ("'compensator.sensor_delay' in ", ": 1000000000 is out of range", "[0, 1000000]"),
    ),
    "sensor_delay without the predictor, unstable": (
        lambda c: [
            "compensate",
            c.config(compensator__sensor_delay=50, compensator__predict_delay=False),
            *_out(c),
        ],
        ("compensator.sensor_delay = 50 periods without the predictor", "unstable: its largest"),
    ),
    "sensor_delay without the predictor, longer than the plan": (
        # judged by the plan's length first: the loop's check is an eigenvalue problem of
        # the delay's size (it asked for 7 TiB)
        lambda c: [
            "compensate",
            c.config(compensator__sensor_delay=1_000_000, compensator__predict_delay=False),
            *_out(c),
        ],
        ("compensator.sensor_delay = 1000000 periods", "not shorter than the plan"),
    ),
    "sensor_delay longer than the plan": (
        lambda c: ["compensate", c.config(compensator__sensor_delay=100_000), *_out(c)],
        ("compensator.sensor_delay = 100000 periods", "not shorter than the plan"),
    ),
    "rate_time_constant below the period, at compensate": (
        lambda c: ["compensate", c.config(planner__period=0.02), *_out(c)],
        ("compensator.rate_time_constant = 0.01 s", "one period (0.02 s)"),
    ),
    "task pole outside the unit circle": (
        lambda c: ["run", c.config(compensator__task_poles=[0.0, 1.5, 0.0]), *_out(c)],
        ("'compensator.task_poles[1]' in ", ": 1.5 is out of range", "in (-1, 1)"),
    ),
    "zeta above 1": (
        lambda c: ["run", c.config(compensator__zeta=1.5), *_out(c)],
        ("'compensator.zeta' in ", ": 1.5 is out of range", "in (0, 1)"),
    ),
    "line_order above max_order": (
        lambda c: ["run", c.config(optimizer__line_order=7, optimizer__max_order=6), *_out(c)],
        ("'optimizer.line_order' in ", ": 7 is above optimizer.max_order = 6"),
    ),
    "track_tol nan": (
        lambda c: ["run", c.config(planner__track_tol=float("nan")), *_out(c)],
        ("'planner.track_tol' in ", ": nan is out of range", "> 0"),
    ),
    "limits velocity negative": (
        lambda c: ["run", c.config(limits__velocity={"joint1": -1.0}), *_out(c)],
        ("'limits.velocity.joint1' in ", ": -1.0 is out of range", "> 0"),
    ),
    "limits position empty": (
        lambda c: ["run", c.config(limits__position={"joint4": [0.1, -0.1]}), *_out(c)],
        ("'limits.position.joint4' in ", "range [0.1, -0.1] is empty"),
    ),
    "workers 0": (
        lambda c: ["run", c.config(optimizer__workers=0), *_out(c)],
        ("'optimizer.workers' in ", ": 0 is out of range", "in [1, 256]"),
    ),
    "via point infinite": (
        lambda c: [
            "run",
            c.config(trajectory__via=[[1.0, 0.0, 0.0], [1.0, float("inf"), 0.0]]),
            *_out(c),
        ],
        "'trajectory.via[1][1]'",
    ),
    "duplicate YAML key": (
        lambda c: [
            "run",
            c.config(_base_text().replace("  eps: 0.001\n", "  eps: 0.001\n  eps: 0.01\n")),
            *_out(c),
        ],
        "key 'eps' appears twice (lines",
    ),
    "1e-3 is text in YAML 1.1": (
        lambda c: ["run", c.config(_base_text().replace("eps: 0.001", "eps: 1e-3")), *_out(c)],
        "write 1.0e-3",
    ),
    "alias bomb": (
        lambda c: ["run", c.config(_bomb()), *_out(c)],
        "'trajectory.blend_radius' in",
    ),
    "duplicate joint in robot.joints": (
        lambda c: [
            "run",
            c.config(robot__joints=["joint1", "joint2", "joint2", "joint4", "joint5"]),
            *_out(c),
        ],
        "'joint2' is named twice",
    ),
    "config not UTF-8": (
        lambda c: (
            (c.tmp / "latin1.yaml").write_bytes(_base_text().encode() + b"# caf\xe9\n"),
            ["run", str(c.tmp / "latin1.yaml"), *_out(c)],
        )[1],
        "not UTF-8",
    ),
    "config is a folder": (lambda c: ["run", str(c.tmp), *_out(c)], "is a folder"),
    "config missing": (
        lambda c: ["run", str(c.tmp / "nope.yaml"), *_out(c)],
        "nope.yaml' does not exist",
    ),
    # ---------------------------------------------------------------- URDFs
    "URDF links in a loop apart from the root": (
        lambda c: [
            "run",
            c.config(
                robot__urdf=c.urdf(
                    '<parent link="link1"/>\n    <child link="link2"/>',
                    '<parent link="link3"/>\n    <child link="link2"/>',
                )
            ),
            *_out(c),
        ],
        "joints ['joint2', 'joint3'] form a closed loop link2 <- link3 <- link2",
    ),
    "URDF origin nan": (
        lambda c: [
            "run",
            c.config(robot__urdf=c.urdf('origin xyz="1 0 0"', 'origin xyz="nan 0 0"')),
            *_out(c),
        ],
        "joint 'joint2' has origin xyz='nan 0 0'",
    ),
    "URDF origin inf": (
        lambda c: [
            "run",
            c.config(robot__urdf=c.urdf('origin xyz="1 0 0"', 'origin xyz="1 inf 0"')),
            *_out(c),
        ],
        "joint 'joint2' has origin xyz='1 inf 0'",
    ),
    "URDF origin absurd": (
        lambda c: [
            "run",
            c.config(robot__urdf=c.urdf('origin xyz="1 0 0"', 'origin xyz="1e300 0 0"')),
            *_out(c),
        ],
        "joint 'joint2' has origin xyz='1e300 0 0'",
    ),
    # ---------------------------------------------------------------- damaged runs
    "report.json truncated": (
        lambda c: (
            c.damage("report.json", (c.run / "report.json").read_text()[:100]),
            ["plot", str(c.run)],
        )[1],
        "report.json' is not valid JSON",
    ),
    "report.json not an object": (
        lambda c: (c.damage("report.json", "[1, 2]\n"), ["replay", str(c.run)])[1],
        "holds list, not a report object",
    ),
    "report.json samples wrong type": (
        lambda c: (
            c.damage(
                "report.json",
                json.dumps({**json.loads((c.run / "report.json").read_text()), "samples": "x"}),
            ),
            ["plot", str(c.run)],
        )[1],
        "samples = 'x'",
    ),
    "report.json windows not a list": (
        lambda c: (
            c.damage(
                "report.json",
                json.dumps({**json.loads((c.run / "report.json").read_text()), "windows": "x"}),
            ),
            ["plot", str(c.run)],
        )[1],
        "has windows = 'x', which mjplan does not write",
    ),
    "report.json window without its times": (
        lambda c: (
            c.damage(
                "report.json",
                json.dumps(
                    {
                        **json.loads((c.run / "report.json").read_text()),
                        "windows": [{"t0": "a", "tf": 1.0}],
                    }
                ),
            ),
            ["plot", str(c.run)],
        )[1],
        "has windows[0].t0 = 'a'",
    ),
    "weights planner.Q 1e12 apart": (
        lambda c: [
            "run",
            c.config(planner__Q=[1.0e-12, 1.0, 1.0, 1.0, 1.0]),
            "--out",
            str(c.tmp / "out"),
            "--nominal-only",
        ],
        ["planner.Q spans 1e+12x", "keep the weights within about 1e8 of each other"],
    ),
    "CSV truncated": (
        lambda c: (
            c.damage("plan.csv", (c.run / "plan.csv").read_text()[:5000]),
            ["plot", str(c.run)],
        )[1],
        "plan.csv' has",
    ),
    "CSV header only": (
        lambda c: (
            c.damage("task.csv", (c.run / "task.csv").read_text().splitlines()[0] + "\n"),
            ["plot", str(c.run)],
        )[1],
        "task.csv' has 0 rows",
    ),
    "CSV with NaN": (
        lambda c: (c.damage_row("nominal.csv", 3, 2, "nan"), ["plot", str(c.run)])[1],
        "nominal.csv' row 4 (line 5) holds a value that is not finite",
    ),
    "CSV with text": (
        lambda c: (c.damage_row("task.csv", 2, 1, "x1"), ["plot", str(c.run)])[1],
        "task.csv' row 3 (line 4) holds 'x1'",
    ),
    "CSV with a short row": (
        lambda c: (c.damage_row("plan.csv", 7, 5, None), ["plot", str(c.run)])[1],
        "plan.csv' row 8 (line 9) has 5 values; the header names 6",
    ),
    "CSV empty": (
        lambda c: (c.damage("plan.csv", ""), ["plot", str(c.run)])[1],
        "plan.csv' is empty",
    ),
    "plot with another robot's config": (
        lambda c: [
            "plot",
            str(c.run),
            "--config",
            c.config(robot__urdf=str(ROOT / "urdf" / "rrrrr.urdf"), planner__penalty={}),
        ],
        "gives robot 'rrrrr', but run",
    ),
    "replay with a config of another period": (
        lambda c: ["replay", str(c.run), "--config", c.config(planner__period=0.002)],
        "gives period T 0.002",
    ),
    "plot with a config of another path": (
        # mirrored about the x axis: the same robot, period and sample count
        lambda c: [
            "plot",
            str(c.run),
            "--config",
            c.config(trajectory__via=[[1.0, 0.0, 0.0], [1.0, -1.5, 0.0], [0.1, -1.5, 0.0]]),
        ],
        ["gives another task trajectory", "off the run's task samples at t ="],
    ),
    "a run name that is a path": (
        lambda c: [
            "run",
            c.config(_base_text().replace("name: rrrtt_constrained", "name: ../escape")),
            "--out",
            str(c.tmp / "out"),
        ],
        ["key 'name'", "'../escape' is not a plain folder name"],
    ),
    "a stage stroke past a kilometre": (
        lambda c: [
            "run",
            c.config(
                robot__mount={
                    "stage": {
                        "axes": ["x"],
                        "lower": [-1.0e7],
                        "upper": [1.0e7],
                        "velocity": [0.5],
                    }
                }
            ),
            "--out",
            str(c.tmp / "out"),
        ],
        ["robot.mount.stage.lower[0]", "-10000000.0 is out of range", "in [-1000, 1000]"],
    ),
    "an output folder name too long for its temporary folder": (
        lambda c: ["run", str(c.base), "--out", str(c.tmp / ("b" * 230))],
        ["is 230 bytes long", "a name of at most 215 bytes"],
    ),
    "a batch into a folder holding the user's batch.json": (
        lambda c: (
            (c.tmp / "mine").mkdir(),
            (c.tmp / "mine" / "batch.json").write_text("my notes\n"),
            ["batch", str(c.base), "--out", str(c.tmp / "mine"), "--scheduler", "none"],
        )[2],
        "holds files mjplan did not write ('batch.json')",
    ),
    "an output that is a symlink to nothing": (
        # followed, it would have made its target's folders wherever it points
        lambda c: (
            (c.tmp / "link").symlink_to(c.tmp / "nowhere" / "x"),
            ["run", str(c.base), "--out", str(c.tmp / "link")],
        )[1],
        ["link' is a symlink to", "nowhere/x', which does not exist"],
    ),
    "a locked joint outside its range": (
        lambda c: [
            "run",
            c.config(
                robot__joints=["joint1", "joint2", "joint3", "joint4"],
                robot__locked={"joint5": 50.0},
                planner__Q=[100.0, 100.0, 1.0, 1.0],
                planner__seed=[1.0, -2.0, 1.0, 0.0],
                planner__penalty={},
            ),
            *_out(c),
        ],
        "locked joint 'joint5' = 50 is outside its URDF range [-3, 3]",
    ),
    "a path file that is a FIFO": (
        # reading it would block until something writes to it: refused before it is opened
        lambda c: (
            os.mkfifo(c.tmp / "path.csv"),
            [
                "run",
                c.config(trajectory={"file": "path.csv", "speeds": [1.0], "blend_radius": 0.05}),
                *_out(c),
            ],
        )[1],
        "path.csv' (trajectory.file) is not a regular file",
    ),
    "a corner without a blend": (
        lambda c: ["run", c.config(trajectory__blend_radius=0.0), *_out(c)],
        ["blend radius 0 at via point 1", "the tool's velocity steps there"],
    ),
    "speed limits no path speed could keep": (
        # the speed the hint would check makes the path longer than the sample cap: it
        # says so instead of planning 10^13 samples
        lambda c: [
            "run",
            c.config(limits__velocity={"joint3": 1.0e-9, "joint4": 1.0e-9, "joint5": 1.0e-9}),
            "--out",
            str(c.tmp / "out"),
            "--nominal-only",
        ],
        ["limit 1e-09", "where the path takes more than 1,000,000 samples of planner.period"],
    ),
    "plot a folder that is no run": (
        lambda c: ["plot", str(c.tmp)],
        "is not a complete mjplan run folder",
    ),
}


def _snapshot(folder: Path) -> dict[str, bytes | None]:
    """Every path under ``folder`` (a folder as None) with its bytes."""
    return {
        str(p.relative_to(folder)): (p.read_bytes() if p.is_file() else None)
        for p in sorted(folder.rglob("*"))
    }


@pytest.mark.parametrize("name", list(CASES))
def test_bad_input_is_one_line_and_loses_nothing(
    name: str,
    previous: tuple[Path, Path],
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    base_cfg, base_run = previous
    base = tmp_path / "base.yaml"
    shutil.copy(base_cfg, base)
    run = tmp_path / "run"
    shutil.copytree(base_run, run)
    # the previous run's report names its config: this copy is a run of base.yaml here
    report = json.loads((run / "report.json").read_text())
    report["config_resolved"] = str(base)
    (run / "report.json").write_text(json.dumps(report, indent=2) + "\n")
    # a folder of its own as the current folder: a case that escaped its checks could
    # replace the current folder, and that must never be the repository (it once was)
    (tmp_path / "cwd").mkdir()
    monkeypatch.chdir(tmp_path / "cwd")
    case, expected = CASES[name]
    args = case(Ctx(tmp_path, base, run, monkeypatch))
    before = _snapshot(tmp_path)
    code = main(args)
    out, err = capsys.readouterr()
    assert code == 2, err
    assert err.startswith("mjplan: error: ") and err.endswith("\n")
    assert err.count("\n") == 1, err  # one line
    assert "Traceback" not in err and out == ""
    assert len(err) < 1000, err[:300]  # quoted values are shortened
    for fragment in (expected,) if isinstance(expected, str) else expected:
        assert fragment in err, err  # names the key and the bad value, says what is valid
    assert _snapshot(tmp_path) == before  # nothing changed, added or left behind


def test_the_corpus_covers_every_class() -> None:
    """One case or more for each class of bad input the README's Errors section names."""
    kinds = {
        "out": 7,
        "compensate --": 2,
        "replay --": 3,
        "nan": 3,
        "URDF origin": 3,
        "report.json": 3,
        "CSV": 4,
        "YAML": 2,
        "config": 4,
    }
    for word, least in kinds.items():
        assert sum(word in name for name in CASES) >= least, word


def test_a_config_error_is_reported_before_the_planner_is_imported(tmp_path: Path) -> None:
    # a fresh process: `import mjplan`, `mjplan keys` and a bad config load neither the
    # numerical stack nor the planner (they are imported by the command that plans)
    bad = tmp_path / "bad.yaml"
    bad.write_text("trajectory: {}\n")
    code = (
        "import contextlib, io, sys\n"
        "import mjplan\n"
        "from mjplan.cli import main\n"
        "with contextlib.redirect_stdout(io.StringIO()):\n"
        "    assert main(['keys']) == 0\n"
        "err = io.StringIO()\n"
        "with contextlib.redirect_stderr(err):\n"
        f"    assert main(['run', {str(bad)!r}, '--out', {str(tmp_path / 'out')!r}]) == 2\n"
        "assert \"missing key 'robot'\" in err.getvalue(), err.getvalue()\n"
        "heavy = ('numpy', 'scipy', 'pinocchio', 'numba', 'mjplan.planner', 'mjplan.io')\n"
        "print(sorted(m for m in heavy if m in sys.modules))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT
    )
    assert out.stdout.strip() == "[]", out.stdout + out.stderr
    assert not (tmp_path / "out").exists()
