"""Scenarios: defaults of the paper, overrides by name, validation, pickling."""

from __future__ import annotations

import math
import pickle

import pytest

import mobman_pin
from mobman_pin import ConfigError
from mobman_pin.sim.presets import paper_scenario
from mobman_pin.sim.scenario import Scenario

pytestmark = pytest.mark.quick  # the quick tier: pytest -m quick


def test_paper_defaults():
    s = paper_scenario()
    assert s.duration == 20.0 and s.dt == 1e-3 and s.control.weighting == "inertia"
    assert s.robot.initial_pose == (0.0, 0.0, math.pi / 2)
    assert s.robot.initial_arm is None  # the registry's default: the paper's (π/4, −π/2)
    q0, dz0 = mobman_pin.initial_state(s)
    assert tuple(q0[5:]) == (math.pi / 4, -math.pi / 2) and not dz0.any()
    assert s.n_steps == 20000


def test_overrides_by_name():
    s = paper_scenario("torque", duration=5.0, dt=2e-3, tau_limits=8.0, k1=3.0, fuzzy_u_max=10.0)
    assert (s.control.weighting, s.duration, s.dt, s.limits.tau_limits, s.platform.k1, s.fuzzy.u_max) == (
        "torque",
        5.0,
        2e-3,
        8.0,
        3.0,
        10.0,
    )
    flat = ("weighting", "duration", "dt", "tau_limits", "k1", "fuzzy_u_max")
    assert [s.get(k) for k in flat] == ["torque", 5.0, 2e-3, 8.0, 3.0, 10.0]
    assert s.n_steps == 2500
    assert s.replace(duration=1.0).duration == 1.0


def test_nested_configs_are_typed_and_replaceable_whole():
    from mobman_pin.control.limits import LimitMechanism
    from mobman_pin.control.redundancy import Weighting
    from mobman_pin.sim.configs import LimitsConfig

    s = paper_scenario("paper", limits="qp", tau_limits=5)
    assert s.control.weighting is Weighting.PAPER and s.limits.mechanism is LimitMechanism.QP
    assert isinstance(s.limits.tau_limits, float)
    t = s.replace(limits=LimitsConfig("scale", (1.0, 2.0, 3.0, 4.0)))
    assert t.limits.mechanism is LimitMechanism.SCALE and t.limits.tau_limits == (1.0, 2.0, 3.0, 4.0)
    assert t.control == s.control and t.to_dict()["limits"] == "scale"
    assert list(s.to_dict()) == list(mobman_pin.sim.field_names())


def test_unknown_option_lists_valid_names():
    with pytest.raises(ConfigError, match=r"unknown scenario option\(s\) \['durration'\].*duration"):
        paper_scenario(durration=3)
    with pytest.raises(ConfigError, match="unknown scenario option"):
        paper_scenario().replace(gain=1)


@pytest.mark.parametrize(
    "kw, match",
    [
        (
            {"weighting": "mass"},
            r"unknown weighting 'mass'; valid choices: 'identity', 'inertia', 'paper', 'torque'",
        ),
        ({"control_law": "pd"}, r"unknown control_law 'pd'; valid choices: 'eq17', 'acceleration'"),
        ({"robot": "pr2"}, "unknown robot 'pr2'"),
        ({"limits": "clip"}, "unknown limits 'clip'; valid choices: None, 'qp', 'scale'"),
        ({"duration": 0.0}, "duration must be a positive"),
        ({"duration": -1.0}, "duration must be a positive"),
        ({"dt": 0.0}, "dt must be a positive"),
        ({"dt": float("nan")}, "dt must be a positive"),
        ({"dt": 2.0, "duration": 1.0}, "must not exceed duration"),
        ({"tau_limits": 0.0}, "tau_limits must be a positive"),
        ({"tau_limits": (10.0, -1.0, 10.0, 10.0)}, "tau_limits must be a positive"),
        ({"k2": -1.0}, "k2 must be a positive finite number"),
        ({"fuzzy_u_max": 0.0}, "u_max"),
        ({"plant_substeps": 0}, "plant_substeps"),
        ({"payload": -1.0}, "payload"),
        ({"initial_pose": (0.0, 0.0)}, "initial_pose"),
    ],
)
def test_invalid_values(kw, match):
    with pytest.raises(ConfigError, match=match):
        paper_scenario(**kw)


def test_config_errors_are_package_errors():
    with pytest.raises(mobman_pin.MobmanError):
        paper_scenario(dt=-1)


def test_pickle_and_json_round_trip():
    s = paper_scenario("paper", tau_limits=(10.0, 10.0, 5.0, 5.0), duration=3.0)
    assert pickle.loads(pickle.dumps(s)) == s
    assert Scenario.from_json(s.to_json()) == s
    assert hash(s) == hash(Scenario.from_json(s.to_json()))


# ---------------------------------------------------------------- one declaration per setting
def test_every_setting_is_declared_once_and_everything_is_derived_from_it():
    """The flat names, the command line's flags, the JSON and the settings table all come from the
    configs' field declarations (mobman_pin.settings): each declared field is a flat name, each
    flat name routes to its declared field, and each flag of simulate is a declared one."""
    import dataclasses

    from mobman_pin.cli import _build_parser
    from mobman_pin.sim.scenario import _GROUPS, FLAT_FIELDS, SETTINGS, settings_table

    declared = {}
    for group, config in [*_GROUPS.items(), (None, Scenario)]:
        for f in dataclasses.fields(config):
            if "setting" in f.metadata:
                declared[f.metadata["setting"].name] = (group, f.name)
    assert declared == FLAT_FIELDS and set(SETTINGS) == set(FLAT_FIELDS)
    simulate = _build_parser().commands["simulate"]
    flags = {o for a in simulate._actions for o in a.option_strings}
    assert {s.flag for s in SETTINGS.values() if s.flag} <= flags
    table = settings_table()
    assert all(f"| `{name}`" in table for name in FLAT_FIELDS)
    # every setting survives JSON, with a non-default value
    changed = {
        "robot": "tiago", "payload": 1.5, "initial_arm": (0.1,) * 7, "tau_limits": (1.0, 2.0, 3.0, 4.0),
        "limits": "qp", "traction_limit": 0.5, "ee_z0": 0.7, "ee_orientation": (0.1, 0.2, 0.3),
        "mujoco_tyre": "cylinder", "plant": "mujoco", "fuzzy_resolution": 51, "weighting": "torque",
    }  # fmt: skip
    s = Scenario().replace(**changed)
    back = Scenario.from_json(s.to_json())
    assert back == s and back.limits.tau_limits == (1.0, 2.0, 3.0, 4.0)


def test_a_setting_checks_its_value_once_and_names_itself():
    with pytest.raises(ConfigError, match=r"^mujoco_timestep must be a positive finite number \[s\], got -1"):
        mobman_pin.paper_scenario(mujoco_timestep=-1)
    with pytest.raises(
        ConfigError, match=r"^unknown mujoco_tyre 'square'; valid choices: 'sphere', 'cylinder'"
    ):
        mobman_pin.paper_scenario(mujoco_tyre="square")
    sc = mobman_pin.paper_scenario(weighting="torque", limits="none")
    assert sc.control.weighting is mobman_pin.Weighting.TORQUE and sc.limits.mechanism is None


def test_the_command_line_refuses_a_mujoco_setting_on_the_ideal_plant(tmp_path):
    from _helpers import run_main

    code, err = run_main("simulate", "--out", str(tmp_path / "o"), "--ground-friction", "0.3", "--quiet")
    assert code == 2 and "--ground-friction applies only with plant='mujoco' (add --plant mujoco)" in err
    code, err = run_main("simulate", "--out", str(tmp_path / "o"), "--set", "mujoco_tyre=cylinder", "--quiet")
    assert code == 2 and "--set mujoco_tyre applies only with plant='mujoco'" in err
    assert not (tmp_path / "o").exists()
