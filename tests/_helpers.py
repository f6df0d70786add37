"""Small helpers shared by the tests (importable as ``_helpers``: tests/ is on sys.path)."""

from __future__ import annotations

import contextlib
import io

import numpy as np


def random_state(robot, rng: np.random.Generator, speed: float = 2.0) -> tuple[np.ndarray, np.ndarray]:
    """A random configuration (angles over a few turns) and feasible velocity [rad/s]."""
    q = np.concatenate([rng.uniform(-2.0, 2.0, 2), rng.uniform(-7.0, 7.0, robot.nq - 2)])
    dz = rng.uniform(-speed, speed, robot.h)
    return q, dz


def run_main(*args: str) -> tuple[int, str]:
    """The command line in this process: ``(exit status, what it wrote to standard error)``.

    As fast as a function call; the tests that need a real process (signals, tracebacks at exit)
    run ``python -m mobman_pin.cli`` instead.
    """
    from mobman_pin.cli import main

    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            code = main(list(args))
        except SystemExit as exc:  # argparse's usage errors
            code = exc.code if isinstance(exc.code, int) else 2
    return code, err.getvalue()
