"""Seeded throws in the paper's geometry (a first version; the evaluation issue extends it).

A person about 3 m in front of the robot, between it and the cameras, throws the basketball
towards the robot: release 2.3-2.6 m in front of the robot base (y), 1.2-1.6 m high, aimed at a
point of the catch region (x 0.4-0.6 m, y -0.2-0.4 m, z 0.7-1.2 m) reached after 0.6-0.9 s of
drag-free flight. With drag in the plant the ball falls a few centimetres short of its aim,
as a real throw does.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ballcatch.robot.kinematics import Array

RELEASE_LOW, RELEASE_HIGH = np.array([0.35, 2.3, 1.2]), np.array([0.65, 2.6, 1.6])
AIM_LOW, AIM_HIGH = np.array([0.4, -0.2, 0.7]), np.array([0.6, 0.4, 1.2])
FLIGHT_TIME = (0.6, 0.9)


@dataclass(frozen=True)
class Throw:
    """Release state in the world frame: position (3,) m, velocity (3,) m/s."""

    position: Array
    velocity: Array


def paper_throws(n: int, rng: np.random.Generator, gravity: float = 9.81) -> list[Throw]:
    """``n`` throws drawn from the paper-like distribution."""
    g = np.array([0.0, 0.0, -gravity])
    throws = []
    for _ in range(n):
        release = rng.uniform(RELEASE_LOW, RELEASE_HIGH)
        aim = rng.uniform(AIM_LOW, AIM_HIGH)
        T = rng.uniform(*FLIGHT_TIME)
        velocity = (aim - release - 0.5 * g * T**2) / T
        throws.append(Throw(position=release, velocity=velocity))
    return throws
