"""Drop tests: the ball's coefficient of restitution measured in the plant, as a lab would.

The ball is dropped onto a level surface (the floor, or the plate held at the home pose by the
joint controller) with a chosen impact speed. The coefficient of restitution is the ratio of the
relative normal speeds of ball and surface at the instants the contact begins and ends: taken at
the last timestep before the ball touches and the first after it leaves, and extrapolated over
the remaining gap under gravity (without that, the up to one step of free fall on either side
biases the ratio low by up to 0.6 % at 2 m/s). The plate is not rigidly fixed:
the impact pushes it down a little, so the ball's *absolute* rebound off the held plate is lower
than c_r; `DropTrialResult.apparent` reports that one too (from the rebound apex, as a
rebound-height test would). Air drag is switched off for the test.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from ballcatch.config import ScenarioConfig, replace
from ballcatch.sim.tracking import ControlLoop
from ballcatch.sim.world import World

Surface = Literal["floor", "plate"]

_GAP = 0.02  # m, height of the ball's lowest point above the surface at release


@dataclass(frozen=True)
class DropTrialResult:
    """Outcome of one drop test.

    Attributes:
        restitution: relative normal speed after / before the contact.
        apparent: absolute rebound speed (from the apex height) / impact speed.
        contact_time: duration of the contact, s.
    """

    restitution: float
    apparent: float
    contact_time: float


def measure_restitution(
    cfg: ScenarioConfig, surface: Surface, impact_speed: float
) -> DropTrialResult:
    """Drop the ball on ``surface`` (``"floor"`` or ``"plate"``) at ``impact_speed`` (m/s)."""
    if impact_speed <= np.sqrt(2 * cfg.world.gravity * _GAP):
        raise ValueError(
            f"impact_speed: must exceed {np.sqrt(2 * cfg.world.gravity * _GAP):.2f} m/s"
        )
    cfg = replace(cfg, world=replace(cfg.world, drag=False))
    world = World(cfg, np.random.default_rng(0))
    g, radius = cfg.world.gravity, cfg.ball.radius
    loop = None  # the arm holding the plate (none for the floor)
    if surface == "plate":
        p_plate, _ = world.robot.fk(world.robot.home)
        x, y, z_surface = p_plate
        loop = ControlLoop.holding(world, cfg, world.robot.home)
    elif surface == "floor":
        x, y, z_surface = 0.5, 2.0, 0.0
    else:
        raise ValueError(f"surface: expected 'floor' or 'plate', got {surface!r}")

    def relative_normal_state() -> tuple[float, float]:
        """Gap between ball and surface (m) and their relative normal velocity (m/s)."""
        ball = world.truth_ball()
        contact_point = ball.position - [0.0, 0.0, radius]
        if loop:
            surface_velocity = world.truth_plate_point_velocity(contact_point)
            surface_height = world.truth_plate_pose()[0][2]
        else:
            surface_velocity, surface_height = np.zeros(3), z_surface
        return contact_point[2] - surface_height, float((ball.velocity - surface_velocity)[2])

    def speed_at_touch(gap: float, v: float) -> float:
        """Relative normal speed extrapolated to the instant of touching (m/s). Before the
        contact the ball still falls ``gap`` and speeds up; after it, it has risen ``gap`` and
        slowed down; both take about gap / |v| s under gravity."""
        return abs(v) + g * gap / abs(v)

    z_touch = z_surface + radius
    v_release = np.sqrt(impact_speed**2 - 2 * g * _GAP)
    world.reset(ball_position=[x, y, z_touch + _GAP], ball_velocity=[0.0, 0.0, -v_release])
    before = after = t_start = t_end = None
    z_apex = -np.inf
    for _ in range(int(3.0 / world.timestep)):
        state = relative_normal_state()
        if loop:
            loop.step()
        else:
            world.step(np.zeros(world.robot.n_joints))
        touching = surface in world.truth_ball_contacts()
        if touching and t_start is None:
            before, t_start = state, world.time
        elif not touching and t_start is not None and t_end is None:
            after, t_end = relative_normal_state(), world.time
        ball = world.truth_ball()
        if t_end is not None:
            if ball.velocity[2] < 0.0:
                apparent = np.sqrt(2 * g * max(z_apex - z_touch, 0.0)) / impact_speed
                return DropTrialResult(
                    restitution=speed_at_touch(*after) / speed_at_touch(*before),
                    apparent=float(apparent),
                    contact_time=t_end - t_start,
                )
            z_apex = max(z_apex, ball.position[2])
    raise RuntimeError(f"drop test on the {surface}: no rebound apex within 3 s")
