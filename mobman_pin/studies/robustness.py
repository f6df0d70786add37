"""The ``robustness`` study: a plant that is not the controller's model — an unknown payload, link
masses off by 20 %, encoder noise, a measurement delay, joint friction — under the paper's
controller and under the same controller with the disturbance observer
(:mod:`mobman_pin.control.observer`), on TIAGo and on the paper robot (docs/robustness.md).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..sim.presets import TIAGO_OBSERVER_BANDWIDTH, paper_scenario, tiago_scenario
from ..sim.scenario import Scenario
from ..viz.robustness_figure import ON_PATH, plot_robustness

if TYPE_CHECKING:
    import pandas as pd

__all__ = [
    "ROBUSTNESS_CASES",
    "ROBUSTNESS_CONTROLLERS",
    "ROBUSTNESS_ROBOTS",
    "plot_robustness_study",
    "robustness_case",
    "robustness_controller",
    "robustness_study",
    "robustness_summary",
]

#: The perturbations of the robustness study: label → what the plant has that the model does not
#: (``{}``: the exact model). Encoder noise: 1e-4 rad on the angles (a 16-bit encoder's step),
#: 0.01 rad/s on the rates (a filtered derivative); friction on every joint, wheels included.
ROBUSTNESS_CASES: dict[str, dict[str, float]] = {
    "exact model": {},
    "payload 0.5 kg": {"plant_payload": 0.5},
    "payload 1 kg": {"plant_payload": 1.0},
    "payload 2 kg": {"plant_payload": 2.0},
    "link masses −20 %": {"plant_mass_scale": 0.8},
    "link masses +20 %": {"plant_mass_scale": 1.2},
    "encoder noise": {"encoder_noise_q": 1e-4, "encoder_noise_dz": 1e-2},
    "delay of one period": {"measurement_delay": 1},
    "joint friction": {"plant_viscous_friction": 0.5, "plant_coulomb_friction": 0.5},
    # issue 33's "someone else's TIAGo": twice that friction, every inertia a quarter off
    "friction 1 N·m, inertias +25 %": {
        "plant_viscous_friction": 1.0,
        "plant_coulomb_friction": 1.0,
        "plant_mass_scale": 1.25,
    },
}
#: The controllers the robustness study compares: label → their settings (the paper's: none of
#: them; the others ``disturbance_observer`` and ``friction_observer``, docs/robustness.md).
ROBUSTNESS_CONTROLLERS: dict[str, dict[str, float | None]] = {
    "paper's": {"disturbance_observer": None, "friction_observer": None},
    "with observer": {"disturbance_observer": TIAGO_OBSERVER_BANDWIDTH, "friction_observer": None},
    "with friction observer": {
        "disturbance_observer": TIAGO_OBSERVER_BANDWIDTH,
        "friction_observer": TIAGO_OBSERVER_BANDWIDTH,
    },
}
#: The robustness study's runs per robot: the scenario and its default duration [s].
ROBUSTNESS_ROBOTS: dict[str, tuple[Callable[..., Scenario], float]] = {
    "tiago": (tiago_scenario, 10.0),
    "paper": (paper_scenario, 20.0),
}


def robustness_study(duration: float | None = None) -> list[Scenario]:
    """Every perturbation of :data:`ROBUSTNESS_CASES` × {the paper's controller, with the
    disturbance observer, with the friction observer} × {TIAGo (10 s), the paper robot (20 s)},
    inertia weighting under ``limits="qp"``: 60 runs. What does each controller tolerate?

    Args:
        duration: Simulated time of each run [s] (default: 10 s on TIAGo, 20 s on the paper robot).
    """
    return [
        make("inertia", limits="qp", duration=duration or default, **controller, **case)
        for make, default in ROBUSTNESS_ROBOTS.values()
        for case in ROBUSTNESS_CASES.values()
        for controller in ROBUSTNESS_CONTROLLERS.values()
    ]


def robustness_case(row: Any) -> str:
    """The :data:`ROBUSTNESS_CASES` label of a study table's row (or scenario's flat values)."""
    fields = {k for case in ROBUSTNESS_CASES.values() for k in case}
    defaults = {k: paper_scenario().get(k) for k in fields}
    for label, case in ROBUSTNESS_CASES.items():
        want = {**defaults, **case}
        if all(_same(row[k], v) for k, v in want.items()):
            return label
    return "other"


def robustness_controller(row: Any) -> str:
    """The :data:`ROBUSTNESS_CONTROLLERS` label of a study table's row."""
    for label, settings in ROBUSTNESS_CONTROLLERS.items():
        if all(_same(row.get(k), v) for k, v in settings.items()):
            return label
    return "other"


def _same(cell: Any, value: Any) -> bool:
    if value is None:
        return cell is None or (isinstance(cell, float) and math.isnan(cell)) or cell in ("", "null", "none")
    try:
        return math.isclose(float(cell), float(value), rel_tol=1e-12, abs_tol=0.0)
    except (TypeError, ValueError):
        return False


def robustness_summary(table: pd.DataFrame) -> str:
    """The study's verdicts as a Markdown table: per robot and perturbation, each controller's
    largest hand error over the last second, its peak ``|τ|/τ_lim``, and whether the hand stays
    within 5 mm of its path."""
    cases = table.apply(robustness_case, axis=1)
    controllers = table.apply(robustness_controller, axis=1)
    header = "| robot | perturbation | " + " | ".join(ROBUSTNESS_CONTROLLERS) + " |"
    lines = [header, "|" + "---|" * (2 + len(ROBUSTNESS_CONTROLLERS))]
    for robot in dict.fromkeys(table["robot"]):
        for case in ROBUSTNESS_CASES:
            cells = []
            for label in ROBUSTNESS_CONTROLLERS:
                rows = table[(table["robot"] == robot) & (cases == case) & (controllers == label)]
                cells.append(_cell(rows))
            lines.append(f"| {robot} | {case} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _cell(rows: Any) -> str:
    if not len(rows):
        return "—"
    r = rows.iloc[0]
    if r["status"] != "ok":
        return f"did not finish ({r['error_type']})"
    err = float(r["ee_max_error_last_1s"])
    verdict = "tolerates" if err < ON_PATH else "off its path"
    return f"{err * 1e3:.3g} mm, {float(r['max_torque_ratio']):.3f} — {verdict}"


def plot_robustness_study(table: pd.DataFrame, out: Path, title: str) -> None:
    """``robustness.png`` and ``robustness.md`` (:func:`robustness_summary`) in ``out``."""
    from ..files import atomic_write

    plot_robustness(
        table,
        list(ROBUSTNESS_CASES),
        robustness_case,
        list(ROBUSTNESS_CONTROLLERS),
        robustness_controller,
        out / "robustness.png",
        title,
    )
    text = robustness_summary(table)
    atomic_write(out / "robustness.md", lambda tmp: Path(tmp).write_text(text, encoding="utf-8"))
