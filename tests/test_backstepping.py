"""Platform backstepping (eqs. 20-22)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mobman_pin import ConfigError
from mobman_pin.control.backstepping import BacksteppingController, BacksteppingGains, wrap_angle
from mobman_pin.control.trajectory import PlatformReference

pytestmark = pytest.mark.quick  # the quick tier: pytest -m quick


@settings(max_examples=300, deadline=None)
@given(st.floats(-1e3, 1e3))
def test_wrap_angle_range_and_equivalence(a):
    w = wrap_angle(a)
    assert -math.pi < w <= math.pi
    assert math.cos(w) == pytest.approx(math.cos(a), abs=1e-9)
    assert math.sin(w) == pytest.approx(math.sin(a), abs=1e-9)


def test_wrap_angle_boundaries():
    assert wrap_angle(math.pi) == math.pi
    assert wrap_angle(-math.pi) == math.pi
    assert wrap_angle(3 * math.pi / 2) == pytest.approx(-math.pi / 2)


def test_paper_R_matrix(paper_robot):
    r, b = 0.0508, 0.182
    ctl = BacksteppingController(paper_robot.geometry)
    np.testing.assert_allclose(ctl.R, np.array([[1, b], [1, -b]]) / r, atol=1e-12)


def test_errors_of_eq21(paper_robot):
    ctl = BacksteppingController(paper_robot.geometry)
    ref = PlatformReference(1.0, 2.0, 0.5, 0.2, 0.0)
    phi = 2.0
    e1, e2, e3 = ctl.errors(np.array([0.3, -0.4, phi]), ref)
    dx, dy = 1.0 - 0.3, 2.0 + 0.4
    assert e1 == pytest.approx(math.cos(phi) * dx + math.sin(phi) * dy)
    assert e2 == pytest.approx(-math.sin(phi) * dx + math.cos(phi) * dy)
    assert e3 == pytest.approx(0.5 - 2.0)


def test_no_error_feeds_forward_the_reference(paper_robot):
    """Zero pose error and wheel rates matching (v_d, w_d): no acceleration command."""
    g = BacksteppingGains()
    ctl = BacksteppingController(paper_robot.geometry, g)
    v_d, w_d = 0.2, 0.3
    r, b = 0.0508, 0.182
    wheels = np.array([(v_d + b * w_d) / r, (v_d - b * w_d) / r])
    cmd = ctl(np.array([1.0, 1.0, 0.4]), wheels, PlatformReference(1.0, 1.0, 0.4, v_d, w_d))
    assert cmd.v_c == pytest.approx(v_d) and cmd.w_c == pytest.approx(w_d)
    np.testing.assert_allclose(cmd.u_wheels, 0, atol=1e-12)


def test_kinematic_closed_loop_converges_and_lyapunov_decreases(paper_robot):
    """Kanayama's law on the unicycle: V = ½(e₁² + e₂²) + (1 − cos e₃)/k₂ never increases and the
    errors vanish (an independent check of eq. 20 and of the signs of eq. 21)."""
    g = BacksteppingGains()
    ctl = BacksteppingController(paper_robot.geometry, g)
    x, y, phi = 0.0, 0.3, math.pi / 2
    dt, v_d = 1e-3, 0.2

    def V(e):
        return 0.5 * (e[0] ** 2 + e[1] ** 2) + (1 - math.cos(e[2])) / g.k2

    last = None
    for i in range(20000):
        t = i * dt
        ref = PlatformReference(v_d * t, 0.0, 0.0, v_d, 0.0)
        e = ctl.errors(np.array([x, y, phi]), ref)
        v_c = v_d * math.cos(e[2]) + g.k1 * e[0]
        w_c = g.k2 * v_d * e[1] + g.k3 * v_d * math.sin(e[2])
        if last is not None:
            assert V(e) <= last + 1e-9
        last = V(e)
        x, y, phi = x + dt * v_c * math.cos(phi), y + dt * v_c * math.sin(phi), phi + dt * w_c
    assert last < 1e-6


@pytest.mark.parametrize("name", ["k1", "k2", "k3", "K_pv", "K_pw"])
def test_gains_must_be_positive(name):
    with pytest.raises(ConfigError, match=name):
        BacksteppingGains(**{name: 0.0})
    with pytest.raises(ConfigError, match=name):
        BacksteppingGains(**{name: float("nan")})
