"""Contact parameters that give the ball a prescribed coefficient of restitution.

MuJoCo has no restitution coefficient: a contact behaves as a spring-damper in constraint space.
With the direct ("negative") form ``solref = (-stiffness, -damping)`` and a constant impedance
``solimp = (d, d, ...)``, the normal penetration x obeys, while the contact pushes,

    x'' = -stiffness x - damping x'        (independent of the masses involved)

a linear oscillator whose restitution does not depend on the impact speed. For a damping ratio
zeta the velocity ratio over one half period is ``exp(-zeta pi / sqrt(1 - zeta^2))``, but the
contact releases slightly before the spring is back at rest (the force is unilateral: it reaches
zero while the oscillator still moves outwards) and the integrator adds its own small bias. So we
solve for the damping ratio with the same clamped oscillator integrated as MuJoCo integrates it
(semi-implicit Euler at the world's timestep, averaged over where within a step the impact
falls), with scipy's root finder, instead of trusting the closed form.
``tests/sim/test_physics.py`` checks the result with MuJoCo drop tests (`ballcatch.sim.drop_trial`).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

#: Constant impedance of the ball's contacts (MuJoCo's dmin = dmax).
IMPEDANCE = 0.99
#: Impact phases within one timestep averaged over by the calibration.
_PHASES = 16


@dataclass(frozen=True)
class ContactParameters:
    """MuJoCo ``solref``/``solimp`` of a contact with the ball.

    Attributes:
        solref: (-stiffness 1/s^2, -damping 1/s), MuJoCo's direct form.
        solimp: (dmin, dmax, width, midpoint, power).
        restitution: the coefficient of restitution it was calibrated for.
    """

    solref: tuple[float, float]
    solimp: tuple[float, float, float, float, float]
    restitution: float


def clamped_oscillator_restitution(
    stiffness: float, damping: float, timestep: float, impact_speed: float = 4.0, phase: float = 0.0
) -> float:
    """Restitution of the unilateral spring-damper, integrated as MuJoCo's Euler step does it.

    Semi-implicit in the velocity: v += dt * a(x, v); x += dt * v, with the contact force clamped
    at zero (no pulling) and active while the penetration is positive. ``phase`` in [0, 1) is the
    fraction of a step by which the first penetrating step overshoots the surface.
    """
    x, v = -phase * impact_speed * timestep, -impact_speed  # x: separation (< 0 = penetration)
    for _ in range(100_000):
        if x < 0.0:
            a = max(-stiffness * x - damping * v, 0.0)
        else:
            a = 0.0
        v_new = v + timestep * a
        x += timestep * v_new
        v = v_new
        if x >= 0.0 and v > 0.0:
            return v / impact_speed
    raise RuntimeError("contact did not release; stiffness/damping out of range")


@functools.lru_cache(maxsize=64)
def restitution_contact(
    restitution: float, timestep: float, contact_time: float
) -> ContactParameters:
    """Contact parameters for a coefficient of restitution in (0, 1) at a given timestep (s).

    The natural frequency is chosen so that the contact lasts about ``contact_time`` (s); it
    needs ``contact_time >= 8 * timestep`` to be resolved. Where within a step the impact falls
    still spreads the restitution a little: about +-1 % with 24 steps per contact (12 ms at
    0.5 ms), +-2.2 % with 12 (the reason the plant steps at 2 kHz by default).
    """
    if not 0.0 < restitution < 1.0:
        raise ValueError(f"restitution: must be in (0, 1), got {restitution}")
    if contact_time < 8.0 * timestep:
        raise ValueError(
            f"contact_time {contact_time} s is too short for timestep {timestep} s "
            "(need >= 8 steps)"
        )
    omega = math.pi / contact_time
    stiffness = omega**2

    phases = (np.arange(_PHASES) + 0.5) / _PHASES

    def excess(zeta: float) -> float:
        damping = 2.0 * zeta * omega
        mean = np.mean(
            [clamped_oscillator_restitution(stiffness, damping, timestep, phase=p) for p in phases]
        )
        return float(mean) - restitution

    zeta = brentq(excess, 1e-6, 0.95, xtol=1e-10)
    return ContactParameters(
        solref=(-stiffness, -2.0 * zeta * omega),
        solimp=(IMPEDANCE, IMPEDANCE, 0.001, 0.5, 2.0),
        restitution=restitution,
    )
