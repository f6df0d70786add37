"""Compiled ahead: the steps of many runs traced and compiled on every core before they run.

A batch of runs (the reproduction, a study, a user's list) knows its scenarios before the
first one starts. :func:`prepare` finds the structures among them that the cache has never
traced (:func:`~mobman_pin.sim.engine.loading.new_structure`: a robot, a controller's parts, a
limiter and an observer), and gives each to a child of this process's pool
(:func:`mobman_pin.forked.pool`: one per core). The child traces it on a few steps of its
scenario, which keeps its program on disk and compiles its quick library
(:class:`~mobman_pin.sim.engine.compiler.Optimization`), then ends. A run of a structure that is
being prepared waits for its child, and then runs compiled from its first step, rather than on
the reference while a child of its own compiles it (:mod:`~mobman_pin.sim.engine.first_run`):
no work is thrown away, and both cores compile.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable

from .. import forked
from ..errors import SimulationError
from ..validation import parse_enum
from .engine import Engine, default_engine
from .engine.compiler import (
    abandon_optional,
    failed_compiles,
    find_compiler,
    quick_only,
    wait_first_libraries,
)
from .engine.first_run import register_prepared, unregister_prepared
from .engine.loading import new_structure
from .scenario import Scenario
from .simulate import planned_structure, simulate

__all__ = ["PREPARE_STEPS", "Preparation", "prepare"]

#: Steps of the short run a child traces a structure on.
PREPARE_STEPS = 10


class Preparation:
    """The structures :func:`prepare` gave to children, by label of the first scenario of each.

    Attributes:
        tasks: The pool's tasks, by that label.
    """

    def __init__(self, tasks: dict[str, forked.Task]) -> None:
        self.tasks = tasks

    def wait(self) -> dict[str, str]:
        """Wait for every child; what failed, by label (a failed structure runs as any new one)."""
        pool = forked.pool()
        for task in self.tasks.values():
            pool.wait(task)
        return {label: t.error for label, t in self.tasks.items() if t.error}

    def close(self) -> None:
        """The batch has ended: its runs no longer wait for these children (they have ended, or
        go on for nobody), and a core may again build an optimized library behind a quick one."""
        unregister_prepared(list(self.tasks.values()))

    def __enter__(self) -> Preparation:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __len__(self) -> int:
        return len(self.tasks)


def prepare(
    scenarios: Iterable[Scenario],
    *,
    engine: Engine | str | None = None,
    wait: bool = False,
    log: Callable[[str], None] | None = None,
) -> Preparation:
    """Trace and compile, on every core, the steps of the ``scenarios`` whose structure the cache
    has never seen (module docstring).

    Nothing is done where the runs would not be compiled: another engine than ``fast``
    (``$MOBMAN_PIN_ENGINE``), no C compiler, or a process that cannot fork (a thread running:
    the runs then compile as they come). A scenario whose robot or controller cannot be built is
    left to its run, which says why.

    Args:
        scenarios: The runs to come.
        engine: The engine they will run on (``None``: :func:`~mobman_pin.sim.engine.default_engine`).
        wait: Return once every structure is compiled (else at once: a run of a structure
            still being prepared waits for it).
        log: Called with one line saying how many structures are being compiled.

    Returns:
        The :class:`Preparation` (empty if nothing was to be done); use it as a context manager
        (or call its ``close``) around the batch's runs.
    """
    tasks: dict[str, forked.Task] = {}
    engine = default_engine() if engine is None else parse_enum(Engine, engine, "engine")
    if engine is not Engine.FAST or find_compiler() is None or not forked.can_fork():
        return Preparation(tasks)
    seen: set[tuple] = set()
    pool = forked.pool()
    for scenario in scenarios:
        try:
            key, controller = planned_structure(scenario)
        except Exception:
            continue
        if key is None or key in seen or new_structure(controller, scenario.plant.substeps) is None:
            continue
        seen.add(key)
        task = pool.submit(_job(scenario), f"compile {scenario.label}")
        register_prepared(key, task)
        tasks[scenario.label] = task
    if log is not None and tasks:
        log(f"compiling {len(tasks)} new structure(s) on {pool.size} core(s) while the runs go on")
    preparation = Preparation(tasks)
    if wait:
        preparation.wait()
    return preparation


def _job(scenario: Scenario):
    """A child's work: a few steps of ``scenario`` on the fast engine (traced, kept, its quick
    library compiling), then the wait for that library; what is left (the optimized library)
    is not this child's."""

    def job(send: Callable[..., None]) -> None:
        quick_only()
        steps = min(scenario.n_steps, PREPARE_STEPS)
        try:
            simulate(scenario.replace(duration=steps * scenario.dt), engine=Engine.FAST)
        except SimulationError:
            pass  # a few steps that fail still traced the structure
        wait_first_libraries()
        abandon_optional()
        for failed in failed_compiles():
            send(kind="error", text=str(failed.error))

    return job
