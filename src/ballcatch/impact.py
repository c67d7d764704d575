"""The ball's impact on a moving plate: one law for every contact a catch plan makes.

With restitution c_r and the plate moving at velocity u, a ball arriving with velocity v whose
velocity relative to the plate lies along the plate normal n leaves with

    v+ = v - (1 + c_r) / (1 + mu) ((v - u) . n) n,          mu = m_ball / M_plate,

the two-body impact of the ball (mass m_ball) with the plate of apparent mass M_plate along n
(`effective_mass`: the arm's inertia seen at the plate centre; mu = 0 is an immovable plate).
For mu = 0 this is v+ = (1 + c_r) u - c_r v along the normal: u = v is the paper's direct catch
(no impact at all), u = 0 its indirect catch (a full rebound), and u = c_r v / (1 + c_r), about
0.44 v, takes the ball's whole velocity away with less than half the plate speed of a direct
catch. `plate_for_exit` inverts the law: the plate velocity and normal that send the ball off
with a chosen velocity (the moving first contact of `ballcatch.planning.strategies.moving`).

Contacts whose relative velocity lies along the normal carry no tangential slip, so friction
and spin play no part: the law is exact for them up to the contact's finite duration. The plant
resolves an impact over ``ball.contact_time`` (12 ms): the ball moves with the plate while it
touches it and leaves when the contact ends (`separation`), with gravity's part along the plate
acting all along (its normal part is inside the calibrated c_r: the drop test measures the
relative normal speed at the end of the contact over that at its start).

All functions are pure and vectorised over leading dimensions: vectors (..., 3).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


def _dot(a: Array, b: Array) -> Array:
    return np.sum(a * b, axis=-1, keepdims=True)


def _unit(a: Array) -> Array:
    return a / np.linalg.norm(a, axis=-1, keepdims=True)


def rebound_velocity(
    v_ball: Array,
    v_plate: Array,
    normal: Array,
    restitution: float,
    mass_ratio: Array | float = 0.0,
) -> Array:
    """The ball's velocity (..., 3) just after an impact on a plate moving at ``v_plate``.

    Args:
        v_ball: (..., 3) ball velocity before the impact, m/s.
        v_plate: (..., 3) plate velocity at the contact point before it, m/s.
        normal: (..., 3) plate normal (need not be unit length).
        restitution: c_r, the relative normal speed after over before.
        mass_ratio: m_ball / M_plate (0: an immovable plate).

    Only the normal part of the relative velocity changes: a ball that slides along the plate
    keeps its tangential velocity here (friction would take some; the planner's contacts have
    none). A ball that is not approaching the plate leaves unchanged.
    """
    v_ball, v_plate = np.asarray(v_ball, dtype=float), np.asarray(v_plate, dtype=float)
    n = _unit(np.asarray(normal, dtype=float))
    approach = np.minimum(_dot(v_ball - v_plate, n), 0.0)
    mu = np.asarray(mass_ratio, dtype=float)[..., None] if np.ndim(mass_ratio) else mass_ratio
    return v_ball - (1.0 + restitution) / (1.0 + mu) * approach * n


def plate_velocity_after(
    v_ball: Array,
    v_plate: Array,
    normal: Array,
    restitution: float,
    mass_ratio: Array | float = 0.0,
) -> Array:
    """The plate's velocity (..., 3) just after the impact (the momentum the ball gave it)."""
    v_ball, v_plate = np.asarray(v_ball, dtype=float), np.asarray(v_plate, dtype=float)
    n = _unit(np.asarray(normal, dtype=float))
    approach = np.minimum(_dot(v_ball - v_plate, n), 0.0)
    mu = np.asarray(mass_ratio, dtype=float)[..., None] if np.ndim(mass_ratio) else mass_ratio
    return v_plate + mu * (1.0 + restitution) / (1.0 + mu) * approach * n


def plate_for_exit(
    v_ball: Array,
    v_exit: Array,
    restitution: float,
    mass_ratio: Array | float = 0.0,
) -> tuple[Array, Array]:
    """The plate velocity and normal that send a ball arriving at ``v_ball`` off at ``v_exit``.

    The velocity change v_exit - v_ball must lie along the normal, so n is its direction; the
    relative velocity before the impact lies along n too (no slip), and its size follows from
    the law: |v_exit - v_ball| = (1 + c_r) / (1 + mu) |(v_ball - u) . n|.

    Returns:
        ``(v_plate, normal)``, each (..., 3); normal is a unit vector.

    Raises:
        ValueError: v_exit equals v_ball somewhere (no impact: that is a direct catch).
    """
    v_ball, v_exit = np.asarray(v_ball, dtype=float), np.asarray(v_exit, dtype=float)
    change = v_exit - v_ball
    size = np.linalg.norm(change, axis=-1, keepdims=True)
    if np.any(size < 1e-9):
        raise ValueError("v_exit: equals v_ball, no impact (a direct catch matches the ball)")
    n = change / size
    mu = np.asarray(mass_ratio, dtype=float)[..., None] if np.ndim(mass_ratio) else mass_ratio
    v_plate = v_ball + size * (1.0 + mu) / (1.0 + restitution) * n
    return v_plate, n


def exit_plate_speed(v_ball: Array, v_exit: Array, restitution: float) -> Array:
    """|u| of `plate_for_exit` for an immovable plate: |v_exit + c_r v_ball| / (1 + c_r), (...)."""
    v_ball, v_exit = np.asarray(v_ball, dtype=float), np.asarray(v_exit, dtype=float)
    return np.linalg.norm(v_exit + restitution * v_ball, axis=-1) / (1.0 + restitution)


@dataclass(frozen=True)
class Separation:
    """Where and how the ball leaves the plate after an impact of finite duration.

    Attributes:
        t: time the contact ends, s.
        position: (..., 3) ball centre then, m.
        velocity: (..., 3) ball velocity then, m/s.
    """

    t: Array | float
    position: Array
    velocity: Array


def separation(
    t_contact: Array | float,
    p_ball: Array,
    v_ball: Array,
    v_plate: Array,
    normal: Array,
    restitution: float,
    duration: float,
    gravity: Array,
    mass_ratio: Array | float = 0.0,
) -> Separation:
    """The ball at the end of an impact that starts at ``t_contact`` and lasts ``duration`` s.

    While it touches the plate the ball's centre moves with the plate (the contact compresses
    and relaxes: the centre is r_b from the surface at both ends), so it leaves from
    ``p_ball + v_plate * duration``; its velocity is `rebound_velocity` plus what gravity's
    part along the plate adds meanwhile. Checked against the plant in
    ``tests/planning/test_impact_in_plant.py`` (a few millimetres, a few cm/s).

    Args:
        t_contact: (...) when the ball touches the plate, s.
        p_ball, v_ball: (..., 3) ball centre and velocity then.
        v_plate, normal: (..., 3) plate velocity (constant over the contact) and normal.
        restitution, mass_ratio: as for `rebound_velocity`.
        duration: the contact's duration, s (``ball.contact_time``).
        gravity: (3,) m/s^2.
    """
    n = _unit(np.asarray(normal, dtype=float))
    g = np.asarray(gravity, dtype=float)
    v_out = rebound_velocity(v_ball, v_plate, n, restitution, mass_ratio)
    g_along = g - _dot(g, n) * n
    return Separation(
        t=np.asarray(t_contact, dtype=float) + duration,
        position=np.asarray(p_ball, dtype=float) + np.asarray(v_plate, dtype=float) * duration,
        velocity=v_out + g_along * duration,
    )


def effective_mass(jacobian_linear: Array, mass_matrix: Array, normal: Array) -> Array:
    """The arm's apparent mass at the plate centre along ``normal``, kg, (...):
    1 / (n^T J_v B^-1 J_v^T n), the mass an impulse along n meets (the arm's joints free).

    Args:
        jacobian_linear: (..., 3, 6) linear rows of the plate-centre Jacobian.
        mass_matrix: (..., 6, 6) joint-space inertia B(q).
        normal: (..., 3) unit normal.
    """
    J = np.asarray(jacobian_linear, dtype=float)
    B = np.asarray(mass_matrix, dtype=float)
    n = np.asarray(normal, dtype=float)
    Jn = np.einsum("...ij,...i->...j", J, n)  # J_v^T n, (..., 6)
    return 1.0 / np.einsum("...i,...i->...", Jn, np.linalg.solve(B, Jn[..., None])[..., 0])


# ---- a compliant mount (`ballcatch.robot.mount`): contacts it absorbs -----------------------


def first_peak_factor(damping_ratio: float) -> float:
    """The first peak of a damped oscillator started from rest at velocity V0, in units of
    V0 / omega_n: exp(-zeta phi / sqrt(1 - zeta^2)), phi = atan(sqrt(1 - zeta^2) / zeta), for
    zeta < 1; exp(-1) at critical damping; for zeta > 1 its overdamped counterpart."""
    z = float(damping_ratio)
    if z <= 0.0:
        return 1.0
    if abs(z - 1.0) < 1e-9:
        return float(np.exp(-1.0))
    if z < 1.0:
        s = np.sqrt(1.0 - z * z)
        return float(np.exp(-z / s * np.arctan2(s, z)))
    s = np.sqrt(z * z - 1.0)
    t = np.log((z + s) / (z - s)) / (2.0 * s)  # time of the peak, in 1 / omega_n
    return float((np.exp(-(z - s) * t) - np.exp(-(z + s) * t)) / (2.0 * s))


def _static_load(stiffness, moving_mass, ball_mass, normal_gravity, stop_deceleration) -> float:
    """Compression (m) beyond the empty plate's rest point under the ball's weight and, while
    the arm brakes at ``stop_deceleration`` (m/s^2), the inertia of ball and plate."""
    return (ball_mass * normal_gravity + (ball_mass + moving_mass) * stop_deceleration) / (
        stiffness
    )


def _travel_per_mismatch(stiffness, damping, moving_mass, ball_mass) -> float:
    """The dynamic part of `mount_travel` per m/s of mismatch, m / (m/s): ball and plate as one
    body (mass m_b + m_p) started at m_b / (m_b + m_p) of the mismatch, its first peak
    `first_peak_factor` V0 / omega_n."""
    total = moving_mass + ball_mass
    omega = np.sqrt(stiffness / total)
    zeta = damping / (2.0 * np.sqrt(stiffness * total))
    return float(first_peak_factor(zeta) * ball_mass / (total * omega))


def mount_travel(
    mismatch: Array | float,
    stiffness: float,
    damping: float,
    moving_mass: float,
    ball_mass: float,
    stop_deceleration: float = 0.0,
    normal_gravity: float = 9.81,
) -> Array:
    """How far a compliant mount is pushed in by a ball that meets it with relative normal
    speed ``mismatch`` (m/s), m, (...): ball and plate taken as one body after the contact
    (momentum m_b * mismatch shared with the moving mass), a damped oscillator of mass
    m_b + m_p started at that speed, peak `first_peak_factor` V0 / omega_n, on top of the
    static load (the ball's weight, its normal part ``normal_gravity``, and the arm's braking).
    Against the plant's impact tests on the held plate (`ballcatch.sim.impact_trial`, the chosen
    mount, 1-6 m/s) it is up to 36 % high for slow impacts and up to 11 % low for fast ones."""
    static = _static_load(stiffness, moving_mass, ball_mass, normal_gravity, stop_deceleration)
    slope = _travel_per_mismatch(stiffness, damping, moving_mass, ball_mass)
    return static + slope * np.asarray(mismatch, dtype=float)


def mismatch_allowance(
    stiffness: float,
    damping: float,
    travel: float,
    moving_mass: float,
    ball_mass: float,
    margin: float = 0.8,
    stop_deceleration: float = 0.0,
    normal_gravity: float = 9.81,
) -> float:
    """The largest relative normal speed (m/s) at which a ball may meet a compliant mount: the
    one whose `mount_travel` uses ``margin`` of the stroke (the rest covers the model's error);
    0 if the static load alone takes that much."""
    static = _static_load(stiffness, moving_mass, ball_mass, normal_gravity, stop_deceleration)
    room = margin * travel - static
    if room <= 0.0:
        return 0.0
    return float(room / _travel_per_mismatch(stiffness, damping, moving_mass, ball_mass))
