"""The limited step compiled (mobman_pin/sim/engine/limited_loop.py): the C QP against quadprog, and
whole runs of the compiled loop against the reference engine (the Python QPLimiter on
Pinocchio), through every path of the limiter: the torque box, the stack's rows, their
relaxation by priority, the fallbacks ``clip`` and ``raise``, a step deferred to Python, an
over-actuated base."""

from __future__ import annotations

import ctypes
import subprocess

import numpy as np
import pytest
import quadprog

import mobman_pin as mp
from mobman_pin.errors import InfeasibleError, SimulationError
from mobman_pin.sim.engine import find_compiler, limited_loop

from _helpers import compiled_agrees, count_loop_calls, defer_every_300

COMPILER = find_compiler()
pytestmark = pytest.mark.skipif(COMPILER is None, reason="no C compiler")
_D, _I = ctypes.POINTER(ctypes.c_double), ctypes.POINTER(ctypes.c_int)


@pytest.fixture(scope="module")
def c_qp(tmp_path_factory):
    """``solve(H, f, C, b, meq) → (status, x)``: csrc/qp.c compiled alone, in quadprog's convention
    (``Cᵀ x ≥ b``, the first ``meq`` columns equalities)."""
    lib_path = tmp_path_factory.mktemp("qp") / "qp.so"
    src = next(s for s in limited_loop.SOURCES if s.name == "qp.c")
    subprocess.run([*COMPILER, "-O1", "-fPIC", "-shared", str(src), "-o", str(lib_path), "-lm"], check=True)
    lib = ctypes.CDLL(str(lib_path))
    lib.mm_qp.argtypes = [ctypes.c_int, _D, _D, ctypes.c_int, ctypes.c_int, _D, _D, _D, _D, _I]
    lib.mm_qp_work.restype = lib.mm_qp_iwork.restype = ctypes.c_long

    def solve(H, f, C, b, meq):
        n, nc = C.shape
        arrays = [np.asfortranarray(a, dtype=float) for a in (H, f, C, b)]
        x = np.zeros(n)
        w = np.zeros(lib.mm_qp_work(n, nc))
        iw = np.zeros(lib.mm_qp_iwork(n, nc), dtype=np.int32)
        H_, f_, C_, b_ = (a.ctypes.data_as(_D) for a in arrays)
        st = lib.mm_qp(
            n, H_, f_, nc, meq, C_, b_, x.ctypes.data_as(_D), w.ctypes.data_as(_D), iw.ctypes.data_as(_I)
        )
        return st, x

    return solve


def test_the_c_interface_is_the_python_one(tmp_path):
    """The generated header compiled by the C compiler lays ``Spec`` and ``Collision`` out as the
    ctypes structures Python fills: every field's offset, and each struct's size."""
    from mobman_pin.sim.engine import c_layout

    (tmp_path / c_layout.HEADER.name).write_text(c_layout.HEADER.text)
    structs = {"Spec": (c_layout.SPEC_FIELDS, c_layout.SpecStruct),
               "Collision": (c_layout.COLLISION_FIELDS, c_layout.CollisionStruct)}  # fmt: skip
    prints = []
    for name, (table, _) in structs.items():
        prints.append(f'printf("{name} %zu\\n", sizeof({name}));')
        prints += [f'printf("{name}.{f} %zu\\n", offsetof({name}, {f}));' for _, fs, _ in table for f in fs]
    src = tmp_path / "layout.c"
    src.write_text(
        '#include <stddef.h>\n#include <stdio.h>\n#include "mobman_layout.h"\n'
        "int main(void) {\n" + "\n".join(prints) + "\nreturn 0; }\n"
    )
    subprocess.run([*COMPILER, f"-I{tmp_path}", str(src), "-o", str(tmp_path / "layout")], check=True)
    out = subprocess.run([str(tmp_path / "layout")], capture_output=True, text=True, check=True).stdout
    c = dict(line.split() for line in out.splitlines())
    for name, (table, struct) in structs.items():
        assert int(c[name]) == ctypes.sizeof(struct)
        for _, fields, _ in table:
            for f in fields:
                assert int(c[f"{name}.{f}"]) == getattr(struct, f).offset, f"{name}.{f}"


def _random_qp(rng, n, m, k):
    """A feasible QP of the limiter's shape: equalities, a box, and unit rows."""
    A = rng.normal(size=(n, n))
    H = A @ A.T + rng.uniform(1e-3, 1.0) * np.eye(n)
    f = 10.0 * rng.normal(size=n)
    lim = rng.uniform(0.5, 3.0, n)
    x0 = rng.uniform(-0.3, 0.3, n) * lim
    Aeq = rng.normal(size=(m, n))
    G = rng.normal(size=(k, n))
    G /= np.linalg.norm(G, axis=1)[:, None]
    h = np.maximum(rng.normal(size=k), G @ x0 + 0.01)
    eye = np.eye(n)
    return H, f, np.hstack([Aeq.T, eye, -eye, -G.T]), np.concatenate([Aeq @ x0, -lim, -lim, -h]), m


def test_the_c_qp_is_quadprogs_solution(c_qp):
    """3000 random strictly convex QPs (2-11 variables, equalities, the box, up to 9 rows, most
    with active constraints): the same minimizer as quadprog to 1e-9 relative."""
    rng = np.random.default_rng(7)
    worst, active = 0.0, 0
    for _ in range(3000):
        n = int(rng.integers(2, 12))
        H, f, C, b, meq = _random_qp(rng, n, int(rng.integers(0, n)), int(rng.integers(0, 10)))
        want = quadprog.solve_qp(H, f, C, b, meq)[0]
        status, x = c_qp(H, f, C, b, meq)
        assert status == 0
        worst = max(worst, np.abs(x - want).max() / (1.0 + np.abs(want).max()))
        active += bool(np.any(C[:, meq:].T @ want - b[meq:] < 1e-9))
    assert worst < 1e-9, worst
    assert active > 2000  # the constraints matter in most of them


def test_the_c_qp_says_infeasible_and_dependent(c_qp):
    n = 3
    H, f = np.eye(n), np.ones(n)
    e = np.eye(n)
    # x₀ ≥ 1 and −x₀ ≥ 0: no solution
    assert c_qp(H, f, np.column_stack([e[0], -e[0]]), np.array([1.0, 0.0]), 0)[0] == 1
    # the same equality twice: a dependent set, reported as a failure (the Python step decides)
    assert c_qp(H, f, np.column_stack([e[0], e[0]]), np.array([1.0, 1.0]), 2)[0] == 2
    # unconstrained: H⁻¹ f
    status, x = c_qp(2.0 * H, f, np.zeros((n, 0)), np.zeros(0), 0)
    assert status == 0 and np.allclose(x, 0.5, rtol=0, atol=1e-15)


_agree = compiled_agrees


@pytest.mark.slow  # TIAGo's library compiles in ~30 s
def test_the_disturbance_observer_in_the_compiled_loop():
    """TIAGo's own scenario (its observer on), without self-collision: the observer's state is
    carried by the loop; its estimate, the torques and the motion are the reference's."""
    sc = mp.tiago_scenario("inertia", limits="qp", duration=1.0, self_collision=False)
    c = mp.build_controller(sc)
    got = mp.simulate(sc, controller=c, engine="compiled")
    ref = mp.simulate(sc, engine="reference")
    np.testing.assert_allclose(got.q, ref.q, rtol=0, atol=1e-9)
    d, d_ref = got.diagnostics["disturbance"], ref.diagnostics["disturbance"]
    assert np.abs(d_ref).max() > 1e-7  # the estimate moves (the model's own residual)
    np.testing.assert_allclose(d, d_ref, rtol=0, atol=1e-12)
    np.testing.assert_allclose(c.observer_state.d, d_ref[-1], rtol=0, atol=1e-12)  # handed back


def test_a_plant_that_is_not_the_model_in_the_compiled_loop(monkeypatch):
    """A 2 kg payload the controller does not know: the loop's plant steps with its own inertias
    and its own first stage (``mobman_plant_own``)."""
    seen = count_loop_calls(monkeypatch)
    got, _ = _agree(
        mp.paper_scenario("inertia", limits="qp", traction_limit=0.5, plant_payload=2.0, duration=2.0)
    )
    assert seen["calls"] >= 1 and seen["deferred"] == 0
    exact = mp.simulate(
        mp.paper_scenario("inertia", limits="qp", traction_limit=0.5, duration=2.0), engine="compiled"
    )
    assert np.abs(got.q - exact.q).max() > 1e-3  # the payload moves the robot


@pytest.mark.parametrize(
    "fields",
    [{"plant_payload": 2.0}, pytest.param({"disturbance_observer": 20.0}, marks=pytest.mark.slow)],
    ids=["payload", "observer"],
)
def test_no_limiter_in_the_compiled_loop(fields, monkeypatch):
    """Without a limiter, a plant that is not the model or an observer still needs a loop with
    something between command and plant: the C loop with the law's torque, the reference's run."""
    seen = count_loop_calls(monkeypatch)
    got, _ = _agree(mp.paper_scenario("inertia", duration=2.0, **fields))
    assert seen["calls"] >= 1 and seen["deferred"] == 0 and not got.limit_active.any()
    assert "limit_relaxed" not in got.diagnostics


@pytest.mark.slow  # TIAGo's library compiles in ~30 s
def test_the_observer_estimates_an_unknown_payload_in_the_compiled_loop():
    """Issue 19's case: 1 kg in TIAGo's hand, unknown to the model, the observer on: its estimate
    (N·m, not the exact model's µN·m) and the motion are the reference's."""
    sc = mp.tiago_scenario("inertia", limits="qp", plant_payload=1.0, duration=1.0)
    got, ref = _agree(sc)
    d = ref.diagnostics["disturbance"]
    assert np.abs(d).max() > 1.0
    np.testing.assert_allclose(got.diagnostics["disturbance"], d, rtol=0, atol=1e-9)


@pytest.mark.parametrize(
    "weighting", [w if w == "inertia" else pytest.param(w, marks=pytest.mark.slow) for w in mp.WEIGHTINGS]
)
def test_the_compiled_loop_is_the_reference_qp(weighting, monkeypatch):
    seen = count_loop_calls(monkeypatch)
    got, _ = _agree(mp.paper_scenario(weighting, limits="qp", tau_limits=8.0, duration=2.0))
    # No step deferred to the Python solver, the torque weighting's included: its metric is the
    # constant L⁻² (torque_metric); formed as M⁻ᵀ (M L⁻² M) M⁻¹ it squared M's conditioning, and
    # the C QP failed at one step in 2 000.
    assert seen["calls"] >= 1 and seen["deferred"] == 0
    assert got.limit_active.sum() > 20  # the box binds


@pytest.mark.parametrize("payload", [None, pytest.param(3.0, marks=pytest.mark.slow)])
def test_the_scale_mechanism_in_the_compiled_loop(payload, monkeypatch):
    seen = count_loop_calls(monkeypatch)
    sc = mp.paper_scenario("torque", limits="scale", tau_limits=8.0, plant_payload=payload, duration=2.0)
    got, _ = _agree(sc)
    assert seen["calls"] >= 1 and seen["deferred"] == 0 and got.limit_active.sum() > 20


@pytest.mark.slow  # TIAGo (gravity on the arm) compiles in ~30 s
def test_the_scale_mechanisms_raise_is_the_reference(monkeypatch):
    """Gravity beyond TIAGo's arm limits: the loop defers the step, whose Python limiter raises."""
    seen = count_loop_calls(monkeypatch)
    sc = mp.tiago_scenario("inertia", limits="scale", tau_limits=1.0, self_collision=False, duration=0.2)
    with pytest.raises(InfeasibleError) as ref:
        mp.simulate(sc, engine="reference")
    with pytest.raises(InfeasibleError) as got:
        mp.simulate(sc, engine="compiled")
    assert str(got.value) == str(ref.value) and seen["deferred"] == 1


def test_the_compiled_loop_holds_traction_as_the_reference():
    got, _ = _agree(mp.paper_scenario("inertia", limits="qp", traction_limit=0.5, duration=2.0))
    assert got.diagnostics["limit_rows_active"][:, 1].any()  # the traction rows bind


@pytest.mark.slow  # TIAGo's library compiles in ~30 s
def test_the_compiled_loop_relaxes_by_priority_as_the_reference():
    """TIAGo's out-of-reach target without self-collision and observer: the ranges and the
    velocities bind, and the stack is relaxed at some steps. Bang-bang torques amplify rounding:
    1e-7 rad (the Python limiter on the compiled command is 1.9e-8 from the reference here)."""
    sc = mp.tiago_scenario(
        "inertia",
        limits="qp",
        duration=1.5,
        ee_amplitude=2.0,
        self_collision=False,
        disturbance_observer=None,
    )
    got, _ = _agree(sc, dq=1e-7, dtau=1e-6, de=1e-5)
    assert got.limit_active.sum() > 500
    assert got.diagnostics["limit_rows_active"].any()


@pytest.mark.slow  # a library of its own (~8 s)
def test_the_fallback_clip_is_counted_as_the_reference():
    sc = mp.paper_scenario("inertia", limits="qp", traction_limit=0.02, limits_fallback="clip", duration=1.0)
    c = mp.build_controller(sc)
    mp.simulate(sc, controller=c, engine="compiled")
    r = mp.build_controller(sc)
    mp.simulate(sc, controller=r, engine="reference")
    assert c.limiter.traction_fallbacks == r.limiter.traction_fallbacks > 0
    # clip drops the stack at some steps and not others: the run amplifies rounding (the law's
    # torques 1e-8 N·m apart at t = 0.9 s, q 7e-11 rad); its task error reaches 100 m/s², so it
    # is compared to 1e-9 of that
    _agree(sc, de=1e-7)


def test_the_fallback_raise_defers_to_python_and_raises_as_the_reference(monkeypatch):
    seen = count_loop_calls(monkeypatch)
    sc = mp.paper_scenario("inertia", limits="qp", traction_limit=0.02, limits_fallback="raise", duration=1.0)
    with pytest.raises(InfeasibleError) as ref:
        mp.simulate(sc, engine="reference")
    with pytest.raises(InfeasibleError) as got:
        mp.simulate(sc, engine="compiled")
    assert str(got.value) == str(ref.value)
    assert seen["deferred"] == 1


def test_a_deferred_step_runs_the_python_limiter_and_the_loop_goes_on(monkeypatch):
    """Every 300th step deferred (as the loop does when a QP fails): the run is the reference's."""
    defer_every_300(monkeypatch)
    _agree(mp.paper_scenario("inertia", limits="qp", traction_limit=0.5, duration=2.0))


@pytest.mark.slow
def test_a_deferred_step_hands_the_observer_state_to_python_and_back(monkeypatch):
    defer_every_300(monkeypatch)
    sc = mp.tiago_scenario("inertia", limits="qp", duration=1.0, self_collision=False)
    got, ref = _agree(sc)
    np.testing.assert_allclose(
        got.diagnostics["disturbance"], ref.diagnostics["disturbance"], rtol=0, atol=1e-12
    )


@pytest.mark.slow  # TIAGo Pro's library compiles in ~30 s
def test_an_over_actuated_base_in_the_compiled_loop():
    """TIAGo Pro (mecanum, the QPs in the actuators' torques), 1 s with ranges and velocities."""
    sc = mp.tiago_pro_scenario("inertia", limits="qp", duration=1.0)
    assert limited_loop.not_compiled_because(mp.build_controller(sc)) is None
    _agree(sc)


@pytest.mark.slow  # TIAGo's library compiles in ~30 s
def test_self_collision_in_the_compiled_loop(monkeypatch):
    """TIAGo's hand asked inside its torso, every limit and the observer on, 2 s: the C loop's
    broad phase and GJK between the hulls (csrc/collision.c) against coal's GJK and the Python
    rows — the same motion to 1e-9 rad, the same smallest distance to 1e-9 m, self-collision's
    rows at their bound at the same steps, and no step deferred."""
    seen = count_loop_calls(monkeypatch)
    sc = mp.tiago_scenario("inertia", limits="qp", duration=2.0, ee_x0=0.05, ee_y0=0.0)
    limits = [lim.name for lim in mp.build_controller(sc).limiter.limits]
    got, ref = _agree(sc, de=1e-6)
    assert seen["deferred"] == 0
    k = limits.index("self-collision")
    assert ref.diagnostics["limit_rows_active"][:, k].sum() > 100  # its rows bind
    np.testing.assert_allclose(
        got.diagnostics["min_self_distance"], ref.diagnostics["min_self_distance"], rtol=0, atol=1e-9
    )
    assert np.nanmin(got.self_distance) > 0.0


@pytest.mark.slow  # TIAGo Pro's library with its traction rows compiles in ~30 s
def test_a_mecanum_bases_traction_in_the_compiled_loop():
    """TIAGo Pro's traction rows (the wheels' roller-axis forces from the unreduced dynamics, in the
    actuators' torques) through the step model, compiled: the reference's motion, and its traction
    rows at their bound at the same steps (151 of 1 001 at μ = 0.1)."""
    sc = mp.tiago_pro_scenario("inertia", limits="qp", traction_limit=0.1, duration=1.0)
    assert limited_loop.not_compiled_because(mp.build_controller(sc)) is None
    _, ref = _agree(sc)
    k = [lim.name for lim in mp.build_controller(sc).limiter.limits].index("traction")
    assert ref.diagnostics["limit_rows_active"][:, k].sum() > 100


def test_what_is_not_traced_keeps_the_python_limiter():
    prox = mp.paper_scenario("inertia", limits="qp", qp_solver="proxsuite", duration=0.01)
    assert "proxsuite" in limited_loop.not_compiled_because(mp.build_controller(prox))
    with pytest.warns(mp.EngineFallbackWarning, match="proxsuite"):  # said once, and recorded
        r = mp.simulate(prox, engine="compiled")
    assert r.engine == "compiled+python" and "proxsuite" in r.engine_note


def test_the_limiter_key_is_its_structure():
    """A different limit constant traces a new ``mobman_limited``; a gain of the law does not."""
    a = mp.build_controller(mp.paper_scenario("inertia", limits="qp", traction_limit=0.5))
    b = mp.build_controller(mp.paper_scenario("inertia", limits="qp", traction_limit=0.4))
    c = mp.build_controller(mp.paper_scenario("inertia", limits="qp", traction_limit=0.5, k1=7.0))
    assert limited_loop.limiter_key(a.limiter) != limited_loop.limiter_key(b.limiter)
    assert limited_loop.limiter_key(a.limiter) == limited_loop.limiter_key(c.limiter)


@pytest.mark.slow  # a library of its own (~7 s)
def test_a_diverging_compiled_loop_names_the_time():
    sc = mp.paper_scenario(
        "inertia", limits="qp", tau_limits=1e6, velocity_limits=False, duration=3.0, dt=0.1
    )
    with pytest.raises(SimulationError, match=r"non-finite at t = \d+\.\d+ s") as err:
        mp.simulate(sc, engine="compiled")
    with pytest.raises(SimulationError) as ref:
        mp.simulate(sc, engine="reference")
    assert str(err.value) == str(ref.value)
    assert err.value.result.t[-1] == ref.value.result.t[-1] < 3.0  # the rows before it are kept
