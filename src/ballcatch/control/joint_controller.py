"""The paper's motion control: computed-torque feed-forward plus decentralized PD, at 1 kHz.

    tau = ID_model(q_d, qd_d, qdd_d) + f_c tanh(qd_d / eps) + Kp (q_d - q) + Kd (qd_d - qd),

saturated at the limits. The feed-forward is the inverse dynamics of the controller's own
(mismatched) model along the desired trajectory, plus the dry friction f_c of its joints (the
model's ``frictionloss``; ``[controller] friction_compensation``); the PD part is one
independent loop per joint, with gains from the joint's own inertia at the home pose and a
chosen bandwidth. The controller reads only `RobotSensors`.

Without the friction term the PD loop leaves the small motions of balancing a dead zone of a few
mrad (f_c / K_p), and the ball on the plate in a limit cycle of 0.5-1 cm/s, which is what
decides its settle time (docs/catching.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ballcatch import kernels
from ballcatch.config import ControllerConfig
from ballcatch.control.trajectory import JointTrajectory, check_joint_limits
from ballcatch.robot import DynamicsModel, Robot
from ballcatch.robot.kinematics import Array
from ballcatch.sensors import RobotSensors


@dataclass(frozen=True)
class PDGains:
    """Per-joint gains: kp (n_joints,) N m/rad, kd (n_joints,) N m s/rad."""

    kp: Array
    kd: Array

    @classmethod
    def from_bandwidth(
        cls, inertia: Array, natural_frequency: float, damping_ratio: float
    ) -> PDGains:
        """Gains that give each joint, seen as a lone inertia B_ii, the error dynamics
        e'' + 2 zeta omega e' + omega^2 e = 0.

        Args:
            inertia: (n_joints,) joint inertias B_ii, kg m^2 (diagonal of the mass matrix).
            natural_frequency: omega, rad/s.
            damping_ratio: zeta.
        """
        inertia = np.asarray(inertia, dtype=float)
        return cls(
            kp=inertia * natural_frequency**2, kd=inertia * 2.0 * damping_ratio * natural_frequency
        )


@dataclass(frozen=True)
class ControlOutput:
    """One control step: the torques sent (n_joints,) N m, which joints were saturated
    (n_joints,), and the torques the control law asked for before saturation (n_joints,) N m
    (None: not known)."""

    tau: Array
    saturated: Array
    demanded: Array | None = None


class JointController:
    """Computed-torque feed-forward + decentralized PD tracking a `JointTrajectory`.

    Args:
        robot: limits (torques, joint ranges, speeds).
        dynamics: the controller's own model (mismatched from the plant).
        cfg: bandwidth, damping and whether to use the feed-forward.
    """

    def __init__(self, robot: Robot, dynamics: DynamicsModel, cfg: ControllerConfig) -> None:
        self.robot = robot
        self.dynamics = dynamics
        self.cfg = cfg
        self.gains = PDGains.from_bandwidth(
            np.diag(dynamics.mass_matrix(robot.home)), cfg.natural_frequency, cfg.damping_ratio
        )
        self.trajectory = JointTrajectory.hold(robot.home)
        self.friction = (
            dynamics.model.dof_frictionloss[: robot.n_joints].copy()
            if cfg.friction_compensation
            else None
        )
        self.saturation_count = np.zeros(robot.n_joints, dtype=np.int64)
        self._torque_range = -robot.torque_limits, robot.torque_limits.copy()
        self._shape = (robot.n_joints,)
        # the gains, friction and limits as rows for the compiled control law (both terms
        # on: the default), else None: the numpy form
        self._compiled = None
        if cfg.feedforward and self.friction is not None:
            rows = (self.gains.kp, self.gains.kd, self.friction, *self._torque_range)
            self._compiled = np.array(rows, dtype=float)

    def set_trajectory(self, trajectory: JointTrajectory, q_now: Array | None = None) -> None:
        """Track ``trajectory`` from now on; refuse it before anything moves if it leaves the
        joint ranges or speed limits anywhere (`TrajectoryLimitError`), does not end at rest,
        or (given the sensed joint angles ``q_now``) does not start where the robot is
        (`TrajectoryStartError`)."""
        check_joint_limits(trajectory, self.robot, dt=1.0 / self.cfg.rate_hz, q_now=q_now)
        self.trajectory = trajectory

    def update(self, sensors: RobotSensors) -> ControlOutput:
        """Torques for the current sensor reading, tracking the set trajectory."""
        return self.torque(sensors, *self.trajectory.evaluate(sensors.t))

    def torque(self, sensors: RobotSensors, q_d: Array, qd_d: Array, qdd_d: Array) -> ControlOutput:
        """Torques that track the desired state (q_d, qd_d, qdd_d), each (n_joints,), from the
        sensor reading: the control law of the module docstring, saturated at the limits
        (`torque_reference`'s numbers; with the feed-forward and the friction term on float
        vectors, computed by `kernels.computed_torque`)."""
        q, qd = sensors.q, sensors.qd
        if self._compiled is None or not _dense(self._shape, q_d, qd_d, qdd_d, q, qd):
            return self.torque_reference(sensors, q_d, qd_d, qdd_d)
        feedforward = self.dynamics.inverse_dynamics_view(q_d, qd_d, qdd_d)
        smooth = np.tanh(qd_d / self.cfg.friction_smoothing)
        tau, sent, saturated = kernels.computed_torque(self._compiled, q_d, qd_d, q, qd,
                                                       feedforward, smooth,
                                                       self.saturation_count)  # fmt: skip
        return ControlOutput(tau=sent, saturated=saturated, demanded=tau)

    def torque_reference(
        self, sensors: RobotSensors, q_d: Array, qd_d: Array, qdd_d: Array
    ) -> ControlOutput:
        """`torque` in numpy: the reference the compiled form is held to."""
        tau = self.gains.kp * (q_d - sensors.q) + self.gains.kd * (qd_d - sensors.qd)
        if self.cfg.feedforward:
            tau += self.dynamics.inverse_dynamics(q_d, qd_d, qdd_d)
        if self.friction is not None:
            tau += self.friction * np.tanh(qd_d / self.cfg.friction_smoothing)
        low, high = self._torque_range
        sent = np.minimum(np.maximum(tau, low), high)  # np.clip costs more for so few values
        saturated = sent != tau
        self.saturation_count += saturated
        return ControlOutput(tau=sent, saturated=saturated, demanded=tau)


def _dense(shape: tuple[int, ...], *vectors) -> bool:
    """Whether every one of ``vectors`` is a float64 ndarray of ``shape`` (what the compiled
    control law takes)."""
    for v in vectors:
        if type(v) is not np.ndarray or v.shape != shape:
            return False
        if v.dtype is not _FLOAT and v.dtype != _FLOAT:  # (a float64 dtype need not be numpy's own)
            return False
    return True


_FLOAT = np.dtype(np.float64)
