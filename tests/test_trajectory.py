"""The reference trajectory of eq. 23."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mobman_pin import ConfigError
from mobman_pin.control.trajectory import PaperTrajectory

pytestmark = pytest.mark.quick  # the quick tier: pytest -m quick


def test_eq23_values():
    tr = PaperTrajectory()
    for t in (0.0, 1.3, 7.5, 20.0):
        ref = tr.task(t)
        np.testing.assert_allclose(
            ref.x, [0.2 * t + 0.3, 0.5 + 0.25 * math.sin(0.2 * math.pi * t)], atol=1e-15
        )
        p = tr.platform(t)
        assert (p.x, p.y, p.phi, p.v, p.w) == pytest.approx((0.2 * t, 0.0, 0.0, 0.2, 0.0))


def test_derivatives_by_finite_differences():
    tr = PaperTrajectory(ee_amplitude=0.4, ee_omega=1.3)
    eps = 1e-5
    for t in np.linspace(0, 10, 7):
        r = tr.task(t)
        np.testing.assert_allclose(r.dx, (tr.task(t + eps).x - tr.task(t - eps).x) / (2 * eps), atol=1e-8)
        np.testing.assert_allclose(r.ddx, (tr.task(t + eps).dx - tr.task(t - eps).dx) / (2 * eps), atol=1e-7)


def test_vectorized_over_time():
    tr = PaperTrajectory()
    t = np.linspace(0, 20, 11)
    ref = tr.task(t)
    assert ref.x.shape == (11, 2) and ref.dx.shape == (11, 2) and ref.ddx.shape == (11, 2)
    np.testing.assert_allclose(ref.x[3], tr.task(t[3]).x)
    assert tr.platform_path(t).shape == (11, 2)


def test_bad_parameters():
    with pytest.raises(ConfigError, match="platform_speed"):
        PaperTrajectory(platform_speed=0.0)
    with pytest.raises(ConfigError, match="ee_amplitude"):
        PaperTrajectory(ee_amplitude=float("inf"))
