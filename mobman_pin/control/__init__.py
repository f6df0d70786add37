"""The control layer (paper Sec. 3): redundancy resolution, control laws, fuzzy task control,
backstepping, hard torque limits, reference trajectories, and the controller assembled from them.

Nothing here imports the simulation, studies, visualization or CLI layers: a controller is built
from parts (:mod:`~mobman_pin.control.parts`), not from a scenario.
"""

from .backstepping import BacksteppingController, BacksteppingGains, PlatformCommand
from .controller import Controller, ControlOutput
from .fuzzy import FuzzyController, FuzzyScaling, FuzzyTaskController
from .limits import (
    Fallback,
    Limiter,
    LimiterInput,
    LimitMechanism,
    LimitResult,
    QPLimiter,
    QPSolver,
    ScaleLimiter,
    make_limiter,
)
from .parts import Law, PlatformController, Reference, TaskController
from .redundancy import WEIGHTINGS, Resolution, Weighting, resolve
from .task_space import CONTROL_LAWS, ControlLaw, LawStep, LawTerms, PrioritizedLaw
from .trajectory import PaperTrajectory, PlatformReference, TaskReference

__all__ = [
    "CONTROL_LAWS",
    "WEIGHTINGS",
    "BacksteppingController",
    "BacksteppingGains",
    "ControlLaw",
    "ControlOutput",
    "Controller",
    "Fallback",
    "FuzzyController",
    "FuzzyScaling",
    "FuzzyTaskController",
    "Law",
    "LawStep",
    "LawTerms",
    "LimitMechanism",
    "LimitResult",
    "Limiter",
    "LimiterInput",
    "PaperTrajectory",
    "PlatformCommand",
    "PlatformController",
    "PlatformReference",
    "PrioritizedLaw",
    "QPLimiter",
    "QPSolver",
    "Reference",
    "Resolution",
    "ScaleLimiter",
    "TaskController",
    "TaskReference",
    "Weighting",
    "make_limiter",
    "resolve",
]
