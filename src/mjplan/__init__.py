"""mjplan: minimum-jerk joint motion for redundant robots on a prescribed tool trajectory.

The package follows P. Freeman's 2012 dissertation; each module holds one concept of it
(see the README's module map). Importing :mod:`mjplan` loads nothing but its error
types: each public name loads its module when first used, and the optional viewers and
plotting libraries, and the compiled kernels, when first called.

The public API, in the order of a run::

    import mjplan

    problem = mjplan.build(mjplan.load_config("configs/rrrtt_constrained.yaml"))
    result = mjplan.plan(problem)
    mjplan.write_run("runs/rrrtt", result, "configs/rrrtt_constrained.yaml")
    run = mjplan.load_run("runs/rrrtt")
    mjplan.write_figures(run)                  # needs matplotlib (the viz extra)
    mjplan.write_replay(run, "runs/rrrtt.html")  # needs meshcat (the viz extra)

or, without a config file, :meth:`Problem.create` from a :class:`Robot`, a
:class:`TaskSpace` and a :class:`TaskTrajectory`.
"""

from __future__ import annotations

import importlib
from pathlib import Path
from typing import TYPE_CHECKING, Any

from mjplan.exceptions import MjplanError

if TYPE_CHECKING:
    from mjplan.batch import BatchResult, run_batch
    from mjplan.config import RunConfig, from_dict, load_config
    from mjplan.io import RunData, load_run, write_run
    from mjplan.kinematics import TaskKinematics, task_kinematics
    from mjplan.limits import JointLimits, LimitError
    from mjplan.mounting import Stage, mounted
    from mjplan.planner import PlanResult, Problem, UnreachableError, build, plan
    from mjplan.projection import Projection, project_to_task, weighted_pinv
    from mjplan.random_paths import random_path
    from mjplan.robot import Robot, example_robot_names
    from mjplan.tasks import TaskSpace, task_space
    from mjplan.trajectory import TaskTrajectory

# Each public name and the module that defines it, imported on first use (PEP 562): a
# command that only reads a config, or prints an error, does not pay for Pinocchio, SciPy
# and the optimizer, and ``import mjplan`` stays a few milliseconds.
_LAZY = {
    "BatchResult": "batch",
    "run_batch": "batch",
    "RunConfig": "config",
    "from_dict": "config",
    "load_config": "config",
    "RunData": "io",
    "load_run": "io",
    "write_run": "io",
    "TaskKinematics": "kinematics",
    "task_kinematics": "kinematics",
    "JointLimits": "limits",
    "LimitError": "limits",
    "Stage": "mounting",
    "mounted": "mounting",
    "PlanResult": "planner",
    "Problem": "planner",
    "UnreachableError": "planner",
    "build": "planner",
    "plan": "planner",
    "Projection": "projection",
    "project_to_task": "projection",
    "weighted_pinv": "projection",
    "random_path": "random_paths",
    "Robot": "robot",
    "example_robot_names": "robot",
    "TaskSpace": "tasks",
    "task_space": "tasks",
    "TaskTrajectory": "trajectory",
}


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'mjplan' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"mjplan.{module}"), name)
    globals()[name] = value  # the next lookup is a plain attribute
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


__all__ = [
    "BatchResult",
    "JointLimits",
    "LimitError",
    "MjplanError",
    "PlanResult",
    "Problem",
    "Projection",
    "Robot",
    "RunConfig",
    "RunData",
    "Stage",
    "TaskKinematics",
    "TaskSpace",
    "TaskTrajectory",
    "UnreachableError",
    "build",
    "example_robot_names",
    "from_dict",
    "load_config",
    "load_run",
    "mounted",
    "plan",
    "project_to_task",
    "random_path",
    "run_batch",
    "task_kinematics",
    "task_space",
    "weighted_pinv",
    "write_figures",
    "write_replay",
    "write_run",
]

__version__ = "0.1.0"


def write_figures(run: RunData | str | Path, out_dir: str | Path | None = None) -> list[Path]:
    """Draw the thesis's figures of a run into ``out_dir`` (default ``RUN/figures``).

    Args:
        run: A run read back by :func:`load_run`, or its folder.
        out_dir: Where the PNGs go; the folder is replaced whole when they are complete.

    Returns:
        The PNG files written.

    Raises:
        MjplanError: matplotlib is not installed (``pip install mjplan[viz]``), or the
            run cannot be read.
    """
    try:
        from mjplan.viz.figures import write_figures as draw
    except ImportError as e:
        raise MjplanError(
            f"the figures need matplotlib ({e.name} is missing): pip install 'mjplan[viz]'"
        ) from e
    from mjplan.io import RunData, load_run

    return draw(run if isinstance(run, RunData) else load_run(run), out_dir)


def write_replay(
    run: RunData | str | Path, path: str | Path, *, show_nominal: bool = True, fps: float = 30.0
) -> Path:
    """Write a standalone HTML replay of a run that plays offline in any browser.

    Args:
        run: A run read back by :func:`load_run`, or its folder.
        path: The HTML file.
        show_nominal: Also animate the nominal beside the plan.
        fps: Animation frames per second.

    Returns:
        The file written.

    Raises:
        MjplanError: meshcat is not installed (``pip install mjplan[viz]``), or the run
            cannot be read.
    """
    try:
        from mjplan.viz.replay import write_html
    except ImportError as e:
        raise MjplanError(
            f"the replay needs meshcat ({e.name} is missing): pip install 'mjplan[viz]'"
        ) from e
    from mjplan.io import RunData, load_run

    data = run if isinstance(run, RunData) else load_run(run)
    return write_html(data, path, show_nominal=show_nominal, fps=fps)
