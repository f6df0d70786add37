"""Runs that lose nothing: SIGTERM ends a run as Ctrl-C does (one line, only whole files), the
temporary files of an interrupted run are removed, a folder that a running run holds is refused,
and ``--out ""`` is refused."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from mobman_pin.files import LOCK_NAME, FolderLock, atomic_write, remove_temporaries

from _helpers import run_main

CLI = [sys.executable, "-m", "mobman_pin.cli"]


def _temporaries(folder: Path) -> list[Path]:
    return [p for p in folder.rglob(".*") if p.name.endswith(".tmp")]


def _wait_for(path: Path, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while not path.exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert path.exists(), f"{path} did not appear within {timeout} s"


@pytest.mark.quick
def test_an_empty_out_is_refused(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, stderr = run_main("simulate", "--out", "", "--quiet", "--duration", "0.01")
    assert (
        code == 2
        and stderr.strip() == "mobman-pin simulate: error: --out must name a folder, got an empty path"
    )
    assert list(tmp_path.iterdir()) == []


@pytest.mark.quick
def test_an_interrupted_write_leaves_no_temporary_and_the_next_run_removes_strays(tmp_path):
    def write(tmp: str) -> None:
        Path(tmp).write_text("half")
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        atomic_write(tmp_path / "result.npz", write)
    assert _temporaries(tmp_path) == [] and not (tmp_path / "result.npz").exists()
    # a process killed hard (kill -9) in the middle of a write leaves one; the next run removes it
    (tmp_path / "runs").mkdir()
    stray = tmp_path / "runs" / ".abc.npz.k2j3h4.npz.tmp"
    stray.write_bytes(b"")
    mine = tmp_path / "notes.tmp"  # not the package's: left alone
    mine.write_text("keep")
    assert remove_temporaries(tmp_path) == [stray]
    assert mine.exists()


@pytest.mark.quick
def test_a_folder_held_by_a_running_run_is_refused_in_one_line(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / "result.npz").write_bytes(b"the other run's")
    with FolderLock(out):
        code, stderr = run_main("simulate", "--out", str(out), "--quiet", "--duration", "0.01")
        lines = stderr.strip().splitlines()
        assert code == 2 and len(lines) == 1, stderr
        assert "is in use by another mobman-pin run (process " in lines[0]
        assert (out / "result.npz").read_bytes() == b"the other run's"
    assert not (out / LOCK_NAME).exists()  # released: the lock file goes with it
    code, _ = run_main("simulate", "--out", str(out), "--quiet", "--duration", "0.01", "--no-plots")
    assert code == 0 and not (out / LOCK_NAME).exists()


def test_a_second_process_cannot_take_a_held_folder(tmp_path):
    """The lock holds between processes (flock), not only within one."""
    out = tmp_path / "run"
    holder = subprocess.Popen(
        [sys.executable, "-c", f"from mobman_pin.files import FolderLock\nimport os, time\n"
         f"os.makedirs({str(out)!r}, exist_ok=True)\nFolderLock({str(out)!r}).acquire()\n"
         "print('held', flush=True)\ntime.sleep(60)\n"],
        stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        assert holder.stdout.readline().strip() == "held"
        p = subprocess.run([*CLI, "simulate", "--out", str(out), "--quiet", "--duration", "0.01"],
                           capture_output=True, text=True, timeout=120)  # fmt: skip
        assert p.returncode == 2 and f"(process {holder.pid})" in p.stderr
    finally:
        holder.kill()
        holder.wait()
    code, _ = run_main("simulate", "--out", str(out), "--quiet", "--duration", "0.01", "--no-plots")
    assert code == 0  # a holder that died (here kill -9) releases the folder


def test_sigterm_ends_a_simulation_in_one_line_with_whole_files(tmp_path):
    out = tmp_path / "run"
    args = [
        *CLI,
        "simulate",
        "--out",
        str(out),
        "--html",
        "--csv",
        "--duration",
        "20",
        "--engine",
        "reference",
    ]
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        _wait_for(out / LOCK_NAME)
        time.sleep(1.0)
        proc.send_signal(signal.SIGTERM)
        _, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 128 + signal.SIGTERM
    lines = [ln for ln in stderr.splitlines() if ln.strip() and "%" not in ln]  # (progress lines)
    assert lines == ["mobman-pin simulate: terminated (SIGTERM); files are written whole or not at all"]
    left = list(out.iterdir()) if out.exists() else []
    assert _temporaries(tmp_path) == [] and LOCK_NAME not in [p.name for p in left]


@pytest.mark.skipif(not Path("/proc").exists(), reason="needs Linux /proc")
def test_sigterm_ends_a_sweep_with_its_workers_and_no_leak(tmp_path):
    out = tmp_path / "s"
    args = [*CLI, "sweep", "speed", "--out", str(out), "--duration", "2", "--workers", "2", "--quiet"]
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        _wait_for(out / "runs")
        deadline = time.monotonic() + 60
        while not list((out / "runs").glob("*.npz")) and time.monotonic() < deadline:
            time.sleep(0.05)  # until the first run is saved: the parent is writing runs
        proc.send_signal(signal.SIGTERM)
        _, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 128 + signal.SIGTERM, stderr
    assert "leaked semaphore" not in stderr and "Traceback" not in stderr, stderr
    assert stderr.strip().splitlines()[-1].startswith("mobman-pin sweep: terminated (SIGTERM)")
    assert _temporaries(out) == [] and not (out / LOCK_NAME).exists()
