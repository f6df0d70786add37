"""The constraint stack's cost per control step on TIAGo: the reference controller's step with no
limiter, with the torque box alone, and with each limit added (joint ranges, velocities,
self-collision), at a state of the scenario where the arm is close to its torso. No target here:
the ratios are reported (docs/reproduction.md, "Every limit"); the next step compiles the stack.
"""

from __future__ import annotations

import pytest

import mobman_pin as mp

CONFIGS = {
    "none": {"limits": None},
    "torque box": {
        "limits": "qp",
        "position_limits": False,
        "velocity_limits": False,
        "self_collision": False,
    },
    "+ ranges": {"limits": "qp", "velocity_limits": False, "self_collision": False},
    "+ velocities": {"limits": "qp", "self_collision": False},
    "+ self-collision": {"limits": "qp"},
}


@pytest.mark.benchmark(group="limits-step")
@pytest.mark.parametrize("config", list(CONFIGS))
def test_tiago_limited_step(benchmark, config):
    sc = mp.tiago_scenario("inertia", duration=0.01, **CONFIGS[config])
    ctrl = mp.build_controller(sc)
    q, dz = mp.initial_state(sc)
    ctrl.step(0.0, q, dz)
    benchmark(ctrl.step, 0.0, q, dz)
