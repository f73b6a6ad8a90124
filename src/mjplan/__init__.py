"""mjplan: minimum-jerk joint motion for redundant robots on a prescribed tool trajectory.

The package follows P. Freeman's 2012 dissertation; each module holds one concept of it
(see the README's module map). Importing :mod:`mjplan` loads the core only: the optional
viewers and plotting libraries are imported where they are used.
"""

from mjplan.exceptions import MjplanError
from mjplan.kinematics import TaskKinematics, task_kinematics
from mjplan.projection import Projection, project_to_task, weighted_pinv
from mjplan.robot import Robot, example_robot_names
from mjplan.tasks import TaskSpace, task_space

__all__ = [
    "MjplanError",
    "Projection",
    "Robot",
    "TaskKinematics",
    "TaskSpace",
    "example_robot_names",
    "project_to_task",
    "task_kinematics",
    "task_space",
    "weighted_pinv",
]

__version__ = "0.1.0"
