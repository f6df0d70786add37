"""TIAGo in 3D: task Jacobians of dimension 3 and 6 by finite differences, energy with gravity,
the arm's gravity torques against the unreduced model, and the 3D scenario tracking its path."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import mobman_pin as mp
from mobman_pin.model.robots import example_robot_data_share
from mobman_pin.sim.plant import IdealPlant
from mobman_pin.sim.presets import TIAGO_HAND_ORIENTATION, TIAGO_HAND_START, tiago_scenario

from _helpers import random_state


@pytest.fixture(scope="module")
def tiago():
    return mp.load_robot("tiago")


def _pose(robot, q):
    d = robot.dynamics(q, np.zeros(robot.h), 6)
    return d.x_ee, d.R_ee


@pytest.mark.parametrize("m", [3, 6])
def test_task_jacobian_and_jdot_by_finite_differences(tiago, m):
    rng = np.random.default_rng(11)
    eps = 1e-6
    for _ in range(4):
        q, dz = random_state(tiago, rng, speed=1.0)
        d = tiago.dynamics(q, dz, m)
        assert d.J.shape == (m, tiago.h) and d.Jdot_dz.shape == (m,)
        qd = tiago.qdot(q, dz)
        (p1, R1), (p0, R0) = _pose(tiago, q + eps * qd), _pose(tiago, q - eps * qd)
        rate = (p1 - p0) / (2 * eps)
        if m == 6:
            rate = np.concatenate([rate, pin.log3(R1 @ R0.T) / (2 * eps)])  # ω, world axes
        np.testing.assert_allclose(d.J @ dz, rate, atol=1e-7)
        Jp = tiago.dynamics(q + eps * qd, dz, m).J @ dz
        Jm = tiago.dynamics(q - eps * qd, dz, m).J @ dz
        np.testing.assert_allclose(d.Jdot_dz, (Jp - Jm) / (2 * eps), atol=1e-6)


def test_the_planar_task_is_the_first_two_rows(tiago):
    q, dz = random_state(tiago, np.random.default_rng(1))
    d2, d3 = tiago.dynamics(q, dz), tiago.dynamics(q, dz, 3)
    np.testing.assert_array_equal(d2.J, d3.J[:2])
    np.testing.assert_array_equal(d2.Jdot_dz, d3.Jdot_dz[:2])
    with pytest.raises(mp.InputError, match="task_dim must be one of"):
        tiago.dynamics(q, dz, 4)


def test_gravity_torques_equal_the_unreduced_models(tiago):
    """TIAGo with every joint (torso, head, hand free, at neutral): its generalized gravity on the
    arm joints is the reduced model's G (Pinocchio's computeGeneralizedGravity on another model)."""
    share = example_robot_data_share()
    urdf = share / "example-robot-data" / "robots" / "tiago_description" / "robots" / "tiago.urdf"
    full = pin.buildModelFromUrdf(str(urdf), pin.JointModelPlanar())
    data = full.createData()
    rng = np.random.default_rng(5)
    for _ in range(5):
        q, dz = random_state(tiago, rng)
        qf = pin.neutral(full)
        p = full.joints[1].idx_q
        qf[p : p + 4] = q[0], q[1], np.cos(q[2]), np.sin(q[2])
        for k, name in enumerate(tiago.coordinate_names[3:]):
            jm = full.joints[full.getJointId(name)]
            angle = q[3 + k]
            if jm.nq == 2:
                qf[jm.idx_q : jm.idx_q + 2] = np.cos(angle), np.sin(angle)
            else:
                qf[jm.idx_q] = angle
        g = pin.computeGeneralizedGravity(full, data, qf)
        arm = [full.joints[full.getJointId(n)].idx_v for n in tiago.arm_joints]
        G = tiago.dynamics(q, dz).G
        np.testing.assert_allclose(G[2:], g[arm], rtol=1e-12, atol=1e-12)
        assert np.abs(G[2:]).max() > 1.0  # gravity does act on the arm
        np.testing.assert_allclose(G[:2], 0.0, atol=1e-12)  # and does no work on the wheels


def _energies(robot, q, dz):
    T = robot.kinetic_energy(q, dz)
    V = pin.computePotentialEnergy(robot.model, robot.model.createData(), robot.to_pinocchio(q))
    return T, V


def _run(robot, q, dz, hold: bool, dt: float, duration: float):
    plant = IdealPlant(robot, substeps=4)
    plant.reset(q, dz)
    for _ in range(round(duration / dt)):
        qk, _ = plant.state()
        tau = robot.dynamics(qk, np.zeros(robot.h)).G if hold else np.zeros(robot.h)
        plant.step(tau, dt)
    return _energies(robot, *plant.state())


def test_energy_with_gravity_is_conserved_by_the_plant(tiago):
    """τ = 0: kinetic + potential energy is conserved (to the integrator's error)."""
    q, dz = random_state(tiago, np.random.default_rng(8), speed=0.5)
    T0, V0 = _energies(tiago, q, dz)
    T1, V1 = _run(tiago, q, dz, False, 1e-3, 0.5)
    assert T1 + V1 == pytest.approx(T0 + V0, rel=1e-8, abs=1e-8)
    assert abs(V1 - V0) > 1e-3  # the arm did fall: the check is not trivial


def test_gravity_compensation_keeps_the_kinetic_energy():
    """τ = G(q), held over each control period: T is conserved up to the hold's first-order error,
    which shrinks tenfold with a tenfold shorter period."""
    robot = mp.load_robot("tiago")
    q, dz = random_state(robot, np.random.default_rng(8), speed=0.5)
    T0, _ = _energies(robot, q, dz)
    drift = [abs(_run(robot, q, dz, True, dt, 0.2)[0] - T0) / T0 for dt in (1e-3, 1e-4)]
    assert drift[0] < 1e-3 and 5 < drift[0] / drift[1] < 20, drift


def test_the_scenario_starts_at_the_hand():
    sc = tiago_scenario()
    robot = mp.load_robot("tiago")
    q, _ = mp.initial_state(sc, robot)
    x, R = _pose(robot, q)
    np.testing.assert_allclose(x, TIAGO_HAND_START, atol=1e-3)
    np.testing.assert_allclose(pin.log3(R), TIAGO_HAND_ORIENTATION, atol=1e-3)
    assert sc.trajectory.task_dim == 3 and tiago_scenario(orientation=True).trajectory.task_dim == 6
    ref = sc.trajectory.task(np.linspace(0, 20, 2001)).x
    assert np.ptp(ref[:, 2]) >= 0.2 - 1e-9 and np.ptp(ref[:, 1]) >= 0.2 - 1e-9  # ±10 cm in z and y


@pytest.mark.parametrize("limits", [None, pytest.param("qp", marks=pytest.mark.slow)])
def test_tiago_follows_the_3d_path(limits):
    r = mp.simulate(tiago_scenario(duration=10.0, limits=limits))
    assert r.ee.shape[1] == 3 and r.ee_desired.shape[1] == 3
    ee = np.linalg.norm(r.ee_error, axis=1)
    assert ee[r.t >= 9.0].max() < 5e-3
    assert r.torque_ratio.max() <= 1 + 1e-9
    assert np.abs(r.tau[:, 2:]).max() > 10.0  # the arm holds itself up against gravity


def test_tiago_holds_the_hand_orientation_too():
    r = mp.simulate(tiago_scenario(duration=3.0, orientation=True))
    assert r.ee_error.shape[1] == 6
    assert np.linalg.norm(r.ee_error[r.t >= 2.0], axis=1).max() < 5e-3


def test_the_cli_runs_tiagos_scenario(tmp_path):
    from mobman_pin.cli import main

    assert (
        main(
            ["simulate", "--robot", "tiago", "--out", str(tmp_path), "--duration", "0.2", "--quiet", "--csv"]
        )
        == 0
    )
    r = mp.SimulationResult.load(tmp_path / "result.npz")
    assert r.scenario.robot.name == "tiago" and r.ee.shape[1] == 3
    assert "ee_z_desired" in (tmp_path / "result.csv").read_text().splitlines()[0]


@pytest.mark.parametrize("m", [3, 6])
def test_both_limit_mechanisms_hold_for_a_3d_and_a_6d_task(tiago, m):
    """TIAGo's limits against a law that asks far too much: both mechanisms return admissible
    torques; the QP's task acceleration is the best achievable (scipy's bounded least squares)."""
    from scipy.optimize import lsq_linear

    from mobman_pin.control.limits import LimiterInput, make_limiter
    from mobman_pin.control.redundancy import resolve
    from mobman_pin.control.task_space import law_terms

    rng = np.random.default_rng(21)
    lim = tiago.tau_limits
    for _ in range(5):
        q, dz = random_state(tiago, rng, speed=0.5)
        d = tiago.dynamics(q, dz, m)
        Minv = np.linalg.inv(d.M)
        CG = d.C + d.G
        terms = law_terms("acceleration", d.M, CG, d.J, d.Jdot_dz, Minv, resolve("inertia", d.J, Minv, lim))
        ddx_d, fb, u_N = rng.normal(size=m), 300.0 * rng.normal(size=m), 300.0 * rng.normal(size=tiago.h)
        tau_law = terms.torque(ddx_d + fb, u_N)
        assert np.any(np.abs(tau_law) > lim)  # the law asks too much
        step = LimiterInput(0.0, q, dz, tau_law, terms, ddx_d, fb, u_N, d.M, Minv, CG, d.J, d.Jdot_dz)
        for mech in ("scale", "qp"):
            out = make_limiter(mech, lim, fallback="clip").limit(step)
            assert np.all(np.abs(out.tau) <= lim * (1 + 1e-9)) and out.active
        out = make_limiter("qp", lim).limit(step)
        A = d.J @ Minv
        b = ddx_d + fb - d.Jdot_dz + A @ CG
        best = lsq_linear(A, b, bounds=(-lim, lim), method="bvls", tol=1e-12).x
        assert np.linalg.norm(A @ out.tau - b) <= np.linalg.norm(A @ best - b) + 1e-6 * max(
            1.0, np.linalg.norm(b)
        )


def test_the_tiago_page_quotes_the_paper_weighting_run_as_it_ends():
    """docs/tiago.md states when the paper's weighting diverges on TIAGo without limits: the time
    (2 decimals) is what the run gives now, and the run up to there comes with the error."""
    page = (Path(__file__).parents[1] / "docs" / "tiago.md").read_text(encoding="utf-8")
    with pytest.raises(mp.SimulationError) as err:
        mp.simulate(mp.tiago_scenario("paper"), engine="reference")
    assert err.value.result is not None and err.value.result.t[-1] > 4.0
    t_end = float(re.search(r"t = ([0-9.]+) s", str(err.value)).group(1))
    assert f"diverged at {t_end:.2f} s" in page


def _null_space_measures(result, weighting, times):
    """At ``times``: the task leak ‖J − W⁻¹ J̄ᵀ M‖ of eq. 17 (0 when eq. 18 holds) and the smallest
    eigenvalue of the symmetric part of the arm's block of N̄ᵀ M (≥ 0 when the null-space damping
    is dissipative), from the dynamics and the pseudo-inverse of eq. 13 written out here."""
    robot, out = result.robot, []
    L2 = result.tau_limits**2
    for t in times:
        i = round(t / result.scenario.dt)
        d = robot.dynamics(result.q[i], result.dz[i], 3)
        Minv = np.linalg.inv(d.M)
        Qinv = {"inertia": Minv, "paper": L2[:, None] * Minv}[weighting]  # (M L⁻²)⁻¹ = L² M⁻¹
        Jbar = Qinv @ d.J.T @ np.linalg.inv(d.J @ Qinv @ d.J.T)
        Nbar = np.eye(robot.h) - Jbar @ d.J
        W = np.linalg.inv(d.J @ Minv @ d.J.T)
        leak = np.linalg.norm(d.J - np.linalg.inv(W) @ Jbar.T @ d.M, 2)
        A = (Nbar.T @ d.M)[2:, 2:]
        out.append((leak, np.linalg.eigvalsh(0.5 * (A + A.T))[0]))
    return np.array(out)


@pytest.mark.slow  # 5 s of TIAGo on the reference engine (~7 s)
def test_why_eq_13_diverges_on_tiago():
    """docs/tiago.md: with TIAGo's unequal limits eq. 13's Q = M L⁻² is not symmetric; the null
    space leaks into the task (growing) and the null-space damping is not dissipative, where the
    inertia weighting has neither."""
    page = (Path(__file__).parents[1] / "docs" / "tiago.md").read_text(encoding="utf-8")
    times = (1.0, 3.0, 4.0)
    paper = mp.simulate(mp.tiago_scenario("paper", duration=4.0), engine="reference")
    inertia = mp.simulate(mp.tiago_scenario("inertia", duration=4.0), engine="reference")
    p, m = _null_space_measures(paper, "paper", times), _null_space_measures(inertia, "inertia", times)
    assert np.all(m[:, 0] < 1e-9) and np.all(m[:, 1] > -1e-9)
    assert np.all(p[:, 1] < -0.05) and p[2, 0] > 1.5 * p[0, 0]
    for (leak, _), t in zip(p, times, strict=True):
        assert f"{leak:.2f} at {t:g} s" in page
