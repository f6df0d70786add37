"""The fast engine: steps, the 20 s run and a 30-run study sweep, against the reference engine and
the floor, in the same run (conftest.TARGETS reads the ratios).

The per-step benchmarks run :data:`STEPS` steps in one rolled call (the fast engine's own loop)
and the floor :data:`STEPS` times, so their ratio is per step.
"""

from __future__ import annotations

import numpy as np
import pytest

import mobman_pin as mp
from mobman_pin.sim.engine import Engine, find_compiler, load_program, parameter_vector, roll
from mobman_pin.sim.engine.compiler import pending_compiles
from mobman_pin.sim.engine.limited_loop import carried_vector
from mobman_pin.sim.step_record import StepRecord
from mobman_pin.sim.world_scenarios import cluttered_scene
from mobman_pin.studies import local_executor, sweep
from mobman_pin.studies.builtin import study_named

STEPS = 1000
ENGINES = ["vm", "compiled"] if find_compiler() else ["vm"]


def _sink(n: int, robot, m: int) -> StepRecord:
    """The recorder ``simulate`` fills (with the floor's wrench), for one call of ``n`` steps."""
    rec = StepRecord(n, {"nq": robot.nq, "h": robot.h, "n_act": robot.n_act, "m": m})
    rec.floor_wrench = np.empty((n, 6))
    return rec


@pytest.mark.benchmark(group="engine-step")
@pytest.mark.parametrize("robot_name", ["paper", "tiago"])
@pytest.mark.parametrize("engine", ENGINES)
def test_engine_steps(benchmark, engine, robot_name):
    """STEPS closed-loop steps (controller + RK4) in one rolled call."""
    sc = mp.paper_scenario("inertia") if robot_name == "paper" else mp.tiago_scenario("inertia")
    ctrl = mp.build_controller(sc)
    loaded = load_program(ctrl, 1, Engine(engine), False)
    q, dz = mp.initial_state(sc)
    x0 = np.concatenate([q, dz, [0.0], parameter_vector(loaded.program, ctrl, sc.dt)])
    sink = _sink(STEPS, ctrl.robot, ctrl.task_dim)
    benchmark(roll, loaded, x0, STEPS, sc.dt, sink, lambda n: None)


@pytest.mark.benchmark(group="engine-step")
def test_floor_steps(benchmark, paper_robot):
    """The floor (bench_core.test_floor_step) STEPS times."""
    from test_bench_core import floor_function

    f = floor_function(paper_robot)

    def many():
        for _ in range(STEPS):
            f()

    benchmark.pedantic(many, rounds=5, iterations=1, warmup_rounds=1)


#: Limited scenarios, by name.
LIMITED = {
    "paper qp traction": lambda d: mp.paper_scenario("inertia", limits="qp", traction_limit=0.5, duration=d),
    # the ranges, the velocities and the observer
    "tiago qp no self-collision": lambda d: mp.tiago_scenario(
        "inertia", limits="qp", self_collision=False, duration=d
    ),
    # every limit of the stack (self-collision: GJK between hulls) and the observer
    "tiago qp every limit": lambda d: mp.tiago_scenario("inertia", limits="qp", duration=d),
    # every limit among obstacles: the table, the shelf and a scattered scene (10, then 50)
    "tiago qp 10 obstacles": lambda d: mp.tiago_scenario(
        "inertia", limits="qp", obstacles=cluttered_scene(10), duration=d
    ),
    "tiago qp 50 obstacles": lambda d: mp.tiago_scenario(
        "inertia", limits="qp", obstacles=cluttered_scene(50), duration=d
    ),
    # the same, the hand asked inside the torso: self-collision's rows bind
    "tiago qp inside the torso": lambda d: mp.tiago_scenario(
        "inertia", limits="qp", ee_x0=0.05, ee_y0=0.0, duration=d
    ),
}


@pytest.mark.benchmark(group="engine-limited")
@pytest.mark.parametrize("config", list(LIMITED))
def test_limited_loop_steps(benchmark, config):
    """STEPS steps of the compiled limited loop (command, the qp mechanism's QPs under the stack,
    RK4; the observer where the scenario has one) from the scenario's start, recorded in one call."""
    if "compiled" not in ENGINES:
        pytest.skip("no C compiler")
    sc = LIMITED[config](1.0)
    ctrl = mp.build_controller(sc)
    loaded = load_program(ctrl, 1, Engine.COMPILED, True, compile_limiter=True)
    q, dz = mp.initial_state(sc)
    x0 = np.concatenate([q, dz, [0.0], parameter_vector(loaded.program, ctrl, sc.dt)])
    obs0 = carried_vector(ctrl, q, dz, sc.dt)

    def run():
        return loaded.roll.run(x0.copy(), obs0.copy(), STEPS, True)

    rows, status, _ = benchmark.pedantic(run, rounds=7, iterations=1, warmup_rounds=1)
    assert status.name == "DONE" and len(rows) == STEPS


def _user_limit(name: str, robot):
    """A limit of docs/examples/ (a user's own file), or ``None``."""
    import importlib.util
    from pathlib import Path

    if name == "plain":
        return None
    file, make = {
        "yaw acceleration": ("yaw_acceleration", lambda m: m.YawAcceleration(robot, 2.0)),
        "elbow height": ("frame_height", lambda m: m.FrameBelow("arm_4_link", 0.52)),
    }[name]
    spec = importlib.util.spec_from_file_location(
        file, Path(__file__).parent.parent / "docs" / "examples" / f"{file}.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return make(module)


@pytest.mark.benchmark(group="engine-user-limit")
@pytest.mark.parametrize(
    "config", ["paper plain", "paper yaw acceleration", "tiago plain", "tiago elbow height"]
)
def test_user_limit_steps(benchmark, config):
    """STEPS steps of the compiled limited loop with a limit of the user's own added to the
    scenario's stack (``plain``: without it): the paper's qp, TIAGo's qp with every limit."""
    from mobman_pin.control.limits import make_limiter
    from mobman_pin.sim.assembly import constraint_stack, torque_limits
    from mobman_pin.sim.engine.limited_loop import not_compiled_because

    if "compiled" not in ENGINES:
        pytest.skip("no C compiler")
    robot_name, limit_name = config.split(" ", 1)
    sc = (mp.paper_scenario if robot_name == "paper" else mp.tiago_scenario)(
        "inertia", limits="qp", duration=1.0
    )
    robot = mp.load_robot(robot_name)
    extra = _user_limit(limit_name, robot)
    stack = (*constraint_stack(sc, robot), *(() if extra is None else (extra,)))
    ctrl = mp.build_controller(sc, robot, limiter=make_limiter("qp", torque_limits(sc, robot), limits=stack))
    assert not_compiled_because(ctrl) is None
    loaded = load_program(ctrl, 1, Engine.COMPILED, True, compile_limiter=True)
    q, dz = mp.initial_state(sc)
    x0 = np.concatenate([q, dz, [0.0], parameter_vector(loaded.program, ctrl, sc.dt)])
    obs0 = carried_vector(ctrl, q, dz, sc.dt)

    def run():
        return loaded.roll.run(x0.copy(), obs0.copy(), STEPS, True)

    rows, status, _ = benchmark.pedantic(run, rounds=7, iterations=1, warmup_rounds=1)
    assert status.name == "DONE" and len(rows) == STEPS


#: The paper's robot on MuJoCo, qp with a traction limit.
MUJOCO_QP = mp.paper_scenario("inertia", plant="mujoco", limits="qp", traction_limit=0.5, duration=1.0)


@pytest.mark.benchmark(group="engine-mujoco")
def test_mujoco_floor_steps(benchmark):
    """The MuJoCo floor: STEPS control steps of a bare ``mj_step`` loop on the same MJCF (a Python
    loop over MuJoCo's calls) plus STEPS unlimited compiled steps (the rolled loop)."""
    if "compiled" not in ENGINES:
        pytest.skip("no C compiler")
    import mujoco

    from mobman_pin.sim.mujoco_plant import MujocoPlant

    sc = MUJOCO_QP
    ctrl = mp.build_controller(sc.replace(limits="none", traction_limit=None))
    loaded = load_program(ctrl, 1, Engine.COMPILED, False)
    q, dz = mp.initial_state(sc)
    x0 = np.concatenate([q, dz, [0.0], parameter_vector(loaded.program, ctrl, sc.dt)])
    sink = _sink(STEPS, ctrl.robot, ctrl.task_dim)
    plant = MujocoPlant(ctrl.robot, sc.plant)
    plant.reset(q, dz)
    substeps = round(sc.dt / plant.timestep)
    m, d, step = plant.model, plant.data, mujoco.mj_step

    def floor():
        for _ in range(STEPS * substeps):
            step(m, d)
        roll(loaded, x0, STEPS, sc.dt, sink, lambda n: None)

    benchmark.pedantic(floor, rounds=7, iterations=1, warmup_rounds=1)


@pytest.mark.benchmark(group="engine-mujoco")
def test_mujoco_loop_steps(benchmark):
    """STEPS steps of the compiled limited loop on MuJoCo (command, the QPs under the stack with
    the traction rows, ``mj_step`` and the plant's diagnostics in C) from the settled start."""
    if "compiled" not in ENGINES:
        pytest.skip("no C compiler")
    from mobman_pin.sim.mujoco_loop import MujocoLoopPlant
    from mobman_pin.sim.mujoco_plant import MujocoPlant

    sc = MUJOCO_QP
    ctrl = mp.build_controller(sc)
    loaded = load_program(ctrl, 1, Engine.COMPILED, True, compile_limiter=True)
    q, dz = mp.initial_state(sc)
    p = parameter_vector(loaded.program, ctrl, sc.dt)

    def setup():  # a settled plant at the start (outside the timing)
        loop = MujocoLoopPlant(MujocoPlant(ctrl.robot, sc.plant), loaded, sc.dt, STEPS + 1)
        return (loop, loop.start(q, dz, p)), {}

    def run(loop, x):
        return loaded.roll.run(x, carried_vector(ctrl, q, dz, sc.dt), STEPS, True)

    rows, status, _ = benchmark.pedantic(run, setup=setup, rounds=7, iterations=1, warmup_rounds=1)
    assert status.name == "DONE" and len(rows) == STEPS


@pytest.mark.benchmark(group="engine-run")
@pytest.mark.parametrize("engine", ["reference", *ENGINES])
def test_paper_run_20s(benchmark, engine):
    """The 20 s paper run (20 000 steps), recorded, as ``simulate`` returns it."""
    sc = mp.paper_scenario("inertia")
    mp.simulate(sc, engine=engine)  # compiled once (cached), outside the rounds
    for job in pending_compiles():
        job.join()
    rounds = 1 if engine == "reference" else 5
    result = benchmark.pedantic(
        mp.simulate, args=(sc,), kwargs={"engine": engine}, rounds=rounds, iterations=1
    )
    assert result.t.size == 20001


@pytest.mark.benchmark(group="engine-sweep")
@pytest.mark.parametrize("engine", ["reference", "fast"])
def test_study_sweep_30_runs(benchmark, engine):
    """The payload study (30 runs of 20 s) on 2 local workers, pool start included."""
    runs = study_named("payload").scenarios(None)
    assert len(runs) == 30
    # Each structure (weighting × limiter × whether the plant is the model) is compiled once and
    # cached, outside the timed round: this is the steady state of a study (docs/performance.md
    # gives the first compile apart).
    for r in runs:
        mp.simulate(r.replace(duration=0.01), engine=engine)
    for job in pending_compiles():
        job.join()

    def run():
        ex = local_executor(2)
        try:
            return sweep(runs, executor=ex, engine=engine)
        finally:
            ex.shutdown()

    table = benchmark.pedantic(run, rounds=1, iterations=1)
    assert (table["status"] == "ok").sum() >= 1
