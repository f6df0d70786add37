"""The restructuring changed no number: every reproduction run against metrics recorded before it.

``tests/data/golden_reproduction.json`` holds the metrics (``run_metrics``), the final state and
the final torque of each run of ``default_runs`` for 2 s and 20 s, recorded with the code of
commit 5e5e0cd, before the layers were split (the composition-root issue). They are a regression
record, not a physical truth: the physics is checked elsewhere against independent models.
The 2 s runs are in the default suite, the 20 s runs in the ``slow`` group.

The record holds across machines to physical tolerances, not bit for bit: OpenBLAS picks its
kernels per CPU, and the same code differs by ~1e-14 between an Intel and an AMD core (a 2 s
``identity/acceleration`` torque by 1.03e-14 N·m). The tolerances are :data:`ATOL` in each
quantity's unit (and :data:`RTOL` of the value, for the diverging runs' kN·m), and a relative
:data:`RTOL` for the metrics; a peak's time is any step whose
torque reaches the recorded peak (a saturated torque has many); bit-identity is checked where it
holds, on one machine (:func:`test_a_run_is_bit_for_bit_repeatable`).
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

from mobman_pin import SimulationError, simulate
from mobman_pin.studies.reproduce import default_runs, run_metrics

GOLDEN = json.loads((Path(__file__).parent / "data" / "golden_reproduction.json").read_text(encoding="utf-8"))
#: Absolute tolerances across machines: final state [m, rad] and final torque [N·m].
ATOL = {"q_final": 1e-10, "tau_final": 1e-9}
#: Relative tolerance of the metrics (errors [m], torque ratios, settling times [s], …).
RTOL = 1e-9
#: Over 20 s the null-space drift of the torque weighting amplifies the ~1e-14 between CPUs about
#: 1e5 times (its qp run's platform RMS error differs by 2.3e-9 relative between Intel and AMD):
#: the 20 s record is held to a relative 1e-6.
RTOL_20S = 1e-6


def _check(duration: float, rtol_metrics: float = RTOL) -> None:
    expected = GOLDEN[f"{duration:g}"]
    runs = default_runs(duration, ground=False, tiago=False, tiago_pro=False, world=False)
    assert {r.label for r in runs} == set(expected)
    for run in runs:
        want = expected[run.label]
        if run.scenario.limits.mechanism is not None:  # the record's qp holds the torque box alone
            torque_box_only = run.scenario.replace(position_limits=False, velocity_limits=False)
            run = dataclasses.replace(run, scenario=torque_box_only)
        if "error" in want:
            with pytest.raises(SimulationError) as err:
                simulate(run.scenario, engine="reference")
            assert str(err.value) == want["error"], run.label
            continue
        res = simulate(run.scenario, engine="reference")
        got = run_metrics(res)
        got.pop("wall_time")
        got["q_final"], got["tau_final"] = res.q[-1].tolist(), res.tau[-1].tolist()
        assert set(want) <= set(got), run.label  # metrics added later are not in the record
        for key, value in want.items():
            g = got[key]
            if value is None:
                assert math.isnan(g), (run.label, key)
            elif value == "inf":
                assert math.isinf(g), (run.label, key)
            elif key.startswith("peak_time_"):  # where the peak is: any step that reaches it
                k = int(key.rsplit("_", 1)[1])
                at = round(value / run.scenario.dt)
                peak = want[f"peak_{k}"]
                assert abs(abs(res.tau[at, k]) - peak) <= ATOL["tau_final"] + rtol_metrics * peak, (
                    run.label,
                    key,
                )
            else:
                # states and torques: absolute in their units, and relative for the large torques of
                # the diverging runs (1877 N·m: 1.2e-9 N·m apart between an Intel and an AMD core)
                rtol, atol = (rtol_metrics, ATOL[key]) if key in ATOL else (rtol_metrics, 1e-12)
                np.testing.assert_allclose(g, value, rtol=rtol, atol=atol, err_msg=f"{run.label}: {key}")


def test_two_second_runs_are_unchanged():
    _check(2.0)


@pytest.mark.slow
def test_twenty_second_runs_are_unchanged():
    _check(20.0, RTOL_20S)


@pytest.mark.quick
def test_a_run_is_bit_for_bit_repeatable():
    """On one machine the same run gives the same bits (no hidden state, no threading race)."""
    runs = default_runs(0.3, ground=False, tiago=False, tiago_pro=False, world=False)
    scenario = next(r.scenario for r in runs if r.label.startswith("torque"))
    a, b = (simulate(scenario, engine="reference") for _ in range(2))
    for name in ("q", "dz", "tau", "ee_error"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
