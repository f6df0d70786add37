"""Nothing a user types ends in a traceback: every bad value, file or interruption a tester tried
gives the package's typed error (one line, exit code 2 on the command line), before any folder is
created or any work is done; a killed sweep leaves no process behind."""

from __future__ import annotations

import io
import os
import signal
import subprocess
import sys
import time
import uuid
import zipfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import mobman_pin as mp
from mobman_pin import ConfigError, InputError, MobmanError, ModelError, SimulationError, SimulationResult
from mobman_pin.cli import main
from mobman_pin.sim.result_codec import unpack
from mobman_pin.sim.scenario import FLAT_FIELDS, Scenario

from _helpers import run_main

CLI = [sys.executable, "-m", "mobman_pin.cli"]


def _cli(*args: str, timeout: float = 120, env=None) -> subprocess.CompletedProcess:
    return subprocess.run([*CLI, *args], capture_output=True, text=True, timeout=timeout, env=env)


# ----------------------------------------------------------------------------- the command line
@pytest.mark.parametrize(
    "args, words",
    [
        (["--set", "payload=abc"], "payload must be a finite number ≥ 0 [kg], got 'abc'"),
        (["--set", "arm_damping=abc"], "arm_damping must be a finite number ≥ 0 [1/s], got 'abc'"),
        (["--set", "initial_pose=abc"], "initial_pose must be 3 finite numbers"),
        (["--set", "initial_pose=3"], "initial_pose must be 3 finite numbers"),
        (["--set", "initial_arm=ab"], "initial_arm must be a sequence of finite angles"),
        (["--set", "initial_arm=(1.0, 2.0, 3.0)"], "initial_arm must have 2 angles"),
        (["--set", "jbar_dot=maybe"], "jbar_dot must be a boolean (true/false, yes/no, 1/0), got 'maybe'"),
        (["--set", "weighting=mass"], "use --weighting instead"),
        (["--set", "k9=1"], "unknown scenario option(s) ['k9']"),
        (["--set", "nonsense"], "--set takes NAME=VALUE"),
        (["--dt", "1e-9"], "needs 2e+10 control steps"),
        (["--dt", "0.6", "--duration", "1"], "must be a whole number of control periods"),
        (["--duration", "nan"], "duration must be a positive finite number"),
        (["--tau-limit", "-1"], "tau_limits must be a positive finite number"),
        (["--robot", "tiago", "--tau-limit", "1", "2"], "tau_limits must be one number or 9"),
    ],
)
@pytest.mark.quick
def test_simulate_refuses_bad_values_in_one_line(tmp_path, args, words):
    out = tmp_path / "never"
    code, stderr = run_main("simulate", "--out", str(out), "--quiet", *args)
    assert code == 2, stderr
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("mobman-pin simulate: error: "), stderr
    assert words in lines[0]
    assert not out.exists(), "a refused run must not create its output folder"


@pytest.mark.quick
def test_jbar_dot_booleans_are_parsed(tmp_path):
    for text, value in (("no", False), ("yes", True), ("0", False), ("true", True), ("False", False)):
        assert mp.paper_scenario(jbar_dot=text).control.jbar_dot is value
    code = main(["simulate", "--out", str(tmp_path), "--duration", "0.002", "--quiet", "--no-plots",
                 "--set", "jbar_dot=no"])  # fmt: skip
    assert code == 0 and SimulationResult.load(tmp_path / "result.npz").scenario.control.jbar_dot is False


def test_sweep_refuses_a_bad_scheduler_address(tmp_path):
    p = _cli("sweep", "speed", "--out", str(tmp_path / "s"), "--scheduler", "notaurl", "--quiet")
    assert p.returncode == 2 and "Traceback" not in p.stderr
    assert "scheduler must be an address such as tcp://127.0.0.1:8786, got 'notaurl'" in p.stderr
    assert not (tmp_path / "s").exists()


def test_a_failed_run_leaves_no_folder(tmp_path):
    out = tmp_path / "diverged"
    code = main(
        [
            "simulate",
            "--out",
            str(out),
            "--dt",
            "0.05",
            "--duration",
            "5",
            "--set",
            "K_pv=1000",
            "--set",
            "K_pw=1000",
            "--quiet",
        ]
    )  # fmt: skip (diverges: 50 ms control period, stiff gains)
    assert code == 2 and not out.exists()


def test_a_reused_folder_holds_only_the_last_runs_files(tmp_path):
    out = tmp_path / "d"
    assert main(["simulate", "--out", str(out), "--duration", "0.2", "--html", "--csv", "--quiet"]) == 0
    first = {p.name for p in out.iterdir()}
    assert {"result.npz", "result.csv", "animation.html", "paths.png", "torques.png"} <= first
    (out / "notes.txt").write_text("mine")  # a file the package did not write is never touched
    assert main(["simulate", "--out", str(out), "--duration", "0.1", "--no-plots", "--quiet"]) == 0
    assert {p.name for p in out.iterdir()} == {"result.npz", "mobman-run.json", "notes.txt"}
    assert SimulationResult.load(out / "result.npz").scenario.duration == 0.1


# ----------------------------------------------------------------------------- the API
@pytest.mark.parametrize(
    "make, error, words",
    [
        (lambda: mp.paper_scenario(payload=None), ConfigError, "payload"),
        (lambda: mp.paper_scenario(arm_damping=None), ConfigError, "arm_damping"),
        (lambda: mp.paper_scenario(duration=1, dt=0.6), ConfigError, "whole number of control periods"),
        (lambda: mp.paper_scenario(dt=1e-9), ConfigError, "control steps"),
        (lambda: mp.paper_scenario(jbar_dot="no?"), ConfigError, "jbar_dot must be a boolean"),
        (lambda: mp.paper_scenario(limits=["qp"]), ConfigError, "unknown limits"),
        (lambda: mp.paper_scenario(weighting=3), ConfigError, "unknown weighting 3"),
        (lambda: mp.paper_scenario(fuzzy_resolution=2.5), ConfigError, "fuzzy_resolution"),
        (lambda: mp.paper_scenario(k1=True), ConfigError, "k1"),
        (lambda: Scenario.from_json("{x"), ConfigError, "cannot be parsed"),
        (lambda: Scenario.from_json("[1, 2]"), ConfigError, "must be an object"),
        (lambda: mp.load_paper_robot().with_payload("1"), ModelError, "payload mass"),
        (lambda: mp.simulate("inertia"), ConfigError, "takes a Scenario"),
        (lambda: mp.build_controller(mp.paper_scenario(), robot="paper"), ConfigError, "MobileManipulator"),
    ],
)
def test_api_refuses_bad_values_with_typed_errors(make, error, words):
    with pytest.raises(error, match=words.replace("(", r"\(").replace(")", r"\)")):
        make()


def test_numpy_scalars_are_numbers():
    for lim in (np.int64(10), np.float32(10.0), np.float64(10.0)):
        s = mp.paper_scenario(tau_limits=lim, duration=0.01)
        assert s.limits.tau_limits == 10.0 and isinstance(s.limits.tau_limits, float)
        np.testing.assert_array_equal(mp.torque_limits(s), [10.0] * 4)
    assert mp.paper_scenario(payload=np.float32(1.5), fuzzy_resolution=np.int64(25)).robot.payload == 1.5


def test_robot_dynamics_refuses_complex_bool_and_overflowing_inputs(paper_robot):
    q, dz = np.zeros(7), np.zeros(4)
    with pytest.raises(InputError, match="dtype complex128"):
        paper_robot.dynamics(q.astype(complex), dz)
    with pytest.raises(InputError, match="dtype bool"):
        paper_robot.dynamics(q, np.zeros(4, dtype=bool))
    with pytest.raises(InputError, match="real numbers, got str"):
        paper_robot.dynamics("q", dz)
    with pytest.raises(InputError, match="overflow"):
        paper_robot.dynamics(q, np.full(4, 1e200))


def test_a_planar_urdf_with_add_planar_root_is_refused():
    with pytest.raises(ModelError, match="already has a planar root joint"):
        mp.MobileManipulator.from_urdf(
            mp.paper_urdf_path(), right_wheel="right_wheel_joint", left_wheel="left_wheel_joint",
            ee_frame="ee", add_planar_root=True,
        )  # fmt: skip


def test_huge_torque_limits_do_not_overflow_the_weighting():
    """L² of 1e300 N·m would be inf; the weighting is scale-free, so the result is the same as for 1e3."""
    a = mp.simulate(mp.paper_scenario("torque", tau_limits=1e300, duration=0.2))
    b = mp.simulate(mp.paper_scenario("torque", tau_limits=1e3, duration=0.2))
    np.testing.assert_allclose(a.tau, b.tau, rtol=1e-9, atol=1e-9)


# ----------------------------------------------------------------------------- result files
@pytest.fixture(scope="module")
def saved(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("result") / "r.npz"
    mp.simulate(mp.paper_scenario(duration=0.02)).save(path)
    return path


def _rewrite(src: Path, dst: Path, change) -> Path:
    """Copy an .npz with its arrays changed by ``change(dict) -> dict``."""
    with np.load(src) as z:
        arrays = unpack({k: z[k] for k in z.files})  # written back as plain arrays (format 2's layout)
    np.savez(dst, **change(arrays))
    return dst


@pytest.mark.parametrize(
    "damage, words",
    [
        (lambda b: b[: len(b) // 2], "not a readable mobman_pin result"),
        (lambda b: b"", "not a readable mobman_pin result"),
        (lambda b: b[:200] + bytes([b[200] ^ 0xFF]) + b[201:], "not a readable mobman_pin result"),
        (lambda b: os.urandom(len(b)), "not a readable mobman_pin result"),
        (lambda b: b"PK\x03\x04" + b"\x00" * 100, "not a readable mobman_pin result"),
    ],
)
def test_damaged_files_are_refused(saved, tmp_path, damage, words):
    bad = tmp_path / "bad.npz"
    bad.write_bytes(damage(saved.read_bytes()))
    with pytest.raises(InputError, match=words) as err:
        SimulationResult.load(bad)
    assert str(bad) in str(err.value)


@pytest.mark.parametrize(
    "change, words",
    [
        (lambda a: {**a, "q": a["q"][:10]}, "q has shape (10, 7), expected (21, 7)"),
        (lambda a: {k: v for k, v in a.items() if k != "tau"}, "missing ['tau']"),
        (lambda a: {**a, "tau": a["tau"].astype(str)}, "tau has dtype"),
        (lambda a: {**a, "scenario": np.array("{x")}, "invalid scenario"),
        (lambda a: {**a, "scenario": np.array(mp.paper_scenario(duration=1.0).to_json())}, "holds 21 steps"),
        (lambda a: {**a, "ee": a["ee"] * np.nan}, "ee holds non-finite values"),
        (lambda a: {**a, "t": a["t"] * 2}, "t is not i·dt"),
        (lambda a: {**a, "tau_limits": -a["tau_limits"]}, "tau_limits must be positive"),
    ],
)
def test_inconsistent_files_are_refused(saved, tmp_path, change, words):
    bad = _rewrite(saved, tmp_path / "bad.npz", change)
    with pytest.raises(InputError, match=words.replace("(", r"\(").replace(")", r"\)").replace("[", r"\[")):
        SimulationResult.load(bad)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_mutated_result_files_load_or_are_refused(saved, tmp_path, data):
    raw = bytearray(saved.read_bytes())
    kind = data.draw(st.sampled_from(["flip", "truncate", "append", "splice"]))
    if kind == "flip":
        for i in data.draw(st.lists(st.integers(0, len(raw) - 1), min_size=1, max_size=8)):
            raw[i] ^= data.draw(st.integers(1, 255))
    elif kind == "truncate":
        raw = raw[: data.draw(st.integers(0, len(raw) - 1))]
    elif kind == "append":
        raw += data.draw(st.binary(min_size=1, max_size=64))
    else:
        i = data.draw(st.integers(0, len(raw) - 1))
        raw[i:i] = data.draw(st.binary(min_size=1, max_size=64))
    path = tmp_path / "m.npz"
    path.write_bytes(bytes(raw))
    try:
        r = SimulationResult.load(path)
    except MobmanError:
        return
    assert r.q.shape[0] == r.t.shape[0] == r.scenario.n_steps + 1  # what loads is consistent


# ----------------------------------------------------------------------------- --set, every field
_VALUES = st.one_of(
    st.sampled_from(["abc", "None", "True", "no", "()", "(1.0, 2.0)", "(0.0, 0.0, 1.0)", "[]", "{}", "'x'",
                     "nan", "inf", "-inf", "1e300", "-1", "0", "1e-300", "(1, 'a')", "((1,),)", "inertia",
                     "qp", "none", "clip", "proxsuite", "ideal", "mujoco", "tiago", "planar_chain"]),
    st.integers(-3, 40).map(str),
    st.floats(-1e3, 1e3, allow_nan=False).map(repr),
)  # fmt: skip
_OWN_OPTIONS = ("robot", "weighting", "control_law", "limits", "duration", "dt", "tau_limits")
_SETTABLE = [n for n in FLAT_FIELDS if n not in _OWN_OPTIONS]


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(name=st.sampled_from(_SETTABLE), value=_VALUES)
def test_set_any_field_to_anything_succeeds_or_says_why(tmp_path, name, value):
    out = tmp_path / "run"
    err = io.StringIO()
    stdout, stderr = sys.stdout, sys.stderr
    sys.stdout, sys.stderr = io.StringIO(), err
    try:
        code = main(["simulate", "--out", str(out), "--duration", "0.003", "--quiet", "--no-plots",
                     "--set", f"{name}={value}"])  # fmt: skip
    finally:
        sys.stdout, sys.stderr = stdout, stderr
    assert code in (0, 2)
    if code == 2:
        lines = err.getvalue().strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("mobman-pin simulate: error: ")


# ----------------------------------------------------------------------------- a killed sweep
def _tagged(tag: str) -> list[int]:
    """Processes whose environment carries ``MOBMAN_TEST_TAG=tag``."""
    found = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            env = (d / "environ").read_bytes()
            stat = (d / "stat").read_text()
        except OSError:
            continue
        if f"MOBMAN_TEST_TAG={tag}".encode() in env.split(b"\0") and ") Z" not in stat:
            found.append(int(d.name))
    return found


@pytest.mark.skipif(not Path("/proc/self/environ").exists(), reason="needs Linux /proc")
def test_a_killed_sweep_leaves_no_process_behind(tmp_path):
    tag = uuid.uuid4().hex
    env = {**os.environ, "MOBMAN_TEST_TAG": tag}
    args = [
        *CLI,
        "sweep",
        "speed",
        "--out",
        str(tmp_path / "s"),
        "--duration",
        "5",
        "--workers",
        "2",
        "--quiet",
    ]
    parent = subprocess.Popen(args, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 60
        while len(set(_tagged(tag)) - {parent.pid}) < 3 and time.monotonic() < deadline:  # server + workers
            time.sleep(0.2)
        started = set(_tagged(tag)) - {parent.pid}
        assert len(started) >= 3, f"the sweep did not start its workers: {started}"
        os.kill(parent.pid, signal.SIGKILL)
        parent.wait(10)
        deadline = time.monotonic() + 10
        while _tagged(tag) and time.monotonic() < deadline:
            time.sleep(0.2)
        left = _tagged(tag)
        assert not left, f"processes left 10 s after the parent was killed: {left}"
    finally:
        for pid in _tagged(tag):
            os.kill(pid, signal.SIGKILL)
        if parent.poll() is None:
            parent.kill()


def test_zip_module_is_the_container():  # the .npz container is a zip: the loader's first check
    buf = io.BytesIO()
    np.savez(buf, a=np.zeros(1))
    assert zipfile.is_zipfile(io.BytesIO(buf.getvalue()))


# ----------------------------------------------------------------------------- found in review
def test_every_registered_robot_loads_and_runs():
    from mobman_pin.model.registry import robot_names

    for name in robot_names():
        r = mp.simulate(mp.paper_scenario(robot=name, duration=0.01))
        assert r.robot_source.name == name and np.isfinite(r.q).all()


def test_a_registered_robot_starts_from_its_own_default_arm_and_is_recorded_by_name():
    from mobman_pin.model.registry import _REGISTRY

    try:
        mp.register_robot(
            "paper_test_heavy",
            lambda load_geometry=False: mp.load_paper_robot(load_geometry=load_geometry).with_payload(1.0),
            default_arm=(0.5, -1.0),
        )
        run = mp.simulate(mp.paper_scenario(robot="paper_test_heavy", duration=0.01))
        np.testing.assert_array_equal(run.q[0, 5:], [0.5, -1.0])
        assert run.robot_source.name == "paper_test_heavy"
        with pytest.raises(ConfigError, match="registered already; pass replace=True"):
            mp.register_robot("paper_test_heavy", mp.load_paper_robot, default_arm=(0.0, 0.0))
        mp.register_robot("paper_test_none", lambda **kw: None, default_arm=(0.0, 0.0))
        with pytest.raises(ConfigError, match="returned NoneType, not a MobileManipulator"):
            mp.simulate(mp.paper_scenario(robot="paper_test_none", duration=0.01))
    finally:
        _REGISTRY.pop("paper_test_heavy", None)
        _REGISTRY.pop("paper_test_none", None)


@pytest.mark.parametrize("part", ["law", "task_controller", "platform_controller", "reference", "limiter"])
def test_build_controller_refuses_a_part_without_its_protocol(part):
    sc = mp.paper_scenario(duration=0.01)
    bad = object() if part == "limiter" else None
    with pytest.raises(ConfigError, match=f"{part} must implement"):
        mp.build_controller(sc, **{part: bad})


def test_more_values_found_in_review():
    with pytest.raises(ConfigError, match=r"sweep\(\) takes an iterable of Scenario objects; for one"):
        mp.sweep(mp.paper_scenario(duration=0.01))
    with pytest.raises(ConfigError, match="can move its end effector in 2 of them"):
        mp.build_controller(mp.paper_scenario(ee_z0=0.7))
    with pytest.raises(ConfigError, match="need ee_z0"):
        mp.paper_scenario(ee_z_amplitude=0.1)
    with pytest.raises(ConfigError, match="rotation vector of 3 numbers"):
        mp.paper_scenario(ee_z0=0.7, ee_orientation="yes")
    with pytest.raises(ConfigError, match="orientation must be a boolean"):
        mp.tiago_scenario(orientation="maybe")
    with pytest.raises(ConfigError, match="on the command line --limits qp"):
        mp.paper_scenario(traction_limit=0.5)


def test_a_text_file_is_not_a_result(tmp_path):
    text = tmp_path / "notes.txt"
    text.write_text("not a result\n")
    with pytest.raises(InputError, match=r"not an \.npz archive of arrays") as err:
        SimulationResult.load(text)
    assert "pickle" not in str(err.value)


def test_an_output_path_that_is_a_file_is_refused(tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    p = _cli("simulate", "--out", str(f), "--duration", "0.01", "--quiet")
    assert p.returncode == 2 and "it is a file, not a folder" in p.stderr


# ----------------------------------------------------------------------------- parts returning wrong things
class _ArrayLimiter:
    def limit(self, step):
        return step.tau  # the torque alone, not (tau, active)


class _ShortPlant:
    """A plant whose state() has the wrong shape."""

    def reset(self, q, dz):
        self.q, self.dz = np.asarray(q), np.asarray(dz)

    def step(self, tau, dt):
        pass

    def state(self):
        return self.q[:5], self.dz


@pytest.mark.quick
@pytest.mark.parametrize("engine", ["reference", "vm"])
def test_a_part_that_returns_the_wrong_thing_is_named(engine):
    sc = mp.paper_scenario(duration=0.01)
    ctrl = mp.build_controller(sc, limiter=_ArrayLimiter())
    with pytest.raises(
        ConfigError, match=r"^limiter _ArrayLimiter\.limit\(step\) must return \(tau, active\)"
    ):
        mp.simulate(sc, controller=ctrl, engine=engine)
    with pytest.raises(
        ConfigError, match=r"^plant _ShortPlant\.state\(\) must return \(q, dz\) of shapes \(7,\)"
    ):
        mp.simulate(sc, plant=_ShortPlant(), engine=engine)


@pytest.mark.quick
@pytest.mark.parametrize("executor", [1, "pool", object()])
def test_sweep_refuses_what_is_not_an_executor(executor):
    with pytest.raises(ConfigError, match=r"^executor must be a concurrent\.futures\.Executor"):
        mp.sweep([mp.paper_scenario(duration=0.01)], executor=executor)


# ----------------------------------------------------------------------------- inertias a body cannot have
_LINK = """<link name="{name}"><inertial><origin xyz="0 0 0"/><mass value="{m}"/>
<inertia ixx="{ixx}" ixy="0" ixz="0" iyy="{iyy}" iyz="0" izz="{izz}"/></inertial></link>"""


def _urdf_with(tmp_path, link: str) -> Path:
    from mobman_pin.model.robots import paper_urdf_path

    text = paper_urdf_path().read_text(encoding="utf-8")
    path = tmp_path / "robot.urdf"
    path.write_text(text.replace("</robot>", link + "\n</robot>"), encoding="utf-8")
    return path


@pytest.mark.quick
@pytest.mark.parametrize(
    "m, moments, words",
    [
        (-1.0, (1e-3, 1e-3, 1e-3), "link 'bad' has mass -1 kg; a link's mass must be > 0"),
        (0.0, (1e-3, 1e-3, 1e-3), "has mass 0 kg"),
        (1.0, (-0.1, 0.2, 0.2), "negative principal moment"),
        (1.0, (0.01, 0.01, 0.5), "break the triangle inequality"),
        (float("nan"), (1e-3, 1e-3, 1e-3), "non-finite mass or inertia"),
    ],
)
def test_a_urdf_with_an_impossible_inertia_is_refused(tmp_path, m, moments, words):
    link = _LINK.format(name="bad", m=m, ixx=moments[0], iyy=moments[1], izz=moments[2])
    with pytest.raises(ModelError, match=r"robot\.urdf") as err:
        mp.load_paper_robot().__class__.from_urdf(
            _urdf_with(tmp_path, link), right_wheel="right_wheel_joint", left_wheel="left_wheel_joint",
            ee_frame="ee", add_planar_root=False,
        )  # fmt: skip
    assert words in str(err.value) and "\n" not in str(err.value)


@pytest.mark.quick
def test_point_masses_and_massless_frames_load(tmp_path):
    """A point mass (zero inertia) and a massless frame are physical limits, and real URDFs
    (TIAGo's) have them: they load."""
    from mobman_pin.model.urdf import check_inertias

    check_inertias(_urdf_with(tmp_path, _LINK.format(name="tip", m=0.1, ixx=0, iyy=0, izz=0)))
    check_inertias(_urdf_with(tmp_path, _LINK.format(name="frame", m=0.0, ixx=0, iyy=0, izz=0)))
    # the triangle inequality's edge: a thin rod (I₁ = 0, I₂ = I₃)
    check_inertias(_urdf_with(tmp_path, _LINK.format(name="rod", m=1.0, ixx=0, iyy=0.1, izz=0.1)))


def test_a_malformed_urdf_prints_nothing_but_the_error(tmp_path):
    """urdfdom's C++ messages on a malformed file go into the error, not onto standard error."""
    bad = tmp_path / "bad.urdf"
    bad.write_text(
        '<robot name="x"><link name="a"/><joint name="j" type="revolute"><parent link="a"/></joint></robot>'
    )
    code = (
        "import mobman_pin as mp\n"
        f"mp.MobileManipulator.from_urdf({str(bad)!r}, right_wheel='r', left_wheel='l', ee_frame='e')\n"
    )
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    last = p.stderr.strip().splitlines()
    assert p.returncode == 1 and last[-1].startswith("mobman_pin.errors.ModelError: cannot parse URDF")
    assert not any(line.startswith(("Error:", "         at line")) for line in last), p.stderr


# ----------------------------------------------------------------------------- result files of other versions
@pytest.mark.quick
def test_a_result_of_a_newer_format_names_the_versions(tmp_path):
    from mobman_pin.sim.result import FORMAT_VERSION

    r = mp.simulate(mp.paper_scenario(duration=0.01), engine="reference")
    path = r.save(tmp_path / "r.npz")
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    assert int(arrays["format_version"]) == FORMAT_VERSION
    arrays["format_version"] = np.array(FORMAT_VERSION + 1)
    arrays["package_version"] = np.array("9.0.0")
    arrays["scenario"] = np.array(arrays["scenario"].item().replace("{", '{"new_setting": 1, ', 1))
    np.savez(tmp_path / "newer.npz", **arrays)
    with pytest.raises(InputError) as err:
        SimulationResult.load(tmp_path / "newer.npz")
    msg = str(err.value)
    assert f"is a result of format {FORMAT_VERSION + 1}, written by mobman_pin 9.0.0" in msg
    assert f"reads formats 1 to {FORMAT_VERSION}: upgrade it" in msg and "valid names" not in msg


def test_a_plant_that_cannot_step_is_one_line():
    """A plant mass out of scale (found by the field fuzzing above: plant_payload = 1e300 kg makes
    the plant's mass matrix singular in floating point): a SimulationError naming the plant,
    not numpy's LinAlgError."""
    with pytest.raises(SimulationError) as err:
        mp.simulate(mp.paper_scenario(duration=0.003, plant_payload=1e300), engine="reference")
    msg = str(err.value)
    assert msg.startswith("the plant failed at t = 0.0000 s: ") and "plant_payload" in msg and "\n" not in msg
