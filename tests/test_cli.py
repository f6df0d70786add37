"""The mobman-pin command line: options, outputs, bad input (one line, no traceback)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from mobman_pin import SimulationResult
from mobman_pin.cli import main

from _helpers import run_main


def run_cli(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    """Run the installed entry point's module in a subprocess (as a user would)."""
    return subprocess.run(
        [sys.executable, "-m", "mobman_pin.cli", *args], capture_output=True, text=True, timeout=timeout
    )


def test_help_lists_units_and_defaults():
    p = run_cli("simulate", "--help")
    assert p.returncode == 0
    for text in (
        "--weighting",
        "identity",
        "torque",
        "--duration",
        "[s]",
        "--dt",
        "--limits",
        "--html",
        "default",
    ):
        assert text in p.stdout


def test_top_level_help_lists_commands():
    p = run_cli("--help")
    assert p.returncode == 0
    for cmd in ("simulate", "reproduce", "sweep", "info"):
        assert cmd in p.stdout


def test_simulate_writes_result_and_figures(tmp_path):
    out = tmp_path / "run"
    p = run_cli(
        "simulate", "--weighting", "torque", "--duration", "0.3", "--out", str(out), "--quiet", "--csv"
    )
    assert p.returncode == 0, p.stderr
    r = SimulationResult.load(out / "result.npz")
    assert r.scenario.weighting == "torque" and r.t[-1] == pytest.approx(0.3)
    for name in ("paths.png", "ee_errors.png", "platform_errors.png", "torques.png", "result.csv"):
        assert (out / name).stat().st_size > 1000
    assert not list(out.glob(".*"))  # no temporary files left


def test_simulate_html_and_set(tmp_path):
    out = tmp_path / "run"
    code = main(
        [
            "simulate",
            "--duration",
            "0.2",
            "--out",
            str(out),
            "--no-plots",
            "--html",
            "--quiet",
            "--set",
            "k1=2.5",
            "--set",
            "fuzzy_u_max=30",
            "--limits",
            "scale",
        ]
    )
    assert code == 0
    r = SimulationResult.load(out / "result.npz")
    sc = r.scenario
    assert (sc.platform.k1, sc.fuzzy.u_max, sc.limits.mechanism) == (2.5, 30, "scale")
    html = (out / "animation.html").read_text()
    assert html.lstrip().lower().startswith("<!doctype html")
    assert not (out / "paths.png").exists()


@pytest.mark.parametrize(
    "args, message",
    [
        (["simulate", "--weighting", "mass", "--out", "X"], "invalid choice: 'mass'"),
        (["simulate", "--duration", "-1", "--out", "X"], "duration must be a positive"),
        (["simulate", "--duration", "0", "--out", "X"], "duration must be a positive"),
        (["simulate", "--dt", "abc", "--out", "X"], "invalid float value: 'abc'"),
        (["simulate", "--set", "gain=3", "--out", "X"], "unknown scenario option(s) ['gain']"),
        (["simulate", "--limits", "clip", "--out", "X"], "invalid choice: 'clip'"),
        (["simulate"], "the following arguments are required: --out"),
        (["simulate", "--set", "weighting=paper", "--out", "X"], "use --weighting instead of --set"),
        (["frobnicate"], "invalid choice: 'frobnicate'"),
    ],
)
@pytest.mark.quick
def test_bad_input_is_one_line_without_traceback(tmp_path, args, message):
    args = [a.replace("X", str(tmp_path / "o")) for a in args]
    code, stderr = run_main(*args)
    assert code == 2
    assert "Traceback" not in stderr
    lines = [ln for ln in stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, stderr
    assert message in lines[0]


def test_a_usage_error_of_the_process_is_one_line(tmp_path):
    """The same in a real process: exit status 2, one line, no traceback, and the subcommand named
    (an unknown option after it is the subcommand's error, not the top level's)."""
    p = run_cli("simulate", "--bogus", "--out", str(tmp_path / "o"))
    assert p.returncode == 2 and "Traceback" not in p.stderr
    lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith(
        "mobman-pin simulate: error: unrecognized arguments: --bogus"
    )


def test_unwritable_output_folder(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    p = run_cli("simulate", "--duration", "0.1", "--out", str(blocker / "sub"))
    assert p.returncode == 2 and "Traceback" not in p.stderr
    assert "cannot write into output folder" in p.stderr


def test_diverging_run_writes_no_result(tmp_path):
    out = tmp_path / "run"
    p = run_cli("simulate", "--duration", "3", "--dt", "0.1", "--out", str(out), "--quiet")
    assert p.returncode == 2 and "became non-finite at t =" in p.stderr and "Traceback" not in p.stderr
    assert not (out / "result.npz").exists()
    assert not list(out.glob("*.npz")) and not list(out.glob(".*"))


def test_info(capsys):
    assert main(["info"]) == 0
    out = capsys.readouterr().out
    assert "h=4" in out and "r = 0.0508 m" in out and "b = 0.182 m" in out


def test_info_and_simulate_a_mecanum_base(tmp_path, capsys):
    assert main(["info", "--robot", "tiago_pro"]) == 0
    out = capsys.readouterr().out
    assert "v_x, v_y, omega, arm_right_1_joint" in out and "wheel_front_left_joint +45°" in out
    folder = tmp_path / "pro"
    code = main(
        [
            "simulate",
            "--robot",
            "tiago_pro",
            "--duration",
            "0.05",
            "--limits",
            "qp",
            "--out",
            str(folder),
            "--quiet",
        ]
    )
    assert code == 0
    r = SimulationResult.load(folder / "result.npz")
    assert r.tau.shape == (51, 11) and r.scenario.trajectory.platform_heading == 0.0  # tiago_pro_scenario's
    assert (folder / "torques.png").exists() and (folder / "limits.png").exists()


@pytest.mark.slow  # every run of the reproduction with its figures (~40 s)
def test_reproduce_short(tmp_path, capsys):
    """The main job, shortened: every run, the claims table and the figures."""
    out = tmp_path / "repro"
    assert main(["reproduce", "--out", str(out), "--duration", "0.3", "--no-html", "--quiet"]) == 0
    claims = (out / "claims.md").read_text()
    assert "(a)" in claims and "(b)" in claims and "(c)" in claims
    assert (out / "claims.csv").read_text().startswith("claim,paper,measured,verdict")
    assert (out / "torques_by_weighting.png").exists()
    assert (out / "inertia_eq17" / "result.npz").exists()
    r = SimulationResult.load(out / "paper_eq17" / "result.npz")
    r2 = SimulationResult.load(out / "inertia_eq17" / "result.npz")
    np.testing.assert_allclose(r.tau, r2.tau, atol=1e-8)  # eq. 13 with uniform limits = eq. 8
    assert _codecs(out / "paper_eq17" / "result.npz") >= {"fixed+delta2"}  # rounded within the bound


def _codecs(path) -> set[str]:
    with np.load(path) as z:
        return {record["codec"] for record in json.loads(str(z["packing"])).values()}


def test_claims_markdown_escapes_pipes(tmp_path):
    """Cells like '|τ| ≤ 10 N·m' must not split the Markdown table's columns."""
    out = tmp_path / "repro"
    args = ["reproduce", "--out", str(out), "--duration", "0.05", "--no-html", "--no-plots", "--quiet"]
    assert main([*args, "--lossless"]) == 0
    assert _codecs(out / "paper_eq17" / "result.npz") == {"delta2", "xor+delta2"}  # every bit
    text = (out / "claims.md").read_text()
    head, table = text.split("\n\n| claim |", 1)
    assert head.startswith("# The paper's claims") and "Runs of 0.05 s (the paper: 20 s)" in head
    assert "mobman_pin 0." in head and "engine" in head
    for line in ("| claim |" + table).strip().splitlines():
        cells = line.replace("\\|", "").split("|")[1:-1]
        assert len(cells) == 4, line
    assert "not judged: the run is 0.05 s" in table  # claim (a) on a run cut short


def test_a_failing_compiler_is_one_warning_line_and_quiet_hides_it(tmp_path):
    env = {k: v for k, v in os.environ.items() if k != "MOBMAN_PIN_ENGINE"}
    env.update(CC="/bin/false", MOBMAN_PIN_CACHE=str(tmp_path / "cache"))
    args = [sys.executable, "-m", "mobman_pin.cli", "simulate", "--duration", "0.01", "--no-plots"]
    p = subprocess.run(
        [*args, "--out", str(tmp_path / "a")], capture_output=True, text=True, env=env, timeout=300
    )
    assert p.returncode == 0, p.stderr
    warned = [ln for ln in p.stderr.splitlines() if "warning" in ln and "new to this machine" not in ln]
    assert warned == [
        "mobman-pin simulate: warning: the C compiler failed on the generated step (/bin/false): it exited "
        "with status 1 and said nothing; running the fast engine on CasADi's VM"
    ], p.stderr  # (besides the first run's word on why it is not compiled)
    quiet = [*args, "--quiet", "--out", str(tmp_path / "b")]
    p = subprocess.run(quiet, capture_output=True, text=True, env=env, timeout=300)
    assert p.returncode == 0 and p.stderr == ""


def test_info_has_a_description():
    p = run_cli("info", "--help")
    assert "Print a robot model's summary" in p.stdout
