r"""Task trajectories: linear segments with quintic Bezier blends (LSPB), section 2.1.

The tool moves along straight lines between via points, each at its own speed; within the
blend radius :math:`\delta` of an interior via point the corner is replaced by a fifth-order
Bezier curve in time (after Biagiotti and Melchiorri) whose end points, velocities and
(zero) accelerations match the lines, so position, velocity and acceleration are
continuous. All control points lie on the two lines within :math:`\delta` of the via
point, so the blend stays inside that circle (convex-hull property).

Every primitive is a polynomial in time in a *chart* of the task: the planar
``(x, y, theta)`` and position ``(x, y, z)`` are themselves vectors; a pose uses its
position and the rotation vector :math:`\varphi` of :math:`R = R_b \exp([\varphi]_\times)`
about a base rotation :math:`R_b`. Orientation moves along the geodesic between via
orientations with the segment's progress, and near via point i both adjacent geodesics are
straight lines in the tangent space at :math:`R_i`; the blend is built there, so the
orientation is C2 too.

Blend duration: :math:`T_b = \min(4\delta/(v_a + v_b),\ 5\delta/(2\max(v_a, v_b)))`: the
time to cover :math:`2\delta` at the mean speed, shortened when the speeds differ by more
than 5:3 so that no control point passes the via point.

Optionally the motion starts and/or ends at rest: the speed then ramps between 0 and the
segment's speed with a smoothstep profile (zero acceleration at both ends of the ramp, so
the trajectory stays C2) over the straight part of the first / last segment.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from itertools import pairwise
from math import comb

import numpy as np
import numpy.polynomial.polynomial as P
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from mjplan import jets
from mjplan._jit import njit
from mjplan.exceptions import MjplanError
from mjplan.tasks import TaskSpace, quaternion_coeffs

FloatArray = NDArray[np.float64]


class TrajectoryError(MjplanError):
    """A task trajectory that cannot be built from the given via points and speeds."""


@dataclass(frozen=True)
class Primitive:
    """One piece of the trajectory: a polynomial in time in a chart of the task.

    Attributes:
        kind: ``"line"``, ``"blend"``, ``"ramp_up"`` or ``"ramp_down"``.
        t0: Start time [s].
        t1: End time [s].
        coef: Power-basis coefficients in local time ``tau = t - t0``, shape (deg+1, d).
        base: Base rotation :math:`R_b` of the orientation chart (pose only), else None.
        segment: The segment (0 from via point 0 to 1, ...) a line or ramp lies on; for a
            blend, the segment it leaves (the blend is at via point ``segment + 1``).
    """

    kind: str
    t0: float
    t1: float
    coef: FloatArray
    base: FloatArray | None
    segment: int = -1


@dataclass(frozen=True)
class TaskSample:
    """The task trajectory at a vector of times.

    Attributes:
        t: Times [s], shape (N,).
        value: Task values, shape (N, len(task.value_names)).
        xd: Task velocity, acceleration and jerk, shape (3, N, m).
    """

    t: FloatArray
    value: FloatArray
    xd: FloatArray


def _bezier5_power(b: FloatArray, duration: float) -> FloatArray:
    """Power-basis coefficients in tau of the quintic Bezier with control points ``b``."""
    n = 5
    coef = np.zeros((n + 1, b.shape[1]))
    for j in range(n + 1):
        # B(s) = sum_j s^j C(n, j) sum_i (-1)^(j-i) C(j, i) b_i, s = tau / duration
        acc = sum((-1) ** (j - i) * comb(j, i) * b[i] for i in range(j + 1))
        coef[j] = comb(n, j) * acc / duration**j
    return coef


@dataclass(frozen=True)
class PathFit:
    """How a dense path became via points (:meth:`TaskTrajectory.from_points`).

    Attributes:
        points: Points in the path.
        kept: Indices of the points kept as via points (the others lay on straight runs).
        radii: Blend radius at each interior via point [m].
        reduced: Indices (in the path) of the corners whose blend is below the radius
            asked for, their segments being too short to hold it.
    """

    points: int
    kept: tuple[int, ...]
    radii: FloatArray
    reduced: tuple[int, ...]


def _chart_steps(task: TaskSpace, pts: FloatArray) -> list[tuple[float, FloatArray]]:
    """Per segment: its length and its direction per unit length in the task's chart.

    The direction holds the position's unit vector and the tool's rate of turn per metre
    (the heading's for planar, the body rotation vector's for a pose or an axis).
    """
    if task.name == "planar":
        pos, turn = pts[:, :2], pts[:, 2:3]
        turns = [np.diff(turn[i : i + 2], axis=0)[0] for i in range(len(pts) - 1)]
    elif task.name == "position":
        pos, turns = pts[:, :3], [np.zeros(0)] * (len(pts) - 1)
    else:
        pos = pts[:, :3]
        if task.name == "axis":
            rots = _axis_rotations(np.asarray(task.tool_axis), pts[:, 3:6])
        else:
            rots = [pin.Quaternion(p[6], p[3], p[4], p[5]).toRotationMatrix() for p in pts]
        turns = [pin.log3(rots[i].T @ rots[i + 1]) for i in range(len(pts) - 1)]
    out = []
    for i in range(len(pts) - 1):
        d = np.diff(pos[i : i + 2], axis=0)[0]
        length = float(np.linalg.norm(d))
        safe = max(length, 1e-300)
        out.append((length, np.concatenate([d / safe, np.asarray(turns[i]) / safe])))
    return out


def _same_direction(before: FloatArray, after: FloatArray, tol: float, dims: int) -> bool:
    """Whether two chart directions per unit length agree, in position and rate of turn.

    The first ``dims`` entries are the position's unit direction, the rest the turn rate.
    """
    return bool(
        np.linalg.norm(before[:dims] - after[:dims]) <= tol
        and np.linalg.norm(before[dims:] - after[dims:]) <= tol
    )


class TaskTrajectory:
    """An LSPB task trajectory: lines at constant speed, corners blended by quintics.

    Build it with :meth:`lspb`; ask it with :meth:`sample` or :meth:`at`.

    Attributes:
        task: The task space.
        primitives: The pieces, in time order.
        via: The via points (task values) it was built from.
        speeds: The tool speed of each segment [m/s] as asked for (None when built from
            primitives without them); the tool moves at ``speed_factor`` times it (below
            1 only to end a path that does not end at rest on a sample: see ``period``).
        blend_radii: The blend radius at each interior via point [m] (None when built
            from primitives), and ``start_at_rest``, ``end_at_rest``, ``period``: how
            :meth:`lspb` built it, so that :meth:`with_speeds` can build it again.
    """

    def __init__(
        self,
        task: TaskSpace,
        primitives: list[Primitive],
        via: FloatArray,
        speeds: FloatArray | None = None,
    ) -> None:
        self.task = task
        self.primitives = tuple(primitives)
        self.via = via
        self.speeds = speeds
        self.fit: PathFit | None = None  # set by from_points
        self.blend_radii: FloatArray | None = None  # set by lspb, as the two below
        self.start_at_rest = False
        self.end_at_rest = False
        self.period: float | None = None  # set by lspb: a flying end lands on a sample
        self.speed_factor = 1.0  # set by lspb: what the speeds are lowered by for that
        self._t0 = np.array([p.t0 for p in primitives])
        self._bases = np.array(
            [np.eye(3) if p.base is None else np.asarray(p.base, dtype=float) for p in primitives]
        )
        # the coefficients of each primitive's chart and its 3 derivatives, padded to one
        # length with zeros above the degree, so that any times are evaluated at once
        width = max(p.coef.shape[0] for p in primitives)
        self._coef = np.zeros((4, len(primitives), width, primitives[0].coef.shape[1]))
        for i, p in enumerate(primitives):
            for k in range(4):
                c = P.polyder(p.coef, k, axis=0)
                self._coef[k, i, : c.shape[0]] = c

    @property
    def duration(self) -> float:
        """Total duration [s]."""
        return self.primitives[-1].t1

    @property
    def breakpoints(self) -> FloatArray:
        """Times where primitives meet, with 0 and the duration [s]: the first mesh."""
        return np.array([*(p.t0 for p in self.primitives), self.duration])

    # ------------------------------------------------------------------ building
    @classmethod
    def lspb(
        cls,
        task: TaskSpace,
        via: ArrayLike,
        speeds: ArrayLike,
        blend_radius: ArrayLike,
        *,
        start_at_rest: bool = False,
        end_at_rest: bool = False,
        period: float | None = None,
    ) -> TaskTrajectory:
        """Build the LSPB trajectory through via points.

        Args:
            task: The task space.
            via: Via points, shape (N, len(task.value_names)); a pose's orientation is a
                quaternion ``qx, qy, qz, qw``.
            speeds: Tool speed on each of the N-1 segments [m/s].
            blend_radius: Blend radius delta at interior via points [m]: one for all, or
                one per interior via point.
            start_at_rest: Ramp the speed up from 0 on the first segment.
            end_at_rest: Ramp the speed down to 0 on the last segment.
            period: The plan's sample period T [s], or None. A path that does not end at
                rest then has every speed lowered by the same factor (``speed_factor``),
                less than ``T / duration`` away from 1, so that it lasts a whole number of
                periods and its last sample is its last via point (sampled at ``k T``, it
                stopped up to one period short: 0.2 mm on a sweep's fingertip path). A path
                that ends at rest is sampled as it is: its last fraction of a period moves
                the tool by about ``jerk T^3``.

        Raises:
            TrajectoryError: Fewer than two via points, equal consecutive via points, a
                speed <= 0, or a blend radius that is not > 0 or larger than half of an
                adjacent segment.
        """
        pts = np.asarray(via, dtype=float)
        width = len(task.value_names)
        if pts.ndim != 2 or pts.shape[0] < 2 or pts.shape[1] != width:
            raise TrajectoryError(
                f"via points must be an (N >= 2, {width}) array of {task.value_names}; got "
                f"shape {pts.shape}"
            )
        pts = np.stack([task.check_value(p, f"via point {i}") for i, p in enumerate(pts)])
        v = np.asarray(speeds, dtype=float).reshape(-1)
        if v.shape != (len(pts) - 1,):
            raise TrajectoryError(
                f"{len(pts)} via points need {len(pts) - 1} speeds (one per segment); got {v.size}"
            )
        for i, s in enumerate(v):
            if not (np.isfinite(s) and s > 0):
                raise TrajectoryError(f"speed {i} is {s}; speeds must be > 0 [m/s]")
        radii = np.asarray(blend_radius, dtype=float).reshape(-1)
        if radii.size == 1:
            radii = np.full(max(len(pts) - 2, 0), float(radii[0]))
        if radii.shape != (max(len(pts) - 2, 0),):
            raise TrajectoryError(
                f"blend_radius must be one number or one per interior via point "
                f"({len(pts) - 2}); got {radii.size}"
            )
        for i, r in enumerate(radii):
            if not (np.isfinite(r) and r >= 0):
                raise TrajectoryError(f"blend radius {r} at via point {i + 1} must be >= 0 [m]")
        blended = bool(radii.size and np.all(radii > 0))
        if radii.size and not blended:
            # an unblended via point steps the tool's velocity there (its direction or its
            # speed), a jump no joint can make: the trajectory is C2 only with every blend
            i = int(np.flatnonzero(radii <= 0)[0])
            raise TrajectoryError(
                f"blend radius 0 at via point {i + 1}: without a blend the tool's velocity "
                "steps there (the trajectory is C2 only where every interior via point is "
                "blended); give a blend radius > 0 [m] (trajectory.blend_radius)"
            )
        # delta[i] is the blend radius at via point i (none at the two ends)
        delta_at = np.concatenate([[0.0], radii, [0.0]]) if len(pts) > 2 else np.zeros(2)

        # chart points: position (+ theta) for planar/position; for pose the position and
        # the body-frame rotation vector of each segment
        pos = pts[:, :3] if task.name != "planar" else pts[:, :2]
        lengths = np.linalg.norm(np.diff(pos, axis=0), axis=1)
        if task.name == "planar":
            chart = pts.copy()  # (x, y, theta) is a vector space chart
            rot_steps = None
            rots = None
        elif task.name == "position":
            chart = pts.copy()
            rot_steps = None
            rots = None
        else:
            if task.name == "axis":
                rots = _axis_rotations(np.asarray(task.tool_axis), pts[:, 3:6])
            else:
                rots = [
                    pin.Quaternion(p[6], p[3], p[4], p[5]).normalized().toRotationMatrix()
                    for p in pts
                ]
            rot_steps = [pin.log3(rots[i].T @ rots[i + 1]) for i in range(len(pts) - 1)]
            chart = pts[:, :3]
        for i, length in enumerate(lengths):
            if length < 1e-12:
                same = np.allclose(pts[i], pts[i + 1], atol=1e-12)
                raise TrajectoryError(
                    f"via points {i} and {i + 1} "
                    + ("are equal" if same else "have the same position")
                    + f" ({pts[i].tolist()}); consecutive via points must differ in position "
                    "(speeds are tool speeds [m/s])"
                )
        for i in range(1, len(pts) - 1):
            for seg in (i - 1, i):
                if delta_at[i] > 0.5 * lengths[seg] + 1e-12:
                    raise TrajectoryError(
                        f"blend radius {delta_at[i]} is larger than half of segment {seg} "
                        f"(length {lengths[seg]:.6g}, so at most {0.5 * lengths[seg]:.6g})"
                    )

        # segment direction in the chart, per unit of path length
        def direction(seg: int) -> FloatArray:
            d = np.diff(chart[seg : seg + 2], axis=0)[0] / lengths[seg]
            if rot_steps is not None:
                d = np.concatenate([d, rot_steps[seg] / lengths[seg]])
            return d

        def point(seg: int, s: float) -> FloatArray:
            """Chart point at path distance s along segment seg, in the chart of its start."""
            p = chart[seg] + s * np.diff(chart[seg : seg + 2], axis=0)[0] / lengths[seg]
            if rot_steps is not None:
                p = np.concatenate([p, s * rot_steps[seg] / lengths[seg]])
            return p

        n_seg = len(lengths)
        prims: list[Primitive] = []
        t = 0.0
        for seg in range(n_seg):
            base = rots[seg] if rots is not None else None
            s_start = delta_at[seg] if (blended and seg > 0) else 0.0
            s_end = lengths[seg] - (delta_at[seg + 1] if (blended and seg < n_seg - 1) else 0.0)
            d = direction(seg)
            speed = v[seg]
            ramp_up = start_at_rest and seg == 0
            ramp_down = end_at_rest and seg == n_seg - 1
            straight = s_end - s_start
            if ramp_up and ramp_down:
                half = 0.5 * straight
                t = _ramp(prims, "ramp_up", t, point(seg, s_start), d, speed, half, base, seg)
                p_half = point(seg, s_start + half)
                t = _ramp(prims, "ramp_down", t, p_half, d, speed, half, base, seg)
            elif ramp_up:
                t = _ramp(prims, "ramp_up", t, point(seg, s_start), d, speed, straight, base, seg)
            elif ramp_down:
                p0 = point(seg, s_start)
                t = _ramp(prims, "ramp_down", t, p0, d, speed, straight, base, seg)
            else:
                dur = straight / speed
                coef = np.stack([point(seg, s_start), speed * d])
                prims.append(Primitive("line", t, t + dur, coef, base, seg))
                t += dur
            if blended and seg < n_seg - 1:
                t = _blend(prims, t, seg, delta_at[seg + 1], lengths, v, chart, rot_steps, rots)
        if period is not None and not end_at_rest:
            # every primitive lasts (a length) / (a speed): the factor c is exact
            k = max(np.ceil(t / period - 1e-9), 1.0)
            c = t / (k * period)
            if c < 1.0 - 1e-12:
                traj = cls.lspb(
                    task, pts, v * c, radii, start_at_rest=start_at_rest, end_at_rest=False
                )
                traj.speeds, traj.speed_factor, traj.period = v.copy(), float(c), period
                return traj
        traj = cls(task, prims, pts, v.copy())
        traj.blend_radii = radii.copy()
        traj.start_at_rest, traj.end_at_rest = start_at_rest, end_at_rest
        traj.period = period
        return traj

    def with_speeds(self, speeds: ArrayLike) -> TaskTrajectory:
        """The same path at other segment speeds [m/s]: via points, blends and rests kept.

        Raises:
            TrajectoryError: A trajectory not built by :meth:`lspb`, or bad speeds (as
                :meth:`lspb`).
        """
        if self.blend_radii is None:
            raise TrajectoryError(
                "only an LSPB trajectory (TaskTrajectory.lspb) has speeds to change"
            )
        return self._rebuilt(speeds, self.period)

    def at_period(self, period: float) -> TaskTrajectory:
        """This path as :meth:`lspb` builds it for a plan sampled at ``period`` [s].

        Itself when it was built so, or is not an LSPB trajectory; see ``period`` in
        :meth:`lspb` (a path without an end at rest is made to last whole periods).
        """
        if self.blend_radii is None or self.speeds is None or self.period == period:
            return self
        return self._rebuilt(self.speeds, period)

    def _rebuilt(self, speeds: ArrayLike, period: float | None) -> TaskTrajectory:
        """:meth:`lspb` again at ``speeds`` and ``period``: via points, blends, rests kept."""
        assert self.blend_radii is not None
        traj = TaskTrajectory.lspb(
            self.task,
            self.via,
            speeds,
            self.blend_radii,
            start_at_rest=self.start_at_rest,
            end_at_rest=self.end_at_rest,
            period=period,
        )
        traj.fit = self.fit
        return traj

    def speed_keys(self, segments: Iterable[int], speed: float | None = None) -> str:
        """The config keys of the speeds of ``segments`` a hint says to lower to ``speed``.

        Only those above ``speed`` (m/s; all when None, or when none is above it): a hint
        said "lower trajectory.speeds[1] and trajectory.speeds[2]" to 0.204 m/s with
        speeds[1] at 0.165 already.
        """
        segs = list(segments)
        if speed is not None and self.speeds is not None:
            above = [s for s in segs if float(self.speeds[s]) > speed]
            segs = above or segs
        return " and ".join(f"trajectory.speeds[{s}]" for s in segs)

    def held_to(self, segments: Iterable[int], speed: float) -> TaskTrajectory:
        """The same path with the speeds of ``segments`` at most ``speed`` [m/s].

        Raises:
            TrajectoryError: As :meth:`with_speeds`.
        """
        if self.speeds is None:
            raise TrajectoryError("only an LSPB trajectory (TaskTrajectory.lspb) has speeds")
        held = set(segments)
        return self.with_speeds(
            [min(float(s), speed) if i in held else float(s) for i, s in enumerate(self.speeds)]
        )

    @classmethod
    def from_points(
        cls,
        task: TaskSpace,
        points: ArrayLike,
        speeds: ArrayLike,
        blend_radius: float,
        *,
        start_at_rest: bool = False,
        end_at_rest: bool = False,
        angle_tol: float = 1e-6,
        period: float | None = None,
    ) -> TaskTrajectory:
        """Build the trajectory of a dense path (a CAM tool's output): lines, merged, blended.

        Interior points on a straight run (the same direction and rate of turn of the tool
        as the segment before, within ``angle_tol`` [rad], and the same speed) are dropped;
        every corner left gets the blend radius, or less where a segment is too short to
        hold two (at most 0.45 of each adjacent segment, so a straight part remains). What
        was merged and reduced is in :attr:`fit`.

        Args:
            task: The task space.
            points: The path's points, shape (N, len(task.value_names)).
            speeds: Tool speed of the segment that starts at each point, shape (N,) or
                (N - 1,), or one speed for all [m/s].
            blend_radius: The blend radius at every corner [m].
            start_at_rest: See :meth:`lspb`.
            end_at_rest: See :meth:`lspb`.
            angle_tol: Directions within this angle [rad] count as the same.
            period: See :meth:`lspb`.

        Raises:
            TrajectoryError: As :meth:`lspb`, naming the point's row.
        """
        pts = np.asarray(points, dtype=float)
        if pts.ndim != 2 or pts.shape[0] < 2:
            raise TrajectoryError(f"a path needs at least two points; got shape {pts.shape}")
        pts = np.stack([task.check_value(p, f"point {i}") for i, p in enumerate(pts)])
        v = np.asarray(speeds, dtype=float).reshape(-1)
        if v.size == 1:
            v = np.full(len(pts) - 1, float(v[0]))
        elif v.size == len(pts):
            v = v[:-1]  # the last point's speed starts no segment
        if v.shape != (len(pts) - 1,):
            raise TrajectoryError(
                f"{len(pts)} points need one speed, or one per point; got {v.size}"
            )
        steps = _chart_steps(task, pts)
        for i, (d, _) in enumerate(steps):
            if d < 1e-12:
                raise TrajectoryError(
                    f"points {i} and {i + 1} have the same position ({pts[i].tolist()}); "
                    "consecutive points must differ in position (drop the duplicate row)"
                )
        dims = 2 if task.name == "planar" else 3
        kept = [0]
        # the run since the last kept point: its summed chart step and length
        run, run_length = steps[0][0] * steps[0][1], steps[0][0]
        for i in range(1, len(pts) - 1):
            length, direction = steps[i]
            same = _same_direction(run / run_length, direction, angle_tol, dims)
            if v[i] == v[kept[-1]] and same:
                run, run_length = run + length * direction, run_length + length
            else:
                kept.append(i)
                run, run_length = length * direction, length
        kept.append(len(pts) - 1)
        via = pts[kept]
        seg_speeds = np.array([v[k] for k in kept[:-1]])
        pos = via[:, :2] if task.name == "planar" else via[:, :3]
        lengths = np.linalg.norm(np.diff(pos, axis=0), axis=1)
        radii = np.full(len(kept) - 2, float(blend_radius))
        limit = 0.45 * np.minimum(lengths[:-1], lengths[1:])
        reduced = np.flatnonzero(radii > limit)
        radii = np.minimum(radii, limit)
        traj = cls.lspb(
            task,
            via,
            seg_speeds,
            radii if radii.size else float(blend_radius),
            start_at_rest=start_at_rest,
            end_at_rest=end_at_rest,
            period=period,
        )
        traj.fit = PathFit(
            points=len(pts),
            kept=tuple(kept),
            radii=radii,
            reduced=tuple(int(kept[j + 1]) for j in reduced),
        )
        return traj

    # ------------------------------------------------------------------ evaluation
    def _chart_jet(self, t: FloatArray) -> tuple[FloatArray, NDArray[np.intp]]:
        """Chart position and its 3 derivatives at times t; the primitive index per time.

        Each time by its own primitive's coefficients, compiled (:func:`_horner`).
        """
        idx = np.searchsorted(self._t0, t, side="right") - 1
        idx = np.clip(idx, 0, len(self.primitives) - 1)
        out = np.empty((4, t.size, self._coef.shape[3]))
        _horner(self._coef, self._t0, np.ascontiguousarray(t, dtype=float), idx, out)
        return out, idx

    def kind_at(self, t: float) -> str:
        """Return the kind of primitive (``line``, ``blend``, ``ramp_up``...) at time t."""
        return self.primitive_at(t).kind

    def primitive_at(self, t: float) -> Primitive:
        """Return the primitive that holds time t [s] (clamped to the trajectory)."""
        return self.primitives[self.primitive_index(t)]

    def primitive_index(self, t: float) -> int:
        """Return the index in :attr:`primitives` of the one that holds time t [s]."""
        return int(np.clip(np.searchsorted(self._t0, t, side="right") - 1, 0, len(self._t0) - 1))

    def where(self, t: float) -> tuple[str, tuple[int, ...]]:
        """Say where on the path time t lies, for messages.

        Returns:
            A phrase (``segment 2 (via point 2 to 3)`` or ``the blend at via point 3``) and
            the segments whose speeds set the motion there (one, or two for a blend).
        """
        p = self.primitive_at(t)
        if p.kind == "blend":
            return f"the blend at via point {p.segment + 1}", (p.segment, p.segment + 1)
        return f"segment {p.segment} (via point {p.segment} to {p.segment + 1})", (p.segment,)

    def sample(self, t: ArrayLike) -> TaskSample:
        """Return the task value, velocity, acceleration and jerk at times ``t`` [s].

        Times outside ``[0, duration]`` are clamped to the ends.
        """
        times = np.clip(np.atleast_1d(np.asarray(t, dtype=float)), 0.0, self.duration)
        y, idx = self._chart_jet(times)
        n = times.size
        if self.task.name not in ("pose", "axis"):
            return TaskSample(t=times, value=y[0].copy(), xd=y[1:].copy())
        axis = self.task.name == "axis"
        value = np.zeros((n, len(self.task.value_names)))
        xd = np.zeros((3, n, self.task.m))
        value[:, :3] = y[0, :, :3]
        xd[:, :, :3] = y[1:, :, :3]
        # every time at once, each about its primitive's base rotation
        R = self._bases[idx] @ jets.exp_so3(y[:, :, 3:6])
        if axis:  # the tool axis turned by R, in the task's chart of the sphere
            n_jet = R @ np.asarray(self.task.tool_axis)
            value[:, 3:] = n_jet[0]
            xd[:, :, 3:] = self.task.chart_jet(n_jet)[1:]
        else:
            xd[:, :, 3:] = jets.angular_velocity(R)
            value[:, 3:] = quaternion_coeffs(R[0])
        return TaskSample(t=times, value=value, xd=xd)

    def at(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """Return ``(x, x', x'', x''')`` at one time [s]."""
        s = self.sample(np.array([t]))
        return s.value[0], s.xd[0, 0], s.xd[1, 0], s.xd[2, 0]


@njit
def _horner(
    coef: FloatArray, t0: FloatArray, t: FloatArray, idx: NDArray[np.intp], out: FloatArray
) -> None:  # pragma: no cover - compiled; tested through TaskTrajectory.sample
    """Write ``out[d, b] = sum_j coef[d, idx[b], j] (t[b] - t0[idx[b]])^j``, Horner's rule.

    Horner's rule as numpy's ``polyval`` runs it (the coefficients' zero padding above a
    primitive's degree adds exact zeros). Compiled: the windows sample a few dozen times
    at once, where numpy's array operations per primitive cost more than the arithmetic.
    """
    width = coef.shape[2]
    for b in range(t.size):
        k = idx[b]
        tau = t[b] - t0[k]
        for d in range(coef.shape[0]):
            for m in range(coef.shape[3]):
                o = coef[d, k, width - 1, m]
                for j in range(width - 2, -1, -1):
                    o = coef[d, k, j, m] + o * tau
                out[d, b, m] = o


def _turn(u: FloatArray, v: FloatArray) -> FloatArray:
    """The smallest rotation taking unit vector u to unit vector v."""
    axis = np.cross(u, v)
    s, c = float(np.linalg.norm(axis)), float(u @ v)
    if s < 1e-12:
        if c > 0:
            return np.eye(3)
        # opposite: half a turn about any axis perpendicular to u
        helper = np.array([1.0, 0.0, 0.0]) if abs(u[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        perpendicular = np.cross(u, helper)
        return np.asarray(pin.exp3(perpendicular / np.linalg.norm(perpendicular) * np.pi))
    return np.asarray(pin.exp3(axis / s * np.arctan2(s, c)), dtype=float)


def _axis_rotations(tool_axis: FloatArray, axes: FloatArray) -> list[FloatArray]:
    """Tool rotations carrying the tool axis through the via points' directions.

    The first is the smallest rotation from the tool axis to the first direction; each
    next one turns the previous by the smallest rotation between consecutive directions,
    so the tool turns on great circles and never about its own axis.
    """
    rots = [_turn(tool_axis, axes[0])]
    for a, b in pairwise(axes):
        rots.append(_turn(a, b) @ rots[-1])
    return rots


def _ramp(
    prims: list[Primitive],
    kind: str,
    t: float,
    start: FloatArray,
    d: FloatArray,
    speed: float,
    distance: float,
    base: FloatArray | None,
    segment: int,
) -> float:
    """Append a smoothstep speed ramp covering ``distance``; return its end time."""
    if distance <= 0:
        raise TrajectoryError("no straight length is left for the speed ramp")
    dur = 2.0 * distance / speed  # mean speed v/2 over the ramp
    # s'(tau) = v (3u^2 - 2u^3) up, v (1 - 3u^2 + 2u^3) down, u = tau / dur
    if kind == "ramp_up":
        s_coef = np.array([0.0, 0.0, 0.0, speed / dur**2, -0.5 * speed / dur**3])
    else:
        s_coef = np.array([0.0, speed, 0.0, -speed / dur**2, 0.5 * speed / dur**3])
    coef = s_coef[:, None] * d[None, :]
    coef[0] += start
    prims.append(Primitive(kind, t, t + dur, coef, base, segment))
    return t + dur


def _blend(
    prims: list[Primitive],
    t: float,
    seg: int,
    delta: float,
    lengths: FloatArray,
    v: FloatArray,
    chart: FloatArray,
    rot_steps: list[FloatArray] | None,
    rots: list[FloatArray] | None,
) -> float:
    """Append the quintic blend at via point ``seg + 1``; return its end time."""
    i = seg + 1
    va, vb = v[seg], v[i]
    dur = min(4.0 * delta / (va + vb), 2.5 * delta / max(va, vb))
    ua = np.diff(chart[seg : seg + 2], axis=0)[0] / lengths[seg]
    ub = np.diff(chart[i : i + 2], axis=0)[0] / lengths[i]
    via = chart[i]
    if rot_steps is not None:
        # tangent space at R_i: the incoming geodesic is phi = (alpha - 1) w_{i-1}
        ua = np.concatenate([ua, rot_steps[seg] / lengths[seg]])
        ub = np.concatenate([ub, rot_steps[i] / lengths[i]])
        via = np.concatenate([via, np.zeros(3)])
    a, b = via - delta * ua, via + delta * ub
    b1 = a + dur * va * ua / 5
    b4 = b - dur * vb * ub / 5
    ctrl = np.stack([a, b1, 2 * b1 - a, 2 * b4 - b, b4, b])
    base = rots[i] if rots is not None else None
    prims.append(Primitive("blend", t, t + dur, _bezier5_power(ctrl, dur), base, seg))
    return t + dur
