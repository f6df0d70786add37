"""Benchmark fixtures, and the targets of the performance issue read as ratios within one run.

Run: ``pytest benchmarks --benchmark-only`` (a summary of ratios against the targets is printed
at the end). ``MOBMAN_BENCH_STRICT=1`` makes a missed target fail the run; by default the
ratios are reported, since these machines are noisy.
"""

from __future__ import annotations

import os

import numpy as np
import pytest

import mobman_pin
from mobman_pin import build_controller, initial_state, load_robot

#: (description, numerator benchmark, denominator benchmark, bound, "<=" or ">=")
TARGETS = [
    (
        "reference engine step (controller + RK4 plant) / floor (first round; the fast engine's below)",
        "test_closed_loop_step[paper]",
        "test_floor_step",
        1.2,
        "<=",
    ),
    ("scikit-fuzzy simulation / compiled fuzzy", "test_fuzzy_skfuzzy", "test_fuzzy_compiled", 1000.0, ">="),
    (
        "TIAGo step / paper robot step",
        "test_closed_loop_step[tiago]",
        "test_closed_loop_step[paper]",
        2.5,
        "<=",
    ),
    (
        "scale step (active) / unconstrained step",
        "test_limited_step[scale]",
        "test_limited_step[none]",
        1.1,
        "<=",
    ),
    ("qp step (active) / unconstrained step", "test_limited_step[qp]", "test_limited_step[none]", 2.0, "<="),
    # the fast engine (issue 12): per step against the floor, the 20 s run, a 30-run study sweep
    ("fast engine step, CasADi VM / floor", "test_engine_steps[vm-paper]", "test_floor_steps", 0.35, "<="),
    (
        "fast engine step, compiled C / floor",
        "test_engine_steps[compiled-paper]",
        "test_floor_steps",
        0.1,
        "<=",
    ),
    ("TIAGo compiled step / floor", "test_engine_steps[compiled-tiago]", "test_floor_steps", 1.0, "<="),
    (
        "20 s paper run: reference / compiled",
        "test_paper_run_20s[reference]",
        "test_paper_run_20s[compiled]",
        10.0,
        ">=",
    ),
    # the limited step compiled (issue 20): per step against the floor
    (
        "paper qp + traction, compiled loop / floor",
        "test_limited_loop_steps[paper qp traction]",
        "test_floor_steps",
        0.1,
        "<=",
    ),
    (
        "TIAGo qp, every limit + observer, compiled loop / floor",
        "test_limited_loop_steps[tiago qp every limit]",
        "test_floor_steps",
        0.3,
        "<=",
    ),
    # world collision (issue 32): 10 obstacles within the every-limit target; 50 cost little more
    (
        "TIAGo qp, every limit among 10 obstacles, compiled loop / floor",
        "test_limited_loop_steps[tiago qp 10 obstacles]",
        "test_floor_steps",
        0.3,
        "<=",
    ),
    (
        "TIAGo qp among 50 obstacles / among 10, compiled loop",
        "test_limited_loop_steps[tiago qp 50 obstacles]",
        "test_limited_loop_steps[tiago qp 10 obstacles]",
        1.5,
        "<=",
    ),
    (
        "TIAGo qp, every limit, hand inside the torso, compiled loop / floor",
        "test_limited_loop_steps[tiago qp inside the torso]",
        "test_floor_steps",
        0.3,
        "<=",
    ),
    (
        "TIAGo qp, ranges + velocities + observer, compiled loop / floor",
        "test_limited_loop_steps[tiago qp no self-collision]",
        "test_floor_steps",
        0.3,
        "<=",
    ),
    # limits of a user's own (issue 31, docs/examples/): in the compiled loop within 2x the plain qp step
    (
        "paper qp + the user's yaw-acceleration limit / paper qp, compiled loop",
        "test_user_limit_steps[paper yaw acceleration]",
        "test_user_limit_steps[paper plain]",
        2.0,
        "<=",
    ),
    (
        "TIAGo qp + the user's elbow-height limit (a second frame) / TIAGo qp, compiled loop",
        "test_user_limit_steps[tiago elbow height]",
        "test_user_limit_steps[tiago plain]",
        2.0,
        "<=",
    ),
    (
        "MuJoCo plant, paper qp + traction, compiled loop / (bare mj_step loop + unlimited compiled step)",
        "test_mujoco_loop_steps",
        "test_mujoco_floor_steps",
        3.0,
        "<=",
    ),
    (
        "30-run study sweep: reference / fast",
        "test_study_sweep_30_runs[reference]",
        "test_study_sweep_30_runs[fast]",
        10.0,
        ">=",
    ),
]

#: Absolute targets (seconds, medians): reported beside the ratios.
ABSOLUTE = [("20 s paper run, compiled [s]", "test_paper_run_20s[compiled]", 0.1)]


class StepRig:
    """A controller and a state to benchmark one closed-loop step on."""

    def __init__(self, robot_name: str, **overrides):
        overrides.setdefault("control_law", "acceleration")
        self.scenario = mobman_pin.paper_scenario(robot=robot_name, **overrides)
        self.robot = load_robot(robot_name)
        self.controller = build_controller(self.scenario, self.robot)
        q, dz = initial_state(self.scenario, self.robot)
        rng = np.random.default_rng(0)
        self.q, self.dz = q, dz + 0.2 * rng.standard_normal(dz.shape)
        self.t = 0.0


@pytest.fixture(scope="session")
def paper_robot():
    return load_robot("paper")


@pytest.fixture(scope="session")
def tiago():
    return load_robot("tiago")


@pytest.fixture(scope="session")
def rig_factory():
    return StepRig


def pytest_terminal_summary(terminalreporter, exitstatus, config):
    bs = getattr(config, "_benchmarksession", None)
    if bs is None or getattr(bs, "disabled", False) or not getattr(bs, "benchmarks", None):
        return
    med = {b.name: b.stats.median for b in bs.benchmarks if getattr(b, "stats", None)}
    tr = terminalreporter
    tr.section("mobman_pin performance targets (medians, ratios in this run)")
    missed = 0
    for what, num, den, bound, op in TARGETS:
        if num not in med or den not in med:
            tr.write_line(f"  {what}: not measured in this run")
            continue
        ratio = med[num] / med[den]
        ok = ratio <= bound if op == "<=" else ratio >= bound
        missed += not ok
        tr.write_line(
            f"  {what}: {ratio:.3g} (target {op} {bound:g}) {'met' if ok else 'MISSED'}"
            f"   [{med[num] * 1e6:.1f} µs / {med[den] * 1e6:.1f} µs]"
        )
    for what, name, bound in ABSOLUTE:
        if name in med:
            ok = med[name] <= bound
            missed += not ok
            tr.write_line(f"  {what}: {med[name]:.3g} (target <= {bound:g}) {'met' if ok else 'MISSED'}")
    if missed and os.environ.get("MOBMAN_BENCH_STRICT") == "1":
        tr.write_line(f"  {missed} target(s) missed and MOBMAN_BENCH_STRICT=1")
        config._mobman_bench_failed = True


def pytest_sessionfinish(session, exitstatus):
    if getattr(session.config, "_mobman_bench_failed", False) and exitstatus == 0:
        session.exitstatus = 1
