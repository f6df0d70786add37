"""The studies layer: parameter sweeps on any executor, the built-in studies, the reproduction."""

from .builtin import STUDIES, Study, payload_study, run_study, speed_study, study_named, torque_limits_study
from .executors import local_executor
from .metrics import METRIC_COLUMNS, constraint_drift, result_metrics
from .sweeps import RunOutcome, run_id, run_scenario, scenario_columns, sweep

__all__ = [
    "METRIC_COLUMNS",
    "STUDIES",
    "RunOutcome",
    "Study",
    "constraint_drift",
    "local_executor",
    "payload_study",
    "result_metrics",
    "run_id",
    "run_scenario",
    "run_study",
    "scenario_columns",
    "speed_study",
    "study_named",
    "sweep",
    "torque_limits_study",
]
