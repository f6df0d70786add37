"""The whole 20 s paper run at 1 kHz (20 000 closed-loop steps)."""

from __future__ import annotations

import pytest

from mobman_pin import paper_scenario, simulate


@pytest.mark.benchmark(group="scenario")
@pytest.mark.parametrize("law", ["acceleration", "eq17"])
def test_paper_scenario(benchmark, law):
    sc = paper_scenario("inertia", control_law=law)
    result = benchmark.pedantic(
        simulate, args=(sc,), kwargs={"engine": "reference"}, rounds=3, iterations=1, warmup_rounds=0
    )
    assert result.t.size == 20001
