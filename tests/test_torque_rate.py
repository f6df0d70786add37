"""The drives' torque-rate limit (issue 33): ``|T_k − T_k^prev| ≤ dt · Ṫ^lim_k`` in the qp stack,
from the torque the controller carries, on both engines."""

from __future__ import annotations

import math

import numpy as np
import pytest

import mobman_pin as mp
from mobman_pin import ConfigError, ModelError
from mobman_pin.control.constraint_stack import Priority, TorqueRateLimit
from mobman_pin.control.limits import LimiterInput, QPLimiter
from mobman_pin.control.task_space import LawTerms
from mobman_pin.sim.assembly import constraint_stack
from mobman_pin.sim.engine.limit_tracing import check_limit, not_compiled_because

DIFF = mp.DiffDriveBase(mass=40.0, size=(0.6, 0.45, 0.25), wheel_radius=0.1, half_track=0.25)


@pytest.fixture(scope="module")
def panda():
    return mp.mount("panda", DIFF, (0.12, 0.0, DIFF.top), load_geometry=False)


#: The rows hold to the QP's tolerance on them (limits.py: 1e-7 of the bound, which is ~10 N·m).
TOL = 1e-5


def _step(tau: np.ndarray, tau_prev: np.ndarray) -> LimiterInput:
    """A step with M = I and a task on joint 2 alone that the law's torque meets (J = e₂, u_T =
    τ_law,2): both QP levels then take the torque nearest the law's in the plain norm, the law's
    torque clipped to the box and the band."""
    h, z = tau.size, np.zeros
    terms = LawTerms(z((h, 1)), z((h, h)), tau.copy())
    eye, J = np.eye(h), np.eye(h)[[2]]
    ddx = tau[[2]]
    return LimiterInput(
        0.0, z(3 + h), z(h), tau, terms, ddx, z(1), z(h), eye, eye, z(h), J, z(1), None, tau_prev
    )


def test_the_rows_keep_each_torque_within_its_band_of_the_last_one():
    """A law torque 5 N·m per joint away from the last: each applied torque within dt·Ṫ^lim of the
    last (2 N·m here: the law's clipped to the band), the joint without a rate limit free to go; a
    law torque inside the band is applied unchanged."""
    rng = np.random.default_rng(3)
    h, dt = 4, 1e-3
    rates = np.array([2000.0, 2000.0, math.inf, 2000.0])
    lim = np.full(h, 50.0)
    limiter = QPLimiter(lim, "inertia", limits=(TorqueRateLimit(rates, lim, dt),))
    prev = rng.uniform(-10, 10, h)
    far = prev + np.array([5.0, -5.0, 5.0, 5.0])
    tau, active = limiter.limit(_step(far, prev))
    assert active
    np.testing.assert_allclose(tau - prev, [2.0, -2.0, 5.0, 2.0], rtol=0, atol=TOL)
    near = prev + np.array([1.5, -1.0, 30.0, 0.5])
    tau, active = limiter.limit(_step(near, prev))
    assert not active and np.array_equal(tau, near)


def test_a_last_torque_outside_the_box_is_clipped_into_it():
    """Before the first step the last torque is the one that holds the robot, which may lie outside
    the box: the band is around its clipped value, so the rows and the box always meet (nothing
    relaxed)."""
    lim = np.full(3, 10.0)
    limiter = QPLimiter(lim, "inertia", limits=(TorqueRateLimit(np.full(3, 1000.0), lim, 1e-3),))
    prev = np.array([25.0, -30.0, 0.0])
    tau, _ = limiter.limit(_step(np.array([20.0, -20.0, 3.0]), prev))
    np.testing.assert_allclose(tau, [10.0, -10.0, 1.0], rtol=0, atol=TOL)
    assert limiter.diagnostics()["limit_relaxed"] == 0


def test_the_limit_is_traced_as_it_is_computed(panda):
    """Its rows traced on symbols equal its numeric rows at random states (check_limit), and a
    controller with it runs in the compiled loop."""
    sc = mp.robot_scenario(panda, duration=0.01, limits="qp")
    stack = constraint_stack(sc, panda)
    rate = next(lim for lim in stack if isinstance(lim, TorqueRateLimit))
    assert rate.priority is Priority.TORQUE_RATE
    assert check_limit(rate, panda, 3) is None
    assert not_compiled_because(mp.build_controller(sc, panda)) is None


def test_a_mounted_panda_has_frankas_rates_and_other_arms_none(panda):
    """libfranka's kMaxTorqueRate, 1000 N·m/s per joint, on the arm; none on the wheels or a UR5."""
    assert panda.torque_rate_limits.tolist() == [math.inf, math.inf] + [1000.0] * 7
    ur5 = mp.mount("ur5", DIFF, (0.1, 0.0, DIFF.top), load_geometry=False)
    assert np.isinf(ur5.torque_rate_limits).all()
    sc = mp.robot_scenario(ur5, duration=0.01, limits="qp")
    assert not any(isinstance(lim, TorqueRateLimit) for lim in constraint_stack(sc, ur5))


def _jumps(result) -> np.ndarray:
    return np.abs(np.diff(result.tau[:, 2:], axis=0)).max(axis=0)


def test_the_arms_torques_change_at_most_at_the_drives_rate(panda):
    """The Panda asked ±2 m sideways (out of reach) under qp, 0.6 s on the fast engine: without a
    rate limit its torques jump by more than 7 N·m in one millisecond; with Franka's 1000 N·m/s
    (its default), by at most 1 N·m, every other limit held; and the metric says so."""
    free = mp.simulate(
        mp.robot_scenario(panda, duration=0.6, limits="qp", ee_amplitude=2.0, torque_rate_limit=math.inf),
        engine="fast",
    )
    assert _jumps(free).max() > 7.0
    sc = mp.robot_scenario(panda, duration=0.6, limits="qp", ee_amplitude=2.0)
    r = mp.simulate(sc, engine="fast")
    assert _jumps(r).max() <= 1.0 + TOL
    m = r.metrics()
    assert m["max_torque_ratio"] <= 1.0 + 1e-9 and m["peak_velocity_ratio"] <= 1.0
    assert m["max_position_violation"] <= 1e-6 and m["min_self_distance"] >= sc.limits.collision_margin - 1e-4
    assert m["max_torque_rate"] == pytest.approx(np.abs(np.diff(r.tau, axis=0)).max() / sc.dt)
    # the start: ramping from the torque that holds the arm
    q, dz = mp.initial_state(sc)
    hold = panda.allocate(panda.mass_and_bias(q, dz)[1])
    assert np.abs(r.tau[0, 2:] - hold[2:]).max() <= 1.0 + TOL


@pytest.mark.slow  # the reference engine on a 9-joint robot under every limit (~6 s)
def test_both_engines_carry_the_last_torque_alike(panda):
    """0.6 s out of reach with the rate rows binding: the compiled loop, which carries the last
    torque in C, gives the reference's run."""
    sc = mp.robot_scenario(panda, duration=0.6, limits="qp", ee_amplitude=2.0)
    ref = mp.simulate(sc, engine="reference")
    fast = mp.simulate(sc, engine="fast")
    assert fast.engine == "compiled"
    assert _jumps(ref).max() > 1.0 - 1e-6  # (binding)
    np.testing.assert_allclose(fast.q, ref.q, rtol=0, atol=1e-8)
    np.testing.assert_allclose(fast.tau, ref.tau, rtol=0, atol=1e-4)


@pytest.mark.parametrize(
    "overrides, words",
    [
        ({"torque_rate_limit": -1.0}, "torque_rate_limit must be a positive finite number [N·m/s], got -1.0"),
        ({"torque_rate_limit": (1.0, 2.0)}, "torque_rate_limit must be one number or 9 numbers"),
        ({"torque_rate_limit": 100.0, "limits": "scale"}, "torque_rate_limit needs the qp mechanism"),
    ],
    ids=["negative", "count", "scale"],
)
def test_bad_rates_are_one_line(panda, overrides, words):
    with pytest.raises(ConfigError) as err:
        sc = mp.robot_scenario(panda, duration=0.01, **{"limits": "qp", **overrides})
        constraint_stack(sc, panda)
    assert words in str(err.value) and "\n" not in str(err.value)


def test_a_robots_bad_rates_are_refused():
    paper = mp.load_robot("paper")

    def build(rates):
        return mp.MobileManipulator(
            paper.model, right_wheel=paper.right_wheel, left_wheel=paper.left_wheel,
            ee_frame=paper.ee_frame, torque_rate_limits=rates,
        )  # fmt: skip

    assert build(500.0).torque_rate_limits.tolist() == [500.0] * paper.n_act
    with pytest.raises(ModelError, match=r"torque_rate_limits must be > 0 \(inf: none\)"):
        build(-1.0)
    with pytest.raises(ModelError, match=r"one number or 4 \(one per actuated joint\)"):
        build([1.0, 2.0])
