"""Figures like the paper's Figs. 7-11 and the studies' figures, as PNG files (matplotlib, Agg).

Every figure is written atomically (:func:`mobman_pin.files.atomic_write`). The robot drawn in a
figure is the run's own (:meth:`SimulationResult.resolve_robot`) unless one is given.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from ..model.robot import MobileManipulator
from ..sim.result import SimulationResult
from .figure_files import save_figure
from .limit_figures import LIMITS_FILE, has_limits_to_draw, plot_limits

if TYPE_CHECKING:
    import pandas as pd

__all__ = [
    "FIGURE_FILES",
    "STUDY_PANELS",
    "SURVIVAL",
    "plot_ee_errors",
    "plot_overview",
    "plot_paths",
    "plot_platform_errors",
    "plot_result",
    "plot_study",
    "plot_torque_comparison",
    "plot_torques",
    "save_figure",
]

#: The files :func:`plot_result` writes into a run's folder, by kind (the CLI and the
#: reproduction use the same names).
FIGURE_FILES: dict[str, str] = {
    "paths": "paths.png",
    "ee_errors": "ee_errors.png",
    "platform_errors": "platform_errors.png",
    "torques": "torques.png",
}
#: Line styles of several runs on one axis: each drawn thinner than the one before, so that
#: identical runs stay visible (a dashed line over a wider solid one).
_STYLES = (("-", 3.2), ("--", 2.2), ("-.", 1.6), (":", 1.6), ((0, (5, 1, 1, 1)), 1.2), ((0, (1, 1)), 1.0))

_JOINT_LABELS = ("right wheel", "left wheel", "joint 1", "joint 2")


def _robot(result, robot: MobileManipulator | None) -> MobileManipulator | None:
    """The robot to draw: the given one, else the run's own if it can be had."""
    if robot is not None:
        return robot
    try:
        return result.resolve_robot()
    except Exception:  # a robot built in code and not in memory: draw no outline
        return None


def _joint_labels(result, robot: MobileManipulator | None) -> list[str]:
    h = result.tau.shape[1]
    if robot is not None:
        return list(robot.actuator_names)
    return list(_JOINT_LABELS) if h == 4 else [rf"$\tau_{{{k}}}$" for k in range(h)]


def robot_outline(robot: MobileManipulator, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Top-view outline of the robot at ``q``: platform rectangle (5, 2) and arm polyline (n + 2, 2) [m]."""
    m = robot.model
    data = m.createData()
    pin.forwardKinematics(m, data, robot.to_pinocchio(q))
    pin.updateFramePlacements(m, data)
    x, y, phi = q[:3]
    g = robot.geometry
    c, s = np.cos(phi), np.sin(phi)
    corners = g.footprint()
    corners = np.vstack([corners, corners[:1]])
    rect = np.column_stack(
        [x + c * corners[:, 0] - s * corners[:, 1], y + s * corners[:, 0] + c * corners[:, 1]]
    )
    pts = [data.oMi[m.getJointId(n)].translation[:2] for n in robot.arm_joints]
    pts.append(data.oMf[m.getFrameId(robot.ee_frame)].translation[:2])
    arm = np.vstack([[x, y], *pts])
    return rect, arm


def _limit_lines(ax, lim: float, label: bool = True) -> None:
    """The dashed ±limit lines of a torque plot, in its legend as one entry."""
    ax.axhline(lim, color="tab:red", ls="--", lw=0.9, label="±limit" if label else None)
    ax.axhline(-lim, color="tab:red", ls="--", lw=0.9)


def _draw_paths(
    ax,
    result,
    robot: MobileManipulator | None,
    snapshots: int,
    legend_size: int = 8,
    legend_below: bool = False,
) -> None:
    """End-effector and platform paths (desired dashed, actual solid), the robot at a few instants."""
    pd = result.q[:, :2] + result.platform_error
    lines = (
        (result.ee_desired, "--", "tab:red", 1.2, 1.0, "end effector, desired"),
        (result.ee, "-", "tab:red", 1.8, 0.8, "end effector, actual"),
        (pd, "--", "tab:blue", 1.2, 1.0, "platform, desired"),
        (result.q[:, :2], "-", "tab:blue", 1.8, 0.8, "platform, actual"),
    )
    for xy, ls, color, lw, alpha, label in lines:
        ax.plot(xy[:, 0], xy[:, 1], ls, color=color, lw=lw, alpha=alpha, label=label)
    if robot is not None and snapshots > 0:
        idx = np.linspace(0, len(result.t) - 1, snapshots).round().astype(int)
        for k, i in enumerate(idx):
            rect, arm = robot_outline(robot, result.q[i])
            a = 0.35 + 0.65 * k / max(1, snapshots - 1)
            ax.plot(rect[:, 0], rect[:, 1], color="0.25", lw=1.0, alpha=a)
            ax.plot(arm[:, 0], arm[:, 1], "o-", color="tab:orange", lw=2.2, ms=3, alpha=a)
            ax.annotate(
                f"{result.t[i]:.0f} s", arm[-1], textcoords="offset points", xytext=(4, 4), fontsize=7
            )
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(alpha=0.3)
    if legend_below:  # outside the axes: it never covers the robot's outlines
        ax.legend(fontsize=legend_size, loc="upper center", bbox_to_anchor=(0.5, -0.22), ncol=4)
    else:
        ax.legend(fontsize=legend_size, loc="lower right", ncol=1 if legend_size >= 8 else 2)


def _draw_torques(ax, results: Mapping[str, object], k: int, zoom: float) -> None:
    """Torque ``k`` of several runs over ``[0, zoom]`` with the ±limit lines."""
    for j, (name, res) in enumerate(results.items()):
        sel = res.t <= zoom
        ls, lw = _STYLES[j % len(_STYLES)]
        ax.plot(res.t[sel], res.tau[sel, k], lw=lw, ls=ls, label=name, color=f"C{j}")
    _limit_lines(ax, next(iter(results.values())).tau_limits[k])
    ax.set_ylabel(rf"$\tau_{{{k - 1}}}$ [N·m]")
    ax.grid(alpha=0.3)


def _draw_obstacles(ax, obstacles) -> None:
    """The obstacles seen from above: the outline of each one's polytope (its convex hull in the
    plane), filled."""
    from scipy.spatial import ConvexHull

    for k, o in enumerate(obstacles):
        xy = o.vertices()[:, :2]
        ring = xy[ConvexHull(xy).vertices]
        ax.fill(ring[:, 0], ring[:, 1], color="#8c6e55", alpha=0.35, lw=1.0, ec="#5c4030",
                label="obstacles" if k == 0 else None)  # fmt: skip


def plot_paths(
    result, path, robot: MobileManipulator | None = None, snapshots: int = 5, title: str = ""
) -> Path:
    """Paths in the plane (like Fig. 7): end effector and platform, desired and actual,
    with the robot drawn at a few instants. For a 3D task (m ≥ 3) a side view of the hand's
    height against x follows the top view."""
    three_d = result.ee.shape[1] >= 3
    if not three_d:
        fig, ax = plt.subplots(figsize=(8, 4.8))
    else:
        fig, (ax, side) = plt.subplots(2, 1, figsize=(9, 6.4), sharex=True)
    _draw_paths(ax, result, _robot(result, robot), snapshots)
    _draw_obstacles(ax, result.scenario.world.obstacles)
    ax.set_title(title or "Tracking the prescribed trajectories (cf. Fig. 7)")
    if three_d:
        ax.set_aspect("auto")
        ax.set_xlabel("")
        ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
        side.plot(
            result.ee_desired[:, 0], result.ee_desired[:, 2], "--", color="tab:red", lw=1.2, label="desired"
        )
        side.plot(result.ee[:, 0], result.ee[:, 2], "-", color="tab:red", lw=1.8, alpha=0.8, label="actual")
        side.set_xlabel("x [m]")
        side.set_ylabel("end-effector height z [m]")
        side.grid(alpha=0.3)
        side.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
        side.set_title("side view of the hand", fontsize=9)
    return save_figure(fig, path)


def _plot_xy_errors(t, err, path, title, ylabel) -> Path:
    m = err.shape[1]
    fig, axes = plt.subplots(m, 1, figsize=(7, 1.2 + 1.65 * m), sharex=True, squeeze=False)
    axes = axes[:, 0]
    for k, (ax, lab) in enumerate(zip(axes, ("x", "y", "z", "rx", "ry", "rz")[:m], strict=True)):
        ax.plot(t, err[:, k], color="tab:purple")
        ax.axhline(0, color="0.5", lw=0.8)
        ax.set_ylabel(f"${ylabel % lab}$ [{'rad' if lab.startswith('r') else 'm'}]")
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("t [s]")
    axes[0].set_title(title)
    return save_figure(fig, path)


def plot_ee_errors(result, path, title: str = "") -> Path:
    """End-effector tracking errors x and y (like Fig. 8)."""
    return _plot_xy_errors(
        result.t, result.ee_error, path, title or "End-effector tracking errors (cf. Fig. 8)", "e_{%s}"
    )


def plot_platform_errors(result, path, title: str = "") -> Path:
    """Platform tracking errors x and y (like Fig. 9)."""
    return _plot_xy_errors(
        result.t, result.platform_error, path, title or "Platform tracking errors (cf. Fig. 9)", "e_{P,%s}"
    )


def plot_torques(
    result, path, robot: MobileManipulator | None = None, title: str = "", zoom: float | None = None
) -> Path:
    """Torques of all actuators with the ±limit lines (like Figs. 10-11).

    Args:
        zoom: If given, also draw an inset-free second column over ``[0, zoom]`` seconds.
    """
    h = result.tau.shape[1]
    labels = _joint_labels(result, _robot(result, robot))
    cols = 2 if zoom else 1
    fig, axes = plt.subplots(h, cols, figsize=(7 * cols, 1.6 * h + 0.6), sharex="col", squeeze=False)
    for k in range(h):
        for c in range(cols):
            ax = axes[k, c]
            sel = slice(None) if c == 0 else result.t <= zoom
            ax.plot(result.t[sel], result.tau[sel, k], color="tab:green", lw=1.2)
            _limit_lines(ax, result.tau_limits[k], label=k == 0 and c == 0)
            ax.grid(alpha=0.3)
            ax.set_ylabel(f"{labels[k]}\n[N·m]", fontsize=8)
    for c in range(cols):
        axes[-1, c].set_xlabel("t [s]")
    axes[0, 0].set_title(title or "Actuator torques with ±limits (cf. Figs. 10-11)")
    axes[0, 0].legend(fontsize=7, loc="upper right")
    if zoom:
        axes[0, 1].set_title(f"first {zoom:g} s")
    return save_figure(fig, path)


def plot_torque_comparison(
    results: Mapping[str, object], path, joints=(2, 3), zoom: float = 2.0, title: str = ""
) -> Path:
    """Torques of the arm joints for several runs on one figure (Fig. 10 vs Fig. 11)."""
    size = (7.5, 2.2 * len(joints) + 0.6)
    fig, axes = plt.subplots(len(joints), 1, figsize=size, sharex=True, squeeze=False)
    for a, k in enumerate(joints):
        _draw_torques(axes[a, 0], results, k, zoom)
    axes[0, 0].legend(fontsize=8)
    axes[-1, 0].set_xlabel("t [s]")
    axes[0, 0].set_title(title or f"Arm torques, first {zoom:g} s, by weighting")
    return save_figure(fig, path)


def plot_overview(
    paths_result,
    torque_results: Mapping[str, object],
    path,
    robot: MobileManipulator | None = None,
    zoom: float = 0.15,
) -> Path:
    """One figure for the README: the paths of a run (top) and the arm torques of several runs (bottom)."""
    fig = plt.figure(figsize=(9, 6.2))
    gs = fig.add_gridspec(2, 2, height_ratios=(1.1, 1.0))
    ax = fig.add_subplot(gs[0, :])
    r = paths_result
    _draw_paths(ax, r, _robot(r, robot), 5, legend_size=7, legend_below=True)
    c = r.scenario.control
    ax.set_title(f"Paper scenario (eq. 23), weighting {c.weighting.value}, law {c.law.value}", fontsize=10)
    for a, k in enumerate((2, 3)):
        axk = fig.add_subplot(gs[1, a])
        _draw_torques(axk, torque_results, k, zoom)
        axk.set_xlabel("t [s]")
        axk.set_title(f"joint {k - 1}, first {zoom:g} s", fontsize=9)
        if a == 1:
            axk.legend(fontsize=7)
    fig.tight_layout()
    return save_figure(fig, path)


def plot_result(
    result: SimulationResult,
    out_dir: str | os.PathLike,
    robot: MobileManipulator | None = None,
    title: str = "",
) -> dict[str, Path]:
    """Write the four figures of one run into ``out_dir`` (:data:`FIGURE_FILES`), and for a robot
    with joint ranges the limits figure (:func:`~mobman_pin.viz.limit_figures.plot_limits`,
    ``limits.png``); their paths by kind.

    Args:
        result: The run.
        out_dir: Its folder.
        robot: The robot to draw (default: the run's own).
        title: Appended to each figure's title (e.g. the run's label).
    """
    out = Path(out_dir)
    robot = _robot(result, robot)
    tag = f" — {title}" if title else ""
    f = {k: out / v for k, v in FIGURE_FILES.items()}
    extra = {}
    if robot is not None and (result.robot is not None or result.robot_source is not None):
        if has_limits_to_draw(result):  # a robot with joint ranges: the limits figure too
            extra["limits"] = plot_limits(result, out / LIMITS_FILE, title=f"Every limit{tag}")
    return extra | {
        "paths": plot_paths(result, f["paths"], robot, title=f"Paths in the plane (cf. Fig. 7){tag}"),
        "ee_errors": plot_ee_errors(result, f["ee_errors"], title=f"End-effector errors (cf. Fig. 8){tag}"),
        "platform_errors": plot_platform_errors(
            result, f["platform_errors"], title=f"Platform errors (cf. Fig. 9){tag}"
        ),
        "torques": plot_torques(
            result, f["torques"], robot, title=f"Torques (cf. Figs. 10-11){tag}", zoom=1.0
        ),
    }


#: A panel name of :func:`plot_study`: which runs finished (●) and which failed (×).
SURVIVAL = "survival"

#: Panels of a study's figure: metric column and its axis label.
STUDY_PANELS: tuple[tuple[str, str], ...] = (
    ("max_torque_ratio", "peak |τ| / τ_lim"),
    ("ee_rms_error", "end-effector RMS error [m]"),
    ("settling_time", "settling time (error < 1 cm for good) [s]\n(never: at the duration)"),
    ("limit_active_fraction", "fraction of steps the hard limit acted"),
)


def plot_study(
    table: pd.DataFrame,
    x: ArrayLike,
    xlabel: str,
    path: str | os.PathLike,
    title: str = "study",
    panels: tuple[tuple[str, str], ...] = STUDY_PANELS,
) -> Path:
    """The figure of a study: peak torque ratio, end-effector RMS error, settling time and the
    fraction of steps the hard limit acted, against the swept parameter, one line per
    weighting × limit mechanism; failed runs are crosses on the x axis.

    Written atomically (a temporary file, then renamed), with matplotlib's Agg backend.

    Args:
        table: The study's table (:func:`mobman_pin.sweep`).
        x: The swept parameter of each row (a column or an array of the table's length).
        xlabel: Its label.
        path: The PNG file to write.
        title: Start of the figure's title.
        panels: The four metric columns to draw, with their labels.
    """
    path = Path(path)
    t = table.assign(_x=np.asarray(x))
    mech = t["limits"].astype(str)
    if "traction_limit" in t:
        mech = mech.where(t["traction_limit"].isna(), mech + "+traction")
    t = t.assign(_mech=mech)
    never = ~np.isfinite(t["settling_time"].to_numpy(dtype=float)) & (t["status"] == "ok").to_numpy()
    t.loc[never, "settling_time"] = t.loc[never, "duration"]  # never settled: drawn at the end of the run
    colors = {"none": "C0", "scale": "C1", "qp": "C2", "qp+traction": "C3"}
    styles = {"inertia": "-", "torque": "--"}
    fig, grid = plt.subplots(2, 2, figsize=(11, 8), constrained_layout=True)
    axes = grid.ravel()
    series = list(t.groupby(["weighting", "_mech"], sort=False).groups)
    for ax, (col, ylabel) in zip(axes, panels, strict=True):
        if col == SURVIVAL:  # one row per series: ● finished, × failed
            for row, (w, lim) in enumerate(series):
                g = t[(t["weighting"] == w) & (t["_mech"] == lim)]
                ok = (g["status"] == "ok").to_numpy()
                color = colors.get(lim, "C4")
                ax.plot(g["_x"][ok], np.full(ok.sum(), row), "o", color=color, ms=8)
                ax.plot(g["_x"][~ok], np.full((~ok).sum(), row), "x", color=color, ms=9, mew=2)
            ax.set_yticks(range(len(series)), [f"{w} / {lim}" for w, lim in series], fontsize=8)
            ax.set_ylim(-0.7, len(series) - 0.3)
            ax.set_xlabel(xlabel)
            ax.set_title(ylabel, fontsize=9)
            ax.grid(True, alpha=0.3)
            continue
        for (w, lim), g in t.groupby(["weighting", "_mech"], sort=False):
            g = g.sort_values("_x")
            ok = g[g["status"] == "ok"]
            ax.plot(
                ok["_x"],
                ok[col],
                styles.get(w, ":"),
                marker="o",
                ms=4,
                color=colors.get(lim, "C4"),
                label=f"{w} / {lim}",
            )
            bad = g[g["status"] != "ok"]
            if len(bad):
                ax.plot(
                    bad["_x"],
                    np.zeros(len(bad)),
                    "x",
                    color=colors.get(lim, "C4"),
                    ms=9,
                    mew=2,
                    transform=ax.get_xaxis_transform(),
                    clip_on=False,
                )
        vals = t.loc[t["status"] == "ok", col].to_numpy(dtype=float)
        vals = vals[np.isfinite(vals) & (vals > 0)]
        if vals.size and vals.max() / vals.min() > 30:
            ax.set_yscale("log")
        if col == "max_torque_ratio":
            ax.axhline(1.0, color="k", lw=0.8, ls=":")
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
    n_bad = int((t["status"] != "ok").sum())
    curves = next(ax for ax, (col, _) in zip(axes, panels, strict=True) if col != SURVIVAL)
    curves.legend(fontsize=8, title="weighting / limits", title_fontsize=8)
    dur = ", ".join(f"{d:g}" for d in sorted(t["duration"].unique()))
    fig.suptitle(f"{title}: {len(t)} runs of {dur} s" + (f", {n_bad} failed (×)" if n_bad else ""))
    return save_figure(fig, path)
