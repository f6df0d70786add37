"""Limits of a user's own (docs/examples/, shown in docs/extending.md), each one file that touches no
package file: traced into the compiled loop through the same door as the built-in limits, held to
the reference engine, and — where one cannot be compiled — run in Python with one warning, the
result saying so. The step model a limit asks (frames, the floor's wrench) is checked against
finite differences and between its numeric and symbolic forms."""

from __future__ import annotations

import ast
import importlib.util
import warnings
from pathlib import Path

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

import mobman_pin as mp
from mobman_pin.control.constraint_stack import Priority, Rows
from mobman_pin.control.limits import make_limiter
from mobman_pin.model.ground import GroundModel
from mobman_pin.model.mecanum_ground import MecanumGroundModel
from mobman_pin.sim.assembly import constraint_stack, torque_limits
from mobman_pin.sim.engine import EngineFallbackWarning, find_compiler

EXAMPLES = Path(__file__).resolve().parent.parent / "docs" / "examples"
needs_cc = pytest.mark.skipif(find_compiler() is None, reason="no C compiler")


def _example(name: str):
    spec = importlib.util.spec_from_file_location(f"user_{name}", EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _controller(scenario, robot, *extra):
    lim = make_limiter(
        "qp", torque_limits(scenario, robot), limits=(*constraint_stack(scenario, robot), *extra)
    )
    return mp.build_controller(scenario, robot, limiter=lim)


def _run(scenario, robot, engine, *extra):
    with warnings.catch_warnings(record=True) as said:
        warnings.simplefilter("always")
        result = mp.simulate(scenario, controller=_controller(scenario, robot, *extra), engine=engine)
    return result, [w for w in said if issubclass(w.category, EngineFallbackWarning)]


def _same_run(got, ref) -> None:
    np.testing.assert_allclose(got.q, ref.q, rtol=0, atol=1e-9)
    np.testing.assert_allclose(got.tau, ref.tau, rtol=0, atol=1e-8 * max(1.0, np.abs(ref.tau).max()))
    np.testing.assert_array_equal(got.limit_active, ref.limit_active)


# ---- the step model -------------------------------------------------------------------------------


def _fk_position(robot, q, frame):
    m, d = robot.model, robot.model.createData()
    pin.framesForwardKinematics(m, d, robot.to_pinocchio(q))
    return d.oMf[m.getFrameId(frame)].translation.copy()


@pytest.mark.parametrize("frame", ["arm_4_link", "arm_tool_link", "base_link"])
def test_a_frames_jacobian_and_drift_are_the_derivatives_of_its_motion(tiago, frame):
    """``v = J ż`` and ``a = J z̈ + drift`` against central differences of the frame's position
    along the motion ``q(t)`` with ``q̇ = S(q) ż(t)``, ``ż(t) = ż + t z̈`` (Pinocchio's kinematics
    only, no Jacobian)."""
    rng = np.random.default_rng(3)
    q = np.concatenate([rng.uniform(-1, 1, 3), rng.uniform(-1, 1, tiago.nq - 3)])
    dz, ddz = rng.uniform(-1, 1, tiago.h), rng.uniform(-1, 1, tiago.h)

    def position(t: float) -> np.ndarray:  # RK4 on q̇ = S(q) (ż + s z̈) from 0 to t, 40 steps
        x, n = q.copy(), 40
        hh = t / n
        for k in range(n):
            s = k * hh

            def f(xx, ss):
                return tiago.qdot(xx, dz + ss * ddz)

            k1 = f(x, s)
            k2 = f(x + hh / 2 * k1, s + hh / 2)
            k3 = f(x + hh / 2 * k2, s + hh / 2)
            k4 = f(x + hh * k3, s + hh)
            x = x + hh / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return _fk_position(tiago, x, frame)

    e = 1e-3
    p_m, p_0, p_p = position(-e), _fk_position(tiago, q, frame), position(e)
    f = tiago.step_model(q, dz).frame(frame)
    np.testing.assert_allclose(f.p, p_0, atol=1e-14)
    np.testing.assert_allclose(f.J[:3] @ dz, (p_p - p_m) / (2 * e), atol=1e-6)
    np.testing.assert_allclose(f.J[:3] @ ddz + f.drift[:3], (p_p - 2 * p_0 + p_m) / e**2, atol=2e-5)


def test_the_symbolic_step_model_is_the_numeric_one(tiago, paper_robot):
    """(TIAGo Pro's below; the paper's robot with rotors on its wheels, for the armature.)"""
    rotors = paper_robot.with_wheel_armature(0.01)
    _symbolic_is_numeric(
        (
            (tiago, ("arm_4_link", "arm_tool_link"), GroundModel),
            (paper_robot, (paper_robot.ee_frame,), GroundModel),
            (rotors, (paper_robot.ee_frame,), GroundModel),
        )
    )


def test_the_symbolic_step_model_is_the_numeric_one_on_mecanum_wheels():
    pro = mp.load_tiago_pro()
    _symbolic_is_numeric(((pro, (pro.ee_frame,), MecanumGroundModel),))


def _symbolic_is_numeric(cases):
    """Frames (pose, Jacobian, drift), the floor's wrench and the actuated joints' torques on the
    symbolic robot (its Newton-Euler pass) equal Pinocchio's (the centroidal map, crba and
    nonLinearEffects) at random states; the numeric affine wrench ``W0 + Wa z̈`` is the ground
    model's one-pass wrench, and the affine torques ``b + HS z̈`` Pinocchio's ``rnea``, at random
    accelerations."""
    from mobman_pin.model.symbolic import SymbolicRobot

    rng = np.random.default_rng(5)
    for robot, frames, ground in cases:
        sym = SymbolicRobot(robot)
        q_s, dz_s = ca.SX.sym("q", robot.nq), ca.SX.sym("dz", robot.h)
        model = sym.step_model(q_s, dz_s)
        outs = [x for name in frames for x in model.frame(name)]
        outs += [*model.floor_wrench(), *model.actuated_torques()]
        f = ca.Function("f", [q_s, dz_s], outs)
        for _ in range(3):
            q, dz = rng.uniform(-1, 1, robot.nq), rng.uniform(-1, 1, robot.h)
            num = robot.step_model(q, dz)
            want = [x for name in frames for x in num.frame(name)]
            want += [*num.floor_wrench(), *num.actuated_torques()]
            for got, ref in zip(f(q, dz), want, strict=True):
                np.testing.assert_allclose(np.array(got).reshape(np.shape(ref)), ref, atol=1e-10)
            ddz = rng.uniform(-1, 1, robot.h)
            one_pass = ground(robot)._wrench_at(q, dz, ddz)
            np.testing.assert_allclose(want[-4] + want[-3] @ ddz, one_pass, atol=1e-10)
            # the actuated joints' torques: Pinocchio's inverse dynamics at a = S_pin z̈ (the rotors'
            # armature in it)
            m, d = robot.model, robot.model.createData()
            iv, Sp = robot.actuated_velocity_indices, robot.S_pin
            rnea = pin.rnea(m, d, robot.to_pinocchio(q), Sp @ dz, Sp @ ddz)
            np.testing.assert_allclose(want[-2] + want[-1] @ ddz, rnea[iv], atol=1e-10)


def test_an_unknown_frame_is_one_line(tiago):
    with pytest.raises(mp.ConfigError, match=r"no frame named 'elbow'; its body frames: .*arm_4_link"):
        tiago.step_model(np.zeros(tiago.nq), np.zeros(tiago.h)).frame("elbow")


# ---- the three limits of docs/extending.md ----------------------------------------------------------


@needs_cc
def test_the_yaw_acceleration_limit_is_compiled_and_holds(paper_robot):
    yaw = _example("yaw_acceleration").YawAcceleration(paper_robot, 2.0)
    sc = mp.paper_scenario("inertia", duration=2.0, limits="qp")
    got, said = _run(sc, paper_robot, "compiled", yaw)
    ref, _ = _run(sc, paper_robot, "reference", yaw)
    free, _ = _run(sc, paper_robot, "reference")
    assert got.engine == "compiled" and got.engine_note == "" and not said
    _same_run(got, ref)
    g = paper_robot.geometry

    def peak(r):  # the yaw acceleration from the recorded wheel rates, by finite differences
        omega = g.r * (r.dz[:, 0] - r.dz[:, 1]) / (2 * g.half_track)
        return np.abs(np.diff(omega)).max() / sc.dt

    assert peak(free) > 3.0  # without it, the bound would bind
    assert peak(ref) <= 2.0 * 1.01


@pytest.mark.slow  # TIAGo's library with the limit compiles in ~30 s
@needs_cc
def test_a_limit_on_a_second_frame_is_compiled_and_holds(tiago):
    below = _example("frame_height").FrameBelow("arm_4_link", 0.52)
    sc = mp.tiago_scenario("inertia", duration=2.0, limits="qp")
    got, said = _run(sc, tiago, "compiled", below)
    ref, _ = _run(sc, tiago, "reference", below)
    free, _ = _run(sc, tiago, "reference")
    assert got.engine == "compiled" and not said
    _same_run(got, ref)

    def highest(r):  # the elbow's height by Pinocchio's forward kinematics
        return max(_fk_position(tiago, q, "arm_4_link")[2] for q in r.q[::10])

    assert highest(free) > 0.54
    assert highest(ref) <= 0.52 + 1e-4
    assert ref.metrics()["ee_rms_error"] < 0.01  # the hand still tracks (the arm is redundant)


@pytest.mark.slow  # TIAGo's command compiles in ~30 s
@needs_cc
def test_a_limit_with_a_python_branch_runs_in_python_and_says_so(tiago, tmp_path):
    gentle = _example("gentle_start").GentleStart(tiago, 0.2)
    sc = mp.tiago_scenario("inertia", duration=1.0, limits="qp")
    got, said = _run(sc, tiago, "compiled", gentle)
    ref, _ = _run(sc, tiago, "reference", gentle)
    free, _ = _run(sc, tiago, "reference")
    assert len(said) == 1 and "'gentle start' limit (GentleStart.rows) cannot be compiled" in str(
        said[0].message
    )
    assert got.engine == "compiled+python" and "gentle start" in got.engine_note
    _same_run(got, ref)
    back = mp.SimulationResult.load(got.save(tmp_path / "r.npz"))
    assert (back.engine, back.engine_note) == (got.engine, got.engine_note)
    arm, first = slice(tiago.h - tiago.n_arm, tiago.h), int(0.5 / sc.dt) - 1

    def peak(r):  # the arm's accelerations over the first 0.5 s, by finite differences
        return np.abs(np.diff(r.dz[:, arm], axis=0)[:first]).max() / sc.dt

    assert peak(free) > 0.3 and peak(ref) <= 0.2 * 1.05


class _Remembers:
    """A limit that keeps its last rows in ``self``."""

    name, priority = "remembers", Priority.VELOCITY

    def rows(self, step) -> Rows:
        self.last = step.Minv[:1]
        return Rows(-step.Minv[:1], np.ones(1) + step.CG[:1])


class _MeansElse:
    """``Minv[2]``: a row in NumPy, one element of a CasADi matrix."""

    name, priority = "means else", Priority.VELOCITY

    def rows(self, step) -> Rows:
        return Rows(step.Minv[2] * np.ones((1, step.tau.shape[0])), np.ones(1) * 50.0)


@needs_cc
@pytest.mark.parametrize(
    ("limit", "why"), [(_Remembers(), "keeps state in self.last"), (_MeansElse(), "traced rows")]
)
def test_a_limit_the_trace_would_get_wrong_is_refused(paper_robot, limit, why):
    sc = mp.paper_scenario("inertia", duration=0.3, limits="qp")
    got, said = _run(sc, paper_robot, "compiled", limit)
    ref, _ = _run(sc, paper_robot, "reference", limit)
    assert got.engine == "compiled+python" and why in got.engine_note
    assert len(said) == 1 and why in str(said[0].message)
    _same_run(got, ref)


def test_the_engine_knows_no_limit_type():
    """The tracer of the limits imports no limit class (they come through ``rows`` and ``loop_kernel``)."""
    path = Path(mp.__file__).parent / "sim" / "engine" / "limit_tracing.py"
    names = {
        a.name
        for n in ast.walk(ast.parse(path.read_text()))
        if isinstance(n, ast.ImportFrom)
        for a in n.names
    }
    known = {"SelfCollisionLimit", "TractionConstraint", "MecanumTractionConstraint", "JointPositionLimit",
             "JointVelocityLimit", "GroundModel"}  # fmt: skip
    assert not names & known
