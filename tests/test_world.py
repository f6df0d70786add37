"""The world (issue 32): obstacles, world collision as a limit, the same world on MuJoCo, and
waypoint tasks. Independent checks: closed-form distances, the round shapes inside their
polytopes, finite differences of the waypoint profile, a plant that counts contacts itself."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.spatial import ConvexHull

import mobman_pin as mp
from mobman_pin.control.world_collision import collision_limit
from mobman_pin.errors import ConfigError
from mobman_pin.model.world import obstacles_of, save_scene

PILLAR_EARLY = mp.Cylinder(0.04, 1.0, (0.69, 0.80, 0.5))  # on the paper hand's path at t ≈ 2 s


# ------------------------------------------------------------------ shapes and scene files
@pytest.mark.parametrize(
    "make, match",
    [
        (lambda: mp.Box((-0.1, 1, 1), (0, 0, 0)), "Box size"),
        (lambda: mp.Box((1, 1), (0, 0, 0)), "Box size"),
        (lambda: mp.Cylinder(0.1, 0.0, (0, 0, 0)), "Cylinder length"),
        (lambda: mp.Sphere(0.1, (0, math.nan, 0)), "Sphere pos"),
        (lambda: mp.Box((1, 1, 1), (0, 0, 0), rpy=(0, math.inf, 0)), "Box rpy"),
        (lambda: obstacles_of([{"type": "cone"}]), "unknown type 'cone'"),
        (lambda: obstacles_of([{"type": "sphere", "radius": 1.0}]), r"obstacles\[0\] \(sphere\) needs"),
        (lambda: obstacles_of(3.0), "must be a list"),
    ],
)
def test_bad_obstacles_are_one_line_errors(make, match):
    with pytest.raises(ConfigError, match=match) as info:
        make()
    assert "\n" not in str(info.value)


def test_round_shapes_lie_inside_their_polytopes():
    """Every point of the true surface is inside the polytope the limit sees (conservative), and
    the polytope reaches out by at most the documented share of the radius."""
    rng = np.random.default_rng(0)
    u = rng.normal(size=(4000, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    sphere = mp.Sphere(0.3, (1.0, -2.0, 0.5))
    cyl = mp.Cylinder(0.2, 1.0, (0.0, 1.0, 0.5), rpy=(0.3, -0.2, 0.7))
    a = rng.uniform(0, 2 * np.pi, 4000)
    z = rng.uniform(-0.5, 0.5, 4000)
    ring = np.column_stack([0.2 * np.cos(a), 0.2 * np.sin(a), z]) @ cyl.rotation.T + cyl.pos
    for shape, surface, reach in ((sphere, 0.3 * u + sphere.pos, 0.031), (cyl, ring, 0.0086)):
        hull = ConvexHull(shape.vertices())
        inside = surface @ hull.equations[:, :3].T + hull.equations[:, 3]
        assert inside.max() <= 1e-12
        r = shape.radius
        far = np.linalg.norm(shape.vertices() - shape.pos, axis=1).max()
        assert far <= r * (1 + reach) * (1 + 1e-9) or shape.kind == "cylinder"


def test_scene_files_round_trip(tmp_path):
    scene = (mp.Box((1.0, 0.5, 0.75), (1.0, 0.5, 0.375), rpy=(0, 0, 0.3)), mp.Sphere(0.1, (0, 1, 1)))
    save_scene(scene, tmp_path / "scene.json")
    assert mp.load_scene(tmp_path / "scene.json") == scene
    yaml = "- type: box\n  size: [1.0, 0.5, 0.75]\n  pos: [1.0, 0.5, 0.375]\n  rpy: [0, 0, 0.3]\n"
    (tmp_path / "scene.yaml").write_text(yaml + "- {type: sphere, radius: 0.1, pos: [0, 1, 1]}\n")
    assert mp.load_scene(tmp_path / "scene.yaml") == scene
    (tmp_path / "bad.json").write_text("[{")
    with pytest.raises(ConfigError, match="cannot be parsed"):
        mp.load_scene(tmp_path / "bad.json")


def test_obstacles_are_saved_and_reloaded_with_the_result(tmp_path):
    sc = mp.paper_scenario("inertia", duration=0.2, obstacles=[PILLAR_EARLY])
    assert mp.Scenario.from_json(sc.to_json()) == sc
    r = mp.simulate(sc, engine="reference")
    r.save(tmp_path / "r.npz")
    back = mp.SimulationResult.load(tmp_path / "r.npz")
    assert back.scenario.world.obstacles == (PILLAR_EARLY,)


def test_a_robot_that_starts_inside_an_obstacle_is_refused():
    with pytest.raises(ConfigError, match=r"starts inside obstacles\[1\].*arm_link_1"):
        mp.simulate(
            mp.paper_scenario(
                duration=0.1, obstacles=[mp.Sphere(0.1, (5, 5, 1)), mp.Box((0.2, 0.2, 0.2), (0, 0.3, 0.2))]
            )
        )


# ------------------------------------------------------------------ the limit
def test_world_distance_is_the_closed_form_between_boxes():
    """The paper robot's platform (its URDF box, 0.46 × 0.30 × 0.12 m, centre 0.1208 m up) and a
    box ahead of it, face to face: 0.5 − 0.23 m."""
    robot = mp.load_robot("paper")
    box = mp.Box((0.2, 0.2, 0.1), (0.6, 0.0, 0.12))
    limit = collision_limit(robot, 0.0, (box,), self_collision=False)
    q = np.zeros(robot.nq)
    q[5] = np.pi / 2  # the arm sideways, out of the way
    d = {limit.bodies[p.arm].name: dk for p, dk in zip(limit.pairs, limit.distances(q), strict=True)}
    np.testing.assert_allclose(d["base_link_0"], 0.6 - 0.1 - 0.23, atol=1e-9)


def test_the_hand_keeps_clear_of_a_pillar_and_returns():
    """The reference engine: the pillar stands on the hand's path at t ≈ 2 s; never nearer than
    the margin (1 mm of tolerance), the task gives way, and the hand is back within 1 mm 2 s
    after."""
    sc = mp.paper_scenario("inertia", limits="qp", duration=5.0, obstacles=[PILLAR_EARLY])
    r = mp.simulate(sc, engine="reference")
    free = mp.simulate(sc.replace(limits=None), engine="reference")
    margin = sc.limits.collision_margin
    assert r.world_distance.min() >= margin - 1e-3
    assert np.nanmin(free.world_distance) < 0.0  # without the limit: the arm goes through the pillar
    ee = np.linalg.norm(r.ee_error, axis=1)
    near = np.flatnonzero(r.world_distance < margin + 0.08)
    assert ee[near].max() > 5e-3  # the task gave way
    assert ee[r.t >= r.t[near[-1]] + 2.0].max() < 1e-3
    assert r.torque_ratio.max() <= 1 + 1e-9
    assert r.metrics()["min_world_distance"] == pytest.approx(r.world_distance.min())


@pytest.mark.slow
def test_world_collision_in_the_compiled_loop_is_the_reference():
    sc = mp.paper_scenario(
        "inertia", limits="qp", duration=4.0, obstacles=[PILLAR_EARLY, mp.Sphere(0.05, (3, 3, 1))]
    )
    ref, fast = mp.simulate(sc, engine="reference"), mp.simulate(sc, engine="compiled")
    assert fast.engine == "compiled"
    np.testing.assert_allclose(fast.q, ref.q, atol=1e-8)
    np.testing.assert_allclose(
        fast.diagnostics["min_world_distance"], ref.diagnostics["min_world_distance"], atol=1e-8
    )


@pytest.mark.slow
def test_tiago_among_ten_obstacles_in_the_compiled_loop_is_the_reference():
    """Every limit of TIAGo's stack among 10 obstacles (the benchmark's scene), 5 s."""
    from mobman_pin.sim.world_scenarios import cluttered_scene

    sc = mp.tiago_scenario("inertia", limits="qp", obstacles=cluttered_scene(10), duration=5.0)
    ref, fast = mp.simulate(sc, engine="reference"), mp.simulate(sc, engine="compiled")
    assert fast.engine == "compiled"
    np.testing.assert_allclose(fast.q, ref.q, atol=1e-8)
    np.testing.assert_allclose(fast.world_distance, ref.world_distance, atol=1e-8)


def test_mujoco_counts_contacts_with_an_obstacle_it_was_driven_into():
    """MuJoCo's own contacts: with no limit the arm sweeps through the pillar (contacts), under
    qp it keeps clear (none)."""
    pytest.importorskip("mujoco")
    counts = {}
    for limits in (None, "qp"):
        sc = mp.paper_scenario(
            "inertia", limits=limits, duration=3.0, plant="mujoco", obstacles=[PILLAR_EARLY]
        )
        counts[limits] = mp.simulate(sc).diagnostics["world_contacts"].max()
    assert counts[None] > 0 and counts["qp"] == 0


# ------------------------------------------------------------------ waypoints
def _waypoints():
    return mp.Waypoints(
        [0.0, 1.0, 2.0, 3.5, 5.0],
        [[0.55, -0.15, 0.72], [0.6, -0.1, 0.8], [0.6, -0.1, 0.8], [0.65, 0.05, 0.9], [0.5, 0.0, 0.75]],
    )


def test_waypoints_are_passed_at_their_times_with_exact_rates():
    w = _waypoints()
    for k, tk in enumerate(w.t):
        np.testing.assert_allclose(w.task_at(tk)[0], w.hand[k], atol=1e-15)
    h = 1e-4
    t = np.linspace(0.05, 4.95, 200)
    t = t[np.min(np.abs(t[:, None] - w.t[None, :]), axis=1) > 1e-3]  # away from the knots (jerk jumps)
    xm, x0, xp = (w.task(t + s) for s in (-h, 0.0, h))
    np.testing.assert_allclose((xp.x - xm.x) / (2 * h), x0.dx, atol=1e-7)
    np.testing.assert_allclose((xp.dx - xm.dx) / (2 * h), x0.ddx, atol=1e-6)
    # C²: velocity and acceleration vanish at every waypoint
    r = w.task(w.t)
    assert np.abs(r.dx).max() < 1e-15 and np.abs(r.ddx).max() < 1e-12


@pytest.mark.parametrize(
    "args, match",
    [
        (([0, 2, 1], [[0, 0]] * 3), "times must increase"),
        (([0], [[0, 0]]), "at least 2"),
        (([0, 1], [[0, math.nan], [1, 1]]), "finite"),
        (([0, 1], [[0, 0], [1, 1], [2, 2]]), "3 rows for 2 times"),
        (([0, 1], [[0, 0, 0, 0], [1, 1, 1, 1]]), "2 or 3 numbers"),
        (([0, 1], [[0, 0], [1, 1]], None, [[0, 0, 0], [0, 0, 0]]), "orientation needs a 3D hand"),
    ],
)
def test_bad_waypoints_are_one_line_errors(args, match):
    with pytest.raises(ConfigError, match=match) as info:
        mp.Waypoints(*args)
    assert "\n" not in str(info.value)


def test_waypoint_files_and_scenarios(tmp_path):
    w = mp.Waypoints([0, 1, 2], [[0.5, 0.3], [0.6, 0.4], [0.5, 0.5]], base=[[0, 0], [0.1, 0], [0.2, 0]])
    (tmp_path / "w.json").write_text(json.dumps(w.to_dict()))
    (tmp_path / "w.csv").write_text("t,x,y,base_x,base_y\n0,0.5,0.3,0,0\n1,0.6,0.4,0.1,0\n2,0.5,0.5,0.2,0\n")
    assert mp.load_waypoints(tmp_path / "w.json") == w == mp.load_waypoints(tmp_path / "w.csv")
    sc = mp.paper_scenario(trajectory=str(tmp_path / "w.csv"), duration=2.0)
    assert sc.trajectory == w and mp.Scenario.from_json(sc.to_json()) == sc
    with pytest.raises(ConfigError, match="ee_speed is a number of the paper's trajectory"):
        sc.replace(ee_speed=0.3)


def test_one_program_serves_any_waypoints_of_the_same_count(monkeypatch):
    from mobman_pin.sim.engine import loading

    a = mp.Waypoints([0, 1, 2], [[0.5, 0.3], [0.6, 0.4], [0.5, 0.5]])
    b = mp.Waypoints([0, 0.7, 2], [[0.4, 0.3], [0.7, 0.45], [0.6, 0.5]])
    built = []
    build = loading.build_program
    monkeypatch.setattr(loading, "build_program", lambda *x, **k: built.append(1) or build(*x, **k))
    monkeypatch.setattr(loading, "_PROGRAMS", {})
    runs = [mp.simulate(mp.paper_scenario(trajectory=w, duration=2.0), engine="vm") for w in (a, b)]
    assert len(built) <= 1  # traced once (or loaded from the disk cache), then the same program
    ref = mp.simulate(mp.paper_scenario(trajectory=b, duration=2.0), engine="reference")
    np.testing.assert_allclose(runs[1].q, ref.q, atol=1e-9)
    np.testing.assert_allclose(runs[1].ee_desired, b.task(runs[1].t).x, atol=1e-15)


def test_a_waypoint_out_of_reach_gives_a_relaxed_run_not_an_error():
    w = mp.Waypoints([0, 1, 2], [[0.5, 0.3], [5.0, 5.0], [5.0, 5.0]])  # the base asked to stay
    r = mp.simulate(mp.paper_scenario(trajectory=w, limits="qp", duration=2.0), engine="reference")
    assert r.torque_ratio.max() <= 1 + 1e-9 and np.isfinite(r.q).all()
    assert np.linalg.norm(r.ee_error[-1]) > 1.0


@pytest.mark.slow
def test_tiago_passes_five_3d_waypoints_within_a_millimetre():
    w = _waypoints()
    r = mp.simulate(mp.tiago_scenario("inertia", limits="qp", trajectory=w, duration=5.0), engine="reference")
    for k, tk in enumerate(w.t):
        i = round(float(tk) / r.scenario.dt)
        assert np.linalg.norm(r.ee[i] - w.hand[k]) < 1e-3, tk


@pytest.mark.slow
@pytest.mark.parametrize("plant", ["ideal", "mujoco"])
def test_the_table_scenario_holds_every_waypoint_and_every_limit(plant):
    if plant == "mujoco":
        pytest.importorskip("mujoco")
    sc = mp.tiago_table_scenario(plant=plant)
    r = mp.simulate(sc)
    from mobman_pin.studies.claims import run_metrics

    m = run_metrics(r)
    assert m["hold_error"] < 1e-3
    assert m["min_world_distance"] >= sc.limits.collision_margin - 1e-3
    assert m["min_self_distance"] > 0 and m["max_position_violation"] <= 1e-3
    assert m["peak_velocity_ratio"] <= 1.0 and m["max_torque_ratio"] <= 1 + 1e-9
    assert m.get("world_contacts", 0.0) == 0.0
