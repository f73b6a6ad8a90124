r"""Joint limits, and how much of each a sampled motion uses.

A :class:`JointLimits` holds, per chain joint in model order, the position range and the
largest speed, acceleration and jerk (``inf`` where there is none). The URDF gives the
position range and the speed (:meth:`JointLimits.of_robot`); a run's config may tighten
them and add acceleration and jerk limits.

A motion is judged on its written samples at period T, the way a controller receives it:

* velocity :math:`(q_{k+1} - q_{k-1}) / 2T` (one-sided at the two ends),
* acceleration :math:`(q_{k+1} - 2 q_k + q_{k-1}) / T^2` (interior samples),
* jerk by the five-point difference of :mod:`mjplan.metrics` (samples 2 .. N-3).

:func:`limit_usage` gives, per joint and kind, the largest fraction of the limit used
(for position, :math:`|q - c| / s` with c the middle and s the half-stroke, so 1 is at a
limit) and the worst violation, if any.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mjplan.exceptions import MjplanError, ShapeError
from mjplan.metrics import jerk_samples
from mjplan.robot import Robot

FloatArray = NDArray[np.float64]
LimitKind = Literal["position", "velocity", "acceleration", "jerk"]
KINDS: tuple[LimitKind, ...] = ("position", "velocity", "acceleration", "jerk")
#: Relative slack of the checks: a sample counts as inside a limit up to this fraction above
#: it (round-off of the written 17-digit samples and of the differences).
CHECK_SLACK = 1e-9


def stroke(
    lower: ArrayLike, upper: ArrayLike, unbounded: float = np.inf
) -> tuple[FloatArray, FloatArray]:
    """Middle and half-width of each joint's position range.

    A joint without a finite range (a continuous joint) has its middle at 0 and the
    half-width ``unbounded``.
    """
    lo, hi = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    finite = np.isfinite(lo) & np.isfinite(hi)
    lo_f, hi_f = np.where(finite, lo, 0.0), np.where(finite, hi, 0.0)
    return 0.5 * (lo_f + hi_f), np.where(finite, 0.5 * (hi_f - lo_f), unbounded)


def _units(kind: LimitKind, prismatic: bool) -> str:
    base = "m" if prismatic else "rad"
    return {"position": base, "velocity": f"{base}/s", "acceleration": f"{base}/s^2"}.get(
        kind, f"{base}/s^3"
    )


@dataclass(frozen=True)
class JointLimits:
    """Limits of each chain joint, in model order; ``inf`` where a joint has none.

    Attributes:
        names: Joint names.
        lower: Lower position limits [rad or m] (``-inf``: none).
        upper: Upper position limits [rad or m] (``inf``: none).
        velocity: Largest speed [rad/s or m/s].
        acceleration: Largest acceleration [rad/s^2 or m/s^2].
        jerk: Largest jerk [rad/s^3 or m/s^3].
        prismatic: Whether each joint is prismatic (for the units of messages).
    """

    names: tuple[str, ...]
    lower: FloatArray
    upper: FloatArray
    velocity: FloatArray
    acceleration: FloatArray
    jerk: FloatArray
    prismatic: tuple[bool, ...]

    def __post_init__(self) -> None:
        n = len(self.names)
        for key in ("lower", "upper", "velocity", "acceleration", "jerk"):
            arr = np.asarray(getattr(self, key), dtype=float)
            if arr.shape != (n,) or np.isnan(arr).any():
                raise ShapeError(f"limits {key} must be {n} numbers (inf for none); got {arr}")
            object.__setattr__(self, key, arr)
        bad = np.flatnonzero(~(self.lower < self.upper))
        if bad.size:
            i = int(bad[0])
            raise ShapeError(
                f"joint {self.names[i]!r}: position limits [{self.lower[i]}, {self.upper[i]}] "
                "need lower < upper"
            )
        for key in ("velocity", "acceleration", "jerk"):
            arr = getattr(self, key)
            bad = np.flatnonzero(~(arr > 0))
            if bad.size:
                i = int(bad[0])
                raise ShapeError(
                    f"joint {self.names[i]!r}: {key} limit {arr[i]} must be > 0 (or inf for none)"
                )

    @classmethod
    def of_robot(cls, robot: Robot) -> JointLimits:
        """The URDF's limits: position range and speed; no acceleration or jerk limit.

        A continuous joint has no position range (``-inf``, ``inf``); a URDF speed of 0 or
        none means no speed limit (see :attr:`Robot.velocity_limit`).
        """
        vel = robot.velocity_limit
        n = robot.nq
        return cls(
            names=tuple(robot.joint_names),
            lower=robot.lower,
            upper=robot.upper,
            velocity=vel,
            acceleration=np.full(n, np.inf),
            jerk=np.full(n, np.inf),
            prismatic=tuple(j.kind == "prismatic" for j in robot.chain),
        )

    def index(self, name: str) -> int:
        """Return the position of joint ``name``, or raise :class:`ShapeError`."""
        if name not in self.names:
            raise ShapeError(f"{name!r} is not a chain joint; the joints are {list(self.names)}")
        return self.names.index(name)

    def tightened(
        self,
        position: dict[str, tuple[float, float]] | None = None,
        velocity: dict[str, float] | None = None,
        acceleration: dict[str, float] | None = None,
        jerk: dict[str, float] | None = None,
        *,
        where: str = "limits",
    ) -> JointLimits:
        """Return these limits with some replaced by joint name.

        Position ranges and speeds may only narrow the URDF's (the hardware's); acceleration
        and jerk limits, which a URDF does not carry, may take any positive value.

        Raises:
            ShapeError: An unknown joint, a range outside the current one, a value <= 0.
        """
        lower, upper = self.lower.copy(), self.upper.copy()
        rates = {
            "velocity": self.velocity.copy(),
            "acceleration": self.acceleration.copy(),
            "jerk": self.jerk.copy(),
        }
        for name, (lo, hi) in (position or {}).items():
            i = self.index(name)
            if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
                raise ShapeError(f"{where}.position.{name} = [{lo}, {hi}] needs lower < upper")
            if lo < self.lower[i] - 1e-12 or hi > self.upper[i] + 1e-12:
                raise ShapeError(
                    f"{where}.position.{name} = [{lo}, {hi}] leaves the URDF's range "
                    f"[{self.lower[i]:.6g}, {self.upper[i]:.6g}]; it may only narrow it"
                )
            lower[i], upper[i] = lo, hi
        for kind, values in (
            ("velocity", velocity),
            ("acceleration", acceleration),
            ("jerk", jerk),
        ):
            for name, v in (values or {}).items():
                i = self.index(name)
                if not (np.isfinite(v) and v > 0):
                    raise ShapeError(f"{where}.{kind}.{name} = {v} must be a number > 0")
                if kind == "velocity" and v > self.velocity[i] * (1 + 1e-12):
                    raise ShapeError(
                        f"{where}.velocity.{name} = {v} is above the URDF's "
                        f"{self.velocity[i]:.6g}; it may only lower it"
                    )
                rates[kind][i] = v
        return JointLimits(
            self.names,
            lower,
            upper,
            rates["velocity"],
            rates["acceleration"],
            rates["jerk"],
            self.prismatic,
        )

    def of(self, kind: LimitKind) -> FloatArray:
        """The limit of each joint for a rate kind (velocity, acceleration or jerk)."""
        if kind == "position":
            raise ShapeError("position limits are a range: use lower and upper")
        return np.asarray(getattr(self, kind), dtype=float)

    def units(self, kind: LimitKind, joint: int) -> str:
        """The units of a limit of one joint, for messages."""
        return _units(kind, self.prismatic[joint])


@dataclass(frozen=True)
class LimitViolation:
    """The worst sample of one kind of limit.

    Attributes:
        kind: ``position``, ``velocity``, ``acceleration`` or ``jerk``.
        joint: Joint index. name: Its name.
        index: Sample index.
        value: The sample's value (signed) [rad, m, or per s^k].
        limit: The limit it passes (the bound on the side it passes, for position).
        ratio: ``|value| / limit`` for rates; for position, ``|q - c| / s``.
    """

    kind: LimitKind
    joint: int
    name: str
    index: int
    value: float
    limit: float
    ratio: float


@dataclass(frozen=True)
class LimitUsage:
    """How much of each limit a motion uses.

    Attributes:
        fraction: Per kind, the largest fraction of the limit each joint uses, shape (n,)
            (NaN where the joint has no such limit).
        worst: Per kind, the sample where the largest fraction over all joints occurs
            (None where no joint has that limit).
    """

    fraction: dict[LimitKind, FloatArray]
    worst: dict[LimitKind, LimitViolation | None]

    @property
    def violations(self) -> list[LimitViolation]:
        """The kinds whose worst sample is outside its limit, position first."""
        return [
            w for k in KINDS if (w := self.worst[k]) is not None and w.ratio > 1.0 + CHECK_SLACK
        ]

    def largest(self) -> float:
        """The largest fraction of any limit used (0 when nothing is limited)."""
        vals = [float(np.nanmax(f)) for f in self.fraction.values() if np.isfinite(f).any()]
        return max(vals, default=0.0)

    def worst_ratio(self) -> float:
        """The fraction of its limit the worst sample uses, over every kind (0 unlimited)."""
        return max((w.ratio for w in self.worst.values() if w is not None), default=0.0)

    def excess(self) -> float:
        """How far the worst sample passes its limit, as a fraction of it (0 inside them).

        Up to :data:`CHECK_SLACK` above a limit is inside it, as in :attr:`violations`.
        """
        worst = self.worst_ratio()
        return worst - 1.0 if worst > 1.0 + CHECK_SLACK else 0.0


def motion_rates(q: ArrayLike, period: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Velocity, acceleration and jerk of samples by finite differences (see module doc).

    Returns:
        Velocity (N, n); acceleration (N, n) with zero rows at both ends; jerk (N, n) with
        two zero rows at each end.
    """
    qq = np.asarray(q, dtype=float)
    if qq.ndim != 2 or qq.shape[0] < 5:
        raise ShapeError(f"need at least 5 samples of shape (N, n); got {qq.shape}")
    T = float(period)
    vel = np.empty_like(qq)
    vel[1:-1] = (qq[2:] - qq[:-2]) / (2 * T)
    vel[0] = (qq[1] - qq[0]) / T
    vel[-1] = (qq[-1] - qq[-2]) / T
    acc = np.zeros_like(qq)
    acc[1:-1] = (qq[2:] - 2 * qq[1:-1] + qq[:-2]) / T**2
    jerk = np.zeros_like(qq)
    jerk[2:-2] = jerk_samples(qq, T)
    return vel, acc, jerk


def limit_usage(q: ArrayLike, period: float, limits: JointLimits) -> LimitUsage:
    """Measure how much of each limit the samples ``q`` use.

    Args:
        q: Joint samples, shape (N, n) [rad or m].
        period: Sample period T [s].
        limits: The limits.
    """
    qq = np.asarray(q, dtype=float)
    rates = dict(zip(("velocity", "acceleration", "jerk"), motion_rates(qq, period), strict=True))
    fraction: dict[LimitKind, FloatArray] = {}
    worst: dict[LimitKind, LimitViolation | None] = {}
    finite = np.isfinite(limits.lower) & np.isfinite(limits.upper)
    centre, half = stroke(limits.lower, limits.upper)
    ratios: dict[LimitKind, FloatArray] = {"position": np.abs(qq - centre) / half}
    for kind in ("velocity", "acceleration", "jerk"):
        ratios[kind] = np.abs(rates[kind]) / limits.of(kind)
    for kind in KINDS:
        r = ratios[kind]
        limited = finite if kind == "position" else np.isfinite(limits.of(kind))
        fraction[kind] = np.where(limited, r.max(axis=0), np.nan)
        if not limited.any():
            worst[kind] = None
            continue
        masked = np.where(limited[None, :], r, -np.inf)
        flat = np.unravel_index(int(np.argmax(masked)), masked.shape)
        k, j = int(flat[0]), int(flat[1])
        if kind == "position":
            value = float(qq[k, j])
            bound = float(limits.upper[j] if value >= centre[j] else limits.lower[j])
        else:
            value = float(rates[kind][k, j])
            bound = float(limits.of(kind)[j])
        worst[kind] = LimitViolation(kind, j, limits.names[j], k, value, bound, float(r[k, j]))
    return LimitUsage(fraction=fraction, worst=worst)


#: How far past a position limit a spliced window's sample is put on it, as a fraction of
#: the half-stroke (:func:`onto_position_limits`).
SPLICE_SNAP = 1e-6


def onto_position_limits(
    q: ArrayLike, limits: JointLimits, slack: float = CHECK_SLACK
) -> FloatArray:
    """``q`` (N, n) with the positions that pass a limit by a hair put on it.

    A closure solved to the task's tolerance lands a joint that rides its position limit
    (where the nominal is held on it) a few 1e-9 to either side of it: inside the checks'
    :data:`CHECK_SLACK`, but outside the URDF limit a controller enforces; next to a window
    end held on the limit, a few 1e-8 (a random planar6 path with jerk limits: 2.4e-8 of
    the stroke, and the plan failed on it). Positions past a limit by no more than
    ``slack`` of the half-stroke are put on the limit (the tool moves by the joint's share
    of that, and the splice checks the tracking and the rates again); farther ones are
    left for the checks.
    """
    qq = np.array(q, dtype=float)
    _, half = stroke(limits.lower, limits.upper)
    room = slack * half
    low = (qq < limits.lower) & (qq >= limits.lower - room)
    high = (qq > limits.upper) & (qq <= limits.upper + room)
    qq[low] = np.broadcast_to(limits.lower, qq.shape)[low]
    qq[high] = np.broadcast_to(limits.upper, qq.shape)[high]
    return qq


def outside_limits(q: ArrayLike, period: float, limits: JointLimits) -> NDArray[np.bool_]:
    """The samples at which some joint is outside a limit (see the module doc), shape (N,)."""
    qq = np.asarray(q, dtype=float)
    out = np.any((qq < limits.lower * (1 + 0) - 1e-12) | (qq > limits.upper + 1e-12), axis=1)
    for kind, rate in zip(
        ("velocity", "acceleration", "jerk"), motion_rates(qq, period), strict=True
    ):
        bound = limits.of(kind)  # type: ignore[arg-type]
        out |= np.any(np.abs(rate) > bound * (1 + CHECK_SLACK), axis=1)
    return np.asarray(out)


class LimitError(MjplanError):
    """A path the robot cannot follow within its joint limits.

    Attributes:
        violation: The worst sample of the first limit passed.
        time: Its time [s].
        fit_speed: A tool speed at which the place fits [m/s]: for an acceleration or
            jerk limit one the plan was made again at and kept the limit there (the
            message says whether it kept every limit), unless the run has a time budget
            (then an estimate); for a speed limit one the nominal was planned again at
            and kept the speed limits there (the message says whether it then failed
            elsewhere). None where no speed was found to help (the message says what
            does, or below which speed to look).
        held: Joints held at a position limit where the path failed.
    """

    def __init__(
        self,
        message: str,
        violation: LimitViolation,
        time: float,
        fit_speed: float | None,
        held: tuple[str, ...] = (),
    ) -> None:
        super().__init__(message)
        self.violation = violation
        self.time = time
        self.fit_speed = fit_speed
        self.held = held


#: How a rate scales with the tool speed v along a fixed path: v, v^2, v^3.
SPEED_POWER: dict[LimitKind, int] = {"velocity": 1, "acceleration": 2, "jerk": 3}


def tell_apart(a: float, b: float, least: int = 3) -> tuple[str, str]:
    """``a`` and ``b`` with the fewest significant digits (at least ``least``) that differ.

    A path a fraction of a percent too fast said it "would fit at about 0.117 m/s instead
    of 0.117 m/s".
    """
    for digits in range(least, 17):
        fa, fb = f"{a:.{digits}g}", f"{b:.{digits}g}"
        if fa != fb:
            return fa, fb
    return fa, fb


def fit_speed(kind: LimitKind, speed: float, ratio: float) -> float | None:
    """The tool speed at which a rate limit passed by ``ratio`` would just hold.

    Joint velocity along a fixed path scales with the tool speed, acceleration with its
    square and jerk with its cube (the time law is stretched); null-space motion does not
    scale this way, so the value is an estimate. None for a position limit.
    """
    if kind == "position" or ratio <= 0:
        return None
    return float(speed * ratio ** (-1.0 / SPEED_POWER[kind]))
