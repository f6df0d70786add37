"""Self-collision pairs for a robot that ships none, found as MoveIt's setup assistant finds them.

TIAGo's pairs and padding are PAL's (:mod:`~mobman_pin.control.self_collision`). For any other
robot with collision geometry (TIAGo Pro, a mounted arm, a URDF of the user's),
:func:`derived_self_collision`
takes the bodies the world sees (:func:`~mobman_pin.control.world_collision.robot_bodies`: one
hull per arm joint, one per geometry of the rest) and pairs each arm body with every other body,
then disables, as the MoveIt Setup Assistant does:

- **adjacent** bodies: an arm body and the body of the link its joint hangs from (the first arm
  link and what it is mounted on; each arm link and the one before it);
- pairs **always in contact**: a hull distance ≤ 0 at every one of :data:`SAMPLES` random arm
  configurations within the joint ranges (seeded: the same pairs every time);
- pairs **never near**: farther apart than :data:`NEVER_NEAR` at every sample (MoveIt's "never in
  collision", with a distance instead of a contact so that the barrier's activation zone is
  kept).

The distance kept is ``collision_margin`` (no padding: the robot ships none). The search takes
about a second per robot and is done once per process.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from ..model.robot import MobileManipulator
from ..model.source import SourceKind
from .collision_geometry import Body
from .self_collision import ACTIVATION_DISTANCE, CollisionLimit, CollisionPair

__all__ = ["NEVER_NEAR", "OWN_RULES", "SAMPLES", "candidate_pairs", "derived_self_collision", "derives_pairs"]

#: The package's own robots, whose self-collision is their own: TIAGo's PAL's pairs, none for the
#: paper's planar arm (the paper has none). TIAGo Pro's pairs are derived: the
#: ``collision_parameters.yaml`` shipped with its description is TIAGo's (it names TIAGo's links,
#: ``arm_4_link``, …, none of which TIAGo Pro's URDF has; tests/test_self_collision_pro.py).
OWN_RULES = ("paper", "tiago", "planar_chain")

#: Random arm configurations the pairs are sorted by.
SAMPLES = 1000
#: A pair farther apart than this at every sample is never near [m].
NEVER_NEAR = 2 * ACTIVATION_DISTANCE


def _parent_link(robot: MobileManipulator, joint_name: str) -> str:
    """The link a joint hangs from (Pinocchio's frame of the joint's parent)."""
    m = robot.model
    frame = m.frames[m.getFrameId(joint_name)]
    return m.frames[frame.parentFrame].name


def candidate_pairs(robot: MobileManipulator, bodies: list[Body]) -> list[tuple[int, int]]:
    """Every arm body against every later body, less the adjacent ones (module docstring)."""
    m = robot.model
    arm_joints = [m.getJointId(n) for n in robot.arm_joints]
    arm = [k for k, b in enumerate(bodies) if b.joint in arm_joints]
    parent_of = {b.joint: _parent_link(robot, m.names[b.joint]) for b in bodies if b.joint in arm_joints}
    out = []
    for ia in arm:
        for ib in range(len(bodies)):
            if ib == ia or (ib in arm and ib < ia):
                continue
            a, b = bodies[ia], bodies[ib]
            below = b.joint in parent_of and parent_of[b.joint] in a.links
            adjacent = parent_of[a.joint] in b.links or below
            if not adjacent and a.joint != b.joint:
                out.append((ia, ib))
    return out


def _samples(robot: MobileManipulator, n: int) -> np.ndarray:
    rng = np.random.default_rng(0)
    lo, hi = robot.arm_ranges(unbounded=math.pi)
    arm = rng.uniform(lo, hi, size=(n, robot.n_arm))
    return np.hstack([np.zeros((n, 3 + robot.n_wheels)), arm])


def derives_pairs(robot: MobileManipulator) -> bool:
    """Whether the robot's self-collision pairs are derived here: every robot with collision
    geometry but the package's own (:data:`OWN_RULES`)."""
    src = robot.source
    own = src is not None and src.kind is SourceKind.REGISTRY and src.name in OWN_RULES
    return robot.collision_model is not None and robot.n_arm > 0 and not own


def derived_self_collision(
    robot: MobileManipulator,
    margin: float,
    bodies_of: Callable[[MobileManipulator], list[Body]],
    samples: int = SAMPLES,
) -> tuple[list[Body], list[CollisionPair]] | None:
    """The bodies (``bodies_of(robot)``) and pairs of a robot's self-collision limit (module
    docstring), or ``None`` if it has no collision geometry or no pair survives."""
    if not derives_pairs(robot):
        return None
    bodies, kept = _derived(robot, bodies_of, samples)
    if not kept:
        return None
    return bodies, [CollisionPair(a, b, float(margin)) for a, b in kept]


#: What the search found, by the robot's description and the samples.
_FOUND: dict[tuple[str, int], tuple[list[Body], tuple]] = {}


def _search(robot: MobileManipulator, bodies_of, samples: int) -> tuple[list[Body], tuple]:
    bodies = bodies_of(robot)
    pairs = candidate_pairs(robot, bodies)
    if not pairs:
        return bodies, ()
    probe = CollisionLimit(robot, bodies, [CollisionPair(a, b, 0.0) for a, b in pairs], 0.0)
    d = np.array([probe.distances(q) for q in _samples(robot, samples)])
    always = (d <= 0.0).all(axis=0)
    never = (d > NEVER_NEAR).all(axis=0)
    return bodies, tuple(p for p, a, n in zip(pairs, always, never, strict=True) if not (a or n))


def _derived(robot: MobileManipulator, bodies_of, samples: int) -> tuple[list[Body], tuple]:
    if robot.source is None:
        return _search(robot, bodies_of, samples)
    key = (robot.source.to_json(), samples)
    if key not in _FOUND:
        _FOUND[key] = _search(robot, bodies_of, samples)
    return _FOUND[key]
