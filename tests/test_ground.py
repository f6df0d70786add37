"""Ground forces of the ideal model, and traction limits that hold.

Checked against: Pinocchio's KKT multipliers of the rolling constraints (tangential forces), the
weight (Σ normal forces = m g for any planar motion), a hand-derived static load split, and
MuJoCo's measured contact forces at rest (tests/test_mujoco.py).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import mobman_pin as mp
from mobman_pin import ConfigError, InfeasibleError
from mobman_pin.model.ground import GroundModel, support_points

from _helpers import random_state


@pytest.fixture(scope="module", params=["paper", "tiago", "chain"])
def robot(request):
    if request.param == "chain":
        return mp.planar_chain_robot(4)
    return mp.load_robot(request.param)


def test_supports_come_from_the_collision_model():
    np.testing.assert_allclose(support_points(mp.load_robot("paper")), [[0.2, 0.0]])  # not the tip-stop
    tiago = support_points(mp.load_robot("tiago"))
    assert tiago.shape == (4, 2) and np.all(np.abs(tiago[:, 1]) > 0.1)  # four casters


def test_tangential_forces_are_the_kkt_multipliers(robot):
    """λ of ``H a + nle = τ + A_pinᵀ λ``: rows no-side-slip (the total lateral force), right and
    left rolling (the longitudinal forces)."""
    g = GroundModel(robot)
    m = robot.model
    d = m.createData()
    rng = np.random.default_rng(3)
    for _ in range(10):
        q, dz = random_state(robot, rng)
        tau = 5.0 * rng.normal(size=robot.h)
        f = g.forces(q, dz, tau)
        tp = np.zeros(m.nv)
        tp[[m.joints[m.getJointId(n)].idx_v for n in robot.coordinate_names[3:]]] = tau
        pin.forwardDynamics(m, d, robot.to_pinocchio(q), robot.S_pin @ dz, tp, robot.A_pin, np.zeros(3))
        lam = d.lambda_c
        np.testing.assert_allclose(f.wheels[:, 0], lam[1:], rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(f.wheels[:, 1].sum(), lam[0], rtol=1e-9, atol=1e-9)


def test_normal_forces_carry_the_weight_and_share_the_lateral_force(robot):
    """Σ N = m (g + c̈_z), with the COM's acceleration from Pinocchio's kinematic COM pass (zero for
    the planar arms, not for TIAGo's)."""
    g = GroundModel(robot)
    m = robot.model
    data = m.createData()
    rng = np.random.default_rng(4)
    for _ in range(10):
        q, dz = random_state(robot, rng)
        tau = 3.0 * rng.normal(size=robot.h)
        f = g.forces(q, dz, tau)
        ddz = robot.forward_dynamics(q, dz, tau)
        pin.centerOfMass(m, data, robot.to_pinocchio(q), robot.S_pin @ dz, robot.S_pin @ ddz)
        expected = g.mass * (9.81 + data.acom[0][2])
        assert f.wheels[:, 2].sum() + f.supports.sum() == pytest.approx(expected, rel=1e-10)
        ratio = f.wheels[:, 1] / f.wheels[:, 2]
        assert ratio[0] == pytest.approx(ratio[1], rel=1e-9)  # lateral force ∝ normal load


def test_static_loads_of_the_paper_robot_by_hand():
    """At rest the caster and the wheels carry the weight about the COM: moments about the axle and
    about the platform's centre line, from the centre of mass alone."""
    robot = mp.load_robot("paper")
    q, _ = mp.initial_state(mp.paper_scenario())
    data = robot.model.createData()
    c = pin.centerOfMass(robot.model, data, robot.to_pinocchio(q))
    phi = q[2]
    cx = np.cos(phi) * c[0] + np.sin(phi) * c[1]  # COM in the platform frame
    cy = -np.sin(phi) * c[0] + np.cos(phi) * c[1]
    W = GroundModel(robot).mass * 9.81
    b, xc = 0.182, 0.20
    n_caster = W * cx / xc  # moments about the axle
    rest = W - n_caster
    n_left = 0.5 * rest + W * cy / (2 * b)  # moments about the centre line (the caster is on it)
    n_right = rest - n_left
    got = GroundModel(robot).static_loads(q)
    np.testing.assert_allclose(got, [n_right, n_left, n_caster], rtol=1e-12)
    np.testing.assert_allclose(got, [52.02, 87.66, 68.27], atol=0.01)  # the numbers the docs quote


def test_the_affine_map_is_the_force_of_any_torque(robot):
    g = GroundModel(robot)
    rng = np.random.default_rng(5)
    q, dz = random_state(robot, rng)
    M, CG = robot.mass_and_bias(q, dz)
    f0, G = g.affine(q, dz, M, CG)
    for _ in range(5):
        tau = 10.0 * rng.normal(size=robot.h)
        direct = g.forces(q, dz, tau)
        via = g.forces_of(f0 + G @ tau)
        np.testing.assert_allclose(via.wheels, direct.wheels, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(via.supports, direct.supports, rtol=1e-9, atol=1e-9)


def test_results_carry_ground_forces_and_the_friction_they_need():
    r = mp.simulate(mp.paper_scenario("inertia", duration=0.3))
    assert r.ground_forces.shape == (r.t.size, 2, 3)
    fr = r.friction_required
    g = r.ground_forces
    k = 7
    assert fr[k] == pytest.approx(max(np.hypot(*g[k, w, :2]) / g[k, w, 2] for w in (0, 1)), rel=1e-12)
    # The paper's first milliseconds ask the floor for a friction coefficient far above 1.
    assert r.metrics()["peak_friction_required"] == pytest.approx(fr.max()) and fr.max() > 5.0


@pytest.mark.parametrize(
    "weighting, law", [("inertia", "acceleration"), ("identity", "eq17"), ("torque", "acceleration")]
)
def test_traction_limits_hold_on_the_ideal_plant(weighting, law):
    mu = 0.8
    sc = mp.paper_scenario(weighting, control_law=law, limits="qp", traction_limit=mu, duration=2.0)
    r = mp.simulate(sc)
    assert r.friction_required.max() <= mu * (1 + 1e-6)
    assert r.torque_ratio.max() <= 1 + 1e-6
    weight = GroundModel(r.resolve_robot()).mass * 9.81
    n_min = sc.limits.traction_min_load * weight / 3
    assert r.ground_forces[..., 2].min() >= n_min * (1 - 1e-6)
    free = mp.simulate(sc.replace(traction_limit=None))
    assert free.friction_required.max() > 5 * mu  # the limits did act


@pytest.mark.slow
@pytest.mark.parametrize("weighting", ["identity", "inertia", "paper", "torque"])
@pytest.mark.parametrize("law", ["eq17", "acceleration"])
def test_traction_limits_hold_over_the_full_run(weighting, law):
    """Where the rows are feasible the limits hold at every step; where they are not (the torque
    weighting's null-space drift with the acceleration-resolved law, from 5.84 s) they give way by
    priority and the run goes on: the torque box always holds, the friction bound on every step
    that was not relaxed."""
    sc = mp.paper_scenario(weighting, control_law=law, limits="qp", traction_limit=0.8)
    r = mp.simulate(sc)
    relaxed = r.diagnostics["limit_relaxed"] > 0
    assert r.torque_ratio.max() <= 1 + 1e-6
    assert np.all(r.friction_required[~relaxed] <= 0.8 * (1 + 1e-6))
    if (weighting, law) != ("torque", "acceleration"):
        assert not relaxed.any()


def test_traction_limits_need_the_qp_mechanism():
    with pytest.raises(ConfigError, match=r"traction_limit needs the qp mechanism .* got limits='scale'"):
        mp.paper_scenario(limits="scale", traction_limit=0.8)
    with pytest.raises(ConfigError, match=r"traction_limit needs the qp mechanism .* got limits=None"):
        mp.paper_scenario(traction_limit=0.8)
    with pytest.raises(ConfigError, match="traction_min_load must be a fraction"):
        mp.paper_scenario(limits="qp", traction_limit=0.8, traction_min_load=1.5)


def test_infeasible_traction_is_explicit():
    """A lift-off margin above the right wheel's static load (52 N; the margin asks 0.9 × 208/3 N):
    ``raise`` says so; ``relax`` (the default) lets the traction rows give way and goes on, with
    the torque box held; ``clip`` drops them."""
    sc = mp.paper_scenario("inertia", limits="qp", traction_limit=0.8, traction_min_load=0.9, duration=0.2)
    with pytest.raises(InfeasibleError, match=r"limits \(joint velocities, traction\) cannot all be met"):
        mp.simulate(sc.replace(limits_fallback="raise"))
    r = mp.simulate(sc)
    assert r.metrics()["relaxed_steps"] > 0 and r.torque_ratio.max() <= 1 + 1e-9
    c = mp.build_controller(sc.replace(limits_fallback="clip"))
    r = mp.simulate(sc.replace(limits_fallback="clip"), controller=c)
    assert c.limiter.traction_fallbacks > 0 and r.torque_ratio.max() <= 1 + 1e-9
