"""The exceptions mjplan raises.

Every error mjplan raises on bad input derives from :class:`MjplanError`, so a caller can
catch one type. Each message names the offending value and what would have been valid.
"""

from __future__ import annotations

from typing import Any


class MjplanError(Exception):
    """Root of every error raised by mjplan.

    Every one pickles with its message and attributes, whatever its ``__init__`` takes: a
    plan refused on a Dask worker or in a process pool reaches the caller as itself (a
    ``LimitError`` with its violation), where pickle's default, calling the class with
    ``args`` alone, raised ``TypeError: missing 3 required positional arguments``.
    """

    def __reduce__(self) -> tuple[Any, ...]:
        return (_rebuilt, (type(self), self.args, self.__dict__))


def _rebuilt(cls: type[MjplanError], args: tuple[Any, ...], state: dict[str, Any]) -> MjplanError:
    """An unpickled :class:`MjplanError`: made without its ``__init__``, then filled in."""
    error = cls.__new__(cls)
    error.args = args
    error.__dict__.update(state)
    return error


class RobotModelError(MjplanError):
    """A robot description is unusable: missing, malformed or outside what mjplan supports."""


class UrdfNotFoundError(RobotModelError, FileNotFoundError):
    """The URDF file does not exist."""


class UrdfParseError(RobotModelError):
    """The URDF file is not well-formed XML or not a URDF document."""


class UrdfStructureError(RobotModelError):
    """The URDF parses but describes an invalid tree (names, roots, limits, axes)."""


class UnsupportedJointError(RobotModelError):
    """A joint on the planning chain is of a kind mjplan does not plan for."""


class FrameNotFoundError(RobotModelError):
    """A named frame is not in the model."""


class ChainError(RobotModelError):
    """The requested sub-chain does not move the tool frame."""


class UnknownRobotError(RobotModelError):
    """An example-robot-data name that mjplan does not know."""


class TaskSpaceError(MjplanError):
    """An unknown task space, or one the robot cannot serve (too little redundancy)."""


class ConvergenceError(MjplanError):
    """An iterative computation (for example the projection onto the task) did not converge.

    Attributes:
        residual: Norm of the remaining task error when the iteration stopped.
    """

    def __init__(self, message: str, residual: float) -> None:
        super().__init__(message)
        self.residual = residual


class ShapeError(MjplanError, ValueError):
    """An array argument has the wrong shape or non-finite entries."""
