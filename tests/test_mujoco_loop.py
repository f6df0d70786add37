"""MuJoCo inside the compiled loop (mobman_pin/sim/mujoco_loop.py): the C step against
MujocoPlant's own Python step (state, diagnostics, failures), and whole runs against the
reference engine's (the Python limiter, MuJoCo through its bindings), with no Python call per
step."""

from __future__ import annotations

import math

import numpy as np
import pytest

import mobman_pin as mp
from mobman_pin import SimulationError
from mobman_pin.sim.engine import find_compiler

from _helpers import compiled_agrees, count_loop_calls, defer_every_300

mujoco = pytest.importorskip("mujoco")
from mobman_pin.sim.mujoco_loop import CompiledMujocoStep  # noqa: E402
from mobman_pin.sim.mujoco_plant import MujocoPlant  # noqa: E402

pytestmark = pytest.mark.skipif(find_compiler() is None, reason="no C compiler")

#: The paper's robot on MuJoCo, the qp mechanism with a traction limit.
PAPER = mp.paper_scenario("inertia", plant="mujoco", limits="qp", traction_limit=0.5, duration=2.0)


def _twins(scenario, dt=None, **fields):
    """Two plants of ``scenario``'s robot reset to its start, and the C step (of the control
    period ``dt``, the scenario's by default) on the second."""
    robot = mp.build_controller(scenario).robot
    options = scenario.plant if not fields else None
    a, b = (MujocoPlant(robot, options, **fields) for _ in range(2))
    q, dz = mp.initial_state(scenario, robot)
    a.reset(q, dz)
    b.reset(q, dz)
    return a, b, CompiledMujocoStep(b, dt or scenario.dt, 401), robot


@pytest.mark.parametrize("name", ["paper", pytest.param("tiago_pro", marks=pytest.mark.slow)])
def test_the_c_step_is_mujocoplants_step(name):
    """400 steps under random torques (a differential drive, and a mecanum base whose ż holds the
    chassis twist): the same state to rounding, the same diagnostics, row for row."""
    sc = PAPER if name == "paper" else mp.tiago_pro_scenario("inertia", plant="mujoco", duration=0.5)
    a, _, c, robot = _twins(sc)
    nq, h = robot.nq, robot.h
    x = c.start(nq + h)
    rows = [a.diagnostics()]
    qa, dza = a.state()
    np.testing.assert_array_equal(x, np.concatenate([qa, dza]))
    rng = np.random.default_rng(7)
    for _ in range(400):
        tau = rng.normal(scale=0.3, size=robot.n_act)
        a.step(tau, sc.dt)
        c.step(tau, x)
        rows.append(a.diagnostics())
        qa, dza = a.state()
        np.testing.assert_allclose(x, np.concatenate([qa, dza]), rtol=0, atol=1e-12)
    assert abs(x[2]) > 1e-3  # the chassis turned: the yaw unwrapped in C is MujocoPlant's
    got = c.diagnostics()
    for name_, _ in a.diagnostics_layout():
        want = np.stack([np.asarray(r[name_], dtype=float) for r in rows])
        np.testing.assert_allclose(got[name_], want, rtol=1e-9, atol=1e-9, err_msg=name_)
    assert got["ground_forces"][0, :, 2].min() > 1.0  # it starts on its tyres


def test_the_c_steps_failures_are_mujocoplants():
    """A runaway torque (MuJoCo's velocities blow up) and a chassis placed at 70° tilt: the same error,
    word for word."""
    a, b, c, robot = _twins(PAPER, dt=0.05, timestep=0.05)
    x = np.zeros(robot.nq + robot.h)
    c.start(len(x))
    tau = np.array([0.0, 0.0, 1e7, -1e7])
    with pytest.raises(SimulationError) as want:
        a.step(tau, 0.05)
    with pytest.raises(SimulationError) as got:
        c.step(tau, x)
    assert str(got.value) == str(want.value)
    assert "at t = 0.0500 s" in str(got.value)

    a, b, c, robot = _twins(PAPER)
    q = mp.initial_state(PAPER, robot)[0]
    tilt = np.array([math.cos(math.radians(35.0)), math.sin(math.radians(35.0)), 0.0, 0.0])
    for plant in (a, b):
        plant.place(q, z=0.5, tilt=tilt)
        mujoco.mj_forward(plant.model, plant.data)
    with pytest.raises(SimulationError, match="tipped over") as want:
        a.step(np.zeros(4), PAPER.dt)
    with pytest.raises(SimulationError) as got:
        c.step(np.zeros(4), x)
    assert str(got.value) == str(want.value)


def _no_python_plant(monkeypatch):
    """Fail the test on any call of the Python plant's step or the C step through Python."""

    def refuse(*args, **kwargs):
        raise AssertionError("a MuJoCo step went through Python")

    monkeypatch.setattr(MujocoPlant, "step", refuse)
    monkeypatch.setattr(CompiledMujocoStep, "step", refuse)


def _agree(scenario, dq=1e-9, dtau=1e-8, dforce=1e-6):
    """compiled_agrees, and MuJoCo's diagnostics the same."""
    got, ref = compiled_agrees(scenario, dq, dtau, de=1e-6)
    for key in ("lift_off", "self_contacts"):
        np.testing.assert_array_equal(got.diagnostics[key], ref.diagnostics[key], err_msg=key)
    for key in ("ground_forces", "support_loads"):
        np.testing.assert_allclose(got.diagnostics[key], ref.diagnostics[key], rtol=0, atol=dforce)
    np.testing.assert_allclose(got.diagnostics["slip"], ref.diagnostics["slip"], rtol=0, atol=1e-9)
    return got, ref


def test_a_mujoco_run_in_the_compiled_loop_is_the_reference(monkeypatch):
    """The paper's robot on MuJoCo, qp with a traction limit, 2 s: one C loop (the traced command,
    the QPs, mj_step, the diagnostics), no Python step, and the reference's run."""
    mp.simulate(PAPER.replace(duration=0.01), engine="compiled")  # (compiled before Python is refused)
    seen = count_loop_calls(monkeypatch)
    _no_python_plant(monkeypatch)
    got = mp.simulate(PAPER, engine="compiled")
    monkeypatch.undo()
    assert seen["calls"] >= 1 and seen["deferred"] == 0
    ref = mp.simulate(PAPER, engine="reference")
    np.testing.assert_allclose(got.q, ref.q, rtol=0, atol=1e-9)
    got, ref = _agree(PAPER)
    assert ref.diagnostics["limit_rows_active"].any()  # the traction rows bind


def test_a_mujoco_run_without_a_limiter_in_the_compiled_loop(monkeypatch):
    """No limiter (the law's torque, its wheels spinning on μ = 1), 2 s: the same C loop, no
    Python step, the reference's run."""
    sc = mp.paper_scenario("inertia", plant="mujoco", duration=2.0)
    mp.simulate(sc.replace(duration=0.01), engine="compiled")
    _no_python_plant(monkeypatch)
    got = mp.simulate(sc, engine="compiled")
    monkeypatch.undo()
    ref = mp.simulate(sc, engine="reference")
    assert not got.limit_active.any() and set(got.diagnostics) == set(ref.diagnostics)
    np.testing.assert_allclose(got.q, ref.q, rtol=0, atol=1e-9)
    np.testing.assert_allclose(got.diagnostics["slip"], ref.diagnostics["slip"], rtol=0, atol=1e-9)
    assert np.abs(ref.diagnostics["slip"]).max() > 0.1  # the wheels slip: a real contact run


@pytest.mark.slow  # (the deferral itself is tested on the ideal plant in the default run)
def test_a_deferred_step_on_mujoco_goes_through_the_same_c_step(monkeypatch):
    """Every 300th step deferred to the Python limiter: its MuJoCo step is the loop's C step, and
    the run is still the reference's."""
    defer_every_300(monkeypatch)
    _agree(PAPER.replace(duration=1.0))


@pytest.mark.slow  # a library of its own (~5 s)
def test_a_mujoco_divergence_in_the_loop_is_the_references():
    """Torques of 10 kN·m: MuJoCo's velocities run away; the same error, at the same step, and
    the same partial result."""
    sc = mp.paper_scenario(
        "inertia", limits="qp", plant="mujoco", tau_limits=1e4, velocity_limits=False,
        duration=3.0, dt=0.01, mujoco_timestep=0.01,
    )  # fmt: skip
    with pytest.raises(SimulationError, match="MuJoCo diverged at t = ") as got:
        mp.simulate(sc, engine="compiled")
    with pytest.raises(SimulationError) as ref:
        mp.simulate(sc, engine="reference")
    assert str(got.value) == str(ref.value)
    a, b = got.value.result, ref.value.result
    assert a.t[-1] == b.t[-1] and a.diagnostics["tilt"].shape == b.diagnostics["tilt"].shape
    np.testing.assert_allclose(a.q, b.q, rtol=0, atol=1e-9)


@pytest.mark.slow  # TIAGo's library compiles in ~30 s
def test_tiago_with_every_limit_on_mujoco_in_the_compiled_loop():
    """TIAGo on MuJoCo with every limit of the stack (self-collision's GJK in C) and the observer,
    1 s: the reference's run."""
    sc = mp.tiago_scenario("inertia", limits="qp", plant="mujoco", duration=1.0)
    got, ref = _agree(sc, dq=1e-8, dtau=1e-7)
    np.testing.assert_allclose(got.diagnostics["disturbance"], ref.diagnostics["disturbance"], atol=1e-8)
