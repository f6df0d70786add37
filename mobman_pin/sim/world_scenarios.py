"""Scenarios in a world: TIAGo reaching over a table, the paper's robot passing a pillar.

Both are this package's (the paper has no obstacle); their numbers are choices, stated here.

- :func:`tiago_table_scenario` — a 0.75 m table on TIAGo's left, 0.5 m deep, its near edge 0.08 m
  from the base; a shelf 1.6 m tall behind it. TIAGo drives along the table (base waypoints on
  the x axis) and reaches over it to three waypoints 0.1 m above its far half, holding each for
  1 s, under every limit (``qp``: torques, ranges, velocities, self- and world collision).
- :func:`paper_obstacle_scenario` — the paper's robot and task (eq. 23, ``qp``) with a pillar
  (a cylinder of 4 cm radius) standing on the hand's path where the sinusoid peaks (t = 12 s):
  the hand gives way around it and returns to its path.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..control.waypoints import Waypoints
from ..model.world import Box, Cylinder, Sphere
from .presets import TIAGO_HAND_START, paper_scenario, tiago_scenario
from .scenario import Scenario

__all__ = [
    "PAPER_PILLAR",
    "TIAGO_TABLE",
    "TIAGO_TABLE_WAYPOINTS",
    "cluttered_scene",
    "paper_obstacle_scenario",
    "tiago_table_scenario",
]

#: The table and the shelf behind it [m]: the table's top at 0.75 m, y from 0.35 to 0.85.
TIAGO_TABLE = (
    Box((1.8, 0.5, 0.75), (0.6, 0.6, 0.375)),
    Box((1.8, 0.3, 1.6), (0.6, 1.1, 0.8)),
)

_HOLD = 1.0  # [s] at each waypoint
_REACH = ((0.45, 0.62, 0.9), (0.75, 0.65, 0.9), (1.05, 0.62, 0.9))  # above the far half
_BASE_X = (0.1, 0.4, 0.7)


def _table_waypoints() -> Waypoints:
    t, hand, base = [0.0], [TIAGO_HAND_START], [(0.0, 0.0)]
    for k, (p, x) in enumerate(zip(_REACH, _BASE_X, strict=True)):
        arrive = 2.5 + k * (2.5 + _HOLD)
        t += [arrive, arrive + _HOLD]
        hand += [p, p]
        base += [(x, 0.0), (x, 0.0)]
    return Waypoints(t, hand, base=base)


#: The table scenario's waypoints: the hand from its start to three points above the table's far
#: half (each reached in 2.5 s and held 1 s), the base along the table's side.
TIAGO_TABLE_WAYPOINTS = _table_waypoints()

#: The pillar on the paper robot's path [m].
PAPER_PILLAR = Cylinder(0.04, 1.0, (2.7, 0.78, 0.5))


def cluttered_scene(n: int, seed: int | None = None) -> tuple:
    """``n`` obstacles: :data:`TIAGO_TABLE`'s table and shelf, then boxes, cylinders and spheres
    scattered 1.5–4 m to either side of the x axis (the paths of the package's scenarios) — for
    measuring what many obstacles cost (the benchmarks) with the near ones the table's."""
    rng = np.random.default_rng(n if seed is None else seed)
    out: list = list(TIAGO_TABLE)
    while len(out) < n:
        x, y = rng.uniform(-2.0, 4.0), rng.choice([-1.0, 1.0]) * rng.uniform(1.5, 4.0)
        kind = len(out) % 3
        if kind == 0:
            out.append(Box((0.3, 0.3, 1.0), (x, y, 0.5)))
        elif kind == 1:
            out.append(Cylinder(0.15, 1.2, (x, y, 0.6)))
        else:
            out.append(Sphere(0.2, (x, y, 0.8)))
    return tuple(out[:n])


def tiago_table_scenario(weighting: str = "inertia", **overrides: Any) -> Scenario:
    """TIAGo reaching over a table to three waypoints, under every limit (module docstring).

    Args:
        weighting: The weighting of eq. 13.
        **overrides: Any flat name, as for :func:`~mobman_pin.sim.presets.tiago_scenario`.
    """
    t = TIAGO_TABLE_WAYPOINTS.t
    base = {"limits": "qp", "obstacles": TIAGO_TABLE, "duration": float(t[-1]) + 1.5}
    return tiago_scenario(weighting, trajectory=TIAGO_TABLE_WAYPOINTS, **{**base, **overrides})


def paper_obstacle_scenario(weighting: str = "inertia", **overrides: Any) -> Scenario:
    """The paper's robot and task with a pillar on the hand's path (module docstring).

    Args:
        weighting: The weighting of eq. 13.
        **overrides: Any flat name, as for :func:`~mobman_pin.sim.presets.paper_scenario`.
    """
    return paper_scenario(weighting, **{"limits": "qp", "obstacles": (PAPER_PILLAR,), **overrides})
