"""The runs of the reproduction (:mod:`mobman_pin.studies.reproduce`): each a label and its
scenario — the paper's Sec. 4 for every weighting, control law and limit mechanism, TIAGo's 3D
runs, the runs on real ground and TIAGo Pro's sideways runs."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from ..control.redundancy import WEIGHTINGS
from ..sim.presets import paper_scenario, tiago_pro_scenario, tiago_scenario
from ..sim.scenario import Scenario
from ..sim.world_scenarios import paper_obstacle_scenario, tiago_table_scenario

__all__ = [
    "ANIMATED_TIAGO_RUNS",
    "GROUND_RUNS",
    "TIAGO_PRO_RUNS",
    "TIAGO_TARGETS",
    "WORLD_RUNS",
    "Run",
    "default_runs",
    "mujoco_available",
    "run_folder",
]


@dataclass(frozen=True)
class Run:
    """One run of the reproduction: a label and its scenario."""

    label: str
    scenario: Scenario


#: TIAGo's hand targets that the joint ranges and self-collision limits must hold against:
#: label → overrides of tiago_scenario (section "Every limit" of docs/reproduction.md).
TIAGO_TARGETS: dict[str, dict] = {
    "out_of_reach": {"ee_amplitude": 2.0},  # ±2 m sideways: the arm cannot follow
    "inside_torso": {"ee_x0": 0.05, "ee_y0": 0.0},  # the hand asked into the torso
}

#: The TIAGo runs that get an animation (18 MB each with the meshes).
ANIMATED_TIAGO_RUNS = ("tiago/inertia", "tiago_pro/inertia/qp", "world/tiago_table")

#: The runs in a world (docs/world.md): label → its scenario's maker and overrides.
WORLD_RUNS: dict[str, tuple] = {
    "world/tiago_table": (tiago_table_scenario, {}),
    "world/tiago_table_mujoco": (tiago_table_scenario, {"plant": "mujoco"}),
    "world/paper_pillar": (paper_obstacle_scenario, {}),
}

#: TIAGo Pro's sideways runs (docs/tiago_pro.md): label → overrides of ``tiago_pro_scenario("inertia")``.
TIAGO_PRO_RUNS: dict[str, dict] = {
    "tiago_pro/inertia/qp": {"limits": "qp"},
    "tiago_pro/inertia/qp+traction0.1": {"limits": "qp", "traction_limit": 0.1},
    "tiago_pro/inertia/qp/mujoco": {"limits": "qp", "plant": "mujoco"},
}

#: The runs of the section "On real ground": label → overrides of the inertia/eq17 scenario.
GROUND_RUNS: dict[str, dict] = {
    "ground/ideal-qp-traction0.8": {"limits": "qp", "traction_limit": 0.8},
    "ground/mujoco-mu100": {"plant": "mujoco", "ground_friction": 100.0},
    "ground/mujoco-mu1": {"plant": "mujoco", "ground_friction": 1.0},
    "ground/mujoco-mu1-qp": {"plant": "mujoco", "ground_friction": 1.0, "limits": "qp"},
    "ground/mujoco-mu1-qp-traction0.8": {
        "plant": "mujoco",
        "ground_friction": 1.0,
        "limits": "qp",
        "traction_limit": 0.8,
    },
    # finite-width tyres that scrub, on the paper's bare wheels (0.0002 kg·m²): a wheel that
    # leaves the ground for a millisecond spins up, and the traction limit relaxes
    "ground/mujoco-mu1-qp-traction0.8-cylinder": {
        "plant": "mujoco",
        "ground_friction": 1.0,
        "limits": "qp",
        "traction_limit": 0.8,
        "mujoco_tyre": "cylinder",
    },
    # the same wheels with their drive's inertia in both models (about a 26:1 gearbox on a
    # 1.34e-5 kg·m² rotor: 1.34e-5 × 26² ≈ 0.009): docs/reproduction.md, "Every limit"
    "ground/mujoco-mu1-qp-traction0.8-cylinder-drive": {
        "plant": "mujoco",
        "ground_friction": 1.0,
        "limits": "qp",
        "traction_limit": 0.8,
        "mujoco_tyre": "cylinder",
        "wheel_armature": 0.01,
    },
}


def mujoco_available() -> bool:
    """Whether the MuJoCo plant can run here (the ``mujoco`` extra is installed)."""
    import importlib.util

    return importlib.util.find_spec("mujoco") is not None


def default_runs(
    duration: float | None = None,
    limits: Sequence[str] = ("scale", "qp"),
    ground: bool = True,
    tiago: bool = True,
    tiago_pro: bool = True,
    world: bool = True,
) -> list[Run]:
    """The runs of the reproduction: each weighting with eq. 17 and with the acceleration-resolved
    law, then the hard-limit mechanisms with the acceleration-resolved law, then (``tiago``)
    TIAGo's 3D scenario for each weighting without and with ``qp`` limits
    (:func:`~mobman_pin.sim.presets.tiago_scenario`), then (``ground``) the runs "on real ground"
    (:data:`GROUND_RUNS`; the MuJoCo ones only where MuJoCo is installed), then (``tiago_pro``)
    TIAGo Pro driving sideways (:data:`TIAGO_PRO_RUNS`), then (``world``) the runs among
    obstacles (:data:`WORLD_RUNS`)."""
    over = {} if duration is None else {"duration": duration}
    runs = [Run(f"{w}/eq17", paper_scenario(w, control_law="eq17", **over)) for w in WEIGHTINGS]
    runs += [
        Run(f"{w}/acceleration", paper_scenario(w, control_law="acceleration", **over)) for w in WEIGHTINGS
    ]
    for mech in limits:
        for w in ("inertia", "torque"):
            runs.append(
                Run(
                    f"{w}/acceleration/{mech}",
                    paper_scenario(w, control_law="acceleration", limits=mech, **over),
                )
            )
    if tiago:
        for w in WEIGHTINGS:
            runs.append(Run(f"tiago/{w}", tiago_scenario(w, **over)))
            runs.append(Run(f"tiago/{w}/qp", tiago_scenario(w, limits="qp", **over)))
        for label, kw in TIAGO_TARGETS.items():
            runs.append(
                Run(f"tiago/inertia/qp/{label}", tiago_scenario("inertia", limits="qp", **kw, **over))
            )
    if ground:
        has_mujoco = mujoco_available()
        for label, kw in GROUND_RUNS.items():
            if kw.get("plant") != "mujoco" or has_mujoco:
                runs.append(Run(label, paper_scenario("inertia", **kw, **over)))
    if tiago_pro:
        for label, kw in TIAGO_PRO_RUNS.items():
            if kw.get("plant") != "mujoco" or mujoco_available():
                runs.append(Run(label, tiago_pro_scenario("inertia", **kw, **over)))
    if world:
        for label, (make, kw) in WORLD_RUNS.items():
            if kw.get("plant") != "mujoco" or mujoco_available():
                runs.append(Run(label, make("inertia", **kw, **over)))
    return runs


def run_folder(label: str) -> str:
    """The folder of a run: its label with ``/`` as ``_`` (``inertia/eq17`` → ``inertia_eq17``)."""
    return label.replace("/", "_").replace(" ", "_")
