"""The MuJoCo plant: the same robot as the model (M and C + G to rounding), the same run on a
very grippy floor, traction limits that let the paper's controller live on a real one, and
divergences reported instead of MuJoCo's silent reset."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

import mobman_pin as mp
from mobman_pin import SimulationError
from mobman_pin.model.ground import GroundModel

mujoco = pytest.importorskip("mujoco")
from mobman_pin.sim.mujoco_plant import MujocoPlant  # noqa: E402


def _velocity_map(plant: MujocoPlant, robot, q, dz):
    """MuJoCo's qvel of the rolling motion ``ż`` at ``q`` and its time derivative: the free joint
    takes the world-frame linear velocity R(φ)·(v_x, v_y, 0) and the body-frame ω."""
    m = plant.model
    B = robot.geometry.body_twist_map()
    c, s = math.cos(q[2]), math.sin(q[2])
    v0 = plant.root_dof
    T = np.zeros((m.nv, robot.h))
    T[v0 : v0 + 2, :2] = np.array([[c, -s], [s, c]]) @ B[:2]
    T[v0 + 5, :2] = B[2]
    for k, name in enumerate(plant.spec.joints):
        T[m.joint(name).dofadr[0], k] = 1.0
    w = B[2] @ dz[:2]
    Td = np.zeros_like(T)
    Td[v0 : v0 + 2, :2] = w * np.array([[-s, -c], [c, -s]]) @ B[:2]
    return T, Td


def _robot(name: str, armature: float):
    """A registry robot, or an arm mounted on a base (mp.mount, issue 33)."""
    if name.endswith("mounted"):
        base = mp.DiffDriveBase(mass=40.0, size=(0.6, 0.45, 0.25), wheel_radius=0.1, half_track=0.25)
        return mp.mount(name.split()[0], base, (0.12, 0.0, base.top), load_geometry=False)
    return mp.load_robot(name, wheel_armature=armature)


@pytest.mark.parametrize(
    "name, armature",
    [("paper", 0.0), ("paper", 0.01), ("tiago", 0.0), ("panda mounted", 0.0), ("ur5 mounted", 0.0)],
)
def test_mujocos_reduced_dynamics_equal_the_models(name, armature):
    """``Tᵀ M_mj T`` and ``Tᵀ (M_mj Ṫ ż + bias_mj)`` against ``robot.dynamics`` (contacts off);
    with a wheel armature, MuJoCo's own (the hinge's ``armature``) against Pinocchio's."""
    robot = _robot(name, armature)
    plant = MujocoPlant(robot)
    m, d = plant.model, plant.data
    m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    rng = np.random.default_rng(2)
    for _ in range(8):
        q = np.concatenate([rng.normal(size=2), rng.uniform(-3, 3, 1 + robot.h)])
        dz = rng.normal(size=robot.h)
        plant.place(q)
        T, Td = _velocity_map(plant, robot, q, dz)
        d.qvel[:] = T @ dz
        mujoco.mj_forward(m, d)
        M = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, M)
        dyn = robot.dynamics(q, dz)
        np.testing.assert_allclose(T.T @ M @ T, dyn.M, rtol=0, atol=1e-12 * np.abs(dyn.M).max())
        CG = T.T @ (M @ Td @ dz + d.qfrc_bias)
        np.testing.assert_allclose(
            CG, dyn.C + dyn.G, rtol=0, atol=1e-12 * max(1.0, np.abs(dyn.C + dyn.G).max())
        )


def test_the_generated_model_has_a_free_chassis_tyres_and_supports():
    plant = MujocoPlant(mp.load_robot("paper"), ground_friction=0.7)
    m = plant.model
    assert m.jnt_type[m.joint(plant.spec.root).id] == mujoco.mjtJoint.mjJNT_FREE
    assert plant.spec.joints == ("right_wheel_joint", "left_wheel_joint", "arm_joint_1", "arm_joint_2")
    assert m.nu == 4 and len(plant.spec.supports) == 2  # the caster and the tip-stop
    tyre = m.geom("tyre_right")
    assert tyre.type[0] == mujoco.mjtGeom.mjGEOM_SPHERE and tyre.friction[0] == 0.7
    assert all(m.geom(n).friction[0] == 0.0 for n in plant.spec.supports) and m.geom("floor").friction[0] == 0


def test_at_rest_mujoco_measures_the_models_static_loads():
    """The paper robot's support is determinate: MuJoCo's contact forces after settling are the
    ideal model's static loads (a physics engine of its own against the Newton-Euler split)."""
    robot = mp.load_robot("paper")
    plant = MujocoPlant(robot)
    q, dz = mp.initial_state(mp.paper_scenario())
    plant.reset(q, dz)
    diag = plant.diagnostics()
    measured = np.concatenate([diag["ground_forces"][:, 2], diag["support_loads"][:1]])
    np.testing.assert_allclose(measured, GroundModel(robot).static_loads(q), rtol=2e-3)
    assert diag["support_loads"][1] == 0.0  # the tip-stop hangs above the ground
    assert diag["tilt"] < 2e-3 and not diag["lift_off"].any()


@pytest.mark.slow  # two 3 s runs on MuJoCo and the ideal plant (~7 s)
def test_a_grippy_floor_reproduces_the_ideal_run():
    sc = mp.paper_scenario("inertia", duration=5.0)
    ideal = mp.simulate(sc)
    real = mp.simulate(sc.replace(plant="mujoco", ground_friction=100.0))
    a, b = ideal.metrics()["ee_rms_error"], real.metrics()["ee_rms_error"]
    assert abs(b - a) / a < 0.03, (a, b)
    assert np.abs(real.diagnostics["slip"]).max() < 0.05  # m/s: the tyres grip
    assert real.ground_forces.shape == (real.t.size, 2, 3)  # measured by MuJoCo
    np.testing.assert_array_equal(real.ground_forces, real.diagnostics["ground_forces"])


def test_diagnostics_are_recorded():
    r = mp.simulate(mp.paper_scenario("inertia", duration=0.2, plant="mujoco"))
    n = r.t.size
    assert r.diagnostics["slip"].shape == (n, 3) and r.diagnostics["tilt"].shape == (n,)
    assert r.diagnostics["support_loads"].shape == (n, 2) and r.diagnostics["lift_off"].shape == (n, 2)
    # At μ = 1 the paper's first steps spin a wheel: the slip the ideal model cannot have.
    assert np.abs(r.diagnostics["slip"][:50]).max() > 0.1


def test_a_divergence_is_reported_not_reset_away():
    robot = mp.load_robot("paper")
    plant = MujocoPlant(robot, timestep=0.05)
    q, dz = mp.initial_state(mp.paper_scenario())
    plant.reset(q, dz)
    with pytest.raises(SimulationError, match=r"(diverged|tipped over) at t = 0\.0500 s"):
        plant.step(np.array([0.0, 0.0, 1e7, -1e7]), 0.05)


def test_the_mujoco_timestep_must_divide_the_control_period():
    with pytest.raises(mp.ConfigError, match="must divide the control period"):
        mp.paper_scenario(plant="mujoco", mujoco_timestep=3e-4)


def test_the_cli_runs_on_real_ground(tmp_path):
    from mobman_pin.cli import main

    args = ["--plant", "mujoco", "--ground-friction", "1.0", "--limits", "qp", "--traction-limit", "0.8"]
    code = main(["simulate", "--out", str(tmp_path), *args, "--duration", "0.3", "--quiet", "--no-plots"])
    assert code == 0
    r = mp.SimulationResult.load(tmp_path / "result.npz")
    assert r.scenario.plant.kind == "mujoco" and r.scenario.limits.traction_limit == 0.8
    assert "ground_forces" in r.diagnostics


@pytest.mark.slow
def test_traction_limits_let_the_paper_controller_live_on_real_ground():
    """The acceptance run: μ = 1, the inertia weighting, qp limits and a traction limit of 0.8, the
    full 20 s; the end-effector error stays under 1 cm over the last 2 s."""
    sc = mp.paper_scenario("inertia", plant="mujoco", ground_friction=1.0, limits="qp", traction_limit=0.8)
    r = mp.simulate(sc)
    ee = np.linalg.norm(r.ee_error, axis=1)
    assert ee[r.t >= 18.0].max() < 0.01
    assert r.torque_ratio.max() <= 1 + 1e-6
    assert np.abs(r.diagnostics["slip"]).max() < 0.05


@pytest.mark.slow
def test_tiago_stands_and_drives_on_mujoco():
    """The paper's planar path on TIAGo from an arm folded near its torso: without limits the arm
    drives into its hard stops (MuJoCo's hinges hold the URDF's ranges) and the chassis tilts
    3.6°; with qp it stays in its ranges and the chassis level. (That pose has the fourth link
    5.7 mm from the torso, inside PAL's padding: self-collision would refuse it at the start.)"""
    folded = (0.2, -1.3, -0.2, 1.9, -1.57, 1.2, 0.0)
    sc = mp.paper_scenario("inertia", robot="tiago", plant="mujoco", duration=5.0, initial_arm=folded)
    r = mp.simulate(sc.replace(limits="qp", self_collision=False))
    assert r.diagnostics["tilt"].max() < 0.01 and np.isfinite(r.q).all()
    assert r.metrics()["max_position_violation"] < 1e-3
    free = mp.simulate(sc)
    assert free.diagnostics["tilt"].max() > 0.03  # the hard stops are felt


def test_mujoco_warnings_leave_no_log_file(tmp_path):
    """A MuJoCo warning (here a divergence) goes to the package's handler, not to MUJOCO_LOG.TXT
    in the working directory."""
    code = (
        "import mujoco\n"
        "from mobman_pin.sim.mujoco_plant import MUJOCO_WARNINGS, _mujoco\n"
        "_mujoco()\n"
        "m = mujoco.MjModel.from_xml_string('<mujoco><worldbody><body><freejoint/>"
        '<geom size="0.1"/></body></worldbody></mujoco>\')\n'
        "d = mujoco.MjData(m)\n"
        "d.qvel[:] = 1e300\n"
        "mujoco.mj_step(m, d)\n"
        "print(MUJOCO_WARNINGS[-1])\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 0, proc.stderr
    assert "unstable" in proc.stdout
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()


@pytest.mark.slow
@pytest.mark.parametrize("armature", [0.0, 0.01], ids=["bare-wheels", "with-drive"])
def test_cylinder_tyres_with_traction_limits(armature):
    """Finite-width tyres scrub where a point contact would not and can hop; the traction limits
    give way where they cannot hold (relaxed, by priority) and the run goes on for 20 s with
    nothing raised and the torque box held. With the wheels' drive inertia in both models
    (``wheel_armature`` 0.01 kg·m², about a 26:1 gearbox on a 1.34e-5 kg·m² rotor), issue 19's
    criterion: the hand within 1 cm over the last 2 s. (On the paper's bare wheels the outcome is
    chaotic: docs/reproduction.md, "Every limit".)"""
    sc = mp.paper_scenario(
        "inertia",
        limits="qp",
        traction_limit=0.8,
        plant="mujoco",
        mujoco_tyre="cylinder",
        ground_friction=1.0,
        wheel_armature=armature,
    )
    r = mp.simulate(sc)
    assert r.t[-1] == pytest.approx(20.0)
    assert r.torque_ratio.max() <= 1 + 1e-9
    assert r.robot.wheel_armature == armature
    if armature:
        assert np.linalg.norm(r.ee_error, axis=1)[r.t >= 18.0].max() < 0.01


@pytest.mark.parametrize("name", ["paper", "tiago"])
def test_cylinder_tyres_turn_about_each_wheels_own_axle(name):
    """A cylinder tyre's axis is its wheel's spin axis, in the world, whatever the URDF's joint
    frames (the paper's wheels spin about their frame's y, TIAGo's about z)."""
    robot = mp.load_robot(name)
    plant = MujocoPlant(robot, tyre="cylinder")
    m, d = plant.model, plant.data
    q, _ = mp.initial_state(mp.paper_scenario() if name == "paper" else mp.tiago_scenario(), robot)
    plant.place(q)
    mujoco.mj_forward(m, d)
    for side, joint in (("right", robot.right_wheel), ("left", robot.left_wheel)):
        geom_axis = d.geom_xmat[m.geom(f"tyre_{side}").id].reshape(3, 3)[:, 2]
        joint_axis = d.xaxis[m.joint(joint).id]
        assert abs(abs(geom_axis @ joint_axis) - 1.0) < 1e-12
        assert abs(joint_axis[2]) < 1e-9  # a wheel's axle is horizontal


def test_the_mjcf_holds_the_urdf_ranges_and_the_self_collision_pairs(tiago):
    plant = MujocoPlant(tiago)
    m = plant.model
    lower, upper = tiago.position_limits
    for name, lo, hi in zip(tiago.coordinate_names[3:], lower, upper, strict=True):
        j = m.joint(name).id
        if np.isfinite(lo):
            assert m.jnt_limited[j] and np.allclose(m.jnt_range[j], (lo, hi))
        else:
            assert not m.jnt_limited[j]
    assert len(plant.spec.self_pairs) > 20
    # the arm folded into the torso: MuJoCo reports the contact where the hulls overlap
    q, dz = mp.initial_state(mp.tiago_scenario(), tiago)
    plant.reset(q, dz)
    assert plant.self_contacts() == 0
    from mobman_pin.control.self_collision import self_collision_limit

    q_in = q.copy()
    q_in[5:] = (1.407, 0.959, -2.798, 2.215, -0.788, -0.217, 1.373)
    assert self_collision_limit(tiago, 0.0, 1e-3).distances(q_in).min() < -0.05
    plant.place(q_in)
    mujoco.mj_forward(plant.model, plant.data)
    assert plant.self_contacts() > 0
