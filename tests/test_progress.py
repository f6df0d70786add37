"""Progress on a log is plain lines, never carriage returns; on a terminal it is a tqdm bar."""

from __future__ import annotations

import io
import subprocess
import sys

import pytest

import mobman_pin.progress as progress
from mobman_pin.progress import Progress

pytestmark = pytest.mark.quick  # the quick tier: pytest -m quick


def test_a_log_gets_plain_throttled_lines(monkeypatch):
    monkeypatch.setattr(progress, "LOG_INTERVAL", 0.0)
    buf = io.StringIO()
    with Progress(20, "paper/inertia/eq17", "step", stream=buf) as p:
        for _ in range(20):
            p.update()
    text = buf.getvalue()
    assert "\r" not in text
    lines = text.splitlines()
    assert lines[0].startswith("paper/inertia/eq17: 10% (2/20 steps")
    assert lines[-1].startswith("paper/inertia/eq17: 100% (20/20 steps")
    assert sum("100%" in line for line in lines) == 1  # the last line once, not again on close


def test_short_work_prints_nothing_on_a_log():
    buf = io.StringIO()
    with Progress(20, "x", "step", stream=buf) as p:
        p.update(20)
    assert buf.getvalue() == ""


def test_disabled_progress_prints_nothing(monkeypatch):
    monkeypatch.setattr(progress, "LOG_INTERVAL", 0.0)
    buf = io.StringIO()
    with Progress(5, "x", "run", enabled=False, stream=buf) as p:
        p.update(5)
    assert buf.getvalue() == ""


def test_the_cli_writes_no_carriage_return_to_a_log(tmp_path):
    p = subprocess.run(
        [sys.executable, "-m", "mobman_pin.cli", "simulate", "--out", str(tmp_path), "--duration", "0.5",
         "--no-plots"],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert p.returncode == 0 and "\r" not in p.stderr + p.stdout
    assert p.stdout.startswith("paper/inertia/eq17: max |τ|")  # the same label as the progress lines
