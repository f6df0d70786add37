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


@pytest.fixture(scope="session", params=["paper", "tiago"])
def any_robot(request, paper_robot, tiago) -> mobman_pin.MobileManipulator:
    return paper_robot if request.param == "paper" else tiago
