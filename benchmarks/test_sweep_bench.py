"""Sweep benchmarks: throughput with 2 workers against 1, and the executor path's per-run overhead.

Run with ``pytest benchmarks --benchmark-only`` (about 40 s on 2 cores); CI runs the same file
once with ``--benchmark-disable`` (every benchmarked function runs once, untimed, and the
speedup check is skipped). The pools are started and warmed up outside the timed rounds, so
the numbers are the steady state of a long sweep; starting a pool costs about 0.5 s more.
"""

from __future__ import annotations

import itertools
import time

import pytest

import mobman_pin
from mobman_pin.studies import local_executor, sweep

#: Goal of the issue: a sweep on 2 workers at least 1.7× as fast as on 1 (docs/studies.md has the
#: measured value). Asserted with some slack, since other processes share this 2-core machine.
SPEEDUP_GOAL = 1.7
SPEEDUP_FLOOR = 1.5

#: Distinct runs (distinct gains, so none is deduplicated) of about 0.5 s each.
THROUGHPUT_RUNS = [mobman_pin.paper_scenario(duration=3.0, k1=1.0 + 0.01 * i) for i in range(8)]
#: Short runs (about 0.06 s each), where the overhead of the executor path shows.
OVERHEAD_RUNS = [mobman_pin.paper_scenario(duration=0.2, k1=1.0 + 0.01 * i) for i in range(10)]

_MIN_TIMES: dict[int, float] = {}


def _warm(executor, n: int) -> None:
    """Start ``n`` worker processes and build their robot and fuzzy tables."""
    warm = [mobman_pin.paper_scenario(duration=0.3, k1=0.5 + 0.01 * i) for i in range(n)]
    for f in [executor.submit(time.sleep, 0.3) for _ in range(n)]:  # make the pool start n processes
        f.result()
    sweep(warm, executor=executor, engine="reference")
    sweep(warm, executor=executor, engine="reference")


@pytest.fixture(scope="module")
def pools(request) -> dict[int, object]:
    out = {}
    for n in (1, 2):
        out[n] = local_executor(n)
        request.addfinalizer(out[n].shutdown)
        _warm(out[n], n)
    mobman_pin.simulate(OVERHEAD_RUNS[0], engine="reference")  # the plain loop's process warms up too
    return out


def _min_time(benchmark) -> float | None:
    stats = getattr(benchmark, "stats", None)
    return None if stats is None else float(stats.stats.min)


@pytest.mark.benchmark(group="sweep")
def test_throughput_1_worker(benchmark, pools):
    table = benchmark.pedantic(
        sweep,
        args=(THROUGHPUT_RUNS,),
        kwargs={"executor": pools[1], "engine": "reference"},
        rounds=3,
        iterations=1,
    )
    assert (table["status"] == "ok").all()
    t = _min_time(benchmark)
    if t is not None:
        _MIN_TIMES[1] = t
        benchmark.extra_info["runs_per_s"] = len(THROUGHPUT_RUNS) / t


@pytest.mark.benchmark(group="sweep")
def test_throughput_2_workers(benchmark, pools):
    table = benchmark.pedantic(
        sweep,
        args=(THROUGHPUT_RUNS,),
        kwargs={"executor": pools[2], "engine": "reference"},
        rounds=3,
        iterations=1,
    )
    assert (table["status"] == "ok").all()
    t = _min_time(benchmark)
    if t is None or 1 not in _MIN_TIMES:
        return  # --benchmark-disable, or the 1-worker benchmark was not run
    speedup = _MIN_TIMES[1] / t
    benchmark.extra_info["runs_per_s"] = len(THROUGHPUT_RUNS) / t
    benchmark.extra_info["speedup_vs_1_worker"] = speedup
    print(f"\nsweep speedup, 2 workers vs 1: {speedup:.2f}x (goal {SPEEDUP_GOAL}x)")
    assert speedup >= SPEEDUP_FLOOR, f"2 workers only {speedup:.2f}x as fast as 1 (goal {SPEEDUP_GOAL}x)"


def _plain_loop(scenarios):
    return [mobman_pin.simulate(s, engine="reference").metrics() for s in scenarios]


@pytest.mark.benchmark(group="overhead")
def test_plain_loop_of_simulate(benchmark, pools):
    out = benchmark.pedantic(_plain_loop, args=(OVERHEAD_RUNS,), rounds=5, iterations=1)
    assert len(out) == len(OVERHEAD_RUNS)
    t = _min_time(benchmark)
    if t is not None:
        _MIN_TIMES[0] = t
        benchmark.extra_info["per_run_s"] = t / len(OVERHEAD_RUNS)


@pytest.mark.benchmark(group="overhead")
def test_executor_path_1_worker(benchmark, pools):
    table = benchmark.pedantic(
        sweep,
        args=(OVERHEAD_RUNS,),
        kwargs={"executor": pools[1], "engine": "reference"},
        rounds=5,
        iterations=1,
    )
    assert (table["status"] == "ok").all()
    t = _min_time(benchmark)
    if t is not None and 0 in _MIN_TIMES:
        per_run = (t - _MIN_TIMES[0]) / len(OVERHEAD_RUNS)
        benchmark.extra_info["overhead_per_run_s"] = per_run
        print(f"\nexecutor path overhead: {per_run * 1e3:.1f} ms per run over a plain loop of simulate")


@pytest.mark.benchmark(group="overhead")
def test_executor_path_1_worker_saving_runs(benchmark, pools, tmp_path):
    fresh = (tmp_path / f"r{i}" for i in itertools.count())  # an empty out_dir each round: no resume

    def setup():
        return (OVERHEAD_RUNS,), {"executor": pools[1], "out_dir": next(fresh)}

    table = benchmark.pedantic(sweep, setup=setup, rounds=5, iterations=1)
    assert (table["status"] == "ok").all() and not table["resumed"].any()
    t = _min_time(benchmark)
    if t is not None and 0 in _MIN_TIMES:
        per_run = (t - _MIN_TIMES[0]) / len(OVERHEAD_RUNS)
        benchmark.extra_info["overhead_per_run_s"] = per_run
        print(f"\nexecutor path + .npz per run: {per_run * 1e3:.1f} ms per run over a plain loop of simulate")
