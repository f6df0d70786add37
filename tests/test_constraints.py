"""The constraint layer: A(q), S(q), Ṡ and the wheel geometry read from the URDF (eqs. 2-3)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mobman_pin import DiffDriveGeometry, ModelError

from _helpers import random_state

pytestmark = pytest.mark.quick  # the quick tier: pytest -m quick

finite = st.floats(-10, 10, allow_nan=False)


def test_paper_geometry_read_from_urdf(paper_robot):
    g = paper_robot.geometry
    # Table 2: r = 0.0508 m, b = 0.182 m; (x, y) on the axle midpoint; both wheels drive forward.
    assert g.r == pytest.approx(0.0508, abs=1e-12)
    assert g.half_track == pytest.approx(0.182, abs=1e-12)
    assert (g.y_right, g.y_left, g.x_axle) == pytest.approx((-0.182, 0.182, 0.0), abs=1e-12)
    assert (g.s_right, g.s_left) == (1.0, 1.0)


def test_paper_constraint_matrix_closed_form(paper_robot):
    """A(q) of eq. 2 written out for r = 0.0508, b = 0.182."""
    r, b = 0.0508, 0.182
    for phi in np.linspace(-4, 4, 9):
        c, s = np.cos(phi), np.sin(phi)
        expected = np.array(
            [
                [-s, c, 0, 0, 0, 0, 0],
                [c, s, b, -r, 0, 0, 0],
                [c, s, -b, 0, -r, 0, 0],
            ]
        )
        q = np.array([0.3, -0.2, phi, 1.0, 2.0, 0.5, -0.5])
        np.testing.assert_allclose(paper_robot.constraint_matrix(q), expected, atol=1e-15)


def test_paper_S_is_differential_drive(paper_robot):
    """v = r(θ̇_R + θ̇_L)/2, ω = r(θ̇_R − θ̇_L)/(2b), ẋ = v cos φ, ẏ = v sin φ."""
    r, b = 0.0508, 0.182
    rng = np.random.default_rng(0)
    for _ in range(20):
        q, dz = random_state(paper_robot, rng)
        dq = paper_robot.feasible_velocity_matrix(q) @ dz
        v = r * (dz[0] + dz[1]) / 2
        w = r * (dz[0] - dz[1]) / (2 * b)
        np.testing.assert_allclose(dq[:3], [v * np.cos(q[2]), v * np.sin(q[2]), w], atol=1e-14)
        np.testing.assert_allclose(dq[3:], dz, atol=0)


def test_AS_zero_and_full_rank(any_robot):
    rng = np.random.default_rng(1)
    for _ in range(50):
        q, _ = random_state(any_robot, rng)
        A = any_robot.constraint_matrix(q)
        S = any_robot.feasible_velocity_matrix(q)
        assert A.shape == (3, any_robot.nq) and S.shape == (any_robot.nq, any_robot.h)
        assert np.abs(A @ S).max() < 1e-15
        assert np.linalg.matrix_rank(A) == 3 and np.linalg.matrix_rank(S) == any_robot.h


def test_pinocchio_constraints_annihilate_S_pin(any_robot):
    assert np.abs(any_robot.A_pin @ any_robot.S_pin).max() < 1e-15


def test_Sdot_matches_finite_differences(any_robot):
    rng = np.random.default_rng(2)
    eps = 1e-6
    for _ in range(20):
        q, dz = random_state(any_robot, rng)
        dq = any_robot.feasible_velocity_matrix(q) @ dz
        fd = (
            any_robot.feasible_velocity_matrix(q + eps * dq)
            - any_robot.feasible_velocity_matrix(q - eps * dq)
        ) / (2 * eps)
        np.testing.assert_allclose(any_robot.feasible_velocity_matrix_dot(q, dz), fd, atol=1e-8)


@settings(max_examples=200, deadline=None)
@given(
    r=st.floats(0.01, 0.5),
    y_r=st.floats(-1, -0.01),
    y_l=st.floats(0.01, 1),
    x_a=st.floats(-0.5, 0.5),
    s_r=st.sampled_from([1.0, -1.0]),
    s_l=st.sampled_from([1.0, -1.0]),
    phi=finite,
    wr=finite,
    wl=finite,
)
def test_general_geometry_satisfies_rolling_and_no_slip(r, y_r, y_l, x_a, s_r, s_l, phi, wr, wl):
    """For any coaxial geometry, the body twist B ż makes both wheels roll and not slide."""
    g = DiffDriveGeometry(r=r, y_right=y_r, y_left=y_l, x_axle=x_a, s_right=s_r, s_left=s_l)
    vx, vy, w = g.body_twist_map() @ np.array([wr, wl])
    scale = 1 + abs(wr) + abs(wl)
    # velocity of each wheel centre in the platform frame: (vx − ω y_k, vy + ω x_a)
    assert vx - w * y_r == pytest.approx(s_r * r * wr, abs=1e-12 * scale)
    assert vx - w * y_l == pytest.approx(s_l * r * wl, abs=1e-12 * scale)
    assert vy + w * x_a == pytest.approx(0.0, abs=1e-12 * scale)
    A = g.constraint_matrix(phi, 2)
    c, s = np.cos(phi), np.sin(phi)
    dq = np.array([c * vx - s * vy, s * vx + c * vy, w, wr, wl, 0.3, -0.1])
    assert np.abs(A @ dq).max() < 1e-12 * scale


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"r": 0.0, "y_right": -1, "y_left": 1}, "radius"),
        ({"r": float("nan"), "y_right": -1, "y_left": 1}, "radius"),
        ({"r": 0.1, "y_right": 0.2, "y_left": 0.2}, "apart"),
        ({"r": 0.1, "y_right": -1, "y_left": 1, "s_right": 0.5}, "s_right"),
    ],
)
def test_geometry_rejects_bad_values(kwargs, match):
    with pytest.raises(ModelError, match=match):
        DiffDriveGeometry(**kwargs)
