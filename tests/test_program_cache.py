"""Traced programs kept on disk (mobman_pin/sim/engine/program_cache.py): a new process loads the
program instead of tracing it (the same run, bit for bit), a file that was changed or lacks what
a run needs is traced again, and a change of the package's code is a new key."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

import mobman_pin as mp
from mobman_pin.sim.engine import Engine, load_program, loading, program_cache

SCRIPT = """
import sys
import mobman_pin as mp
import mobman_pin.sim.engine.loading as loading
traced = []
build = loading.build_program
loading.build_program = lambda *a, **k: traced.append(1) or build(*a, **k)
r = mp.simulate(mp.paper_scenario("identity", fuzzy_resolution=33, duration=0.3), engine="vm")
print(len(traced), repr(float(r.q[-1].sum())), repr(float(r.tau.sum())))
"""


def test_a_new_process_loads_the_program_instead_of_tracing_it(tmp_path):
    env = {"MOBMAN_PIN_CACHE": str(tmp_path), "PATH": "/usr/bin:/bin"}
    runs = [
        subprocess.run([sys.executable, "-c", SCRIPT], env=env, capture_output=True, text=True, check=True)
        for _ in range(2)
    ]
    (t1, *first), (t2, *second) = (r.stdout.split() for r in runs)
    assert (t1, t2) == ("1", "0")  # traced once, then loaded
    assert first == second  # the same run, to the last bit
    assert len(list((tmp_path / "engine").glob("program-*.pkl"))) == 1


@pytest.fixture
def fresh(tmp_path, monkeypatch):
    """A private cache, no program memoized in this process, and a count of the traces."""
    monkeypatch.setenv("MOBMAN_PIN_CACHE", str(tmp_path))
    monkeypatch.setattr(loading, "_PROGRAMS", {})
    traced = []
    build = loading.build_program
    monkeypatch.setattr(loading, "build_program", lambda *a, **k: traced.append(1) or build(*a, **k))
    return tmp_path / "engine", traced


def _load(sc, limited=False):
    return load_program(mp.build_controller(sc), 1, Engine.VM, limited)


def test_a_changed_program_file_is_traced_again(fresh, monkeypatch):
    folder, traced = fresh
    sc = mp.paper_scenario("inertia", duration=0.1)
    _load(sc)
    (path,) = folder.glob("program-*.pkl")
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))
    monkeypatch.setattr(loading, "_PROGRAMS", {})
    _load(sc)
    assert len(traced) == 2  # not loaded: its content is not what was written
    monkeypatch.setattr(loading, "_PROGRAMS", {})
    _load(sc)
    assert len(traced) == 2  # rewritten whole, then loaded


def test_a_program_without_what_a_run_needs_is_traced_again(fresh, monkeypatch):
    """Kept from an unlimited run (its ``step``), asked for ``command`` and ``plant``: traced again,
    and kept with them and its ``step``; then both runs load it."""
    _, traced = fresh
    sc = mp.paper_scenario("inertia", duration=0.1)
    _load(sc)
    monkeypatch.setattr(loading, "_PROGRAMS", {})
    loaded = _load(sc, limited=True)
    assert len(traced) == 2 and loaded.command is not None
    for limited in (True, False):
        monkeypatch.setattr(loading, "_PROGRAMS", {})
        loaded = _load(sc, limited=limited)
        assert (loaded.command if limited else loaded.step) is not None
    assert len(traced) == 2


def test_the_packages_code_is_in_the_key(fresh, monkeypatch):
    key = ("a structure",)
    before = program_cache.program_file(key)
    program_cache.source_digest.cache_clear()
    monkeypatch.setattr(program_cache, "source_digest", lambda: "another version of the code")
    assert program_cache.program_file(key) != before


def test_a_loaded_program_runs_as_the_traced_one(fresh, monkeypatch):
    """The same run from the traced program and from the one kept on disk, bit for bit."""
    _, traced = fresh
    sc = mp.paper_scenario("inertia", limits="qp", duration=0.5)
    a = mp.simulate(sc, engine="vm")
    monkeypatch.setattr(loading, "_PROGRAMS", {})
    b = mp.simulate(sc, engine="vm")
    assert len(traced) == 1
    np.testing.assert_array_equal(a.q, b.q)
    np.testing.assert_array_equal(a.tau, b.tau)
