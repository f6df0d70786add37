"""The Mamdani fuzzy task-space controller (paper Sec. 3.1, Table 1): mobman_pin.control.fuzzy."""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mobman_pin.control.fuzzy import (
    MEMBERSHIP_PARAMS,
    OUTPUT_TERMS,
    PAPER_RULE_TABLE,
    POSITION_ERROR_TERMS,
    VELOCITY_ERROR_TERMS,
    FuzzyController,
    FuzzyScaling,
    FuzzyTaskController,
    build_control_system,
    lookup_table,
)
from mobman_pin.errors import ConfigError, InputError, MobmanError

# Table 1 of the paper, typed from the printed table. The printed captions are swapped; the set
# names decide: rows are the position-error sets, columns the velocity-error sets.
TABLE_1_TEXT = """
        FL  ML  C   MR  FR
  BN    LB  LB  LB  Z   RS
  SN    LB  LS  LS  Z   RS
  Z     LB  LS  Z   RS  RB
  SP    LS  Z   RS  RS  RB
  BP    LS  Z   RB  RB  RB
"""
E_SETS = ["BN", "SN", "Z", "SP", "BP"]  # position error, most negative first
DE_SETS = ["FL", "ML", "C", "MR", "FR"]  # velocity error, most negative first
U_SETS = ["LB", "LS", "Z", "RS", "RB"]  # output, LB most negative, RB most positive


def _paper_rules() -> dict[tuple[str, str], str]:
    lines = [ln.split() for ln in TABLE_1_TEXT.strip().splitlines()]
    header, rows = lines[0], lines[1:]
    return {(row[0], de): out for row in rows for de, out in zip(header, row[1:], strict=True)}


RULES = _paper_rules()

# Scalings other than the defaults, so that the physical scaling is exercised too.
E_MAX, DE_MAX, U_MAX = 0.05, 0.4, 3.0
RANGE = 2.0 * U_MAX  # the output universe [-u_max, u_max]
TOL = 1e-3 * RANGE  # required agreement of the compiled evaluator with scikit-fuzzy


def _mf(u: np.ndarray, params: tuple[float, ...]) -> np.ndarray:
    """Independent trimf/trapmf (the module's parameters, our own evaluation)."""
    if len(params) == 3:
        a, b, c = params
        rise = np.ones_like(u) if a == b else (u - a) / (b - a)
        fall = np.ones_like(u) if b == c else (c - u) / (c - b)
    else:
        a, b, c, d = params
        rise = np.ones_like(u) if a == b else (u - a) / (b - a)
        fall = np.ones_like(u) if c == d else (d - u) / (d - c)
    return np.clip(np.minimum(rise, fall), 0.0, 1.0)


def _centroid(params: tuple[float, ...]) -> float:
    """Centroid of one whole (unclipped) set on [-1, 1], by fine numerical integration."""
    u = np.linspace(-1.0, 1.0, 600_001)
    m = _mf(u, params)
    return float(np.trapezoid(u * m, u) / np.trapezoid(m, u))


def _core(params: tuple[float, ...]) -> float:
    """A point where this set has membership 1 and every other set 0 (peak or plateau centre)."""
    return params[1] if len(params) == 3 else 0.5 * (params[1] + params[2])


@functools.cache
def _shared() -> FuzzyController:
    """One controller for the whole module (its scikit-fuzzy system is built once)."""
    return FuzzyController(e_max=E_MAX, de_max=DE_MAX, u_max=U_MAX)


@pytest.fixture(scope="module")
def ctrl() -> FuzzyController:
    return _shared()


@pytest.fixture(scope="module")
def dense(ctrl):
    """A dense grid (122 × 122, reaching 20 % beyond the universe, not aligned with the lookup
    table) plus random off-grid points, with scikit-fuzzy's answer computed once."""
    g = np.linspace(-1.2, 1.2, 122)
    en, den = (a.ravel() for a in np.meshgrid(g, g, indexing="ij"))
    rng = np.random.default_rng(20240607)
    en = np.concatenate([en, rng.uniform(-1.1, 1.1, 600)])
    den = np.concatenate([den, rng.uniform(-1.1, 1.1, 600)])
    e, de = en * E_MAX, den * DE_MAX
    return e, de, np.asarray(ctrl.evaluate_reference(e, de))


# ---- the rule table -------------------------------------------------------------------------


def test_module_table_is_the_papers_table():
    assert tuple(POSITION_ERROR_TERMS) == tuple(E_SETS)
    assert tuple(VELOCITY_ERROR_TERMS) == tuple(DE_SETS)
    assert tuple(OUTPUT_TERMS) == tuple(U_SETS)
    for i, es in enumerate(E_SETS):
        for j, ds in enumerate(DE_SETS):
            assert PAPER_RULE_TABLE[i][j] == RULES[(es, ds)], (es, ds)


def test_control_system_has_exactly_the_papers_rules():
    import numpy as np_

    system = build_control_system()
    found = {}
    for rule in system.rules:
        ante = rule.antecedent
        assert ante.kind == "and"
        assert rule.and_func is np_.fmin
        terms = {ante.term1.parent.label: ante.term1.label, ante.term2.parent.label: ante.term2.label}
        (cons,) = rule.consequent
        assert cons.term.parent.label == "u"
        assert cons.weight == 1.0
        key = (terms["e"], terms["de"])
        assert key not in found, f"duplicate rule {key}"
        found[key] = cons.term.label
    assert found == RULES
    (u,) = list(system.consequents)
    assert u.defuzzify_method == "centroid"


def test_rule_table_is_monotone_and_antisymmetric():
    rank = {s: k for k, s in enumerate(U_SETS)}
    t = np.array([[rank[RULES[(es, ds)]] for ds in DE_SETS] for es in E_SETS])
    assert np.all(np.diff(t, axis=0) >= 0) and np.all(np.diff(t, axis=1) >= 0)
    assert np.array_equal(t[::-1, ::-1] - 2, -(t - 2))


@pytest.mark.parametrize("es", E_SETS)
@pytest.mark.parametrize("ds", DE_SETS)
def test_each_rule_fires_alone_at_its_set_cores(ctrl, es, ds):
    """At the cores of one e-set and one ė-set only that rule fires (strength 1), so the output is
    the centroid of the consequent the paper's table names."""
    e = _core(MEMBERSHIP_PARAMS[E_SETS.index(es)]) * E_MAX
    de = _core(MEMBERSHIP_PARAMS[DE_SETS.index(ds)]) * DE_MAX
    centroids = np.array([_centroid(p) for p in MEMBERSHIP_PARAMS]) * U_MAX
    expected = centroids[U_SETS.index(RULES[(es, ds)])]
    for value in (ctrl(e, de), ctrl.evaluate_reference(e, de), float(ctrl.evaluate_exact(e, de))):
        assert value == pytest.approx(expected, abs=TOL)
        assert int(np.argmin(np.abs(centroids - value))) == U_SETS.index(RULES[(es, ds)])


def test_sign_convention():
    c = FuzzyController()
    s = c.scaling
    # e = x_d − x > 0: the axis lags behind, accelerate forward; same for the velocity error.
    assert c(0.5 * s.e_max, 0.0) > 0.0 and c(0.0, 0.5 * s.de_max) > 0.0
    assert c(-0.5 * s.e_max, 0.0) < 0.0 and c(0.0, -0.5 * s.de_max) < 0.0
    assert c(0.0, 0.0) == pytest.approx(0.0, abs=1e-12)


# ---- agreement with scikit-fuzzy --------------------------------------------------------------


def test_compiled_matches_skfuzzy_on_dense_grid(ctrl, dense):
    e, de, ref = dense
    vec = ctrl.evaluate(e, de)
    assert np.max(np.abs(vec - ref)) <= TOL
    scalar = np.array([ctrl(a, b) for a, b in zip(e.tolist(), de.tolist(), strict=True)])
    assert np.max(np.abs(scalar - ref)) <= TOL
    assert np.max(np.abs(scalar - vec)) <= 1e-12 * U_MAX


def test_exact_vectorized_matches_skfuzzy(ctrl, dense):
    e, de, ref = dense
    # scikit-fuzzy samples the output universe every 1/150 and misses kinks between samples,
    # hence a tolerance ten times tighter than the compiled one rather than rounding level.
    assert np.max(np.abs(ctrl.evaluate_exact(e, de) - ref)) <= 0.1 * TOL


def test_array_reference_equals_scalar_reference(ctrl, dense):
    e, de, ref = dense
    for k in (0, 777, 7000, len(e) - 1):
        assert ctrl.evaluate_reference(float(e[k]), float(de[k])) == pytest.approx(ref[k], abs=1e-12)


def test_compiled_matches_exact_off_grid():
    c = FuzzyController(E_MAX, DE_MAX, U_MAX)
    rng = np.random.default_rng(7)
    e = rng.uniform(-1.0, 1.0, 50_000) * E_MAX
    de = rng.uniform(-1.0, 1.0, 50_000) * DE_MAX
    assert np.max(np.abs(c.evaluate(e, de) - c.evaluate_exact(e, de))) <= TOL


# The compiled controller's speed against scikit-fuzzy (≥ 1000×) is a benchmark, measured against
# its baseline in the same run: benchmarks/test_bench_core.py (test_fuzzy_compiled, test_fuzzy_skfuzzy).


# ---- symmetry, monotonicity, saturation ---------------------------------------------------------

norm = st.floats(-1.3, 1.3, allow_nan=False)


@given(norm, norm)
@settings(max_examples=300, deadline=None)
def test_antisymmetric(x, y):
    c = FuzzyController(E_MAX, DE_MAX, U_MAX)
    e, de = x * E_MAX, y * DE_MAX
    assert c(-e, -de) == pytest.approx(-c(e, de), abs=1e-12 * U_MAX)
    assert float(c.evaluate_exact(-e, -de)) == pytest.approx(-float(c.evaluate_exact(e, de)), abs=1e-12)


@given(norm, norm)
@settings(max_examples=300, deadline=None)
def test_monotone_along_the_axes(a, b):
    """On the lines ė = 0 and e = 0 the surface is non-decreasing (exactly, up to rounding)."""
    c = FuzzyController(E_MAX, DE_MAX, U_MAX)
    lo, hi = min(a, b), max(a, b)
    assert c(hi * E_MAX, 0.0) >= c(lo * E_MAX, 0.0) - 1e-12
    assert c(0.0, hi * DE_MAX) >= c(0.0, lo * DE_MAX) - 1e-12
    ex = c.evaluate_exact(np.array([lo, hi, 0.0, 0.0]) * E_MAX, np.array([0.0, 0.0, lo, hi]) * DE_MAX)
    assert ex[1] >= ex[0] - 1e-12 and ex[3] >= ex[2] - 1e-12


@given(norm, norm, norm)
@settings(max_examples=60, deadline=None)
def test_monotone_wherever_the_reference_is(a, b, other):
    """Off the axes min-max Mamdani inference is not monotone everywhere (see the next test); the
    compiled controller must be non-decreasing in e and in ė wherever scikit-fuzzy is, and never
    fall by more than scikit-fuzzy does (up to the agreement tolerance)."""
    c = _shared()
    lo, hi = min(a, b), max(a, b)
    e = np.array([lo * E_MAX, hi * E_MAX, other * E_MAX, other * E_MAX])
    de = np.array([other * DE_MAX, other * DE_MAX, lo * DE_MAX, hi * DE_MAX])
    ref = c.evaluate_reference(e, de)
    comp = c.evaluate(e, de)
    assert comp[1] - comp[0] >= min(0.0, ref[1] - ref[0]) - 2 * TOL
    assert comp[3] - comp[2] >= min(0.0, ref[3] - ref[2]) - 2 * TOL


def test_max_aggregation_dip_is_a_property_of_the_reference(ctrl):
    """Rows Z and SP both give RB in column FR. At ė with μ_MR small and μ_FR large, moving e from
    the Z peak (0) to the Z/SP crossing lowers RB's firing max(min(μ_Z, μ_FR), min(μ_SP, μ_FR))
    from μ_FR to 0.5 while RS keeps μ_MR: the output falls although e grew."""
    de = 0.62 * DE_MAX
    z_peak, crossing, sp_peak = (
        _core(MEMBERSHIP_PARAMS[2]),
        0.5 * (_core(MEMBERSHIP_PARAMS[2]) + _core(MEMBERSHIP_PARAMS[3])),
        _core(MEMBERSHIP_PARAMS[3]),
    )
    for f in (ctrl.evaluate_reference, ctrl):
        u0, u1, u2 = (float(f(x * E_MAX, de)) for x in (z_peak, crossing, sp_peak))
        assert u1 < u0 - 0.01 * U_MAX and u1 < u2 - 0.01 * U_MAX


def test_saturation_outside_the_universe(ctrl):
    rng = np.random.default_rng(11)
    for x, y in rng.uniform(-1, 1, (50, 2)):
        e, de = x * E_MAX, y * DE_MAX
        assert ctrl(10 * E_MAX, de) == ctrl(E_MAX, de)
        assert ctrl(-1e6 * E_MAX, de) == ctrl(-E_MAX, de)
        assert ctrl(e, 3 * DE_MAX) == ctrl(e, DE_MAX)
        assert ctrl(e, -1e300) == ctrl(e, -DE_MAX)
    big = np.array([5.0, -5.0, 1e200]) * E_MAX
    assert np.array_equal(
        ctrl.evaluate(big, 0.3 * DE_MAX), ctrl.evaluate(np.clip(big, -E_MAX, E_MAX), 0.3 * DE_MAX)
    )
    assert ctrl.evaluate_reference(7 * E_MAX, -0.2 * DE_MAX) == pytest.approx(
        ctrl.evaluate_reference(E_MAX, -0.2 * DE_MAX), abs=1e-12
    )


def test_output_range_is_the_lone_end_trapezoid(ctrl, dense):
    # Beyond e_max and ė_max only (BP, FR) -> RB fires: the centroid of the RB trapezoid.
    top = _centroid(MEMBERSHIP_PARAMS[-1]) * U_MAX
    assert top < U_MAX
    assert ctrl(3 * E_MAX, 3 * DE_MAX) == pytest.approx(top, abs=1e-9)
    assert ctrl.evaluate_reference(3 * E_MAX, 3 * DE_MAX) == pytest.approx(top, abs=1e-6)
    lo, hi = ctrl.output_range
    assert hi == pytest.approx(top, abs=1e-9) and lo == pytest.approx(-top, abs=1e-9)
    e, de, ref = dense
    assert np.all(ctrl.evaluate(e, de) <= hi + 1e-12) and np.all(ctrl.evaluate(e, de) >= lo - 1e-12)
    assert np.all(ref <= hi + 1e-6) and np.all(ref >= lo - 1e-6)


def test_small_signal_gains():
    """Along e near 0 (ė = 0) only (Z, C) -> Z and (SP, C) -> RS fire, with strengths 1 − h and
    h = e_n/w (w = 1/3, the Z half-width). To first order in h the clipped RS adds a plateau of
    height h and length w centred at 1.5 w on top of the Z triangle (area w), so u_n ≈ 1.5 w h =
    1.5 e_n, i.e. k_p = 1.5 u_max/e_max; by the table's symmetry k_d = 1.5 u_max/de_max."""
    c = _shared()
    kp, kd = c.small_signal_gains
    assert kp == pytest.approx(1.5 * U_MAX / E_MAX, rel=1e-6)
    assert kd == pytest.approx(1.5 * U_MAX / DE_MAX, rel=1e-6)

    def richardson(f, h):  # central differences of scikit-fuzzy, O(h) term removed
        s1 = (f(h) - f(-h)) / (2 * h)
        s2 = (f(2 * h) - f(-2 * h)) / (4 * h)
        return 2 * s1 - s2

    assert richardson(lambda x: c.evaluate_reference(x, 0.0), 0.005 * E_MAX) == pytest.approx(kp, rel=0.01)
    assert richardson(lambda y: c.evaluate_reference(0.0, y), 0.005 * DE_MAX) == pytest.approx(kd, rel=0.01)
    # PD-like where e·ė < 0 (error shrinking); where e·ė > 0 the rules sharing RS take the max.
    h = 1e-4
    pd = kp * h * E_MAX - 0.5 * kd * h * DE_MAX
    assert float(c.evaluate_exact(h * E_MAX, -0.5 * h * DE_MAX)) == pytest.approx(pd, rel=1e-2)
    assert float(c.evaluate_exact(h * E_MAX, 0.5 * h * DE_MAX)) == pytest.approx(kp * h * E_MAX, rel=1e-2)


def test_gains_and_range_scale_with_the_scalings():
    a, b = FuzzyController(0.1, 0.2, 1.0), FuzzyController(0.2, 0.1, 4.0)
    (kpa, kda), (kpb, kdb) = a.small_signal_gains, b.small_signal_gains
    assert kpb == pytest.approx(kpa * 4.0 / 2.0, rel=1e-9) and kdb == pytest.approx(kda * 4.0 * 2.0, rel=1e-9)
    assert b.output_range[1] == pytest.approx(4.0 * a.output_range[1], rel=1e-12)
    assert b(0.1, 0.05) == pytest.approx(4.0 * a(0.05, 0.1), rel=1e-12)


# ---- no rule fires ------------------------------------------------------------------------------


@pytest.mark.filterwarnings("ignore:Passing more than 2 positional arguments:DeprecationWarning")
def test_no_rule_fires_is_handled():
    """Drop the rule (SN, ML); at the cores of SN and ML no other rule fires. scikit-fuzzy then
    leaves the output out of sim.output; the controller must answer 0 (no action) everywhere."""
    from skfuzzy import control as skctrl

    table = [list(r) for r in PAPER_RULE_TABLE]
    table[E_SETS.index("SN")][DE_SETS.index("ML")] = None
    x = _core(MEMBERSHIP_PARAMS[E_SETS.index("SN")])
    y = _core(MEMBERSHIP_PARAMS[DE_SETS.index("ML")])

    sim = skctrl.ControlSystemSimulation(build_control_system(table))
    sim.input["e"], sim.input["de"] = x, y
    sim.compute()
    assert "u" not in sim.output  # the scikit-fuzzy behaviour that must not reach a user

    c = FuzzyController(E_MAX, DE_MAX, U_MAX, rule_table=table)
    e, de = x * E_MAX, y * DE_MAX
    assert c.evaluate_reference(e, de) == 0.0
    assert c(e, de) == pytest.approx(0.0, abs=1e-12 * U_MAX)  # interpolation at a table node
    assert float(c.evaluate_exact(e, de)) == 0.0
    # Array reference with one silent point among ordinary ones.
    ea = np.array([e, 0.3 * E_MAX, -0.7 * E_MAX])
    da = np.array([de, -0.2 * DE_MAX, 0.9 * DE_MAX])
    ref = c.evaluate_reference(ea, da)
    assert ref[0] == 0.0
    np.testing.assert_allclose(ref[1:], c.evaluate_exact(ea, da)[1:], atol=0.1 * TOL)


def test_reference_with_an_unused_output_set():
    """scikit-fuzzy's array mode cannot handle an output set no rule uses; the reference must
    still answer (RB replaced by RS everywhere)."""
    table = [["RS" if lab == "RB" else lab for lab in row] for row in PAPER_RULE_TABLE]
    c = FuzzyController(E_MAX, DE_MAX, U_MAX, rule_table=table)
    e = np.array([0.9, 0.1, -0.4]) * E_MAX
    de = np.array([0.9, 0.8, -0.1]) * DE_MAX
    np.testing.assert_allclose(c.evaluate_reference(e, de), c.evaluate_exact(e, de), atol=0.1 * TOL)
    np.testing.assert_allclose(c.evaluate(e, de), c.evaluate_exact(e, de), atol=TOL)


# ---- configuration and input errors ---------------------------------------------------------------


@pytest.mark.parametrize("field", ["e_max", "de_max", "u_max"])
@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan, math.inf, -math.inf, "0.1", None, True])
def test_invalid_scalings_raise_config_error(field, bad):
    kwargs = {"e_max": 0.1, "de_max": 0.2, "u_max": 1.0, field: bad}
    with pytest.raises(ConfigError, match=field):
        FuzzyScaling(**kwargs)
    with pytest.raises(ConfigError, match=field):
        FuzzyController(**kwargs)


def test_scaling_is_frozen_and_validated_types():
    s = FuzzyScaling(1, 2, 3)
    assert (s.e_max, s.de_max, s.u_max) == (1.0, 2.0, 3.0) and isinstance(s.e_max, float)
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.e_max = 2.0  # type: ignore[misc]
    assert FuzzyController.from_scaling(s).scaling == s
    with pytest.raises(ConfigError):
        FuzzyController.from_scaling((1.0, 2.0, 3.0))  # type: ignore[arg-type]
    assert issubclass(ConfigError, MobmanError)


@pytest.mark.parametrize("resolution", [0, 1, 2.5, True, "301", 10**6])
def test_invalid_resolution(resolution):
    with pytest.raises(ConfigError, match="resolution"):
        FuzzyController(resolution=resolution)


@pytest.mark.parametrize(
    "table",
    [
        PAPER_RULE_TABLE[:4],
        [row[:4] for row in PAPER_RULE_TABLE],
        [
            ["XX" if (i, j) == (2, 2) else lab for j, lab in enumerate(row)]
            for i, row in enumerate(PAPER_RULE_TABLE)
        ],
        [[None] * 5 for _ in range(5)],
    ],
)
def test_invalid_rule_table(table):
    with pytest.raises(ConfigError):
        build_control_system(table)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_inputs_raise_input_error(ctrl, bad):
    for args in ((bad, 0.0), (0.0, bad), (np.float64(bad), 0.01)):
        with pytest.raises(InputError):
            ctrl(*args)
    with pytest.raises(InputError):
        ctrl.evaluate(np.array([0.0, bad]), 0.0)
    with pytest.raises(InputError):
        ctrl.evaluate_exact(0.0, np.array([bad]))
    with pytest.raises(InputError):
        ctrl.evaluate_reference(bad, 0.0)
    with pytest.raises(InputError):
        ctrl.task_acceleration(bad, 0.0, 0.0)
    with pytest.raises(InputError):
        ctrl.evaluate(np.zeros(3), np.zeros(4))  # shapes do not broadcast


# ---- lookup table and task-space law --------------------------------------------------------------


def test_table_is_cached():
    first = lookup_table(289)  # a resolution no other test builds
    assert lookup_table(289)[0] is first[0]
    assert FuzzyController(resolution=289)._table.nodes is first[0]
    nodes, centres = first
    assert nodes.shape == (289, 289) and centres.shape == (288, 288)
    assert not nodes.flags.writeable


def test_coarse_resolution_is_less_accurate_but_consistent():
    fine, coarse = FuzzyController(E_MAX, DE_MAX, U_MAX), FuzzyController(E_MAX, DE_MAX, U_MAX, resolution=25)
    rng = np.random.default_rng(5)
    e, de = rng.uniform(-1, 1, 5000) * E_MAX, rng.uniform(-1, 1, 5000) * DE_MAX
    exact = fine.evaluate_exact(e, de)
    err_fine = np.max(np.abs(fine.evaluate(e, de) - exact))
    err_coarse = np.max(np.abs(coarse.evaluate(e, de) - exact))
    assert err_fine < err_coarse < 0.05 * RANGE


def test_task_acceleration_and_two_axis_law():
    c = FuzzyController(E_MAX, DE_MAX, U_MAX)
    assert c.task_acceleration(0.3, 0.01, -0.02) == pytest.approx(0.3 + c(0.01, -0.02), abs=1e-15)
    sx, sy = FuzzyScaling(E_MAX, DE_MAX, U_MAX), FuzzyScaling(0.2, 0.3, 1.0)
    task = FuzzyTaskController([sx, sy])
    e, de = np.array([0.01, -0.05]), np.array([-0.05, -0.1])
    fb = task.feedback(e, de)
    cy = FuzzyController.from_scaling(sy)
    assert fb.shape == (2,) and task.m == 2
    assert fb[0] == pytest.approx(c(0.01, -0.05), abs=1e-12)
    assert fb[1] == pytest.approx(cy(-0.05, -0.1), abs=1e-12)
    assert FuzzyTaskController(sx, m=3).feedback(np.full(3, 0.01), np.zeros(3)).shape == (3,)
    with pytest.raises(InputError, match="2 entries"):
        task.feedback(np.array([0.1, 0.2, 0.3]), de)
    with pytest.raises(InputError):
        task.feedback(e, np.array([0.0, math.nan]))
    with pytest.raises(ConfigError):
        FuzzyTaskController(sx, m=0)
