"""Someone else's MJCF as the plant (issue 33, MujocoPlant.from_mjcf): the package's own TIAGo MJCF
rewritten as another source would write it — its joints and base renamed, the free joint unnamed,
no actuators, the floor called otherwise, an extra joint held by its own servo — matched back to
the robot; the same physics as the package's own plant, the controller tracking on it, and one
line for each model it cannot use."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pytest

import mobman_pin as mp
from mobman_pin import InputError

pytest.importorskip("mujoco")
from mobman_pin.sim.mjcf import mjcf_of
from mobman_pin.sim.mujoco_plant import MujocoPlant

PREFIX = "tiago_"


@pytest.fixture(scope="module")
def robot():
    return mp.load_robot("tiago")


def elsewhere(robot, mast: bool = False, servo_on: str | None = None, casters: bool = False) -> str:
    """TIAGo's MJCF as another source writes it (module docstring); ``casters``: each of the
    package's frictionless support spheres a real caster instead — on a suspension (a sprung
    slide), a swivel with a trail, and a wheel with friction, all passive."""
    root = ET.fromstring(mjcf_of(robot).xml)
    base = None
    for e in root.iter():
        if e.tag == "joint" and e.get("name") in robot.actuator_names:
            e.set("name", PREFIX + e.get("name"))
        elif e.tag == "body" and e.get("name") == "root_joint":
            e.set("name", "tiago_base")
            base = e
        elif e.tag == "freejoint":
            del e.attrib["name"]
        elif e.tag == "geom" and e.get("name") == "floor":
            e.set("name", "ground")
    if casters:
        for g in [g for g in base.findall("geom") if (g.get("name") or "").startswith("support_")]:
            base.remove(g)
            x, y, z = (float(v) for v in g.get("pos").split())
            r = float(g.get("size"))
            spring = ET.SubElement(base, "body", name=f"{g.get('name')}_fork", pos=f"{x + 0.015} {y} {z}")
            ET.SubElement(spring, "inertial", pos="0 0 0", mass="0.1", diaginertia="1e-4 1e-4 1e-4")
            ET.SubElement(spring, "joint", name=f"{g.get('name')}_suspension", type="slide", axis="0 0 1",
                          stiffness="20000", damping="300", range="-0.01 0.01", limited="true")  # fmt: skip
            ET.SubElement(
                spring, "joint", name=f"{g.get('name')}_swivel", type="hinge", axis="0 0 1", damping="0.01"
            )
            wheel = ET.SubElement(spring, "body", name=f"{g.get('name')}_wheel", pos="-0.015 0 0")
            ET.SubElement(wheel, "inertial", pos="0 0 0", mass="0.1", diaginertia="2e-5 2e-5 2e-5")
            ET.SubElement(
                wheel, "joint", name=f"{g.get('name')}_roll", type="hinge", axis="0 1 0", damping="1e-4"
            )
            ET.SubElement(wheel, "geom", type="sphere", size=repr(r), condim="3", friction="1 0.005 0.0001",
                          contype=g.get("contype"), conaffinity=g.get("conaffinity"))  # fmt: skip
    root.remove(root.find("actuator"))
    actuators = ET.SubElement(root, "actuator")
    if mast:  # a sensor mast on the chassis, on a hinge held by its own position servo
        body = ET.SubElement(base, "body", name="mast", pos="-0.15 0 0.35")
        ET.SubElement(body, "inertial", pos="0 0 0", mass="0.5", diaginertia="0.002 0.002 0.0001")
        ET.SubElement(body, "joint", name="mast_joint", type="hinge", axis="0 0 1", damping="1")
        ET.SubElement(
            body, "geom", type="cylinder", size="0.02 0.1", mass="0.5", contype="0", conaffinity="0"
        )
        ET.SubElement(actuators, "position", name="mast_servo", joint="mast_joint", kp="20")
    if servo_on:
        ET.SubElement(actuators, "position", name="servo", joint=PREFIX + servo_on, kp="50")
    return ET.tostring(root, encoding="unicode")


def _map(robot) -> dict[str, str]:
    return {n: PREFIX + n for n in robot.actuator_names}


def test_the_same_model_written_elsewhere_is_the_same_physics(robot, tmp_path):
    """Read from a file, the renamed model steps exactly as the package's own plant."""
    path = tmp_path / "tiago_elsewhere.xml"
    path.write_text(elsewhere(robot))
    sc = mp.tiago_scenario("inertia", limits="qp", duration=1.0, plant="mujoco")
    own = mp.simulate(sc, engine="reference")
    plant = MujocoPlant.from_mjcf(path, robot, joints=_map(robot))
    assert plant.spec.root == "tiago_base" and plant.spec.floor == "ground"
    assert plant.spec.actuators == tuple(f"mobman_motor_{PREFIX}{n}" for n in robot.actuator_names)
    theirs = mp.simulate(sc, plant=plant, engine="reference")
    np.testing.assert_allclose(theirs.q, own.q, rtol=0, atol=1e-9)
    np.testing.assert_allclose(theirs.tau, own.tau, rtol=0, atol=1e-6)


def test_the_controller_tracks_on_a_model_with_a_joint_of_its_own(robot):
    """An extra joint (a mast on a servo) the controller does not know: the observer takes it."""
    plant = MujocoPlant.from_mjcf(elsewhere(robot, mast=True), robot, joints=_map(robot))
    sc = mp.tiago_scenario("inertia", limits="qp", duration=4.0, plant="mujoco")
    r = mp.simulate(sc, plant=plant)
    e = np.linalg.norm(r.ee_error, axis=1)
    assert e[-1000:].max() < 1e-3, f"{e[-1000:].max() * 1e3:.3f} mm"
    q0 = plant.state()[0]
    assert q0.shape == (robot.nq,)


@pytest.mark.slow  # 4 s of MuJoCo with twelve passive joints (~20 s)
def test_the_controller_tracks_on_passive_casters_and_a_suspension(robot):
    """Someone else's TIAGo on real casters (sprung, swivelling, rolling with friction: three
    passive joints each, which the controller does not know of and no actuator drives): the state
    read back in the package's coordinates, and the hand within 2 mm over the last second of 4."""
    plant = MujocoPlant.from_mjcf(elsewhere(robot, casters=True), robot, joints=_map(robot))
    sc = mp.tiago_scenario("inertia", limits="qp", duration=4.0, plant="mujoco")
    r = mp.simulate(sc, plant=plant)
    e = np.linalg.norm(r.ee_error, axis=1)
    assert e[-1000:].max() < 2e-3, f"{e[-1000:].max() * 1e3:.3f} mm"  # (measured 0.73 mm; own casters 0.022)
    assert np.abs(r.platform_error).max() < 0.05


def test_models_it_cannot_use_are_one_line(robot, tmp_path):
    cases = [
        (
            lambda: MujocoPlant.from_mjcf(elsewhere(robot), robot),
            "the MJCF has no joint for 'wheel_right_joint'",
        ),
        (
            lambda: MujocoPlant.from_mjcf(
                elsewhere(robot, servo_on="arm_4_joint"), robot, joints=_map(robot)
            ),
            "the MJCF's joint 'tiago_arm_4_joint' is driven by a <position> actuator 'servo'",
        ),
        (lambda: MujocoPlant.from_mjcf(tmp_path / "none.xml", robot), "no MJCF file at"),
        (
            lambda: MujocoPlant.from_mjcf("<robot/>", robot),
            "not an MJCF document: its root element is <robot>",
        ),
        (
            lambda: MujocoPlant.from_mjcf("<mujoco><worldbody/></mujoco>", robot),
            "the MJCF must have one free-floating base (a free joint), has 0",
        ),
        (
            lambda: MujocoPlant.from_mjcf(elsewhere(robot), robot, joints={"nope": "x"}),
            "joints= maps ['nope'], which are not the robot's joints",
        ),
    ]
    for call, words in cases:
        with pytest.raises(InputError) as err:
            call()
        assert words in str(err.value) and "\n" not in str(err.value), str(err.value)
    with pytest.raises(InputError) as err:
        MujocoPlant.from_mjcf(elsewhere(robot), robot)
    assert "its hinges are [" in str(err.value) and "tiago_arm_1_joint" in str(err.value)
