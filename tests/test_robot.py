"""MobileManipulator: reduced dynamics (eq. 6), task kinematics (eqs. 4-5), coordinates, bad input.

The closed-form comparison with an independent Lagrangian model is in test_reference_model.py.
Here the reduced dynamics are checked against Pinocchio's own KKT constrained dynamics on the
unreduced model, against the paper-coordinate H and V (eq. 1 → eq. 6), against finite
differences, and against conservation of energy.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import mobman_pin
from mobman_pin import InputError, MobileManipulator, ModelError

from _helpers import random_state

pytestmark = pytest.mark.quick  # the quick tier: pytest -m quick

N_STATES = 50


def test_shapes_and_public_contract(any_robot):
    rng = np.random.default_rng(0)
    q, dz = random_state(any_robot, rng)
    d = any_robot.dynamics(q, dz)
    h, n = any_robot.h, any_robot.nq
    assert d.M.shape == (h, h) and d.C.shape == (h,) and d.G.shape == (h,)
    assert d.J.shape == (2, h) and d.Jdot_dz.shape == (2,) and d.S.shape == (n, h)
    assert any_robot.constraint_matrix(q).shape == (3, n)
    assert any_robot.end_effector_position(q).shape == (2,)
    assert any_robot.forward_dynamics(q, dz, np.zeros(h)).shape == (h,)


def test_dimensions():
    paper = mobman_pin.load_paper_robot(load_geometry=False)
    assert (paper.h, paper.nq, paper.n_arm) == (4, 7, 2)
    np.testing.assert_array_equal(paper.tau_limits, [10, 10, 10, 10])


def test_tiago_dimensions(tiago):
    assert (tiago.h, tiago.nq, tiago.n_arm) == (9, 12, 7)
    assert tiago.model.nv == 3 + 9  # torso, head and hand locked
    assert tiago.arm_joints == tuple(f"arm_{i}_joint" for i in range(1, 8))
    # TIAGo's wheels: r = 0.0985 m, at ±0.2022 m (its URDF)
    assert tiago.geometry.r == pytest.approx(0.0985, abs=1e-9)
    assert tiago.geometry.half_track == pytest.approx(0.2022, abs=1e-9)


def test_mass_matrix_symmetric_positive_definite(any_robot):
    rng = np.random.default_rng(1)
    for _ in range(N_STATES):
        q, dz = random_state(any_robot, rng)
        M = any_robot.dynamics(q, dz).M
        assert np.abs(M - M.T).max() <= 1e-14 * np.abs(M).max()
        assert np.linalg.eigvalsh(M).min() > 0


def test_reduction_of_paper_coordinate_dynamics(any_robot):
    """M = Sᵀ H S and C = Sᵀ (H Ṡ ż + V) from eq. 1's H, V in the paper's coordinates."""
    rng = np.random.default_rng(2)
    for _ in range(N_STATES):
        q, dz = random_state(any_robot, rng)
        d = any_robot.dynamics(q, dz)
        S = any_robot.feasible_velocity_matrix(q)
        Sd = any_robot.feasible_velocity_matrix_dot(q, dz)
        u = any_robot.unconstrained_dynamics(q, S @ dz)
        np.testing.assert_allclose(S.T @ u.H @ S, d.M, rtol=0, atol=1e-12 * np.abs(d.M).max())
        C_ref = S.T @ (u.H @ Sd @ dz + u.V)
        np.testing.assert_allclose(d.C, C_ref, rtol=0, atol=1e-11 * max(1.0, np.abs(C_ref).max()))
        np.testing.assert_allclose(d.G, S.T @ u.g, rtol=0, atol=1e-11)
        np.testing.assert_allclose(S.T @ u.E, np.eye(any_robot.h), atol=0)
        np.testing.assert_allclose(u.H, u.H.T, atol=1e-13)


def test_matches_pinocchio_kkt_constrained_dynamics(any_robot):
    """Pinocchio's KKT forward dynamics with A_pin v = 0 on the unreduced model give the same z̈."""
    m = any_robot.model
    data = m.createData()
    A_pin = any_robot.A_pin
    rng = np.random.default_rng(3)
    iv = [m.joints[m.getJointId(n)].idx_v for n in any_robot.coordinate_names[3:]]
    for _ in range(N_STATES):
        q, dz = random_state(any_robot, rng)
        tau = rng.uniform(-5, 5, any_robot.h)
        ddz = any_robot.forward_dynamics(q, dz, tau)
        tau_pin = np.zeros(m.nv)
        tau_pin[iv] = tau
        qp, v = any_robot.to_pinocchio(q), any_robot.velocity_to_pinocchio(dz)
        # A_pin is constant, so the constraint drift A_pin·v̇ = −Ȧ_pin v is zero.
        a = pin.forwardDynamics(m, data, qp, v, tau_pin, A_pin, np.zeros(3))
        np.testing.assert_allclose(any_robot.S_pin @ ddz, a, rtol=0, atol=1e-9 * max(1.0, np.abs(a).max()))


def test_end_effector_jacobian_by_finite_differences(any_robot):
    """J ż = d/dt x_ee along q̇ = S ż, and J̇ż = d/dt(J) ż, by central differences."""
    rng = np.random.default_rng(4)
    eps = 1e-6
    for _ in range(N_STATES):
        q, dz = random_state(any_robot, rng)
        d = any_robot.dynamics(q, dz)
        np.testing.assert_allclose(d.x_ee, any_robot.end_effector_position(q), atol=1e-15)
        dq = d.S @ dz
        fd = (
            any_robot.end_effector_position(q + eps * dq) - any_robot.end_effector_position(q - eps * dq)
        ) / (2 * eps)
        np.testing.assert_allclose(d.J @ dz, fd, atol=1e-8 * max(1.0, np.abs(fd).max()))
        # J̇ż: the task acceleration with z̈ = 0, i.e. the change of J ż along the motion at fixed ż
        Jp = any_robot.dynamics(q + eps * dq, dz).J
        Jm = any_robot.dynamics(q - eps * dq, dz).J
        fd2 = (Jp - Jm) @ dz / (2 * eps)
        np.testing.assert_allclose(d.Jdot_dz, fd2, atol=1e-7 * max(1.0, np.abs(fd2).max()))


def test_jacobian_columns_by_finite_differences(any_robot):
    """Each column of J: the end-effector velocity for a unit rate of one feasible coordinate."""
    rng = np.random.default_rng(5)
    eps = 1e-6
    q, dz = random_state(any_robot, rng)
    d = any_robot.dynamics(q, dz)
    for k in range(any_robot.h):
        e = np.zeros(any_robot.h)
        e[k] = 1.0
        dq = d.S @ e
        fd = (
            any_robot.end_effector_position(q + eps * dq) - any_robot.end_effector_position(q - eps * dq)
        ) / (2 * eps)
        np.testing.assert_allclose(d.J[:, k], fd, atol=1e-8)


def _rk4_free_motion(robot, q, dz, duration, dt, tau_fn):
    def f(q, dz):
        d = robot.dynamics(q, dz)
        return d.S @ dz, np.linalg.solve(d.M, tau_fn(d) - d.C - d.G)

    qs = [q]
    for _ in range(round(duration / dt)):
        k1 = f(q, dz)
        k2 = f(q + 0.5 * dt * k1[0], dz + 0.5 * dt * k1[1])
        k3 = f(q + 0.5 * dt * k2[0], dz + 0.5 * dt * k2[1])
        k4 = f(q + dt * k3[0], dz + dt * k3[1])
        q = q + dt / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        dz = dz + dt / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        qs.append(q)
    return np.array(qs), q, dz


@pytest.mark.parametrize("robot_name", ["paper", "tiago"])
def test_free_motion_conserves_kinetic_energy(robot_name, paper_robot, tiago):
    """τ = G (zero on the paper's robot): 2 s of free motion, RK4 at 1 ms; the energy stays put.

    On TIAGo the arm is not planar, so the torques compensate gravity (a potential force):
    the kinetic energy is then a constant of motion too.
    """
    robot = paper_robot if robot_name == "paper" else tiago
    rng = np.random.default_rng(6)
    q0, dz0 = random_state(robot, rng, speed=1.0)
    T0 = robot.kinetic_energy(q0, dz0)
    qs, q, dz = _rk4_free_motion(robot, q0, dz0, 2.0, 1e-3, lambda d: d.G)
    T1 = robot.kinetic_energy(q, dz)
    assert abs(T1 - T0) <= 1e-8 * T0
    # The motion stays on the constraint manifold: A(q) q̇ = 0 with q̇ from differences of q.
    dq_fd = (qs[2:] - qs[:-2]) / 2e-3
    pairs = zip(qs[1:-1], dq_fd, strict=True)
    drift = max(np.abs(robot.constraint_matrix(qk) @ dqk).max() for qk, dqk in pairs)
    assert drift < 1e-5
    # and the platform really moved (the test is not vacuous)
    assert np.linalg.norm(q[:3] - q0[:3]) > 1e-2


def test_paper_robot_gravity_is_zero(paper_robot):
    rng = np.random.default_rng(7)
    for _ in range(10):
        q, dz = random_state(paper_robot, rng)
        assert np.abs(paper_robot.dynamics(q, dz).G).max() < 1e-12


def test_tiago_gravity_is_potential(tiago):
    """G = ∂U/∂θ for the arm joints, with U = Σ m_i g z_i computed by Pinocchio independently."""
    m = tiago.model
    data = m.createData()
    rng = np.random.default_rng(8)
    q, dz = random_state(tiago, rng)
    G = tiago.dynamics(q, dz).G

    def U(q):
        return pin.computePotentialEnergy(m, data, tiago.to_pinocchio(q))

    eps = 1e-6
    for k in range(tiago.h):
        dq = tiago.feasible_velocity_matrix(q)[:, k]
        assert G[k] == pytest.approx((U(q + eps * dq) - U(q - eps * dq)) / (2 * eps), abs=1e-6)
    assert np.abs(G[2:]).max() > 1.0  # the arm does feel gravity


def test_coordinate_round_trip(any_robot):
    rng = np.random.default_rng(9)
    q, _ = random_state(any_robot, rng)
    q = np.where(np.arange(any_robot.nq) >= 2, np.angle(np.exp(1j * q)), q)  # angles in (−π, π]
    qp = any_robot.to_pinocchio(q)
    assert qp.shape == (any_robot.model.nq,)
    np.testing.assert_allclose(any_robot.from_pinocchio(qp), q, atol=1e-12)


def test_coordinates_by_joint_name(paper_robot):
    """θ_1 is joint arm_joint_1 whatever Pinocchio's joint order (here it precedes the wheels)."""
    m = paper_robot.model
    q = np.array([1.0, 2.0, 0.3, 0.1, 0.2, 0.7, -0.4])
    qp = paper_robot.to_pinocchio(q)
    for name, angle in zip(paper_robot.coordinate_names[3:], q[3:], strict=True):
        j = m.joints[m.getJointId(name)]
        np.testing.assert_allclose(qp[j.idx_q : j.idx_q + 2], [np.cos(angle), np.sin(angle)], atol=1e-15)


def test_paper_end_effector_closed_form(paper_robot):
    """x_ee = (x, y) + l_a u(φ) + l_1 u(φ+θ_1) + l_2 u(φ+θ_1+θ_2) with Table 2's lengths."""
    la, l1, l2 = 0.1, 0.514, 0.362
    rng = np.random.default_rng(10)
    for _ in range(20):
        q, _ = random_state(paper_robot, rng)
        x, y, phi, _, _, t1, t2 = q
        a1, a2 = phi + t1, phi + t1 + t2
        expected = [
            x + la * np.cos(phi) + l1 * np.cos(a1) + l2 * np.cos(a2),
            y + la * np.sin(phi) + l1 * np.sin(a1) + l2 * np.sin(a2),
        ]
        np.testing.assert_allclose(paper_robot.end_effector_position(q), expected, atol=1e-14)


# ---------------------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    "q, dz, match",
    [
        (np.zeros(6), np.zeros(4), r"q must have shape \(7,\)"),
        (np.zeros(7), np.zeros(5), r"dz must have shape \(4,\)"),
        (np.zeros((7, 1)), np.zeros(4), r"q must have shape"),
        (np.array([0, 0, np.nan, 0, 0, 0, 0]), np.zeros(4), r"q must be finite, entries \[2\]"),
        (np.zeros(7), np.array([0, np.inf, 0, 0]), r"dz must be finite"),
        ("abc", np.zeros(4), r"q must"),
    ],
)
def test_bad_state_input(paper_robot, q, dz, match):
    with pytest.raises(InputError, match=match):
        paper_robot.dynamics(q, dz)


def test_bad_torque_input(paper_robot):
    with pytest.raises(InputError, match="tau"):
        paper_robot.forward_dynamics(np.zeros(7), np.zeros(4), np.zeros(3))
    with pytest.raises(InputError, match="finite"):
        paper_robot.forward_dynamics(np.zeros(7), np.zeros(4), [0, 0, np.nan, 0])


def test_input_errors_are_value_errors_and_package_errors(paper_robot):
    with pytest.raises(ValueError):
        paper_robot.end_effector_position(np.zeros(3))
    with pytest.raises(mobman_pin.MobmanError):
        paper_robot.end_effector_position(np.zeros(3))


def test_missing_urdf(tmp_path):
    with pytest.raises(ModelError, match="URDF file not found"):
        MobileManipulator.from_urdf(tmp_path / "nope.urdf", right_wheel="a", left_wheel="b", ee_frame="ee")


def test_unparsable_urdf(tmp_path):
    p = tmp_path / "bad.urdf"
    p.write_text("<robot name='x'><link name='a'></robot")
    with pytest.raises(ModelError, match="cannot parse URDF"):
        MobileManipulator.from_urdf(p, right_wheel="a", left_wheel="b", ee_frame="ee")


def _paper_kwargs(**over):
    kw = dict(
        right_wheel="right_wheel_joint", left_wheel="left_wheel_joint", ee_frame="ee", load_geometry=False
    )
    kw.update(over)
    return kw


def test_wrong_wheel_name_lists_joints():
    with pytest.raises(ModelError, match=r"no right wheel joint named 'wheel_r'.*right_wheel_joint"):
        MobileManipulator.from_urdf(mobman_pin.paper_urdf_path(), **_paper_kwargs(right_wheel="wheel_r"))


def test_wrong_frame_name_lists_frames():
    with pytest.raises(ModelError, match=r"no frame named 'tool'.*'ee'"):
        MobileManipulator.from_urdf(mobman_pin.paper_urdf_path(), **_paper_kwargs(ee_frame="tool"))


def test_same_wheel_twice():
    with pytest.raises(ModelError, match="must differ"):
        MobileManipulator.from_urdf(
            mobman_pin.paper_urdf_path(), **_paper_kwargs(left_wheel="right_wheel_joint")
        )


def test_arm_joint_as_wheel_is_rejected():
    """A joint that does not spin about the platform's lateral axis cannot be a wheel."""
    with pytest.raises(ModelError, match=r"must be attached to the platform|lateral"):
        MobileManipulator.from_urdf(mobman_pin.paper_urdf_path(), **_paper_kwargs(left_wheel="arm_joint_2"))
    with pytest.raises(ModelError, match="lateral"):
        MobileManipulator.from_urdf(mobman_pin.paper_urdf_path(), **_paper_kwargs(left_wheel="arm_joint_1"))


def test_urdf_without_planar_root(tmp_path):
    text = mobman_pin.paper_urdf_path().read_text().replace('type="planar"', 'type="fixed"')
    p = tmp_path / "fixed_root.urdf"
    p.write_text(text)
    with pytest.raises(ModelError, match="JointModelPlanar"):
        MobileManipulator.from_urdf(p, **_paper_kwargs())
    # ... and it works when a planar root is added explicitly
    text = mobman_pin.paper_urdf_path().read_text()
    text = text.replace('<link name="world"/>', "").replace(
        text[text.index("  <!-- Planar root") : text.index('  <link name="base_footprint"/>')], ""
    )
    p2 = tmp_path / "no_root.urdf"
    p2.write_text(text)
    robot = MobileManipulator.from_urdf(p2, **_paper_kwargs(add_planar_root=True))
    assert robot.h == 4


def test_unlisted_joint_must_be_locked(tiago):
    with pytest.raises(ModelError, match="neither wheels nor in arm_joints"):
        MobileManipulator(
            tiago.model,
            right_wheel="wheel_right_joint",
            left_wheel="wheel_left_joint",
            ee_frame="arm_tool_link",
            arm_joints=["arm_1_joint", "arm_2_joint"],
        )


def test_lock_unknown_joint():
    with pytest.raises(ModelError, match="cannot lock joint 'elbow'"):
        MobileManipulator.from_urdf(mobman_pin.paper_urdf_path(), **_paper_kwargs(locked_joints=["elbow"]))


def test_locked_arm_joint_reduces_the_model():
    robot = MobileManipulator.from_urdf(
        mobman_pin.paper_urdf_path(), **_paper_kwargs(locked_joints={"arm_joint_2": -np.pi / 2})
    )
    assert robot.h == 3 and robot.arm_joints == ("arm_joint_1",)
    # the locked elbow at −π/2: with θ_1 = 0, the tip is l_2 to the right of link 1's end
    x = robot.end_effector_position(np.zeros(6))
    np.testing.assert_allclose(x, [0.1 + 0.514, -0.362], atol=1e-12)


def test_tiago_locked_configuration_validation():
    with pytest.raises(ModelError, match=r"cannot lock \['arm_1_joint'\]: they are wheel or arm joints"):
        mobman_pin.load_tiago(locked_configuration={"arm_1_joint": 0.3}, load_geometry=False)


def test_rates_by_finite_differences(any_robot):
    """Ṁ and J̇ from Pinocchio's Coriolis matrix and Jacobian time variation, against differences."""
    rng = np.random.default_rng(11)
    eps = 1e-6
    for _ in range(10):
        q, dz = random_state(any_robot, rng)
        d = any_robot.dynamics(q, dz)
        r = any_robot.rates(q, dz)
        dq = d.S @ dz
        dp, dm = any_robot.dynamics(q + eps * dq, dz), any_robot.dynamics(q - eps * dq, dz)
        np.testing.assert_allclose(
            r.Mdot, (dp.M - dm.M) / (2 * eps), atol=1e-7 * max(1, np.abs(r.Mdot).max())
        )
        np.testing.assert_allclose(
            r.Jdot, (dp.J - dm.J) / (2 * eps), atol=1e-7 * max(1, np.abs(r.Jdot).max())
        )
        np.testing.assert_allclose(r.Jdot @ dz, d.Jdot_dz, atol=1e-12 * max(1, np.abs(d.Jdot_dz).max()))


def test_planar_chain_robot_geometry_and_limits(chain_robot):
    """The model built without a URDF: the paper's wheels, n arm joints, the tip at n·l ahead."""
    assert (chain_robot.h, chain_robot.n_arm) == (7, 5)
    g = chain_robot.geometry
    assert g.r == pytest.approx(0.0508) and g.half_track == pytest.approx(0.182)
    np.testing.assert_array_equal(chain_robot.tau_limits, np.full(7, 10.0))
    q = np.zeros(chain_robot.nq)
    np.testing.assert_allclose(chain_robot.end_effector_position(q), [0.1 + 5 * 0.3, 0.0], atol=1e-12)
