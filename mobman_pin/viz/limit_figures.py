"""The limits beyond torque, drawn: each joint against its URDF range and velocity limit, and the
arm's closest distance to its base, torso and head and the robot's to the world's obstacles
(``limits.png`` of a run)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ..sim.result import SimulationResult
from .figure_files import save_figure

__all__ = ["LIMITS_FILE", "has_limits_to_draw", "plot_limits"]

#: The file :func:`plot_limits` writes into a run's folder.
LIMITS_FILE = "limits.png"


def has_limits_to_draw(result: SimulationResult) -> bool:
    """Whether the run's robot has joint ranges, or the run has obstacles (a figure would show
    something)."""
    lower, upper = result.resolve_robot().position_limits
    ranged = bool(np.isfinite(lower).any() and np.isfinite(upper).any())
    return ranged or bool(result.scenario.world.obstacles)


def plot_limits(result: SimulationResult, path: str | os.PathLike, title: str = "") -> Path:
    """Each ranged joint's position as a fraction of its range (0 and 1: the URDF's bounds), each
    joint's speed as a fraction of its URDF limit, and the closest arm–body distance [mm]."""
    import matplotlib.pyplot as plt

    robot = result.resolve_robot()
    lower, upper = robot.joint_ranges  # of q[3:], the actuated joints
    ranged = np.flatnonzero(np.isfinite(lower) & np.isfinite(upper))
    names = robot.actuator_names
    t = result.t
    margin = result.scenario.limits.collision_margin
    distances = [  # (values, label), each drawn where it is known
        (d, label)
        for d, label in (
            (result.self_distance, "closest arm–body distance"),
            (result.world_distance, "closest robot–obstacle distance"),
        )
        if np.isfinite(d).any()
    ]
    has_distance = bool(distances)
    rows = 1 + (ranged.size > 0) + has_distance
    fig, axes = plt.subplots(rows, 1, figsize=(8.5, 2.4 * rows + 0.8), sharex=True, squeeze=False)
    axes = list(axes[:, 0])
    panels = iter(axes)
    if ranged.size:
        ax = next(panels)
        z = result.q[:, 3:]
        for j, k in enumerate(ranged):
            ax.plot(t, (z[:, k] - lower[k]) / (upper[k] - lower[k]), lw=1.2, color=f"C{j}", label=names[k])
        ax.axhspan(-0.5, 0.0, color="tab:red", alpha=0.12)
        ax.axhspan(1.0, 1.5, color="tab:red", alpha=0.12, label="outside the range")
        ax.set_ylim(-0.1, 1.1)
        ax.set_ylabel("position in range\n(0 = lower, 1 = upper)")
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    axes[0].set_title(title or "Every limit: joint ranges, velocities, distances")
    ax = next(panels)
    ratio = result.velocity_ratio
    for k in range(ratio.shape[1]):
        if np.isfinite(robot.velocity_limits[k]):
            ax.plot(t, ratio[:, k], lw=1.0, label=names[k])
    ax.axhline(1.0, color="tab:red", ls="--", lw=0.9, label="URDF limit")
    ax.set_ylabel(r"$|\dot\theta_k| / v_k^{\lim}$")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    if has_distance:
        ax = next(panels)
        for (distance, label), color in zip(distances, ("tab:purple", "tab:brown"), strict=False):
            ok = np.isfinite(distance)
            label = f"{label}\n(beyond ~9 cm: a lower bound)"
            ax.plot(t[ok], 1e3 * distance[ok], color=color, lw=1.2, label=label)
        ax.axhline(0.0, color="tab:red", ls="--", lw=0.9, label="contact")
        top = 1.05e3 * max(float(np.nanmax(d)) for d, _ in distances)
        ax.set_ylim(-5.0, min(150.0, top))  # where the limits act
        if len(distances) > 1 or result.scenario.world.obstacles:
            ax.axhline(1e3 * margin, color="0.4", ls=":", lw=0.9, label="collision_margin")
        ax.set_ylabel("distance [mm]")
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    for a in axes:
        a.grid(alpha=0.3)
    axes[-1].set_xlabel("t [s]")
    return save_figure(fig, Path(path))
