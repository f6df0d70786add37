"""A known robot's base without its arm (issue 33): ``mp.mount(arm, "paper" | "tiago" |
"tiago_pro", at)``, the maker's URDF with the arm's subtree cut off."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest

import mobman_pin as mp
from mobman_pin import InputError
from mobman_pin.model.mount import _arm_file
from mobman_pin.model.registry import robot_from_source
from mobman_pin.model.robot_base import ROBOT_BASES

AT = {"paper": (0.0, 0.0, 0.15), "tiago": (0.1, 0.0, 0.3), "tiago_pro": (0.1, 0.05, 0.35)}


@pytest.fixture(scope="module", params=list(AT))
def mounted(request):
    return request.param, mp.mount("ur5", request.param, AT[request.param], load_geometry=False)


def test_the_arm_sits_at_at_in_the_base_frame(mounted):
    """The UR5's base link, in the world at the robot's zero, is ``at`` from the floor under the
    middle of the driven wheels (the wheels' joint centres' mean, at z = 0)."""
    name, robot = mounted
    m = robot.model
    data = m.createData()
    pin.framesForwardKinematics(m, data, pin.neutral(m))
    wheels = np.mean([data.oMi[m.getJointId(w)].translation for w in robot.wheel_joints], axis=0)
    root = data.oMf[m.getFrameId("arm_base_link")]
    np.testing.assert_allclose(root.translation - [wheels[0], wheels[1], 0.0], AT[name], atol=1e-12)
    np.testing.assert_allclose(root.rotation, np.eye(3), atol=1e-12)


def _subtree_mass(path, cut) -> tuple[float, float]:
    """The URDF's total mass and the mass below the joints ``cut``, read from the file."""
    root = ET.parse(path).getroot()
    mass = {
        lk.get("name"): float(lk.find("inertial/mass").get("value"))
        for lk in root.findall("link")
        if lk.find("inertial") is not None
    }
    below: dict[str, list[str]] = {}
    for j in root.findall("joint"):
        below.setdefault(j.find("parent").get("link"), []).append(j.find("child").get("link"))
    child = {j.get("name"): j.find("child").get("link") for j in root.findall("joint")}
    todo, gone = [child[c] for c in cut], set()
    while todo:
        link = todo.pop()
        gone.add(link)
        todo.extend(below.get(link, ()))
    return sum(mass.values()), sum(mass.get(k, 0.0) for k in gone)


def test_the_base_is_its_robots_urdf_less_the_arm(mounted):
    """The mounted robot weighs the robot's URDF less its arm's subtree plus the UR5 (each read from
    its own file), and keeps the robot's wheels; no link of the arm, torso or head is left."""
    name, robot = mounted
    spec = ROBOT_BASES[name]
    total, cut = _subtree_mass(spec.urdf(), spec.cut)
    ur5 = pin.buildModelFromUrdf(str(_arm_file("ur5")[0]))
    mass = sum(i.mass for i in robot.model.inertias)
    assert mass == pytest.approx(total - cut + sum(i.mass for i in ur5.inertias), rel=1e-12)
    assert cut > 0.0
    frames = {f.name for f in robot.model.frames}
    assert not {"arm_1_link", "torso_lift_link", "head_1_link", "arm_link_1", "arm_right_1_link"} & frames
    assert set(robot.wheel_joints) == set(mp.load_robot(name, load_geometry=False).wheel_joints)


def test_a_robot_on_a_known_base_is_rebuilt_from_its_source(mounted):
    """Its source names the base by the robot's name, and builds the same dynamics again."""
    _, robot = mounted
    assert robot.source.kwargs["base"] == {"kind": "RobotBase", "name": mounted[0]}
    again = robot_from_source(robot.source)
    q = np.linspace(-1, 1, robot.nq)
    dz = np.linspace(0.5, -0.5, robot.h)
    np.testing.assert_array_equal(again.dynamics(q, dz).M, robot.dynamics(q, dz).M)


@pytest.mark.slow  # a 3 s run under every limit of a new structure (~11 s)
def test_an_arm_on_tiagos_base_tracks_its_task():
    """A UR5 on TIAGo's base, robot_scenario under qp, 3 s: within 0.1 mm at the end, off itself."""
    robot = mp.mount("ur5", "tiago", AT["tiago"], load_geometry=False)
    sc = mp.robot_scenario(robot, duration=3.0, limits="qp")
    r = mp.simulate(sc, engine="fast")
    assert np.linalg.norm(r.ee_error, axis=1)[-1] < 1e-4
    assert r.metrics()["min_self_distance"] >= sc.limits.collision_margin - 1e-4


def test_an_unknown_base_name_is_one_line():
    with pytest.raises(InputError) as err:
        mp.mount("ur5", "husky")
    msg = str(err.value)
    assert "unknown base 'husky': expected one of ['paper', 'tiago', 'tiago_pro']" in msg and "\n" not in msg
