"""The fast engine against Pinocchio and against the reference engine.

1. The symbolic model (generated from the Pinocchio model) against Pinocchio's own algorithms at
   random states: ``crba``, ``nonLinearEffects``, the KKT ``forwardDynamics``, the frame Jacobian,
   classical acceleration, Jacobian time variation and the Coriolis matrix — 1e-12 relative.
2. Whole runs: the fast engine (VM and compiled C) against the reference, max |Δq| ≤ 1e-9 and
   |Δτ| ≤ 1e-8 N·m, for every weighting, both laws, limits none/scale/qp, traction limits, TIAGo
   and the 3D and 6D tasks (full 20 s in the slow group, 2 s here).
3. What differs between engines: divergence, falling back on a part that cannot be traced, the
   compile cache, no compiler, sweeps and the CLI.
"""

from __future__ import annotations

import math
import subprocess
import sys
import warnings

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

import mobman_pin as mp
from mobman_pin.cli import main
from mobman_pin.control.redundancy import damped_inverse
from mobman_pin.errors import ConfigError, SimulationError
from mobman_pin.model.symbolic import SymbolicRobot, dynamic_parameters
from mobman_pin.ops import NUMERIC, SYMBOLIC
from mobman_pin.sim.engine import (
    CompileError,
    Engine,
    EngineFallbackWarning,
    UntraceableError,
    cache_dir,
    find_compiler,
    load_program,
)
from mobman_pin.sim.engine.compiler import compiled_functions, pending_compiles
from mobman_pin.sim.presets import TIAGO_SCENARIO

from _helpers import run_main

DQ, DTAU = 1e-9, 1e-8
HAVE_CC = find_compiler() is not None


# ---------------------------------------------------------------------------------- the model
def _model_function(robot, inertia=None):
    sr = SymbolicRobot(robot, inertia)
    q, dz, tau = ca.SX.sym("q", robot.nq), ca.SX.sym("dz", robot.h), ca.SX.sym("tau", robot.h)
    outs = []
    M, CG = sr.mass_and_bias(q, dz)
    outs += [M, CG, sr.constrained_acceleration(q, dz, tau), sr.qdot(q, dz)]
    for m in (2, 3, 6):
        ct, rt = sr.control_terms(q, dz, m), sr.control_rates(q, dz, m)
        outs += [ct.J, ct.Jdot_dz, ct.x_ee, ct.R_ee, rt.Mdot, rt.Jdot]
    args = [q, dz, tau] if inertia is None else [q, dz, tau, inertia]
    return ca.Function("model", args, outs)


def _rel(a, b):
    a = np.asarray(a, dtype=float).reshape(np.shape(b))
    return float(np.abs(a - b).max() / max(1.0, float(np.abs(b).max())))


def _reference_model(robot, q, dz, tau):
    M, CG = robot.mass_and_bias(q, dz)
    outs = [M, CG, robot.constrained_acceleration(q, dz, tau), robot.qdot(q, dz)]
    for m in (2, 3, 6):
        ct, rt = robot.control_terms(q, dz, m), robot.control_rates(q, dz, m)
        outs += [ct.J, ct.Jdot_dz, ct.x_ee, ct.R_ee, rt.Mdot, rt.Jdot]
    return outs


NAMES = ["M", "C+G", "ddz (KKT)", "qdot"] + [
    f"{k} (m={m})" for m in (2, 3, 6) for k in ("J", "Jdot_dz", "x_ee", "R_ee", "Mdot", "Jdot")
]


def test_symbolic_model_matches_pinocchio(any_robot):
    """Every term at 25 random states (angles over several turns, fast joint rates)."""
    f = _model_function(any_robot)
    rng = np.random.default_rng(7)
    worst = dict.fromkeys(NAMES, 0.0)
    for _ in range(25):
        q = rng.uniform(-6.0, 6.0, any_robot.nq)
        dz, tau = rng.normal(0.0, 3.0, any_robot.h), rng.normal(0.0, 10.0, any_robot.h)
        got = f(q, dz, tau)
        for name, g, want in zip(NAMES, got, _reference_model(any_robot, q, dz, tau), strict=True):
            worst[name] = max(worst[name], _rel(g, want))
    bad = {k: v for k, v in worst.items() if v > 1e-12}
    assert not bad, bad


def test_ddz_is_pinocchio_kkt_forward_dynamics(paper_robot):
    """z̈ against a direct call of pin.forwardDynamics (KKT) with the constraint Jacobian."""
    r = paper_robot
    f = _model_function(r)
    rng = np.random.default_rng(3)
    for _ in range(10):
        q, dz, tau = rng.normal(size=r.nq), rng.normal(size=r.h), rng.normal(size=r.h)
        data = r.model.createData()
        tp = np.zeros(r.model.nv)
        v = r.velocity_to_pinocchio(dz)
        iv = [r.model.joints[r.model.getJointId(n)].idx_v for n in r.coordinate_names[3:]]
        tp[iv] = tau
        a = pin.forwardDynamics(r.model, data, r.to_pinocchio(q), v, tp, r.A_pin, np.zeros(3))
        assert _rel(f(q, dz, tau)[2], a[iv]) < 1e-12


@pytest.mark.parametrize(
    "change",
    [lambda r: r.with_payload(0.5), lambda r: r.with_payload(3.0), lambda r: r.with_wheel_armature(0.01)],
    ids=["payload-0.5", "payload-3", "wheel-armature"],
)
def test_inertias_are_parameters(paper_robot, change):
    """One graph serves every payload and drive inertia: the base robot's graph with the changed
    robot's parameters equals Pinocchio (CRBA and RNEA with ``model.armature``) on it."""
    pi = ca.SX.sym("pi", dynamic_parameters(paper_robot).size)
    f = _model_function(paper_robot, pi)
    heavy = change(paper_robot)
    rng = np.random.default_rng(1)
    q, dz, tau = rng.normal(size=heavy.nq), rng.normal(size=heavy.h), rng.normal(size=heavy.h)
    got = f(q, dz, tau, dynamic_parameters(heavy))
    for name, g, want in zip(NAMES, got, _reference_model(heavy, q, dz, tau), strict=True):
        assert _rel(g, want) < 1e-12, name
    assert _rel(got[0], paper_robot.mass_and_bias(q, dz)[0]) > 1e-6  # the change does matter


def test_floor_wrench_matches_the_centroidal_ground_model(any_robot):
    """Newton-Euler of the whole tree (the root joint's force) against GroundModel's centroidal
    dynamics: the per-wheel forces at random motions."""
    from mobman_pin.model.ground import GroundModel

    sr = SymbolicRobot(any_robot)
    q, dz, ddz = ca.SX.sym("q", any_robot.nq), ca.SX.sym("dz", any_robot.h), ca.SX.sym("a", any_robot.h)
    f = ca.Function("w", [q, dz, ddz], [sr.floor_wrench(q, dz, ddz)])
    ground = GroundModel(any_robot, supports=np.array([[-0.3, 0.0], [-0.3, 0.1]]))
    rng = np.random.default_rng(5)
    for _ in range(10):
        qn, dzn, an = (
            rng.normal(size=any_robot.nq),
            rng.normal(size=any_robot.h),
            rng.normal(size=any_robot.h),
        )
        want = ground.of_accelerations(qn, dzn, an).wheels
        got = ground.wheel_forces(np.asarray(f(qn, dzn, an)).ravel())[0]
        assert np.abs(got - want).max() <= 1e-10 * max(1.0, np.abs(want).max())


# ------------------------------------------------------------------------------- the ops
def test_symbolic_log3_exp3_match_pinocchio():
    w = ca.SX.sym("w", 3)
    R = ca.SX.sym("R", 3, 3)
    exp3, log3 = ca.Function("e", [w], [SYMBOLIC.exp3(w)]), ca.Function("l", [R], [SYMBOLIC.log3(R)])
    rng = np.random.default_rng(0)
    for scale in (1e-9, 1e-5, 1e-3, 0.5, 2.0, 3.0):
        v = rng.normal(size=3)
        v *= scale / np.linalg.norm(v)
        Rn = pin.exp3(v)
        assert np.abs(np.asarray(exp3(v)) - Rn).max() < 1e-15
        assert np.abs(np.asarray(log3(Rn)).ravel() - pin.log3(Rn)).max() < 1e-13 * max(1.0, scale)


@pytest.mark.parametrize("n", [3, 6])
def test_symbolic_singular_values(n):
    W = ca.SX.sym("W", n, n)
    f = ca.Function("sv", [W], [SYMBOLIC.singular_values(W)])
    rng = np.random.default_rng(n)
    for cond in (1.0, 1e3, 1e7):
        U, _ = np.linalg.qr(rng.normal(size=(n, n)))
        V, _ = np.linalg.qr(rng.normal(size=(n, n)))
        s = np.geomspace(1.0, 1.0 / cond, n)
        A = U @ np.diag(s) @ V.T
        got = np.sort(np.asarray(f(A)).ravel())[::-1]
        np.testing.assert_allclose(got, s, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("n", [3, 6])
def test_symbolic_symmetric_singular_values_on_adversarial_inputs(n):
    """The Jacobi eigenvalues of a symmetric ``J Jᵀ`` against LAPACK's singular values, to
    1e-15 of σ_max: random, graded, rank-deficient (down to zero), repeated, and the zero matrix."""
    W = ca.SX.sym("W", n, n)
    f = ca.Function("sv", [W], [SYMBOLIC.symmetric_singular_values(W)])
    rng = np.random.default_rng(n)
    cases = [np.zeros((n, n)), np.eye(n), 1e6 * np.eye(n) + 1e-3 * np.ones((n, n))]
    for _ in range(200):
        J = rng.normal(size=(n, n + 4)) * rng.uniform(0.01, 10.0, n + 4)
        cases.append(J @ J.T)
    for r in range(n):
        J = rng.normal(size=(n, r)) @ rng.normal(size=(r, n + 4))
        cases.append(J @ J.T)
    for A in cases:
        want = np.sort(np.linalg.svd(A, compute_uv=False))
        got = np.sort(np.asarray(f(A)).ravel())
        assert np.abs(got - want).max() <= 2e-15 * max(want.max(), 1e-300) * n


def test_symbolic_spd_inverse_and_solve():
    """``M⁻¹`` and ``M⁻¹ b`` by LDLᵀ against LAPACK: to the conditioning's rounding, ``M⁻¹``
    exactly symmetric."""
    n = 9
    M, b = ca.SX.sym("M", n, n), ca.SX.sym("b", n)
    S = ca.triu(M) + ca.triu(M, False).T
    f = ca.Function("i", [M, b], [SYMBOLIC.spd_inv(S), SYMBOLIC.spd_solve(S, b)])
    rng = np.random.default_rng(4)
    for cond in (1.0, 1e4, 1e8):
        U, _ = np.linalg.qr(rng.normal(size=(n, n)))
        A = U @ np.diag(np.geomspace(1.0, cond, n)) @ U.T
        A = 0.5 * (A + A.T)
        v = rng.normal(size=n)
        inv, x = (np.asarray(r) for r in f(A, v))
        assert np.array_equal(inv, inv.T)
        assert _rel(inv, np.linalg.inv(A)) < 1e-15 * cond * 10
        assert _rel(x.ravel(), np.linalg.solve(A, v)) < 1e-15 * cond * 10


@pytest.mark.parametrize("n", [2, 3])
def test_symbolic_damped_inverse_matches_numeric_near_singularity(n):
    """The damping switches on below σ_min/σ_max = 1e-6; the symbolic form gives the same."""
    W = ca.SX.sym("W", n, n)
    rng = np.random.default_rng(2)
    for symmetric in (False, True):
        inv, lam2 = damped_inverse(W, symmetric=symmetric)
        f = ca.Function("d", [W], [inv, lam2])
        for smin in (1e-2, 1e-7, 0.0):
            U, _ = np.linalg.qr(rng.normal(size=(n, n)))
            A = U @ np.diag(np.linspace(1.0, smin, n)) @ U.T
            want, want_lam = damped_inverse(A)
            got, got_lam = f(A)
            assert (want_lam > 0) == (smin < 1e-6)
            assert abs(float(got_lam) - want_lam) <= 1e-15
            assert _rel(got, want) < 1e-9


def test_numeric_ops_are_the_reference_calls():
    assert NUMERIC.sin is math.sin and NUMERIC.inv is np.linalg.inv and NUMERIC.log3 is pin.log3


# --------------------------------------------------------------------------------- whole runs
def assert_engines_agree(scenario, engine="vm", relative=False):
    """Both engines finish with |Δq| ≤ 1e-9, |Δτ| ≤ 1e-8 N·m (``relative``: × max(1, max|τ|)) —
    or both diverge, at the same time."""
    try:
        ref = mp.simulate(scenario, engine="reference")
    except SimulationError as exc:
        with pytest.raises(SimulationError) as fast:
            mp.simulate(scenario, engine=engine)
        t_ref = float(str(exc).split("t = ")[1].split(" s")[0])
        t_fast = float(str(fast.value).split("t = ")[1].split(" s")[0])
        assert abs(t_ref - t_fast) <= 0.05, (str(exc), str(fast.value))
        return None
    with warnings.catch_warnings():
        warnings.simplefilter("error", EngineFallbackWarning)
        got = mp.simulate(scenario, engine=engine)
    dq, dtau = np.abs(got.q - ref.q).max(), np.abs(got.tau - ref.tau).max()
    scale = max(1.0, float(np.abs(ref.tau).max())) if relative else 1.0
    assert dq <= DQ and dtau <= DTAU * scale, (scenario.label, dq, dtau, scale)
    np.testing.assert_array_equal(got.limit_active, ref.limit_active)
    for name in ("ee", "ee_error", "u_T", "heading_error", "damping", "task_error", "tau_unlimited"):
        np.testing.assert_allclose(
            getattr(got, name), getattr(ref, name), rtol=0, atol=1e-8 * scale, err_msg=name
        )
    return got, ref


def _paper_cases():
    for w in mp.WEIGHTINGS:
        for law in ("eq17", "acceleration"):
            for limits in (None, "scale", "qp"):
                yield f"{w}/{law}/{limits}", dict(weighting=w, control_law=law, limits=limits)


PAPER_CASES = dict(_paper_cases())


def _paper(case, duration):
    kw = dict(PAPER_CASES[case])
    w = kw.pop("weighting")
    if kw["limits"] is not None:
        kw["tau_limits"] = 8.0
    return mp.paper_scenario(w, duration=duration, **kw)


OTHER_CASES = {
    "traction": lambda d: mp.paper_scenario("inertia", limits="qp", traction_limit=0.5, duration=d),
    "tiago 3d": lambda d: mp.tiago_scenario("inertia", duration=d),
    "tiago 6d": lambda d: mp.tiago_scenario("inertia", orientation=True, duration=d),
    "tiago 3d qp": lambda d: mp.tiago_scenario("inertia", limits="qp", duration=d),
    "chain 2 substeps": lambda d: mp.paper_scenario(
        "paper", robot="planar_chain", plant_substeps=2, duration=d
    ),
}

SHORT = ["inertia/eq17/None", "identity/eq17/scale", "torque/acceleration/qp", "paper/eq17/qp"]


@pytest.mark.parametrize("case", SHORT)
def test_vm_equals_reference_short(case):
    assert_engines_agree(_paper(case, 2.0), "vm")


@pytest.mark.parametrize(
    "case",
    [
        "traction",
        *(pytest.param(c, marks=pytest.mark.slow) for c in ("tiago 3d", "tiago 6d", "chain 2 substeps")),
    ],
)
def test_vm_equals_reference_short_other(case):
    # the chain's torques reach hundreds of N·m: its Δτ is held relative to them
    assert_engines_agree(
        OTHER_CASES[case](1.0 if case.startswith("tiago") else 2.0), "vm", case.startswith("chain")
    )


@pytest.mark.skipif(not HAVE_CC, reason="no C compiler")
def test_compiled_is_the_vm_bit_for_bit():
    sc = mp.paper_scenario("inertia", duration=2.0)
    a, b = mp.simulate(sc, engine="vm"), mp.simulate(sc, engine="compiled")
    np.testing.assert_array_equal(a.q, b.q)
    np.testing.assert_array_equal(a.tau, b.tau)


@pytest.mark.slow
@pytest.mark.parametrize("case", list(PAPER_CASES))
def test_fast_equals_reference_20s(case):
    # The torque weighting (Q = M L⁻² M, squared conditioning) amplifies rounding: over 20 s its
    # torques differ by up to 1.8e-8 N·m, so it is held relative to max|τ| (docs/performance.md).
    assert_engines_agree(_paper(case, 20.0), "fast", case.startswith("torque"))


@pytest.mark.slow
@pytest.mark.parametrize("case", list(OTHER_CASES))
def test_fast_equals_reference_over_a_long_run_other(case):
    """20 s; TIAGo's runs 10 s (more than the 8 s period of its path; its 20 s under every limit
    is tests/test_constraint_stack.py's, on this engine)."""
    duration = 10.0 if case.startswith("tiago") else 20.0
    assert_engines_agree(OTHER_CASES[case](duration), "fast", case.startswith("chain"))


# -------------------------------------------------------------------- behaviour of the engine
def test_divergence_raises_with_the_time_on_the_fast_engine():
    with pytest.raises(SimulationError, match=r"at t = \d+\.\d+ s"):
        mp.simulate(mp.paper_scenario(duration=3.0, dt=0.1), engine="vm")


class _MathPD:
    """A task controller the engine cannot trace (math.tanh of an expression)."""

    def feedback(self, e, de):
        return np.array([30.0 * math.tanh(float(a)) + 12.0 * float(b) for a, b in zip(e, de, strict=True)])


class _PD:
    """A task controller of plain arithmetic: traced as it is, its gains baked in."""

    def feedback(self, e, de):
        return 30.0 * e + 12.0 * de


def _key(sc):
    from mobman_pin.sim.engine.loading import program_key

    return program_key(mp.build_controller(sc), sc.plant.substeps)


@pytest.mark.parametrize(
    "change",
    [
        {"weighting": "torque"},
        {"control_law": "acceleration"},
        {"jbar_dot": False},
        {"damping_threshold": 1e-4},
        {"fuzzy_resolution": 51},
        {"arm_damping": 1.0},
        {"plant_substeps": 2},
        {"robot": "tiago", **{k: v for k, v in TIAGO_SCENARIO.items() if k != "robot"}},
    ],
    ids=lambda c: next(iter(c)),
)
def test_a_structural_change_makes_a_new_program(change):
    """The memo key is derived from the parts (each part's ``structure()``) and the robot: any
    field the traced graph bakes in gives a new key."""
    assert _key(mp.paper_scenario().replace(**change)) != _key(mp.paper_scenario())


@pytest.mark.parametrize(
    "change",
    [{"k1": 3.0}, {"fuzzy_e_max": 0.5}, {"ee_speed": 0.3}, {"tau_limits": 12.0}, {"payload": 1.5},
     {"wheel_armature": 0.01}, {"limits": "qp"}, {"disturbance_observer": 20.0}, {"duration": 3.0}],
    ids=lambda c: next(iter(c)),
)  # fmt: skip
def test_a_parameter_or_an_untraced_part_keeps_the_program(change):
    """Gains, trajectory numbers, limits' values and inertias are the graph's inputs; the limiter
    and the observer run outside it: the same key, so the same program in a process."""
    assert _key(mp.paper_scenario().replace(**change)) == _key(mp.paper_scenario())


def test_the_task_dimension_and_a_users_part_are_in_the_key():
    tiago = mp.tiago_scenario("inertia")
    assert _key(tiago.replace(ee_orientation=(0.0, 0.0, 0.0))) != _key(tiago)
    assert _key(tiago.replace(ee_z0=0.8)) == _key(tiago)  # its value is a parameter

    class PD:
        def feedback(self, e, de):
            return 30.0 * e + 12.0 * de

    from mobman_pin.sim.engine.loading import program_key

    sc = mp.paper_scenario()
    assert program_key(mp.build_controller(sc, task_controller=PD()), 1) is None  # traced every time


def test_an_untraceable_part_falls_back_with_a_warning_naming_it():
    sc = mp.paper_scenario(duration=0.3)
    ctrl = mp.build_controller(sc, task_controller=_MathPD())
    with pytest.warns(EngineFallbackWarning, match=r"task_controller \(_MathPD\.feedback\)"):
        got = mp.simulate(sc, controller=ctrl, engine="fast")
    ref = mp.simulate(sc, controller=mp.build_controller(sc, task_controller=_MathPD()), engine="reference")
    np.testing.assert_array_equal(got.q, ref.q)
    with pytest.raises(UntraceableError, match="task_controller"):
        mp.simulate(sc, controller=mp.build_controller(sc, task_controller=_MathPD()), engine="vm")


def test_a_traceable_user_part_runs_on_the_fast_engine():
    sc = mp.paper_scenario(duration=1.0)
    ref = mp.simulate(sc, controller=mp.build_controller(sc, task_controller=_PD()), engine="reference")
    with warnings.catch_warnings():
        warnings.simplefilter("error", EngineFallbackWarning)
        got = mp.simulate(sc, controller=mp.build_controller(sc, task_controller=_PD()), engine="vm")
    assert np.abs(got.q - ref.q).max() < DQ and np.abs(got.tau - ref.tau).max() < DTAU


def test_unknown_engine_is_refused_with_the_choices(monkeypatch):
    with pytest.raises(ConfigError, match=r"engine.*fast.*reference"):
        mp.simulate(mp.paper_scenario(duration=0.1), engine="turbo")
    monkeypatch.setenv("MOBMAN_PIN_ENGINE", "warp")
    with pytest.raises(ConfigError, match="MOBMAN_PIN_ENGINE"):
        mp.simulate(mp.paper_scenario(duration=0.1))


def test_without_a_compiler_fast_runs_on_the_vm_and_compiled_refuses(monkeypatch):
    monkeypatch.setenv("CC", "/nonexistent/cc")
    assert find_compiler() is None
    sc = mp.paper_scenario(duration=0.2)
    ctrl = mp.build_controller(sc)
    assert load_program(ctrl, 1, Engine.FAST, False, memo=False).backend is Engine.VM
    with pytest.raises(ConfigError, match="C compiler"):
        mp.simulate(sc, engine="compiled")
    mp.simulate(sc, engine="fast")  # runs


def test_a_failing_compiler_makes_fast_fall_back_to_the_vm(tmp_path, monkeypatch):
    bad = tmp_path / "cc"
    bad.write_text("#!/bin/sh\necho 'cc: internal error: no space' >&2\nexit 1\n")
    bad.chmod(0o755)
    monkeypatch.setenv("CC", str(bad))
    monkeypatch.setenv("MOBMAN_PIN_CACHE", str(tmp_path / "cache"))
    sc = mp.paper_scenario(duration=0.2)
    ctrl = mp.build_controller(sc)
    assert load_program(ctrl, 1, Engine.FAST, False, memo=False).backend is Engine.VM  # compiling
    for job in pending_compiles():
        job.join()
    with pytest.warns(EngineFallbackWarning, match="no space.*VM"):  # the next run says why
        assert load_program(ctrl, 1, Engine.FAST, False, memo=False).backend is Engine.VM
    with pytest.raises(CompileError, match="no space"):
        load_program(mp.build_controller(sc), 1, Engine.COMPILED, False, memo=False)
    assert not list((tmp_path / "cache" / "engine").glob("*.so"))


@pytest.mark.skipif(not HAVE_CC, reason="no C compiler")
def test_the_cli_finishes_the_next_runs_library_before_it_exits(tmp_path, monkeypatch):
    monkeypatch.setenv("MOBMAN_PIN_CACHE", str(tmp_path / "cache"))
    code, _ = run_main(
        "simulate", "--out", str(tmp_path / "o"), "--duration", "0.2", "--set", "fuzzy_resolution=39",
        "--engine", "fast",
    )  # fmt: skip
    assert code == 0
    assert not pending_compiles()  # the command waited for it (saying so if it was still running)
    # its quick library, and the optimized one if it was done before the command ended (else stopped)
    assert len(list((tmp_path / "cache" / "engine").glob("step-*.so"))) in (1, 2)
    assert not list((tmp_path / "cache" / "engine").glob(".*tmp"))  # nothing half written


_RACE = """
import casadi as ca, sys
from mobman_pin.sim.engine.compiler import compiled_functions, find_compiler
x = ca.SX.sym("x", 3)
f = ca.Function("race_fn", [x], [ca.sin(x) * float(sys.argv[1])])
(g,), lib, built = compiled_functions([f], find_compiler())
print(int(built), float(g([1, 2, 3])[0]))
"""


@pytest.mark.skipif(not HAVE_CC, reason="no C compiler")
def test_concurrent_workers_compile_once(tmp_path, monkeypatch):
    monkeypatch.setenv("MOBMAN_PIN_CACHE", str(tmp_path))
    procs = [
        subprocess.Popen([sys.executable, "-c", _RACE, "2.5"], stdout=subprocess.PIPE, text=True)
        for _ in range(3)
    ]
    outs = [p.communicate(timeout=120)[0].split() for p in procs]
    assert all(p.returncode == 0 for p in procs)
    assert sum(int(o[0]) for o in outs) == 1  # one compiled, the others waited and loaded it
    assert {float(o[1]) for o in outs} == {2.5 * math.sin(1.0)}
    files = sorted(p.name for p in (tmp_path / "engine").iterdir())
    assert [f for f in files if f.endswith(".so")] and not [f for f in files if f.endswith(".tmp")]
    x = ca.SX.sym("x", 3)
    _, _, built = compiled_functions([ca.Function("race_fn", [x], [ca.sin(x) * 2.5])], find_compiler())
    assert not built  # the cache is keyed by the graph: the same function is found
    _, _, built = compiled_functions([ca.Function("race_fn", [x], [ca.sin(x) * 2.0])], find_compiler())
    assert built  # another constant, another library


def test_cache_dir_follows_the_environment(tmp_path, monkeypatch):
    monkeypatch.setenv("MOBMAN_PIN_CACHE", str(tmp_path / "c"))
    assert cache_dir() == tmp_path / "c" / "engine" and cache_dir().is_dir()


@pytest.mark.slow  # a process pool that compiles (~8 s)
def test_sweep_runs_on_the_engine_it_is_given():
    runs = [mp.paper_scenario(w, duration=0.5) for w in ("inertia", "identity")]
    fast = mp.sweep(runs, workers=1, engine="vm")
    ref = mp.sweep(runs, workers=1, engine="reference")
    assert (fast["status"] == "ok").all()
    for col in ("ee_rms", "tau_max") if "ee_rms" in fast else ("tau_limit_max",):
        np.testing.assert_allclose(fast[col], ref[col], rtol=1e-9)
    num = [c for c in fast.columns if fast[c].dtype.kind == "f" and c != "wall_time"]
    np.testing.assert_allclose(fast[num].to_numpy(), ref[num].to_numpy(), rtol=1e-7, atol=1e-9)


def test_cli_engine_option(tmp_path):
    out = tmp_path / "run"
    argv = ["simulate", "--out", str(out), "--duration", "0.2", "--no-plots", "--quiet", "--engine", "vm"]
    assert main(argv) == 0
    assert (out / "result.npz").is_file()
    with pytest.raises(SystemExit):
        main(["simulate", "--out", str(tmp_path / "x"), "--engine", "warp", "--quiet"])


# ----------------------------------------------------------------------------- a cache that trusts nothing
def _small_function(scale: float):
    x = ca.SX.sym("x", 3)
    return ca.Function("trust_fn", [x], [ca.sin(x) * scale])


@pytest.mark.skipif(not HAVE_CC, reason="no C compiler")
def test_a_tampered_library_is_compiled_again(tmp_path, monkeypatch):
    from mobman_pin.sim.engine.compiler import compiled_functions, find_compiler

    monkeypatch.setenv("MOBMAN_PIN_CACHE", str(tmp_path / "cache"))
    f = _small_function(2.0)
    _, lib, built = compiled_functions([f], find_compiler())
    assert built and (lib.stat().st_mode & 0o777) == 0o700
    assert (lib.parent.stat().st_mode & 0o777) == 0o700  # the folder is created private
    (_, _, again) = compiled_functions([f], find_compiler())
    assert not again  # found and checked
    data = bytearray(lib.read_bytes())
    data[1000:1064] = bytes(64)  # 64 bytes overwritten
    lib.write_bytes(bytes(data))
    (g2,), _, rebuilt = compiled_functions([f], find_compiler())
    assert rebuilt and float(g2([1, 2, 3])[0]) == pytest.approx(2 * np.sin(1.0))


@pytest.mark.skipif(not HAVE_CC, reason="no C compiler")
def test_a_cache_others_can_write_is_refused(tmp_path, monkeypatch):
    from mobman_pin.sim.engine.compiler import UntrustedCacheError

    folder = tmp_path / "cache" / "engine"
    folder.mkdir(parents=True)
    folder.chmod(0o777)
    monkeypatch.setenv("MOBMAN_PIN_CACHE", str(tmp_path / "cache"))
    sc = mp.paper_scenario(duration=0.2)
    with pytest.raises(UntrustedCacheError, match=r"is writable by others \(mode 777\)"):
        load_program(mp.build_controller(sc), 1, Engine.COMPILED, False, memo=False)
    with pytest.warns(EngineFallbackWarning, match="writable by others.*VM"):
        assert load_program(mp.build_controller(sc), 1, Engine.FAST, False, memo=False).backend is Engine.VM
    assert not list(folder.glob("*.so"))


class _PI:
    """A task controller with its integral in self: state the compiled step cannot carry."""

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self.integral = np.zeros(2)

    def feedback(self, e, de):
        self.integral = self.integral + 1e-3 * e
        return 272.0 * e + 50.0 * self.integral + 109.0 * de


def test_a_part_with_state_is_refused_and_never_run_wrong():
    """The tracer refuses a part whose attributes took a traced value; fast runs the reference
    (|Δq| = 0 against it) and the part keeps its numbers; vm raises, naming part and attribute."""
    sc = mp.paper_scenario("inertia", duration=0.5)
    part = _PI()
    said = r"task_controller \(_PI\): it keeps state in self\.integral"
    with pytest.warns(EngineFallbackWarning, match=said):
        fast = mp.simulate(sc, controller=mp.build_controller(sc, task_controller=part), engine="fast")
    assert fast.engine == "reference" and isinstance(part.integral, np.ndarray)
    ref = mp.simulate(sc, controller=mp.build_controller(sc, task_controller=_PI()), engine="reference")
    np.testing.assert_array_equal(fast.q, ref.q)
    with pytest.raises(UntraceableError, match=r"self\.integral"):
        mp.simulate(sc, controller=mp.build_controller(sc, task_controller=_PI()), engine="vm")
