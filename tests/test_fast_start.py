"""Fast from the first run (issue 35): quick libraries first and optimized ones behind them,
structures compiled ahead on every core (mobman_pin.sim.prepare), the forked pool that runs
that work, and result files packed losslessly or within a bound (mobman_pin.sim.result_codec)."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import time

import casadi as ca
import numpy as np
import pytest

import mobman_pin as mp
from mobman_pin import forked
from mobman_pin.sim.engine import find_compiler
from mobman_pin.sim.engine.compiler import (
    Optimization,
    best_cached,
    compiled_functions,
    library_path,
    pending_compiles,
)
from mobman_pin.sim.result import SimulationResult
from mobman_pin.sim.result_codec import pack, unpack

HAVE_CC = find_compiler() is not None
needs_cc = pytest.mark.skipif(not HAVE_CC, reason="no C compiler")
needs_fork = pytest.mark.skipif(not hasattr(os, "fork"), reason="no fork")


@pytest.fixture
def fresh_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("MOBMAN_PIN_CACHE", str(tmp_path))
    for job in pending_compiles():
        job.join()
    yield tmp_path
    for job in pending_compiles():
        job.join()


# ----------------------------------------------------------------------------- the packed file
def test_packing_gives_back_every_bit():
    """Smooth series, noise, the special values and predicted arrays: the same bits back."""
    rng = np.random.default_rng(3)
    t = 1e-3 * np.arange(5000)
    ee = np.column_stack([np.sin(t), np.cos(3 * t), t**2])
    desired = ee + 1e-4 * rng.standard_normal(ee.shape)
    odd = rng.standard_normal((5000, 2))
    odd[::7, 0] = np.nan
    odd[::11, 1] = -np.inf
    odd[3, 0], odd[4, 0], odd[5, 1] = -0.0, 5e-324, np.finfo(float).max
    tau = rng.standard_normal((5000, 4))
    tau_unlimited = tau.copy()
    tau_unlimited[100:200] += 1.0  # where a limit acted
    arrays = {
        "t": t,
        "ee": ee,
        "ee_error": desired - ee,
        "ee_desired": desired,
        "odd": odd,
        "tau": tau,
        "tau_unlimited": tau_unlimited,
        "flags": rng.random(5000) > 0.5,
        "short": np.arange(5.0),
    }
    entries = pack(arrays, dt=1e-3)
    assert "packed/ee_error" in entries and "short" in entries and "flags" in entries
    back = unpack(entries)
    assert set(back) == set(arrays)
    for name, a in arrays.items():
        assert back[name].dtype == a.dtype and back[name].shape == a.shape
        assert a.tobytes() == back[name].tobytes(), name


def test_a_result_file_is_half_the_size_and_loads_bit_for_bit(tmp_path):
    r = mp.simulate(mp.tiago_scenario("inertia", duration=1.0, limits="qp"), engine="reference")
    path = r.save(tmp_path / "r.npz")
    plain = tmp_path / "plain.npz"
    with np.load(path) as z:  # the arrays as format 2 stored them: as they are, deflated
        arrays = unpack({k: z[k] for k in z.files})
    arrays["format_version"] = np.array(2)
    np.savez_compressed(plain, **arrays)
    ratio = plain.stat().st_size / path.stat().st_size
    assert ratio > 1.9, f"packed only {ratio:.2f}× smaller"
    for f in (path, plain):  # format 4, and a file of format 2 as it was written
        back = SimulationResult.load(f)
        for name in ("t", "q", "dz", "tau", "tau_unlimited", "ee", "ee_error", "ee_desired", "u_T"):
            assert getattr(back, name).tobytes() == getattr(r, name).tobytes(), (f.name, name)
        for k, v in r.diagnostics.items():
            np.testing.assert_array_equal(back.diagnostics[k], v)


@pytest.mark.parametrize("precision", [1e-9, 1e-4])
def test_rounding_stays_within_the_bound_of_each_columns_peak(precision):
    """Every sample back within p × its column's largest magnitude (columns of very different
    scales, predicted arrays, an exactly-zero column); a column with a NaN keeps every bit."""
    rng = np.random.default_rng(5)
    t = 1e-3 * np.arange(4000)
    tau = np.column_stack([40 * np.sin(t), 1e-3 * np.cos(7 * t), rng.standard_normal(t.size), 0 * t])
    tau_unlimited = tau.copy()
    tau_unlimited[1000:1500, 0] *= 3.0
    ee = np.column_stack([5 + np.sin(t), np.cos(t)])
    odd = rng.standard_normal((t.size, 2))
    odd[7, 1] = np.nan
    arrays = {"t": t, "tau": tau, "tau_unlimited": tau_unlimited, "ee": ee, "ee_desired": ee + 1e-3,
              "ee_error": np.full_like(ee, 1e-3), "odd": odd}  # fmt: skip
    entries = pack(arrays, dt=1e-3, precision=precision)
    back = unpack(entries)
    for name, a in arrays.items():
        if name == "odd":
            assert a.tobytes() == back[name].tobytes()
            continue
        err = np.abs(back[name] - a).reshape(t.size, -1).max(axis=0)
        peak = np.abs(a).reshape(t.size, -1).max(axis=0)
        assert (err <= precision * peak).all(), (name, err / np.where(peak > 0, peak, 1))
        assert (err > 0).any() or name == "t", name  # it did round: the test can see a rounding
    np.testing.assert_array_equal(back["tau"][:, 3], 0.0)
    lossless = sum(v.nbytes for v in pack(arrays, dt=1e-3).values())
    assert sum(v.nbytes for v in entries.values()) < 0.8 * lossless


def test_a_reproduction_file_is_a_fifth_of_lossless_within_its_bound(tmp_path):
    from mobman_pin.studies.reproduce import RESULT_PRECISION

    r = mp.simulate(mp.tiago_scenario("inertia", duration=1.0, limits="qp"), engine="reference")
    exact = r.save(tmp_path / "exact.npz")
    rounded = r.save(tmp_path / "rounded.npz", precision=RESULT_PRECISION)
    ratio = exact.stat().st_size / rounded.stat().st_size
    assert ratio > 2.5, f"rounded only {ratio:.2f}× smaller"
    back = SimulationResult.load(rounded)
    for name in ("q", "dz", "tau", "tau_unlimited", "ee", "ee_error", "u_T"):
        a, b = getattr(r, name), getattr(back, name)
        bound = RESULT_PRECISION * np.abs(a).reshape(a.shape[0], -1).max(axis=0)
        assert (np.abs(a - b).reshape(a.shape[0], -1).max(axis=0) <= bound).all(), name


@pytest.mark.parametrize("bad", [0.0, 1.0, -1e-3, 1e-20, "1e-9", float("nan")])
def test_a_bad_precision_is_refused(bad, tmp_path):
    r = mp.simulate(mp.paper_scenario(duration=0.05), engine="reference")
    with pytest.raises(mp.InputError, match=r"precision must be a relative bound in \[2\*\*-52, 1\)"):
        r.save(tmp_path / "r.npz", precision=bad)
    assert not (tmp_path / "r.npz").exists()


# ----------------------------------------------------------------------------- two levels
@needs_cc
def test_a_quick_library_then_an_optimized_one_with_the_same_numbers(fresh_cache):
    x = ca.SX.sym("x", 3)
    f = ca.Function("lvl", [x], [ca.vertcat(ca.sin(x[0]) * x[1], ca.exp(x[2]) / (1 + x[0] ** 2))])
    cc = find_compiler()
    assert best_cached([f], cc) is None
    (quick,), lib_q, built = compiled_functions([f], cc, level=Optimization.QUICK)
    assert (
        built
        and best_cached([f], cc) is Optimization.QUICK
        and lib_q == library_path([f], cc, (), Optimization.QUICK)
    )
    (full,), lib_f, built = compiled_functions([f], cc, level=Optimization.FULL)
    assert built and lib_f != lib_q and best_cached([f], cc) is Optimization.FULL
    _, lib, built = compiled_functions([f], cc, level=Optimization.QUICK)  # the best there is
    assert lib == lib_f and not built
    for v in np.random.default_rng(0).standard_normal((20, 3)):
        a, b = np.asarray(quick(v)).ravel(), np.asarray(full(v)).ravel()
        np.testing.assert_allclose(a, np.asarray(f(v)).ravel(), rtol=1e-14, atol=0)
        np.testing.assert_allclose(a, b, rtol=1e-14, atol=0)


# ----------------------------------------------------------------------------- the pool
@needs_fork
def test_the_pool_runs_by_priority_two_at_a_time_and_reports():
    pool = forked.Pool(2)
    stamps = []

    def sleeper(name, seconds):
        def job(send):
            send(kind="start", name=name, at=time.time())
            time.sleep(seconds)
            send(kind="end", name=name, at=time.time())

        return job

    def failing(send):
        raise ValueError("a job that fails")

    tasks = [pool.submit(sleeper(f"late{k}", 0.3), f"late{k}", priority=5) for k in range(2)]
    tasks += [pool.submit(sleeper("early", 0.1), "early", priority=0)]
    bad = pool.submit(failing, "bad", priority=1)
    for task in [*tasks, bad]:
        pool.wait(task)
        stamps += task.reports
    assert bad.error == "ValueError: a job that fails"
    starts = {r["name"]: r["at"] for r in stamps if r["kind"] == "start"}
    ends = {r["name"]: r["at"] for r in stamps if r["kind"] == "end"}
    assert set(starts) == {"late0", "late1", "early"} and not any(t.error for t in tasks)
    # the first two submitted started at once (two slots); "early" took the first free slot
    assert starts["early"] >= min(ends["late0"], ends["late1"]) - 0.05


@needs_fork
def test_an_optional_task_is_stopped_at_close_and_the_others_are_waited_for(tmp_path):
    pool = forked.Pool(2)
    marker = tmp_path / "done"

    def long(send):
        time.sleep(30)

    def short(send):
        time.sleep(0.2)
        marker.write_text("yes")

    opt = pool.submit(long, "optional", optional=True)
    need = pool.submit(short, "needed")
    start = time.monotonic()
    pool.close()
    assert time.monotonic() - start < 10 and marker.read_text() == "yes"
    assert opt.done and need.done and not opt.child.is_alive()


def test_where_no_child_can_be_forked_the_job_runs_here(monkeypatch):
    monkeypatch.setattr(forked, "can_fork", lambda: False)
    got = []
    task = forked.Pool(2).submit(lambda send: got.append(os.getpid()), "here")
    assert task.done and got == [os.getpid()] and task.error is None


# ----------------------------------------------------------------------------- compiled ahead
@needs_cc
@needs_fork
@pytest.mark.first_run
def test_prepared_structures_run_compiled_from_their_first_run(fresh_cache, monkeypatch):
    monkeypatch.setenv("MOBMAN_PIN_ENGINE", "fast")
    a = mp.paper_scenario("identity", duration=0.3, fuzzy_resolution=39)
    b = a.replace(duration=0.2)  # the same structure
    c = mp.paper_scenario("identity", duration=0.3, fuzzy_resolution=39, limits="scale")
    ahead = mp.prepare([a, b, c])
    assert len(ahead) == 2, ahead.tasks  # a and c; b is a's structure
    runs = [mp.simulate(s) for s in (a, b, c)]
    assert [r.engine for r in runs] == ["compiled"] * 3
    assert ahead.wait() == {}
    for s, r in zip((a, c), runs[::2], strict=True):
        ref = mp.simulate(s, engine="reference")
        assert np.abs(r.q - ref.q).max() < 1e-9
    assert len(mp.prepare([a, b, c])) == 0  # nothing new: nothing forked


@needs_cc
@needs_fork
@pytest.mark.first_run
def test_a_new_structure_is_compiled_in_the_same_process_and_the_next(fresh_cache):
    sc = mp.paper_scenario("torque", duration=0.3, fuzzy_resolution=41, limits="qp")
    first = mp.simulate(sc, engine="fast")
    for job in pending_compiles(optional=False):  # its child's quick library
        while job.is_alive() and not job.optional:
            time.sleep(0.02)
    second = mp.simulate(sc, engine="fast")
    assert first.engine == "reference" and second.engine == "compiled"
    script = textwrap.dedent(
        """
        import mobman_pin as mp
        sc = mp.paper_scenario("torque", duration=0.3, fuzzy_resolution=41, limits="qp")
        print(mp.simulate(sc, engine="fast").engine)
        """
    )
    env = {**os.environ, "MOBMAN_PIN_CACHE": str(fresh_cache)}
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=env, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "compiled", out.stderr
