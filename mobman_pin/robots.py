"""Ready-made robots: the paper's mobile manipulator and TIAGo from example-robot-data."""

from __future__ import annotations

import importlib.metadata
import importlib.resources
from pathlib import Path

from .errors import ModelError
from .robot import MobileManipulator

__all__ = ["example_robot_data_share", "load_paper_robot", "load_tiago", "paper_urdf_path"]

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
    p = Path(__file__).resolve().parent.parent / "urdf" / "mobile_manipulator.urdf"
    if p.is_file():
        return p
    raise ModelError("the paper's URDF (mobile_manipulator.urdf) is not installed with mobman_pin")


def load_paper_robot(*, load_geometry: bool = True) -> MobileManipulator:
    """The paper's robot (Table 2): differential drive, 2-link planar arm, h = 4.

    ``q = [x, y, φ, θ_R, θ_L, θ_1, θ_2]``, ``ż = [θ̇_R, θ̇_L, θ̇_1, θ̇_2]``; r = 0.0508 m,
    b = 0.182 m; effort limits 10 N·m. The modelling choices are in ``docs/model.md``.
    """
    return MobileManipulator.from_urdf(
        paper_urdf_path(),
        right_wheel="right_wheel_joint",
        left_wheel="left_wheel_joint",
        arm_joints=("arm_joint_1", "arm_joint_2"),
        ee_frame="ee",
        load_geometry=load_geometry,
        name="paper mobile manipulator",
    )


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
    return MobileManipulator.from_urdf(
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
