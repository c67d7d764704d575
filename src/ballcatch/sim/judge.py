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

Settle time (`settle_time`, ``details.settle_time_s``, s): the ball is *settled* from t_s on
when at every row from t_s to the end it lies on the plate, its plate-frame position
(``ball_px``, ``ball_py``) is within ``settle_radius`` (2 cm) of its position in the last row
and its relative speed is below ``settle_speed`` (0.01 m/s), and the episode goes on for at
least ``hold`` (0.5 s) after t_s. settle_time_s = t_s - t_contact, where t_contact starts the
final uninterrupted run of rows in which the ball lies on the plate (the contact that held);
None if it never settles.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ballcatch.robot.kinematics import Array
from ballcatch.sim.episode_log import EpisodeLog

OUTCOMES = ("caught", "dropped", "bounced_off", "missed", "no_catch", "sim_error")


@dataclass(frozen=True)
class Outcome:
    """The verdict: ``name`` (one of `OUTCOMES`), safety counts and details for the result."""

    name: str
    safety: dict
    details: dict


def judge(
    log: EpisodeLog | Array,
    joint_limits: Array,
    declined: bool,
    settle_window: float = 0.5,
    rest_speed: float = 0.05,
    sustained_contact: float = 0.1,
    limit_margin: float = 0.02,
    lie_gap: float = 0.005,
    plate_radius: float = 0.17,
) -> Outcome:
    """Judge one episode from its log (`EpisodeLog`, or its rows); ``joint_limits``
    (n_joints, 2) rad for the joint-limit approach count."""
    log = EpisodeLog.of(log)
    t = log.t
    ball = log.ball_position
    touching = log.ball_on_plate
    lies = lies_on_plate(log, lie_gap, plate_radius)
    relative = log.relative_speed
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
    q = log.q
    low, high = joint_limits[:, 0], joint_limits[:, 1]
    margin = limit_margin * (high - low)
    near = ((q < low + margin) | (q > high - margin)).any(axis=1)
    saturated = log.saturated_joints > 0
    details = {
        "first_plate_contact": float(t[np.argmax(touching)]) if touching.any() else None,
        "longest_on_plate_s": longest,
        "final_ball_position": ball[-1].tolist(),
        "final_relative_speed": float(relative[-1]),
        "ball_on_floor_at_end": bool(log.ball_on_floor[-1]),
        "settle_time_s": settle_time(log, lie_gap=lie_gap, plate_radius=plate_radius),
    }
    safety = {
        "torque_saturation_periods": int(saturated.sum()),
        "joint_limit_approach_periods": int(near.sum()),
    }
    return Outcome(name, safety, details)


def lies_on_plate(
    log: EpisodeLog | Array, lie_gap: float = 0.005, plate_radius: float = 0.17
) -> Array:
    """Per row of ``log``: the ball's centre at most ``lie_gap`` (m) above r_b over the plate
    surface (and at most 2 cm below), within ``plate_radius`` (m) of its axis."""
    log = EpisodeLog.of(log)
    gap, offset = log.ball_gap, log.ball_offset
    return (gap <= lie_gap) & (gap >= -0.02) & (offset <= plate_radius)


def settle_time(
    log: EpisodeLog | Array,
    settle_radius: float = 0.02,
    settle_speed: float = 0.01,
    hold: float = 0.5,
    lie_gap: float = 0.005,
    plate_radius: float = 0.17,
) -> float | None:
    """t_s - t_contact (s, to 1 us) of the module docstring's definition, or None if the ball
    is not settled for ``hold`` (s) at the end of ``log``; ``settle_radius`` m, ``settle_speed``
    m/s."""
    log = EpisodeLog.of(log)
    if len(log) == 0:
        return None
    relative = log.relative_speed
    last = EpisodeLog(log.data[-1:], log.n_joints)  # not settled at the end: no need to look back
    if not lies_on_plate(last, lie_gap, plate_radius)[0] or relative[-1] >= settle_speed:
        return None
    lies = lies_on_plate(log, lie_gap, plate_radius)
    p = log.ball_on_plate_xy
    near = np.linalg.norm(p - p[-1], axis=1) <= settle_radius
    slow = relative < settle_speed
    t = log.t
    s = _final_run_start(lies & near & slow)
    if t[-1] - t[s] < hold - 1e-9:
        return None
    return round(float(t[s] - t[_final_run_start(lies)]), 6)


def _final_run_start(flags: Array) -> int:
    """Index of the first row of the run of True that ends the array (its last row True)."""
    false = np.flatnonzero(~flags)
    return int(false[-1]) + 1 if false.size else 0


def _longest_run(flags: Array) -> int:
    """Length of the longest run of True in a boolean array."""
    best = run = 0
    for flag in flags:
        run = run + 1 if flag else 0
        best = max(best, run)
    return best
