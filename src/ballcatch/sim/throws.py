"""Throws: the release state of a ball, its JSON form, the default throws, and seeded throws in
the paper's geometry (a first version; the evaluation issue extends it).

A person about 3 m in front of the robot, between it and the cameras, throws the basketball
towards the robot: release 2.3-2.6 m in front of the robot base (y), 1.2-1.6 m high, aimed at a
point of the catch region (x 0.4-0.6 m, y -0.2-0.4 m, z 0.7-1.2 m) reached after 0.6-0.9 s of
drag-free flight. With drag in the plant the ball falls a few centimetres short of its aim,
as a real throw does.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ballcatch.robot.kinematics import Array

RELEASE_LOW, RELEASE_HIGH = np.array([0.35, 2.3, 1.2]), np.array([0.65, 2.6, 1.6])
AIM_LOW, AIM_HIGH = np.array([0.4, -0.2, 0.7]), np.array([0.6, 0.4, 1.2])
FLIGHT_TIME = (0.6, 0.9)


@dataclass(frozen=True)
class Throw:
    """Release state in the world frame at t = 0: position (3,) m, velocity (3,) m/s; ``ball``:
    overrides of the scenario's ``[ball]`` section for this throw (e.g. ``{"mass": 0.6}``)."""

    position: Array
    velocity: Array
    ball: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        """The JSON form (the format of ``ballcatch catch --throw``)."""
        data = {
            "position": [float(x) for x in self.position],
            "velocity": [float(x) for x in self.velocity],
        }
        if self.ball:
            data["ball"] = dict(self.ball)
        return data


class ThrowError(ValueError):
    """An invalid throw description; the message names the field."""


def throw_from_dict(data: object, source: str = "throw") -> Throw:
    """A `Throw` from its JSON form ``{"position": [x, y, z], "velocity": [vx, vy, vz]}`` with an
    optional ``"ball": {...}`` (overrides of ``[ball]``, checked by the config); raises
    `ThrowError` naming the field for anything else."""
    if not isinstance(data, dict):
        raise ThrowError(f"{source}: expected a JSON object, got {type(data).__name__}")
    unknown = sorted(set(data) - {"position", "velocity", "ball"})
    if unknown:
        raise ThrowError(
            f"{source}: unknown field {unknown[0]!r} (known: position, velocity, ball)"
        )
    values = {}
    for name in ("position", "velocity"):
        if name not in data:
            raise ThrowError(f"{source}.{name}: missing (three numbers, SI units, world frame)")
        value = data[name]
        ok = isinstance(value, list) and len(value) == 3
        ok = ok and all(isinstance(x, int | float) and not isinstance(x, bool) for x in value)
        if not ok or not all(math.isfinite(x) for x in value):
            raise ThrowError(f"{source}.{name}: expected three finite numbers, got {value!r}")
        values[name] = np.array(value, dtype=float)
    if values["position"][2] <= 0.0:
        raise ThrowError(
            f"{source}.position: z must be above the floor, got {values['position'][2]}"
        )
    ball = data.get("ball", {})
    if not isinstance(ball, dict):
        raise ThrowError(f"{source}.ball: expected an object of [ball] settings, got {ball!r}")
    return Throw(values["position"], values["velocity"], dict(ball))


def load_throw(path: str | Path) -> Throw:
    """Read a throw file (JSON); errors name the file and the field."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as error:
        raise ThrowError(f"{path}: not valid JSON ({error.msg} at line {error.lineno})") from None
    return throw_from_dict(data, str(path))


#: The default throws of ``make demo`` (and of the tests), planned from the ready pose.
#: ``lob``: a high toss from 0.8 m in front of the robot that comes down at 2.5 m/s, 70 deg
#: steep, onto the catch region: slow enough to match directly (the paper's direct catch).
#: ``toss``: a toss that comes down at 3 m/s almost vertically (75 deg); the paper's planner lets
#: it rebound off the still, tilted plate first (its indirect catch). ``throw``: a throw from
#: where the paper's thrower stands (2.45 m in front, 1.4 m high, 0.7 s of flight) that arrives
#: at 5.4 m/s, 50 deg down: beyond the paper's two catches on this arm, caught with a moving
#: first contact (docs/planning.md).
DEFAULT_THROWS = {
    "lob": Throw(np.array([0.5, 0.813, 0.644]), np.array([0.0, -0.855, 3.537])),
    "toss": Throw(np.array([0.5, 0.766, 0.973]), np.array([0.0, -0.776, 2.988])),
    "throw": Throw(np.array([0.5, 2.45, 1.4]), np.array([0.0, -3.5, 2.719])),
}


def aimed_throw(release: Array, aim: Array, flight_time: float, gravity: float = 9.81) -> Throw:
    """The throw from ``release`` (3,) m that reaches ``aim`` (3,) m after ``flight_time`` s of
    drag-free flight: v0 = (aim - release - g T^2 / 2) / T."""
    g = np.array([0.0, 0.0, -gravity])
    T = flight_time
    return Throw(position=release, velocity=(aim - release - 0.5 * g * T**2) / T)


def paper_throws(n: int, rng: np.random.Generator, gravity: float = 9.81) -> list[Throw]:
    """``n`` throws drawn from the paper-like distribution."""
    throws = []
    for _ in range(n):
        release = rng.uniform(RELEASE_LOW, RELEASE_HIGH)
        aim = rng.uniform(AIM_LOW, AIM_HIGH)
        T = rng.uniform(*FLIGHT_TIME)
        throws.append(aimed_throw(release, aim, T, gravity))
    return throws
