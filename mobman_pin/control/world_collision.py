"""World collision: the robot kept off the world's obstacles, as pairs of the collision limit.

The obstacles (:mod:`mobman_pin.model.world`) are convex bodies on the universe (Pinocchio's joint
0: a fixed pose, no motion), so the robot against the world is the limit that keeps the arm off
its own body (:class:`~mobman_pin.control.self_collision.CollisionLimit`) with more pairs — the
same second-order barrier rows at the safety priority, the same broad phase (bounding spheres,
then oriented boxes) and the same C kernel in the compiled loop. One limit holds both: its pairs'
groups record ``min_self_distance`` and ``min_world_distance`` apart.

**The robot's bodies** (:func:`robot_bodies`): each arm joint's links as one hull (as for
self-collision), and every other geometry (base, torso, wheels, casters) as its own hull: the
URDF's collision geometry, and where an arm link has none, the visual geometry of every link
without collision geometry — the paper robot's URDF has collision shapes for its wheels and
casters only, so its platform and its links are their visual boxes. A primitive's hull is its
bounding box.

**Pairs.** Every robot body against every obstacle, keeping ``collision_margin`` [m]. The broad
phase's cost grows with the pairs (one sphere test each, ~2 ns); GJK runs for the few near ones.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..errors import ConfigError
from ..model.registry import robot_from_source
from ..model.robot import MobileManipulator
from ..model.world import Obstacle
from .collision_geometry import Body, joint_frame_vertices, link_of
from .collision_pairs import derived_self_collision
from .self_collision import (
    ACTIVATION_DISTANCE,
    CollisionLimit,
    CollisionPair,
    arm_bodies,
    self_collision_parts,
)

__all__ = ["collision_limit", "obstacle_bodies", "robot_bodies", "start_clearance"]

SELF, WORLD = "min_self_distance", "min_world_distance"


def _visual_model(robot: MobileManipulator) -> pin.GeometryModel | None:
    """The robot's visual geometry, loaded from its source if it was built without it."""
    if robot.visual_model is not None or robot.source is None:
        return robot.visual_model
    return robot_from_source(robot.source, load_geometry=True).visual_model


def _geometries(robot: MobileManipulator) -> pin.GeometryModel:
    """The robot's collision geometry, with the visual geometry of each link that has none."""
    out = pin.GeometryModel()
    have: set[str] = set()
    cm = robot.collision_model
    arm = {robot.model.getJointId(n) for n in robot.arm_joints}
    moved = {go.parentJoint for go in (cm.geometryObjects if cm is not None else ())}
    vm = _visual_model(robot) if arm - moved else None  # an arm link without collision geometry
    for go in cm.geometryObjects if cm is not None else ():
        out.addGeometryObject(go)
        have.add(link_of(go.name))
    for go in vm.geometryObjects if vm is not None else ():
        if link_of(go.name) not in have:
            out.addGeometryObject(go)
    return out


def robot_bodies(robot: MobileManipulator) -> list[Body]:
    """The robot's convex bodies against the world (module docstring): arm hulls, then the rest."""
    geoms = _geometries(robot)
    bodies = arm_bodies(robot, geoms)
    arm_joints = {robot.model.getJointId(n) for n in robot.arm_joints}
    for go in geoms.geometryObjects:
        if go.parentJoint not in arm_joints:
            try:
                points = joint_frame_vertices(go)
            except TypeError:  # a shape without vertices (a plane, a height field): not a body
                continue
            bodies.append(Body(go.name, int(go.parentJoint), frozenset({link_of(go.name)}), points))
    return bodies


def obstacle_bodies(obstacles: tuple[Obstacle, ...]) -> list[Body]:
    """Each obstacle as a body on the universe (joint 0), its vertices in the world."""
    return [Body(f"{o.kind}_{k}", 0, frozenset(), o.vertices()) for k, o in enumerate(obstacles)]


def collision_limit(
    robot: MobileManipulator,
    margin: float,
    obstacles: tuple[Obstacle, ...] = (),
    self_collision: bool = True,
    activation: float = ACTIVATION_DISTANCE,
) -> CollisionLimit | None:
    """The collision limit of a scenario: self-collision where the robot's pairs are known (and
    ``self_collision``), and every robot body against every obstacle; ``None`` if neither."""
    own = None
    if self_collision:
        own = self_collision_parts(robot, margin) or derived_self_collision(robot, margin, robot_bodies)
    bodies, pairs = (list(own[0]), list(own[1])) if own is not None else ([], [])
    groups = (SELF,) if own is not None else ()
    group = [0] * len(pairs)
    if obstacles:
        groups = (*groups, WORLD)
        g = len(groups) - 1
        first = len(bodies)
        bodies += robot_bodies(robot)
        ours = range(first, len(bodies))
        start = len(bodies)
        bodies += obstacle_bodies(tuple(obstacles))
        world = [CollisionPair(a, b, float(margin)) for b in range(start, len(bodies)) for a in ours]
        group += [g] * len(world)
        pairs += world
    if not pairs:
        return None
    name = {(SELF,): "self-collision", (WORLD,): "world collision"}.get(groups, "self- and world collision")
    return CollisionLimit(robot, bodies, pairs, activation, groups=groups, pair_groups=group, name=name)


def start_clearance(limit: CollisionLimit, q: np.ndarray, obstacles: tuple[Obstacle, ...]) -> None:
    """ConfigError naming the obstacle and the robot's body if the robot starts inside an obstacle
    at ``q`` (a distance ≤ 0 between their hulls)."""
    if WORLD not in limit.groups:
        return
    g = limit.groups.index(WORLD)
    d = limit.distances(q)
    for k in np.flatnonzero((limit.pair_groups == g) & (d <= 0.0)):
        a, b = limit.bodies[limit.pairs[k].arm], limit.bodies[limit.pairs[k].body]
        idx = int(b.name.rsplit("_", 1)[1])
        raise ConfigError(
            f"the robot starts inside obstacles[{idx}] ({obstacles[idx]!r}): its {a.name} overlaps it "
            f"by {-d[k] * 1e3:.3g} mm; move the obstacle or the start pose"
        )
