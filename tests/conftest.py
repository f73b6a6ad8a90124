"""Shared fixtures and numerical helpers for the test suite."""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from mjplan.robot import Robot

ROOT = Path(__file__).resolve().parents[1]
URDF = ROOT / "urdf"


@pytest.fixture(autouse=True, scope="session")
def _own_cache_dir(tmp_path_factory: pytest.TempPathFactory) -> None:
    # the suite keeps mjplan's cache (URDF verdicts) in a folder of its own, not the user's
    os.environ["MJPLAN_CACHE_DIR"] = str(tmp_path_factory.mktemp("mjplan-cache"))


@pytest.fixture(scope="session")
def rrrtt() -> Robot:
    return Robot.from_urdf(URDF / "rrrtt.urdf", "tool")


@pytest.fixture(scope="session")
def rrrrr() -> Robot:
    return Robot.from_urdf(URDF / "rrrrr.urdf", "tool")


@pytest.fixture(scope="session")
def panda() -> Robot:
    return Robot.from_example("panda")


@pytest.fixture(scope="session")
def robots(rrrtt: Robot, rrrrr: Robot, panda: Robot) -> dict[str, Robot]:
    return {"rrrtt": rrrtt, "rrrrr": rrrrr, "panda": panda}


def derivative(f: Callable[[float], np.ndarray], h: float = 1e-3) -> np.ndarray:
    """Derivative of f at 0 by Richardson-extrapolated central differences (error O(h^4))."""
    d1 = (f(h) - f(-h)) / (2 * h)
    d2 = (f(h / 2) - f(-h / 2)) / h
    return (4 * d2 - d1) / 3


def rel_err(a: np.ndarray, b: np.ndarray) -> float:
    """Largest entry error relative to the reference's scale (at least 1)."""
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b))) / max(1.0, np.max(np.abs(b))))


def random_state(n: int, seed: int, scale: float = 1.0) -> tuple[np.ndarray, ...]:
    rng = np.random.default_rng(seed)
    return tuple(rng.uniform(-scale, scale, n) for _ in range(4))


def perturbed_config(name: str, seed: int, spread: float):
    """A shipped config with its via points moved by up to ``spread`` [m] in x and y and its
    speeds scaled by 0.7 .. 1.3, seeded: a random LSPB path on the config's robot."""
    import dataclasses

    from mjplan.config import load_config

    cfg = load_config(ROOT / "configs" / f"{name}.yaml")
    rng = np.random.default_rng([seed, 11])
    via = np.array(cfg.trajectory.via)
    via[:, :2] += rng.uniform(-spread, spread, size=(len(via), 2))
    speeds = tuple(float(s) for s in rng.uniform(0.7, 1.3, size=len(cfg.trajectory.speeds)))
    trajectory = dataclasses.replace(
        cfg.trajectory, via=tuple(map(tuple, via.tolist())), speeds=speeds
    )
    return dataclasses.replace(cfg, trajectory=trajectory)


#: bench/bench_random.py's path shapes per robot: its template config and the ranges of
#: segment length [m], speed [m/s] and blend length [m] its paths are drawn from
RANDOM_PATHS = {
    "rrrtt": ("rrrtt_constrained", (0.3, 1.5), (0.3, 1.5), (0.02, 0.1)),
    "rrrrr": ("rrrrr_constrained", (0.3, 2.0), (0.3, 1.5), (0.02, 0.1)),
    "planar6": ("planar6_square", (0.1, 0.5), (0.1, 0.6), (0.02, 0.06)),
    "gantry_arm": ("gantry_arm_pose", (0.05, 0.4), (0.05, 0.3), (0.01, 0.04)),
}


def bench_random_config(robot: str, seed: int, index: int) -> tuple[dict, Path]:
    """bench_random's path ``index`` of ``robot`` (``seed``) as config data, with one
    worker, and its template's path (for :func:`build_config`)."""
    import dataclasses

    import yaml

    from mjplan.config import from_dict
    from mjplan.planner import build
    from mjplan.random_paths import path_config, random_path

    template, length, speed, blend = RANDOM_PATHS[robot]
    tpath = ROOT / "configs" / f"{template}.yaml"
    data = yaml.safe_load(tpath.read_text())
    data.setdefault("optimizer", {})["workers"] = 1
    base = build(dataclasses.replace(from_dict(data, str(tpath)), path=tpath))
    path = random_path(
        base.robot,
        base.task,
        np.random.default_rng([seed, index]),
        length=length,
        speed=speed,
        blend=blend,
        turn=0.3,
    )
    return path_config(data, path, f"{robot}_{index}"), tpath


def build_config(data: dict, tpath: Path):
    """Build config data whose relative paths are the template's at ``tpath``."""
    import dataclasses

    from mjplan.config import from_dict
    from mjplan.planner import build

    return build(dataclasses.replace(from_dict(data, str(tpath)), path=tpath))


def bench_random_problem(robot: str, seed: int, index: int):
    """bench_random's path ``index`` of ``robot`` (``seed``), built, with one worker."""
    return build_config(*bench_random_config(robot, seed, index))
