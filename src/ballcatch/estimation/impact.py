"""Bounce prediction for the indirect catch: the impact model of assumption A2.

A2: impacts are instantaneous, described by the coefficient of restitution c_r, with the angle
of incidence equal to the angle of reflection about the plate normal n. The outgoing velocity is
the mirror image of the incoming one, shortened by c_r:

    v+ = c_r (v- - 2 (v- . n) n)

(`reflect`). This is what makes the paper's plate normal n = -s/|s|, s = v/|v| + g/|g|, send the
ball straight up (`vertical_rebound_normal`). A real ball keeps more of its tangential velocity
than c_r and picks up spin; `reflect(..., model="normal_only")` scales only the normal component,
the other textbook model. The simulated plant follows neither exactly: after the first impact
the estimator is re-initialised from fresh measurements (the paper's own fix).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from ballcatch.estimation.prediction import Array, BallPrediction, ParabolicPrediction


def reflect(
    velocity: Array,
    normal: Array,
    restitution: float,
    model: Literal["mirror", "normal_only"] = "mirror",
) -> Array:
    """Velocity (3,) after an impact on a still surface with unit ``normal`` (3,)."""
    v = np.asarray(velocity, dtype=float)
    n = np.asarray(normal, dtype=float)
    n = n / np.linalg.norm(n)
    v_normal = (v @ n) * n
    if model == "mirror":
        return restitution * (v - 2.0 * v_normal)
    if model == "normal_only":
        return (v - v_normal) - restitution * v_normal
    raise ValueError(f"model: expected 'mirror' or 'normal_only', got {model!r}")


def vertical_rebound_normal(velocity: Array, gravity: Array) -> Array:
    """The plate normal of eq. (10), n = -s/|s| with s = v/|v| + g/|g|: under A2 the ball
    leaves the plate straight up."""
    v = np.asarray(velocity, dtype=float)
    g = np.asarray(gravity, dtype=float)
    s = v / np.linalg.norm(v) + g / np.linalg.norm(g)
    return -s / np.linalg.norm(s)


@dataclass(frozen=True)
class Bounce:
    """A predicted impact: time t_r (s), ball centre at impact (3,), velocities before and after
    (3,), and the drag-free flight after it."""

    t_r: float
    position: Array
    velocity_in: Array
    velocity_out: Array
    after: ParabolicPrediction


def predict_bounce(
    prediction: BallPrediction,
    plate_point: Array,
    plate_normal: Array,
    ball_radius: float,
    restitution: float,
    model: Literal["mirror", "normal_only"] = "mirror",
    horizon: float = 2.0,
) -> Bounce | None:
    """Where and when the ball meets a still plate (its surface through ``plate_point`` with
    ``plate_normal``) and how it leaves it; None if it does not reach the plate's plane.

    The ball touches when its centre is ``ball_radius`` above the surface.
    """
    n = np.asarray(plate_normal, dtype=float)
    n = n / np.linalg.norm(n)
    contact_plane = np.asarray(plate_point, dtype=float) + ball_radius * n
    t_r = prediction.time_at_plane(contact_plane, n, horizon=horizon)
    if t_r is None:
        return None
    p, v, _ = prediction.state(t_r)
    v_out = reflect(v, n, restitution, model)
    after = ParabolicPrediction(t0=t_r, p0=p, v0=v_out, gravity=prediction.gravity, t_ref=t_r)
    return Bounce(t_r=t_r, position=p, velocity_in=v, velocity_out=v_out, after=after)
