"""The prioritized control laws: eq. 17 and the acceleration-resolved form."""

from __future__ import annotations

import numpy as np
import pytest

from mobman_pin.control.redundancy import (
    WEIGHTINGS,
    Weighting,
    limits_squared,
    resolve,
    torque_metric,
    weight_matrix,
)
from mobman_pin.control.task_space import jbar_dot, jbar_dot_times, law_terms, torque_acceleration

from _helpers import random_state

pytestmark = pytest.mark.quick  # the quick tier: pytest -m quick


def torque_eq17(M, CG, J, Jdot_dz, Minv, res, u_T, u_N, Jbar_dot_X=None):
    """Eq. 17's torque from the law's affine terms."""
    return law_terms("eq17", M, CG, J, Jdot_dz, Minv, res, Jbar_dot_X).torque(u_T, u_N)


LIM = np.array([10.0, 10.0, 6.0, 3.0])


def _setup(robot, seed):
    rng = np.random.default_rng(seed)
    q, dz = random_state(robot, rng)
    d = robot.dynamics(q, dz)
    u_T = rng.normal(size=2)
    u_N = rng.normal(size=robot.h) * 5
    return q, dz, d, np.linalg.inv(d.M), u_T, u_N


def _task_acc(d, Minv, tau):
    return d.J @ (Minv @ (tau - d.C - d.G)) + d.Jdot_dz


@pytest.mark.parametrize("weighting", WEIGHTINGS)
def test_acceleration_form_realizes_the_task_for_every_weighting(any_robot, weighting):
    lim = np.full(any_robot.h, 10.0)
    lim[-1] = 3.0
    for seed in range(20):
        _q, _dz, d, Minv, u_T, u_N = _setup(any_robot, seed)
        res = resolve(weighting, d.J, Minv, lim)
        tau = torque_acceleration(d.M, d.C + d.G, d.Jdot_dz, res, u_T, u_N)
        np.testing.assert_allclose(_task_acc(d, Minv, tau), u_T, atol=1e-9)


def test_eq17_equals_acceleration_form_for_inertia_weighting(any_robot):
    for seed in range(20):
        _q, _dz, d, Minv, u_T, u_N = _setup(any_robot, seed)
        res = resolve("inertia", d.J, Minv, np.full(any_robot.h, 10.0))
        a = torque_eq17(d.M, d.C + d.G, d.J, d.Jdot_dz, Minv, res, u_T, u_N)
        b = torque_acceleration(d.M, d.C + d.G, d.Jdot_dz, res, u_T, u_N)
        np.testing.assert_allclose(a, b, atol=1e-9 * max(1.0, np.abs(b).max()))
        extra = np.ones(any_robot.h)
        np.testing.assert_allclose(
            torque_eq17(d.M, d.C + d.G, d.J, d.Jdot_dz, Minv, res, u_T, u_N, extra),
            torque_acceleration(d.M, d.C + d.G, d.Jdot_dz, res, u_T, u_N, extra),
            atol=1e-9 * max(1.0, np.abs(b).max()),
        )


@pytest.mark.parametrize("law", ["eq17", "acceleration"])
def test_null_space_never_moves_the_task_for_inertia_weighting(paper_robot, law):
    for seed in range(20):
        _q, _dz, d, Minv, u_T, u_N = _setup(paper_robot, seed)
        res = resolve("inertia", d.J, Minv, LIM)
        f = torque_eq17 if law == "eq17" else None

        def tau(uN):
            if f:
                return torque_eq17(d.M, d.C + d.G, d.J, d.Jdot_dz, Minv, res, u_T, uN)
            return torque_acceleration(d.M, d.C + d.G, d.Jdot_dz, res, u_T, uN)

        np.testing.assert_allclose(_task_acc(d, Minv, tau(u_N)), u_T, atol=1e-9)
        np.testing.assert_allclose(_task_acc(d, Minv, tau(100 * u_N)), u_T, atol=1e-8)


@pytest.mark.parametrize("weighting", ["identity", "torque"])
def test_eq17_couples_null_space_into_the_task_for_inconsistent_weightings(paper_robot, weighting):
    """The fact behind eq. 16: with Q ≠ M, eq. 17's null-space term moves the end effector."""
    worst = 0.0
    for seed in range(10):
        _q, _dz, d, Minv, u_T, u_N = _setup(paper_robot, seed)
        res = resolve(weighting, d.J, Minv, LIM)
        tau = torque_eq17(d.M, d.C + d.G, d.J, d.Jdot_dz, Minv, res, u_T, u_N)
        worst = max(worst, np.linalg.norm(_task_acc(d, Minv, tau) - u_T))
    assert worst > 1e-3


@pytest.mark.parametrize("weighting", WEIGHTINGS)
def test_jbar_dot_by_finite_differences(any_robot, weighting):
    """d/dt J̄ along the motion (z̈ = 0): central differences of J̄(q(t), ż)."""
    lim = np.full(any_robot.h, 10.0)
    lim[-1] = 4.0
    eps = 1e-6
    for seed in range(5):
        q, dz, d, Minv, _, _ = _setup(any_robot, seed)
        rates = any_robot.rates(q, dz)
        res = resolve(weighting, d.J, Minv, lim)
        got = jbar_dot(weighting, res, d.J, rates.Jdot, Minv, rates.Mdot, lim)
        dq = d.S @ dz

        def Jbar(qq):
            dd = any_robot.dynamics(qq, dz)
            return resolve(weighting, dd.J, np.linalg.inv(dd.M), lim).Jbar

        fd = (Jbar(q + eps * dq) - Jbar(q - eps * dq)) / (2 * eps)
        np.testing.assert_allclose(got, fd, rtol=0, atol=1e-6 * max(1.0, np.abs(fd).max()))


@pytest.mark.parametrize("weighting", WEIGHTINGS)
def test_jbar_dot_times_traced_is_the_numeric(paper_robot, weighting):
    """The law's J̄̇ Ẋ as CasADi expressions (the fast engine's) equals the numeric one, which
    the finite-difference test above checks through :func:`jbar_dot`."""
    import casadi as ca

    robot = paper_robot
    lim = np.full(robot.h, 10.0)
    lim[-1] = 4.0
    L2 = limits_squared(lim)
    q, dz, d, Minv, _, _ = _setup(robot, 0)
    rates = robot.rates(q, dz)
    w = Weighting(weighting)
    res = resolve(weighting, d.J, Minv, lim)
    X = d.J @ dz
    want = jbar_dot_times(w, res, d.J, rates, Minv, L2, X)
    h, m = robot.h, d.J.shape[0]
    sJ, sMi, sMd, sJd = (
        ca.SX.sym(n, *s) for n, s in [("J", (m, h)), ("Mi", (h, h)), ("Md", (h, h)), ("Jd", (m, h))]
    )
    sres = resolve(weighting, sJ, sMi, lim)
    expr = jbar_dot_times(w, sres, sJ, type(rates)(sMd, sJd), sMi, L2, sJ @ ca.DM(dz))
    got = ca.Function("f", [sJ, sMi, sMd, sJd], [expr])(d.J, Minv, rates.Mdot, rates.Jdot)
    np.testing.assert_allclose(
        np.asarray(got).ravel(), want, rtol=0, atol=1e-12 * max(1.0, np.abs(want).max())
    )


@pytest.mark.parametrize("weighting", WEIGHTINGS)
def test_the_qp_metric_in_closed_form_is_the_product_with_Q(any_robot, weighting):
    """``torque_metric`` = ``M⁻ᵀ sym(Q) M⁻¹`` formed from ``Q`` itself; for ``torque`` it is the
    diagonal ``L⁻²`` (the product squares M's conditioning: it agrees only to that)."""
    lim = np.full(any_robot.h, 10.0)
    lim[-1] = 4.0
    for seed in range(3):
        _, _, d, Minv, _, _ = _setup(any_robot, seed)
        Q = weight_matrix(weighting, d.M, lim)
        want = Minv.T @ (0.5 * (Q + Q.T)) @ Minv
        got = torque_metric(weighting, Minv, lim)
        np.testing.assert_array_equal(got, got.T)
        cond = np.linalg.cond(d.M) ** (2 if weighting == "torque" else 1)
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-15 * cond * np.abs(want).max())
    if weighting == "torque":
        np.testing.assert_array_equal(got, np.diag(1.0 / limits_squared(lim)))
