"""The MuJoCo plant inside the compiled loop: a run on MuJoCo without Python between its steps.

:class:`CompiledMujocoStep` is :meth:`MujocoPlant.step <mobman_pin.sim.mujoco_plant.MujocoPlant.step>`,
its state and its :meth:`~mobman_pin.sim.mujoco_plant.MujocoPlant.diagnostics` in C
(``engine/csrc/mujoco_plant.c``), on the plant's own ``mjModel`` and ``mjData``: the compiled
limited loop (:mod:`~mobman_pin.sim.engine.limited_loop`) calls it in place of the ideal plant, so a
control step is the traced command, the limiter in C and ``mj_step``. The C is compiled against
the headers of the MuJoCo that Python loads and linked to its library (one small library, in
the engine's cache, checked as its libraries are).

The plant is reset (placed, settled) by :class:`~mobman_pin.sim.mujoco_plant.MujocoPlant`; a
step that fails (MuJoCo's reset, a runaway velocity, a tipped chassis) stops the loop, and the
run raises MujocoPlant's own error. A MuJoCo *error* (``mju_error``: an invalid model, not a
divergence) inside the loop would end the process: the models the package writes do not raise
one while stepping.
"""

from __future__ import annotations

import ctypes
import math
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import SimulationError
from .engine.compiler import compiled_source
from .mujoco_plant import MAX_SPEED, MAX_TILT, MUJOCO_WARNINGS, Failure, MujocoPlant, diverged

__all__ = ["SOURCE", "CompiledMujocoStep", "MujocoLoopPlant", "mujoco_library"]

#: The C of the plant's step.
SOURCE = Path(__file__).with_name("engine") / "csrc" / "mujoco_plant.c"
#: A geom that is neither a tyre nor a support (``geom_wheel``).
_NOT_GROUND = -(1 << 30)
_INT_P, _DOUBLE_P = ctypes.POINTER(ctypes.c_int), ctypes.POINTER(ctypes.c_double)


def mujoco_library() -> Path:
    """The compiled ``mujoco_plant.c``, against the headers and library of the ``mujoco`` package.

    Raises:
        CompileError: If there is no C compiler, or it fails.
    """
    import mujoco

    folder = Path(mujoco.__file__).parent
    lib = next(iter(sorted(folder.glob("libmujoco.so*"))), None)
    flags = ("-I", str(folder / "include"))
    if lib is not None:
        flags += (str(lib), f"-Wl,-rpath,{folder}")
    return compiled_source(f"mujoco-plant-{mujoco.__version__}", (SOURCE,), flags)


class _MjPlant(ctypes.Structure):
    """``MjPlant`` of csrc/mujoco_plant.c (the same fields, in order)."""

    _fields_ = [
        ("m", ctypes.c_void_p),
        ("d", ctypes.c_void_p),
        *((n, ctypes.c_int) for n in ("substeps", "n_base", "n_joints", "n_wheels")),
        *((n, ctypes.c_int) for n in ("root_q", "root_v", "root_body")),
        *((n, _INT_P) for n in ("qadr", "vadr", "act")),
        *((n, ctypes.c_double) for n in ("dt", "max_speed", "max_tilt")),
        *((n, ctypes.c_int) for n in ("floor", "n_geoms", "n_supports", "n_self", "n_slip")),
        *((n, _INT_P) for n in ("geom_wheel", "self_a", "self_b", "self_kind")),
        *((n, _DOUBLE_P) for n in ("base_map", "slip_map", "diagnostics", "scratch")),
        ("n_diag", ctypes.c_int),
        ("row", ctypes.c_int),
        *((n, ctypes.c_double) for n in ("yaw", "time", "speed", "tilt")),
        ("failure", ctypes.c_int),
    ]


def _ints(a) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.int32)


def _doubles(a) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=float)


class CompiledMujocoStep:
    """A reset :class:`~mobman_pin.sim.mujoco_plant.MujocoPlant`'s step in C, recording its
    diagnostics for up to ``n`` states (the one it starts from, then one per step).

    Args:
        plant: The plant, reset (its state is the run's first).
        dt: The control period [s].
        n: The states to record (the run's steps).
        library: The compiled C step (:func:`mujoco_library`; found or compiled if not given).

    Attributes:
        address: The C step's address (``int (*)(void *ctx, const double *T, double *x)``).
        context: Its context's address (the plant, its layout, its record).
    """

    def __init__(self, plant: MujocoPlant, dt: float, n: int, library: Path | None = None) -> None:
        self.plant, self.dt = plant, dt
        self._lib = ctypes.CDLL(str(mujoco_library() if library is None else library))
        m, robot, at = plant.model, plant.robot, plant.layout
        layout = plant.diagnostics_layout()
        self._layout = layout
        n_diag = sum(math.prod(shape) for _, shape in layout)
        self.record = np.zeros((n, n_diag))
        nw = robot.n_wheels
        geom_wheel = np.full(m.ngeom, _NOT_GROUND, dtype=np.int32)
        for geom, wheel in at.tyre_wheel.items():
            geom_wheel[geom] = wheel
        for k, geom in enumerate(at.supports):
            geom_wheel[geom] = -1 - k
        pairs = at.self_pairs
        self._keep = {
            "qadr": _ints(at.qadr), "vadr": _ints(at.vadr), "act": _ints(at.act),
            "geom_wheel": geom_wheel, "self_a": _ints([a for a, _ in pairs] or [0]),
            "self_b": _ints([b for _, b in pairs] or [0]), "self_kind": _ints(at.pair_kind or [0]),
            "base_map": _doubles(at.base_map),
            "slip_map": _doubles(at.slip_map), "scratch": np.zeros(3 * (nw + len(at.supports))),
        }  # fmt: skip
        kind = {np.dtype(np.int32): _INT_P, np.dtype(float): _DOUBLE_P}
        ptr = {name: a.ctypes.data_as(kind[a.dtype]) for name, a in self._keep.items()}
        self._c = _MjPlant(
            m=m._address, d=plant.data._address, substeps=round(dt / plant.timestep),
            n_base=robot.n_base, n_joints=len(at.qadr), n_wheels=nw,
            root_q=at.root_q, root_v=at.root_v, root_body=at.root_body, dt=dt, max_speed=MAX_SPEED,
            max_tilt=MAX_TILT, floor=at.floor, n_geoms=m.ngeom, n_supports=len(at.supports),
            n_self=len(pairs), n_slip=len(at.slip_map), diagnostics=self.record.ctypes.data_as(_DOUBLE_P),
            n_diag=n_diag, row=0, yaw=plant.yaw, time=plant.time, speed=0.0, tilt=0.0, failure=0, **ptr,
        )  # fmt: skip
        self._step = self._lib.mm_mujoco_step
        self._step.restype = ctypes.c_int
        self._step.argtypes = [ctypes.c_void_p, _DOUBLE_P, _DOUBLE_P]
        self.address = ctypes.cast(self._step, ctypes.c_void_p).value
        self.context = ctypes.addressof(self._c)
        self._said = len(MUJOCO_WARNINGS)

    def start(self, nx: int) -> np.ndarray:
        """The plant's state as the loop's ``x`` of size ``nx`` (``[q, ż]`` then zeros), and the
        first row of diagnostics recorded."""
        x = np.zeros(nx)
        self._lib.mm_mujoco_read(ctypes.c_void_p(self.context), x.ctypes.data_as(_DOUBLE_P))
        self._lib.mm_mujoco_diagnostics(
            ctypes.c_void_p(self.context), x.ctypes.data_as(_DOUBLE_P), self.record.ctypes.data_as(_DOUBLE_P)
        )
        self._c.row = 1
        return x

    def step(self, tau: np.ndarray, x: np.ndarray) -> None:
        """One control step under ``tau`` (a step the loop deferred): ``x``'s ``(q, ż)`` updated.

        Raises:
            SimulationError: As :meth:`MujocoPlant.step <mobman_pin.sim.mujoco_plant.MujocoPlant.step>`.
        """
        self._said = len(MUJOCO_WARNINGS)
        tau = _doubles(tau)
        if self._step(self.context, tau.ctypes.data_as(_DOUBLE_P), x.ctypes.data_as(_DOUBLE_P)):
            raise self.error()

    def error(self) -> SimulationError:
        """The error of the step that failed (MujocoPlant's message)."""
        c = self._c
        failure = Failure(c.failure)
        if failure is Failure.RESET:
            return diverged(failure, c.time + self.dt, said=self._said)
        return diverged(failure, c.time, c.speed if failure is Failure.TOO_FAST else c.tilt)

    def diagnostics(self) -> dict[str, np.ndarray]:
        """The diagnostics recorded so far, by :meth:`MujocoPlant.diagnostics
        <mobman_pin.sim.mujoco_plant.MujocoPlant.diagnostics>`' names, one row per state."""
        rows, out, c = self.record[: self._c.row], {}, 0
        for name, shape in self._layout:
            size = math.prod(shape)
            out[name] = rows[:, c : c + size].reshape(len(rows), *shape)
            c += size
        return out


class MujocoLoopPlant:
    """MuJoCo as the plant of the compiled limited loop (``simulate`` makes it): :meth:`start`
    resets the plant and hands its C step to the loop; a step the loop defers goes through the
    same C step (:meth:`advance`).

    Args:
        plant: The plant (not reset yet).
        loaded: The loaded program, with its limited loop (``loaded.roll``).
        dt: The control period [s].
        n: The run's steps.
        library: The compiled C step (:func:`mujoco_library`; found or compiled if not given).
    """

    def __init__(
        self, plant: MujocoPlant, loaded: Any, dt: float, n: int, library: Path | None = None
    ) -> None:
        self._plant, self._loaded, self._dt, self._n = plant, loaded, dt, n
        self._library = library
        self._c: CompiledMujocoStep | None = None

    def start(self, q: np.ndarray, dz: np.ndarray, p: np.ndarray) -> np.ndarray:
        """The loop's first ``x = [q, ż, 0, p]`` (the controller's first step sees the scenario's
        state, as on the Python path); the plant reset to it, its first diagnostics recorded."""
        self._plant.reset(q, dz)
        c = self._c = CompiledMujocoStep(self._plant, self._dt, self._n, self._library)
        nq, h = len(q), len(dz)
        c.start(nq + h)
        self._loaded.roll.set_plant_step(c.address, c.context)
        return np.concatenate([q, dz, [0.0], p])

    def advance(self, q: np.ndarray, dz: np.ndarray, out: Any, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """The state after a deferred step (MuJoCo's, in C)."""
        assert self._c is not None
        x = np.concatenate([q, dz])
        self._c.step(out.tau, x)
        return x[: len(q)], x[len(q) :]

    def error(self) -> SimulationError:
        """The error of the step that failed."""
        assert self._c is not None
        return self._c.error()

    @property
    def diagnostics(self) -> dict[str, np.ndarray]:
        """:meth:`MujocoPlant.diagnostics <mobman_pin.sim.mujoco_plant.MujocoPlant.diagnostics>`
        of each state so far."""
        return {} if self._c is None else self._c.diagnostics()

    def floor_wrench(self, rec) -> None:
        """None: the contact forces are MuJoCo's (``ground_forces``)."""
        return None
