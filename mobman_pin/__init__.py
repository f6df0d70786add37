"""mobman_pin: dynamics and control of nonholonomic mobile manipulators on Pinocchio.

Layers, each importing only those below it (``docs/architecture.md``):

- model (paper Sec. 2): :class:`MobileManipulator`, :func:`load_paper_robot`, :func:`load_tiago`,
  the robot registry (:func:`load_robot`, :func:`register_robot`);
- control (Sec. 3): :mod:`mobman_pin.control` — redundancy resolution, laws, fuzzy task control,
  backstepping, hard limits, and :class:`Controller` assembled from parts;
- sim (Sec. 4): :func:`paper_scenario`, :func:`build_controller`, :class:`Plant`, :func:`simulate`
  (with the fast engine, :class:`Engine`), :class:`SimulationResult`;
- studies: :func:`sweep`, the built-in studies, the reproduction; viz: HTML animations and figures;
- the ``mobman-pin`` command line.
"""

from .control import WEIGHTINGS, Controller, ControlOutput, Weighting
from .control.waypoints import Waypoints, load_waypoints
from .errors import ConfigError, InfeasibleError, InputError, MobmanError, ModelError, SimulationError
from .model import (
    ARMS,
    DiffDriveBase,
    DiffDriveGeometry,
    Dynamics,
    DynamicsRates,
    MecanumBase,
    MobileManipulator,
    RobotBase,
    RobotSource,
    UnconstrainedDynamics,
    load_paper_robot,
    load_robot,
    load_tiago,
    load_tiago_pro,
    mount,
    mounted_urdf,
    paper_urdf_path,
    planar_chain_robot,
    register_robot,
)
from .model.world import Box, Cylinder, Sphere, load_scene
from .sim import (
    ENGINES,
    Engine,
    EngineFallbackWarning,
    IdealPlant,
    Plant,
    Scenario,
    SimulationResult,
    build_controller,
    initial_state,
    paper_obstacle_scenario,
    paper_scenario,
    prepare,
    robot_scenario,
    simulate,
    tiago_pro_scenario,
    tiago_scenario,
    tiago_table_scenario,
    torque_limits,
)
from .studies import sweep
from .version import __version__ as __version__

__all__ = [
    "ARMS",
    "ENGINES",
    "WEIGHTINGS",
    "Box",
    "ConfigError",
    "ControlOutput",
    "Controller",
    "Cylinder",
    "DiffDriveBase",
    "DiffDriveGeometry",
    "Dynamics",
    "DynamicsRates",
    "Engine",
    "EngineFallbackWarning",
    "IdealPlant",
    "InfeasibleError",
    "InputError",
    "MecanumBase",
    "MobileManipulator",
    "MobmanError",
    "ModelError",
    "Plant",
    "RobotBase",
    "RobotSource",
    "Scenario",
    "SimulationError",
    "SimulationResult",
    "Sphere",
    "UnconstrainedDynamics",
    "Waypoints",
    "Weighting",
    "build_controller",
    "initial_state",
    "load_paper_robot",
    "load_robot",
    "load_scene",
    "load_tiago",
    "load_tiago_pro",
    "load_waypoints",
    "mount",
    "mounted_urdf",
    "paper_obstacle_scenario",
    "paper_scenario",
    "paper_urdf_path",
    "planar_chain_robot",
    "prepare",
    "register_robot",
    "robot_scenario",
    "simulate",
    "sweep",
    "tiago_pro_scenario",
    "tiago_scenario",
    "tiago_table_scenario",
    "torque_limits",
]
