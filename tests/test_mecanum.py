"""Holonomic bases on mecanum wheels (issue 21): the constraint layer, TIAGo Pro, the allocation
of the over-actuated base, its ground forces and its runs.

Checked against: the rolling constraints built independently from Pinocchio's joint Jacobians at
each wheel's contact point (not from the wheel-rate map), Pinocchio's KKT dynamics of the full
model under them, energy conservation without torques, statics (weight, moments, each wheel's
torque and its floor force) and Pinocchio's KKT multipliers.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pinocchio as pin
import pytest

import mobman_pin as mp
from mobman_pin import ConfigError, ModelError
from mobman_pin.model.mecanum import MecanumGeometry, MecanumWheel
from mobman_pin.model.mecanum_ground import MecanumGroundModel
from mobman_pin.model.registry import TIAGO_PRO_TABLE_ARM
from mobman_pin.sim.plant import rk4_step
from mobman_pin.sim.presets import TIAGO_PRO_HAND_START


@pytest.fixture(scope="module")
def pro() -> mp.MobileManipulator:
    return mp.load_robot("tiago_pro")


def _random_state(robot, rng, speed=0.5):
    q = np.concatenate(
        [rng.normal(size=3), rng.uniform(-3, 3, robot.n_wheels), rng.uniform(-1, 1, robot.n_arm)]
    )
    return q, speed * rng.normal(size=robot.h)


def _iv(robot) -> list[int]:
    m = robot.model
    return [m.joints[m.getJointId(n)].idx_v for n in robot.actuator_names]


def _contact_rows(robot, q) -> np.ndarray:
    """(n_w, nv): the velocity of each wheel's material point at its contact with the floor, along
    the roller axis — from Pinocchio's joint Jacobians and the contact's geometry only."""
    m = robot.model
    d = m.createData()
    qp = robot.to_pinocchio(q)
    pin.forwardKinematics(m, d, qp)
    pin.computeJointJacobians(m, d, qp)
    phi = q[2]
    rows = []
    for name, wheel in zip(robot.wheel_joints, robot.geometry.wheels, strict=True):
        j = m.getJointId(name)
        oMi = d.oMi[j]
        contact = oMi.translation - np.array([0.0, 0.0, wheel.r])  # below the axle, on the floor
        p = oMi.actInv(contact)  # in the wheel's frame
        J = pin.getJointJacobian(m, d, j, pin.ReferenceFrame.LOCAL)
        skew = np.array([[0, -p[2], p[1]], [p[2], 0, -p[0]], [-p[1], p[0], 0]])
        v_point = oMi.rotation @ (J[:3] - skew @ J[3:])  # world frame
        g = wheel.roller_angle
        a = np.array([-math.sin(g) * math.cos(phi) - math.cos(g) * math.sin(phi),
                      -math.sin(g) * math.sin(phi) + math.cos(g) * math.cos(phi), 0.0])  # fmt: skip
        rows.append(a @ v_point)
    return np.array(rows)


# ---------------------------------------------------------------------------- the constraint layer
def test_wheel_rate_map_is_the_usual_x_arrangement(pro):
    """θ̇ = (v_x ∓ v_y ∓ (l_x + l_y) ω) / r for rollers at ±45° (FL, RR: +45°), with the wheel
    centres read from the URDF model here."""
    m = pro.model
    d = m.createData()
    pin.forwardKinematics(m, d, pin.neutral(m))
    centre = d.oMi[m.getJointId("wheel_front_left_joint")].translation
    lx, ly, r = abs(centre[0]), abs(centre[1]), centre[2]
    expected = np.array([[1, -1, -(lx + ly)], [1, 1, lx + ly], [1, 1, -(lx + ly)], [1, -1, lx + ly]]) / r
    np.testing.assert_allclose(pro.geometry.wheel_rate_map(), expected, rtol=1e-12, atol=1e-12)


def test_feasible_velocities_keep_every_contact_rolling(pro):
    rng = np.random.default_rng(0)
    for _ in range(5):
        q, _ = _random_state(pro, rng)
        C = _contact_rows(pro, q)
        assert np.abs(C @ pro.S_pin).max() < 1e-12  # no slip along any roller axis
        assert np.abs(pro.constraint_matrix(q) @ pro.feasible_velocity_matrix(q)).max() < 1e-12


def test_reduced_dynamics_equal_pinocchios_kkt_under_the_contact_constraints(pro):
    """At rest (no drift term) with any torques: z̈ of the reduced model (CRBA, Sᵀ H S) against
    Pinocchio's constrained forward dynamics of the whole model with the contact rows."""
    rng = np.random.default_rng(1)
    m = pro.model
    d = m.createData()
    for _ in range(5):
        q, _ = _random_state(pro, rng)
        T = rng.normal(size=pro.n_act)
        tau_pin = np.zeros(m.nv)
        tau_pin[_iv(pro)] = T
        C = _contact_rows(pro, q)
        a = pin.forwardDynamics(m, d, pro.to_pinocchio(q), np.zeros(m.nv), tau_pin, C, np.zeros(len(C)))
        ddz = pro.forward_dynamics(q, np.zeros(pro.h), T)
        np.testing.assert_allclose(pro.S_pin @ ddz, a, rtol=1e-10, atol=1e-10 * np.abs(a).max())
        # and at any velocity the KKT path of the plant agrees with CRBA + RNEA
        q, dz = _random_state(pro, rng)
        np.testing.assert_allclose(
            pro.constrained_acceleration(q, dz, T), pro.forward_dynamics(q, dz, T), rtol=1e-10, atol=1e-9
        )


def test_energy_is_conserved_without_torques(pro):
    rng = np.random.default_rng(2)
    q, dz = _random_state(pro, rng, speed=0.3)
    m, d = pro.model, pro.model.createData()

    def energy(q, dz):
        return pro.kinetic_energy(q, dz) + pin.computePotentialEnergy(m, d, pro.to_pinocchio(q))

    e0 = energy(q, dz)
    for _ in range(300):
        q, dz = rk4_step(pro, q, dz, np.zeros(pro.n_act), 1e-3)
    assert abs(energy(q, dz) - e0) < 1e-7 * max(1.0, abs(e0))
    assert pro.kinetic_energy(q, dz) > 1e-3  # it did move


def test_geometry_errors_are_one_line():
    with pytest.raises(ModelError, match="roller_angle"):
        MecanumWheel(0.2, 0.2, 0.07, 0.0)
    omni = [MecanumWheel(x, y, 0.07, math.pi / 2) for x, y in [(0.2, 0.2), (0.2, -0.2), (-0.2, 0.2)]]
    with pytest.raises(ModelError, match="rank < 3"):
        MecanumGeometry(tuple(omni))  # omni wheels all along x: nothing pushes sideways
    model = mp.load_robot("tiago_pro").model
    with pytest.raises(ModelError, match=r"give either right_wheel and left_wheel .* or mecanum_wheels"):
        mp.MobileManipulator(
            model,
            right_wheel="wheel_front_right_joint",
            mecanum_wheels={"wheel_front_left_joint": 0.7},
            ee_frame="arm_right_tool_link",
        )


# ---------------------------------------------------------------------------- TIAGo Pro
def test_tiago_pro_coordinates_and_hand(pro):
    assert (pro.h, pro.nq, pro.n_act, pro.holonomic) == (10, 14, 11, True)
    assert pro.coordinate_names[3:7] == tuple(mp.model.robots.TIAGO_PRO_WHEELS)
    assert pro.velocity_names[:3] == ("v_x", "v_y", "omega")
    np.testing.assert_allclose(pro.tau_limits[:4], 6.0)
    q = np.zeros(pro.nq)
    q[7:] = TIAGO_PRO_TABLE_ARM
    x = pro.dynamics(q, np.zeros(pro.h), 3).x_ee
    np.testing.assert_allclose(x, TIAGO_PRO_HAND_START, atol=1e-4)
    left = mp.load_tiago_pro(arm="left", load_geometry=False)
    assert left.arm_joints[0] == "arm_left_1_joint" and json.loads(left.source.options) == {"arm": "left"}
    with pytest.raises(ModelError, match="arm must be one of"):
        mp.load_tiago_pro(arm="middle", load_geometry=False)


def test_allocation_gives_the_generalized_force(pro):
    rng = np.random.default_rng(4)
    tau = rng.normal(size=pro.h)
    T = pro.allocate(tau)
    np.testing.assert_allclose(pro.generalized_force(T), tau, atol=1e-12)
    W = pro.geometry.wheel_rate_map()
    assert abs(np.linalg.svd(W.T)[2][-1] @ T[:4]) < 1e-12  # no internal force: least norm


def test_the_qp_moves_load_between_wheels_within_the_box(pro):
    """With one wheel's limit below its share of the least-norm allocation, the QP still gives the
    law's generalized force exactly, with that wheel inside its box."""
    sc = mp.tiago_pro_scenario(duration=0.01)
    controller = mp.build_controller(sc)
    q, dz = mp.sim.assembly.initial_state(sc)
    step = controller.command(0.0, q, dz).limiter_input
    tau = step.tau
    T0 = pro.allocate(tau)
    lim = pro.tau_limits.copy()
    lim[:4] = np.abs(T0[:4]).max() * 2.0
    lim[0] = 0.5 * abs(T0[0])
    limiter = mp.control.limits.QPLimiter(lim, actuation=pro.over_actuation)
    T, active = limiter.limit(step)
    assert active and np.all(np.abs(T) <= lim + 1e-12)
    # bent by the internal forces' weight only (INTERNAL_FORCE_WEIGHT): 9e-6 relative measured
    np.testing.assert_allclose(pro.generalized_force(T), tau, rtol=1e-4, atol=1e-4 * np.abs(tau).max())


# ---------------------------------------------------------------------------- ground forces
def test_roller_forces_are_the_kkt_multipliers(pro):
    g = MecanumGroundModel(pro)
    m, d = pro.model, pro.model.createData()
    rng = np.random.default_rng(5)
    for _ in range(4):
        q, dz = _random_state(pro, rng)
        T = rng.normal(size=pro.n_act)
        tau_pin = np.zeros(m.nv)
        tau_pin[_iv(pro)] = T
        pin.forwardDynamics(m, d, pro.to_pinocchio(q), pro.S_pin @ dz, tau_pin, pro.A_pin, np.zeros(4))
        M, CG = pro.mass_and_bias(q, dz)
        f0, G = g.affine(q, dz, M, CG)
        np.testing.assert_allclose((f0 + G @ T)[:4], d.lambda_c, rtol=1e-10, atol=1e-10)


def test_ground_forces_at_rest_are_statics(pro):
    """At rest, the arm holding itself and the wheels pushing against each other (torques in the
    null space of Wᵀ): nothing moves, each wheel's floor force is its torque over the radius along
    its roller axis, the forces cancel and the loads carry the weight about the centre of mass."""
    g = MecanumGroundModel(pro)
    q = np.zeros(pro.nq)
    q[7:] = TIAGO_PRO_TABLE_ARM
    dz = np.zeros(pro.h)
    _, CG = pro.mass_and_bias(q, dz)
    W = pro.geometry.wheel_rate_map()
    internal = np.linalg.svd(W.T)[2][-1]
    T = np.concatenate([3.0 * internal, CG[3:]])
    assert np.abs(pro.forward_dynamics(q, dz, T)).max() < 1e-10
    F = g.forces(q, dz, T)
    r = pro.geometry.r
    m, d = pro.model, pro.model.createData()
    gravity = pin.computeGeneralizedGravity(m, d, pro.to_pinocchio(q))[_iv(pro)]  # on each wheel itself
    for k, wheel in enumerate(pro.geometry.wheels):
        along = np.array([-math.sin(wheel.roller_angle), math.cos(wheel.roller_angle)])
        size = abs(T[k] - gravity[k]) / (r * abs(math.sin(wheel.roller_angle)))
        assert (
            abs(abs(F.wheels[k, :2] @ along) - size) < 1e-9
            and abs(along[0] * F.wheels[k, 1] - along[1] * F.wheels[k, 0]) < 1e-9
        )
    np.testing.assert_allclose(F.wheels[:, :2].sum(axis=0), 0.0, atol=1e-9)
    weight = g.mass * 9.81
    assert abs(F.wheels[:, 2].sum() - weight) < 1e-9 * weight
    com = pin.centerOfMass(m, d, pro.to_pinocchio(q))
    xy = np.array([[w.x, w.y] for w in pro.geometry.wheels])
    np.testing.assert_allclose(F.wheels[:, 2] @ xy, weight * com[:2], atol=1e-9 * weight)


def test_mujocos_loads_at_rest_are_the_equal_spring_loads(pro):
    """Four wheels on a rigid base are statically indeterminate: the ideal model takes the
    minimum-norm loads (equal springs); MuJoCo's four equal contacts, settled, give the same."""
    pytest.importorskip("mujoco")
    from mobman_pin.sim.mujoco_plant import MujocoPlant

    sc = mp.tiago_pro_scenario(plant="mujoco", duration=0.1)
    q, dz = mp.sim.assembly.initial_state(sc)
    plant = MujocoPlant(pro, sc.plant)
    plant.reset(q, dz)
    _, CG = pro.mass_and_bias(q, dz)
    T = np.concatenate([np.zeros(4), CG[3:]])  # the arm holds itself, the wheels are free
    for _ in range(200):
        plant.step(T, 1e-3)
    measured = plant.diagnostics()["ground_forces"][:, 2]
    ideal = MecanumGroundModel(pro).forces(q, np.zeros(pro.h), T).wheels[:, 2]
    assert np.abs(measured - ideal).max() < 2.0  # N, of 603 N (0.9 N measured)
    assert len(plant.spec.tyres) == 4 * sc.plant.rollers


# ---------------------------------------------------------------------------- the fast engine
def test_the_fast_engines_model_of_a_mecanum_base(pro):
    """The symbolic robot (RNEA through Sᵀ, the wheels' rates from the twist) against Pinocchio."""
    import casadi as ca

    from mobman_pin.model.symbolic import SymbolicRobot

    sym = SymbolicRobot(pro)
    q, dz, T = ca.SX.sym("q", pro.nq), ca.SX.sym("dz", pro.h), ca.SX.sym("T", pro.n_act)
    ct = sym.control_terms(q, dz, 3)
    f = ca.Function(
        "f",
        [q, dz, T],
        [ct.M, ct.CG, ct.J, ct.Jdot_dz, sym.qdot(q, dz), sym.constrained_acceleration(q, dz, T)],
    )
    rng = np.random.default_rng(6)
    for _ in range(3):
        qn, dzn = _random_state(pro, rng)
        Tn = rng.normal(size=pro.n_act)
        got = [np.array(v).squeeze() for v in f(qn, dzn, Tn)]
        want = [*pro.control_terms(qn, dzn, 3)[:4], pro.qdot(qn, dzn), pro.forward_dynamics(qn, dzn, Tn)]
        for a, b in zip(got, want, strict=True):
            np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-10 * max(1.0, np.abs(b).max()))


@pytest.mark.parametrize("limits", [None, "qp"])
def test_the_vm_runs_tiago_pro_as_the_reference(limits):
    sc = mp.tiago_pro_scenario(duration=0.5, limits=limits, traction_limit=0.1 if limits else None)
    ref = mp.simulate(sc, engine="reference", progress=False)
    vm = mp.simulate(sc, engine="vm", progress=False)
    assert vm.engine == "vm+python"  # the VM's command, the limiter and the plant in Python
    np.testing.assert_allclose(vm.q, ref.q, atol=1e-11)
    np.testing.assert_allclose(vm.tau, ref.tau, atol=1e-9)


# ---------------------------------------------------------------------------- runs
def test_a_second_sideways(pro):
    r = mp.simulate(mp.tiago_pro_scenario(duration=1.0, limits="qp"), progress=False)
    assert r.tau.shape == (1001, 11) and r.dz.shape == (1001, 10)
    assert 0.09 < r.q[-1, 1] < 0.11 and abs(r.q[-1, 0]) < 0.005 and np.abs(r.q[:, 2]).max() < 0.01
    assert np.linalg.norm(r.ee_error[-100:], axis=1).max() < 1e-3
    assert np.all(np.abs(r.tau) <= r.tau_limits + 1e-9)


def test_traction_limits_hold_on_mecanum_wheels(pro):
    mu = 0.02  # below what the start asks: the rows bind
    r = mp.simulate(mp.tiago_pro_scenario(duration=0.3, limits="qp", traction_limit=mu), progress=False)
    g = MecanumGroundModel(pro)
    ratios = []
    for k in range(0, len(r.t), 10):
        F = g.forces(r.q[k], r.dz[k], r.tau[k])
        ratios.append(np.linalg.norm(F.wheels[:, :2], axis=1) / F.wheels[:, 2])
    free = mp.simulate(mp.tiago_pro_scenario(duration=0.3, limits="qp"), progress=False)
    F0 = g.forces(free.q[0], free.dz[0], free.tau[0])
    assert np.max(np.linalg.norm(F0.wheels[:, :2], axis=1) / F0.wheels[:, 2]) > 2 * mu  # unlimited: more
    assert np.max(ratios) <= mu * (1 + 1e-5)  # level 2's tolerance on its rows, 1e-7 (1 + |h|)
    assert np.all(np.asarray(r.diagnostics["limit_relaxed"]) == 0)


def test_joint_friction_turns_with_the_wheels(pro):
    """The plant's joint friction acts on each wheel at its own rate ``W v`` (not on the twist)."""
    from mobman_pin.sim.perturbations import PerturbedPlant
    from mobman_pin.sim.plant import IdealPlant

    sc = mp.tiago_pro_scenario(plant_viscous_friction=0.5)
    plant = PerturbedPlant(IdealPlant(pro), sc.plant, pro.joint_rate_map)
    dz = np.zeros(pro.h)
    dz[1] = 0.1  # sideways at 0.1 m/s
    f = plant.friction(dz)
    np.testing.assert_allclose(f[:4], -0.5 * pro.geometry.wheel_rate_map() @ dz[:3], rtol=1e-12)
    assert np.all(f[4:] == 0.0) and abs(f[0]) > 0.5
    r = mp.simulate(mp.tiago_pro_scenario(duration=0.2, plant_viscous_friction=0.5), progress=False)
    assert np.isfinite(r.q).all()


def test_misuse_is_refused(pro):
    with pytest.raises(ConfigError, match="cannot drive sideways"):
        mp.build_controller(mp.tiago_scenario(platform_heading=1.0, duration=0.01))
    with pytest.raises(ConfigError, match="tau_limits must be one number or 11"):
        mp.simulate(mp.tiago_pro_scenario(duration=0.01, tau_limits=(1.0,) * 10), progress=False)


@pytest.mark.slow
def test_tiago_pro_drives_sideways_with_every_limit_held(pro):
    """Issue 21's criterion on the ideal plant."""
    r = mp.simulate(mp.tiago_pro_scenario("inertia", duration=10.0, limits="qp"), progress=False)
    assert r.q[-1, 1] >= 0.9 and np.abs(r.q[:, 2]).max() <= 0.01
    last = r.t >= r.t[-1] - 1.0
    assert np.linalg.norm(r.ee_error[last], axis=1).max() < 5e-3
    assert np.all(np.abs(r.tau) <= r.tau_limits + 1e-9)
    assert r.position_violation.max() < 1e-6  # the solver's tolerance, 2e-9 rad measured


@pytest.mark.slow
def test_tiago_pro_sideways_on_mujoco(pro):
    pytest.importorskip("mujoco")
    r = mp.simulate(
        mp.tiago_pro_scenario("inertia", duration=10.0, limits="qp", plant="mujoco"), progress=False
    )
    assert r.q[-1, 1] >= 0.9
    last = r.t >= r.t[-1] - 1.0
    assert np.linalg.norm(r.ee_error[last], axis=1).max() < 1e-2
