"""The friction-aware disturbance observer (issue 33, item 6): each joint's Coulomb friction
identified online and compensated in the direction the joint is about to move."""

from __future__ import annotations

import numpy as np
import pytest

import mobman_pin as mp
from mobman_pin import ConfigError
from mobman_pin.control.limits import LimiterInput
from mobman_pin.control.observer import DisturbanceObserver, FrictionObserver
from mobman_pin.control.task_space import LawTerms

MASS, COULOMB, DT = 0.05, 1.0, 1e-3


def _track(observer, seconds: float = 20.0):
    """One joint of inertia MASS with Coulomb friction COULOMB (the plant's shape: linear within
    1e-3 rad/s), integrated here in 10 Euler substeps, tracking 0.3 sin t with a PD law whose
    bias the observer compensates. Returns the tracking errors and the last state."""
    x, v = 0.0, 0.3
    state, z1 = observer.initial_state(1), np.zeros(1)
    terms = LawTerms(np.zeros((1, 1)), np.zeros((1, 1)), np.zeros(1))
    errors = []
    for k in range(int(seconds / DT)):
        t = k * DT
        xd, vd, ad = 0.3 * np.sin(t), 0.3 * np.cos(t), -0.3 * np.sin(t)
        tau = np.array([MASS * (ad + 400.0 * (xd - x) + 40.0 * (vd - v))])
        M, Minv = np.array([[MASS]]), np.array([[1 / MASS]])
        step = LimiterInput(
            t, np.array([0, 0, 0, x]), np.array([v]), tau, terms, z1, z1, z1, M, Minv, z1, M, z1
        )
        state = observer.update(state, step)
        applied = observer.compensate(step, state.d).tau
        state = observer.remember(state, applied)
        for _ in range(10):
            v += DT / 10 * (applied[0] - COULOMB * v / max(abs(v), 1e-3)) / MASS
            x += DT / 10 * v
        errors.append(abs(xd - x))
    return np.array(errors), state


def test_it_finds_a_joints_coulomb_friction_and_the_joint_no_longer_lags():
    """ĉ within 5 % of the plant's 1 N·m after 20 s (about six reversals); the joint's largest
    error over the last 10 s 10× below the plain observer's at the same bandwidth."""
    plain, _ = _track(DisturbanceObserver(50.0))
    errors, state = _track(FrictionObserver(50.0, 50.0, max_coulomb=2.0))
    assert state.friction[1][0] == pytest.approx(-COULOMB, rel=0.05)
    assert errors[-10000:].max() * 10 < plain[-10000:].max()


def test_on_an_exact_model_it_is_the_plain_observer():
    """TIAGo without friction, 1 s under every limit: the hand within 1 nm of the plain
    observer's run, and no friction found."""
    runs = {}
    for kc in (None, 50.0):
        sc = mp.tiago_scenario("inertia", limits="qp", duration=1.0, friction_observer=kc)
        controller = mp.build_controller(sc)
        runs[kc] = mp.simulate(sc, controller=controller), controller
    (plain, _), (friction, ctrl) = runs[None], runs[50.0]
    np.testing.assert_allclose(friction.ee, plain.ee, rtol=0, atol=1e-9)
    assert np.abs(ctrl.observer_state.friction[1]).max() < 1e-3


def test_it_needs_the_disturbance_observer():
    with pytest.raises(ConfigError) as err:
        mp.paper_scenario(friction_observer=50.0)
    assert "friction_observer needs the disturbance observer" in str(err.value) and "\n" not in str(err.value)


@pytest.mark.slow  # TIAGo 20 s on a perturbed plant (the limiter in Python, ~60 s)
def test_someone_elses_tiago_with_friction_within_a_millimetre():
    """Issue 33's plant: 1 N·m Coulomb and 1 N·m·s/rad viscous friction at every joint, every
    inertia × 1.25; the observer at its default 50 1/s with friction found at 50 1/s: the hand
    within 1 mm over the last 2 s of 20, every limit held (the plain observer: 5.0 mm)."""
    sc = mp.tiago_scenario(
        "inertia", limits="qp", friction_observer=50.0, plant_coulomb_friction=1.0,
        plant_viscous_friction=1.0, plant_mass_scale=1.25,
    )  # fmt: skip
    r = mp.simulate(sc)
    e = np.linalg.norm(r.ee_error, axis=1)
    assert e[r.t >= 18.0].max() < 1e-3
    m = r.metrics()
    assert m["max_torque_ratio"] <= 1 + 1e-9 and m["peak_velocity_ratio"] <= 1.0
    assert m["min_self_distance"] > 0.0
