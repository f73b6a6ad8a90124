"""The thesis's figures for any run: PNGs drawn with matplotlib (the ``viz`` extra).

:func:`write_figures` draws, from a run folder read back by :func:`mjplan.io.load_run`:

==================  ==========================================================  ===========
file                what                                                        thesis
==================  ==========================================================  ===========
``path.png``        tool path, wrist trace and via points (x-y)                 4.2, 5.2
``robot.png``       the robot at 15 instants (x-y; a projection if not planar)  4.3, 5.3
``joints.png``      joint position, velocity, acceleration; nominal dashed      4.11-4.16
``cost.png``        instantaneous cost, windows shaded, zoom on the worst one   4.17, 5.14
``mesh.png``        the most expensive window's mesh at each hp-iteration       5.15
``z.png``           its z joints at each hp-iteration                           5.16
==================  ==========================================================  ===========

The figures are written into a temporary folder and moved into place when all exist.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")  # files only: never a window

import matplotlib.pyplot as plt
import numpy as np
import pinocchio as pin
from matplotlib.figure import Figure
from numpy.typing import NDArray

from mjplan.io import FIGURE_FILES, RunData, atomic_folder
from mjplan.metrics import instantaneous_cost
from mjplan.robot import Robot

FloatArray = NDArray[np.float64]

FIGURES = FIGURE_FILES  # io knows them too: it replaces only mjplan's own figures
NOMINAL = "#7f7f7f"
PLAN = "#1f5fbf"


def chain_points(robot: Robot, q: FloatArray) -> FloatArray:
    """Return the joint origins and the tool position at ``q``, shape (n + 1, 3) [m]."""
    pin.forwardKinematics(robot.model, robot.data, q)
    pts = [np.array(robot.data.oMi[j].translation) for j in range(1, robot.model.njoints)]
    pts.append(np.array(robot.placement(q).translation))
    return np.array(pts)


def wrist_index(robot: Robot, r: int) -> int:
    """Index of the wrist joint: the first of the r micro joints at the chain's end."""
    return max(0, robot.nq - r - 1)


def _unit(robot: Robot, j: int) -> str:
    return "rad" if robot.chain[j].kind == "revolute" else "m"


def _save(fig: Figure, path: Path) -> None:
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _spatial(run: RunData) -> bool:
    """Whether the robot moves out of its base's x-y plane (then the views are 3D)."""
    p = run.problem
    idx = np.linspace(0, run.t.size - 1, 15).round().astype(int)
    z = np.array([chain_points(p.robot, run.q_plan[k])[:, 2] for k in idx])
    return bool(np.ptp(z) > 1e-9 or p.task.name != "planar")


def _axes(fig: Figure, spatial: bool) -> Any:
    """Equal-aspect axes: 3D for a spatial robot, x-y for a planar one."""
    if spatial:
        ax = fig.add_subplot(projection="3d")
        ax.set_zlabel("z [m]")
        return ax
    ax = fig.add_subplot()
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)
    return ax


def _equal_3d(ax: Any, pts: FloatArray) -> None:
    """Equal scales on the three axes, around the points (matplotlib's 3D default is not)."""
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    centre, half = (lo + hi) / 2, max(float(np.max(hi - lo)) / 2, 1e-3)
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)
    ax.set_box_aspect((1, 1, 1))


def _path_figure(run: RunData, out: Path) -> None:
    p = run.problem
    r = p.task.redundancy(p.robot.nq)
    w = wrist_index(p.robot, r)
    step = max(1, run.t.size // 2000)
    pts = np.array([chain_points(p.robot, q) for q in run.q_plan[::step]])
    spatial = _spatial(run)
    dims = 3 if spatial else 2
    fig = plt.figure(figsize=(8.5, 5.5))
    ax = _axes(fig, spatial)
    via = p.trajectory.via
    ax.plot(*run.x[:, :dims].T, color=PLAN, lw=1.6, label="tool path")
    ax.plot(*pts[:, w, :dims].T, color="#d9822b", lw=1.0, label=f"wrist ({p.robot.chain[w].name})")
    ax.plot(*via[:, :dims].T, "ks", ms=5, label="via points")
    if spatial:
        _equal_3d(ax, np.vstack([run.x[:, :3], pts[:, w, :3]]))
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(f"{p.robot.name}: tool path and wrist trace (optimized plan)")
    # beside the plot, never over the path
    ax.legend(loc="upper left", bbox_to_anchor=(1.04, 1.0), borderaxespad=0.0, fontsize=8)
    fig.tight_layout()
    _save(fig, out / "path.png")


def _robot_figure(run: RunData, out: Path) -> None:
    p = run.problem
    idx = np.linspace(0, run.t.size - 1, 15).round().astype(int)
    spatial = _spatial(run)
    dims = 3 if spatial else 2
    fig = plt.figure(figsize=(7.5, 5.5))
    ax = _axes(fig, spatial)
    ax.plot(*run.x[:, :dims].T, color="#bbbbbb", lw=0.8, zorder=0)
    cmap = plt.get_cmap("viridis")
    every = []
    for c, k in enumerate(idx):
        pts = chain_points(p.robot, run.q_plan[k])
        every.append(pts)
        ax.plot(*pts[:, :dims].T, "-o", color=cmap(c / 14), lw=1.4, ms=2.5)
    if spatial:
        _equal_3d(ax, np.vstack([*every, run.x[:, :3]]))
    sm = plt.cm.ScalarMappable(cmap=cmap, norm=plt.Normalize(run.t[0], run.t[-1]))
    fig.colorbar(sm, ax=ax, label="t [s]", shrink=0.8)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(f"{p.robot.name} at 15 instants (joint origins and the tool)")
    _save(fig, out / "robot.png")


def _derivatives(q: FloatArray, T: float) -> tuple[FloatArray, FloatArray]:
    qd = np.gradient(q, T, axis=0)
    return qd, np.gradient(qd, T, axis=0)


def _joints_figure(run: RunData, out: Path) -> None:
    p = run.problem
    T = p.settings.period
    fig, axes = plt.subplots(3, 1, figsize=(9, 8.5), sharex=True)
    nd = (run.q_nominal, *_derivatives(run.q_nominal, T))
    pd = (run.q_plan, *_derivatives(run.q_plan, T))
    units = sorted({_unit(p.robot, j) for j in range(p.robot.nq)})
    labels = ["position", "velocity", "acceleration"]
    suffix = ["", "/s", "/s²"]
    colors = plt.get_cmap("tab10")
    for row, ax in enumerate(axes):
        for j in range(p.robot.nq):
            c = colors(j % 10)
            ax.plot(run.t, nd[row][:, j], "--", color=c, lw=0.9)
            ax.plot(run.t, pd[row][:, j], "-", color=c, lw=1.1, label=p.robot.joint_names[j])
        unit = " or ".join(u + suffix[row] for u in units)
        ax.set_ylabel(f"{labels[row]} [{unit}]")
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=7, ncol=min(p.robot.nq, 7))
    axes[0].set_title("joints: nominal dashed, optimized solid")
    axes[-1].set_xlabel("t [s]")
    fig.tight_layout()
    _save(fig, out / "joints.png")


J3 = "\u2034"  # the jerk's three primes, one glyph


def _jerk_units(robot: Robot) -> str:
    """Units of the Q-weighted jerk norm (Q is dimensionless)."""
    if any(j.kind == "prismatic" for j in robot.chain):
        return "rad/s³; m/s³ for prismatic joints"
    return "rad/s³"


def _windows(report: dict[str, Any]) -> list[dict[str, Any]]:
    return list(report.get("windows", []))


def _cost_figure(run: RunData, out: Path) -> None:
    p = run.problem
    T, Q = p.settings.period, p.settings.Q
    nom = instantaneous_cost(run.q_nominal, T, Q)
    opt = instantaneous_cost(run.q_plan, T, Q)
    wins = _windows(run.report)
    fig, (ax, zoom) = plt.subplots(2, 1, figsize=(9, 7))
    for a in (ax, zoom):
        for w in wins:
            a.axvspan(w["t0"], w["tf"], color="#f3d36b", alpha=0.35, lw=0)
        a.plot(run.t, nom, "--", color=NOMINAL, lw=0.9, label="nominal")
        a.plot(run.t, opt, "-", color=PLAN, lw=1.0, label="optimized")
        a.set_ylabel(f"||q{J3}||_Q [{_jerk_units(p.robot)}]")
        a.set_xlabel("t [s]")
        a.grid(alpha=0.3)
    ax.set_yscale("symlog", linthresh=max(1.0, float(np.median(nom))))
    ax.set_title("instantaneous jerk cost (windows shaded)")
    ax.legend(loc="upper right", fontsize=8)
    if wins:
        worst = max(wins, key=lambda w: w["nominal_cost"])
        pad = 0.1 * (worst["tf"] - worst["t0"])
        zoom.set_xlim(worst["t0"] - pad, worst["tf"] + pad)
        sel = (run.t >= worst["t0"] - pad) & (run.t <= worst["tf"] + pad)
        zoom.set_ylim(0, 1.05 * max(nom[sel].max(), opt[sel].max()))
        zoom.set_title(f"worst window, t = {worst['t0']:.3f} .. {worst['tf']:.3f} s")
    fig.tight_layout()
    _save(fig, out / "cost.png")


def _most_expensive(report: dict[str, Any]) -> dict[str, Any] | None:
    wins = [w for w in _windows(report) if w.get("iterations")]
    return max(wins, key=lambda w: w["nominal_cost"]) if wins else None


def _mesh_figure(run: RunData, out: Path) -> None:
    w = _most_expensive(run.report)
    fig, ax = plt.subplots(figsize=(9, 4.5))
    if w is None:
        ax.text(0.5, 0.5, "no optimized window in this run", ha="center", va="center")
        ax.set_axis_off()
    else:
        for i, it in enumerate(w["iterations"]):
            b = it["bounds"]
            ax.hlines(i + 1, b[0], b[-1], color="#999999", lw=1)
            ax.plot(b, [i + 1] * len(b), "|", color="k", ms=14)
            for a, c, n in zip(b[:-1], b[1:], it["orders"], strict=True):
                ax.text((a + c) / 2, i + 1.12, str(n), ha="center", fontsize=7)
        ax.set_yticks(range(1, len(w["iterations"]) + 1))
        ax.set_ylim(0.5, len(w["iterations"]) + 0.6)
        ax.invert_yaxis()
        ax.set_ylabel("mesh iteration")
        ax.set_xlabel("t [s]")
        ax.set_title(
            f"mesh of the most expensive window (t = {w['t0']:.3f} .. {w['tf']:.3f} s): "
            "element boundaries and orders"
        )
    fig.tight_layout()
    _save(fig, out / "mesh.png")


def _z_figure(run: RunData, out: Path) -> None:
    w = _most_expensive(run.report)
    p = run.problem
    fig, ax = plt.subplots(figsize=(9, 4.5))
    if w is None:
        ax.text(0.5, 0.5, "no optimized window in this run", ha="center", va="center")
        ax.set_axis_off()
    else:
        i0, i1 = np.searchsorted(run.t, [w["t0"], w["tf"]])
        z_idx = [p.robot.joint_names.index(name) for name in w["z_joints"]]
        iters = w["iterations"]
        cmap = plt.get_cmap("plasma")
        for j, zi in enumerate(z_idx):
            ls = ["-", "-.", ":"][j % 3]
            ax.plot(run.t[i0:i1], run.q_nominal[i0:i1, zi], "--", color=NOMINAL, lw=1)
            for k, it in enumerate(iters):
                # an iteration after z was re-chosen traces other joints: plot the ones shared
                names = it.get("z_joints") or w["z_joints"]
                if it["z"] and w["z_joints"][j] in names:
                    zs = np.array(it["z"])[:, names.index(w["z_joints"][j])]
                    ax.plot(
                        it["z_times"],
                        zs,
                        ls,
                        color=cmap(k / max(1, len(iters))),
                        lw=1.1,
                        label=f"{w['z_joints'][j]}, iteration {k + 1}",
                    )
        ax.set_xlabel("t [s]")
        unit = _unit(p.robot, z_idx[0])
        ax.set_ylabel(f"z [{unit}]")
        ax.set_title("z joints per mesh iteration (nominal dashed)")
        ax.legend(fontsize=7, ncol=2)
        ax.grid(alpha=0.3)
    fig.tight_layout()
    _save(fig, out / "z.png")


def write_figures(run: RunData, out_dir: str | Path | None = None) -> list[Path]:
    """Draw every figure of a run into ``out_dir`` (default ``RUN/figures``).

    Returns:
        The written files.

    Raises:
        OutputError: ``out_dir`` holds files other than these figures, or writing failed.
    """
    out = Path(out_dir) if out_dir is not None else run.folder / "figures"
    out = out.resolve()
    with atomic_folder(out, "figures") as tmp:
        for draw in (
            _path_figure,
            _robot_figure,
            _joints_figure,
            _cost_figure,
            _mesh_figure,
            _z_figure,
        ):
            draw(run, tmp)
    return [out / f for f in FIGURES]


__all__ = ["FIGURES", "chain_points", "wrist_index", "write_figures"]
