"""README.md: its Python examples run, and it gives exactly two set-up commands.

Each ```python block runs on its own, in a fresh interpreter (so in a fresh namespace), in an
empty temporary working directory, with a time limit.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

README = Path(__file__).resolve().parent.parent / "README.md"

#: Seconds one README example may take (they are meant to be short).
TIMEOUT = 300


def _blocks(lang: str) -> list[str]:
    """The contents of the ```lang fenced blocks of README.md, in order."""
    text = README.read_text(encoding="utf-8")
    pattern = rf"^```{re.escape(lang)}[ \t]*\n(.*?)^```[ \t]*$"
    return [textwrap.dedent(b) for b in re.findall(pattern, text, flags=re.M | re.S)]


PYTHON_BLOCKS = _blocks("python")


def test_readme_has_a_python_example():
    assert PYTHON_BLOCKS, "README.md must contain at least one ```python block (a library-import example)"


@pytest.mark.parametrize(
    "code", PYTHON_BLOCKS, ids=[f"python-block-{i + 1}" for i in range(len(PYTHON_BLOCKS))]
)
def test_readme_python_block_runs(code, tmp_path):
    env = {**os.environ, "MPLBACKEND": "Agg"}
    try:
        proc = subprocess.run(
            [sys.executable, "-c", code],
            cwd=tmp_path,
            env=env,
            capture_output=True,
            text=True,
            timeout=TIMEOUT,
        )
    except subprocess.TimeoutExpired:
        pytest.fail(f"README example took more than {TIMEOUT} s (keep README examples short):\n{code}")
    assert proc.returncode == 0, (
        f"README example failed:\n{code}\n--- stdout\n{proc.stdout}\n--- stderr\n{proc.stderr}"
    )


def test_readme_has_two_setup_commands():
    blocks = _blocks("bash")
    assert len(blocks) == 2, (
        f"README.md must have exactly two ```bash set-up command blocks, found {len(blocks)}"
    )
    for block in blocks:
        assert "pip install" in block, f"a README set-up block does not run pip install:\n{block}"
