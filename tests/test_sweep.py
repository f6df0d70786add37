"""Parameter sweeps: the local pool and a real Dask cluster agree, failures are rows, resume, progress."""

from __future__ import annotations

import dataclasses
import hashlib
import logging
import math
import pickle
from concurrent.futures import Executor, Future, ThreadPoolExecutor

import numpy as np
import pandas as pd
import pytest
from scipy.integrate import cumulative_trapezoid

import mobman_pin
from mobman_pin import load_robot
from mobman_pin.cli import main
from mobman_pin.errors import ConfigError
from mobman_pin.studies import (
    METRIC_COLUMNS,
    STUDIES,
    constraint_drift,
    local_executor,
    run_id,
    run_scenario,
    run_study,
    sweep,
)

distributed = pytest.importorskip("distributed")

DIVERGING = dict(duration=2.0, dt=0.1)  # non-finite state at t = 1.4 s, in milliseconds


def _scenarios() -> list[mobman_pin.Scenario]:
    """Three short runs that finish (no limits, scale, qp) and two that fail."""
    return [
        mobman_pin.paper_scenario("inertia", duration=0.3),
        mobman_pin.paper_scenario("torque", duration=0.3, limits="scale", tau_limits=8.0),
        mobman_pin.paper_scenario("inertia", duration=0.3, limits="qp", payload=2.0),
        mobman_pin.paper_scenario("inertia", **DIVERGING),  # SimulationError
        mobman_pin.paper_scenario("inertia", duration=0.3, tau_limits=(1.0, 2.0, 3.0)),  # ConfigError: h = 4
    ]


class CountingExecutor(Executor):
    """Delegates to another executor and counts the runs submitted."""

    def __init__(self, inner: Executor) -> None:
        self.inner, self.submitted = inner, []

    def submit(self, fn, /, *args, **kwargs):
        self.submitted.append(run_id(args[0]))
        return self.inner.submit(fn, *args, **kwargs)


class LosingExecutor(Executor):
    """An executor that loses every run (as a crashed worker would)."""

    def submit(self, fn, /, *args, **kwargs):
        fut: Future = Future()
        fut.set_exception(RuntimeError("worker lost"))
        return fut


@pytest.fixture(scope="module")
def pool(request) -> Executor:
    ex = local_executor(2)
    request.addfinalizer(ex.shutdown)
    return ex


@pytest.fixture(scope="module")
def cluster(request):
    from distributed import Client, LocalCluster

    cl = LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0", silence_logs=logging.ERROR
    )
    request.addfinalizer(cl.close)
    client = Client(cl)
    request.addfinalizer(client.close)  # finalizers run last-in first-out: the client first
    return cl, client


@pytest.fixture(scope="module")
def local_table(pool) -> pd.DataFrame:
    return sweep(_scenarios(), executor=pool)


@pytest.mark.quick
def test_run_id_is_a_stable_hash_and_scenarios_pickle():
    s = mobman_pin.paper_scenario("torque", payload=1.5, tau_limits=(5.0, 5.0, 8.0, 8.0))
    assert run_id(s) == hashlib.sha256(s.to_json().encode()).hexdigest()[:16]
    assert run_id(s) != run_id(s.replace(payload=1.25))
    for study in STUDIES.values():
        scenarios = study.scenarios(0.2)
        assert (
            len({run_id(x) for x in scenarios})
            == len(scenarios)
            == {"friction_study": 36, "robustness_study": 60}.get(study.scenarios.__name__, 30)
        )
        back = pickle.loads(pickle.dumps(scenarios))
        assert back == scenarios and [run_id(x) for x in back] == [run_id(x) for x in scenarios]
    outcome = run_scenario(mobman_pin.paper_scenario(duration=0.05), keep_result=True)
    back = pickle.loads(pickle.dumps(outcome))
    assert back.run_id == outcome.run_id and back.result.scenario == outcome.result.scenario
    np.testing.assert_array_equal(list(back.metrics.values()), list(outcome.metrics.values()))


def test_dask_cluster_matches_local_pool_row_for_row(cluster, local_table):
    _, client = cluster
    remote = sweep(_scenarios(), executor=client.get_executor())
    assert list(remote["status"]) == ["ok", "ok", "ok", "error", "error"]
    pd.testing.assert_frame_equal(
        remote.drop(columns="wall_time"), local_table.drop(columns="wall_time"), check_exact=True
    )
    numeric = remote.select_dtypes("number").columns.drop("wall_time")
    assert {"max_torque_ratio", "ee_rms_error", "constraint_drift", "payload", "k1"} <= set(numeric)


def test_table_has_parameters_metrics_and_status(local_table):
    t = local_table
    for col in (
        "run_id",
        "weighting",
        "limits",
        "payload",
        "tau_limits",
        "initial_pose",
        *METRIC_COLUMNS,
        "status",
        "error",
        "error_type",
        "resumed",
    ):
        assert col in t.columns
    assert list(t["run_id"]) == [run_id(s) for s in _scenarios()]
    assert list(t["limits"]) == ["none", "scale", "qp", "none", "none"]
    assert list(t["tau_limits"]) == ["null", "8.0", "null", "null", "[1.0, 2.0, 3.0]"]
    ok = t[t["status"] == "ok"]
    measured = [c for c in METRIC_COLUMNS if c != "ee_peak_error_after_1s"]  # NaN: runs shorter than 1 s
    assert (ok["error"] == "").all() and ok[measured].notna().all().all()
    assert (ok.loc[ok["limits"] != "none", "max_torque_ratio"] <= 1.0 + 1e-9).all()  # hard limits hold
    assert (ok["constraint_drift"] < 1e-3).all() and (ok["heading_drift"] < 1e-12).all()
    assert list(ok["tau_limit_min"]) == [10.0, 8.0, 10.0]


def test_failing_runs_are_rows_not_exceptions(local_table):
    bad = local_table[local_table["status"] == "error"]
    assert list(bad["error_type"]) == ["SimulationError", "ConfigError"]
    assert "t = 1.4000 s" in bad["error"].iloc[0]
    assert "tau_limits must be one number or 4 numbers" in bad["error"].iloc[1]
    assert bad["ee_rms_error"].isna().all() and bad["max_torque_ratio"].isna().all()
    assert bad["tau_limit_min"].iloc[0] == 10.0 and math.isnan(bad["tau_limit_min"].iloc[1])


def test_resume_skips_finished_and_remembered_runs(pool, tmp_path):
    scenarios = _scenarios()
    first = CountingExecutor(pool)
    t1 = sweep(scenarios, executor=first, out_dir=tmp_path)
    assert sorted(first.submitted) == sorted(run_id(s) for s in scenarios)
    runs = tmp_path / "runs"
    ids = list(t1["run_id"])
    assert sorted(p.name for p in runs.iterdir()) == sorted(
        [f"{i}.npz" for i in ids[:3]] + [f"{i}.error.json" for i in ids[3:]]
    )
    assert (tmp_path / "sweep.csv").is_file()
    stamps = {p.name: p.stat().st_mtime_ns for p in runs.iterdir()}

    again = CountingExecutor(pool)
    t2 = sweep(scenarios, executor=again, out_dir=tmp_path)
    assert again.submitted == []  # nothing re-run: metrics come from the saved files
    assert t2["resumed"].all() and not t1["resumed"].any()
    pd.testing.assert_frame_equal(t2.drop(columns="resumed"), t1.drop(columns="resumed"), check_exact=True)
    assert {p.name: p.stat().st_mtime_ns for p in runs.iterdir()} == stamps

    (runs / f"{ids[1]}.npz").unlink()
    third = CountingExecutor(pool)
    t3 = sweep(scenarios, executor=third, out_dir=tmp_path, retry_errors=True)
    assert sorted(third.submitted) == sorted([ids[1], *ids[3:]])
    assert list(t3["resumed"]) == [True, False, True, False, False]
    pd.testing.assert_frame_equal(
        t3.drop(columns=["resumed", "wall_time"]), t1.drop(columns=["resumed", "wall_time"]), check_exact=True
    )

    csv = pd.read_csv(tmp_path / "sweep.csv", keep_default_na=False, na_values=[""])
    assert list(csv["run_id"]) == ids
    np.testing.assert_array_equal(csv["ee_rms_error"].to_numpy(), t3["ee_rms_error"].to_numpy())
    if (tmp_path / "sweep.parquet").exists():
        pd.testing.assert_frame_equal(pd.read_parquet(tmp_path / "sweep.parquet"), t3)


@pytest.mark.quick
def test_a_lost_run_is_reported_and_run_again_next_time(tmp_path):
    s = [mobman_pin.paper_scenario(duration=0.05)]
    lost = sweep(s, executor=LosingExecutor(), out_dir=tmp_path)
    assert lost.loc[0, "status"] == "error" and lost.loc[0, "error"] == "worker lost"
    assert list((tmp_path / "runs").iterdir()) == []  # not the scenario's fault: not remembered
    with ThreadPoolExecutor(1) as ex:
        counting = CountingExecutor(ex)
        again = sweep(s, executor=counting, out_dir=tmp_path)
    assert counting.submitted == [run_id(s[0])] and again.loc[0, "status"] == "ok"


@pytest.mark.quick
def test_order_duplicates_and_any_executor():
    a = mobman_pin.paper_scenario(duration=0.1)
    b = a.replace(weighting="torque")
    with ThreadPoolExecutor(1) as ex:  # any concurrent.futures executor
        counting = CountingExecutor(ex)
        t = sweep([b, a, b], executor=counting)
    assert len(counting.submitted) == 2  # equal scenarios run once
    assert list(t["weighting"]) == ["torque", "inertia", "torque"]
    pd.testing.assert_series_equal(t.iloc[0], t.iloc[2], check_names=False)
    with pytest.raises(ConfigError, match="item 1 is dict"):
        sweep([a, {"duration": 1.0}])
    assert sweep([]).empty


@pytest.mark.quick
def test_progress_bar_over_runs(capfd, monkeypatch):
    import mobman_pin.progress

    monkeypatch.setattr(mobman_pin.progress, "LOG_INTERVAL", 0.0)  # a line at every tenth
    scenarios = [mobman_pin.paper_scenario(duration=0.05, k1=k) for k in (1.0, 1.5, 2.0)]
    with ThreadPoolExecutor(1) as ex:
        sweep(scenarios, executor=ex, progress=True, name="demo")
    err = capfd.readouterr().err
    assert "demo" in err and "3/3" in err and "run" in err
    with ThreadPoolExecutor(1) as ex:
        sweep(scenarios, executor=ex, progress=False)
    assert capfd.readouterr().err == ""


def test_default_executor_is_a_local_process_pool():
    scenarios = [mobman_pin.paper_scenario(duration=0.2), mobman_pin.paper_scenario("torque", duration=0.2)]
    t = sweep(scenarios)  # forkserver (or spawn) pool over the cores, shut down afterwards
    assert list(t["status"]) == ["ok", "ok"]
    here = run_scenario(scenarios[1])
    assert t.loc[1, "ee_rms_error"] == here.metrics["ee_rms_error"]
    assert t.loc[1, "max_torque_ratio"] == here.metrics["max_torque_ratio"]
    with pytest.raises(ConfigError, match="workers must be an integer ≥ 1"):
        local_executor(0)


def test_constraint_drift_measures_slip():
    robot = load_robot("paper")
    res = mobman_pin.simulate(mobman_pin.paper_scenario(duration=0.2))
    d = constraint_drift(res, robot)
    # The same number, the slow way: A(q) from the model at every sample.
    dq = np.gradient(res.q, res.t[1] - res.t[0], axis=0, edge_order=2)
    slow = max(np.linalg.norm(robot.constraint_matrix(q) @ v) for q, v in zip(res.q, dq, strict=True))
    assert d["constraint_drift"] == pytest.approx(slow, rel=1e-9, abs=1e-15)
    assert d["constraint_drift"] < 1e-4 and d["heading_drift"] < 1e-12
    # Slide the platform sideways at 0.05 m/s (along its lateral axis): the lateral row measures it.
    q = res.q.copy()
    q[:, 0] += cumulative_trapezoid(-0.05 * np.sin(q[:, 2]), res.t, initial=0.0)
    q[:, 1] += cumulative_trapezoid(0.05 * np.cos(q[:, 2]), res.t, initial=0.0)
    slid = constraint_drift(dataclasses.replace(res, q=q), robot)
    assert slid["constraint_drift"] == pytest.approx(0.05, rel=1e-2)
    q[:, 2] += 0.01  # a heading offset breaks the integrable invariant only after t = 0
    q[1:, 2] += 0.02
    assert constraint_drift(dataclasses.replace(res, q=q), robot)["heading_drift"] == pytest.approx(0.02)


def test_run_study_on_a_scheduler_through_the_cli(cluster, tmp_path, capsys):
    cl, _ = cluster
    code = main(
        ["sweep", "speed", "--out", str(tmp_path), "--duration", "0.1", "--scheduler", cl.scheduler_address]
    )
    assert code == 0
    assert "30 runs (30 finished); wrote speed.csv and speed.png" in capsys.readouterr().out
    table = pd.read_csv(tmp_path / "speed.csv")
    assert len(table) == 30 and (table["status"] == "ok").all()
    assert sorted(table["ee_speed"].unique() / 0.2) == pytest.approx([0.5, 0.75, 1.0, 1.5, 2.0])
    assert (tmp_path / "speed.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert len(list((tmp_path / "runs").glob("*.npz"))) == 30


def test_run_study_locally_and_its_errors(tmp_path):
    table = run_study("payload", tmp_path, workers=2, duration=0.1, progress=False)
    assert len(table) == 30 and set(table["payload"]) == {0.0, 1.25, 2.5, 3.75, 5.0}
    assert set(table["weighting"]) == {"inertia", "torque"}
    assert set(table["limits"]) == {"none", "scale", "qp"}
    assert (tmp_path / "payload.png").stat().st_size > 10_000 and (tmp_path / "payload.csv").is_file()
    with pytest.raises(ConfigError, match="unknown study 'mass'"):
        run_study("mass", tmp_path)
    with pytest.raises(ConfigError, match="workers"):
        run_study("payload", tmp_path, scheduler="tcp://127.0.0.1:1", workers=2)
