"""Seeded random task paths, for trying a robot on paths nobody designed for it.

A path starts where the tool is at a random configuration inside the central part of
every stroke, so its first via point is reachable within the limits; the others follow by
a random walk of straight segments (and small turns of the tool), so whether they are
reachable, and whether the path between them can be followed within the limits, is what
the planner has to find out. :func:`random_path` draws one; :func:`path_config` puts it
into a run configuration (the plain data of a YAML file) made from a template.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from mjplan.exceptions import ShapeError, TaskSpaceError
from mjplan.limits import JointLimits, stroke
from mjplan.robot import Robot
from mjplan.tasks import TaskSpace

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class RandomPath:
    """A drawn path.

    Attributes:
        via: Via points as task values, shape (k, len(task.value_names)).
        speeds: Tool speed per segment [m/s], shape (k - 1,).
        blend_radius: Blend radius [m].
        q_first: The configuration whose tool placement is the first via point.
    """

    via: FloatArray
    speeds: FloatArray
    blend_radius: float
    q_first: FloatArray


def _unit(rng: np.random.Generator, dim: int) -> FloatArray:
    v = rng.normal(size=dim)
    return np.asarray(v / np.linalg.norm(v), dtype=float)


def random_path(
    robot: Robot,
    task: TaskSpace,
    rng: np.random.Generator,
    *,
    limits: JointLimits | None = None,
    corners: tuple[int, int] = (3, 6),
    length: tuple[float, float] = (0.2, 0.8),
    speed: tuple[float, float] = (0.3, 1.0),
    blend: tuple[float, float] = (0.02, 0.08),
    turn: float = 0.3,
    spread: float = 0.6,
) -> RandomPath:
    """Draw a random LSPB path for ``robot`` in ``task``.

    Args:
        robot: The robot.
        task: The task space (``planar``, ``position``, ``pose`` or ``axis``).
        rng: The random generator (seed it for reproducible paths).
        limits: Joint limits of the start configuration (default: the URDF's).
        corners: Range of the number of via points, inclusive.
        length: Range of segment lengths [m].
        speed: Range of segment speeds [m/s].
        blend: Range of the blend radius [m] (capped at 0.45 of the shortest segment).
        turn: Largest change of the tool's orientation between via points [rad]
            (planar heading, or the angle of a random rotation of the tool for a pose
            or an axis).
        spread: Fraction of each stroke (about its middle) the start configuration is
            drawn from.

    Returns:
        The path.
    """
    if not 0 < spread <= 1:
        raise ShapeError(f"spread = {spread} must be in (0, 1]")
    lim = limits if limits is not None else JointLimits.of_robot(robot)
    centre, half = stroke(lim.lower, lim.upper, unbounded=np.pi)
    q0 = centre + rng.uniform(-spread, spread, centre.size) * half
    M = robot.placement(q0)
    k = int(rng.integers(corners[0], corners[1] + 1))
    planar = task.name == "planar"
    dim = 2 if planar else 3
    pos = [np.array(M.translation[:dim], dtype=float)]
    seg = rng.uniform(length[0], length[1], k - 1)
    for d in seg:
        pos.append(pos[-1] + d * _unit(rng, dim))
    if planar:
        theta = task.value(M)[2] + np.concatenate(
            [[0.0], np.cumsum(rng.uniform(-turn, turn, k - 1))]
        )
        via = np.column_stack([np.stack(pos), theta])
    elif task.name == "position":
        via = np.stack(pos)
    else:  # pose or axis: the tool turned by a random rotation at each via point
        R = M.rotation.copy()
        rows = [task.value(pin.SE3(R, pos[0]))]
        for p in pos[1:]:
            R = R @ pin.exp3(rng.uniform(0.0, turn) * _unit(rng, 3))
            rows.append(task.value(pin.SE3(R, p)))
        via = np.stack(rows)
    speeds = rng.uniform(speed[0], speed[1], k - 1)
    radius = min(float(rng.uniform(blend[0], blend[1])), 0.45 * float(seg.min()))
    return RandomPath(via=via, speeds=speeds, blend_radius=radius, q_first=q0)


def path_config(template: dict[str, Any], path: RandomPath, name: str) -> dict[str, Any]:
    """A run configuration (plain data) from a template with the path's trajectory.

    The template's robot, planner and optimizer settings are kept; its trajectory is
    replaced (quaternion orientation for a pose), and its seed is dropped, since a seed
    made for one path says nothing about another.
    """
    cfg = copy.deepcopy(template)
    traj = {
        key: cfg.get("trajectory", {})[key]
        for key in ("start_at_rest", "end_at_rest")
        if key in cfg.get("trajectory", {})
    }
    traj.update(
        via=[[float(v) for v in row] for row in path.via],
        speeds=[float(s) for s in path.speeds],
        blend_radius=float(path.blend_radius),
    )
    if cfg.get("task_space") == "pose":
        traj["orientation"] = "quaternion"
    cfg["trajectory"] = traj
    cfg.get("planner", {}).pop("seed", None)
    cfg["name"] = name
    return cfg


def position_template(template: dict[str, Any]) -> dict[str, Any]:
    """A pose template (the plain data of a run configuration) as a position one.

    For trying the position task space on a robot whose shipped config follows a pose: the
    tool point alone, its via points the poses' positions (x, y, z), without
    ``trajectory.orientation``. A position template comes back as a copy.

    Raises:
        TaskSpaceError: The template's task space is neither ``pose`` nor ``position``.
    """
    cfg = copy.deepcopy(template)
    space = cfg.get("task_space")
    if space not in ("pose", "position"):
        raise TaskSpaceError(
            f"a {space!r} template cannot become a position one: only a pose (or position) "
            "template names the tool point's position in its via points"
        )
    cfg["task_space"] = "position"
    traj = cfg.setdefault("trajectory", {})
    traj.pop("orientation", None)
    if "via" in traj:
        traj["via"] = [list(row)[:3] for row in traj["via"]]
    return cfg
