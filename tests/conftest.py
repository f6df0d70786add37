"""Shared fixtures: robots are loaded once per test session.

The behaviour tests run on the reference engine (``MOBMAN_PIN_ENGINE=reference``): they test what a
run does, and the reference is the oracle. The fast engine is held equal to it by
tests/test_engine.py (every combination, explicitly ``engine=``), which also runs the behaviour
that differs between engines (divergence, fallback, limits, sweeps, the CLI). Compiled steps go to
a cache folder of the session, so a run of the suite never reads a stale one.

A new structure's first run on ``fast`` is the reference engine's while a child traces it
(mobman_pin.sim.engine.first_run); tests that hold the fast engine to the reference need it to
run the traced step, so the child is off (``can_fork`` false: the run traces in the foreground,
as in a multi-threaded process) except in tests marked ``first_run``.
"""

from __future__ import annotations

import os
import tempfile

import pytest

os.environ.setdefault("MOBMAN_PIN_ENGINE", "reference")
os.environ.setdefault("MOBMAN_PIN_CACHE", tempfile.mkdtemp(prefix="mobman-pin-test-cache-"))

from hypothesis import settings

import mobman_pin
from mobman_pin.sim.engine import first_run

# In CI the property tests draw the same examples every run (a landing does not depend on the
# draw); on a developer's machine they keep exploring, and what they find is mended in the test.
settings.register_profile("ci", derandomize=True)
if os.environ.get("CI"):
    settings.load_profile("ci")


@pytest.fixture(autouse=True)
def _first_run_in_the_foreground(request, monkeypatch):
    if request.node.get_closest_marker("first_run") is None:
        monkeypatch.setattr(first_run, "can_fork", lambda: False)


@pytest.fixture(scope="session")
def paper_robot() -> mobman_pin.MobileManipulator:
    return mobman_pin.load_paper_robot()


@pytest.fixture(scope="session")
def tiago() -> mobman_pin.MobileManipulator:
    return mobman_pin.load_tiago()


@pytest.fixture(scope="session")
def chain_robot() -> mobman_pin.MobileManipulator:
    """The paper's platform with a 5-link arm built without a URDF (robots.planar_chain_robot)."""
    from mobman_pin.model.robots import planar_chain_robot

    return planar_chain_robot(5)


@pytest.fixture(scope="session", params=["paper", "tiago", "chain5"])
def any_robot(request, paper_robot, tiago, chain_robot) -> mobman_pin.MobileManipulator:
    return {"paper": paper_robot, "tiago": tiago, "chain5": chain_robot}[request.param]
