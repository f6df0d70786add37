"""Weighted pseudo-inverses and null-space projectors (eqs. 7-16)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from mobman_pin import ConfigError, InputError
from mobman_pin.control.redundancy import (
    WEIGHTINGS,
    coupling,
    pseudo_inverse,
    resolve,
    torque_normalization,
    weight_matrix,
    weighted_pseudo_inverse,
)

from _helpers import random_state

pytestmark = pytest.mark.quick  # the quick tier: pytest -m quick


def _spd(rng, h):
    A = rng.normal(size=(h, h))
    return A @ A.T + h * np.eye(h)


@pytest.fixture(scope="module")
def states(paper_robot):
    rng = np.random.default_rng(0)
    out = []
    for _ in range(30):
        q, dz = random_state(paper_robot, rng)
        out.append(paper_robot.dynamics(q, dz))
    return out


@pytest.mark.parametrize("weighting", WEIGHTINGS)
def test_generalized_inverse_properties(states, weighting):
    """J J̄ = I, J N̄ = 0, N̄ idempotent, for every weighting and uniform or mixed limits."""
    for lim in (np.full(4, 10.0), np.array([10.0, 10.0, 5.0, 2.0])):
        for d in states:
            res = resolve(weighting, d.J, np.linalg.inv(d.M), lim)
            np.testing.assert_allclose(d.J @ res.Jbar, np.eye(2), atol=1e-10)
            np.testing.assert_allclose(d.J @ res.Nbar, 0, atol=1e-10)
            np.testing.assert_allclose(res.Nbar @ res.Nbar, res.Nbar, atol=1e-10)
            assert res.damping == 0.0


def test_identity_is_moore_penrose(states):
    for d in states:
        np.testing.assert_allclose(pseudo_inverse(d.J).Jbar, np.linalg.pinv(d.J), atol=1e-12)


@pytest.mark.parametrize("weighting", WEIGHTINGS)
def test_weighted_inverse_minimizes_the_weighted_norm(states, weighting):
    """J̄ b is the minimizer of ½ xᵀ Q x subject to J x = b (Q symmetric here), found by KKT."""
    lim = np.array([10.0, 8.0, 5.0, 2.0])
    for d in states[:10]:
        Q = weight_matrix(weighting, d.M, lim)
        if weighting == "paper":
            continue  # M L⁻² is not symmetric with mixed limits: not a norm
        b = np.array([0.3, -1.2])
        K = np.block([[Q, d.J.T], [d.J, np.zeros((2, 2))]])
        x_kkt = np.linalg.solve(K, np.concatenate([np.zeros(4), b]))[:4]
        res = resolve(weighting, d.J, np.linalg.inv(d.M), lim)
        np.testing.assert_allclose(res.Jbar @ b, x_kkt, atol=1e-10)


def test_paper_weighting_with_uniform_limits_is_exactly_inertia(states):
    """Q = M L⁻² with L = 10 I is M/100: the pseudo-inverse is J_M# to rounding (eq. 13 = eq. 8)."""
    lim = np.full(4, 10.0)
    for d in states:
        Minv = np.linalg.inv(d.M)
        a, b = resolve("paper", d.J, Minv, lim), resolve("inertia", d.J, Minv, lim)
        np.testing.assert_allclose(a.Jbar, b.Jbar, rtol=0, atol=1e-13 * np.abs(b.Jbar).max())
        np.testing.assert_allclose(a.Nbar, b.Nbar, atol=1e-13)


def test_paper_weighting_differs_with_mixed_limits(states):
    lim = np.array([10.0, 10.0, 5.0, 2.0])
    d = states[0]
    Minv = np.linalg.inv(d.M)
    assert (
        np.abs(resolve("paper", d.J, Minv, lim).Jbar - resolve("inertia", d.J, Minv, lim).Jbar).max() > 1e-3
    )


def test_only_inertia_weighting_is_dynamically_consistent(states):
    """Eq. 16: J̄ᵀ M N̄ = 0 for Q ∝ M, not for Q = I or Q = M L⁻² M."""
    lim = np.array([10.0, 10.0, 5.0, 2.0])
    for d in states:
        Minv = np.linalg.inv(d.M)
        assert coupling(resolve("inertia", d.J, Minv, lim), d.M) < 1e-12
        assert coupling(resolve("paper", d.J, Minv, np.full(4, 7.0)), d.M) < 1e-12
        assert coupling(resolve("identity", d.J, Minv, lim), d.M) > 1e-3
        assert coupling(resolve("torque", d.J, Minv, lim), d.M) > 1e-3


def test_torque_weighting_minimizes_normalized_torque(states):
    """Among all z̈ with J z̈ = b, Q = M L⁻² M gives the least ‖L⁻¹ M z̈‖ (eq. 12)."""
    lim = np.array([10.0, 10.0, 5.0, 2.0])
    rng = np.random.default_rng(1)
    b = np.array([1.0, 0.5])
    for d in states[:10]:
        Minv = np.linalg.inv(d.M)
        best = resolve("torque", d.J, Minv, lim)
        x0 = best.Jbar @ b
        f0 = np.linalg.norm((d.M @ x0) / lim)
        for w in ("identity", "inertia"):
            x = resolve(w, d.J, Minv, lim).Jbar @ b
            assert np.linalg.norm((d.M @ x) / lim) >= f0 - 1e-12
        for _ in range(20):  # any other solution: add a null-space motion
            x = x0 + best.Nbar @ rng.normal(size=4)
            assert np.linalg.norm((d.M @ x) / lim) >= f0 - 1e-12


def test_singular_task_is_damped_and_finite():
    """A rank-deficient J (both rows equal) gives a finite damped inverse, not inf/NaN."""
    J = np.array([[1.0, 2.0, 0.5, 0.1], [1.0, 2.0, 0.5, 0.1]])
    res = pseudo_inverse(J)
    assert np.all(np.isfinite(res.Jbar)) and np.all(np.isfinite(res.Nbar))
    assert res.damping > 0
    # near-singular: no damping above the threshold, damping below it, continuous across
    J2 = J.copy()
    J2[1, 3] += 1e-2
    assert pseudo_inverse(J2).damping == 0.0
    J3 = J.copy()
    J3[1, 3] += 1e-9
    r3 = pseudo_inverse(J3)
    assert r3.damping > 0 and np.all(np.isfinite(r3.Jbar))


def test_stretched_arm_is_singular_for_the_arm_but_not_for_the_robot(paper_robot):
    """Arm stretched (θ₂ = 0): the platform still moves the end effector, J keeps rank 2."""
    d = paper_robot.dynamics(np.array([0, 0, 0, 0, 0, 0.3, 0.0]), np.zeros(4))
    assert np.linalg.matrix_rank(d.J[:, 2:]) == 1
    res = resolve("inertia", d.J, np.linalg.inv(d.M), np.full(4, 10.0))
    assert np.all(np.isfinite(res.Jbar))
    np.testing.assert_allclose(d.J @ res.Jbar, np.eye(2), atol=1e-9)


def test_zero_jacobian_raises():
    with pytest.raises(InputError, match="no rank"):
        pseudo_inverse(np.zeros((2, 4)))


def test_unknown_weighting_lists_choices(states):
    d = states[0]
    with pytest.raises(
        ConfigError, match=r"unknown weighting 'mass'.*'identity', 'inertia', 'paper', 'torque'"
    ):
        resolve("mass", d.J, np.linalg.inv(d.M), np.full(4, 10.0))


def test_torque_normalization():
    np.testing.assert_array_equal(torque_normalization([10, 5]), np.diag([10.0, 5.0]))
    for bad in ([10, 0], [10, -1], [np.nan, 1]):
        with pytest.raises(InputError, match="positive"):
            torque_normalization(bad)


@settings(max_examples=100, deadline=None)
@given(
    J=arrays(np.float64, (2, 5), elements=st.floats(-3, 3)),
    seed=st.integers(0, 2**32 - 1),
)
def test_projector_properties_for_random_full_rank_jacobians(J, seed):
    if np.linalg.svd(J, compute_uv=False)[-1] < 1e-3:
        return
    rng = np.random.default_rng(seed)
    M = _spd(rng, 5)
    res = weighted_pseudo_inverse(J, np.linalg.inv(M))
    # the properties are the undamped inverse's: σ_min(J) ≥ 1e-3 does not keep J M⁻¹ Jᵀ's relative
    # condition above the damping threshold (found: J = [[2, 1e-3 …], [1e-3 …]], σ ratio 5e-4)
    assume(res.damping == 0.0)
    np.testing.assert_allclose(J @ res.Jbar, np.eye(2), atol=1e-8)
    np.testing.assert_allclose(J @ res.Nbar, 0, atol=1e-8)
    assert coupling(res, M) < 1e-9
