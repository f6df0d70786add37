"""Small helpers shared by the tests (importable as ``_helpers``: tests/ is on sys.path)."""

from __future__ import annotations

import numpy as np


def random_state(robot, rng: np.random.Generator, speed: float = 2.0) -> tuple[np.ndarray, np.ndarray]:
    """A random configuration (angles over a few turns) and feasible velocity [rad/s]."""
    q = np.concatenate([rng.uniform(-2.0, 2.0, 2), rng.uniform(-7.0, 7.0, robot.nq - 2)])
    dz = rng.uniform(-speed, speed, robot.h)
    return q, dz
