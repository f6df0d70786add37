"""The closed-loop step as CasADi functions, traced from the very parts the reference runs.

:func:`build_program` takes an assembled (numeric) :class:`~mobman_pin.control.controller.Controller`
and calls its own methods with CasADi ``SX`` arguments: the robot becomes a
:class:`~mobman_pin.model.symbolic.SymbolicRobot` (generated from its Pinocchio model), each
part that has the parameter protocol (``parameters()`` / ``with_parameters(values)``) gets
symbols for its numbers, and the result is the step's expression graph — no second copy of any
law. Three functions come out of one graph, over ``x = [q, ż, k, p]`` (state, step index ``k``
with ``t = k·dt``, parameters ``p``):

- ``step(x) → (x⁺, row)``: control, then ``substeps`` RK4 steps (no limiter): rolled over many
  steps by ``mapaccum`` in one call;
- ``command(x) → c``: everything before the limiter (the law's torque and the limiter's terms),
  for a limiter that stays a Python call (the limiters the compiled loop takes are traced apart,
  :meth:`Program.limited`, :mod:`~mobman_pin.sim.engine.limit_tracing`);
- ``plant(x, τ, z̈₀) → x⁺``: the ideal plant under given torques.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from ...control.controller import Controller
from ...control.limits import LimiterInput
from ...errors import MobmanError, ModelError
from ...model.symbolic import SymbolicRobot, dynamic_parameters
from ..plant import rk4_step
from ..step_record import signals_of
from .limit_tracing import limiter_key, trace_limited
from .tracing import Layout, UntraceableError, flat, no_numbers, refuse_state, state_of

__all__ = [
    "COMMAND_INPUT",
    "TRACED_PARTS",
    "Layout",
    "NotStoredError",
    "Program",
    "UntraceableError",
    "build_program",
    "parameter_vector",
]

#: The limiter's input the command computes, by :class:`~mobman_pin.control.limits.LimiterInput`'s
#: field names (the time and the state are the loop's; the law's terms are its ``A_T, A_N, b``;
#: the last torque is what the controller carries).
COMMAND_INPUT: tuple[str, ...] = tuple(
    f for f in LimiterInput._fields if f not in ("t", "q", "dz", "terms", "model", "tau_prev")
)

#: The parts traced into the symbolic step (the limiter is traced apart, when it can be:
#: :mod:`~mobman_pin.sim.engine.limit_tracing`).
TRACED_PARTS: tuple[str, ...] = ("reference", "task_controller", "platform_controller", "law")


class NotStoredError(MobmanError):
    """A program loaded from disk lacks a function or limited step a run asks for (the runner
    traces the structure again)."""


class Program:
    """The fast engine's functions for one controller structure, each built the first time it is
    asked for (a run needs ``step``, or ``command`` and ``plant``: the graph of the other is not
    built, which halves the first run's trace).

    Attributes:
        step: ``x → (x⁺, row)`` (control and plant, no limiter).
        command: ``x → c`` (the law's torque and the limiter's terms, :attr:`outputs` layout).
        plant: ``(x, τ, z̈₀) → x⁺``.
        plant_own: ``(x, τ, ·) → x⁺`` with its first stage its own (a plant that is not the
            controller's model: ``x`` holds the plant's parameters; the third input is unused).
        ground: ``(x, τ) → W``, the floor's wrench (6,) the ideal model needs under ``τ``
            (:meth:`~mobman_pin.model.symbolic.SymbolicRobot.floor_wrench`), or ``None`` (the
            robot's root joint has a placement); ``step``'s row holds it too.
        params: The parameter layout (names and shapes).
        outputs: The layout of ``command``'s output.
        row: The layout of ``step``'s row (filled when ``step`` is built).
        nq, h, m: Sizes of ``q``, ``ż`` and the task.
    """

    #: The functions a program has, by name.
    FUNCTIONS = ("step", "command", "plant", "plant_own", "ground")

    def __init__(
        self,
        builders: dict | None,
        params: Layout,
        outputs: Layout,
        row: Layout,
        nq: int,
        h: int,
        m: int,
        built: tuple[dict, dict, bool] | None = None,
    ):
        """``builders``: how to build each function (``None``: a program restored from disk,
        ``built``: its functions, limited steps, and whether it has a ``ground`` function)."""
        self._builders = builders
        self._built: dict[str, ca.Function | None] = {} if built is None else built[0]
        self._limited: dict[tuple, Any] = {} if built is None else built[1]
        self.params, self.outputs, self.row = params, outputs, row
        self.nq, self.h, self.m = nq, h, m
        self._has_ground = builders.get("ground") is not None if built is None else built[2]

    def function(self, name: str) -> ca.Function | None:
        """The function ``name`` (:data:`FUNCTIONS`), built now if it was not yet.

        Raises:
            NotStoredError: If the program was loaded from disk without it (trace it again).
        """
        if name not in self._built:
            if self._builders is None:
                raise NotStoredError(f"the stored program has no {name!r} function")
            build = self._builders.get(name)
            self._built[name] = None if build is None else build()
        return self._built[name]

    def contents(self) -> tuple:
        """What the program has built: its functions' and limited steps' keys."""
        return (frozenset(self._built), frozenset(self._limited))

    def snapshot(self, pack: Any) -> dict:
        """What the program has built, for :meth:`restore` (``pack`` turns a function into
        something picklable): its layouts, sizes, functions and traced limited steps."""
        return {
            "layouts": (self.params, self.outputs, self.row),
            "sizes": (self.nq, self.h, self.m),
            "has_ground": self._has_ground,
            "functions": {name: pack(f) for name, f in self._built.items()},
            "limited": {key: t._replace(function=pack(t.function)) for key, t in self._limited.items()},
        }

    @classmethod
    def restore(cls, state: dict, unpack: Any) -> Program:
        """The program of a :meth:`snapshot` (``unpack`` its functions back): what it had built,
        and nothing to build more (:class:`NotStoredError`)."""
        functions = {name: unpack(f) for name, f in state["functions"].items()}
        limited = {key: t._replace(function=unpack(t.function)) for key, t in state["limited"].items()}
        built = (functions, limited, state["has_ground"])
        return cls(None, *state["layouts"], *state["sizes"], built=built)

    def limited(self, limiter: Any, observer: Any = None) -> Any:
        """The traced ``mobman_limited`` of a compilable ``limiter`` and ``observer``
        (:mod:`~mobman_pin.sim.engine.limited_loop`), built once per
        :func:`~mobman_pin.sim.engine.limited_loop.limiter_key` and observer bandwidth."""
        key = (limiter_key(limiter), None if observer is None else observer.bandwidth)
        if key not in self._limited:
            if self._builders is None:
                raise NotStoredError("the stored program has no limited step for this limiter")
            self._limited[key] = self._builders["limited"](limiter, observer)
        return self._limited[key]

    @property
    def has_ground(self) -> bool:
        """Whether the program has a ``ground`` function (without building it)."""
        return self._has_ground

    step = property(lambda self: self.function("step"))
    command = property(lambda self: self.function("command"))
    plant = property(lambda self: self.function("plant"))
    ground = property(lambda self: self.function("ground"))


def _parameters(part: Any) -> dict[str, Any] | None:
    get, put = getattr(part, "parameters", None), getattr(part, "with_parameters", None)
    return get() if callable(get) and callable(put) else None


def parameter_vector(program: Program, controller: Controller, dt: float, robot: Any = None) -> np.ndarray:
    """``p`` for a controller with the program's structure and the control period ``dt`` [s]; with
    ``robot`` (one of the same structure, e.g. the plant's when its model is off), its inertias."""
    inertia = dynamic_parameters(controller.robot if robot is None else robot)
    values: dict[str, Any] = {"dt": dt, "robot.inertia": inertia}
    for name in TRACED_PARTS:
        for k, v in (_parameters(getattr(controller, name)) or {}).items():
            values[f"{name}.{k}"] = v
    return program.params.pack(values)


class _Guard:
    """A part seen through its methods: an exception while tracing names the part."""

    def __init__(self, name: str, part: Any) -> None:
        self._name, self._part = name, part

    @property
    def traced_object(self) -> Any:
        """The part the trace runs (the given one, or its copy with symbolic parameters)."""
        return self._part

    def __getattr__(self, attr: str) -> Any:
        value = getattr(self._part, attr)
        if not callable(value):
            return value
        name, part = self._name, self._part

        def traced(*args: Any, **kwargs: Any) -> Any:
            try:
                return value(*args, **kwargs)
            except UntraceableError:
                raise
            except Exception as exc:
                raise UntraceableError(
                    f"the fast engine cannot trace the {name} ({type(part).__name__}.{attr}): "
                    f"{type(exc).__name__}: {exc}. Write it with arithmetic that also works on CasADi "
                    "expressions (see docs/performance.md), or run engine='reference'"
                ) from exc

        return traced


def _lift(name: str, part: Any, layout: Layout) -> Any:
    values = _parameters(part)
    if values is None:
        return _Guard(name, part)  # its numbers are baked into the program
    symbols = {k: layout.add(f"{name}.{k}", np.shape(v)) for k, v in values.items()}
    return _Guard(name, part.with_parameters(symbols))


def build_program(controller: Controller, substeps: int = 1, outline: bool = False) -> Program:
    """Trace ``controller`` (with its robot and parts) into the fast engine's functions.

    ``outline``: the accelerations of the plant's stages as calls of one shared function (smaller
    generated C; :class:`~mobman_pin.model.symbolic.SymbolicRobot`), for a compiled program.

    Raises:
        UntraceableError: If a part's methods do not work on CasADi expressions (the message names it).
    """
    robot = controller.robot
    nq, h, m = robot.nq, robot.h, controller.task_dim
    params = Layout()
    dt = params.add("dt", ())
    inertia = params.add("robot.inertia", dynamic_parameters(robot).shape)
    lifted = {name: _lift(name, getattr(controller, name), params) for name in TRACED_PARTS}
    traced = {name: g.traced_object for name, g in lifted.items()}
    before = {name: state_of(part) for name, part in traced.items()}
    sym_robot = SymbolicRobot(robot, inertia, outline=outline)
    sym = Controller(
        sym_robot,  # type: ignore[arg-type]
        **lifted,
        limiter=None,
        arm_damping=controller.arm_damping,
        task_dim=m,
    )
    q, dz, k = ca.SX.sym("q", nq), ca.SX.sym("dz", h), ca.SX.sym("k")
    p = params.vector()
    x = ca.vertcat(q, dz, k, p)
    with no_numbers():  # float() of an expression raises (CasADi's gives NaN): the part is named
        c = sym.command(k * dt, q, dz)
        li = c.limiter_input
        torques = sym_robot.allocate(li.tau)  # the actuators' (the law's own on a differential drive)
        out = sym.output(c, torques, False)
    for name, part in traced.items():
        refuse_state(name, part, before[name])

    def advance(tau, ddz0) -> tuple[Any, Any]:
        qn, dzn = q, dz
        hstep = dt / substeps
        for s in range(substeps):
            qn, dzn = rk4_step(sym_robot, qn, dzn, tau, hstep, ddz0 if s == 0 else None)  # type: ignore[arg-type]
        return qn, dzn

    row = Layout()
    try:
        sym_robot.floor_wrench(q, dz, out.ddz)
        grounded = True
    except ModelError:
        grounded = False  # the ground forces are then computed from the recorded motion
    # No common-subexpression elimination here: on these graphs it takes seconds per function
    # (1.6 s for TIAGo's command, 55 669 → 50 490 nodes) and buys the VM ~10 %; the generated C
    # gets it (compiler._optimized), where it runs in the background.
    opts: dict = {}

    def step() -> ca.Function:
        qn, dzn = advance(torques, out.ddz)
        # the step's recorded signals (tau_unlimited is tau, limit_active False: no limiter)
        row_items = {k: v for k, v in signals_of(out).items() if k not in ("tau_unlimited", "limit_active")}
        if grounded:
            row_items["floor_wrench"] = sym_robot.floor_wrench(q, dz, out.ddz)
        state = ca.densify(ca.vertcat(qn, dzn, k + 1.0, p))
        return ca.Function("mobman_step", [x], [state, flat(row, row_items)], opts)

    outputs = Layout()
    cmd_items = {  # the limiter's input by its fields' names, then the rest of the command
        **{name: getattr(li, name) for name in COMMAND_INPUT},
        **li.terms._asdict(),
        "u_T": c.u_T,
        "ee": c.ee,
        "ee_error": c.ee_error,
        "ee_rate_error": c.ee_rate_error,
        "platform_e": ca.vertcat(*c.platform_e),
        "damping": c.damping,
    }
    command = ca.Function("mobman_command", [x], [flat(outputs, cmd_items)], opts)
    tau_in, ddz_in = ca.SX.sym("tau", robot.n_act), ca.SX.sym("ddz", h)

    def plant() -> ca.Function:
        qp, dzp = advance(tau_in, ddz_in)
        return ca.Function("mobman_plant", [x, tau_in, ddz_in], [ca.densify(ca.vertcat(qp, dzp))], opts)

    def plant_own() -> ca.Function:  # the plant's first stage its own (a plant that is not the model)
        qp, dzp = advance(tau_in, None)
        return ca.Function("mobman_plant_own", [x, tau_in, ddz_in], [ca.densify(ca.vertcat(qp, dzp))], opts)

    def ground() -> ca.Function:
        W = sym_robot.floor_wrench(q, dz, sym_robot.constrained_acceleration(q, dz, tau_in))
        return ca.Function("mobman_ground", [x, tau_in], [ca.densify(W)], opts)

    def limited(limiter: Any, observer: Any) -> Any:
        return trace_limited(limiter, x, li, c, sym_robot, observer)

    builders = {
        "limited": limited,
        "step": step,
        "command": lambda: command,
        "plant": plant,
        "plant_own": plant_own,
        "ground": ground if grounded else None,
    }
    return Program(builders, params, outputs, row, nq, h, m)
