"""An arm mounted on a base (issue 33, mobman_pin.model.mount) and a task for it
(mobman_pin.sim.robot_scenario): the composed robot against Pinocchio's own composition of the
two models (``appendModel``; tests/test_mujoco.py holds it against MuJoCo), its results' robot
rebuilt in another process and on another machine, the start pose against forward kinematics,
the tracking under every limit, and one line for each bad input."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest

import mobman_pin as mp
from mobman_pin import ConfigError, InfeasibleError, InputError
from mobman_pin.model.mount import ARMS, _arm_file
from mobman_pin.sim.robot_scenario import AHEAD, arm_reach

DIFF = mp.DiffDriveBase(mass=40.0, size=(0.6, 0.45, 0.25), wheel_radius=0.1, half_track=0.25)
MECANUM = mp.MecanumBase(mass=50.0, size=(0.7, 0.5, 0.25), wheel_radius=0.1, wheel_base=0.5, track=0.45)
MOUNTS = {  # name → (arm, base, at, rpy)
    "panda on diff drive": ("panda", DIFF, (0.12, 0.0, DIFF.top), (0.0, 0.0, 0.0)),
    "ur5 on diff drive": ("ur5", DIFF, (0.1, -0.05, DIFF.top), (0.0, 0.0, math.pi / 2)),
    "ur5 on mecanum": ("ur5", MECANUM, (0.15, 0.0, MECANUM.top), (0.0, 0.0, 0.0)),
    "xarm7 tilted": ("xarm7", DIFF, (0.2, 0.0, DIFF.top), (0.1, -0.2, 0.3)),
}


@pytest.fixture(scope="module", params=list(MOUNTS))
def mounted(request):
    arm, base, at, rpy = MOUNTS[request.param]
    return request.param, mp.mount(arm, base, at, rpy, load_geometry=False)


def _appended(arm: str, base, at, rpy, keep: list[str]) -> pin.Model:
    """Pinocchio's composition: the base's model (from its URDF alone), the arm's model from its
    own file, fingers locked, appended at the mount's placement on base_link."""
    base_model = pin.buildModelFromXML(f'<robot name="base">{base.urdf()}</robot>')
    arm_model = pin.buildModelFromUrdf(str(_arm_file(arm)[0]))
    lock = [j for j in range(1, arm_model.njoints) if arm_model.names[j] not in keep]
    arm_model = pin.buildReducedModel(arm_model, lock, pin.neutral(arm_model))
    taken = {f.name for f in base_model.frames}
    for k, frame in enumerate(arm_model.frames):  # UR's base_link, a 'world' link: renamed as mount does
        if k and frame.name in taken:
            frame.name = f"arm_{frame.name}"
            arm_model.frames[k] = frame
    place = pin.SE3(pin.rpy.rpyToMatrix(*rpy), np.array([at[0], at[1], at[2] - base.wheel_radius]))
    return pin.appendModel(base_model, arm_model, base_model.getFrameId("base_link"), place)


def test_the_mount_is_pinocchios_append_of_the_two_models(mounted):
    """The mass matrix and the gravity and Coriolis forces of the whole tree at random states,
    equal to Pinocchio's ``appendModel`` of the base and the arm to 1e-12, every joint by name."""
    name, robot = mounted
    arm, base, at, rpy = MOUNTS[name]
    m = robot.model
    ref = _appended(arm, base, at, rpy, [m.names[j] for j in range(1, m.njoints)])
    assert sorted(ref.names) == sorted(m.names)
    d, dr = m.createData(), ref.createData()
    rng = np.random.default_rng(7)
    for _ in range(4):
        q = pin.randomConfiguration(m, -np.ones(m.nq), np.ones(m.nq))
        v = rng.normal(size=m.nv)
        qr, vr, iv = np.zeros(ref.nq), np.zeros(ref.nv), np.zeros(m.nv, int)
        for j in range(1, m.njoints):
            k = ref.getJointId(m.names[j])
            jm, jr = m.joints[j], ref.joints[k]
            qr[jr.idx_q : jr.idx_q + jr.nq] = q[jm.idx_q : jm.idx_q + jm.nq]
            vr[jr.idx_v : jr.idx_v + jr.nv] = v[jm.idx_v : jm.idx_v + jm.nv]
            iv[jm.idx_v : jm.idx_v + jm.nv] = range(jr.idx_v, jr.idx_v + jr.nv)
        M = pin.crba(m, d, q)
        Mr = pin.crba(ref, dr, qr)
        M, Mr = np.triu(M) + np.triu(M, 1).T, np.triu(Mr) + np.triu(Mr, 1).T
        scale = np.abs(M).max()
        np.testing.assert_allclose(M, Mr[np.ix_(iv, iv)], rtol=0, atol=1e-12 * scale, err_msg=name)
        b, br = pin.rnea(m, d, q, v, np.zeros(m.nv)), pin.rnea(ref, dr, qr, vr, np.zeros(ref.nv))
        np.testing.assert_allclose(b, br[iv], rtol=0, atol=1e-12 * max(1.0, np.abs(b).max()), err_msg=name)
    # the hand where the arm's own kinematics puts it, on the mount
    pin.framesForwardKinematics(m, d, pin.neutral(m))
    qr = pin.neutral(ref)
    pin.framesForwardKinematics(ref, dr, qr)
    ee = robot.ee_frame
    np.testing.assert_allclose(
        d.oMf[m.getFrameId(ee)].homogeneous, dr.oMf[ref.getFrameId(ee)].homogeneous, atol=1e-12
    )


def test_every_known_arm_mounts_with_its_joints(subtests=None):
    """Every arm of mp.ARMS: its movable joints from root to tool (6 or 7), the wheels, the fingers
    locked; the chassis' two casters on the floor as supports."""
    from mobman_pin.model.ground import support_points

    for arm in ARMS:
        robot = mp.mount(arm, DIFF, (0.1, 0.0, DIFF.top), load_geometry=False)
        assert robot.n_arm in (6, 7), (arm, robot.n_arm)
        assert robot.n_wheels == 2 and robot.h == 2 + robot.n_arm
        assert robot.source.kind.value == "mount"
        np.testing.assert_allclose(np.sort(support_points(robot)[:, 0]), [-0.25, 0.25], atol=1e-12)


def test_the_base_is_the_box_and_the_wheels_it_was_given():
    """Mass and inertia of the base alone (no arm): the box's, plus two solid-disc wheels."""
    model = pin.buildModelFromXML(f'<robot name="b">{DIFF.urdf()}</robot>')
    total = sum(model.inertias[j].mass for j in range(model.njoints))
    assert total == pytest.approx(DIFF.mass + 2 * DIFF.wheel_mass, abs=1e-12)
    wheel = model.inertias[model.getJointId("wheel_left_joint")]
    assert wheel.inertia[1, 1] == pytest.approx(DIFF.wheel_mass * DIFF.wheel_radius**2 / 2, abs=1e-15)
    sx, sy, sz = DIFF.size
    izz_box = DIFF.mass * (sx**2 + sy**2) / 12
    chassis = model.inertias[model.getJointId("platform_joint")]
    assert chassis.inertia[2, 2] == pytest.approx(izz_box, abs=1e-12)
    assert chassis.lever[2] == pytest.approx(DIFF.bottom + sz / 2, abs=1e-12)  # in the floor frame


def test_a_mounted_robot_is_rebuilt_from_its_source_in_another_process():
    robot = mp.mount("ur5", MECANUM, (0.15, 0.0, MECANUM.top), load_geometry=False)
    code = (
        "import sys, numpy as np; from mobman_pin.model.registry import robot_from_source; "
        "from mobman_pin.model.source import RobotSource; "
        "r = robot_from_source(RobotSource.from_json(sys.stdin.read())); "
        "q = np.linspace(-1, 1, r.nq); q[2] = 0.3; print(r.name); "
        "print(repr(r.dynamics(q, np.linspace(0.5, -0.5, r.h)).M.tolist()))"
    )
    p = subprocess.run(
        [sys.executable, "-c", code],
        input=robot.source.to_json(),
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert p.returncode == 0, p.stderr
    name, M = p.stdout.splitlines()
    q = np.linspace(-1, 1, robot.nq)
    q[2] = 0.3
    assert name == robot.name
    np.testing.assert_array_equal(np.array(eval(M)), robot.dynamics(q, np.linspace(0.5, -0.5, robot.h)).M)


def test_the_composed_urdf_is_given_to_whoever_wants_it():
    composed = mp.mounted_urdf("panda", DIFF, (0.1, 0.0, DIFF.top))
    root = ET.fromstring(composed.text)
    names = [j.get("name") for j in root.findall("joint")]
    assert "mount_joint" in names and "platform_joint" in names and "panda_joint7" in names
    assert not root.findall(".//mimic")
    assert composed.arm_joints == [f"panda_joint{k}" for k in range(1, 8)]
    assert composed.ee_frame == "panda_hand_tcp"


def test_a_name_the_base_uses_is_renamed_in_the_arm():
    """UR's files have a base_link of their own: it becomes arm_base_link."""
    root = ET.fromstring(mp.mounted_urdf("ur5", DIFF, (0.1, 0.0, DIFF.top)).text)
    links = [lk.get("name") for lk in root.findall("link")]
    assert links.count("base_link") == 1 and "arm_base_link" in links and "world" in links
    mount = next(j for j in root.findall("joint") if j.get("name") == "mount_joint")
    assert mount.find("child").get("link") == "arm_base_link"


# ----------------------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    "call, words",
    [
        (
            lambda: mp.mount("franka", DIFF),
            "unknown arm 'franka': expected one of ['kinova', 'panda', 'ur10'",
        ),
        (
            lambda: mp.mount("panda", "husky"),
            "unknown base 'husky': expected one of ['paper', 'tiago', 'tiago_pro'], mp.DiffDriveBase(...)",
        ),
        (
            lambda: mp.mount("panda", DIFF, (0.0, 0.0, 0.2)),
            "the mount point at=(0.0, 0.0, 0.2) is inside the chassis",
        ),
        (
            lambda: mp.mount("panda", DIFF, (0.0, 0.0)),
            "at (x, y, z) [m] must be three numbers, got (0.0, 0.0)",
        ),
        (
            lambda: mp.mount("panda", DIFF, ee_frame="nope", at=(0, 0, 0.3)),
            "the arm has no link or joint 'nope' for its end effector",
        ),
        (lambda: mp.mount("/nowhere/arm.urdf", DIFF), "no arm URDF at '/nowhere/arm.urdf'"),
        (
            lambda: mp.DiffDriveBase(mass=-1, size=(1, 1, 1), wheel_radius=0.1),
            "DiffDriveBase.mass must be a positive number, got -1",
        ),
        (
            lambda: mp.DiffDriveBase(mass=1, size=(1, 1), wheel_radius=0.1),
            "DiffDriveBase.size must be three positive numbers",
        ),
        (
            lambda: mp.MecanumBase(mass=1, size=(1, 1, 1), wheel_radius=0.1, track=0),
            "MecanumBase.track must be a positive number, got 0",
        ),
    ],
)
def test_bad_mounts_are_one_line(call, words):
    with pytest.raises(InputError) as err:
        call()
    assert words in str(err.value) and "\n" not in str(err.value)


def test_an_arm_without_inertias_is_refused(tmp_path):
    urdf = tmp_path / "bare.urdf"
    urdf.write_text(
        '<robot name="bare"><link name="a"/><link name="b"/>'
        '<joint name="j" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/>'
        '<limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>'
    )
    with pytest.raises(InputError, match=r"has no <inertial>: its dynamics are unknown"):
        mp.mount(urdf, DIFF, (0, 0, DIFF.top), ee_frame="b")
    with pytest.raises(InputError, match=r"is not one of mp.ARMS: give its ee_frame"):
        mp.mount(urdf, DIFF, (0, 0, DIFF.top))


def test_a_base_record_round_trips():
    from mobman_pin.model.mount import base_from_dict

    for base in (DIFF, MECANUM):
        assert base_from_dict(json.loads(json.dumps(base.to_dict()))) == base


# ----------------------------------------------------------------------------- robot_scenario
def test_tiago_gets_its_own_task_back():
    """The rule scales TIAGo's numbers by reach / TIAGo's reach: for TIAGo itself, ρ = 1."""
    sc, ref = mp.robot_scenario(mp.load_robot("tiago")), mp.tiago_scenario()
    assert sc.trajectory.ee_amplitude == ref.trajectory.ee_amplitude
    assert sc.trajectory.ee_z_amplitude == ref.trajectory.ee_z_amplitude
    assert sc.fuzzy == ref.fuzzy and sc.control.arm_damping == ref.control.arm_damping
    assert sc.robot.name == "tiago"


@pytest.mark.parametrize("name", ["panda on diff drive", "ur5 on mecanum"])
def test_the_start_pose_puts_the_hand_ahead_within_the_ranges(name):
    arm, base, at, rpy = MOUNTS[name]
    robot = mp.mount(arm, base, at, rpy, load_geometry=False)
    sc = mp.robot_scenario(robot)
    q, _ = mp.initial_state(sc)
    reach, root = arm_reach(robot)
    hand = robot.end_effector_position(q, 3)
    want = [sc.trajectory.ee_x0, sc.trajectory.ee_y0, sc.trajectory.ee_z0]
    np.testing.assert_allclose(hand, want, atol=1e-9)  # forward kinematics of the angles found
    np.testing.assert_allclose(want, root + np.array([AHEAD * reach, 0.0, 0.0]), atol=1e-12)
    lo, hi = (b[robot.n_wheels :] for b in robot.joint_ranges)
    arm_q = q[3 + robot.n_wheels :]
    assert np.all(arm_q >= lo) and np.all(arm_q <= hi)
    rho = reach / arm_reach(mp.load_robot("tiago"))[0]
    assert sc.trajectory.ee_amplitude == pytest.approx(0.1 * rho, rel=1e-12)
    assert sc.robot.name == robot_name(robot)


def robot_name(robot) -> str:
    from mobman_pin.model.mount import registry_name

    return registry_name(robot)


@pytest.mark.slow  # 3 robots × 2 engines × 6 s (~60 s)
@pytest.mark.parametrize("name", ["panda on diff drive", "ur5 on diff drive", "ur5 on mecanum"])
def test_a_mounted_arm_tracks_its_task_under_every_limit(name):
    """Within 1 mm over the last 2 s of 6, under qp (ranges, velocities, torques), the fast engine
    equal to the reference."""
    arm, base, at, rpy = MOUNTS[name]
    sc = mp.robot_scenario(mp.mount(arm, base, at, rpy, load_geometry=False), duration=6.0, limits="qp")
    ref = mp.simulate(sc, engine="reference")
    fast = mp.simulate(sc, engine="fast")
    e = np.linalg.norm(ref.ee_error, axis=1)
    assert e[-2000:].max() < 1e-3, f"{name}: {e[-2000:].max() * 1e3:.3f} mm"
    margin = sc.limits.collision_margin
    assert np.isfinite(ref.diagnostics["min_self_distance"]).all()  # self-collision on, by default
    assert ref.diagnostics["min_self_distance"].min() >= margin - 1e-4
    assert np.abs(ref.tau).max(axis=0).tolist() <= torque_bounds(sc)
    np.testing.assert_allclose(fast.q, ref.q, rtol=0, atol=1e-8)


def torque_bounds(sc) -> list[float]:
    return (mp.torque_limits(sc) * (1 + 1e-9)).tolist()


def test_a_result_of_a_mounted_robot_reloads_on_another_machine(tmp_path):
    """Saved here, loaded in a process with an empty cache (nothing remembered): its robot, and
    its scenario runs again there."""
    robot = mp.mount("ur5", DIFF, (0.1, -0.05, DIFF.top), load_geometry=False)
    r = mp.simulate(mp.robot_scenario(robot, duration=0.02), engine="reference")
    path = r.save(tmp_path / "r.npz")
    code = (
        "import sys, numpy as np, mobman_pin as mp; r = mp.SimulationResult.load(sys.argv[1]); "
        "print(r.resolve_robot().name, r.scenario.robot.name); "
        "again = mp.simulate(r.scenario, engine='reference'); print(np.abs(again.q - r.q).max())"
    )
    env = {**os.environ, "MOBMAN_PIN_CACHE": str(tmp_path / "elsewhere")}
    p = subprocess.run(
        [sys.executable, "-c", code, str(path)], capture_output=True, text=True, env=env, timeout=180
    )
    assert p.returncode == 0, p.stderr
    names, diff = p.stdout.split("\n")[:2]
    assert names == f"{robot.name} {robot_name(robot)}"
    assert float(diff) == 0.0


def test_robot_scenario_refuses_what_it_cannot_do(tmp_path):
    urdf_robot = mp.MobileManipulator.from_urdf(
        mp.paper_urdf_path(), right_wheel="right_wheel_joint", left_wheel="left_wheel_joint", ee_frame="ee",
        load_geometry=False,
    )  # fmt: skip
    urdf_robot.source = None
    with pytest.raises(ConfigError, match=r"has no registry name: build it with mp.mount or register it"):
        mp.robot_scenario(urdf_robot)
    robot = mp.mount("panda", DIFF, (0.12, 0.0, DIFF.top), load_geometry=False)
    with pytest.raises(InfeasibleError) as err:
        mp.robot_scenario(robot, ee_x0=5.0)
    assert "no start pose of 'panda on DiffDriveBase' puts the hand at [5.0" in str(err.value)
    assert "32 inverse-kinematics starts" in str(err.value) and "\n" not in str(err.value)
    with pytest.raises(ConfigError):
        mp.robot_scenario(robot, not_a_field=1)


# ----------------------------------------------------------------------------- self-collision
def test_self_collision_pairs_are_found_as_moveit_finds_them():
    """No pair of adjacent links; at 300 other random configurations, every pair kept is apart at
    one, every pair dropped is in contact at all or beyond the barrier's reach at all; the
    paper robot keeps its own rule (none)."""
    from mobman_pin.control.collision_pairs import _samples, candidate_pairs, derived_self_collision
    from mobman_pin.control.self_collision import ACTIVATION_DISTANCE, CollisionLimit, CollisionPair
    from mobman_pin.control.world_collision import robot_bodies

    robot = mp.mount("ur5", DIFF, (0.1, -0.05, DIFF.top), load_geometry=False)
    bodies, pairs = derived_self_collision(robot, 0.01, robot_bodies)
    names = {(bodies[p.arm].name, bodies[p.body].name) for p in pairs}
    assert ("shoulder_pan_link", "shoulder_lift_link") not in names  # adjacent
    assert not any(b == "arm_base_link_0" for a, b in names if a == "shoulder_pan_link")  # mounted on it
    assert ("wrist_3_link", "base_link_0") in names  # the hand can reach the chassis
    kept = {(p.arm, p.body) for p in pairs}
    candidates = candidate_pairs(robot, bodies)
    probe = CollisionLimit(robot, bodies, [CollisionPair(a, b, 0.0) for a, b in candidates], 0.0)
    rng = np.random.default_rng(11)
    qs = _samples(robot, 300)
    qs[:, 3 + robot.n_wheels :] = rng.permutation(qs[:, 3 + robot.n_wheels :])  # other configurations
    d = np.array([probe.distances(q) for q in qs])
    assert len(kept) < len(candidates)
    for k, p in enumerate(candidates):
        if p in kept:
            assert d[:, k].max() > 0.0, (bodies[p[0]].name, bodies[p[1]].name)  # not always in contact
        else:  # dropped: always in contact, or out of the barrier's reach here too
            assert (d[:, k] <= 0).all() or d[:, k].min() > ACTIVATION_DISTANCE + 0.01, bodies[p[0]].name
    assert mp.robot_scenario(robot, limits="qp").limits.self_collision is None  # on by default
    assert derived_self_collision(mp.load_robot("paper"), 0.01, robot_bodies) is None  # (its own rule)


# ----------------------------------------------------------------------------- t = 0
def test_a_limit_broken_at_the_start_is_refused_in_one_line():
    """A self-collision distance or a joint range already broken at t = 0 (no torque can hold
    it): one line naming it, before any step (issue 33: relaxed, it drove the joints to 34× their
    velocity limits)."""
    robot = mp.mount("ur5", DIFF, (0.1, -0.05, DIFF.top), load_geometry=False)
    sc = mp.robot_scenario(robot, limits="qp", duration=0.1)
    with pytest.raises(ConfigError) as err:
        mp.build_controller(sc.replace(collision_margin=0.3))
    msg = str(err.value)
    assert msg.startswith("self-collision is broken at the start: ") and "\n" not in msg
    assert "the distance kept is 300 mm (padding + collision_margin)" in msg
    arm = list(sc.robot.initial_arm)
    hi = robot.joint_ranges[1][robot.n_wheels :]
    arm[1] = hi[1] + 0.1
    with pytest.raises(ConfigError, match=r"^shoulder_lift_joint starts at .*, outside its range \["):
        mp.build_controller(sc.replace(initial_arm=tuple(arm)))
    mp.build_controller(sc.replace(initial_arm=tuple(arm), limits=None))  # no limit, nothing to hold


# ----------------------------------------------------------------------------- once per machine
@pytest.mark.slow  # two fresh processes, each building four controllers (~40 s)
def test_a_structure_has_the_same_key_in_every_process():
    """The key a structure's program and library are kept under, for every mechanism (TIAGo's
    every limit, scale, none; a mounted arm under qp), is the same in two fresh processes: the
    second process of a new structure finds it compiled (the key of a limit's code once held the
    memory address of a comprehension in its rows, new in every process)."""
    code = (
        "import hashlib, mobman_pin as mp; from mobman_pin.sim.engine.loading import structure_of\n"
        "base = mp.DiffDriveBase(mass=40.0, size=(0.6, 0.45, 0.25), wheel_radius=0.1, half_track=0.25)\n"
        "ur5 = mp.mount('ur5', base, (0.1, -0.05, base.top), load_geometry=False)\n"
        "for sc in (mp.tiago_scenario(limits='qp'), mp.tiago_scenario(limits='scale'), mp.tiago_scenario(),\n"
        "           mp.robot_scenario(ur5, limits='qp')):\n"
        "    print(hashlib.sha256(repr(structure_of(mp.build_controller(sc), 1)).encode()).hexdigest())\n"
    )
    keys = [
        subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, timeout=300, check=True
        ).stdout
        for _ in range(2)
    ]
    assert len(keys[0].split()) == 4 and keys[0] == keys[1]
