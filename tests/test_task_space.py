"""The prioritized control laws: eq. 17 and the acceleration-resolved form."""

from __future__ import annotations

import numpy as np
import pytest

from mobman_pin.control.redundancy import WEIGHTINGS, resolve
from mobman_pin.control.task_space import jbar_dot, law_terms, torque_acceleration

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
