"""mobman_pin: dynamics and control of nonholonomic mobile manipulators on Pinocchio."""

from .constraints import DiffDriveGeometry
from .errors import ConfigError, InfeasibleError, InputError, MobmanError, ModelError, SimulationError
from .robot import Dynamics, MobileManipulator, UnconstrainedDynamics
from .robots import load_paper_robot, load_tiago, paper_urdf_path

__version__ = "0.1.0"

__all__ = [
    "ConfigError",
    "DiffDriveGeometry",
    "Dynamics",
    "InfeasibleError",
    "InputError",
    "MobileManipulator",
    "MobmanError",
    "ModelError",
    "SimulationError",
    "UnconstrainedDynamics",
    "load_paper_robot",
    "load_tiago",
    "paper_urdf_path",
]
