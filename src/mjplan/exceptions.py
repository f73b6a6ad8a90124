"""The exceptions mjplan raises.

Every error mjplan raises on bad input derives from :class:`MjplanError`, so a caller can
catch one type. Each message names the offending value and what would have been valid.
"""

from __future__ import annotations


class MjplanError(Exception):
    """Root of every error raised by mjplan."""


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
