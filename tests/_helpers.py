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


def count_loop_calls(monkeypatch) -> dict[str, int]:
    """Count the compiled limited loop's calls and the steps it deferred to Python (the dict is
    updated as the loop runs)."""
    from mobman_pin.sim.engine import limited_loop

    seen = {"calls": 0, "deferred": 0}
    run = limited_loop.LimitedRoll.run

    def counted(self, x, obs, steps, plant_last):
        out = run(self, x, obs, steps, plant_last)
        seen["calls"] += 1
        seen["deferred"] += out[1] is limited_loop.RollStatus.DEFER
        return out

    monkeypatch.setattr(limited_loop.LimitedRoll, "run", counted)
    return seen


def defer_every_300(monkeypatch) -> None:
    """Make the compiled limited loop defer every 300th step to Python (as it does when a QP
    fails)."""
    from mobman_pin.sim.engine import limited_loop

    run = limited_loop.LimitedRoll.run

    def every_300(self, x, obs, steps, plant_last):
        cut = min(steps, 300)
        rows, status, clipped = run(self, x, obs, cut, plant_last or cut < steps)
        done = status is limited_loop.RollStatus.DONE and cut < steps
        return rows, limited_loop.RollStatus.DEFER if done else status, clipped

    monkeypatch.setattr(limited_loop.LimitedRoll, "run", every_300)


def compiled_agrees(scenario, dq=1e-9, dtau=1e-8, de=1e-8):
    """Run ``scenario`` on the compiled engine and the reference: the same motion (to ``dq``),
    torques (to ``dtau`` relative), limits active, diagnostics' names, qp diagnostics and task
    error (to ``de``). Returns both results."""
    import mobman_pin as mp

    got = mp.simulate(scenario, engine="compiled")
    ref = mp.simulate(scenario, engine="reference")
    assert got.engine == "compiled"
    np.testing.assert_allclose(got.q, ref.q, rtol=0, atol=dq)
    np.testing.assert_allclose(got.tau, ref.tau, rtol=0, atol=dtau * max(1.0, np.abs(ref.tau).max()))
    np.testing.assert_array_equal(got.limit_active, ref.limit_active)
    assert set(got.diagnostics) == set(ref.diagnostics)
    for key in {"limit_relaxed", "limit_rows_active"} & set(ref.diagnostics):
        np.testing.assert_array_equal(got.diagnostics[key], ref.diagnostics[key])
    np.testing.assert_allclose(got.task_error, ref.task_error, rtol=0, atol=de)
    return got, ref
