"""The robustness study drawn: for each robot and perturbation, the hand's largest error over the
last second and the peak torque ratio, the paper's controller beside the one with the
disturbance observer; a run that did not finish is a cross."""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .figure_files import save_figure

__all__ = ["plot_robustness"]

#: Where the hand counts as on its path [m] (issue 22's criterion), drawn as a line.
ON_PATH = 0.005


def plot_robustness(
    table: Any,
    cases: Sequence[str],
    case_of: Callable[[Any], str],
    controllers: Sequence[str],
    controller_of: Callable[[Any], str],
    path: str | os.PathLike,
    title: str = "robustness",
) -> Path:
    """Grouped bars: rows robots, columns the hand's error over the last 1 s [mm] (log scale) and
    ``max |τ|/τ_lim``; one group per case (in ``cases``' order), one bar per controller.

    Args:
        table: The study's table (:func:`mobman_pin.sweep`).
        cases: The perturbations' labels, in order.
        case_of: A row's case label.
        controllers: The controllers' labels, in order.
        controller_of: A row's controller label.
        path: The PNG file to write.
        title: The figure's title.
    """
    import matplotlib.pyplot as plt

    t = table.assign(_case=table.apply(case_of, axis=1), _controller=table.apply(controller_of, axis=1))
    robots = list(dict.fromkeys(t["robot"]))
    fig, axes = plt.subplots(len(robots), 2, figsize=(12, 3.6 * len(robots) + 0.6), squeeze=False)
    x = np.arange(len(cases))
    width = 0.8 / len(controllers)
    for row, robot in zip(axes, robots, strict=True):
        rt = t[t["robot"] == robot]
        for k, label in enumerate(controllers):
            mine = rt[rt["_controller"] == label]
            by_case = {c: mine[mine["_case"] == c] for c in cases}
            err = np.array([_value(by_case[c], "ee_max_error_last_1s") * 1e3 for c in cases])
            ratio = np.array([_value(by_case[c], "max_torque_ratio") for c in cases])
            ok = np.array([_ok(by_case[c]) for c in cases])
            pos = x - 0.4 + width * (k + 0.5)
            for ax, values in ((row[0], err), (row[1], ratio)):
                ax.bar(pos[ok], values[ok], width, color=f"C{k}", label=label)
                top = np.nanmax(values[ok]) if ok.any() else 1.0
                ax.plot(pos[~ok], np.full((~ok).sum(), top), "x", color=f"C{k}", ms=9, mew=2)
        row[0].set_yscale("log")
        row[0].axhline(ON_PATH * 1e3, color="0.3", lw=1, ls="--")
        row[0].set_ylabel(f"{robot}: max ‖e_ee‖, last 1 s [mm]")
        row[1].axhline(1.0, color="0.3", lw=1, ls="--")
        row[1].set_ylabel("max |τ| / τ_lim")
        for ax in row:
            ax.set_xticks(x, cases, rotation=30, ha="right", fontsize=8)
            ax.grid(axis="y", alpha=0.3)
    axes[0][0].legend(fontsize=8, loc="upper left")
    fig.suptitle(f"{title}: dashed, 5 mm and the torque limit; ×: the run did not finish")
    fig.tight_layout()
    return save_figure(fig, Path(path))


def _value(rows: Any, column: str) -> float:
    return float(rows[column].iloc[0]) if len(rows) and rows["status"].iloc[0] == "ok" else np.nan


def _ok(rows: Any) -> bool:
    return bool(len(rows)) and rows["status"].iloc[0] == "ok"
