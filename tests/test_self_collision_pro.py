"""TIAGo Pro's self-collision (issue 33): its pairs are derived, as for any robot of the user's,
because the collision file shipped with its description is TIAGo's."""

from __future__ import annotations

import re

import numpy as np
import pinocchio as pin
import pytest

import mobman_pin as mp
from mobman_pin.control.collision_geometry import pal_collision_parameters
from mobman_pin.model.robots import example_robot_data_share
from mobman_pin.sim.assembly import constraint_stack

ROBOTS = example_robot_data_share() / "example-robot-data" / "robots"


def test_the_collision_file_tiago_pro_ships_names_tiagos_links():
    """Every link its ``collision_parameters.yaml`` names (padding, blacklist) is TIAGo's, and
    none of the arm links among them is TIAGo Pro's: the file cannot be used for it."""
    path = ROBOTS / "tiago_pro_description" / "config" / "collision" / "collision_parameters.yaml"
    _, padded, blacklist = pal_collision_parameters(path)
    named = padded | {link for pair in blacklist for link in pair}
    urdf = lambda d, f: set(re.findall(r'<link name="([^"]+)"', (ROBOTS / d / "robots" / f).read_text()))  # noqa: E731
    pro, tiago = urdf("tiago_pro_description", "tiago_pro.urdf"), urdf("tiago_description", "tiago.urdf")
    arm_links = {n for n in named if n.startswith("arm_")}
    assert arm_links and arm_links <= tiago and not arm_links & pro


@pytest.fixture(scope="module")
def pro_limit():
    sc = mp.tiago_pro_scenario("inertia", limits="qp", duration=2.0)
    limit = next(lim for lim in constraint_stack(sc) if "min_self_distance" in getattr(lim, "groups", ()))
    return sc, limit


def test_tiago_pro_has_self_collision_under_qp_by_default(pro_limit):
    """The working arm against the torso, the head, the base and the other arm; none of a body
    against itself or the arm link it hangs from; the start clear of the distance kept."""
    sc, limit = pro_limit
    names = {(limit.bodies[p.arm].name, limit.bodies[p.body].name) for p in limit.pairs}
    assert any(b.startswith("torso") for _, b in names) and any(b.startswith("arm_left") for _, b in names)
    assert any(b.startswith("base_link") for _, b in names)
    assert ("arm_right_1_link", "arm_right_2_link") not in names
    q, _ = mp.initial_state(sc)
    assert limit.distances(q).min() > sc.limits.collision_margin


def test_the_pro_hulls_contain_its_meshes(pro_limit):
    """The limit's hull distance is a lower bound of coal's on the URDF's own meshes, at random
    arm configurations (hulls contain their meshes)."""
    _, limit = pro_limit
    robot = mp.load_robot("tiago_pro")
    cm = robot.collision_model.copy()
    m = robot.model
    k = {}

    def geometry(body) -> int:  # its own geometry, or one of its joint's (an arm body is their hull)
        if cm.existGeometryName(body.name):
            return cm.getGeometryId(body.name)
        return next(j for j, go in enumerate(cm.geometryObjects) if go.parentJoint == body.joint)

    for i, pair in enumerate(limit.pairs[:40]):
        a, b = geometry(limit.bodies[pair.arm]), geometry(limit.bodies[pair.body])
        k[i] = len(cm.collisionPairs)
        cm.addCollisionPair(pin.CollisionPair(a, b))
    gd, data = pin.GeometryData(cm), m.createData()
    rng = np.random.default_rng(2)
    lo, hi = robot.arm_ranges(unbounded=np.pi)
    for _ in range(20):
        q = np.concatenate([np.zeros(3 + robot.n_wheels), rng.uniform(lo, hi)])
        d = limit.distances(q)
        pin.computeDistances(m, data, cm, gd, robot.to_pinocchio(q))
        for i, kk in k.items():
            assert d[i] <= gd.distanceResults[kk].min_distance + 1e-6


@pytest.mark.slow  # TIAGo Pro under every limit, 2 s, fast engine
def test_tiago_pro_keeps_off_itself(pro_limit):
    sc, _ = pro_limit
    r = mp.simulate(sc, engine="fast")
    m = r.metrics()
    assert m["min_self_distance"] >= sc.limits.collision_margin - 1e-4
    assert m["max_torque_ratio"] <= 1 + 1e-9 and m["peak_velocity_ratio"] <= 1.0
