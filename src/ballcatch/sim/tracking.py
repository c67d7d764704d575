"""Closed-loop joint tracking in the plant: the controller sees only `World.sense()`."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ballcatch.config import ScenarioConfig
from ballcatch.control.joint_controller import JointController
from ballcatch.control.trajectory import JointTrajectory
from ballcatch.robot import DynamicsModel
from ballcatch.robot.kinematics import Array
from ballcatch.sim.world import World


@dataclass(frozen=True)
class TrackingLog:
    """Time series of a tracked motion: times (m,) s; q, q_desired, tau (m, n_joints)."""

    times: Array
    q: Array
    q_desired: Array
    tau: Array
    saturated_steps: Array

    @property
    def error(self) -> Array:
        """Tracking error q_desired - q, (m, n_joints), rad (true joint angles: judged, not
        sensed)."""
        return self.q_desired - self.q

    def rms_error(self) -> Array:
        """RMS tracking error per joint (n_joints,), rad."""
        return np.sqrt(np.mean(self.error**2, axis=0))

    def max_error(self) -> Array:
        """Maximum absolute tracking error per joint (n_joints,), rad."""
        return np.max(np.abs(self.error), axis=0)


#: The reference tracking test: about 1 rad on every joint (signs chosen to stay inside the
#: ranges from home), rest to rest in 0.4 s, a quintic.
REFERENCE_MOTION = np.array([1.0, -0.8, -1.0, 1.0, 1.0, 1.0])
REFERENCE_DURATION = 0.4


def reference_motion(robot, t0: float = 0.1) -> JointTrajectory:
    """The reference tracking test motion from the robot's home pose, starting at t0 (s)."""
    return JointTrajectory.rest_to_rest(
        [robot.home, robot.home + REFERENCE_MOTION], [REFERENCE_DURATION], t0=t0
    )


def control_decimation(world: World, controller: JointController) -> int:
    """Plant steps per control period (the controller rate must divide the plant rate)."""
    ratio = 1.0 / (controller.cfg.rate_hz * world.timestep)
    steps = round(ratio)
    if steps < 1 or abs(ratio - steps) > 1e-9:
        raise ValueError(
            f"controller.rate_hz {controller.cfg.rate_hz} must divide the plant rate "
            f"{1.0 / world.timestep:g} Hz"
        )
    return steps


class ControlLoop:
    """The plant stepped with the controller in the loop at the controller's own rate: the
    torques are recomputed from `World.sense()` every ``decimation`` plant steps and held in
    between (zero-order hold), as a 1 kHz controller drives a faster plant."""

    def __init__(self, world: World, controller: JointController) -> None:
        self.world, self.controller = world, controller
        self.decimation = control_decimation(world, controller)
        self._tau = np.zeros(world.robot.n_joints)
        self._count = 0
        self.last = None  # the last ControlOutput

    @classmethod
    def holding(cls, world: World, cfg: ScenarioConfig, q: Array) -> ControlLoop:
        """The loop of a joint controller (the scenario's gains, its nominal dynamics model)
        holding the arm at ``q`` (n_joints,) rad."""
        robot = world.robot
        controller = JointController(robot, DynamicsModel.from_config(robot, cfg), cfg.controller)
        controller.set_trajectory(JointTrajectory.hold(q))
        return cls(world, controller)

    def step(self) -> None:
        """Advance one plant step."""
        if self._count % self.decimation == 0:
            self.last = self.controller.update(self.world.sense())
            self._tau = self.last.tau
        self._count += 1
        self.world.step(self._tau)

    def run(self, duration: float) -> None:
        """Advance ``duration`` s."""
        for _ in range(round(duration / self.world.timestep)):
            self.step()


def track(
    world: World, controller: JointController, trajectory: JointTrajectory, duration: float
) -> TrackingLog:
    """Run the plant for ``duration`` s from its current state while the controller tracks
    ``trajectory`` (checked against the limits first); log at every control period."""
    controller.set_trajectory(trajectory)
    decimation = control_decimation(world, controller)
    n_control = round(duration * controller.cfg.rate_hz)
    times = np.empty(n_control)
    n = world.robot.n_joints
    q, q_desired, tau_log = np.empty((3, n_control, n))
    saturated = np.zeros(n, dtype=int)
    for k in range(n_control):
        sensors = world.sense()
        out = controller.update(sensors)
        times[k] = sensors.t
        q[k] = world.truth_joints()[0]
        q_desired[k] = trajectory.evaluate(sensors.t)[0]
        tau_log[k] = out.tau
        saturated += out.saturated
        for _ in range(decimation):
            world.step(out.tau)
    return TrackingLog(times, q, q_desired, tau_log, saturated)
