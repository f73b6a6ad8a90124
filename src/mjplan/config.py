"""Run configuration: one YAML file read, in one place, into frozen, validated settings.

The core never opens files: :func:`load_config` turns a YAML file into a
:class:`RunConfig` and the pipeline takes that. Unknown keys, keys given twice, wrong
types and numbers that are not finite or out of range are errors naming the key and the
file. Each key's range is declared once, beside its doc, in :func:`_doc`; the sections
check them in ``__post_init__`` (so settings built in code are checked too) and
``mjplan keys`` prints them in the key reference that the README carries.
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
import reprlib
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, Literal, Union, get_args, get_origin

import yaml

from mjplan.exceptions import MjplanError

#: Largest number of samples a run may have (``duration / planner.period + 1``); checked
#: before anything is allocated: a 1000 s trajectory at T = 1 ms.
MAX_SAMPLES = 1_000_000
MAX_PATH_FILE_BYTES = 200_000_000  # a path file's size [bytes]: 10^6 rows of 200 bytes


class ConfigError(MjplanError):
    """A run configuration that cannot be used: unreadable, unknown keys, wrong types."""


class _InvalidValue(ConfigError):
    """A value out of its range; :func:`_build` adds the file to the message.

    Attributes:
        key: The dotted key. detail: What is wrong and what would be valid.
    """

    def __init__(self, key: str, detail: str) -> None:
        super().__init__(f"key {key!r}: {detail}")
        self.key = key
        self.detail = detail


_REPR = reprlib.Repr()
_REPR.maxlevel, _REPR.maxlist, _REPR.maxtuple, _REPR.maxdict = 2, 6, 6, 6
_REPR.maxstring, _REPR.maxother, _REPR.maxlong = 60, 60, 40


def short_repr(value: Any, limit: int = 100) -> str:
    """Return ``repr(value)`` cut to about ``limit`` characters.

    Quoted values in messages go through this: reprlib never builds the whole repr, so a
    YAML alias bomb (a few lines that expand to billions of elements) stays one short line.
    """
    text = _REPR.repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


@dataclass(frozen=True)
class Valid:
    """The range a setting's numbers must lie in (every number must also be finite).

    Attributes:
        lo: Lower bound, or None. hi: Upper bound, or None.
        lo_open: The lower bound itself is excluded. hi_open: The upper bound is excluded.
    """

    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False

    def __contains__(self, value: float) -> bool:
        if self.lo is not None and (value <= self.lo if self.lo_open else value < self.lo):
            return False
        return not (self.hi is not None and (value >= self.hi if self.hi_open else value > self.hi))

    def __str__(self) -> str:
        def num(v: float) -> str:
            return str(v) if isinstance(v, int) else f"{v:g}"

        if self.lo is not None and self.hi is not None:
            left, right = "(" if self.lo_open else "[", ")" if self.hi_open else "]"
            return f"in {left}{num(self.lo)}, {num(self.hi)}{right}"
        if self.lo is not None:
            return f"{'>' if self.lo_open else '>='} {num(self.lo)}"
        if self.hi is not None:
            return f"{'<' if self.hi_open else '<='} {num(self.hi)}"
        return "finite"


POSITIVE = Valid(0.0, lo_open=True)
NON_NEGATIVE = Valid(0.0)
UNIT_OPEN = Valid(0.0, 1.0, lo_open=True, hi_open=True)
STROKE = Valid(-1000.0, 1000.0)  # [m], as far as a URDF's joint origins may lie


def _doc(
    text: str, default: Any = dataclasses.MISSING, *, valid: Valid | None = None, **kw: Any
) -> Any:
    meta = {"doc": text, "valid": valid}
    if default is dataclasses.MISSING and "default_factory" not in kw:
        return field(metadata=meta, **kw)
    return field(default=default, metadata=meta, **kw)


def _check_numbers(value: Any, valid: Valid | None, key: str, doc: str) -> None:
    """Refuse a number (or one inside a list or mapping) that is not finite or in range."""
    if isinstance(value, bool) or value is None or isinstance(value, str):
        return
    if isinstance(value, int | float):
        bad = isinstance(value, float) and not math.isfinite(value)
        if bad or (valid is not None and value not in valid):
            want = f"a finite number {valid}" if valid is not None else "a finite number"
            raise _InvalidValue(
                key, f"{short_repr(value)} is out of range; it must be {want} ({doc})"
            )
    elif isinstance(value, tuple | list):
        for i, v in enumerate(value):
            _check_numbers(v, valid, f"{key}[{i}]", doc)
    elif isinstance(value, dict):
        for k, v in value.items():
            _check_numbers(v, valid, f"{key}.{k}", doc)


class _Section:
    """Checks its numbers against the ranges of its fields, and its cross-field rules.

    Attributes:
        _key: The section's key prefix in the YAML file (``"optimizer."``).
    """

    _key: ClassVar[str] = ""

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):  # type: ignore[arg-type]
            if not f.metadata.get("internal"):
                doc = f.metadata.get("doc", "")
                _check_numbers(
                    getattr(self, f.name), f.metadata.get("valid"), self._key + f.name, doc
                )
        self._check()

    def _check(self) -> None:
        """Cross-field rules; raise :class:`_InvalidValue` naming the key."""

    @classmethod
    def _check_given(cls, given: dict[str, Any]) -> None:
        """Rules on which keys the file gives; raise :class:`_InvalidValue` naming the key.

        For a default that would leave a key the file gives without effect.
        """


@dataclass(frozen=True)
class StageConfig(_Section):
    """Section ``robot.mount.stage``: a built-in stage or gantry."""

    _key: ClassVar[str] = "robot.mount.stage."

    axes: tuple[Literal["x", "y", "z"], ...] = _doc(
        "prismatic axes along the world's x, y, z, in the order they are stacked"
    )
    # beyond a kilometre the solver's tolerances (relative to the stroke) pass millimetres
    lower: tuple[float, ...] = _doc("lower end of each stroke [m]", valid=STROKE)
    upper: tuple[float, ...] = _doc("upper end of each stroke [m]", valid=STROKE)
    velocity: tuple[float, ...] = _doc("largest speed of each axis [m/s]", valid=POSITIVE)


@dataclass(frozen=True)
class MountConfig(_Section):
    """Section ``robot.mount``: what carries the robot (an arm on a stage or a rail)."""

    _key: ClassVar[str] = "robot.mount."

    urdf: str | None = _doc("the carrier's URDF, relative to the config file's folder", None)
    stage: StageConfig | None = _doc("a built-in stage instead of `urdf`", None)
    frame: str | None = _doc(
        "the carrier's frame the robot is fixed to (default: the stage's mount frame)", None
    )
    xyz: tuple[float, float, float] = _doc(
        "position of the robot's root in that frame [m]", (0.0, 0.0, 0.0)
    )
    rpy: tuple[float, float, float] = _doc(
        "orientation of the robot's root in that frame: roll, pitch, yaw [rad]", (0.0, 0.0, 0.0)
    )

    def _check(self) -> None:
        if (self.urdf is None) == (self.stage is None):
            raise _InvalidValue(
                "robot.mount", "give exactly one of `urdf` (a carrier's file) or `stage`"
            )
        if self.urdf is not None and self.frame is None:
            raise _InvalidValue("robot.mount.frame", "name the carrier's frame the robot sits on")


@dataclass(frozen=True)
class RobotConfig(_Section):
    """Section ``robot``."""

    _key: ClassVar[str] = "robot."

    urdf: str | None = _doc("URDF file, relative to the config file's folder", None)
    example: str | None = _doc("example-robot-data robot name instead of `urdf`", None)
    tool_frame: str | None = _doc("tool frame (default: the example robot's usual one)", None)
    joints: tuple[str, ...] | None = _doc(
        "joints to plan for (default: all that move the tool)", None
    )
    locked: dict[str, float] = _doc("values of joints locked off the chain", default_factory=dict)
    mount: MountConfig | None = _doc("what carries the robot (default: nothing)", None)

    def _check(self) -> None:
        if self.joints is not None:
            seen: set[str] = set()
            for i, name in enumerate(self.joints):
                if name in seen:
                    raise _InvalidValue(
                        f"robot.joints[{i}]",
                        f"joint {short_repr(name)} is named twice; name each joint once",
                    )
                seen.add(name)


@dataclass(frozen=True)
class TrajectoryConfig(_Section):
    """Section ``trajectory``."""

    _key: ClassVar[str] = "trajectory."

    blend_radius: float = _doc("blend radius delta [m]", valid=NON_NEGATIVE)
    via: tuple[tuple[float, ...], ...] = _doc(
        "via points: planar x,y,theta; position x,y,z; pose x,y,z + orientation; axis "
        "x,y,z,nx,ny,nz (or `file`)",
        (),
    )
    file: str | None = _doc(
        "CSV path instead of `via`, relative to the config's folder: a header naming the "
        "columns (x, y[, z], and theta, roll/pitch/yaw, qx..qw or nx/ny/nz; optional speed "
        "[m/s], of the segment starting at the row), one row per point",
        None,
    )
    speeds: tuple[float, ...] = _doc(
        "tool speed per segment [m/s]; with `file`, one for all (unless it has a speed column)",
        (),
        valid=POSITIVE,
    )
    orientation: Literal["quaternion", "rpy"] = _doc(
        "pose via points: `quaternion` (qx,qy,qz,qw) or `rpy` (roll,pitch,yaw [rad])",
        "quaternion",
    )
    start_at_rest: bool = _doc("ramp the speed up from rest on the first segment", False)
    end_at_rest: bool = _doc("ramp the speed down to rest on the last segment", False)


@dataclass(frozen=True)
class PlannerConfig(_Section):
    """Section ``planner`` (Algorithm 4.1)."""

    _key: ClassVar[str] = "planner."

    period: float = _doc("interpolation period T [s]", 0.001, valid=Valid(0.0, 1.0, lo_open=True))
    Q: tuple[float, ...] | dict[str, float] | None = _doc(
        "joint weight diagonal: a list in joint order, or a mapping of joint names or "
        "patterns (`stage_*`, `*`; the last match wins) to weights, the rest 1 (default: ones); "
        "it weighs each joint's jerk in its own units (rad, m), so a URDF in millimetres "
        "makes a prismatic joint's jerk 1e6 times heavier: give URDFs in metres",
        None,
        valid=POSITIVE,
    )
    gain: float = _doc("null-space gain K (0: unconstrained)", 0.0, valid=NON_NEGATIVE)
    penalty: dict[str, tuple[float, float]] = _doc(
        "joint-limit penalty H: joint name -> stroke [lower, upper]; acts through `gain`, "
        "which a file giving a penalty must give too",
        default_factory=dict,
    )
    seed: tuple[float, ...] | None = _doc(
        "preferred start pose: the start is the pose on the first via point nearest to it "
        "inside the limits (default: the middle of each stroke, or the penalty's dead zone, "
        "and up to 6 other poses where the nominal cannot follow the path from there)",
        None,
    )
    sigma_min: float = _doc(
        "smallest admissible singular value of the task Jacobian", 1e-4, valid=POSITIVE
    )
    track_tol: float = _doc(
        "largest task error of any written sample [m or rad]; a larger one is an error",
        1e-5,
        valid=POSITIVE,
    )
    ramp: float = _doc(
        "time over which the null-space term fades in from zero, and out before an end at rest [s]",
        0.1,
        valid=NON_NEGATIVE,
    )

    @classmethod
    def _check_given(cls, given: dict[str, Any]) -> None:
        if given.get("penalty") and "gain" not in given:
            raise _InvalidValue(
                "planner.penalty",
                "the penalty acts through the null-space gain, and planner.gain is not "
                "given (its default 0 turns the term off); set planner.gain > 0 (the "
                "shipped constrained configs use 0.25 on RRRTT and 1.0 on RRRRR), or "
                "planner.gain: 0 to keep it off",
            )

    def _check(self) -> None:
        for name, (lo, hi) in self.penalty.items():
            if not lo < hi:
                raise _InvalidValue(
                    f"planner.penalty.{name}",
                    f"stroke [{lo}, {hi}] is empty; give [lower, upper] with lower < upper",
                )


@dataclass(frozen=True)
class LimitsConfig(_Section):
    """Section ``limits``: joint limits beyond (or tighter than) the URDF's."""

    _key: ClassVar[str] = "limits."

    position: dict[str, tuple[float, float]] = _doc(
        "joint name -> [lower, upper] [rad or m], inside the URDF's range (default: the URDF)",
        default_factory=dict,
    )
    velocity: dict[str, float] = _doc(
        "joint name -> largest speed [rad/s or m/s], at most the URDF's (default: the URDF)",
        default_factory=dict,
        valid=POSITIVE,
    )
    acceleration: dict[str, float] = _doc(
        "joint name -> largest acceleration [rad/s^2 or m/s^2] (default: none)",
        default_factory=dict,
        valid=POSITIVE,
    )
    jerk: dict[str, float] = _doc(
        "joint name -> largest jerk [rad/s^3 or m/s^3] (default: none)",
        default_factory=dict,
        valid=POSITIVE,
    )

    def _check(self) -> None:
        for name, (lo, hi) in self.position.items():
            if not lo < hi:
                raise _InvalidValue(
                    f"limits.position.{name}",
                    f"range [{lo}, {hi}] is empty; give [lower, upper] with lower < upper",
                )


@dataclass(frozen=True)
class OptimizerConfig(_Section):
    """Section ``optimizer`` (Algorithms 3.1, 3.4)."""

    _key: ClassVar[str] = "optimizer."

    threshold: float = _doc(
        "instantaneous jerk cost that starts a window", 500.0, valid=NON_NEGATIVE
    )
    lead: float = _doc("lead-in and lead-out time around a window [s]", 0.150, valid=NON_NEGATIVE)
    objective: Literal["squared", "norm"] = _doc(
        "`squared` (integral of ||q'''||_Q^2) or `norm` (the thesis's integral of ||q'''||_Q)",
        "squared",
    )
    eps: float = _doc(
        "relative convergence threshold of the mesh (eq. 3.3.29)", 1e-3, valid=UNIT_OPEN
    )
    rho: float = _doc("midpoint residual ratio that splits an element", 3.0, valid=POSITIVE)
    order_step: int = _doc("orders added when an element is refined", 2, valid=Valid(1, 10))
    max_order: int = _doc("largest polynomial order before splitting", 8, valid=Valid(3, 20))
    line_order: int = _doc(
        "starting order of the first mesh's elements off the blends (the thesis: 3), at most "
        "`max_order`",
        5,
        valid=Valid(3, 20),
    )
    max_mesh_iterations: int | None = _doc(
        "cap on mesh iterations (none: to convergence)", None, valid=Valid(1)
    )
    workers: int | None = _doc(
        "processes for independent windows (default: cores)", None, valid=Valid(1, 256)
    )
    splice: Literal["c3", "c2"] = _doc(
        "`c3`: windows also match the nominal's jerk at both ends (no jerk step at a splice); "
        "`c2`: position, velocity and acceleration only",
        "c3",
    )
    extra_starts: tuple[int, ...] = _doc(
        "line orders of further starts, each solved on its own first mesh and carried onto "
        "the first mesh, loosely; one that then measures lowest is solved on and continues "
        "(`[]`, the default: one start)",
        (),
        valid=Valid(3, 20),
    )
    sqp_model: Literal["secant", "gauss_newton"] = _doc(
        "model of the `squared` SQP's steps: `secant`, Gauss-Newton plus a secant estimate "
        "of the residuals' own curvature (NL2SOL's, used on a step when it predicted the last "
        "one better), or `gauss_newton` alone",
        "secant",
    )
    time_budget: float | None = _doc(
        "wall time the run's windows may take together [s] (none: no limit); windows still "
        "running then return their best iteration so far, windows not started keep the "
        "nominal, and each says so",
        None,
        valid=POSITIVE,
    )
    window_time_budget: float | None = _doc(
        "wall time each window may take [s] (none: no limit), for planning window by window "
        "while the robot moves",
        None,
        valid=POSITIVE,
    )

    def _check(self) -> None:
        if self.line_order > self.max_order:
            raise _InvalidValue(
                "optimizer.line_order",
                f"{self.line_order} is above optimizer.max_order = {self.max_order}; "
                f"give 3 to {self.max_order}",
            )


@dataclass(frozen=True)
class CompensatorConfig(_Section):
    """Section ``compensator`` (chapter 6: Algorithm 6.1 and the disturbance study).

    What depends on the period (the poles the gains place, ``rate_time_constant`` against
    T) is checked where the compensator is used, so a run that never compensates does not
    fail on it.
    """

    _key: ClassVar[str] = "compensator."

    offset_std: tuple[float, ...] | None = _doc(
        "std. deviation of each chain joint's offset [rad or m] (default: 0.001 each)",
        None,
        valid=NON_NEGATIVE,
    )
    length_std: tuple[float, ...] | None = _doc(
        "std. deviation of the length of the link after each chain joint [m] (default: 0.002 "
        "each, 0 on links of zero length)",
        None,
        valid=NON_NEGATIVE,
    )
    sensor_noise: tuple[float, ...] | None = _doc(
        "sensor noise std. deviation per task velocity component [m or rad] (default: none)",
        None,
        valid=NON_NEGATIVE,
    )
    sensor_delay: int = _doc(
        "sensor delay [periods], fewer than the plan's samples", 0, valid=Valid(0, MAX_SAMPLES)
    )
    predict_delay: bool = _doc("bring delayed readings forward (Smith predictor)", True)
    rate_time_constant: float | None = _doc(
        "time constant of the disturbance-rate estimate [s], at least one period (none: the "
        "thesis's algorithm)",
        0.01,
        valid=POSITIVE,
    )
    task_poles: tuple[float, float, float] = _doc(
        "closed-loop poles of the task-space error",
        (0.0, 0.0, 0.0),
        valid=Valid(-1.0, 1.0, lo_open=True, hi_open=True),
    )
    omega_n: float | None = _doc(
        "self-motion natural frequency [rad/s] (default: pi / (100 T))", None, valid=POSITIVE
    )
    zeta: float = _doc("self-motion damping ratio", 0.7, valid=UNIT_OPEN)
    align: bool = _doc("start each run with the disturbed tool tracking the plan's start", True)


@dataclass(frozen=True)
class RunConfig(_Section):
    """A whole run: robot, task space, trajectory, planner and optimizer settings.

    Attributes:
        path: The config file (None when built in code).
    """

    robot: RobotConfig = _doc("the robot")
    task_space: Literal["planar", "position", "pose", "axis"] = _doc(
        "`planar`, `position`, `pose` or `axis` (position and the direction of `tool_axis`)"
    )
    trajectory: TrajectoryConfig = _doc("the task trajectory")
    tool_axis: tuple[float, float, float] = _doc(
        "the tool axis whose direction an `axis` task follows, in the tool frame",
        (0.0, 0.0, 1.0),
    )
    planner: PlannerConfig = _doc("the nominal planner", default_factory=PlannerConfig)
    limits: LimitsConfig = _doc("joint limits", default_factory=LimitsConfig)
    optimizer: OptimizerConfig = _doc("the segment optimizer", default_factory=OptimizerConfig)
    compensator: CompensatorConfig = _doc(
        "the real-time compensator and its disturbance study", default_factory=CompensatorConfig
    )
    name: str | None = _doc("run name, a plain folder name (default: the file name)", None)
    path: Path | None = field(default=None, metadata={"internal": True})

    def _check(self) -> None:
        if self.name is not None:
            _check_run_name(self.name)
        rc = self.robot
        if (rc.urdf is None) == (rc.example is None):
            raise _InvalidValue(
                "robot", "give exactly one of `urdf` (a file) or `example` (a name)"
            )
        if rc.urdf is not None and rc.tool_frame is None:
            raise _InvalidValue("robot.tool_frame", "is required with robot.urdf; name the frame")

    @property
    def base_dir(self) -> Path:
        """Folder that relative paths in the config are relative to."""
        return self.path.parent if self.path is not None else Path.cwd()

    @property
    def run_name(self) -> str:
        """The run's name."""
        if self.name:
            return self.name
        return self.path.stem if self.path is not None else "run"


def _check_run_name(name: str) -> None:
    """Refuse a run name that is not one plain folder name (a batch makes ``OUT/<name>/``)."""
    plain = (
        name not in ("", ".", "..")
        and not name.startswith(".")
        and not any(c in name for c in "/\\\0")
        and len(name.encode("utf-8", "surrogateescape")) <= 200
    )
    if not plain or name == "batch.json":
        raise _InvalidValue(
            "name",
            f"{short_repr(name)} is not a plain folder name; a batch writes each run to "
            "OUT/<name>/, so give a name without '/', '\\' or a leading '.', of at most 200 "
            "bytes, and not 'batch.json'",
        )


# ---------------------------------------------------------------------------- path files
#: Columns of a path file, by task space: the required groups, each a set of names.
PATH_COLUMNS: dict[str, list[tuple[tuple[str, ...], ...]]] = {
    "planar": [(("x", "y", "theta"), ("x", "y"))],
    "position": [(("x", "y", "z"),)],
    "pose": [(("x", "y", "z", "qx", "qy", "qz", "qw"), ("x", "y", "z", "roll", "pitch", "yaw"))],
    "axis": [(("x", "y", "z", "nx", "ny", "nz"),)],
}


@dataclass(frozen=True)
class PathFile:
    """A path file read: its rows as task values and the per-row speeds.

    Attributes:
        path: The file.
        points: One row per point, in the task space's value layout (a pose's orientation
            as a quaternion), shape (N, len(value_names)).
        speeds: The speed column [m/s], or None.
        orientation: The columns' orientation form (``rpy``, ``quaternion`` or None).
    """

    path: Path
    points: tuple[tuple[float, ...], ...]
    speeds: tuple[float, ...] | None
    orientation: str | None


def read_path_file(cfg: RunConfig) -> PathFile:
    """Read the configured path file (``trajectory.file``).

    Raises:
        ConfigError: The file is missing or unreadable, a column is missing or unknown, or a
            row is short, not a number, NaN or infinite; the message names the row.
    """
    if cfg.trajectory.file is None:
        raise ConfigError("trajectory.file is not set")
    path = cfg.base_dir / cfg.trajectory.file
    where = f"path file {str(path)!r}"
    if not path.is_file():  # a folder, a FIFO or a device would block or never end
        what = "does not exist" if not os.path.lexists(path) else "is not a regular file"
        raise ConfigError(f"{where} (trajectory.file) {what}; give a CSV file of points")
    size = path.stat().st_size
    if size > MAX_PATH_FILE_BYTES:
        raise ConfigError(
            f"{where} is {size:,} bytes; at most {MAX_PATH_FILE_BYTES:,} are read (a path "
            f"of {MAX_SAMPLES:,} samples needs far fewer rows)"
        )
    try:
        # utf-8-sig: a spreadsheet's byte-order mark is not part of the first column's name
        lines = path.read_text(encoding="utf-8-sig").splitlines()
    except (OSError, UnicodeDecodeError) as e:
        raise ConfigError(f"cannot read {where}: {e}") from e
    rows = [(i + 1, ln) for i, ln in enumerate(lines) if ln.strip() and not ln.startswith("#")]
    if len(rows) < 3:
        raise ConfigError(f"{where} needs a header and at least two rows of points")
    header = [h.strip() for h in rows[0][1].split(",")]
    names = set(header)
    if len(names) != len(header):
        raise ConfigError(f"{where}: a column is named twice in the header {header}")
    choices = PATH_COLUMNS[cfg.task_space][0]
    group = next((g for g in choices if set(g) <= names), None)
    if group is None:
        wanted = " or ".join(str(list(g)) for g in choices)
        raise ConfigError(
            f"{where}: a {cfg.task_space} path needs the columns {wanted}; the header is {header}"
        )
    unknown = sorted(names - set(group) - {"speed"})
    if unknown:
        raise ConfigError(
            f"{where}: unknown column(s) {unknown} for a {cfg.task_space} path; valid are "
            f"{list(group)} and speed"
        )
    col = {h: header.index(h) for h in header}
    points: list[tuple[float, ...]] = []
    speeds: list[float] = []
    last_line = rows[-1][0]
    for line_no, text in rows[1:]:
        cells = [c.strip() for c in text.split(",")]
        if len(cells) != len(header):
            raise ConfigError(
                f"{where}, line {line_no}: {len(cells)} values for {len(header)} columns"
            )
        # the last row starts no segment: its speed may be left empty
        given = [
            h for h in header if not (h == "speed" and line_no == last_line and not cells[col[h]])
        ]
        try:
            values = {h: float(cells[col[h]]) for h in given}
        except ValueError as e:
            raise ConfigError(f"{where}, line {line_no}: not a number ({e})") from e
        bad = [h for h, v in values.items() if not math.isfinite(v)]
        if bad:
            raise ConfigError(f"{where}, line {line_no}: {bad} not finite")
        point = tuple(values[h] for h in group)
        dims = 2 if cfg.task_space == "planar" else 3
        if points and point[:dims] == points[-1][:dims]:
            raise ConfigError(
                f"{where}, line {line_no}: the same position as the row before "
                f"({list(point[:dims])}); drop the duplicate (consecutive points must differ "
                "in position)"
            )
        points.append(point)
        if "speed" in values:
            speeds.append(values["speed"])
    orientation = {"roll": "rpy", "qx": "quaternion"}.get(
        next((h for h in ("roll", "qx") if h in group), ""), None
    )
    if cfg.task_space == "planar" and "theta" not in group:
        points = [(x, y, 0.0) for x, y in points]
    return PathFile(path, tuple(points), tuple(speeds) if speeds else None, orientation)


# ---------------------------------------------------------------------------- loading
class _UniqueKeyLoader(yaml.SafeLoader):
    """PyYAML's safe loader, refusing a key given twice in one mapping.

    PyYAML keeps the last of two equal keys without a word; a config where ``eps`` is set
    twice would run with whichever came last. Merge keys (``<<``) still override as YAML
    defines them: only keys written in the mapping itself are compared.
    """

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        seen: dict[Any, int] = {}
        for key_node, _ in node.value:
            if not isinstance(key_node, yaml.ScalarNode) or key_node.tag.endswith(":merge"):
                continue
            key = self.construct_object(key_node, deep=False)
            line = key_node.start_mark.line + 1
            if key in seen:
                raise yaml.constructor.ConstructorError(
                    problem=f"key {short_repr(key)} appears twice (lines {seen[key]} and "
                    f"{line}); give each key once"
                )
            seen[key] = line
        return super().construct_mapping(node, deep=deep)


def _yaml_message(e: yaml.YAMLError) -> str:
    """One line for a PyYAML error (its own text spans several lines)."""
    if isinstance(e, yaml.MarkedYAMLError):
        what = e.problem or e.context or "malformed YAML"
        mark = e.problem_mark or e.context_mark
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        return f"{what}{where}"
    return " ".join(str(e).split())


def load_config(path: str | Path) -> RunConfig:
    """Read and validate a run configuration file.

    Args:
        path: The YAML file.

    Raises:
        ConfigError: The file is missing, a folder, unreadable, not UTF-8 or not YAML, a
            key is unknown, missing or given twice, or a value has the wrong type or is out
            of range; the message names the key (and line) and the file.
    """
    p = Path(path)
    if p.is_dir():
        raise ConfigError(f"config {str(p)!r} is a folder; give the YAML file")
    if not p.is_file():
        raise ConfigError(f"config file {str(p)!r} does not exist")
    try:
        text = p.read_bytes().decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise ConfigError(
            f"config file {str(p)!r} is not UTF-8 text (byte 0x{e.object[e.start]:02x} at "
            f"offset {e.start}); save it as UTF-8"
        ) from None
    except OSError as e:
        raise ConfigError(f"cannot read config file {str(p)!r}: {e.strerror}") from None
    try:
        data = yaml.load(
            text, Loader=_UniqueKeyLoader
        )  # a SafeLoader subclass: no arbitrary objects
    except yaml.YAMLError as e:
        raise ConfigError(f"config file {str(p)!r} is not valid YAML: {_yaml_message(e)}") from None
    except RecursionError:
        raise ConfigError(f"config file {str(p)!r} nests too deeply to be a config") from None
    cfg = from_dict(data, where=str(p))
    return dataclasses.replace(cfg, path=p.resolve())


def from_dict(data: Any, where: str = "<dict>") -> RunConfig:
    """Build a :class:`RunConfig` from plain data (as YAML gives it).

    Raises:
        ConfigError: As :func:`load_config`, naming ``where``.
    """
    cfg: RunConfig = _build(RunConfig, data, "", where)
    return cfg


def _build(cls: type, data: Any, prefix: str, where: str) -> Any:
    if not isinstance(data, dict):
        name = prefix.rstrip(".") or "the top level"
        raise ConfigError(f"{name} in {where} must be a mapping of keys; got {short_repr(data)}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if not f.metadata.get("internal")}
    unknown = sorted((k for k in data if k not in fields), key=str)
    if unknown:
        names = [short_repr(prefix + str(k), 60) for k in unknown[:5]]
        more = f" and {len(unknown) - 5} more" if len(unknown) > 5 else ""
        raise ConfigError(
            f"unknown key(s) [{', '.join(names)}]{more} in {where}; valid keys "
            f"{'under ' + prefix.rstrip('.') + ' ' if prefix else ''}are {sorted(fields)}"
        )
    if issubclass(cls, _Section):
        try:
            cls._check_given(data)
        except _InvalidValue as e:
            raise ConfigError(f"key {e.key!r} in {where}: {e.detail}") from None
    kwargs = {}
    for name, f in fields.items():
        key = prefix + name
        if name not in data:
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                raise ConfigError(f"missing key {key!r} in {where} ({f.metadata.get('doc')})")
            continue
        kwargs[name] = _convert(hints[name], data[name], key, where)
    try:
        return cls(**kwargs)
    except _InvalidValue as e:
        raise ConfigError(f"key {e.key!r} in {where}: {e.detail}") from None


# YAML 1.1 (PyYAML) reads a number with an exponent but no decimal point as text
_EXPONENT_TEXT = re.compile(r"[-+]?(\d+|\d*\.\d*)[eE][-+]?\d+")


def _convert(tp: Any, value: Any, key: str, where: str) -> Any:
    origin, args = get_origin(tp), get_args(tp)
    if origin in (Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        inner = [a for a in args if a is not type(None)]
        containers = [a for a in inner if get_origin(a) in (dict, tuple)]
        if len(containers) > 1 and not isinstance(value, dict | list | tuple):
            raise ConfigError(
                f"key {key!r} in {where}: expected {_type_name(tp)}, got {short_repr(value)}"
            )
        if isinstance(value, dict):  # a union of a list and a mapping: take the mapping's
            inner = [a for a in inner if get_origin(a) is dict] or inner
        else:
            inner = [a for a in inner if get_origin(a) is not dict] or inner
        return _convert(inner[0], value, key, where)
    if dataclasses.is_dataclass(tp):
        return _build(tp, value if value is not None else {}, key + ".", where)  # type: ignore[arg-type]
    hint = ""
    if tp in (float, int) and isinstance(value, str) and _EXPONENT_TEXT.fullmatch(value.strip()):
        mantissa, _, exponent = value.strip().lower().partition("e")
        if "." not in mantissa:
            mantissa += ".0"
        if exponent[:1] not in ("+", "-"):  # YAML 1.1 wants the exponent's sign too
            exponent = "+" + exponent
        hint = f" (YAML reads {value.strip()} as text: write {mantissa}e{exponent})"
    bad = ConfigError(
        f"key {key!r} in {where}: expected {_type_name(tp)}, got {short_repr(value)}{hint}"
    )
    if origin is Literal:
        if value not in args:
            raise ConfigError(
                f"key {key!r} in {where}: {short_repr(value)} is not one of {list(args)}"
            )
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise bad
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise bad
        try:
            return float(value)
        except OverflowError:  # an integer beyond float's range
            raise ConfigError(
                f"key {key!r} in {where}: {short_repr(value)} is too large for a number"
            ) from None
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise bad
        return value
    if tp is str:
        if not isinstance(value, str):
            raise bad
        return value
    if origin is tuple:
        if not isinstance(value, list | tuple):
            raise bad
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(args[0], v, f"{key}[{i}]", where) for i, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(
                f"key {key!r} in {where}: expected {len(args)} values, got {len(value)}"
            )
        pairs = enumerate(zip(args, value, strict=True))
        return tuple(_convert(a, v, f"{key}[{i}]", where) for i, (a, v) in pairs)
    if origin is dict:
        if not isinstance(value, dict):
            raise bad
        return {
            _convert(args[0], k, f"{key} key", where): _convert(
                args[1], v, f"{key}.{str(k)[:40]}", where
            )
            for k, v in value.items()
        }
    raise bad  # pragma: no cover - every field type is handled above


def _type_name(tp: Any) -> str:
    origin, args = get_origin(tp), get_args(tp)
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            if get_origin(args[0]) is Literal:
                return "a list of " + " / ".join(f"`{a}`" for a in get_args(args[0]))
            return f"a list of {_type_name(args[0])}"
        return f"a list of {len(args)} values"
    if origin is dict:
        return f"a mapping of {_type_name(args[0])} to {_type_name(args[1])}"
    if origin in (Union, types.UnionType):
        return " or ".join(_type_name(a) for a in args)
    if tp is type(None):
        return "null"
    return {float: "a number", int: "an integer", bool: "true or false", str: "a string"}.get(
        tp, str(tp)
    )


def reference_table() -> str:
    """Return the Markdown table of every key, its type (and range), default and meaning."""
    rows = ["| key | type | default | meaning |", "|---|---|---|---|"]

    def walk(cls: type, prefix: str) -> None:
        hints = typing.get_type_hints(cls)
        for f in dataclasses.fields(cls):
            if f.metadata.get("internal"):
                continue
            tp = hints[f.name]
            section = _section_type(tp)
            if section is not None:
                if section is not tp:  # an optional section: its own row, then its keys
                    rows.append(f"| `{prefix}{f.name}` | a section or null | none | "
                                f"{f.metadata['doc']} |")  # fmt: skip
                walk(section, prefix + f.name + ".")
                continue
            if f.default is not dataclasses.MISSING:
                default = "none" if f.default is None else f"`{f.default}`"
            elif f.default_factory is not dataclasses.MISSING:
                default = "empty"
            else:
                default = "required"
            kind = _type_name(tp)
            if get_origin(tp) is Literal:
                kind = " / ".join(f"`{a}`" for a in get_args(tp))
            valid = f.metadata.get("valid")
            if valid is not None:
                each = "each " if kind.startswith(("a list", "a mapping")) else ""
                kind += f", {each}{valid}"
            rows.append(f"| `{prefix}{f.name}` | {kind} | {default} | {f.metadata['doc']} |")

    walk(RunConfig, "")
    return "\n".join(rows)


def _section_type(tp: Any) -> type | None:
    """The dataclass of a section field (plain or optional), else None."""
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        return tp
    if get_origin(tp) in (Union, types.UnionType):
        inner = [a for a in get_args(tp) if a is not type(None)]
        if len(inner) == 1 and isinstance(inner[0], type) and dataclasses.is_dataclass(inner[0]):
            return inner[0]
    return None


# ---------------------------------------------------------------------------- JSON Schema
SCHEMA_ID = "https://mjplan.invalid/config.schema.json"


def _number_schema(valid: Valid | None) -> dict[str, Any]:
    out: dict[str, Any] = {}
    if valid is not None:
        if valid.lo is not None:
            out["exclusiveMinimum" if valid.lo_open else "minimum"] = valid.lo
        if valid.hi is not None:
            out["exclusiveMaximum" if valid.hi_open else "maximum"] = valid.hi
    return out


def _type_schema(tp: Any, valid: Valid | None) -> dict[str, Any]:
    origin, args = get_origin(tp), get_args(tp)
    section = _section_type(tp)
    if section is not None and section is tp:
        return _section_schema(section)
    if origin in (Union, types.UnionType):
        return {"anyOf": [_type_schema(a, valid) for a in args]}
    if tp is type(None):
        return {"type": "null"}
    if origin is Literal:
        return {"enum": list(args)}
    if tp is bool:
        return {"type": "boolean"}
    if tp is int:
        return {"type": "integer", **_number_schema(valid)}
    if tp is float:
        return {"type": "number", **_number_schema(valid)}
    if tp is str:
        return {"type": "string"}
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            return {"type": "array", "items": _type_schema(args[0], valid)}
        return {
            "type": "array",
            "prefixItems": [_type_schema(a, valid) for a in args],
            "minItems": len(args),
            "maxItems": len(args),
        }
    if origin is dict:
        return {"type": "object", "additionalProperties": _type_schema(args[1], valid)}
    raise TypeError(f"no schema for {tp!r}")  # pragma: no cover - every field type is above


def _section_schema(cls: type) -> dict[str, Any]:
    hints = typing.get_type_hints(cls)
    props: dict[str, Any] = {}
    required = []
    for f in dataclasses.fields(cls):
        if f.metadata.get("internal"):
            continue
        schema = _type_schema(hints[f.name], f.metadata.get("valid"))
        schema["description"] = f.metadata.get("doc", "")
        if f.default is not dataclasses.MISSING:
            default = f.default
            if isinstance(default, tuple):
                default = list(default)
            if default is None or isinstance(default, bool | int | float | str | list):
                schema["default"] = default
        elif f.default_factory is dataclasses.MISSING:
            required.append(f.name)
        props[f.name] = schema
    out: dict[str, Any] = {"type": "object", "properties": props, "additionalProperties": False}
    if required:
        out["required"] = required
    return out


def json_schema() -> dict[str, Any]:
    """The JSON Schema of a run config, from the same fields that validate it.

    Editors that read YAML with a schema (``# yaml-language-server: $schema=...``) complete
    and check the keys with it; the checks that span several keys (a joint named twice,
    exactly one of `urdf` and `example`) are the loader's alone.
    """
    schema = _section_schema(RunConfig)
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "$id": SCHEMA_ID,
        "title": "mjplan run configuration",
        **schema,
    }
