"""Per-step costs: dynamics, redundancy, fuzzy, control, plant, the floor, TIAGo, limits, scaling.

Every figure is read as a ratio to a baseline measured in the same run (see conftest.TARGETS).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from mobman_pin.control.fuzzy import FuzzyController
from mobman_pin.control.redundancy import WEIGHTINGS, resolve
from mobman_pin.model.robots import planar_chain_robot
from mobman_pin.sim.plant import IdealPlant, rk4_step

DT = 1e-3


def _state(robot, seed=0):
    rng = np.random.default_rng(seed)
    q = np.concatenate([rng.uniform(-1, 1, 2), rng.uniform(-3, 3, robot.nq - 2)])
    return q, rng.uniform(-1, 1, robot.h)


# ----------------------------------------------------------------------------- floor
def floor_function(robot):
    """The bare calls one closed-loop step cannot avoid, as a function of nothing.

    Controller: crba, nonLinearEffects, the frame Jacobian, the classical acceleration (J̇q̇)
    and two small solves. RK4 plant: four times crba + nonLinearEffects + one h×h solve.
    """
    m = robot.model
    d = m.createData()
    q, dz = _state(robot)
    qp, v = robot.to_pinocchio(q), robot.velocity_to_pinocchio(dz)
    a0 = np.zeros(m.nv)
    fid = m.getFrameId(robot.ee_frame)
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    Mh, bh = np.eye(robot.h) * 2.0, np.ones(robot.h)
    M2, b2 = np.eye(2) * 3.0, np.ones(2)

    def floor():
        pin.crba(m, d, qp)
        pin.nonLinearEffects(m, d, qp, v)
        pin.computeJointJacobians(m, d, qp)
        pin.getFrameJacobian(m, d, fid, lwa)
        pin.forwardKinematics(m, d, qp, v, a0)
        pin.getFrameClassicalAcceleration(m, d, fid, lwa)
        np.linalg.solve(Mh, bh)
        np.linalg.solve(M2, b2)
        for _ in range(4):
            pin.crba(m, d, qp)
            pin.nonLinearEffects(m, d, qp, v)
            np.linalg.solve(Mh, bh)

    return floor


@pytest.mark.benchmark(group="floor")
def test_floor_step(benchmark, paper_robot):
    """One floor step (:func:`floor_function`)."""
    benchmark(floor_function(paper_robot))


# ----------------------------------------------------------------------------- dynamics
@pytest.mark.benchmark(group="dynamics")
def test_reduced_dynamics(benchmark, paper_robot):
    """M, C, G, J, J̇ż, S with input validation (the public ``robot.dynamics``)."""
    q, dz = _state(paper_robot)
    benchmark(paper_robot.dynamics, q, dz)


@pytest.mark.benchmark(group="dynamics")
def test_control_terms(benchmark, paper_robot):
    """M, C + G, J, J̇ż, x_ee: the controller's single pass."""
    q, dz = _state(paper_robot)
    benchmark(paper_robot.control_terms, q, dz)


# ----------------------------------------------------------------------------- redundancy
@pytest.mark.benchmark(group="redundancy")
@pytest.mark.parametrize("weighting", WEIGHTINGS)
def test_redundancy(benchmark, paper_robot, weighting):
    q, dz = _state(paper_robot)
    d = paper_robot.dynamics(q, dz)
    Minv = np.linalg.inv(d.M)
    lim = np.full(4, 10.0)
    benchmark(resolve, weighting, d.J, Minv, lim)


# ----------------------------------------------------------------------------- fuzzy
@pytest.mark.benchmark(group="fuzzy")
def test_fuzzy_compiled(benchmark):
    f = FuzzyController(0.4, 1.0, 72.5)
    benchmark(f, 0.13, -0.21)


@pytest.mark.benchmark(group="fuzzy")
def test_fuzzy_skfuzzy(benchmark):
    f = FuzzyController(0.4, 1.0, 72.5)
    f.evaluate_reference(0.1, 0.1)  # build the simulation once
    benchmark.pedantic(f.evaluate_reference, args=(0.13, -0.21), rounds=20, iterations=1, warmup_rounds=1)


# ----------------------------------------------------------------------------- control, plant
@pytest.mark.benchmark(group="control")
@pytest.mark.parametrize("law", ["acceleration", "eq17"])
def test_controller_step(benchmark, rig_factory, law):
    rig = rig_factory("paper", control_law=law)
    benchmark(rig.controller, 0.5, rig.q, rig.dz)


@pytest.mark.benchmark(group="plant")
def test_rk4_step(benchmark, paper_robot):
    q, dz = _state(paper_robot)
    tau = np.ones(paper_robot.h)
    benchmark(rk4_step, paper_robot, q, dz, tau, DT)


@pytest.mark.benchmark(group="control")
@pytest.mark.parametrize("robot_name", ["paper", "tiago"])
def test_closed_loop_step(benchmark, rig_factory, robot_name):
    """Controller + the ideal plant's RK4 step, as simulate() runs them."""
    rig = rig_factory(robot_name)
    c, plant = rig.controller, IdealPlant(rig.robot)

    def step():
        out = c.step(0.5, rig.q, rig.dz)
        plant.reset(rig.q, rig.dz)
        plant.step_predicted(out.tau, DT, out.ddz)
        return plant.state()

    benchmark(step)


@pytest.mark.benchmark(group="tiago")
def test_tiago_control_terms(benchmark, tiago):
    q, dz = _state(tiago)
    benchmark(tiago.control_terms, q, dz)


# ----------------------------------------------------------------------------- limits
@pytest.mark.benchmark(group="limits")
@pytest.mark.parametrize("mechanism", ["none", "scale", "qp"])
def test_limited_step(benchmark, rig_factory, mechanism):
    """One closed-loop step at t = 0 of the paper scenario, where the law asks 32 N·m of joint 1
    (limits active for 'scale' and 'qp')."""
    rig = rig_factory("paper", limits=None if mechanism == "none" else mechanism)
    c, robot = rig.controller, rig.robot
    plant = IdealPlant(robot)
    q, dz = rig.q, np.zeros(robot.h)
    out = c(0.0, q, dz)
    assert out.limit_active == (mechanism != "none")

    def step():
        o = c.step(0.0, q, dz)
        plant.reset(q, dz)
        plant.step_predicted(o.tau, DT, o.ddz)
        return plant.state()

    benchmark(step)


# ----------------------------------------------------------------------------- scaling with n
@pytest.mark.benchmark(group="scaling")
@pytest.mark.parametrize("n", [2, 4, 6, 8, 10, 12])
def test_chain_closed_loop_step(benchmark, n):
    from mobman_pin import build_controller, paper_scenario

    robot = planar_chain_robot(n)
    sc = paper_scenario(robot="planar_chain", control_law="acceleration")
    c, plant = build_controller(sc, robot), IdealPlant(robot)
    q, dz = _state(robot)

    def step():
        out = c.step(0.5, q, dz)
        plant.reset(q, dz)
        plant.step_predicted(out.tau, DT, out.ddz)
        return plant.state()

    benchmark(step)
