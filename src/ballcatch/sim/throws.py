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
import reprlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import ConfigDict, Field, ValidationError, field_validator

from ballcatch.config import (
    ConfigError,
    InputModel,
    ScenarioConfig,
    config_from_dict,
    config_to_dict,
    from_validation_error,
    read_input,
)
from ballcatch.robot.kinematics import Array

RELEASE_LOW, RELEASE_HIGH = np.array([0.35, 2.3, 1.2]), np.array([0.65, 2.6, 1.6])
AIM_LOW, AIM_HIGH = np.array([0.4, -0.2, 0.7]), np.array([0.6, 0.4, 1.2])
FLIGHT_TIME = (0.6, 0.9)


@dataclass(frozen=True)
class Throw:
    """Release state in the world frame at t = 0: position (3,) m, velocity (3,) m/s; ``ball``:
    overrides of the scenario's ``[ball]`` section for this throw (e.g. ``{"mass": 0.6}``);
    ``angular_velocity`` (3,) rad/s, world frame (default 0; the plant's aerodynamics act on it
    only with ``[ball] spin``)."""

    position: Array
    velocity: Array
    ball: dict = field(default_factory=dict)
    angular_velocity: Array = field(default_factory=lambda: np.zeros(3))

    def to_dict(self) -> dict:
        """The JSON form (the format of ``ballcatch catch --throw``); ``angular_velocity`` only
        when it is not zero."""
        data: dict[str, Any] = {
            "position": [float(x) for x in self.position],
            "velocity": [float(x) for x in self.velocity],
        }
        if np.any(self.angular_velocity):
            data["angular_velocity"] = [float(x) for x in self.angular_velocity]
        if self.ball:
            data["ball"] = dict(self.ball)
        return data


class ThrowError(ConfigError):
    """An invalid throw description: ``field_path`` is the source and the field
    (``"throw.position"``, ``"throws.jsonl:3.velocity"``), ``str`` is ``"field_path: reason"``."""


#: The largest distance of a release point from the world origin, m, and the largest release
#: speed, m/s (a baseball pitch is 45 m/s); beyond them MuJoCo's integration becomes unstable.
MAX_DISTANCE, MAX_SPEED = 100.0, 50.0
#: The largest release spin, rad/s (32 rev/s; a tossed basketball spins at 1-3 rev/s).
MAX_SPIN = 200.0
#: The camera bodies: a ball whose centre is closer than its radius plus this to a camera's
#: optical centre starts inside the camera, m.
CAMERA_BODY = 0.05


def _three_numbers(value: Any) -> Any:
    ok = isinstance(value, list | tuple) and len(value) == 3
    ok = ok and all(isinstance(x, int | float) and not isinstance(x, bool) for x in value)
    ok = ok and all(abs(x) < 1e300 for x in value)  # not inf or NaN, nor an int beyond floats
    if not ok:
        raise ValueError(f"expected three finite numbers, got {reprlib.repr(value)}")
    return value


class ThrowModel(InputModel):
    """The schema of a throw's JSON form (`throw_from_dict`): frozen, no unknown fields, no
    NaN or inf, a release point within `MAX_DISTANCE` of the origin and above the floor, a
    speed of at most `MAX_SPEED`, a spin of at most `MAX_SPIN`."""

    model_config = ConfigDict(allow_inf_nan=False)

    position: tuple[float, float, float]
    velocity: tuple[float, float, float]
    angular_velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)
    ball: dict[str, Any] = Field(default_factory=dict)

    @field_validator("position", "velocity", "angular_velocity", mode="before")
    @classmethod
    def _numbers(cls, value: Any) -> Any:
        return _three_numbers(value)

    @field_validator("ball", mode="before")
    @classmethod
    def _ball(cls, value: Any) -> Any:
        if not isinstance(value, dict):
            raise ValueError(f"expected an object of [ball] settings, got {reprlib.repr(value)}")
        return value

    @field_validator("position")
    @classmethod
    def _position(cls, value: tuple[float, float, float]) -> tuple[float, float, float]:
        if value[2] <= 0.0:
            raise ValueError(f"z must be above the floor, got {value[2]}")
        distance = math.dist(value, (0.0, 0.0, 0.0))
        if distance > MAX_DISTANCE:
            raise ValueError(
                f"must lie within {MAX_DISTANCE:g} m of the world origin, got {distance:.4g} m"
            )
        return value

    @field_validator("velocity")
    @classmethod
    def _velocity(cls, value: tuple[float, float, float]) -> tuple[float, float, float]:
        speed = math.hypot(*value)
        if speed > MAX_SPEED:
            raise ValueError(f"speed must be <= {MAX_SPEED:g} m/s, got {speed:.4g}")
        return value

    @field_validator("angular_velocity")
    @classmethod
    def _angular_velocity(cls, value: tuple[float, float, float]) -> tuple[float, float, float]:
        rate = math.hypot(*value)
        if rate > MAX_SPIN:
            raise ValueError(f"|angular velocity| must be <= {MAX_SPIN:g} rad/s, got {rate:.4g}")
        return value


def throw_from_dict(data: object, source: str = "throw") -> Throw:
    """A `Throw` from its JSON form ``{"position": [x, y, z], "velocity": [vx, vy, vz]}`` with an
    optional ``"angular_velocity": [wx, wy, wz]`` (rad/s, world frame, at most `MAX_SPIN`) and
    an optional ``"ball": {...}`` (overrides of ``[ball]``, checked by the config); raises
    `ThrowError` naming the field for anything else (`ThrowModel`)."""
    if not isinstance(data, dict):
        raise ThrowError(source, f"expected a JSON object, got {type(data).__name__}")
    try:
        model = ThrowModel.model_validate(data)
    except ValidationError as error:
        bad = from_validation_error(
            error, prefix=source, known=ThrowModel.model_fields, kind=ThrowError
        )
        if bad.reason == "missing":
            bad = ThrowError(bad.field_path, "missing (three numbers, SI units, world frame)")
        raise bad from None
    return Throw(
        np.array(model.position),
        np.array(model.velocity),
        dict(model.ball),
        np.array(model.angular_velocity, dtype=float),
    )


def read_json(path: str | Path) -> object:
    """The parsed contents of a JSON file; `ThrowError` naming the file for one that is not
    UTF-8 text or not JSON (OSError for one that cannot be read: missing, a directory)."""
    path = Path(path)
    raw = read_input(path, 16 * 2**20)
    try:
        return json.loads(raw.decode("utf-8"))
    except UnicodeDecodeError as error:
        raise ThrowError(str(path), f"not a UTF-8 text file (byte {error.start})") from None
    except json.JSONDecodeError as error:
        raise ThrowError(
            str(path), f"not valid JSON ({error.msg} at line {error.lineno})"
        ) from None
    except RecursionError:
        raise ThrowError(str(path), "not valid JSON (nested too deeply)") from None
    except ValueError as error:  # an integer of more digits than Python converts
        raise ThrowError(str(path), f"not valid JSON ({str(error).partition(';')[0]})") from None


def load_throw(path: str | Path) -> Throw:
    """Read a throw file (JSON); errors name the file and the field."""
    return throw_from_dict(read_json(path), str(Path(path)))


def check_throws(cfg: ScenarioConfig, throws: list[Throw], source: str = "throw") -> None:
    """Refuse throws that cannot start an episode in the scenario ``cfg``: each one's schema
    (`ThrowModel`: also for throws drawn from a distribution), its ``ball`` overrides (the
    config's ``[ball]`` checks), and a ball that starts in free space: not in the floor, not
    inside the robot at its ready pose (its collision geoms, the plate's included:
    `ballcatch.robot.clearance.ArmVolume`), not inside a camera. Raises `ThrowError` naming the
    throw (``source``, and ``:i`` for the i-th of several, from 1) and the field."""
    from ballcatch.perception.camera import stereo_rig
    from ballcatch.robot import robot_from_config
    from ballcatch.robot.clearance import ArmVolume

    if not throws:
        return
    robot = robot_from_config(cfg.robot)
    volume = ArmVolume.from_model_file(robot.robot_xml, exclude_body="world")
    cameras = [camera.p_world_cam for camera in stereo_rig(cfg.cameras)]
    names = [source] if len(throws) == 1 else [f"{source}:{i}" for i in range(1, len(throws) + 1)]
    radii = []
    for name, throw in zip(names, throws, strict=True):
        throw_from_dict(throw.to_dict(), name)
        radius = cfg.ball.radius
        if throw.ball:
            data = config_to_dict(cfg)
            data["ball"].update(throw.ball)
            try:
                radius = config_from_dict(data).ball.radius
            except ConfigError as error:
                raise ThrowError(f"{name}.{error.field_path}", error.reason) from None
        radii.append(radius)
    positions = np.array([t.position for t in throws], dtype=float)
    clearance = volume.clearance(np.repeat(robot.ready[None], len(throws), axis=0), positions)
    for name, p, r, gap in zip(names, positions, radii, clearance, strict=True):
        where = f"{name}.position"
        if p[2] < r:
            raise ThrowError(
                where, f"the ball (radius {r:g} m) starts in the floor: z must be >= {r:g}, "
                f"got {p[2]:g}"
            )  # fmt: skip
        if gap < r:
            raise ThrowError(
                where, f"the ball (radius {r:g} m) starts inside the robot at its ready pose "
                f"(its centre {gap:.3f} m from the arm's surface)"
            )  # fmt: skip
        for k, c in enumerate(cameras, start=1):
            if np.linalg.norm(p - c) < r + CAMERA_BODY:
                raise ThrowError(where, f"the ball starts inside camera {k} (at {c.tolist()} m)")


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
