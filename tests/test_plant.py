"""The Plant protocol and the composition root: any plant, any part, the same recording.

The key check: a plant written outside the package — RK4 on the independent sympy Lagrangian
model of ``tests/reference_model.py``, no Pinocchio — gives the same run as the ideal plant, to
rounding.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import mobman_pin as mp
from mobman_pin import ConfigError, SimulationResult

from reference_model import reference_model


class LagrangePlant:
    """RK4 on the reference model's reduced dynamics (sympy, world-frame Lagrange), in the package's
    coordinates; ``substeps`` RK4 steps per control period."""

    def __init__(self, substeps: int = 1) -> None:
        self.ref, self.substeps, self.steps = reference_model(), substeps, 0

    def reset(self, q, dz):
        self.q, self.dz = np.array(q, float), np.array(dz, float)

    def step(self, tau, dt):
        f, h = self.ref.state_derivative, dt / self.substeps
        q, dz = self.q, self.dz
        for _ in range(self.substeps):
            k1q, k1z = f(q, dz, tau)
            k2q, k2z = f(q + 0.5 * h * k1q, dz + 0.5 * h * k1z, tau)
            k3q, k3z = f(q + 0.5 * h * k2q, dz + 0.5 * h * k2z, tau)
            k4q, k4z = f(q + h * k3q, dz + h * k3z, tau)
            q = q + h / 6 * (k1q + 2 * (k2q + k3q) + k4q)
            dz = dz + h / 6 * (k1z + 2 * (k2z + k3z) + k4z)
        self.q, self.dz = q, dz
        self.steps += 1

    def state(self):
        return self.q, self.dz

    def diagnostics(self):
        return {"steps": self.steps, "speed": float(np.abs(self.dz).max())}


@pytest.mark.parametrize(
    "weighting, law",
    [pytest.param("inertia", "eq17", marks=pytest.mark.slow), ("torque", "acceleration")],  # 8.6 s, 3.4 s
)
def test_an_outside_plant_on_an_independent_model_gives_the_same_run(weighting, law):
    sc = mp.paper_scenario(weighting, control_law=law, duration=2.0)
    ideal = mp.simulate(sc)
    mine = mp.simulate(sc, plant=LagrangePlant())
    dq, dtau = np.abs(mine.q - ideal.q).max(), np.abs(mine.tau - ideal.tau).max()
    assert dq <= 1e-11 and dtau <= 1e-9, (dq, dtau)
    assert mine.metrics()["ee_rms_error"] == pytest.approx(ideal.metrics()["ee_rms_error"], rel=1e-10)
    # The same recording for any plant, and the plant's diagnostics over time.
    assert mine.q.shape == ideal.q.shape and mine.ee.shape == ideal.ee.shape
    np.testing.assert_array_equal(mine.diagnostics["steps"], np.arange(sc.n_steps + 1))
    assert mine.diagnostics["speed"].shape == (sc.n_steps + 1,)


def test_a_plant_integrator_converges_to_the_ideal_run():
    """RK4 with 4 substeps moves the run by the integrator's error, which shrinks as h⁴."""
    sc = mp.paper_scenario("inertia", duration=1.0)
    ideal = mp.simulate(sc)
    fine = mp.simulate(sc, plant=LagrangePlant(substeps=4))
    ideal4 = mp.simulate(sc.replace(plant_substeps=4))
    assert np.abs(fine.q - ideal4.q).max() <= 1e-11
    assert 1e-13 < np.abs(fine.q - ideal.q).max() < 1e-6


def test_diagnostics_survive_save_and_load(tmp_path):
    sc = mp.paper_scenario(duration=0.05)
    run = mp.simulate(sc, plant=LagrangePlant())
    back = SimulationResult.load(run.save(tmp_path / "r.npz"))
    np.testing.assert_array_equal(back.diagnostics["steps"], run.diagnostics["steps"])


def test_a_plant_without_the_protocol_is_refused():
    class Half:
        def reset(self, q, dz):
            pass

    with pytest.raises(ConfigError, match="lacks step, state"):
        mp.simulate(mp.paper_scenario(duration=0.01), plant=Half())
    assert isinstance(LagrangePlant(), mp.Plant) and not isinstance(Half(), mp.Plant)


class PD:
    def __init__(self, kp, kd):
        self.kp, self.kd, self.resets = kp, kd, 0

    def feedback(self, e, de):
        return self.kp * e + self.kd * de

    def reset(self):
        self.resets += 1


def test_build_controller_takes_a_part_of_the_user():
    sc = mp.paper_scenario("inertia", duration=1.0)
    pd = PD(272.0, 109.0)
    c = mp.build_controller(sc, task_controller=pd)
    assert c.task_controller is pd and c.parts["law"].weighting == "inertia"
    run = mp.simulate(sc, controller=c)
    assert pd.resets == 1  # simulate resets the parts before the run
    # u_T is exactly ẍ_d + PD(e, ė): check it against the recording.
    ref = sc.trajectory.task(run.t)
    de = ref.dx[5] - run.resolve_robot().dynamics(run.q[5], run.dz[5]).J @ run.dz[5]
    np.testing.assert_allclose(run.u_T[5], ref.ddx[5] + 272.0 * run.ee_error[5] + 109.0 * de, rtol=1e-12)
    assert run.metrics()["ee_final_error"] < 0.2 * np.linalg.norm(run.ee_error[0])  # it tracks
    with pytest.raises(ConfigError, match="unknown controller part"):
        mp.build_controller(sc, task=pd)


def test_no_limiter_part_switches_the_limits_off():
    sc = mp.paper_scenario("inertia", duration=0.2, limits="qp")
    limited = mp.simulate(sc)
    free = mp.simulate(sc, controller=mp.build_controller(sc, limiter=None))
    assert limited.metrics()["max_torque_ratio"] <= 1 + 1e-9 < free.metrics()["max_torque_ratio"]
    np.testing.assert_array_equal(free.tau, mp.simulate(sc.replace(limits=None)).tau)


def test_results_record_their_robot(tmp_path):
    tiago = mp.load_robot("tiago")
    run = mp.simulate(mp.paper_scenario(duration=0.05), robot=mp.planar_chain_robot(3))
    assert run.robot_source.describe() == "planar_chain" and run.q.shape[1] == 8
    back = SimulationResult.load(run.save(tmp_path / "r.npz"))
    assert back.robot is None and back.resolve_robot().n_arm == 3  # rebuilt from its source
    heavy = mp.simulate(mp.paper_scenario(duration=0.05, payload=2.0))
    assert heavy.robot_source.payload == 2.0
    assert SimulationResult.load(heavy.save(tmp_path / "h.npz")).resolve_robot().source.payload == 2.0
    driven = mp.simulate(mp.paper_scenario(duration=0.05, wheel_armature=0.01))
    back = SimulationResult.load(driven.save(tmp_path / "d.npz")).resolve_robot()
    assert back.wheel_armature == 0.01 and back.source.describe() == "paper + wheel armature 0.01 kg·m²"
    M0 = mp.load_robot("paper").mass_and_bias(driven.q[-1], driven.dz[-1])[0]
    np.testing.assert_allclose(
        back.mass_and_bias(driven.q[-1], driven.dz[-1])[0] - M0, np.diag([0.01, 0.01, 0, 0]), atol=1e-15
    )
    assert not np.array_equal(driven.q[-1], mp.simulate(mp.paper_scenario(duration=0.05)).q[-1])
    custom = mp.MobileManipulator(
        tiago.model, right_wheel=tiago.right_wheel, left_wheel=tiago.left_wheel, ee_frame=tiago.ee_frame
    )
    run = mp.simulate(mp.paper_scenario(duration=0.01, robot="tiago"), robot=custom)
    assert run.robot_source is None and run.resolve_robot() is custom
    with pytest.raises(ConfigError, match="built in code"):
        SimulationResult.load(run.save(tmp_path / "c.npz")).resolve_robot()


def test_initial_state_and_torque_limits_are_public():
    sc = mp.paper_scenario(tau_limits=(1.0, 2.0, 3.0, 4.0), initial_pose=(1.0, 2.0, 0.5))
    q, dz = mp.initial_state(sc)
    assert not dz.any()
    np.testing.assert_array_equal(q, [1.0, 2.0, 0.5, 0, 0, math.pi / 4, -math.pi / 2])
    np.testing.assert_array_equal(mp.torque_limits(sc), [1.0, 2.0, 3.0, 4.0])
    np.testing.assert_array_equal(mp.torque_limits(mp.paper_scenario(tau_limits=7)), [7.0] * 4)
    assert len(mp.initial_state(mp.paper_scenario(robot="tiago"))[0]) == 12
    with pytest.raises(ConfigError, match="tau_limits must be one number or 9"):
        mp.torque_limits(mp.paper_scenario(robot="tiago", tau_limits=(1.0, 2.0)))


def test_the_ideal_plant_uses_the_controllers_prediction_bit_for_bit():
    """``step_predicted`` with the controller's z̈ is exactly ``step`` (which computes it itself)."""
    sc = mp.paper_scenario("torque", duration=0.1)
    c = mp.build_controller(sc)
    q, dz = mp.initial_state(sc)
    a, b = mp.IdealPlant(c.robot), mp.IdealPlant(c.robot)
    a.reset(q, dz)
    b.reset(q, dz)
    for k in range(50):
        out = c.step(k * 1e-3, *a.state())
        a.step(out.tau, 1e-3)
        b.step_predicted(out.tau, 1e-3, out.ddz)
        np.testing.assert_array_equal(a.state()[0], b.state()[0])
        np.testing.assert_array_equal(a.state()[1], b.state()[1])
