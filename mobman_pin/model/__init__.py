"""The model layer: a differential-drive mobile manipulator on Pinocchio (paper Sec. 2).

:class:`~mobman_pin.model.robot.MobileManipulator` (coordinates, constraints, reduced dynamics),
:mod:`~mobman_pin.model.constraints` (the generic differential-drive constraint layer),
:mod:`~mobman_pin.model.urdf` (URDF parsing and joint locking), :mod:`~mobman_pin.model.robots`
(ready-made robots) and :mod:`~mobman_pin.model.registry` (robot name → loader, default arm).
Nothing here imports the control, simulation, studies, visualization or CLI layers.
"""

from .constraints import DiffDriveGeometry
from .mount import ARMS, DiffDriveBase, MecanumBase, MountedURDF, RobotBase, mount, mounted_urdf
from .registry import RobotEntry, default_arm, load_robot, register_robot, robot_entry, robot_names
from .robot import MobileManipulator
from .robots import load_paper_robot, load_tiago, load_tiago_pro, paper_urdf_path, planar_chain_robot
from .source import RobotSource, SourceKind
from .terms import ControlTerms, Dynamics, DynamicsRates, UnconstrainedDynamics

__all__ = [
    "ARMS",
    "ControlTerms",
    "DiffDriveBase",
    "DiffDriveGeometry",
    "Dynamics",
    "DynamicsRates",
    "MecanumBase",
    "MobileManipulator",
    "MountedURDF",
    "RobotBase",
    "RobotEntry",
    "RobotSource",
    "SourceKind",
    "UnconstrainedDynamics",
    "default_arm",
    "load_paper_robot",
    "load_robot",
    "load_tiago",
    "load_tiago_pro",
    "mount",
    "mounted_urdf",
    "paper_urdf_path",
    "planar_chain_robot",
    "register_robot",
    "robot_entry",
    "robot_names",
]
