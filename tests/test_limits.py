"""Hard torque limits: the bound always holds, the task is untouched when it can be, the price is recorded."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import lsq_linear

import mobman_pin
from mobman_pin import InfeasibleError, paper_scenario, simulate
from mobman_pin.control.limits import (
    LimiterInput,
    QPLimiter,
    ScaleLimiter,
    largest_admissible_scale,
    make_limiter,
)
from mobman_pin.control.redundancy import resolve
from mobman_pin.control.task_space import law_terms

from _helpers import random_state

TOL = 1 + 1e-9


def TorqueLimiter(mechanism, lim, fallback="raise"):
    """A limiter as a function of the step's pieces (the Q of the inertia weighting is M)."""
    limiter = make_limiter(mechanism, lim, weighting="inertia", fallback=fallback)

    def call(tau_law, terms, ddx_d, fb, u_N, M, CG, J, Jdot_dz, Minv, _Q=None, t=0.0):
        step = LimiterInput(t, None, None, tau_law, terms, ddx_d, fb, u_N, M, Minv, CG, J, Jdot_dz)
        return limiter.limit(step)

    return call


@settings(max_examples=300, deadline=None)
@given(
    a=st.lists(st.floats(-1, 1), min_size=4, max_size=4),
    d=st.lists(st.floats(-50, 50), min_size=4, max_size=4),
)
def test_largest_admissible_scale(a, d):
    lim = np.ones(4)
    a, d = np.array(a), np.array(d)
    s = largest_admissible_scale(a, d, lim)
    assert 0.0 <= s <= 1.0
    assert np.all(np.abs(a + s * d) <= lim + 1e-12)
    if s < 1.0:  # it is the largest: a bound is active there, and d pushes against it
        x = a + s * d
        assert np.any((np.abs(x) >= lim - 1e-9) & (np.sign(x) == np.sign(d)) & (d != 0))


def _problem(robot, seed, scale_u=30.0):
    rng = np.random.default_rng(seed)
    q, dz = random_state(robot, rng)
    d = robot.dynamics(q, dz)
    Minv = np.linalg.inv(d.M)
    lim = np.full(robot.h, 2.0)
    res = resolve("inertia", d.J, Minv, lim)
    terms = law_terms("acceleration", d.M, d.C + d.G, d.J, d.Jdot_dz, Minv, res)
    ddx_d, fb, u_N = rng.normal(size=2), scale_u * rng.normal(size=2), scale_u * rng.normal(size=robot.h)
    return d, Minv, lim, terms, ddx_d, fb, u_N


@pytest.mark.parametrize("mechanism", ["scale", "qp"])
def test_limiter_respects_bounds_and_passes_admissible_torques(paper_robot, mechanism):
    for seed in range(30):
        d, Minv, lim, terms, ddx_d, fb, u_N = _problem(paper_robot, seed)
        lim_big = np.full(4, 1e6)
        lo = TorqueLimiter(mechanism, lim_big)
        tau_law = terms.torque(ddx_d + fb, u_N)
        out = lo(tau_law, terms, ddx_d, fb, u_N, d.M, d.C + d.G, d.J, d.Jdot_dz, Minv, d.M)
        assert not out.active and out.tau is tau_law
        lt = TorqueLimiter(mechanism, lim, fallback="clip")
        out = lt(tau_law, terms, ddx_d, fb, u_N, d.M, d.C + d.G, d.J, d.Jdot_dz, Minv, d.M)
        assert np.all(np.abs(out.tau) <= lim * TOL)
        assert out.active == bool(np.any(np.abs(tau_law) > lim))


def test_qp_level_one_is_the_best_achievable_task_acceleration(paper_robot):
    """Level 1 against an independent bounded least squares (scipy's lsq_linear)."""
    for seed in range(20):
        d, Minv, lim, terms, ddx_d, fb, u_N = _problem(paper_robot, seed)
        u_T = ddx_d + fb
        tau_law = terms.torque(u_T, u_N)
        if np.all(np.abs(tau_law) <= lim):
            continue
        out = TorqueLimiter("qp", lim)(
            tau_law, terms, ddx_d, fb, u_N, d.M, d.C + d.G, d.J, d.Jdot_dz, Minv, d.M
        )
        A = d.J @ Minv
        b = u_T - d.Jdot_dz + A @ (d.C + d.G)
        ref = lsq_linear(A, b, bounds=(-lim, lim), tol=1e-12, lsmr_tol="auto", method="bvls")
        got = np.linalg.norm(A @ out.tau - b)
        assert got <= np.linalg.norm(A @ ref.x - b) + 1e-6 * max(1.0, np.linalg.norm(b))


def test_scale_keeps_the_task_when_only_the_null_space_is_too_big(paper_robot):
    """Scaling the null-space part first: if τ_ff + τ_fb is admissible the task acceleration is exact."""
    hits = 0
    for seed in range(40):
        d, Minv, lim, terms, ddx_d, fb, u_N = _problem(paper_robot, seed, scale_u=1.0)
        u_N = 300.0 * u_N
        tau_law = terms.torque(ddx_d + fb, u_N)
        base = terms.b + terms.A_T @ (ddx_d + fb)
        if np.all(np.abs(base) <= lim) and np.any(np.abs(tau_law) > lim):
            hits += 1
            out = TorqueLimiter("scale", lim)(
                tau_law, terms, ddx_d, fb, u_N, d.M, d.C + d.G, d.J, d.Jdot_dz, Minv, d.M
            )
            acc = d.J @ (Minv @ (out.tau - d.C - d.G)) + d.Jdot_dz
            np.testing.assert_allclose(acc, ddx_d + fb, atol=1e-8)
    assert hits > 3


def test_bias_beyond_the_limits(paper_robot):
    """Limits smaller than C + G: scale raises a clear error or clips (fallback); the QP stays inside."""
    d, Minv, _lim, terms, ddx_d, fb, u_N = _problem(paper_robot, 0)
    CG = d.C + d.G
    tiny = np.full(4, 0.5 * np.abs(CG).max())
    tau_law = terms.torque(ddx_d + fb, u_N)
    with pytest.raises(InfeasibleError, match=r"too small to hold the bias forces at t = 1\.2500 s"):
        TorqueLimiter("scale", tiny)(
            tau_law, terms, ddx_d, fb, u_N, d.M, CG, d.J, d.Jdot_dz, Minv, d.M, t=1.25
        )
    out = TorqueLimiter("scale", tiny, fallback="clip")(
        tau_law, terms, ddx_d, fb, u_N, d.M, CG, d.J, d.Jdot_dz, Minv, d.M
    )
    np.testing.assert_allclose(out.tau, np.clip(CG, -tiny, tiny))
    out = TorqueLimiter("qp", tiny)(tau_law, terms, ddx_d, fb, u_N, d.M, CG, d.J, d.Jdot_dz, Minv, d.M)
    assert out.active and np.all(np.abs(out.tau) <= tiny * TOL)


def test_invalid_mechanism_and_fallback():
    with pytest.raises(mobman_pin.ConfigError, match="unknown limits 'clip'"):
        make_limiter("clip", np.ones(4))
    with pytest.raises(mobman_pin.ConfigError, match="unknown limits_fallback 'ignore'"):
        ScaleLimiter(np.ones(4), fallback="ignore")
    with pytest.raises(mobman_pin.ConfigError, match="unknown qp_solver 'cvx'"):
        QPLimiter(np.ones(4), solver="cvx")
    with pytest.raises(mobman_pin.ConfigError, match="qp_solver"):
        paper_scenario(limits="qp", qp_solver="cvx")
    with pytest.raises(mobman_pin.ConfigError, match="limits_fallback"):
        paper_scenario(limits="scale", limits_fallback="ignore")


# ------------------------------------------------------------------------- whole paper scenario
@pytest.fixture(scope="module")
def unlimited():
    return simulate(paper_scenario("inertia", control_law="acceleration"))


#: The default suite runs one of the eight (the slow group all): the scale mechanism where eq. 17's
#: weighting is not exact (qp's whole runs: tests/test_default_engine.py, test_constraint_stack.py).
_WHOLE = [("scale", "torque")]


@pytest.mark.parametrize(
    "mechanism, weighting",
    [
        pytest.param(m, w, marks=() if (m, w) in _WHOLE else pytest.mark.slow)
        for m in ("scale", "qp")
        for w in mobman_pin.WEIGHTINGS
    ],
)
def test_whole_paper_scenario_never_exceeds_the_limits(mechanism, weighting):
    sc = paper_scenario(weighting, control_law="acceleration", limits=mechanism)
    try:
        r = simulate(sc)
    except InfeasibleError as exc:
        # the documented alternative: a clear error, then the 'clip' fallback completes the run
        assert mechanism == "scale" and "too small to hold the bias forces at t =" in str(exc)
        r = simulate(sc.replace(limits_fallback="clip"))
    ratio = np.abs(r.tau) / r.tau_limits
    assert ratio.max() <= TOL
    assert r.limit_active.any()  # the limits did bind: the paper scenario exceeds 10 N·m without them
    # every step the law's torque was admissible, it was applied unchanged
    free = ~r.limit_active
    np.testing.assert_array_equal(r.tau[free], r.tau_unlimited[free])


@pytest.mark.slow  # two 20 s runs per mechanism (~15 s each)
@pytest.mark.parametrize("mechanism", ["scale", "qp"])
def test_task_exact_while_the_command_is_feasible(unlimited, mechanism):
    # torque limits that never bind: the run is the unlimited run, bit for bit (the torque box
    # alone: the stack's velocity rows are tests/test_constraint_stack.py's)
    box = {"velocity_limits": False} if mechanism == "qp" else {}
    loose = simulate(
        paper_scenario("inertia", control_law="acceleration", limits=mechanism, tau_limits=1e3, **box)
    )
    assert not loose.limit_active.any()
    np.testing.assert_array_equal(loose.tau, unlimited.tau)
    np.testing.assert_array_equal(loose.q, unlimited.q)
    # binding limits: the task is exact at every step where the command was admissible
    r = simulate(paper_scenario("inertia", control_law="acceleration", limits=mechanism, **box))
    assert r.limit_active.any() and not r.limit_active.all()
    assert r.task_error[~r.limit_active].max() < 1e-8
    assert r.task_error[r.limit_active].max() > 1e-3  # the price is recorded
