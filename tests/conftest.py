"""Shared fixtures: robots are loaded once per test session."""

from __future__ import annotations

import pytest

import mobman_pin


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
