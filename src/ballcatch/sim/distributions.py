"""Seeded throw distributions and their JSON Lines files.

A `ThrowDistribution` draws throws in one of two ways:

* ``aimed`` (the paper's thrower): a release point from a box, an aim point from a box, and a
  drag-free flight time; the release velocity follows (v0 = (aim - release - g T^2 / 2) / T).
  With drag in the plant the ball falls a few centimetres short of its aim, as a real throw
  does.
* ``arrival``: the ball's state where it arrives: an aim point, its speed and its descent angle
  below the horizontal there (heading along -y, turned by up to ``heading_deg``), and the
  flight time before; the release state follows backwards (drag-free).

Throw ``i`` of a distribution with seed ``s`` comes from its own generator
(``SeedSequence([s, i])``), so the first k throws of a campaign of n are the same whatever n, and
any throw can be drawn again alone.

Spin (optional, ``spin_rps``): a spin rate drawn uniformly from ``spin_rps`` (rev/s) about the
backspin axis of the release velocity (horizontal, perpendicular to it: the top of the ball
turns back towards the thrower), tilted out of the horizontal about the direction of flight by
up to ``spin_tilt_deg`` (a tilted axis adds sidespin; 180 deg allows every axis perpendicular
to the horizontal flight, topspin included). It comes from a generator of its own
(``SeedSequence([s, i, 1])``): a distribution with spin draws the same release states as
without. The plant's aerodynamics act on the spin only with ``[ball] spin``; its contacts
(the plate's friction) always. A realistic range for a tossed
basketball is 0-3 rev/s of backspin (docs/reproduction.md, "Spin").

JSON Lines: one throw a line in the format of ``ballcatch catch --throw`` (`Throw.to_dict`).
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
from pydantic import ConfigDict, Field, Strict, ValidationError, model_validator

from ballcatch.atomic import write_atomic
from ballcatch.config import ConfigError, InputModel, from_validation_error, invalid, read_input
from ballcatch.sim.throws import (
    AIM_HIGH,
    AIM_LOW,
    FLIGHT_TIME,
    RELEASE_HIGH,
    RELEASE_LOW,
    Array,
    Throw,
    ThrowError,
    aimed_throw,
    read_json,
    throw_from_dict,
)

KINDS = ("aimed", "arrival")
#: The largest spin rate a distribution may draw, rev/s (188 rad/s, within
#: `ballcatch.sim.throws.MAX_SPIN`).
MAX_SPIN_RPS = 30.0


@dataclass(frozen=True)
class ThrowDistribution:
    """Parameters of a throw distribution (module docstring); boxes are (low, high) corners in
    the world frame, m; times in s; speeds in m/s; angles in degrees.

    Attributes:
        name: what it is called (``paper``, ``close`` or a user's).
        kind: ``aimed`` or ``arrival``.
        aim_low, aim_high: the box of aim points.
        flight_time: (low, high) flight time from release to the aim.
        release_low, release_high: the release box (``aimed``).
        speed: (low, high) speed at the aim (``arrival``).
        descent_deg: (low, high) angle of the velocity below the horizontal at the aim
            (``arrival``).
        heading_deg: largest turn of the horizontal velocity away from -y (``arrival``).
        gravity: m/s^2.
        spin_rps: (low, high) spin rate, rev/s, or None for throws without spin.
        spin_tilt_deg: largest tilt of the spin axis out of the horizontal backspin axis,
            about the direction of flight (with ``spin_rps``).
    """

    name: str
    kind: str
    aim_low: tuple[float, float, float]
    aim_high: tuple[float, float, float]
    flight_time: tuple[float, float]
    release_low: tuple[float, float, float] | None = None
    release_high: tuple[float, float, float] | None = None
    speed: tuple[float, float] | None = None
    descent_deg: tuple[float, float] | None = None
    heading_deg: float = 0.0
    gravity: float = 9.81
    spin_rps: tuple[float, float] | None = None
    spin_tilt_deg: float = 0.0

    def __post_init__(self) -> None:
        _validated({f.name: getattr(self, f.name) for f in dataclasses.fields(self)})

    def throw(self, seed: int, index: int) -> Throw:
        """Throw ``index`` of the distribution drawn with ``seed`` (with its spin, if any)."""
        throw = self._release(seed, index)
        if self.spin_rps is None:
            return throw
        rng = np.random.default_rng(np.random.SeedSequence([seed, index, 1]))
        rate = 2.0 * np.pi * rng.uniform(*self.spin_rps)
        tilt = np.deg2rad(rng.uniform(-self.spin_tilt_deg, self.spin_tilt_deg))
        return dataclasses.replace(
            throw, angular_velocity=rate * spin_axis(throw.velocity, float(tilt))
        )

    def _release(self, seed: int, index: int) -> Throw:
        rng = np.random.default_rng(np.random.SeedSequence([seed, index]))
        g = np.array([0.0, 0.0, -self.gravity])
        aim = rng.uniform(self.aim_low, self.aim_high)
        T = rng.uniform(*self.flight_time)
        if self.kind == "aimed":
            release = rng.uniform(self.release_low, self.release_high)
            return aimed_throw(release, aim, T, self.gravity)
        speed = rng.uniform(*self.speed)
        descent = np.deg2rad(rng.uniform(*self.descent_deg))
        heading = np.deg2rad(rng.uniform(-self.heading_deg, self.heading_deg))
        horizontal = np.array([np.sin(heading), -np.cos(heading), 0.0])
        v_aim = speed * (np.cos(descent) * horizontal + np.array([0.0, 0.0, -np.sin(descent)]))
        release = aim - v_aim * T + 0.5 * g * T**2
        if release[2] < 0.3:  # would start at the floor or below it: fly less long
            T = _flight_time_above_floor(aim, v_aim, g, T)
            release = aim - v_aim * T + 0.5 * g * T**2
        return Throw(release, v_aim - g * T)

    def sample(self, n: int, seed: int) -> list[Throw]:
        """Throws 0 .. n-1 with ``seed``."""
        if n < 0:
            raise ValueError(f"n: must be >= 0, got {n}")
        return [self.throw(seed, i) for i in range(n)]

    def to_dict(self) -> dict:
        """The JSON form; the spin fields only when set (a spin-free one's is as before)."""
        data = {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(self).items()}
        if self.spin_rps is None:
            del data["spin_rps"]
        if self.spin_tilt_deg == 0.0:
            del data["spin_tilt_deg"]
        return data

    @classmethod
    def from_dict(cls, data: object, file: str | None = None) -> ThrowDistribution:
        """From the JSON form (`to_dict`, schema `DistributionModel`); raises `ConfigError`
        naming the field (and ``file``)."""
        if not isinstance(data, dict):
            raise ConfigError("", f"expected a JSON object, got {type(data).__name__}", file)
        return cls(**dict(_validated(data, file)))


_Coordinate = Annotated[float, Strict(), Field(ge=-100.0, le=100.0)]  # m
_Point = tuple[_Coordinate, _Coordinate, _Coordinate]
_Time = Annotated[float, Strict(), Field(gt=0.0, le=10.0)]  # s
_Speed = Annotated[float, Strict(), Field(ge=0.0, le=50.0)]  # m/s
_Descent = Annotated[float, Strict(), Field(ge=-90.0, le=90.0)]  # deg
_SpinRate = Annotated[float, Strict(), Field(ge=0.0, le=MAX_SPIN_RPS)]  # rev/s


class DistributionModel(InputModel):
    """The schema of a distribution (`ThrowDistribution`, its JSON form): frozen, no unknown
    fields, numbers only (no NaN or inf), points within 100 m of the origin, flight times in
    (0, 10] s, speeds in [0, 50] m/s, descents in [-90, 90] deg, headings in [0, 180] deg,
    gravity in (0, 50] m/s^2, spin rates in [0, 30] rev/s, spin tilts in [0, 180] deg; across
    fields, what a kind needs and low <= high of each range."""

    model_config = ConfigDict(allow_inf_nan=False)

    name: Annotated[str, Strict(), Field(min_length=1, max_length=200)]
    kind: Literal["aimed", "arrival"]
    aim_low: _Point
    aim_high: _Point
    flight_time: tuple[_Time, _Time]
    release_low: _Point | None = None
    release_high: _Point | None = None
    speed: tuple[_Speed, _Speed] | None = None
    descent_deg: tuple[_Descent, _Descent] | None = None
    heading_deg: Annotated[float, Strict(), Field(ge=0.0, le=180.0)] = 0.0
    gravity: Annotated[float, Strict(), Field(gt=0.0, le=50.0)] = 9.81
    spin_rps: tuple[_SpinRate, _SpinRate] | None = None
    spin_tilt_deg: Annotated[float, Strict(), Field(ge=0.0, le=180.0)] = 0.0

    @model_validator(mode="after")
    def _across(self) -> DistributionModel:
        needed = (
            ("release_low", "release_high") if self.kind == "aimed" else ("speed", "descent_deg")
        )
        for name in needed:
            if getattr(self, name) is None:
                invalid(f"needed for a distribution of kind {self.kind!r}", name)
        ranges = [("flight_time", self.flight_time), ("speed", self.speed),
                  ("descent_deg", self.descent_deg), ("spin_rps", self.spin_rps)]  # fmt: skip
        ranges += [
            (
                f"{a}_low/{a}_high[{k}]",
                (getattr(self, f"{a}_low")[k], getattr(self, f"{a}_high")[k]),
            )
            for a in ("aim", "release")
            if getattr(self, f"{a}_low") is not None
            for k in range(3)
        ]
        for name, pair in ranges:
            if pair is not None and not pair[0] <= pair[1]:
                invalid(f"expected low <= high, finite, got {pair}", name)
        return self


def _validated(data: dict, file: str | None = None) -> DistributionModel:
    """``data`` (a distribution's fields) validated by `DistributionModel`; `ConfigError`
    naming the field (and ``file``) if not valid."""
    try:
        return DistributionModel.model_validate(data)
    except ValidationError as error:
        raise from_validation_error(
            error, file=file, known=DistributionModel.model_fields
        ) from None


def load_distribution(path: str | Path) -> ThrowDistribution:
    """Read a distribution's JSON file; errors name the file and the field."""
    return ThrowDistribution.from_dict(read_json(path), str(Path(path)))


def spin_axis(velocity: Array, tilt: float = 0.0) -> Array:
    """Unit spin axis (3,) for a ball released with ``velocity`` (3,) m/s: the backspin axis
    b = v_h x z / |v_h x z| (v_h: the horizontal part of v; -x for a throw along -y, so that
    omega x v points up) turned by ``tilt`` rad about the direction of flight towards +z:
    cos(tilt) b + sin(tilt) z. A vertical release (no horizontal part) takes the -y throw's."""
    horizontal = np.array([velocity[0], velocity[1], 0.0])
    b = np.cross(horizontal, [0.0, 0.0, 1.0])
    norm = np.linalg.norm(b)
    b = b / norm if norm > 1e-9 else np.array([-1.0, 0.0, 0.0])
    return np.cos(tilt) * b + np.sin(tilt) * np.array([0.0, 0.0, 1.0])


def _flight_time_above_floor(aim, v_aim, g, T: float) -> float:
    """The longest flight time <= T whose release point lies at least 0.3 m above the floor."""
    for t in np.linspace(T, 0.05, 200):
        if (aim - v_aim * t + 0.5 * g * t**2)[2] >= 0.3:
            return float(t)
    return 0.05


#: The paper's thrower: a person about 3 m in front of the robot (release 2.3-2.6 m in front of
#: its base, 1.2-1.6 m high) throwing at the catch region, 0.6-0.9 s of flight.
PAPER = ThrowDistribution(
    name="paper",
    kind="aimed",
    aim_low=tuple(AIM_LOW),
    aim_high=tuple(AIM_HIGH),
    flight_time=FLIGHT_TIME,
    release_low=tuple(RELEASE_LOW),
    release_high=tuple(RELEASE_HIGH),
)

#: Tosses from close by, like the default throws: 2.3-3.2 m/s at the catch, 60-80 deg steep.
CLOSE = ThrowDistribution(
    name="close",
    kind="arrival",
    aim_low=(0.45, 0.2, 0.85),
    aim_high=(0.55, 0.4, 1.05),
    flight_time=(0.5, 0.7),
    speed=(2.3, 3.2),
    descent_deg=(60.0, 80.0),
    heading_deg=5.0,
)

#: A person's toss (issue 28): from 1.2-3.1 m in front of the catch region and 0.4-2.1 m high
#: (5-95 %), arriving at 3.5-6.5 m/s 35-60 deg steep, spinning at 0.5-3 rev/s, mostly backspin
#: (the axis tilted up to 25 deg, which adds some sidespin). Its scenario, `configs/human.toml`,
#: turns the plant's Magnus force and spin decay on.
HUMAN = ThrowDistribution(
    name="human",
    kind="arrival",
    aim_low=tuple(AIM_LOW),
    aim_high=tuple(AIM_HIGH),
    flight_time=(0.45, 0.75),
    speed=(3.5, 6.5),
    descent_deg=(35.0, 60.0),
    heading_deg=10.0,
    spin_rps=(0.5, 3.0),
    spin_tilt_deg=25.0,
)

DISTRIBUTIONS = {d.name: d for d in (PAPER, CLOSE, HUMAN)}


def write_throws(throws: list[Throw], path: str | Path) -> None:
    """Write throws as JSON Lines, one a line."""
    write_atomic(path, "".join(json.dumps(t.to_dict()) + "\n" for t in throws))


def read_throws(path: str | Path) -> list[Throw]:
    """Read a JSON Lines file of throws; errors name the line and the field (`ThrowError`;
    OSError for a file that cannot be read)."""
    path = Path(path)
    raw = read_input(path)
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as error:
        raise ThrowError(str(path), f"not a UTF-8 text file (byte {error.start})") from None
    throws = []
    for number, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        where = f"{path}:{number}"
        try:
            data = json.loads(line)
        except json.JSONDecodeError as error:
            raise ThrowError(where, f"not valid JSON ({error.msg})") from None
        except RecursionError:
            raise ThrowError(where, "not valid JSON (nested too deeply)") from None
        except ValueError as error:  # an integer of more digits than Python converts
            raise ThrowError(where, f"not valid JSON ({str(error).partition(';')[0]})") from None
        throws.append(throw_from_dict(data, where))
    if not throws:
        raise ThrowError(str(path), "holds no throws")
    return throws
