"""A spinning ball's bounce on a plate: the tangential half of the impact (Garwin; Cross).

`ballcatch.impact.rebound_velocity` changes only the normal part of the ball's velocity, which is
exact for the planner's contacts (no slip at the contact point) and wrong for a spinning ball:
the surface of a ball turning at omega moves at omega x (-r n) where it touches the plate, so it
slips even when its centre meets the plate head on, and friction turns that slip into a kick
along the plate and a change of spin (issue 28: 0.20-0.26 m/s along the plate at 2 rev/s).

The law, for a ball of radius r and moment of inertia alpha m r^2 (alpha = 2/3 for a thin
shell such as a basketball, 2/5 solid) meeting a plate of normal n, with the relative velocity
v (ball centre minus plate point) and the ball's angular velocity omega:

* the contact point's slip velocity, in the plate: s = v_t + omega x (-r n), v_t = v - (v.n) n;
* the normal impulse J_n = m (1 + e_n) |v.n| (per unit ball mass below: 1 + e_n times the
  approach speed), as `rebound_velocity` has it;
* a tangential impulse J that turns the slip s into s+ = -e_t s, e_t the tangential
  restitution in [-1, 1] (Cross 2002, "Grip-slip behavior of a bouncing ball"), for which
  J = -m alpha (1 + e_t) / (1 + alpha) s (the slip changes by J / m (1 + 1 / alpha)):
  e_t = -1 is a frictionless plate, e_t < 0 a ball still sliding forward when it leaves, 0 a ball
  that leaves rolling, e_t > 0 the grip and elastic recoil of the ball's surface, which reverses
  the slip (real balls at low incidence, in Cross's measurements);
* unless that impulse needs more friction than there is, |J| > mu J_n: then the ball slides
  throughout the contact and J = -mu J_n s / |s| (Garwin's sliding regime).

Then v_t+ = v_t + J / m and omega+ = omega - (n x J) / (alpha m r); the spin about n does not
change. Angular momentum about the contact point is kept in both regimes (the impulses act at
that point), which the tests check. All vectors are (3,), world frame, SI units.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


@dataclass(frozen=True)
class SpinBounce:
    """A bounce's outcome: the ball's velocity relative to the plate (3,) m/s and angular
    velocity (3,) rad/s just after it, and whether the contact gripped (False: it slid)."""

    velocity: Array
    angular_velocity: Array
    gripped: bool


def slip_velocity(velocity: Array, angular_velocity: Array, normal: Array, radius: float) -> Array:
    """The ball surface's velocity where it touches the plate, along the plate (3,) m/s: the
    tangential part of ``velocity`` (the centre's, relative to the plate) plus
    ``angular_velocity`` x (-r n)."""
    n = _unit(normal)
    v = np.asarray(velocity, dtype=float)
    contact = v + np.cross(np.asarray(angular_velocity, dtype=float), -radius * n)
    return contact - (contact @ n) * n


def spin_rebound(
    velocity: Array,
    angular_velocity: Array,
    normal: Array,
    radius: float,
    restitution: float,
    tangential_restitution: float,
    friction: float,
    inertia_factor: float = 2.0 / 3.0,
) -> SpinBounce:
    """The bounce of the module docstring.

    Args:
        velocity: (3,) the ball centre's velocity relative to the plate before, m/s.
        angular_velocity: (3,) the ball's angular velocity before, rad/s.
        normal: (3,) the plate's normal (need not be unit length).
        radius: r, m.
        restitution: e_n, the relative normal speed after over before.
        tangential_restitution: e_t in [-1, 1]: the slip after is -e_t times the slip before
            (unless the ball slides throughout).
        friction: mu >= 0, the sliding friction coefficient.
        inertia_factor: alpha = I / (m r^2) (2/3 thin shell, 2/5 solid).

    A ball that does not approach the plate (v.n >= 0) leaves unchanged.

    Raises:
        ValueError: a coefficient out of its range, or r or alpha not positive.
    """
    _check(radius, restitution, tangential_restitution, friction, inertia_factor)
    n = _unit(normal)
    v = np.asarray(velocity, dtype=float)
    w = np.asarray(angular_velocity, dtype=float)
    v_n = float(v @ n)
    if v_n >= 0.0:
        return SpinBounce(v.copy(), w.copy(), True)
    s = slip_velocity(v, w, n, radius)
    alpha = inertia_factor
    impulse = -alpha * (1.0 + tangential_restitution) / (1.0 + alpha) * s  # J / m, grip
    normal_impulse = (1.0 + restitution) * -v_n  # J_n / m
    limit = friction * normal_impulse
    slip = float(np.linalg.norm(s))
    gripped = float(np.linalg.norm(impulse)) <= limit
    if not gripped:
        impulse = -limit * s / slip
    v_after = v + normal_impulse * n + impulse
    w_after = w - np.cross(n, impulse) / (alpha * radius)
    return SpinBounce(v_after, w_after, gripped)


def _unit(a: Array) -> Array:
    a = np.asarray(a, dtype=float)
    return a / np.linalg.norm(a)


def _check(radius, restitution, tangential_restitution, friction, inertia_factor) -> None:
    if not radius > 0.0:
        raise ValueError(f"radius: must be positive, got {radius}")
    if not 0.0 <= restitution <= 1.0:
        raise ValueError(f"restitution: must be in [0, 1], got {restitution}")
    if not -1.0 <= tangential_restitution <= 1.0:
        raise ValueError(
            f"tangential_restitution: must be in [-1, 1], got {tangential_restitution}"
        )
    if not friction >= 0.0:
        raise ValueError(f"friction: must be >= 0, got {friction}")
    if not inertia_factor > 0.0:
        raise ValueError(f"inertia_factor: must be positive, got {inertia_factor}")
