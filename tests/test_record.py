"""One step record (mobman_pin/sim/step_record.py): the signals are declared once, and every path that
records a run — the reference loop, the rolled compiled step, the compiled limited loop, MuJoCo's
loop — fills every one of them with the reference's values."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import mobman_pin as mp
from mobman_pin.control.limits import LimiterInput
from mobman_pin.control.task_space import LawTerms
from mobman_pin.sim.engine import Engine, find_compiler, load_program
from mobman_pin.sim.engine.program import COMMAND_INPUT
from mobman_pin.sim.result import ARRAYS, SimulationResult
from mobman_pin.sim.step_record import STEP_SIGNALS, StepRecord, signals_of

NAMES = [s.name for s in STEP_SIGNALS]


def test_every_signal_is_a_result_array_and_nothing_else_is_recorded_per_step():
    fields = {f.name for f in dataclasses.fields(SimulationResult)}
    assert set(NAMES) <= fields and set(NAMES) <= set(ARRAYS)
    derived = set(ARRAYS) - set(NAMES)
    assert derived == {"t", "ee_desired", "platform_error", "tau_limits"}  # from the scenario


def test_the_command_carries_the_limiters_input_by_name():
    """The compiled command's layout holds every field of LimiterInput the loop does not give
    (and the law's terms by LawTerms' names; the last torque is the controller's to carry): a
    field added to LimiterInput is carried."""
    sc = mp.paper_scenario("inertia", limits="qp", duration=0.01)
    loaded = load_program(mp.build_controller(sc), 1, Engine.VM, True)
    slots = loaded.program.outputs.slots
    assert set(COMMAND_INPUT) == set(LimiterInput._fields) - {"t", "q", "dz", "terms", "model", "tau_prev"}
    assert set(COMMAND_INPUT) | set(LawTerms._fields) <= set(slots)


def test_a_step_record_holds_what_signals_of_gives():
    """StepRecord's rows are the control output's signals (the reference loop's recording)."""
    sc = mp.paper_scenario("inertia", duration=0.01)
    c = mp.build_controller(sc)
    q, dz = mp.initial_state(sc)
    out = c.step(0.0, q, dz)
    rec = StepRecord(3, {"nq": c.robot.nq, "h": c.robot.h, "n_act": c.robot.n_act, "m": c.task_dim})
    rec.record(1, q, dz, out)
    for name, value in signals_of(out).items():
        np.testing.assert_array_equal(getattr(rec, name)[1], value)
    assert rec.n == 2


def _paths():
    """Each recording path, by name (all but the limited loop's in the slow group: each has its
    own equality tests in the default run)."""
    cases = {
        "rolled": mp.paper_scenario("inertia", duration=0.5),
        "limited": mp.paper_scenario("inertia", limits="qp", tau_limits=8.0, duration=0.5),
        "none in the loop": mp.paper_scenario("inertia", disturbance_observer=20.0, duration=0.5),
    }
    try:
        import mujoco  # noqa: F401

        on_mujoco = {"plant": "mujoco", "traction_limit": 0.5}
        cases["mujoco"] = mp.paper_scenario("inertia", limits="qp", duration=0.5, **on_mujoco)
    except ImportError:  # pragma: no cover - the extra is part of [test]
        pass
    slow = pytest.mark.slow
    return [pytest.param(k, v, id=k, marks=() if k == "limited" else slow) for k, v in cases.items()]


@pytest.mark.skipif(find_compiler() is None, reason="no C compiler")
@pytest.mark.parametrize("path, scenario", _paths())
def test_every_path_records_every_signal_as_the_reference(path, scenario):
    got = mp.simulate(scenario, engine="compiled")
    ref = mp.simulate(scenario, engine="reference")
    for name in NAMES:
        a, b = getattr(got, name), getattr(ref, name)
        assert a.shape == b.shape and a.dtype == b.dtype, name
        if a.dtype == bool:
            np.testing.assert_array_equal(a, b, err_msg=name)
        else:
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-8 * max(1.0, np.abs(b).max()), err_msg=name)
    if path == "limited":
        assert ref.limit_active.any()  # the limited path's limit_active is exercised
