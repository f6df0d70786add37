"""One control step's record: the signals a run records at every step, declared once.

:data:`STEP_SIGNALS` names each signal, its size and its type; :func:`signals_of` maps a control
step's output (:class:`~mobman_pin.control.controller.ControlOutput`, numeric or traced) to
them. Everything that holds a step's record is derived from these two:

- the recorder of :func:`~mobman_pin.sim.simulate.simulate` (:class:`StepRecord`), its arrays one
  per signal;
- the fast engine's rolled ``step`` row (:mod:`~mobman_pin.sim.engine.program`) and the compiled
  limited loop's record (:mod:`~mobman_pin.sim.engine.limited_loop`), whose slots carry the signals'
  names and are copied into the recorder by name (:meth:`StepRecord.fill`);
- :class:`~mobman_pin.sim.result.SimulationResult`'s recorded arrays (its ``ARRAYS``).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

__all__ = ["OUTPUT_SIGNALS", "STEP_SIGNALS", "Signal", "StepRecord", "command_signals", "signals_of"]


class Signal(NamedTuple):
    """One recorded signal: its name, its size per step (a robot size's name, or ``None`` for a
    scalar) and its type."""

    name: str
    size: str | None
    dtype: type = float


#: The signals recorded at every control step, in the order of the result's arrays. Sizes:
#: ``nq`` (configuration), ``h`` (feasible velocities), ``n_act`` (actuators), ``m`` (task).
STEP_SIGNALS: tuple[Signal, ...] = (
    Signal("q", "nq"),
    Signal("dz", "h"),
    Signal("tau", "n_act"),
    Signal("tau_unlimited", "n_act"),
    Signal("ee", "m"),
    Signal("ee_error", "m"),
    Signal("heading_error", None),
    Signal("u_T", "m"),
    Signal("damping", None),
    Signal("limit_active", None, bool),
    Signal("task_error", None),
)

#: The signals a control step's output gives (the state is the plant's).
OUTPUT_SIGNALS: tuple[str, ...] = tuple(s.name for s in STEP_SIGNALS if s.name not in ("q", "dz"))


def command_signals(c: Any) -> dict[str, Any]:
    """The recorded signals that the command gives before any limiter (a
    :class:`~mobman_pin.control.controller.Command` or a
    :class:`~mobman_pin.control.controller.ControlOutput`, NumPy or CasADi), by name."""
    return {
        "ee": c.ee,
        "ee_error": c.ee_error,
        "heading_error": c.platform_e[2],
        "u_T": c.u_T,
        "damping": c.damping,
    }


def signals_of(out: Any) -> dict[str, Any]:
    """The recorded signals of one control step's output (a
    :class:`~mobman_pin.control.controller.ControlOutput`, NumPy or CasADi), by name."""
    return {
        "tau": out.tau,
        "tau_unlimited": out.tau_unlimited,
        **command_signals(out),
        "limit_active": out.limit_active,
        "task_error": out.task_error,
    }


class StepRecord:
    """The preallocated arrays of a run, one per :data:`STEP_SIGNALS` (attributes by the
    signals' names), filled step by step (:meth:`record`) or by blocks of rows (:meth:`fill`),
    and the plant's and limiter's diagnostics beside them.

    Args:
        n: Steps of the run.
        sizes: The robot's sizes by name (``nq``, ``h``, ``n_act``, ``m``).
    """

    def __init__(self, n: int, sizes: dict[str, int]) -> None:
        for s in STEP_SIGNALS:
            shape = (n,) if s.size is None else (n, sizes[s.size])
            setattr(self, s.name, np.zeros(shape, dtype=bool) if s.dtype is bool else np.empty(shape))
        #: Rows filled so far.
        self.n = 0
        #: The engine that ran the step: ``"reference"``, ``"vm"`` or ``"compiled"``.
        self.engine = "reference"
        #: Why the run was not in the compiled loop, or ``""``.
        self.engine_note = ""
        self.diagnostics: dict[str, Any] = {}
        #: The floor's wrench (n, 6) when the fast engine computes it with the step, else None.
        self.floor_wrench: np.ndarray | None = None

    def arrays(self) -> dict[str, np.ndarray]:
        """The signals' arrays by name."""
        return {s.name: getattr(self, s.name) for s in STEP_SIGNALS}

    def record(self, i: int, q, dz, out) -> None:
        """Row ``i``: the state ``(q, ż)`` and the control step's output ``out``."""
        self.q[i], self.dz[i] = q, dz
        for name, value in signals_of(out).items():
            getattr(self, name)[i] = value
        self.n = i + 1

    def record_step(self, i: int, q, dz, out, controller) -> None:
        """Step ``i`` run in Python — its state, the controller's output (:meth:`record`) and what
        the controller's parts report: the limiter's ``diagnostics()`` and the observer's estimate
        (``disturbance``). The one bookkeeping of a step outside the compiled loop."""
        self.record(i, q, dz, out)
        said = getattr(getattr(controller, "limiter", None), "diagnostics", None)
        if callable(said):
            self.record_diagnostics(said())
        state = getattr(controller, "observer_state", None)
        if state is not None:
            self.record_diagnostics({"disturbance": state.d})

    def fill_diagnostics(self, rows: np.ndarray, columns: dict[str, int | slice]) -> None:
        """A compiled chunk's diagnostics, appended: each name's column of ``rows`` (k, width) — an
        index (one number per step) or a slice (a vector per step)."""
        for name, where in columns.items():
            self.diagnostics.setdefault(name, []).extend(rows[:, where].copy())

    def fill(self, rows: slice, values: dict[str, np.ndarray]) -> None:
        """Rows ``rows`` of the signals in ``values`` (name → (k, …) or (k, 1) arrays; also
        ``floor_wrench``)."""
        for name, value in values.items():
            target = getattr(self, name)
            target[rows] = value.reshape(target[rows].shape)

    def cut(self, k: int) -> StepRecord:
        """The first ``k`` rows (a run that stopped early)."""
        new = StepRecord.__new__(StepRecord)
        for name, value in vars(self).items():
            setattr(new, name, value[:k] if isinstance(value, np.ndarray) else value)
        new.diagnostics = {name: v[:k] for name, v in self.diagnostics.items()}
        new.n = k
        return new

    def record_diagnostics(self, values: dict) -> None:
        """One step's diagnostics (name → value), appended."""
        for k, v in values.items():
            self.diagnostics.setdefault(str(k), []).append(np.asarray(v, dtype=float))
