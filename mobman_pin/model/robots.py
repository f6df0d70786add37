"""Ready-made robots: the paper's mobile manipulator, TIAGo from example-robot-data, synthetic chains.

Each loader records its :class:`~mobman_pin.model.source.RobotSource` (its registry name and
options), so results name the robot they ran on (:mod:`mobman_pin.model.registry`).
"""

from __future__ import annotations

import importlib.metadata
import importlib.resources
import math
from pathlib import Path

from ..errors import ModelError
from .robot import MobileManipulator
from .source import RobotSource

__all__ = [
    "example_robot_data_share",
    "load_paper_robot",
    "load_tiago",
    "load_tiago_pro",
    "paper_urdf_path",
    "planar_chain_robot",
]

#: Arm joints of TIAGo kept by :func:`load_tiago`; every other joint but the wheels is locked.
TIAGO_ARM_JOINTS = tuple(f"arm_{i}_joint" for i in range(1, 8))


def paper_urdf_path() -> Path:
    """Path of ``urdf/mobile_manipulator.urdf``, the paper's robot (installed with the package)."""
    try:
        p = Path(str(importlib.resources.files("mobman_pin.urdf") / "mobile_manipulator.urdf"))
        if p.is_file():
            return p
    except ModuleNotFoundError:
        pass
    p = Path(__file__).resolve().parents[2] / "urdf" / "mobile_manipulator.urdf"
    if p.is_file():
        return p
    raise ModelError("the paper's URDF (mobile_manipulator.urdf) is not installed with mobman_pin")


def load_paper_robot(*, load_geometry: bool = True) -> MobileManipulator:
    """The paper's robot (Table 2): differential drive, 2-link planar arm, h = 4.

    ``q = [x, y, φ, θ_R, θ_L, θ_1, θ_2]``, ``ż = [θ̇_R, θ̇_L, θ̇_1, θ̇_2]``; r = 0.0508 m,
    b = 0.182 m; effort limits 10 N·m. The modelling choices are in ``docs/model.md``.
    """
    robot = MobileManipulator.from_urdf(
        paper_urdf_path(),
        right_wheel="right_wheel_joint",
        left_wheel="left_wheel_joint",
        arm_joints=("arm_joint_1", "arm_joint_2"),
        ee_frame="ee",
        load_geometry=load_geometry,
        name="paper mobile manipulator",
    )
    robot.source = RobotSource.registry("paper")
    return robot


def example_robot_data_share() -> Path:
    """The ``share`` folder of example-robot-data (``package://`` paths resolve against it)."""
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError as exc:
        raise ModelError("example-robot-data is not installed (pip install example-robot-data)") from exc
    share = Path(str(dist.locate_file("cmeel.prefix/share")))
    if not (share / "example-robot-data" / "robots").is_dir():
        raise ModelError(f"example-robot-data's robots folder is not under {share}")
    return share


def load_tiago(
    *,
    ee_frame: str = "arm_tool_link",
    locked_configuration: dict[str, float] | None = None,
    load_geometry: bool = True,
) -> MobileManipulator:
    """TIAGo (PAL Robotics) from example-robot-data: planar base, 2 wheels, 7 arm joints (h = 9).

    The torso lift, the head and the hand are locked (at their neutral values, or at the
    values of ``locked_configuration``, a mapping joint name → value [m or rad]).

    Args:
        ee_frame: End-effector frame of the planar task.
        locked_configuration: Values of locked joints that differ from neutral.
        load_geometry: Also load the meshes (for animation).
    """
    share = example_robot_data_share()
    urdf = share / "example-robot-data" / "robots" / "tiago_description" / "robots" / "tiago.urdf"
    robot = MobileManipulator.from_urdf(
        urdf,
        right_wheel="wheel_right_joint",
        left_wheel="wheel_left_joint",
        arm_joints=TIAGO_ARM_JOINTS,
        ee_frame=ee_frame,
        locked_joints=dict(locked_configuration or {}),
        lock_other_joints=True,
        package_dirs=[share],
        add_planar_root=True,
        load_geometry=load_geometry,
        name="TIAGo",
    )
    options = {}
    if ee_frame != "arm_tool_link":
        options["ee_frame"] = ee_frame
    if locked_configuration:
        options["locked_configuration"] = {k: float(v) for k, v in locked_configuration.items()}
    robot.source = RobotSource.registry("tiago", options)
    return robot


#: TIAGo Pro's mecanum wheels (front/rear, left/right) → roller angle [rad]: the usual "X"
#: arrangement (front-left and rear-right rollers at +45° from the axle, the others at −45°); the
#: URDF has no rollers, this is the package's declaration.
TIAGO_PRO_WHEELS = {
    "wheel_front_left_joint": math.pi / 4,
    "wheel_front_right_joint": -math.pi / 4,
    "wheel_rear_left_joint": -math.pi / 4,
    "wheel_rear_right_joint": math.pi / 4,
}
#: Where :func:`load_tiago_pro` locks the torso lift [m] (its range is 0-0.35 m).
TIAGO_PRO_TORSO = 0.15
TIAGO_PRO_ARMS = ("right", "left")


def load_tiago_pro(
    *,
    arm: str = "right",
    ee_frame: str | None = None,
    locked_configuration: dict[str, float] | None = None,
    load_geometry: bool = True,
) -> MobileManipulator:
    """TIAGo Pro (PAL Robotics) from example-robot-data: a holonomic omni base on four mecanum
    wheels (:data:`TIAGO_PRO_WHEELS`) carrying one 7-joint arm (h = 3 + 7 = 10, 4 + 7 torques).

    The torso lift is locked at :data:`TIAGO_PRO_TORSO` (0.15 m); the other arm, the head and both
    grippers at their URDF zero, or at the values of ``locked_configuration`` (joint name → value
    [m or rad]). ``q = [x, y, φ, θ_FL, θ_FR, θ_RL, θ_RR, θ_arm_1 … θ_arm_7]``, ``ż = [v_x, v_y, ω,
    θ̇_arm_1 … θ̇_arm_7]``.

    Args:
        arm: ``"right"`` or ``"left"``: the arm that is controlled.
        ee_frame: End-effector frame (default: that arm's ``arm_<side>_tool_link``).
        locked_configuration: Values of locked joints that differ from the defaults.
        load_geometry: Also load the meshes (for animation).
    """
    if arm not in TIAGO_PRO_ARMS:
        raise ModelError(f"arm must be one of {TIAGO_PRO_ARMS}, got {arm!r}")
    share = example_robot_data_share()
    urdf = share / "example-robot-data" / "robots" / "tiago_pro_description" / "robots" / "tiago_pro.urdf"
    locked = {"torso_lift_joint": TIAGO_PRO_TORSO, **dict(locked_configuration or {})}
    robot = MobileManipulator.from_urdf(
        urdf,
        mecanum_wheels=TIAGO_PRO_WHEELS,
        arm_joints=tuple(f"arm_{arm}_{i}_joint" for i in range(1, 8)),
        ee_frame=ee_frame or f"arm_{arm}_tool_link",
        locked_joints=locked,
        lock_other_joints=True,
        package_dirs=[share],
        add_planar_root=True,
        load_geometry=load_geometry,
        name="TIAGo Pro",
    )
    options: dict = {}
    if arm != "right":
        options["arm"] = arm
    if ee_frame is not None:
        options["ee_frame"] = ee_frame
    if locked_configuration:
        options["locked_configuration"] = {k: float(v) for k, v in locked_configuration.items()}
    robot.source = RobotSource.registry("tiago_pro", options)
    return robot


def planar_chain_robot(n: int, *, link_length: float = 0.3, link_mass: float = 1.0) -> MobileManipulator:
    """A synthetic robot: the paper's platform carrying an ``n``-link planar arm (h = 2 + n).

    Built directly with Pinocchio's model API (no URDF), for scaling studies: equal links of
    ``link_length`` [m] and ``link_mass`` [kg] (slender rods), vertical revolute joints, the
    end effector at the tip of the last link, 10 N·m effort limits, and the paper URDF's ground
    contacts (wheel cylinders, a frictionless caster 0.20 m ahead of the axle).
    """
    import numpy as np
    import pinocchio as pin

    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ModelError(f"n must be a positive integer number of arm links, got {n!r}")
    r, b = 0.0508, 0.182
    model = pin.Model()
    model.name = f"planar chain n={n}"
    root = model.addJoint(0, pin.JointModelPlanar(), pin.SE3.Identity(), "platform_joint")
    chassis = pin.Inertia(17.25, np.array([0.0, 0.0, r]), np.diag([0.15, 0.2, 0.297]))
    model.appendBodyToJoint(root, chassis, pin.SE3.Identity())
    wheel_inertia = pin.Inertia(0.159, np.zeros(3), np.diag([0.159 * r * r / 4, 0.0002, 0.159 * r * r / 4]))
    for name, y in (("right_wheel_joint", -b), ("left_wheel_joint", b)):
        j = model.addJoint(root, pin.JointModelRUBY(), pin.SE3(np.eye(3), np.array([0.0, y, r])), name)
        model.appendBodyToJoint(j, wheel_inertia, pin.SE3.Identity())
    parent, placement = root, pin.SE3(np.eye(3), np.array([0.1, 0.0, r + 0.15]))
    rod = link_mass * link_length**2 / 12
    arm = []
    for k in range(1, n + 1):
        name = f"arm_joint_{k}"
        parent = model.addJoint(parent, pin.JointModelRZ(), placement, name)
        model.appendBodyToJoint(
            parent,
            pin.Inertia(link_mass, np.array([link_length / 2, 0, 0]), np.diag([1e-4, rod, rod])),
            pin.SE3.Identity(),
        )
        arm.append(name)
        placement = pin.SE3(np.eye(3), np.array([link_length, 0.0, 0.0]))
    model.addFrame(pin.Frame("ee", parent, placement, pin.FrameType.OP_FRAME))
    model.effortLimit = np.full(model.nv, 10.0)
    # Ground contacts, as in the paper's URDF: wheel cylinders and a frictionless front caster.
    import coal

    collision = pin.GeometryModel()
    for name in ("right_wheel_joint", "left_wheel_joint"):
        jid = model.getJointId(name)
        turn = pin.SE3(pin.utils.rotate("x", np.pi / 2), np.zeros(3))
        collision.addGeometryObject(pin.GeometryObject(f"{name}_tyre", jid, turn, coal.Cylinder(r, 0.025)))
    caster = pin.SE3(np.eye(3), np.array([0.20, 0.0, 0.025]))
    collision.addGeometryObject(pin.GeometryObject("caster", root, caster, coal.Sphere(0.025)))
    return MobileManipulator(
        model,
        right_wheel="right_wheel_joint",
        left_wheel="left_wheel_joint",
        ee_frame="ee",
        arm_joints=arm,
        name=model.name,
        collision_model=collision,
        source=RobotSource.registry(
            "planar_chain", {"n": n, "link_length": float(link_length), "link_mass": float(link_mass)}
        ),
    )
