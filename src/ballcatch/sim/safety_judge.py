"""Safety violations judged from the ground truth (the evaluation's side of the supervisor).

`safety_violations` reads an episode's log (`ballcatch.sim.episode_log.EpisodeLog`: true
joints, the true plate pose, the torques sent) and counts the control periods in which

* ``joint_range``: a joint is beyond its range (by more than ``range_tolerance``, the plant's
  soft joint limit: MuJoCo lets a joint pushed against its stop in by a fraction of a mrad);
* ``torque``: a torque sent is beyond its limit (``torque_limits``: the robot's, or those a
  fault lowered);
* ``floor``: the plate's lowest rim point or the wrist centre is below the floor (z = 0);
* ``keep_out``: the plate centre or the wrist centre is inside the base keep-out cylinder of
  ``[safety]`` (``keep_out_radius`` about the base axis, below ``keep_out_height``).

It is a pure function of the log, the robot and the ``[safety]`` section; unlike the
`ballcatch.control.safety.SafetySupervisor` it uses no margins and the truth, not the sensors.
"""

from __future__ import annotations

import numpy as np

from ballcatch.config import SafetyConfig
from ballcatch.robot import Robot
from ballcatch.robot.kinematics import Array
from ballcatch.sim.episode_log import EpisodeLog

#: The kinds of violation `safety_violations` counts.
VIOLATIONS = ("joint_range", "torque", "floor", "keep_out")


def safety_violations(
    log: EpisodeLog | Array,
    robot: Robot,
    cfg: SafetyConfig,
    torque_limits: Array | None = None,
    range_tolerance: float = 1e-3,
) -> dict:
    """Control periods (rows of ``log``) with each kind of `VIOLATIONS`, and ``total``: the
    periods with any. ``log``: an `EpisodeLog` or its rows (one row (n,) is one period);
    ``torque_limits`` (n_joints,) N m default to the robot's; ``range_tolerance`` rad."""
    log = EpisodeLog.of(log)
    q = log.q
    tau = log.tau
    plate = log.plate_position
    normal_z = log.plate_normal[:, 2]
    limits = robot.torque_limits if torque_limits is None else np.asarray(torque_limits, float)
    low, high = robot.joint_limits[:, 0], robot.joint_limits[:, 1]
    joint_range = ((q < low - range_tolerance) | (q > high + range_tolerance)).any(axis=1)
    torque = (np.abs(tau) > limits * (1.0 + 1e-9)).any(axis=1)
    wrist = np.asarray(robot.wrist_points(q)).reshape(-1, 3)
    rim = plate[:, 2] - robot.plate_radius * np.sqrt(np.clip(1.0 - normal_z**2, 0.0, 1.0))
    floor = (rim < 0.0) | (wrist[:, 2] < 0.0)
    keep_out = np.zeros(len(log), dtype=bool)
    for points in (plate, wrist):
        keep_out |= (np.hypot(points[:, 0], points[:, 1]) < cfg.keep_out_radius) & (
            points[:, 2] < cfg.keep_out_height
        )
    counts = {
        "joint_range": int(joint_range.sum()),
        "torque": int(torque.sum()),
        "floor": int(floor.sum()),
        "keep_out": int(keep_out.sum()),
    }
    counts["total"] = int((joint_range | torque | floor | keep_out).sum())
    return counts
