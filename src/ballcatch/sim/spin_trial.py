"""Spin trials: a spinning ball bounced on the held plate, measured against `spin_rebound`.

The ball arrives at the level plate (held at the home pose by the joint controller) with a
chosen speed, incidence angle from the normal (its tangential velocity along +y) and spin (rad/s,
any axis); we read its velocity relative to the plate point under it and its angular velocity
at the last plant step before the contact and the first after it, and compare them with the law
of `ballcatch.spin_bounce` for the scenario's restitution and sliding friction. The trial also
reports the *plant's* tangential restitution, e_t = -(s+ . s) / |s|^2 from the slip s of the
contact point before and after, which is what MuJoCo's soft contact does in place of a
tangential restitution parameter (it has none). Ground truth throughout: an evaluation tool.
Air drag and the Magnus force are off: over the 2 cm of the approach they change nothing.
"""

from __future__ import annotations

import dataclasses
from dataclasses import asdict, dataclass

import numpy as np

from ballcatch.ball import inertia_factor
from ballcatch.config import ScenarioConfig, replace
from ballcatch.sim.tracking import ControlLoop
from ballcatch.sim.world import World
from ballcatch.spin_bounce import SpinBounce, slip_velocity, spin_rebound

_GAP = 0.02  # m, the ball's lowest point above the plate at release


@dataclass(frozen=True)
class SpinTrialResult:
    """One spin trial: the ball before and after (relative to the plate), the law's prediction
    for the same ball, and the plant's tangential restitution (module docstring). Vectors are
    lists of 3 (m/s, rad/s; ``normal`` the plate's); ``slip_before``/``slip_after`` the contact
    point's slip, m/s."""

    speed: float
    incidence_deg: float
    spin: list[float]
    normal: list[float]
    velocity_before: list[float]
    spin_before: list[float]
    velocity_after: list[float]
    spin_after: list[float]
    law_velocity_after: list[float]
    law_spin_after: list[float]
    law_gripped: bool
    slip_before: float
    slip_after: float
    tangential_restitution: float

    def as_dict(self) -> dict:
        return asdict(self)


def spin_trial(
    cfg: ScenarioConfig,
    speed: float,
    incidence_deg: float,
    spin: np.ndarray,
    tangential_restitution: float = 0.0,
) -> SpinTrialResult:
    """Bounce the ball at ``speed`` (m/s), ``incidence_deg`` from the plate's normal (moving
    along +y), spinning at ``spin`` (3,) rad/s, on the held plate; the law is evaluated with
    ``tangential_restitution``."""
    if not 0.0 <= incidence_deg < 80.0:
        raise ValueError(f"incidence_deg: must be in [0, 80), got {incidence_deg}")
    cfg = replace(cfg, world=replace(cfg.world, drag=False), ball=replace(cfg.ball, spin=False))
    world = World(cfg, np.random.default_rng(0))
    robot, radius = world.robot, cfg.ball.radius
    loop = ControlLoop.holding(world, cfg, robot.home)
    p_plate, R_plate = robot.fk(robot.home)
    normal = R_plate[:, 2]
    theta = np.radians(incidence_deg)
    v0 = speed * (np.sin(theta) * np.array([0.0, 1.0, 0.0]) - np.cos(theta) * normal)
    t_gap = _GAP / (speed * np.cos(theta))  # about: gravity adds little over 2 cm
    start = p_plate + (radius + _GAP) * normal - v0 * t_gap
    world.reset(ball_position=start, ball_velocity=v0, ball_angular_velocity=np.asarray(spin))

    def relative_state():
        ball = world.truth_ball()
        under = world.truth_plate_point_velocity(ball.position - radius * normal)
        return ball.velocity - under, ball.angular_velocity

    before = after = None
    for _ in range(int(1.0 / world.timestep)):
        state = relative_state()
        loop.step()
        touching = "plate" in world.truth_ball_contacts()
        if touching and before is None:
            before = state
        elif not touching and before is not None:
            after = relative_state()
            break
    if before is None or after is None:
        raise RuntimeError("spin trial: the ball did not bounce off the plate within 1 s")
    law = _law(cfg, before[0], before[1], normal, tangential_restitution)
    s0 = slip_velocity(before[0], before[1], normal, radius)
    s1 = slip_velocity(after[0], after[1], normal, radius)
    slip = float(s0 @ s0)
    return SpinTrialResult(
        speed=speed,
        incidence_deg=incidence_deg,
        spin=[float(x) for x in spin],
        normal=normal.tolist(),
        velocity_before=before[0].tolist(),
        spin_before=before[1].tolist(),
        velocity_after=after[0].tolist(),
        spin_after=after[1].tolist(),
        law_velocity_after=law.velocity.tolist(),
        law_spin_after=law.angular_velocity.tolist(),
        law_gripped=law.gripped,
        slip_before=float(np.sqrt(slip)),
        slip_after=float(np.linalg.norm(s1)),
        tangential_restitution=float(-(s1 @ s0) / slip) if slip > 1e-12 else 0.0,
    )


#: The spin axes of a sweep, in the level plate's frame (world x, y): about x the ball's bottom
#: slips along y, the direction the ball moves at incidence (back- or topspin by its sign);
#: about y it slips across the motion (sidespin).
SPIN_AXES = {"x": np.array([1.0, 0.0, 0.0]), "y": np.array([0.0, 1.0, 0.0])}


def fitted_tangential_restitution(results: list[SpinTrialResult], min_slip: float = 0.1) -> float:
    """The plant's e_t over trials: the median of theirs where the slip was at least
    ``min_slip`` m/s (NaN if none was)."""
    values = [r.tangential_restitution for r in results if r.slip_before >= min_slip]
    return float(np.median(values)) if values else float("nan")


def spin_sweep(
    cfg: ScenarioConfig,
    speed: float,
    rates_rps: list[float],
    incidences_deg: list[float],
    axes: tuple[str, ...] = ("x", "y"),
) -> tuple[list[SpinTrialResult], float]:
    """Spin trials for every rate (rev/s, the sign turning the spin around), incidence and axis
    (`SPIN_AXES`), the law evaluated with the plant's fitted e_t: the results and that e_t."""
    unknown = set(axes) - set(SPIN_AXES)
    if unknown:
        raise ValueError(f"axes: {sorted(unknown)} not among {sorted(SPIN_AXES)}")
    cases = [
        (incidence, 2.0 * np.pi * rate * SPIN_AXES[axis])
        for rate in rates_rps
        for axis in (axes if rate else axes[:1])
        for incidence in incidences_deg
    ]
    first = [spin_trial(cfg, speed, incidence, spin) for incidence, spin in cases]
    e_t = fitted_tangential_restitution(first)
    if np.isnan(e_t):
        return first, e_t
    return [_with_law(cfg, r, e_t) for r in first], e_t


def _law(cfg: ScenarioConfig, velocity, spin, normal, e_t: float) -> SpinBounce:
    """`spin_rebound` of the scenario's ball (radius, restitution on the plate, sliding
    friction, inertia) with the tangential restitution ``e_t``."""
    ball = cfg.ball
    return spin_rebound(
        np.asarray(velocity, dtype=float),
        np.asarray(spin, dtype=float),
        np.asarray(normal, dtype=float),
        ball.radius,
        ball.restitution_plate,
        e_t,
        ball.sliding_friction,
        inertia_factor(ball.hollow),
    )


def _with_law(cfg: ScenarioConfig, r: SpinTrialResult, e_t: float) -> SpinTrialResult:
    law = _law(cfg, r.velocity_before, r.spin_before, r.normal, e_t)
    return dataclasses.replace(
        r,
        law_velocity_after=law.velocity.tolist(),
        law_spin_after=law.angular_velocity.tolist(),
        law_gripped=law.gripped,
    )
