"""Ball physics shared by the plant and the controller's models: drag constant and inertia.

Both sides use the *configured* ball; the plant applies it, the estimators assume it.
"""

from __future__ import annotations

import math

from ballcatch.config import BallConfig, WorldConfig


def drag_constant(ball: BallConfig, world: WorldConfig) -> float:
    """k of the quadratic drag acceleration a = -k |v| v, 1/m (0 when drag is off):
    k = rho C_d A / (2 m) with A = pi r^2."""
    if not world.drag:
        return 0.0
    area = math.pi * ball.radius**2
    return 0.5 * world.air_density * ball.drag_coefficient * area / ball.mass


def inertia_factor(hollow: bool) -> float:
    """c of the moment of inertia c m r^2 about a diameter: 2/3 thin shell, 2/5 solid."""
    return 2.0 / 3.0 if hollow else 2.0 / 5.0


def ball_inertia(ball: BallConfig) -> float:
    """Moment of inertia about a diameter, kg m^2: thin shell 2/3 m r^2, solid 2/5 m r^2."""
    return inertia_factor(ball.hollow) * ball.mass * ball.radius**2
