"""Run configuration: one YAML file read, in one place, into frozen, validated settings.

The core never opens files: :func:`load_config` turns a YAML file into a
:class:`RunConfig` and the pipeline takes that. Unknown keys and wrong types are errors
naming the key and the file. ``mjplan keys`` prints the key reference that the README carries.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Union, get_args, get_origin

import yaml

from mjplan.exceptions import MjplanError


class ConfigError(MjplanError):
    """A run configuration that cannot be used: unreadable, unknown keys, wrong types."""


def _doc(text: str, default: Any = dataclasses.MISSING, **kw: Any) -> Any:
    if default is dataclasses.MISSING and "default_factory" not in kw:
        return field(metadata={"doc": text}, **kw)
    return field(default=default, metadata={"doc": text}, **kw)


@dataclass(frozen=True)
class RobotConfig:
    """Section ``robot``."""

    urdf: str | None = _doc("URDF file, relative to the config file's folder", None)
    example: str | None = _doc("example-robot-data robot name instead of `urdf`", None)
    tool_frame: str | None = _doc("tool frame (default: the example robot's usual one)", None)
    joints: tuple[str, ...] | None = _doc(
        "joints to plan for (default: all that move the tool)", None
    )
    locked: dict[str, float] = _doc("values of joints locked off the chain", default_factory=dict)


@dataclass(frozen=True)
class TrajectoryConfig:
    """Section ``trajectory``."""

    via: tuple[tuple[float, ...], ...] = _doc(
        "via points: planar x,y,theta; position x,y,z; pose x,y,z + orientation"
    )
    speeds: tuple[float, ...] = _doc("tool speed per segment [m/s]")
    blend_radius: float = _doc("blend radius delta [m]")
    orientation: Literal["quaternion", "rpy"] = _doc(
        "pose via points: `quaternion` (qx,qy,qz,qw) or `rpy` (roll,pitch,yaw [rad])",
        "quaternion",
    )
    start_at_rest: bool = _doc("ramp the speed up from rest on the first segment", False)
    end_at_rest: bool = _doc("ramp the speed down to rest on the last segment", False)


@dataclass(frozen=True)
class PlannerConfig:
    """Section ``planner`` (Algorithm 4.1)."""

    period: float = _doc("interpolation period T [s]", 0.001)
    Q: tuple[float, ...] | None = _doc(
        "joint weight diagonal, in joint order (default: ones)", None
    )
    gain: float = _doc("null-space gain K (0: unconstrained)", 0.0)
    penalty: dict[str, tuple[float, float]] = _doc(
        "joint-limit penalty H: joint name -> stroke [lower, upper]", default_factory=dict
    )
    seed: tuple[float, ...] | None = _doc(
        "seed pose, projected onto the first via point (default: neutral)", None
    )
    sigma_min: float = _doc("smallest admissible singular value of the task Jacobian", 1e-4)


@dataclass(frozen=True)
class OptimizerConfig:
    """Section ``optimizer`` (Algorithms 3.1, 3.4)."""

    threshold: float = _doc("instantaneous jerk cost that starts a window", 500.0)
    lead: float = _doc("lead-in and lead-out time around a window [s]", 0.150)
    objective: Literal["squared", "norm"] = _doc(
        "`squared` (integral of ||q'''||_Q^2) or `norm` (the thesis's integral of ||q'''||_Q)",
        "squared",
    )
    eps: float = _doc("relative convergence threshold of the mesh (eq. 3.3.29)", 1e-3)
    rho: float = _doc("midpoint residual ratio that splits an element", 3.0)
    order_step: int = _doc("orders added when an element is refined", 2)
    max_order: int = _doc("largest polynomial order before splitting", 8)
    line_order: int = _doc(
        "starting order of the first mesh's elements off the blends (the thesis: 3)", 5
    )
    max_mesh_iterations: int | None = _doc("cap on mesh iterations (none: to convergence)", None)
    workers: int | None = _doc("processes for independent windows (default: cores)", None)
    splice: Literal["c3", "c2"] = _doc(
        "`c3`: windows also match the nominal's jerk at both ends (no jerk step at a splice); "
        "`c2`: position, velocity and acceleration only",
        "c3",
    )
    extra_starts: tuple[int, ...] = _doc(
        "line orders of further starts, each solved on its own first mesh and carried onto "
        "the first mesh; the start measuring lowest continues (`[]`: one start)",
        (3,),
    )


@dataclass(frozen=True)
class CompensatorConfig:
    """Section ``compensator`` (chapter 6: Algorithm 6.1 and the disturbance study)."""

    offset_std: tuple[float, ...] | None = _doc(
        "std. deviation of each chain joint's offset [rad or m] (default: 0.001 each)", None
    )
    length_std: tuple[float, ...] | None = _doc(
        "std. deviation of the length of the link after each chain joint [m] (default: 0.002 "
        "each, 0 on links of zero length)",
        None,
    )
    sensor_noise: tuple[float, ...] | None = _doc(
        "sensor noise std. deviation per task velocity component [m or rad] (default: none)",
        None,
    )
    sensor_delay: int = _doc("sensor delay [periods]", 0)
    predict_delay: bool = _doc("bring delayed readings forward (Smith predictor)", True)
    rate_time_constant: float | None = _doc(
        "time constant of the disturbance-rate estimate [s] (none: the thesis's algorithm)", 0.01
    )
    task_poles: tuple[float, float, float] = _doc(
        "closed-loop poles of the task-space error, each in (-1, 1)", (0.0, 0.0, 0.0)
    )
    omega_n: float | None = _doc(
        "self-motion natural frequency [rad/s] (default: pi / (100 T))", None
    )
    zeta: float = _doc("self-motion damping ratio", 0.7)
    align: bool = _doc("start each run with the disturbed tool tracking the plan's start", True)


@dataclass(frozen=True)
class RunConfig:
    """A whole run: robot, task space, trajectory, planner and optimizer settings.

    Attributes:
        path: The config file (None when built in code).
    """

    robot: RobotConfig = _doc("the robot")
    task_space: Literal["planar", "position", "pose"] = _doc("`planar`, `position` or `pose`")
    trajectory: TrajectoryConfig = _doc("the task trajectory")
    planner: PlannerConfig = _doc("the nominal planner", default_factory=PlannerConfig)
    optimizer: OptimizerConfig = _doc("the segment optimizer", default_factory=OptimizerConfig)
    compensator: CompensatorConfig = _doc(
        "the real-time compensator and its disturbance study", default_factory=CompensatorConfig
    )
    name: str | None = _doc("run name (default: the file name)", None)
    path: Path | None = field(default=None, metadata={"internal": True})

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


# ---------------------------------------------------------------------------- loading
def load_config(path: str | Path) -> RunConfig:
    """Read and validate a run configuration file.

    Args:
        path: The YAML file.

    Raises:
        ConfigError: The file is missing or not YAML, a key is unknown or missing, or a
            value has the wrong type; the message names the key and the file.
    """
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"config file {str(p)!r} does not exist")
    try:
        data = yaml.safe_load(p.read_text())
    except yaml.YAMLError as e:
        raise ConfigError(f"config file {str(p)!r} is not valid YAML: {e}") from e
    cfg = from_dict(data, where=str(p))
    return dataclasses.replace(cfg, path=p.resolve())


def from_dict(data: Any, where: str = "<dict>") -> RunConfig:
    """Build a :class:`RunConfig` from plain data (as YAML gives it)."""
    return _build(RunConfig, data, "", where)


def _build(cls: type, data: Any, prefix: str, where: str) -> Any:
    if not isinstance(data, dict):
        name = prefix.rstrip(".") or "the top level"
        raise ConfigError(f"{name} in {where} must be a mapping of keys; got {data!r}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if not f.metadata.get("internal")}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise ConfigError(
            f"unknown key(s) {[prefix + str(k) for k in unknown]} in {where}; valid keys "
            f"{'under ' + prefix.rstrip('.') + ' ' if prefix else ''}are {sorted(fields)}"
        )
    kwargs = {}
    for name, f in fields.items():
        key = prefix + name
        if name not in data:
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                raise ConfigError(f"missing key {key!r} in {where} ({f.metadata.get('doc')})")
            continue
        kwargs[name] = _convert(hints[name], data[name], key, where)
    return cls(**kwargs)


def _convert(tp: Any, value: Any, key: str, where: str) -> Any:
    origin, args = get_origin(tp), get_args(tp)
    if origin in (Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        inner = [a for a in args if a is not type(None)]
        return _convert(inner[0], value, key, where)
    if dataclasses.is_dataclass(tp):
        return _build(tp, value if value is not None else {}, key + ".", where)  # type: ignore[arg-type]
    bad = ConfigError(f"key {key!r} in {where}: expected {_type_name(tp)}, got {value!r}")
    if origin is Literal:
        if value not in args:
            raise ConfigError(f"key {key!r} in {where}: {value!r} is not one of {list(args)}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise bad
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise bad
        return float(value)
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
            _convert(args[0], k, f"{key} key", where): _convert(args[1], v, f"{key}.{k}", where)
            for k, v in value.items()
        }
    raise bad  # pragma: no cover - every field type is handled above


def _type_name(tp: Any) -> str:
    origin, args = get_origin(tp), get_args(tp)
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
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
    """Return the Markdown table of every key, its type, default and meaning."""
    rows = ["| key | type | default | meaning |", "|---|---|---|---|"]

    def walk(cls: type, prefix: str) -> None:
        hints = typing.get_type_hints(cls)
        for f in dataclasses.fields(cls):
            if f.metadata.get("internal"):
                continue
            tp = hints[f.name]
            if dataclasses.is_dataclass(tp):
                walk(tp, prefix + f.name + ".")  # type: ignore[arg-type]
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
            rows.append(f"| `{prefix}{f.name}` | {kind} | {default} | {f.metadata['doc']} |")

    walk(RunConfig, "")
    return "\n".join(rows)
