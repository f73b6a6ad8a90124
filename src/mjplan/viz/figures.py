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

from mjplan.io import RunData, atomic_folder
from mjplan.metrics import instantaneous_cost
from mjplan.robot import Robot

FloatArray = NDArray[np.float64]

FIGURES = ("path.png", "robot.png", "joints.png", "cost.png", "mesh.png", "z.png")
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


def _path_figure(run: RunData, out: Path) -> None:
    p = run.problem
    r = p.task.redundancy(p.robot.nq)
    w = wrist_index(p.robot, r)
    step = max(1, run.t.size // 2000)
    pts = np.array([chain_points(p.robot, q) for q in run.q_plan[::step]])
    fig, ax = plt.subplots(figsize=(6.5, 5.5))
    ax.plot(run.x[:, 0], run.x[:, 1], color=PLAN, lw=1.6, label="tool path")
    ax.plot(
        pts[:, w, 0],
        pts[:, w, 1],
        color="#d9822b",
        lw=1.0,
        label=f"wrist ({p.robot.chain[w].name})",
    )
    via = p.trajectory.via
    ax.plot(via[:, 0], via[:, 1], "ks", ms=5, label="via points")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title(f"{p.robot.name}: tool path and wrist trace (optimized plan)")
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3)
    _save(fig, out / "path.png")


def _robot_figure(run: RunData, out: Path) -> None:
    p = run.problem
    idx = np.linspace(0, run.t.size - 1, 15).round().astype(int)
    fig, ax = plt.subplots(figsize=(6.5, 5.5))
    ax.plot(run.x[:, 0], run.x[:, 1], color="#bbbbbb", lw=0.8, zorder=0)
    cmap = plt.get_cmap("viridis")
    for c, k in enumerate(idx):
        pts = chain_points(p.robot, run.q_plan[k])
        ax.plot(pts[:, 0], pts[:, 1], "-o", color=cmap(c / 14), lw=1.4, ms=2.5)
    sm = plt.cm.ScalarMappable(cmap=cmap, norm=plt.Normalize(run.t[0], run.t[-1]))
    fig.colorbar(sm, ax=ax, label="t [s]")
    planar = np.ptp(np.array([chain_points(p.robot, run.q_plan[k])[:, 2] for k in idx])) < 1e-9
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title(f"{p.robot.name} at 15 instants" + ("" if planar else " (x-y projection)"))
    ax.grid(alpha=0.3)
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
        a.set_ylabel("||q'''||_Q [weighted rad/s³]")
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
    zoom.set_xlabel("t [s]")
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
    """
    out = Path(out_dir) if out_dir is not None else run.folder / "figures"
    out = out.resolve()
    with atomic_folder(out) as tmp:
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
