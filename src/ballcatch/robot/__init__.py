"""Robot models (Menagerie-style folders), analytic kinematics and the controller's dynamics."""

from ballcatch.robot.dynamics import DynamicsModel, Mismatch
from ballcatch.robot.kinematics import ArmGeometry
from ballcatch.robot.model import FT_SITE, JOINT_NAMES, MODELS_DIR, TOOL_SITE, Robot, load_robot

__all__ = [
    "FT_SITE",
    "JOINT_NAMES",
    "MODELS_DIR",
    "TOOL_SITE",
    "ArmGeometry",
    "DynamicsModel",
    "Mismatch",
    "Robot",
    "load_robot",
]
