"""The simulation layer: scenarios (nested configs), the composition root that turns one into a
controller, plants (the :class:`~mobman_pin.sim.plant.Plant` protocol and the ideal plant), the
closed loop and its recorded result."""

from .assembly import PARTS, build_controller, initial_state, scenario_robot, torque_limits
from .configs import ControlConfig, FuzzyConfig, LimitsConfig, PlantConfig, PlantKind, RobotConfig
from .engine import ENGINES, Engine, EngineFallbackWarning
from .plant import IdealPlant, Plant, make_plant, rk4_step
from .prepare import Preparation, prepare
from .presets import paper_scenario, tiago_pro_scenario, tiago_scenario
from .result import SimulationResult
from .robot_scenario import robot_scenario
from .scenario import FLAT_FIELDS, Scenario, field_names
from .simulate import simulate
from .world_scenarios import paper_obstacle_scenario, tiago_table_scenario

__all__ = [
    "ENGINES",
    "FLAT_FIELDS",
    "PARTS",
    "ControlConfig",
    "Engine",
    "EngineFallbackWarning",
    "FuzzyConfig",
    "IdealPlant",
    "LimitsConfig",
    "Plant",
    "PlantConfig",
    "PlantKind",
    "Preparation",
    "RobotConfig",
    "Scenario",
    "SimulationResult",
    "build_controller",
    "field_names",
    "initial_state",
    "make_plant",
    "paper_obstacle_scenario",
    "paper_scenario",
    "prepare",
    "rk4_step",
    "robot_scenario",
    "scenario_robot",
    "simulate",
    "tiago_pro_scenario",
    "tiago_scenario",
    "tiago_table_scenario",
    "torque_limits",
]
