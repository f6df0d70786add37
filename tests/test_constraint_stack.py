"""The constraint stack of ``limits="qp"``: each limit against an independent computation, the
relaxation by priority, and the limits held over whole runs (the 20 s runs in the slow group)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import mobman_pin as mp
from mobman_pin.control.constraint_stack import (
    VELOCITY_MARGIN,
    JointPositionLimit,
    JointVelocityLimit,
    Priority,
    Rows,
    Stacked,
    relax,
    viable_acceleration_bounds,
)
from mobman_pin.control.limits import LimiterInput, QPLimiter
from mobman_pin.control.self_collision import self_collision_limit
from mobman_pin.sim.assembly import build_controller, initial_state

from _helpers import random_state


# ----------------------------------------------------------------------------- viability bounds
@pytest.mark.quick
@pytest.mark.parametrize("v0", [0.0, 0.5, 2.0, 6.0])
def test_a_joint_driven_at_its_bound_stops_inside_its_range(v0):
    """A double integrator pushed with the largest acceleration the bounds allow, from q = 0 at
    speed v0 towards q_max = 1: it never leaves the range, and it comes to rest there."""
    dt, a_stop, q_max = 1e-3, 4.0, 1.0
    q, v = 0.0, v0
    stop_dist = v0**2 / (2 * a_stop)  # closed form: how far a full stop takes from q = 0
    peak = q
    for _ in range(20000):
        lo, hi = viable_acceleration_bounds(
            np.array([q]), np.array([v]), np.array([-10.0]), np.array([q_max]), np.array([a_stop]), dt
        )
        a = float(np.clip(50.0, lo[0], hi[0]))  # always ask for more than allowed
        q, v = q + dt * v + 0.5 * dt * dt * a, v + dt * a
        peak = max(peak, q)
    assert peak <= q_max + 1e-12
    if stop_dist <= q_max:  # a viable start: it comes to rest at the bound (a step's chatter)
        assert abs(v) < 1e-2 and q_max - 1e-3 <= q <= q_max + 1e-12


@pytest.mark.quick
def test_the_viability_bound_is_the_closed_form_stopping_condition():
    """Where the bound is the viability root, the next state can just stop in the range:
    v'² = 2 a_stop (q_max − q')."""
    rng = np.random.default_rng(4)
    dt = 1e-3
    for _ in range(200):
        q, v, a_stop = rng.uniform(0.0, 0.8), rng.uniform(0.1, 2.0), rng.uniform(1.0, 20.0)
        lo, hi = viable_acceleration_bounds(
            np.array([q]), np.array([v]), np.array([-5.0]), np.array([1.0]), np.array([a_stop]), dt
        )
        a_pos = 2 * (1.0 - q - dt * v) / dt**2
        if hi[0] < a_pos - 1e-6:  # the viability side binds
            qn, vn = q + dt * v + 0.5 * dt * dt * hi[0], v + dt * hi[0]
            if vn > 0:
                assert vn**2 == pytest.approx(2 * a_stop * (1.0 - qn), rel=1e-8, abs=1e-12)
        assert lo[0] < hi[0]


def _step(robot, seed: int):
    sc = (
        mp.tiago_scenario("inertia", duration=0.01)
        if robot.name == "TIAGo"
        else mp.paper_scenario(duration=0.01)
    )
    ctrl = build_controller(sc, robot, limiter=None)
    rng = np.random.default_rng(seed)
    q, dz = initial_state(sc, robot)
    dz = rng.uniform(-1.0, 1.0, robot.h)
    return ctrl.command(0.0, q, dz).limiter_input


@pytest.mark.quick
def test_joint_rows_are_bounds_on_the_accelerations(tiago):
    """G τ ≤ h of the joint limits is exactly lo ≤ z̈ ≤ hi with z̈ = M⁻¹ (τ − C − G)."""
    step = _step(tiago, 1)
    lower, upper = tiago.position_limits
    limit = JointPositionLimit(lower, upper, tiago.tau_limits, 1e-3)
    G, h = limit.rows(step)
    lo, hi = viable_acceleration_bounds(
        step.q[3 + limit.idx], step.dz[limit.idx], limit.lower, limit.upper,
        limit.stopping_accelerations(step), 1e-3,
    )  # fmt: skip
    rng = np.random.default_rng(2)
    for _ in range(50):
        tau = rng.uniform(-1, 1, tiago.h) * tiago.tau_limits
        ddz = np.linalg.solve(step.M, tau - step.CG)[limit.idx]
        inside = bool(np.all(ddz <= hi) and np.all(ddz >= lo))
        assert bool(np.all(G @ tau <= h + 1e-9 * (1 + abs(h)))) == inside
    vel = JointVelocityLimit(tiago.velocity_limits, 1e-3)
    G, h = vel.rows(step)
    tau = np.zeros(tiago.h)
    ddz = np.linalg.solve(step.M, tau - step.CG)
    vnext = step.dz + 1e-3 * ddz
    ok = np.all(np.abs(vnext) <= VELOCITY_MARGIN * tiago.velocity_limits)
    assert bool(np.all(G @ tau <= h)) == bool(ok)


# ----------------------------------------------------------------------------- relaxation
@pytest.mark.quick
def test_relaxation_gives_way_lowest_priority_first():
    """One torque in a box |τ| ≤ 1: a safety row asks τ ≥ 2 (impossible), a velocity row τ ≤ −0.5
    (against it). The safety row is relaxed to what the box allows (τ ≥ 1); then the velocity
    row gives way entirely (τ ≤ 1)."""
    limiter = QPLimiter(np.array([1.0]))
    rows = Stacked(
        G=np.array([[-1.0], [1.0]]),
        h=np.array([-2.0, -0.5]),
        priority=np.array([int(Priority.SAFETY), int(Priority.VELOCITY)]),
        owner=np.array([0, 1]),
    )
    h, level = relax(rows, limiter._slack)
    assert level == Priority.SAFETY
    assert h[0] == pytest.approx(-1.0, abs=1e-6) and h[1] == pytest.approx(1.0, abs=1e-6)


class _Impossible:
    """A safety limit no torque can meet: z̈_0 ≥ 1e6 rad/s²."""

    name, priority = "impossible", Priority.SAFETY

    def rows(self, step):
        Mi = step.Minv[:1]
        return Rows(-Mi, np.array([-1e6]) - Mi @ step.CG)


@pytest.mark.quick
def test_an_impossible_limit_is_relaxed_and_never_raises(paper_robot):
    step = _step(paper_robot, 3)
    limiter = QPLimiter(paper_robot.tau_limits, limits=(_Impossible(),))
    tau, active = limiter.limit(step)
    assert active and np.all(np.abs(tau) <= paper_robot.tau_limits * (1 + 1e-12))
    assert limiter.diagnostics()["limit_relaxed"] == Priority.SAFETY
    # the relaxed row is pushed as far as the box lets it: joint 0 gets its largest torque
    assert tau[0] == pytest.approx(paper_robot.tau_limits[0], rel=1e-6)
    with pytest.raises(mp.InfeasibleError, match=r"the limits \(impossible\) cannot all be met"):
        QPLimiter(paper_robot.tau_limits, fallback="raise", limits=(_Impossible(),)).limit(step)


# ----------------------------------------------------------------------------- self-collision
@pytest.mark.quick
def test_distance_rows_match_finite_differences(tiago):
    """ḋ = Jd ż of each near pair (recovered from its row, G = −Jd M⁻¹) against differences of the
    hull distances along q̇ = S(q) ż: equal to the central difference where the distance is smooth;
    where the closest features switch (a polytope's edge), between the one-sided derivatives."""
    limit = self_collision_limit(tiago, 0.0, 1e-3, activation=0.3)  # (rows from many pairs)
    step = _step(tiago, 5)
    G, _ = limit.rows(step)
    near = np.flatnonzero(limit.distances(step.q) < limit.pair_table[2] + 0.3)
    assert near.size == len(G) > 5
    rate = -G @ step.M @ step.dz
    qdot = tiago.feasible_velocity_matrix(step.q) @ step.dz
    eps = 1e-6
    d0 = limit.distances(step.q)[near]
    fwd = (limit.distances(step.q + eps * qdot)[near] - d0) / eps
    bwd = (d0 - limit.distances(step.q - eps * qdot)[near]) / eps
    smooth = np.abs(fwd - bwd) < 1e-4
    assert smooth.sum() >= len(near) - 2
    np.testing.assert_allclose(rate[smooth], 0.5 * (fwd + bwd)[smooth], rtol=1e-4, atol=1e-6)
    lo, hi = np.minimum(fwd, bwd), np.maximum(fwd, bwd)
    assert np.all((rate >= lo - 1e-5) & (rate <= hi + 1e-5))


@pytest.mark.quick
def test_the_rows_are_the_near_pairs_and_the_bounds_never_exceed_the_distance(tiago):
    """At random arm poses: the spheres' and the boxes' bounds are at most each pair's hull distance
    (coal), the rows are exactly the pairs nearer than ``d_min + activation``, and the recorded
    smallest distance is the exact one over those, a bound (its reach, or the spheres' gap
    beyond it) over the others. The boxes decide at least half the far pairs the spheres leave."""
    from mobman_pin.control.collision_geometry import box_gap

    limit = self_collision_limit(tiago, 0.0, 1e-3)
    (centre, axes, half), (pa, pb, dmin) = limit.boxes, limit.pair_table
    reach, radius = dmin + limit.activation, limit.spheres[1]
    rng = np.random.default_rng(3)
    lower, upper = tiago.position_limits
    data = tiago.model.createData()
    step = _step(tiago, 0)
    passed = decided = near_seen = 0
    for _ in range(40):
        q = step.q.copy()
        q[5:] = rng.uniform(lower[2:], upper[2:])
        d = limit.distances(q)
        pin.forwardKinematics(tiago.model, data, tiago.to_pinocchio(q))
        pose = [data.oMi[int(b.joint)] for b in limit.bodies]
        sc = [P.rotation @ c + P.translation for P, c in zip(pose, limit.spheres[0], strict=True)]
        box = [
            (P.rotation @ c + P.translation, P.rotation @ A, h)
            for P, c, A, h in zip(pose, centre, axes, half, strict=True)
        ]
        pairs = list(zip(pa, pb, strict=True))
        sphere = np.array([np.linalg.norm(sc[a] - sc[b]) - radius[a] - radius[b] for a, b in pairs])
        boxed = np.array([box_gap(*box[a], *box[b]) for a, b in pairs])
        assert np.all(sphere <= d + 1e-9) and np.all(boxed <= d + 1e-9)
        passed += np.sum(sphere < reach)
        decided += np.sum((sphere < reach) & (boxed >= reach))
        G, _ = limit.rows(step._replace(q=q))
        near = d < reach
        near_seen += near.sum()
        assert len(G) == near.sum()
        expected = np.where(near, d, np.maximum(sphere, reach)).min()
        assert limit.diagnostics()["min_self_distance"] == pytest.approx(expected, abs=1e-9)
    assert near_seen > 5 and decided >= (passed - near_seen) / 2  # of the far pairs they pass


@pytest.mark.quick
def test_climbing_the_hulls_edges_finds_every_support_point(tiago):
    """The compiled loop's GJK finds a hull's farthest vertex along a direction by climbing its
    edges (coal's neighbour lists): a vertex no neighbour beats must be the maximum. From random
    starts and directions, the climb reaches the value a scan of every vertex gives."""
    limit = self_collision_limit(tiago, 0.0, 1e-3)
    rng = np.random.default_rng(5)
    for pts, nbrs in zip(limit.hull_vertices(), limit.hull_neighbours(), strict=True):
        assert all(nbrs) and all(0 <= j < len(pts) for n in nbrs for j in n)
        for _ in range(200):
            d = rng.normal(size=3)
            best = int(rng.integers(len(pts)))
            while True:
                nxt = max(nbrs[best], key=lambda j: pts[j] @ d)
                if pts[nxt] @ d <= pts[best] @ d:
                    break
                best = nxt
            assert pts[best] @ d == pytest.approx((pts @ d).max(), abs=1e-12)


def test_hull_distances_never_exceed_the_mesh_distances(tiago):
    """The limit's hulls contain the URDF's collision meshes: at random arm poses, every pair's
    hull distance is at most the distance between the meshes themselves (coal on the URDF)."""
    limit = self_collision_limit(tiago, 0.0, 1e-3)
    cm = tiago.collision_model.copy()
    names = [go.name for go in cm.geometryObjects]
    rng = np.random.default_rng(8)
    lower, upper = tiago.position_limits
    data, gd_pairs = tiago.model.createData(), []
    for a, b, _ in limit.pairs:
        arm_links, body = limit.bodies[a].links, limit.bodies[b].name
        for i, name in enumerate(names):
            if (
                name.rsplit("_", 1)[0] in arm_links
                and cm.geometryObjects[i].parentJoint == limit.bodies[a].joint
            ):
                cm.addCollisionPair(pin.CollisionPair(i, names.index(body)))
                gd_pairs.append((len(gd_pairs), a, b))
    gd = pin.GeometryData(cm)
    for _ in range(5):
        q = np.concatenate([[0.0, 0.0, 0.0, 0.0, 0.0], rng.uniform(lower[2:], upper[2:])])
        hull = dict(zip(((p.arm, p.body) for p in limit.pairs), limit.distances(q), strict=True))
        pin.computeDistances(tiago.model, data, cm, gd, tiago.to_pinocchio(q))
        for k, a, b in gd_pairs:
            assert hull[a, b] <= gd.distanceResults[k].min_distance + 1e-6  # (GJK tolerance)


# ----------------------------------------------------------------------------- whole runs
def _limits_hold(result, robot, tol_q=1e-3):
    m = result.metrics()
    assert m["max_position_violation"] <= tol_q, m["max_position_violation"]
    assert m["peak_velocity_ratio"] <= 1.0, m["peak_velocity_ratio"]
    assert m["max_torque_ratio"] <= 1.0 + 1e-9
    return m


@pytest.mark.slow  # TIAGo under every limit on the reference engine (~10 s)
def test_an_out_of_reach_target_keeps_every_limit():
    """TIAGo's hand asked ±2 m sideways (out of reach), 3 s: the run completes, the joints stay in
    their ranges (to 1e-3 rad), the velocities under their limits, the arm off the torso."""
    r = mp.simulate(
        mp.tiago_scenario("inertia", duration=3.0, limits="qp", ee_amplitude=2.0), engine="reference"
    )
    m = _limits_hold(r, r.robot)
    assert m["min_self_distance"] > 0.0


def test_the_paper_robots_qp_runs_keep_its_velocity_limits():
    """The URDF's 10 rad/s on the arm: arm joint 1 reached 11.4 rad/s under qp before the stack."""
    r = mp.simulate(mp.paper_scenario("inertia", limits="qp", duration=3.0), engine="reference")
    assert np.abs(r.dz).max(axis=0)[2] <= 10.0
    _limits_hold(r, r.robot)


@pytest.mark.slow
@pytest.mark.parametrize("weighting", mp.WEIGHTINGS)
def test_tiago_keeps_every_limit(weighting):
    """The inertia weighting's 20 s on the fast engine (tests/test_engine.py's 'tiago 3d qp' holds
    the two engines equal over 10 s); the others' first 10 s on the reference (the path's reach and
    turns are all in them: its period is 8 s)."""
    inertia = weighting == "inertia"
    sc = mp.tiago_scenario(weighting, limits="qp", duration=20.0 if inertia else 10.0)
    r = mp.simulate(sc, engine="fast" if inertia else "reference")
    m = _limits_hold(r, r.robot)
    assert m["min_self_distance"] > 0.0
    if weighting == "inertia":
        ee = np.linalg.norm(r.ee_error, axis=1)
        assert ee[-1] < 5e-3


@pytest.mark.slow
@pytest.mark.parametrize(
    "overrides", [{"ee_amplitude": 2.0}, {"ee_x0": 0.05, "ee_y0": 0.0}, {"orientation": True}],
    ids=["out of reach", "inside the torso", "6D"],
)  # fmt: skip
def test_tiago_targets_keep_every_limit(overrides):
    """10 s: the out-of-reach and inside-the-torso targets bind from the first second on."""
    r = mp.simulate(mp.tiago_scenario("inertia", limits="qp", duration=10.0, **overrides), engine="reference")
    m = _limits_hold(r, r.robot)
    assert m["min_self_distance"] > 0.0
    # the URDF's own meshes (not the hulls the limit uses) never touch: every 50th step directly
    # (coal on the meshes), and every step through the hulls, which contain them
    limit = self_collision_limit(r.robot, 0.0, 1e-3)
    cm = r.robot.collision_model.copy()
    for a, b, _ in limit.pairs:
        for i, go in enumerate(cm.geometryObjects):
            if go.parentJoint == limit.bodies[a].joint:
                cm.addCollisionPair(pin.CollisionPair(i, cm.getGeometryId(limit.bodies[b].name)))
    gd, data = pin.GeometryData(cm), r.robot.model.createData()
    assert np.nanmin(r.self_distance) > 0.0
    for i in range(0, r.t.size, 50):
        assert not pin.computeCollisions(r.robot.model, data, cm, gd, r.robot.to_pinocchio(r.q[i]), True), (
            r.t[i]
        )


@pytest.mark.slow
@pytest.mark.parametrize("weighting", mp.WEIGHTINGS)
def test_the_paper_robot_keeps_its_velocity_limits_for_20_s(weighting):
    r = mp.simulate(mp.paper_scenario(weighting, limits="qp"), engine="reference")
    assert r.metrics()["peak_velocity_ratio"] <= 1.0


def test_random_states_give_finite_rows(tiago):
    """No NaN from any limit at random states (the viability root, the distances)."""
    rng = np.random.default_rng(0)
    lower, upper = tiago.position_limits
    sc = mp.tiago_scenario("inertia", duration=0.01, limits="qp")
    ctrl = build_controller(sc, tiago)
    for _ in range(10):
        q, dz = random_state(tiago, rng)
        q[5:] = rng.uniform(lower[2:] - 0.2, upper[2:] + 0.2)  # inside and beyond the ranges
        c = ctrl.command(0.0, q, dz)
        for limit in ctrl.limiter.limits:
            G, h = limit.rows(c.limiter_input)
            assert np.all(np.isfinite(G)) and np.all(np.isfinite(h)), limit.name
        assert isinstance(c.limiter_input, LimiterInput)
