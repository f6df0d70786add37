"""mobman_pin: dynamics and control of nonholonomic mobile manipulators on Pinocchio.

Model (paper Sec. 2): :class:`MobileManipulator`, :func:`load_paper_robot`, :func:`load_tiago`.
Control (Sec. 3): :mod:`mobman_pin.redundancy`, :mod:`mobman_pin.control`.
Simulation (Sec. 4): :func:`paper_scenario`, :func:`simulate`, :class:`SimulationResult`.
Parameter studies: :func:`sweep`.
"""

from .constraints import DiffDriveGeometry
from .errors import ConfigError, InfeasibleError, InputError, MobmanError, ModelError, SimulationError
from .redundancy import WEIGHTINGS, Weighting
from .robot import Dynamics, DynamicsRates, MobileManipulator, UnconstrainedDynamics
from .robots import load_paper_robot, load_tiago, paper_urdf_path
from .scenario import Scenario, paper_scenario
from .simulation import SimulationResult, simulate
from .sweep import sweep  # the function (public contract); the module stays importable as mobman_pin.sweep

__version__ = "0.1.0"

__all__ = [
    "WEIGHTINGS",
    "ConfigError",
    "DiffDriveGeometry",
    "Dynamics",
    "DynamicsRates",
    "InfeasibleError",
    "InputError",
    "MobileManipulator",
    "MobmanError",
    "ModelError",
    "Scenario",
    "SimulationError",
    "SimulationResult",
    "UnconstrainedDynamics",
    "Weighting",
    "load_paper_robot",
    "load_tiago",
    "paper_scenario",
    "paper_urdf_path",
    "simulate",
    "sweep",
]
