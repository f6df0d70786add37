"""Behaviour on the default engine, as a user's run meets it.

The rest of the behaviour suite runs on the reference engine (tests/conftest.py), and
tests/test_engine.py holds the fast engine equal to it, combination by combination. Here the
same behaviour is asked of ``simulate()`` without ``engine=``: the compiled step (or CasADi's
VM without a compiler) must track, keep its limits, say when it diverges and hand back what it
ran, and refuse user parts that return the wrong thing.
"""

from __future__ import annotations

import numpy as np
import pytest

import mobman_pin as mp
from mobman_pin.sim.engine import Engine


@pytest.fixture(autouse=True)
def default_engine(monkeypatch):
    """``simulate()`` without ``engine=`` runs the default engine (not the suite's reference)."""
    monkeypatch.delenv("MOBMAN_PIN_ENGINE", raising=False)
    assert mp.sim.engine.default_engine() is Engine.FAST


def test_the_inertia_weighting_tracks():
    r = mp.simulate(mp.paper_scenario("inertia", duration=8.0))
    ee = np.linalg.norm(r.ee_error, axis=1)
    assert ee[-1] < 1e-3 and ee[-1] < 1e-2 * ee[0]
    pl = np.linalg.norm(r.platform_error, axis=1)
    assert pl[-1] < 0.2 * pl[:2000].max()


def test_hard_limits_hold():
    """8 N·m limits bind at the start (the law asks 32.6 N·m of joint 1) and hold at every step."""
    r = mp.simulate(mp.paper_scenario("inertia", duration=1.0, limits="qp", tau_limits=8.0))
    assert r.limit_active.any()
    assert np.abs(r.tau).max() <= 8.0 * (1 + 1e-9)
    assert np.abs(r.tau_unlimited).max() > 8.0


def test_a_diverged_run_says_when_and_hands_back_what_it_ran():
    scenario = mp.paper_scenario(duration=3.0, dt=0.1)  # 10 Hz: the loop is unstable
    with pytest.raises(mp.SimulationError, match=r"at t = (\d+\.\d+) s") as err:
        mp.simulate(scenario)
    partial = err.value.result
    assert partial is not None and partial.t.size >= 2
    assert np.all(np.isfinite(partial.q)) and np.all(np.isfinite(partial.tau))
    t_end = float(err.value.args[0].split("t = ")[1].split(" s")[0])
    assert partial.t[-1] <= t_end + 1e-12
    assert partial.scenario.duration == pytest.approx(partial.t[-1])
    # the reference engine diverges at the same step, with the same partial run while it is
    # moderate (the last steps grow to 1e17: rounding is amplified there)
    with pytest.raises(mp.SimulationError) as ref:
        mp.simulate(scenario, engine="reference")
    assert ref.value.result.t.size == partial.t.size
    calm = np.abs(partial.q).max(axis=1) < 100.0
    assert calm.sum() >= 5
    np.testing.assert_allclose(ref.value.result.q[calm], partial.q[calm], rtol=1e-6, atol=1e-6)


def test_a_partial_result_is_a_result(tmp_path):
    """What a diverged run hands back saves and loads like any result."""
    with pytest.raises(mp.SimulationError) as err:
        mp.simulate(mp.paper_scenario(duration=3.0, dt=0.1))
    path = err.value.result.save(tmp_path / "partial.npz")
    back = mp.SimulationResult.load(path)
    np.testing.assert_array_equal(back.q, err.value.result.q)


class _ArrayLimiter:
    """A limiter that returns the torque alone, not ``(tau, active)``."""

    def limit(self, step):
        return np.clip(step.tau, -5.0, 5.0)


@pytest.mark.quick
def test_a_limiter_that_returns_the_wrong_thing_is_named():
    scenario = mp.paper_scenario(duration=0.01)
    controller = mp.build_controller(scenario, limiter=_ArrayLimiter())
    with pytest.raises(
        mp.ConfigError, match=r"limiter _ArrayLimiter\.limit\(step\) must return \(tau, active\)"
    ):
        mp.simulate(scenario, controller=controller)


def test_a_result_records_the_engine_that_ran_it(tmp_path):
    sc = mp.paper_scenario(duration=0.05)
    fast = mp.simulate(sc)
    assert fast.engine in ("compiled", "vm")
    assert mp.simulate(sc, engine="reference").engine == "reference"
    assert mp.SimulationResult.load(fast.save(tmp_path / "r.npz")).engine == fast.engine
