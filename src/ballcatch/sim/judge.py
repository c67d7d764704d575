"""The outcome judge: the only reader of ground truth besides the evaluation.

From the episode log (true ball and plate states, contacts, one row per control period):

* ``no_catch``: the planner declined (the robot stayed where it was);
* ``caught``: during the last ``settle_window`` (0.5 s) of the episode the ball lies on the
  plate and moves relative to it at less than ``rest_speed`` (0.05 m/s) throughout. "Lies on"
  is geometric: its centre at most ``lie_gap`` (5 mm) above r_b over the plate surface and
  within the plate's radius of its axis; MuJoCo's contact list flickers while a stiff,
  restitution-calibrated ball rests on a plate that the controller keeps moving;
* ``missed``: the ball never touched the plate;
* ``dropped``: it lay on the plate for at least ``sustained_contact`` (0.1 s) at some time but
  is not caught at the end (a touch of the plate is a contact in MuJoCo's list);
* ``bounced_off``: it touched the plate only briefly and is not caught.

Safety events are counted in every episode: control periods with a saturated joint torque, and
with a joint within ``limit_margin`` (2 %) of its range from a limit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ballcatch.robot.kinematics import Array

OUTCOMES = ("caught", "dropped", "bounced_off", "missed", "no_catch")


@dataclass(frozen=True)
class Outcome:
    """The verdict: ``name`` (one of `OUTCOMES`), safety counts and details for the result."""

    name: str
    safety: dict
    details: dict


def judge(
    log: Array,
    joint_limits: Array,
    declined: bool,
    settle_window: float = 0.5,
    rest_speed: float = 0.05,
    sustained_contact: float = 0.1,
    limit_margin: float = 0.02,
    lie_gap: float = 0.005,
    plate_radius: float = 0.17,
) -> Outcome:
    """Judge one episode from its log (columns: `ballcatch.sim.episode.LOG_COLUMNS`);
    ``joint_limits`` (6, 2) rad for the joint-limit approach count."""
    from ballcatch.sim.episode import LOG_COLUMNS

    col = {name: i for i, name in enumerate(LOG_COLUMNS)}
    t = log[:, col["t"]]
    ball = log[:, col["ball_x"] : col["ball_z"] + 1]
    touching = log[:, col["ball_on_plate"]] > 0.5
    lies = (log[:, col["ball_gap"]] <= lie_gap) & (log[:, col["ball_offset"]] <= plate_radius)
    lies &= log[:, col["ball_gap"]] >= -0.02  # not fallen through or below the plate
    relative = log[:, col["relative_speed"]]
    end = t[-1]
    window = t >= end - settle_window
    caught = bool(lies[window].all() and (relative[window] < rest_speed).all())
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 1.0
    longest = _longest_run(lies) * dt
    touched = bool(touching.any() or lies.any())
    if declined:
        name = "no_catch"
    elif caught:
        name = "caught"
    elif not touched:
        name = "missed"
    elif longest >= sustained_contact:
        name = "dropped"
    else:
        name = "bounced_off"
    q = log[:, col["q1"] : col["q6"] + 1]
    low, high = joint_limits[:, 0], joint_limits[:, 1]
    margin = limit_margin * (high - low)
    near = ((q < low + margin) | (q > high - margin)).any(axis=1)
    saturated = log[:, col["saturated_joints"]] > 0
    details = {
        "first_plate_contact": float(t[np.argmax(touching)]) if touching.any() else None,
        "longest_on_plate_s": longest,
        "final_ball_position": ball[-1].tolist(),
        "final_relative_speed": float(relative[-1]),
        "ball_on_floor_at_end": bool(log[-1, col["ball_on_floor"]] > 0.5),
    }
    safety = {
        "torque_saturation_periods": int(saturated.sum()),
        "joint_limit_approach_periods": int(near.sum()),
    }
    return Outcome(name, safety, details)


def _longest_run(flags: Array) -> int:
    """Length of the longest run of True in a boolean array."""
    best = run = 0
    for flag in flags:
        run = run + 1 if flag else 0
        best = max(best, run)
    return best
