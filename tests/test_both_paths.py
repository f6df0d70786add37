"""One behaviour on both paths: the operations whose numeric (reference) and symbolic (fast
engine) forms are written differently, evaluated on adversarial inputs — angles at ±π and its odd
multiples, rank-deficient and zero Jacobians, fuzzy inputs far beyond their scalings. Where the
numeric path raises (a zero Jacobian, a non-finite fuzzy input), the symbolic one must not return
a finite number: the runner's non-finite check then stops the run, never a silent result."""

from __future__ import annotations

import math
import re

import casadi as ca
import numpy as np
import pytest

import mobman_pin as mp
from mobman_pin import InputError, SimulationError
from mobman_pin.control.backstepping import wrap_angle
from mobman_pin.control.fuzzy import FuzzyController, FuzzyScaling
from mobman_pin.control.redundancy import damped_inverse
from mobman_pin.ops import ops_of
from mobman_pin.sim.engine import find_compiler

ANGLES = [k * math.pi for k in range(-5, 6)] + [
    math.nextafter(k * math.pi, s) for k in (-3, -1, 1, 3) for s in (-math.inf, math.inf)
]


def test_angles_wrap_the_same_at_every_multiple_of_pi():
    x = ca.SX.sym("x")
    f = ca.Function("wrap", [x], [wrap_angle(x)])
    for a in ANGLES:
        want, got = wrap_angle(a), float(f(a))
        assert -math.pi < got <= math.pi
        # the same angle (within an ulp of ±π, either end of the interval is it)
        assert abs(math.remainder(got - want, 2 * math.pi)) <= 4 * math.ulp(math.pi), a
        if a == round(a / math.pi) * math.pi and round(a / math.pi) % 2:
            assert got == want == math.pi, a  # an odd multiple of π: π on both paths


@pytest.mark.parametrize("n, rank", [(3, 1), (3, 2), (6, 1), (6, 4)])
def test_a_rank_deficient_jacobian_is_damped_the_same(n, rank):
    rng = np.random.default_rng(n + rank)
    W = ca.SX.sym("W", n, n)
    f = ca.Function("d", [W], list(damped_inverse(W)))
    for scale in (1.0, 1e-6, 1e6):
        J = rng.normal(size=(n, rank)) @ rng.normal(size=(rank, 8)) * scale
        A = J @ J.T
        want, want_lam = damped_inverse(A)
        got, got_lam = (np.asarray(v, dtype=float) for v in f(A))
        assert want_lam > 0 and got_lam.item() == pytest.approx(want_lam, rel=1e-9)
        # σ_min of a rank-deficient W is rounding noise on both paths (LAPACK: ~1e-16 σ_max, the
        # Jacobi sweeps: ~1e-13 σ_max), which moves λ² = 1e-6 σ_max − σ_min by up to 1e-7
        np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-6 * np.abs(want).max())


@pytest.mark.parametrize("n", [2, 3, 6])
def test_a_jacobian_without_rank_stops_both_paths(n):
    with pytest.raises(InputError, match="no rank"):
        damped_inverse(np.zeros((n, n)))
    W = ca.SX.sym("W", n, n)
    got = np.asarray(ca.Function("d", [W], [damped_inverse(W)[0]])(np.zeros((n, n))), dtype=float)
    assert not np.isfinite(got).all()


def test_fuzzy_inputs_beyond_their_scalings_saturate_the_same():
    fz = FuzzyController.from_scaling(FuzzyScaling(), resolution=51)
    e, de = ca.SX.sym("e"), ca.SX.sym("de")
    f = ca.Function("fz", [e, de], [fz(e, de)])
    s = fz.scaling
    for a in (-1e9, -10 * s.e_max, -s.e_max, 0.0, s.e_max, 10 * s.e_max, 1e9):
        for b in (-1e9, -10 * s.de_max, -s.de_max, 0.0, s.de_max, 10 * s.de_max, 1e9):
            assert float(f(a, b)) == pytest.approx(fz(a, b), rel=1e-14, abs=1e-14), (a, b)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_a_non_finite_fuzzy_input_stops_both_paths(bad):
    """The numeric path refuses a non-finite input; the symbolic one returns NaN, so that the
    torque is non-finite and the runner stops the run with its time."""
    fz = FuzzyController.from_scaling(FuzzyScaling(), resolution=51)
    with pytest.raises(InputError, match="finite"):
        fz(bad, 0.0)
    e, de = ca.SX.sym("e"), ca.SX.sym("de")
    got = float(ca.Function("fz", [e, de], [fz(e, de)])(bad, 0.0))
    assert math.isnan(got)


class _TargetGone:
    """The scenario's reference, its hand target at infinity from t = 0.1 s: the fuzzy controller's
    input is not finite there, which its numeric path refuses (a check the traced step cannot raise)."""

    def __init__(self, inner) -> None:
        self.inner = inner

    def task_at(self, t):
        x, dx, ddx = self.inner.task_at(t)
        o = ops_of(t, x)
        return x + o.select(t > 0.1, math.inf, 0.0), dx, ddx

    def task(self, t):
        return self.inner.task(t)

    def platform(self, t):
        return self.inner.platform(t)

    def platform_path(self, t):
        return self.inner.platform_path(t)


_CC = pytest.mark.skipif(find_compiler() is None, reason="no C compiler")


@pytest.mark.parametrize(
    "engine, limits",
    [
        ("vm", "none"),  # the rolled step
        ("vm", "qp"),  # the compiled command, the Python limiter
        pytest.param("compiled", "none", marks=[_CC, pytest.mark.slow]),
        pytest.param("compiled", "qp", marks=[_CC, pytest.mark.slow]),  # the compiled limited loop
    ],
)
def test_a_check_the_numeric_path_raises_stops_every_path_with_its_error(engine, limits):
    """The traced step gives a non-finite torque where the numeric path's check refuses the
    state; the runner runs that step's check and raises its error: the reference's (the same
    words, its numbers to rounding), at the same time, with the same partial run."""
    sc = mp.paper_scenario("inertia", duration=0.3, limits=limits)

    def run(on):
        ctrl = mp.build_controller(sc, reference=_TargetGone(sc.trajectory))
        with pytest.raises(SimulationError) as stopped:
            mp.simulate(sc, controller=ctrl, engine=on)
        return stopped.value

    want, got = run("reference"), run(engine)
    number = r"-?\d+\.\d+(?:e-?\d+)?"
    assert re.sub(number, "#", str(want)) == re.sub(number, "#", str(got))  # the same words
    said = [float(x) for x in re.findall(number, str(got))]  # the same numbers (de: to rounding)
    np.testing.assert_allclose(said, [float(x) for x in re.findall(number, str(want))], rtol=1e-12)
    assert "t = 0.1010 s" in str(got) and "fuzzy controller inputs must be finite" in str(got)
    assert isinstance(got.__cause__, InputError)
    np.testing.assert_allclose(got.result.q, want.result.q, atol=1e-9)
