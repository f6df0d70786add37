"""A new structure's first run (mobman_pin.sim.engine.first_run): on the reference engine while a
forked child traces, keeps and compiles the structure; started over on a faster engine where the
child's estimate says the whole run would end sooner; the next run compiled."""

from __future__ import annotations

import math
import os
import time
import warnings

import numpy as np
import pytest

import mobman_pin as mp
from mobman_pin.sim.engine import find_compiler, first_run
from mobman_pin.sim.engine.compiler import pending_compiles
from mobman_pin.sim.engine.first_run import BackgroundTrace, RestartRun

from _helpers import run_main

HAVE_CC = find_compiler() is not None

pytestmark = [
    pytest.mark.first_run,
    pytest.mark.skipif(not hasattr(os, "fork"), reason="no fork"),
]


@pytest.fixture(autouse=True)
def _fresh_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("MOBMAN_PIN_CACHE", str(tmp_path))
    for job in pending_compiles():  # another test's compile thread: no fork while it runs
        job.join()
    yield
    for job in pending_compiles():
        job.join()


def _child_ended(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    return False


def test_a_child_reports_through_its_pipe_and_a_lower_estimate_restarts_the_run():
    """The protocol alone: a child that reports an estimate; ``check`` restarts only where that
    estimate is under the margin × the reference's remaining time."""

    def job(send):
        send(kind="ready", backend="vm", cost=2.0)
        send(kind="ready", backend="compiled", cost=0.5)

    child = BackgroundTrace(("test",), job)
    child.join()
    assert child.estimates == {"vm": 2.0, "compiled": 0.5} and not child.is_alive()
    child.check(10, 11, 1.0)  # 0.1 s left on the reference: stays
    with pytest.raises(RestartRun) as restart:
        child.check(10, 1000, 1.0)  # 99 s left: compiled is 0.5 s
    assert restart.value.backend == "compiled"
    assert _child_ended(child.pid)


@pytest.mark.skipif(not HAVE_CC, reason="no C compiler")
def test_a_new_structure_runs_on_the_reference_while_a_child_compiles_it(tmp_path):
    """A short first run is the reference engine's, to the last bit; the child keeps the program
    and compiles the library, leaves no temporary file and no process; the next run is compiled."""
    sc = mp.paper_scenario("identity", duration=0.3, fuzzy_resolution=37)  # a structure of its own
    first = mp.simulate(sc, engine="fast")
    assert first.engine == "reference"
    children = [job for job in pending_compiles() if isinstance(job, BackgroundTrace)]
    assert len(children) == 1
    np.testing.assert_array_equal(first.q, mp.simulate(sc, engine="reference").q)
    children[0].join()  # its quick library, then (nobody stops it here) the optimized one
    assert _child_ended(children[0].pid) and set(children[0].estimates) == {"compiled"}  # never the VM
    folder = tmp_path / "engine"
    assert len(list(folder.glob("step-*.so"))) == 2 and len(list(folder.glob("program-*.pkl"))) == 1
    assert not list(folder.glob(".*tmp"))
    second = mp.simulate(sc, engine="fast")
    assert second.engine == "compiled"
    assert np.abs(second.q - first.q).max() < 1e-9


def test_a_long_first_run_starts_over_on_the_faster_engine(monkeypatch):
    """Where the child's estimate wins (here: any estimate), the run starts over there and gives
    that engine's run: equal to the reference's to 1e-9."""
    check = BackgroundTrace.check

    def patient(self, *args):  # this test waits for the child's first report (a run would not)
        while not self.estimates and self.is_alive():
            time.sleep(0.05)
            self.poll()
        return check(self, *args)

    monkeypatch.setattr(BackgroundTrace, "check", patient)
    monkeypatch.setattr(first_run, "RESTART_MARGIN", math.inf)
    sc = mp.paper_scenario("identity", duration=0.5, fuzzy_resolution=35)
    fast = mp.simulate(sc, engine="fast")
    assert fast.engine in ("vm", "compiled")
    assert np.abs(fast.q - mp.simulate(sc, engine="reference").q).max() < 1e-9


class _DeclaredPI:
    """A stateful task controller that declares a structure (so it is traced aside)."""

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self.integral = np.zeros(2)

    def structure(self) -> tuple:
        return ("a PI of a test",)

    def feedback(self, e, de):
        self.integral = self.integral + 1e-3 * e
        return 272.0 * e + 50.0 * self.integral + 109.0 * de


def test_a_part_the_child_cannot_trace_is_warned_and_runs_on_the_reference():
    """The child's refusal reaches the runs: each warns, none is run wrong, none forks again."""
    sc = mp.paper_scenario("inertia", duration=0.2)
    part = _DeclaredPI()
    ctrl = mp.build_controller(sc, task_controller=part)
    with warnings.catch_warnings():  # warned if the child has reported by the run's end
        warnings.simplefilter("ignore")
        r1 = mp.simulate(sc, controller=ctrl, engine="fast")
    for job in pending_compiles():
        job.join()
    with pytest.warns(mp.sim.engine.EngineFallbackWarning, match=r"self\.integral"):
        r2 = mp.simulate(sc, controller=ctrl, engine="fast")
    assert r1.engine == r2.engine == "reference" and isinstance(part.integral, np.ndarray)
    np.testing.assert_array_equal(r1.q, r2.q)
    assert not pending_compiles()  # the second run forked no child


@pytest.mark.skipif(not HAVE_CC, reason="no C compiler")
def test_the_cli_leaves_the_next_runs_library_and_no_process(tmp_path):
    """The command line's first run of a structure: the reference's run; the child's work waited
    for before it exits (said in one line if the child was still at it when the run's files were
    written), the library and the program kept, no process left."""
    code, err = run_main(
        "simulate", "--out", str(tmp_path / "o"), "--duration", "0.2", "--set", "fuzzy_resolution=33",
        "--engine", "fast",
    )  # fmt: skip
    assert code == 0, err
    said = {
        "mobman-pin simulate: done; compiling 1 step(s) for the next run",
        "mobman-pin simulate: warning: paper/inertia/eq17: a structure new to this machine runs on the "
        "reference while a child process compiles it (seconds to a minute); the run starts over "
        "compiled once that is cheaper, and the next runs are compiled",
    }
    assert set(err.splitlines()) <= said, err  # the run says once why it is not compiled
    assert not pending_compiles()
    folder = tmp_path / "engine"
    # the quick library; the optimized one too if it was done before the process ended (else stopped)
    assert len(list(folder.glob("step-*.so"))) in (1, 2) and len(list(folder.glob("program-*.pkl"))) == 1
