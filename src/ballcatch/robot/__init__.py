"""Robot models (Menagerie-style folders), the Kinematics protocol and its solvers, and the
controller's dynamics."""

from ballcatch.robot.dynamics import DynamicsModel, Mismatch
from ballcatch.robot.kinematics import ArmGeometry
from ballcatch.robot.model import (
    FT_SITE,
    JOINT_NAMES,
    MODELS_DIR,
    TOOL_SITE,
    Robot,
    known_robots,
    load_robot,
    robot_from_config,
)
from ballcatch.robot.solver import Kinematics

__all__ = [
    "FT_SITE",
    "JOINT_NAMES",
    "MODELS_DIR",
    "TOOL_SITE",
    "ArmGeometry",
    "DynamicsModel",
    "Kinematics",
    "Mismatch",
    "Robot",
    "known_robots",
    "load_robot",
    "robot_from_config",
]
