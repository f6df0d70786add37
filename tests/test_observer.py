"""Loads the controller does not know (issue 22): the plant's model off by a payload or a mass
factor, the disturbance observer that finds them, and the perturbations of a real robot (joint
friction, encoder noise, a measurement delay)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import mobman_pin as mp
from mobman_pin import ConfigError, SimulationError
from mobman_pin.control.limits import LimiterInput
from mobman_pin.control.observer import DisturbanceObserver
from mobman_pin.control.task_space import LawTerms
from mobman_pin.sim.assembly import plant_robot
from mobman_pin.sim.perturbations import STICTION_BAND, PerturbedPlant
from mobman_pin.sim.plant import IdealPlant

H = 3


def _step(t, dz, M, CG=None):
    z = np.zeros(H)
    terms = LawTerms(np.zeros((H, 2)), np.zeros((H, H)), z.copy())
    return LimiterInput(t, np.zeros(5), dz, z.copy(), terms, z[:2], z[:2], z, M, np.linalg.inv(M),
                        z.copy() if CG is None else CG, np.zeros((2, H)), z[:2])  # fmt: skip


def test_a_constant_disturbance_is_found_with_the_observers_time_constant():
    """Closed form: under a constant ``d``, a constant torque and a constant model the measured
    change of ``ż`` is ``dt M⁻¹ (τ − CG + d)`` exactly, so ``d̂_k = d (1 − e^{−K_O k dt})``."""
    K, dt = 40.0, 1e-3
    M = np.array([[2.0, 0.3, 0.0], [0.3, 1.0, 0.1], [0.0, 0.1, 0.5]])
    CG, tau, d = np.array([0.4, -0.2, 0.1]), np.array([1.0, 0.5, -0.3]), np.array([0.7, -1.1, 0.25])
    obs = DisturbanceObserver(K)
    state, dz = obs.initial_state(H), np.zeros(H)
    for k in range(200):
        t = k * dt
        step = _step(t, dz, M, CG)
        state = obs.update(state, step)
        assert obs.update(state, step) is state  # a second look changes nothing
        assert np.allclose(state.d, d * (1.0 - math.exp(-K * t)), rtol=0, atol=1e-12)
        comp = obs.compensate(step, state.d)
        assert np.array_equal(comp.CG, CG - state.d) and np.array_equal(comp.terms.b, -state.d)
        state = obs.remember(state, tau)
        dz = dz + dt * np.linalg.solve(M, tau - CG + d)  # the plant, with the disturbance


def test_the_trapezoid_sees_no_disturbance_where_the_model_changes_linearly():
    """With M and C + G linear in time and the exact motion, the trapezoidal rule is exact: the
    estimate stays 0 (a rectangle rule would see ½ dt · d(C + G)/dt)."""
    obs, dt = DisturbanceObserver(50.0), 1e-3
    state, dz, tau = obs.initial_state(H), np.zeros(H), np.array([1.0, -0.5, 0.2])
    CG0, CG1 = np.array([0.3, 0.1, -0.2]), np.array([50.0, -20.0, 8.0])  # fast-changing bias [N·m/s]
    M = 1.5 * np.eye(H)
    for k in range(50):
        t = k * dt
        state = obs.remember(obs.update(state, _step(t, dz, M, CG0 + CG1 * t)), tau)
        # exact: M Δż = ∫ (τ − CG(t)) dt = dt (τ − CG0 − CG1 (t + dt/2))
        dz = dz + dt * np.linalg.solve(M, tau - CG0 - CG1 * (t + 0.5 * dt))
        assert np.abs(state.d).max() < 1e-11


def test_the_observer_rejects_an_unknown_payload_on_the_arm():
    """An unknown 2 kg in TIAGo's hand, 2 s: without the observer the hand falls away; with it
    the hand stays on its path, and the estimate is the payload's weight on the arm."""
    sc = mp.tiago_scenario("inertia", duration=2.0, plant_payload=2.0)  # qp: the slow test below
    with_obs = mp.simulate(sc)
    err = lambda r: np.linalg.norm(r.ee_error[r.t >= 1.5], axis=1).max()  # noqa: E731
    try:
        lost = err(mp.simulate(sc.replace(disturbance_observer=None)))
    except SimulationError:  # without limits the arm's torques run away (0.74 s here)
        lost = math.inf
    assert err(with_obs) < 0.005 < 0.05 < lost
    assert with_obs.torque_ratio.max() <= 1.0  # within the URDF's limits, with no limiter
    # the payload's gravity on the arm, J_eeᵀ (0, 0, −m g), is what the observer converged to
    told, carried = mp.load_tiago(), plant_robot(sc)
    q, dz = with_obs.q[-1], with_obs.dz[-1]
    gravity = carried.mass_and_bias(q, 0 * dz)[1] - told.mass_and_bias(q, 0 * dz)[1]
    d = with_obs.diagnostics["disturbance"][-1]
    assert np.linalg.norm(-d[2:] - gravity[2:]) < 0.05 * np.linalg.norm(gravity[2:])


def test_on_an_exact_model_the_observer_changes_nothing_measurable():
    sc = mp.tiago_scenario("inertia", duration=1.0)
    a, b = mp.simulate(sc), mp.simulate(sc.replace(disturbance_observer=None))
    assert np.abs(a.ee - b.ee).max() < 1e-4  # 0.1 mm
    assert np.abs(a.diagnostics["disturbance"]).max() < 1e-4  # N·m (measured 2e-6 over 10 s)


@pytest.mark.slow
def test_tiago_carries_an_unknown_2kg_within_its_limits():
    """Issue 22's criterion: 10 s, 2 kg the controller is not told, the hand within 5 mm over the
    last second, every torque within its limit."""
    r = mp.simulate(mp.tiago_scenario("inertia", duration=10.0, limits="qp", plant_payload=2.0))
    assert np.linalg.norm(r.ee_error[r.t >= 9.0], axis=1).max() < 0.005
    assert r.torque_ratio.max() <= 1 + 1e-9


def test_the_fast_engine_runs_the_observer_and_the_plants_own_model_as_the_reference():
    sc = mp.tiago_scenario("inertia", duration=0.3, limits="qp", plant_payload=1.0, plant_mass_scale=1.1)
    fast, ref = mp.simulate(sc, engine="fast"), mp.simulate(sc, engine="reference")
    assert fast.engine != "reference"
    assert np.abs(fast.q - ref.q).max() < 1e-9
    np.testing.assert_allclose(fast.diagnostics["disturbance"], ref.diagnostics["disturbance"], atol=1e-8)


def test_the_plants_model_is_the_scaled_robot_with_what_it_carries(paper_robot):
    """``plant_mass_scale`` multiplies M and C + G of the unloaded robot (closed form: every
    dynamic parameter scales); ``plant_payload`` is the registry robot with that payload."""
    sc = mp.paper_scenario("inertia", plant_mass_scale=1.2)
    rng = np.random.default_rng(3)
    q, dz = rng.normal(size=paper_robot.nq), rng.normal(size=paper_robot.h)
    M0, CG0 = paper_robot.mass_and_bias(q, dz)
    M1, CG1 = plant_robot(sc).mass_and_bias(q, dz)
    np.testing.assert_allclose(M1, 1.2 * M0, rtol=1e-13)
    np.testing.assert_allclose(CG1, 1.2 * CG0, rtol=1e-13, atol=1e-15)
    told = mp.paper_scenario("inertia", payload=1.0, plant_payload=3.0)
    want = mp.load_robot("paper", payload=3.0).mass_and_bias(q, dz)[0]
    np.testing.assert_allclose(plant_robot(told).mass_and_bias(q, dz)[0], want, rtol=1e-14)
    assert plant_robot(mp.paper_scenario(payload=1.0)) is mp.load_robot("paper", payload=1.0)  # no copy
    run = mp.simulate(mp.paper_scenario("inertia", duration=0.2, plant_payload=4.0))
    assert run.scenario.plant.payload == 4.0 and run.scenario.robot.payload == 0.0  # both recorded


def test_a_plant_given_in_code_refuses_the_scenarios_model_error(paper_robot):
    sc = mp.paper_scenario(duration=0.1, plant_payload=1.0)
    with pytest.raises(ConfigError, match="a plant given to simulate"):
        mp.simulate(sc, plant=IdealPlant(paper_robot))
    with pytest.raises(ConfigError, match="can only carry more"):
        plant_robot(mp.paper_scenario(payload=2.0, plant_payload=1.0), robot=paper_robot.with_payload(2.0))


def test_the_mujoco_plant_carries_the_plants_payload():
    pytest.importorskip("mujoco")
    from mobman_pin.sim.mujoco_plant import MujocoPlant

    light = MujocoPlant(mp.load_robot("paper"))
    heavy = MujocoPlant(plant_robot(mp.paper_scenario(plant="mujoco", plant_payload=1.5)))
    assert heavy.model.body_mass.sum() - light.model.body_mass.sum() == pytest.approx(1.5, abs=1e-12)


class _Recording(IdealPlant):
    def __init__(self, robot):
        super().__init__(robot)
        self.torques = []

    def step(self, tau, dt):
        self.torques.append(np.array(tau))
        super().step(tau, dt)


def test_friction_noise_and_delay_sit_between_the_controller_and_the_plant(paper_robot):
    cfg = mp.paper_scenario(
        plant_viscous_friction=0.5, plant_coulomb_friction=0.2, encoder_noise_dz=0.01, measurement_delay=2
    ).plant
    inner = _Recording(paper_robot)
    plant = PerturbedPlant(inner, cfg)
    q0, dz0 = mp.initial_state(mp.paper_scenario(), paper_robot)
    plant.reset(q0, dz0 + np.array([1.0, -2.0, 0.0, 1e-4]))
    truth, seen = [], []
    for _ in range(6):
        truth.append(plant.true_state()[1])
        seen.append(plant.state()[1])
        plant.step(np.ones(paper_robot.h), 1e-3)
    # the plant got τ − b ż − c sgn(ż) (sgn smoothed below STICTION_BAND)
    dz = truth[0]
    sgn = dz / np.maximum(np.abs(dz), STICTION_BAND)
    np.testing.assert_allclose(inner.torques[0], 1.0 - 0.5 * dz - 0.2 * sgn, rtol=1e-15)
    assert abs(sgn[2]) == 0.0 and 0 < sgn[3] < 1  # at rest: no push; in the band: part of it
    # the controller sees the state of two periods before, with noise of the asked size
    for k in range(2, 6):
        assert 0 < np.abs(seen[k] - truth[k - 2]).max() < 0.05
    noise = []
    plant.reset(q0, dz0)
    for _ in range(400):
        plant.step(np.zeros(paper_robot.h), 1e-3)
        noise.append(plant.state()[1] - inner.state()[1])
    assert np.std(np.array(noise[10:])[:, 2:]) == pytest.approx(0.01, rel=0.15)  # (arm at rest-ish)


def test_noise_is_repeatable_and_the_recorded_motion_is_the_true_one():
    sc = mp.paper_scenario("inertia", duration=0.2, encoder_noise_q=1e-3, encoder_noise_dz=1e-2)
    a, b = mp.simulate(sc), mp.simulate(sc)
    assert np.array_equal(a.q, b.q)
    c = mp.simulate(sc.replace(noise_seed=1))
    assert not np.array_equal(a.q, c.q)
    # the recorded hand is the true hand of the recorded (true) state
    robot = mp.load_robot("paper")
    x_ee = robot.control_terms(a.q[-1], a.dz[-1], 2).x_ee
    np.testing.assert_allclose(a.ee[-1], x_ee, rtol=0, atol=1e-15)


def test_the_robustness_study_puts_every_perturbation_under_every_controller_on_both_robots():
    from collections import Counter

    from mobman_pin.studies.robustness import (
        ROBUSTNESS_CASES,
        ROBUSTNESS_CONTROLLERS,
        robustness_case,
        robustness_controller,
        robustness_study,
    )

    runs = robustness_study(2.0)
    flat = [s.to_dict() for s in runs]
    cases = Counter((f["robot"], robustness_case(f), robustness_controller(f)) for f in flat)
    assert set(cases.values()) == {1} and len(cases) == 2 * len(ROBUSTNESS_CASES) * len(
        ROBUSTNESS_CONTROLLERS
    )
    assert {c for _, _, c in cases} == set(ROBUSTNESS_CONTROLLERS)
    assert {c for _, c, _ in cases} == set(ROBUSTNESS_CASES)
    assert all(s.limits.mechanism is not None and s.duration == 2.0 for s in runs)


def test_the_robustness_summary_says_what_each_controller_tolerates():
    import pandas as pd

    from mobman_pin.studies.robustness import robustness_summary

    base = mp.paper_scenario().to_dict()
    rows = [
        {**base, "robot": "paper", "disturbance_observer": None, "plant_payload": 2.0, "status": "ok",
         "error_type": "", "ee_max_error_last_1s": 0.3, "max_torque_ratio": 1.0},
        {**base, "robot": "paper", "disturbance_observer": 50.0, "plant_payload": 2.0, "status": "ok",
         "error_type": "", "ee_max_error_last_1s": 0.001, "max_torque_ratio": 0.9},
        {**base, "robot": "paper", "disturbance_observer": 50.0, "measurement_delay": 1, "status": "error",
         "error_type": "SimulationError", "ee_max_error_last_1s": math.nan, "max_torque_ratio": math.nan},
    ]  # fmt: skip
    text = robustness_summary(pd.DataFrame(rows))
    assert "| paper | payload 2 kg | 300 mm, 1.000 — off its path | 1 mm, 0.900 — tolerates |" in text
    assert "| paper | delay of one period | — | did not finish (SimulationError) |" in text


@pytest.mark.slow
def test_the_robustness_study_runs_from_the_cli(tmp_path):
    from mobman_pin.cli import main

    assert main(["sweep", "robustness", "--duration", "0.2", "--out", str(tmp_path), "--quiet"]) == 0
    assert (tmp_path / "robustness.png").stat().st_size > 10_000
    assert "| tiago | payload 2 kg |" in (tmp_path / "robustness.md").read_text()
