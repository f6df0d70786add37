"""The restructuring changed no number: every reproduction run against metrics recorded before it.

``tests/data/golden_reproduction.json`` holds the metrics (``run_metrics``), the final state and
the final torque of each run of ``default_runs`` for 2 s and 20 s, recorded with the code of
commit 5e5e0cd, before the layers were split (the composition-root issue). They are a regression
record, not a physical truth: the physics is checked elsewhere against independent models.
The 2 s runs are in the default suite, the 20 s runs in the ``slow`` group.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from mobman_pin import SimulationError, simulate
from mobman_pin.studies.reproduce import default_runs, run_metrics

GOLDEN = json.loads((Path(__file__).parent / "data" / "golden_reproduction.json").read_text(encoding="utf-8"))
RTOL = 1e-12


def _check(duration: float) -> None:
    expected = GOLDEN[f"{duration:g}"]
    runs = default_runs(duration, ground=False, tiago=False)
    assert {r.label for r in runs} == set(expected)
    for run in runs:
        want = expected[run.label]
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
            else:
                np.testing.assert_allclose(g, value, rtol=RTOL, atol=0, err_msg=f"{run.label}: {key}")


def test_two_second_runs_are_unchanged():
    _check(2.0)


@pytest.mark.slow
def test_twenty_second_runs_are_unchanged():
    _check(20.0)
