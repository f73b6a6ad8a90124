"""Figures, the meshcat replay in a real browser, progress output, the notebook."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from mjplan.cli import main
from mjplan.io import load_run

ROOT = Path(__file__).resolve().parents[1]


def _short_config(tmp_path: Path) -> Path:
    """The constrained RRRRR run cut to its first three via points (two corners)."""
    data = yaml.safe_load((ROOT / "configs" / "rrrrr_constrained.yaml").read_text())
    data["robot"]["urdf"] = str(ROOT / "urdf" / "rrrrr.urdf")
    data["trajectory"]["via"] = data["trajectory"]["via"][:3]
    data["trajectory"]["speeds"] = data["trajectory"]["speeds"][:2]
    path = tmp_path / "short.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.fixture(scope="module")
def short_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    tmp = tmp_path_factory.mktemp("viz")
    cfg = _short_config(tmp)
    out = tmp / "run"
    assert main(["run", str(cfg), "--out", str(out), "--quiet", "--plots"]) == 0
    return out


def _png(path: Path) -> np.ndarray:
    import matplotlib.image

    return np.asarray(matplotlib.image.imread(path))


def test_run_with_plots_writes_every_figure(short_run: Path) -> None:
    from mjplan.viz.figures import FIGURES

    files = sorted(p.name for p in (short_run / "figures").iterdir())
    assert files == sorted(FIGURES)
    for name in FIGURES:
        img = _png(short_run / "figures" / name)
        assert img.shape[0] > 300 and img.shape[1] > 300
        assert img[..., :3].std() > 0.05, f"{name} is blank"  # drawn, not an empty canvas


def test_mesh_and_z_figures_come_from_the_report(short_run: Path) -> None:
    report = json.loads((short_run / "report.json").read_text())
    wins = [w for w in report["windows"] if w.get("iterations")]
    assert wins, "the short run has an optimized window"
    for w in wins:
        for it in w["iterations"]:
            b = it["bounds"]
            assert b[0] == pytest.approx(w["t0"]) and b[-1] == pytest.approx(w["tf"])
            assert len(b) == it["elements"] + 1 and np.all(np.diff(b) > 0)
            assert len(it["z"]) == len(it["z_times"])
            assert all(len(row) == len(w["z_joints"]) for row in it["z"])
    # the z traces are the plan's z joints where the final iteration was spliced
    run = load_run(short_run)
    w = max(wins, key=lambda w: w["nominal_cost"])
    best = min(w["iterations"], key=lambda it: it["measured_objective"])
    cols = [run.problem.robot.joint_names.index(j) for j in w["z_joints"]]
    idx = np.searchsorted(run.t, np.array(best["z_times"]) - 1e-9)
    np.testing.assert_allclose(run.q_plan[idx][:, cols], np.array(best["z"]), atol=1e-12)


def test_mjplan_plot_redraws_and_refuses_a_bad_folder(
    short_run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (short_run / "figures" / "cost.png").unlink()
    assert main(["plot", str(short_run)]) == 0
    assert (short_run / "figures" / "cost.png").is_file()
    assert "wrote 6 figures" in capsys.readouterr().out
    assert main(["plot", str(tmp_path)]) == 2
    assert "not a complete mjplan run folder" in capsys.readouterr().err


# ------------------------------------------------------------------------ the browser
def _chromium() -> str | None:
    for name in ("chromium", "chromium-browser", "google-chrome"):
        found = shutil.which(name)
        if found:
            return found
    return None


def _screenshot(browser: str, url: str, out: Path, profile: Path) -> np.ndarray:
    cmd = [
        browser,
        "--headless",
        "--no-sandbox",
        "--use-angle=swiftshader",
        "--enable-unsafe-swiftshader",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        f"--user-data-dir={profile}",
        "--window-size=900,700",
        "--virtual-time-budget=6000",
        f"--screenshot={out}",
        url,
    ]
    subprocess.run(cmd, check=True, capture_output=True, timeout=180)
    return _png(out)[..., :3]


def _warm(img: np.ndarray) -> np.ndarray:
    """Mask of the micro links' orange and the tool's red (the sky and grid are blue/grey)."""
    r, b = img[..., 0], img[..., 2]
    return (r > b + 0.25) & (r > 0.3)


def test_replay_html_renders_and_moves_in_headless_chromium(
    short_run: Path, tmp_path: Path
) -> None:
    browser = _chromium()
    if browser is None:
        if os.environ.get("MJPLAN_REQUIRE_BROWSER"):
            pytest.fail("no Chromium on this machine: .ci/run installs Debian's `chromium`")
        pytest.skip("no Chromium (install Debian's `chromium` to run the browser test)")
    html = tmp_path / "replay.html"
    assert main(["replay", str(short_run), "--html", str(html)]) == 0
    text = html.read_text()
    # standalone: no script, style or image fetched from anywhere
    assert "<script src" not in text and "<link" not in text
    duration = json.loads((short_run / "report.json").read_text())["duration"]
    shots = {
        t: _screenshot(
            browser, f"{html.as_uri()}#t={t}", tmp_path / f"t{t}.png", tmp_path / f"p{t}"
        )
        for t in (0.2, round(0.8 * duration, 2))
    }
    a, b = shots.values()
    for img in (a, b):
        assert _warm(img).sum() > 30, "the robot did not render"
    moved = np.abs(a - b).max(axis=2) > 0.1
    assert moved.sum() > 200, "the robot did not move between the two times"
    ca = np.argwhere(_warm(a)).mean(axis=0)
    cb = np.argwhere(_warm(b)).mean(axis=0)
    assert np.linalg.norm(ca - cb) > 5  # the micro links (and the tool) are elsewhere


def test_replay_refuses_a_bad_target(
    short_run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["replay", str(short_run), "--html", str(tmp_path)]) == 2
    assert "is a folder" in capsys.readouterr().err
    assert main(["replay", str(short_run), "--html", str(tmp_path / "x.html"), "--fps", "0"]) == 2
    assert "frame rate" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


# ------------------------------------------------------------------------ progress
def _run_cli(args: list[str], tty: bool) -> tuple[str, str]:
    code = "import sys; from mjplan.cli import main; sys.exit(main(sys.argv[1:]))"
    if not tty:
        p = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True)
        assert p.returncode == 0, p.stderr
        return p.stdout, p.stderr
    import pty

    out_r, out_w = os.pipe()
    err_master, err_slave = pty.openpty()  # stderr is a terminal, stdout a pipe
    p = subprocess.Popen(
        [sys.executable, "-c", code, *args], stdout=out_w, stderr=err_slave, close_fds=True
    )
    os.close(out_w)
    os.close(err_slave)
    chunks, errs = [], []
    while True:
        try:
            data = os.read(err_master, 4096)
        except OSError:
            break
        if not data:
            break
        errs.append(data)
    with os.fdopen(out_r) as f:
        chunks.append(f.read())
    assert p.wait() == 0
    return "".join(chunks), b"".join(errs).decode(errors="replace")


def test_progress_shows_on_a_terminal_only(tmp_path: Path) -> None:
    cfg = _short_config(tmp_path)
    _, err = _run_cli(["run", str(cfg), "--out", str(tmp_path / "a")], tty=True)
    assert "optimizing windows: 1/" in err
    _, err = _run_cli(["run", str(cfg), "--out", str(tmp_path / "b"), "--quiet"], tty=True)
    assert err == ""
    out, err = _run_cli(["run", str(cfg), "--out", str(tmp_path / "c")], tty=False)
    assert err == "" and "optimized" in out


# ------------------------------------------------------------------------ the notebook
def test_walkthrough_notebook_executes(tmp_path: Path) -> None:
    import nbformat
    from nbclient import NotebookClient

    nb = nbformat.read(ROOT / "notebooks" / "walkthrough.ipynb", as_version=4)
    os.environ["MJPLAN_NOTEBOOK_OUT"] = str(tmp_path / "walkthrough")
    try:
        NotebookClient(
            nb,
            timeout=600,
            kernel_name="python3",
            resources={"metadata": {"path": str(ROOT / "notebooks")}},
        ).execute()
    finally:
        del os.environ["MJPLAN_NOTEBOOK_OUT"]
    assert (tmp_path / "walkthrough" / "replay.html").is_file()
    assert (tmp_path / "walkthrough" / "figures" / "cost.png").is_file()
    images = [
        o
        for c in nb.cells
        if c.cell_type == "code"
        for o in c.outputs
        if "image/png" in o.get("data", {})
    ]
    assert len(images) >= 3
    text = "".join(
        o.get("data", {}).get("text/markdown", "")
        for c in nb.cells
        if c.cell_type == "code"
        for o in c.outputs
    )
    assert "| nominal |" in text and "| optimized |" in text
