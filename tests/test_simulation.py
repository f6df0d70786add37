"""Closed-loop simulation: recording, integration accuracy, the paper's structural facts, files."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

import mobman_pin
from mobman_pin import SimulationError, SimulationResult, paper_scenario, simulate


@pytest.fixture(scope="module")
def short_runs():
    """2 s of the paper scenario for every weighting and both laws (module-scoped: run once)."""
    out = {}
    for w in mobman_pin.WEIGHTINGS:
        for law in ("eq17", "acceleration"):
            out[w, law] = simulate(paper_scenario(w, control_law=law, duration=2.0))
    return out


def test_recorded_shapes(short_runs, paper_robot):
    r = short_runs["inertia", "eq17"]
    n = 2001
    assert r.t.shape == (n,) and r.q.shape == (n, 7) and r.dz.shape == (n, 4) and r.tau.shape == (n, 4)
    assert r.ee_error.shape == (n, 2) and r.platform_error.shape == (n, 2) and r.tau_limits.shape == (4,)
    np.testing.assert_allclose(r.t, 1e-3 * np.arange(n), atol=1e-15)


def test_initial_state_and_recorded_kinematics(short_runs, paper_robot):
    r = short_runs["inertia", "eq17"]
    np.testing.assert_allclose(r.q[0], [0, 0, np.pi / 2, 0, 0, np.pi / 4, -np.pi / 2], atol=1e-15)
    np.testing.assert_array_equal(r.dz[0], 0)
    for i in (0, 500, 2000):
        np.testing.assert_allclose(r.ee[i], paper_robot.end_effector_position(r.q[i]), atol=1e-13)
        np.testing.assert_allclose(r.ee_error[i], r.ee_desired[i] - r.ee[i], atol=1e-15)
        np.testing.assert_allclose(r.platform_error[i], [0.2 * r.t[i], 0.0] - r.q[i, :2], atol=1e-15)


def test_trajectory_stays_on_the_constraint_manifold(short_runs, paper_robot):
    """A(q) q̇ ≈ 0 with q̇ from differences of the recorded q (O(dt²))."""
    r = short_runs["inertia", "eq17"]
    dq = (r.q[2:] - r.q[:-2]) / (2e-3)
    pairs = zip(r.q[1:-1:50], dq[::50], strict=True)
    drift = max(np.abs(paper_robot.constraint_matrix(q) @ v).max() for q, v in pairs)
    assert drift < 1e-4


def test_paper_weighting_equals_inertia_weighting_with_uniform_limits(short_runs):
    """Eq. 13 with L = 10 I is J_M#: the two runs are the same to rounding."""
    for law in ("eq17", "acceleration"):
        a, b = short_runs["paper", law], short_runs["inertia", law]
        np.testing.assert_allclose(a.tau, b.tau, rtol=0, atol=1e-8)
        np.testing.assert_allclose(a.q, b.q, rtol=0, atol=1e-10)


def test_paper_weighting_differs_with_unequal_limits():
    lim = (10.0, 10.0, 10.0, 3.0)
    a = simulate(paper_scenario("paper", duration=0.2, tau_limits=lim))
    b = simulate(paper_scenario("inertia", duration=0.2, tau_limits=lim))
    assert np.abs(a.tau - b.tau).max() > 1e-3


def test_acceleration_law_realizes_the_task_command(short_runs):
    """The recorded task error ‖J z̈ + J̇ż − u_T‖ is zero for every weighting (no limits)."""
    for w in mobman_pin.WEIGHTINGS:
        r = short_runs[w, "acceleration"]
        assert r.task_error.max() < 1e-8 * max(1.0, np.abs(r.u_T).max())
    # ... and for eq. 17 with the inertia weighting, but not with the identity weighting
    assert (
        short_runs["inertia", "eq17"].task_error.max()
        < 1e-7 * np.abs(short_runs["inertia", "eq17"].u_T).max()
    )
    assert short_runs["identity", "eq17"].task_error.max() > 1e-3


def test_rk4_converges_at_fourth_order():
    """The plant: halving the RK4 step divides the error of the final state by ≈ 16."""
    base = dict(duration=0.5, dt=4e-3, control_law="acceleration")
    finals = [simulate(paper_scenario(plant_substeps=s, **base)).q[-1] for s in (1, 2, 4)]
    e1, e2 = np.linalg.norm(finals[0] - finals[2]), np.linalg.norm(finals[1] - finals[2])
    assert e1 > 0 and 8 < e1 / e2 < 40


def test_errors_tend_to_zero_for_inertia_weighting():
    r = simulate(paper_scenario("inertia", duration=8.0))
    ee = np.linalg.norm(r.ee_error, axis=1)
    assert ee[-1] < 1e-3 and ee[-1] < 1e-2 * ee[0]
    pl = np.linalg.norm(r.platform_error, axis=1)
    assert pl[-1] < 0.2 * pl[:2000].max()


@pytest.mark.quick
def test_divergence_raises_with_the_time():
    with pytest.raises(SimulationError, match=r"at t = \d+\.\d+ s"):
        simulate(paper_scenario(duration=3.0, dt=0.1))


@pytest.mark.quick
def test_simulate_rejects_non_scenarios():
    with pytest.raises(mobman_pin.ConfigError, match="Scenario"):
        simulate({"duration": 1})


@pytest.mark.quick
def test_tau_limits_per_joint_must_match_the_robot():
    with pytest.raises(mobman_pin.ConfigError, match="one number or 4 numbers"):
        simulate(paper_scenario(duration=0.01, tau_limits=(10.0, 10.0)))


def test_save_load_round_trip(tmp_path, short_runs):
    r = short_runs["torque", "acceleration"]
    p = r.save(tmp_path / "result.npz")
    back = SimulationResult.load(p)
    for k in ("t", "q", "dz", "tau", "ee_error", "platform_error", "tau_limits"):
        np.testing.assert_array_equal(getattr(back, k), getattr(r, k))
    assert back.scenario == r.scenario
    with np.load(p) as z:  # packed: each series under packed/<name>
        assert {"packed/q", "packed/tau", "packed/ee_error", "tau_limits", "packing"} <= set(z.files)
    plain = r.save(tmp_path / "plain.npz", packed=False)
    with np.load(plain) as z:  # the arrays under the documented names, for np.load
        assert {"t", "q", "dz", "tau", "ee_error", "platform_error", "tau_limits"} <= set(z.files)
        np.testing.assert_array_equal(z["q"], r.q)
    np.testing.assert_array_equal(SimulationResult.load(plain).tau, r.tau)
    assert not [f for f in tmp_path.iterdir() if f.name.endswith(".tmp")]


@pytest.mark.quick
def test_load_rejects_other_files(tmp_path):
    with pytest.raises(mobman_pin.InputError, match="no result file"):
        SimulationResult.load(tmp_path / "missing.npz")
    np.savez(tmp_path / "other.npz", a=np.zeros(3))
    with pytest.raises(mobman_pin.InputError, match="not a mobman_pin result"):
        SimulationResult.load(tmp_path / "other.npz")


def test_csv_export(tmp_path, short_runs, paper_robot):
    r = short_runs["inertia", "eq17"]
    p = r.to_csv(tmp_path / "result.csv", paper_robot.coordinate_names)
    lines = p.read_text().splitlines()
    assert len(lines) == 1 + len(r.t)
    header = lines[0].split(",")
    assert header[0] == "t" and "tau_arm_joint_1" in header and "ee_error_y" in header
    row = np.array(lines[1001].split(","), dtype=float)
    assert row[0] == pytest.approx(r.t[1000])
    assert row[header.index("tau_arm_joint_1")] == pytest.approx(r.tau[1000, 2], rel=1e-9)


def test_save_to_missing_folder_leaves_nothing(tmp_path, short_runs):
    with pytest.raises(mobman_pin.InputError, match="does not exist"):
        short_runs["inertia", "eq17"].save(tmp_path / "nope" / "r.npz")


def test_result_metrics(short_runs):
    m = short_runs["inertia", "eq17"].metrics()
    r = short_runs["inertia", "eq17"]
    assert m["max_torque_ratio"] == pytest.approx(np.max(np.abs(r.tau) / 10.0))
    assert m["ee_final_error"] == pytest.approx(np.linalg.norm(r.ee_error[-1]))


def test_scenario_and_result_pickle(short_runs):
    r = short_runs["inertia", "eq17"]
    back = pickle.loads(pickle.dumps(r))
    np.testing.assert_array_equal(back.tau, r.tau)


def test_tiago_scenario_runs():
    r = simulate(paper_scenario(robot="tiago", initial_arm=None, duration=0.05))
    assert r.q.shape == (51, 12) and np.all(np.isfinite(r.tau))
