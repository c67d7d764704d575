"""Scenario configuration: typed, frozen, validated dataclasses with TOML load/save.

Every physical parameter of the default ball-catching scenario lives here. Units are SI
(m, kg, s, rad, N) unless a field says otherwise (px, Hz).

Validation is generic: each field's type comes from its annotation and its range from
``dataclasses.field(metadata=...)`` (keys ``min``, ``min_exclusive``, ``max``, ``max_exclusive``).
One validator walks ``dataclasses.fields()`` in ``__post_init__``, so the checks run for
``config_from_dict``, ``load_config``, direct construction and ``dataclasses.replace`` alike.
Errors are :class:`ConfigError` and name the dotted field path, e.g. ``ball.radius``.

Typical use::

    cfg = load_config("scenario.toml")          # missing sections/keys take defaults
    cfg = dataclasses.replace(cfg, seed=3)
    save_config(cfg, "scenario_seed3.toml")
"""

from __future__ import annotations

import dataclasses
import functools
import math
import numbers
import os
import re
import reprlib
import stat
import tomllib
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar

import tomli_w

__all__ = [
    "BallConfig",
    "CameraConfig",
    "CatchRegionConfig",
    "CatchingConfig",
    "ConfigError",
    "ControllerConfig",
    "EstimationConfig",
    "InputError",
    "PerceptionConfig",
    "PlanningConfig",
    "RobotConfig",
    "SafetyConfig",
    "ScenarioConfig",
    "Section",
    "WorldConfig",
    "config_from_dict",
    "config_to_dict",
    "from_validation_error",
    "load_config",
    "read_input",
    "read_toml",
    "save_config",
]

_INT64_MAX = 2**63 - 1  # TOML integers are signed 64-bit
_WORLD = 100.0  # m: the largest distance from the world origin a position may have
_MAX_LIST = 100  # the most items a list field (strategies, exit speeds) may hold
_MAX_GRID = 2_000_000  # the most poses of the catch region's table (the default: 120 k, 20 s)


class InputError(ValueError):
    """Base of every error that a user's input (a file or a flag) can cause.

    `ballcatch.cli.main` turns each into exit status 2 and one line ``ballcatch: error: ...``;
    the kin are :class:`ConfigError` (and `ballcatch.sim.throws.ThrowError`),
    `ballcatch.perception.calibration.CalibrationError`, `ballcatch.recordings.RecordingError`
    and `ballcatch.perception.video.VideoError`.
    """


class ConfigError(InputError):
    """Invalid configuration value, key or file.

    Attributes:
        field_path: dotted path of the offending field, e.g. ``"ball.radius"`` ("" if none).
        reason: what is wrong, e.g. ``"must be > 0, got -0.1"``.
        file: the TOML file being read, or None.

    ``str(err)`` is ``"[file: ]field_path: reason"``.
    """

    def __init__(self, field_path: str, reason: str, file: str | None = None) -> None:
        super().__init__(field_path, reason, file)
        self.field_path = field_path
        self.reason = reason
        self.file = file

    def __str__(self) -> str:
        parts = [p for p in (self.file, self.field_path, self.reason) if p]
        return ": ".join(parts)


def bounded(
    default: Any,
    *,
    gt: float | None = None,
    ge: float | None = None,
    lt: float | None = None,
    le: float | None = None,
    cap: float | None = None,
) -> Any:
    """A dataclass field with a default and range limits stored in its metadata.

    ``cap`` is a sanity limit above a one-sided range (``gt``/``ge``): the largest value that
    is physically plausible (a ball radius of 3 m, gravity of 1e12) and that the simulation
    handles; it is reported on its own ("must be <= 0.5, got 3").
    """
    if (gt is not None and ge is not None) or (lt is not None and le is not None):
        raise TypeError("give at most one lower (gt/ge) and one upper (lt/le) bound")
    meta: dict[str, Any] = {}
    if gt is not None or ge is not None:
        meta["min"] = gt if gt is not None else ge
        meta["min_exclusive"] = gt is not None
    if lt is not None or le is not None:
        meta["max"] = lt if lt is not None else le
        meta["max_exclusive"] = lt is not None
    if cap is not None:
        meta["cap"] = cap
    return field(default=default, metadata=meta)


def one_of(default: str, *choices: str) -> Any:
    """A string field with a default that must be one of ``choices`` (default included)."""
    return field(default=default, metadata={"choices": (default, *choices)})


def field_choices(section: type, name: str) -> tuple[str, ...]:
    """The choices of a section's `one_of` field (``field_choices(EstimationConfig,
    "estimator")``)."""
    import dataclasses

    return next(f.metadata["choices"] for f in dataclasses.fields(section) if f.name == name)


# --------------------------------------------------------------------------------------------
# Generic validation
# --------------------------------------------------------------------------------------------


def _fmt(x: float) -> str:
    """Compact number formatting for messages: 0.0 -> '0', 0.01 -> '0.01', nan -> 'nan'."""
    if isinstance(x, float) and x.is_integer():
        return str(int(x))
    return repr(x)


def _describe(value: Any) -> str:
    return f"{type(value).__name__} {reprlib.repr(value)}"


def _range_text(meta: Mapping[str, Any]) -> str | None:
    """Human form of a field's limits: '> 0', '<= 0.01', 'in (0, 1)', 'in [0, 1)'."""
    lo, hi = meta.get("min"), meta.get("max")
    lo_ex, hi_ex = meta.get("min_exclusive", False), meta.get("max_exclusive", False)
    if lo is not None and hi is not None:
        return f"in {'(' if lo_ex else '['}{_fmt(lo)}, {_fmt(hi)}{')' if hi_ex else ']'}"
    if lo is not None:
        return f"{'>' if lo_ex else '>='} {_fmt(lo)}"
    if hi is not None:
        return f"{'<' if hi_ex else '<='} {_fmt(hi)}"
    return None


def _in_range(x: float, meta: Mapping[str, Any]) -> bool:
    lo, hi = meta.get("min"), meta.get("max")
    if lo is not None and (x <= lo if meta.get("min_exclusive") else x < lo):
        return False
    return hi is None or (x < hi if meta.get("max_exclusive") else x <= hi)


def _as_float(value: Any, path: str) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ConfigError(path, f"expected a number, got {_describe(value)}")
    try:
        x = float(value)
    except OverflowError:  # an integer beyond any float
        raise ConfigError(path, f"must be finite, got {_describe(value)}") from None
    if not math.isfinite(x):
        raise ConfigError(path, f"must be finite, got {_fmt(x)}")
    return x


def _as_int(value: Any, path: str) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ConfigError(path, f"expected an integer, got {_describe(value)}")
    if isinstance(value, numbers.Integral):
        return int(value)
    if not float(value).is_integer():
        raise ConfigError(path, f"expected an integer, got {_describe(value)}")
    return int(value)


def _coerce(value: Any, tp: Any, path: str) -> Any:
    """Check ``value`` against annotation ``tp``; return it converted (int->float, list->tuple)."""
    if tp is float:
        return _as_float(value, path)
    if tp is int:
        return _as_int(value, path)
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(path, f"expected true or false, got {_describe(value)}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(path, f"expected a string, got {_describe(value)}")
        if not value:
            raise ConfigError(path, "must not be empty")
        return value
    if typing.get_origin(tp) is tuple:
        args = typing.get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:  # tuple[X, ...]: any length
            if not isinstance(value, (list, tuple)):
                raise ConfigError(path, f"expected a list, got {_describe(value)}")
            if len(value) > _MAX_LIST:
                raise ConfigError(path, f"must hold at most {_MAX_LIST} items, got {len(value)}")
            return tuple(_coerce(v, args[0], f"{path}[{i}]") for i, v in enumerate(value))
        if not isinstance(value, (list, tuple)):
            raise ConfigError(path, f"expected {len(args)} numbers, got {_describe(value)}")
        if len(value) != len(args):
            raise ConfigError(path, f"expected {len(args)} numbers, got {len(value)}")
        return tuple(
            _coerce(v, t, f"{path}[{i}]") for i, (v, t) in enumerate(zip(value, args, strict=True))
        )
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, tp):
            raise ConfigError(path, f"expected {tp.__name__}, got {_describe(value)}")
        return value
    raise TypeError(f"{path}: unsupported field type {tp!r}")  # programming error, not config


@functools.cache
def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _join(prefix: str, name: str) -> str:
    return f"{prefix}.{name}" if prefix else name


class Section:
    """Mixin: validate and normalise all dataclass fields after construction.

    ``_section`` is the TOML table name, used as the prefix of error paths. Other modules use
    it for their own frozen parameter sets (e.g. `ballcatch.sim.synthetic.SyntheticImageConfig`)
    so that they validate the same way.
    """

    _section: ClassVar[str] = ""

    def __post_init__(self) -> None:
        hints = _hints(type(self))
        for f in dataclasses.fields(self):  # type: ignore[arg-type]
            path = _join(self._section, f.name)
            value = _coerce(getattr(self, f.name), hints[f.name], path)
            choices = f.metadata.get("choices")
            if choices is not None and value not in choices:
                raise ConfigError(path, f"must be one of {', '.join(choices)}, got {value!r}")
            limits = _range_text(f.metadata)
            if limits is not None:
                items = value if isinstance(value, tuple) else (value,)
                for x in items:
                    if not _in_range(x, f.metadata):
                        raise ConfigError(path, f"must be {limits}, got {_fmt(x)}")
            cap = f.metadata.get("cap")
            if cap is not None:
                for x in value if isinstance(value, tuple) else (value,):
                    if x > cap:
                        raise ConfigError(path, f"must be <= {_fmt(cap)}, got {_fmt(x)}")
            object.__setattr__(self, f.name, value)  # frozen: store converted value


# --------------------------------------------------------------------------------------------
# pydantic models (throw files, distributions): their errors as ConfigError
# --------------------------------------------------------------------------------------------

_COMPARISONS = {"gt": ">", "ge": ">=", "lt": "<", "le": "<="}


def _loc_path(prefix: str, loc: tuple[Any, ...]) -> str:
    path = prefix
    for part in loc:
        path = f"{path}[{part}]" if isinstance(part, int) else _join(path, str(part))
    return path


def from_validation_error(
    error: Any,
    *,
    prefix: str = "",
    file: str | None = None,
    known: typing.Iterable[str] = (),
    kind: type[ConfigError] | None = None,
) -> ConfigError:
    """The first error of a pydantic ``ValidationError`` as a :class:`ConfigError` (or the
    subclass ``kind``): ``field_path`` is ``prefix`` and the error's location, dotted, with
    ``[i]`` for list items; ``reason`` says what is wrong in this module's words ("missing",
    "must be > 0, got -1", "must be finite, got nan", "unknown field 'x' (known: ...)")."""
    errors = error.errors(include_url=False)
    # an unknown key first: it often explains a missing one (a misspelt name)
    first = next((e for e in errors if e["type"] == "extra_forbidden"), errors[0])
    loc, kind_name, value = tuple(first["loc"]), first["type"], first.get("input")
    ctx = first.get("ctx") or {}
    path = _loc_path(prefix, loc)
    if kind_name == "missing":
        reason = "missing"
    elif kind_name == "extra_forbidden":
        path = _loc_path(prefix, loc[:-1])
        names = ", ".join(known)
        reason = f"unknown field {loc[-1]!r}" + (f" (known: {names})" if names else "")
    elif kind_name == "finite_number":
        reason = f"must be finite, got {value}"
    elif kind_name in ("greater_than", "greater_than_equal", "less_than", "less_than_equal"):
        ((op, limit),) = ((k, v) for k, v in ctx.items() if k in _COMPARISONS)
        got = _fmt(value) if isinstance(value, numbers.Real) else reprlib.repr(value)
        reason = f"must be {_COMPARISONS[op]} {_fmt(limit)}, got {got}"
    elif kind_name in ("value_error", "assertion_error"):
        reason = str(ctx.get("error", first["msg"]))
    else:
        msg = first["msg"]
        reason = f"{msg[:1].lower()}{msg[1:]}, got {_describe(value)}"
    return (kind or ConfigError)(path, reason, file=file)


# --------------------------------------------------------------------------------------------
# Sections
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class RobotConfig(Section):
    """Robot arm and its sensors.

    Attributes:
        name: robot model folder name (under the package's robot models: ``rx90b``,
            ``tx90``; `ballcatch.robot.model.known_robots`).
        kinematics: the kinematics solver (`ballcatch.robot.solver`): ``auto`` (closed form
            where the arm has a spherical wrist of the supported structure, else numerical),
            ``analytic`` or ``numerical`` (damped least squares on the model's chain; any
            six-hinge arm, slower: about 0.7 ms per pose for all IK branches).
        mass_mismatch: controller-model link masses are scaled by ``1 + U(-m, m)``; in [0, 1).
        inertia_mismatch: controller-model link inertias are scaled by ``1 + U(-m, m)``; in [0, 1).
        encoder_position_noise: joint encoder position noise std, rad, >= 0.
        encoder_velocity_noise: joint encoder velocity noise std, rad/s, >= 0.
        ft_force_noise: wrist force/torque sensor force noise std per reading, N, >= 0.
        ft_torque_noise: wrist force/torque sensor torque noise std per reading, N m, >= 0.
        ft_force_bias, ft_torque_bias: std of the sensor's constant offset in each episode
            (what is left of drift after the tare before the throw), N and N m, >= 0.
        end_effector: ``"rigid"`` (the plate on the F/T sensor on the flange, the paper's) or
            ``"compliant"`` (the plate on a sprung, damped linear guide along its normal:
            `ballcatch.robot.mount`, the robot model's README).
        mount_stiffness: spring rate of the compliant mount along the normal, N/m, > 0.
        mount_damping: its viscous damping, N s/m, >= 0.
        mount_travel: how far the plate can be pushed in from where it rests normal-up, m, > 0.
        mount_moving_mass: what the spring carries, kg, > 0: the compliant end effector's own,
            lighter plate (the same radius) and the guide's carriage. The F/T sensor sits on
            the flange, before the spring, so its mass does not move with the plate.
        mount_tilt_stiffness: stiffness of two tilt axes of the mount (about the plate's x and
            y through the sensor face), N m/rad; 0 (default) leaves them out (rigid in tilt).
        mount_tilt_damping: their damping, N m s/rad, >= 0.

    The F/T defaults are those of an ATI Gamma-class sensor (SI-65-5 calibration: resolution
    1/80 N and 1/1333 N m), its 1 kHz readings taken as noisy by about two counts; the bias is
    a tenth of a newton (docs/catching.md, "Sensors").
    """

    _section: ClassVar[str] = "robot"

    name: str = "rx90b"
    kinematics: str = one_of("auto", "analytic", "numerical")
    mass_mismatch: float = bounded(0.05, ge=0.0, lt=1.0)
    inertia_mismatch: float = bounded(0.05, ge=0.0, lt=1.0)
    encoder_position_noise: float = bounded(0.0, ge=0.0)  # rad
    encoder_velocity_noise: float = bounded(0.0, ge=0.0)  # rad/s
    ft_force_noise: float = bounded(0.025, ge=0.0)  # N
    ft_torque_noise: float = bounded(0.0015, ge=0.0)  # N m
    ft_force_bias: float = bounded(0.1, ge=0.0)  # N
    ft_torque_bias: float = bounded(0.005, ge=0.0)  # N m
    end_effector: str = one_of("rigid", "compliant")
    mount_stiffness: float = bounded(1000.0, gt=0.0)  # N/m
    mount_damping: float = bounded(60.0, ge=0.0)  # N s/m
    mount_travel: float = bounded(0.06, gt=0.0, le=0.2)  # m
    mount_moving_mass: float = bounded(0.6, gt=0.0)  # kg
    mount_tilt_stiffness: float = bounded(0.0, ge=0.0)  # N m/rad
    mount_tilt_damping: float = bounded(0.0, ge=0.0)  # N m s/rad

    def __post_init__(self) -> None:
        super().__post_init__()
        if not re.fullmatch(r"[A-Za-z0-9_][A-Za-z0-9_.-]*", self.name) or ".." in self.name:
            raise ConfigError(
                "robot.name", f"must be a robot model folder name (e.g. rx90b), got {self.name!r}"
            )


@dataclass(frozen=True)
class BallConfig(Section):
    """The ball; defaults are a size-7 basketball.

    Attributes:
        radius: m, > 0 (size 7: 0.119 m).
        mass: kg, > 0 (size 7: 0.62 kg).
        hollow: True for thin-shell inertia ``2/3 m r^2``, False for solid ``2/5 m r^2``.
        drag_coefficient: aerodynamic drag coefficient C_d, dimensionless, >= 0.
        restitution_plate: coefficient of restitution c_r against the plate, in (0, 1)
            (paper, appendix A2).
        restitution_floor: coefficient of restitution against the floor, in (0, 1).
        sliding_friction: Coulomb sliding friction coefficient, dimensionless, >= 0.
        torsional_friction: MuJoCo torsional friction, m, >= 0.
        rolling_friction: MuJoCo rolling friction, m, >= 0.
        contact_time: duration of an impact, s, > 0 (a basketball on a hard surface: 10-20 ms);
            the plant's timestep must resolve it with at least 8 steps.
        spin: Magnus lift and spin decay on the ball in the plant on/off (off: the plant's
            ball feels gravity, drag and contacts only, as before). The controller side never
            reads it (it assumes a spin-free ball); only the plant and the evaluation do.
        lift_slope: a of the lift coefficient C_L(S) = a S / (1 + a S / C_L,max) with spin
            parameter S = r |omega| / |v|: dC_L/dS at S = 0, dimensionless, >= 0.
        lift_max: C_L,max, the lift coefficient C_L tends to at large S, dimensionless, > 0.
        spin_decay_time: tau of the exponential spin decay omega(t) = omega_0 exp(-t / tau)
            (an aerodynamic torque -I omega / tau), s, > 0.
        plant_drag_scale: the plant's drag constant is this factor times the one of this ball
            (`ballcatch.ball.drag_constant`), dimensionless, > 0; the controller side keeps
            assuming the configured ball (for studies of a model mismatch).
    """

    _section: ClassVar[str] = "ball"

    radius: float = bounded(0.119, gt=0.0, cap=0.5)  # m
    mass: float = bounded(0.62, gt=0.0, cap=20.0)  # kg
    hollow: bool = True
    drag_coefficient: float = bounded(0.5, ge=0.0)
    restitution_plate: float = bounded(0.8, gt=0.0, lt=1.0)
    restitution_floor: float = bounded(0.85, gt=0.0, lt=1.0)
    sliding_friction: float = bounded(0.8, ge=0.0)
    torsional_friction: float = bounded(0.005, ge=0.0)  # m
    rolling_friction: float = bounded(0.0005, ge=0.0)  # m
    contact_time: float = bounded(0.012, gt=0.0, cap=0.5)  # s
    spin: bool = False
    lift_slope: float = bounded(1.0, ge=0.0, cap=10.0)
    lift_max: float = bounded(0.5, gt=0.0, cap=2.0)
    spin_decay_time: float = bounded(30.0, gt=0.0, cap=1e9)  # s
    plant_drag_scale: float = bounded(1.0, gt=0.0, cap=10.0)


@dataclass(frozen=True)
class WorldConfig(Section):
    """Simulation world.

    Attributes:
        timestep: physics integration step, s, in (0, 0.01].
        gravity: gravitational acceleration magnitude, m/s^2, > 0, acting along -z.
        air_density: kg/m^3, >= 0.
        drag: quadratic air drag on the ball on/off.
    """

    _section: ClassVar[str] = "world"

    timestep: float = bounded(0.0005, ge=1e-5, le=0.01)  # s
    gravity: float = bounded(9.81, gt=0.0, cap=50.0)  # m/s^2
    air_density: float = bounded(1.2, ge=0.0, cap=100.0)  # kg/m^3
    drag: bool = True


@dataclass(frozen=True)
class CameraConfig(Section):
    """Stereo camera pair (paper, section II-B).

    The two cameras sit on a horizontal baseline parallel to the world x axis, centred at
    ``(baseline_centre_x, baseline_y, height_z)``, both verging on ``fixation_point``.

    Attributes:
        width: image width, px, > 0.
        height: image height, px, > 0.
        focal_length_px: focal length, px, > 0 (8 mm lens on 12 um pixels: 8e-3 / 12e-6).
        rate_hz: frame rate, Hz, > 0.
        latency: capture-to-arrival latency of a ball measurement at the controller, s, >= 0
            (exposure readout, image processing, network; the paper's figure is not given).
        baseline: distance between the two camera centres, m, > 0.
        baseline_y: world y of the baseline, m (paper: baseline 3.5 m from the robot base).
        baseline_centre_x: world x of the baseline centre, m.
        height_z: world z of the cameras, m.
        fixation_point: point both optical axes pass through, m, world frame.
        pixel_noise: image-point measurement noise std, px, >= 0.
    """

    _section: ClassVar[str] = "cameras"

    width: int = bounded(1280, gt=0, cap=16384)  # px
    height: int = bounded(1024, gt=0, cap=16384)  # px
    focal_length_px: float = bounded(667.0, gt=0.0, cap=1e6)  # px
    rate_hz: float = bounded(150.0, gt=0.0, cap=10_000.0)  # Hz
    latency: float = bounded(0.010, ge=0.0, cap=1.0)  # s
    baseline: float = bounded(2.0, gt=0.0, cap=_WORLD)  # m
    baseline_y: float = bounded(3.5, ge=-_WORLD, le=_WORLD)  # m
    baseline_centre_x: float = bounded(0.5, ge=-_WORLD, le=_WORLD)  # m
    height_z: float = bounded(1.5, ge=-_WORLD, le=_WORLD)  # m
    fixation_point: tuple[float, float, float] = bounded((0.5, 0.5, 0.8), ge=-_WORLD, le=_WORLD)
    pixel_noise: float = bounded(0.5, ge=0.0, cap=100.0)  # px


@dataclass(frozen=True)
class PerceptionConfig(Section):
    """Ball perception: image source, colour tracker, triangulation, timing, TCP link.

    Attributes:
        source: ``ideal`` (projected centre + pixel noise, no image), ``synthetic`` (OpenCV
            image synthesizer) or ``rendered`` (MuJoCo offscreen rendering).
        latency_jitter: extra latency drawn from U(0, jitter) per measurement, s, >= 0.
        drop_probability: probability that a frame pair is lost, in [0, 1).
        hsv_low, hsv_high: OpenCV HSV threshold of the ball's colour (H in 0..179).
        window_size: side of the search window after a detection, px (paper: 180).
        min_blob_area, max_blob_area: plausible ball area in the image, px.
        min_fill_ratio, max_fill_ratio: blob area over its bounding-box area (a disc: pi/4 =
            0.785, an upright box: 1), in (0, 1].
        max_aspect_ratio: longer over shorter bounding-box side, >= 1.
        max_epipolar_error: largest distance of a match from its epipolar line, px, > 0.
        max_size_mismatch: largest ratio between a blob's area and the area the ball would have
            at the triangulated position (either way), >= 1.
        floor_height: world z of the floor, m: with a registered rig, a triangulated ball
            centre less than 0.75 ball radii above it is refused (a ball-coloured object on the
            floor, not the ball).
        correct_sphere_centroid: shift image centroids onto the projected ball centre.
        synthetic_noise, synthetic_clutter, synthetic_distractors: for the ``synthetic``
            source: sensor noise (grey levels), shapes of other colours in the background,
            ball-coloured boxes and cones on the floor.
        link_host, link_port: the controller's measurement server (TCP).
    """

    _section: ClassVar[str] = "perception"

    source: str = one_of("ideal", "synthetic", "rendered")
    latency_jitter: float = bounded(0.002, ge=0.0, cap=1.0)  # s
    drop_probability: float = bounded(0.0, ge=0.0, lt=1.0)
    hsv_low: tuple[int, int, int] = bounded((0, 120, 50), ge=0, le=255)
    hsv_high: tuple[int, int, int] = bounded((16, 255, 255), ge=0, le=255)
    window_size: int = bounded(180, ge=16, cap=16384)  # px
    min_blob_area: int = bounded(100, gt=0, cap=16384**2)  # px
    max_blob_area: int = bounded(60_000, gt=0, cap=16384**2)  # px
    min_fill_ratio: float = bounded(0.55, gt=0.0, le=1.0)
    max_fill_ratio: float = bounded(0.9, gt=0.0, le=1.0)
    max_aspect_ratio: float = bounded(1.6, ge=1.0)
    max_epipolar_error: float = bounded(3.0, gt=0.0)  # px
    max_size_mismatch: float = bounded(1.6, ge=1.0)
    floor_height: float = bounded(0.0, ge=-_WORLD, le=_WORLD)  # m
    correct_sphere_centroid: bool = True
    synthetic_noise: float = bounded(2.0, ge=0.0)  # grey levels
    synthetic_clutter: int = bounded(0, ge=0, cap=1000)
    synthetic_distractors: int = bounded(0, ge=0, cap=1000)
    link_host: str = "127.0.0.1"
    link_port: int = bounded(47474, ge=0, le=65535)

    def __post_init__(self) -> None:
        super().__post_init__()
        for low, high in (("min_blob_area", "max_blob_area"), ("min_fill_ratio", "max_fill_ratio")):
            if getattr(self, low) > getattr(self, high):
                raise ConfigError(
                    f"perception.{low}",
                    f"must be <= perception.{high} = {_fmt(getattr(self, high))}, "
                    f"got {_fmt(getattr(self, low))}",
                )
        for k, (low, high) in enumerate(zip(self.hsv_low, self.hsv_high, strict=True)):
            if low > high:
                raise ConfigError(
                    f"perception.hsv_low[{k}]", f"must be <= hsv_high[{k}] = {high}, got {low}"
                )


@dataclass(frozen=True)
class EstimationConfig(Section):
    """Throw trigger and trajectory estimator (paper III-B, IV-A).

    Attributes:
        estimator: ``drag_ekf`` (quadratic drag, covariance, gating, keeps updating) or ``rls``
            (the paper's recursive least squares, eq. 1-3, frozen at t_b) or ``drag_ekf_k`` (the
            drag EKF with the drag constant in its state, prior from ``[ball]``).
        sample_period: T_s = t_b - t_a, s, > 0 (paper: 100 ms, and 50 ms as the second case).
        trigger: ``height`` (the paper's) or ``gravity`` (vertical acceleration matches -g).
        trigger_height: threshold of the height trigger, m (paper: 0.5).
        measurement_std: (3,) position noise per world axis assumed by the EKF, m.
        accel_noise: the EKF's white acceleration noise, m/s^2/sqrt(Hz), >= 0.
        gate_chi2: the EKF's Mahalanobis gate (squared; 16.27 = 99.9 % for 3 dof), > 0.
        reinit_after_rejections: this many gated measurements in a row re-start the estimator
            from fresh measurements (a bounce), >= 1.
    """

    _section: ClassVar[str] = "estimation"

    estimator: str = one_of("drag_ekf", "rls", "drag_ekf_k")
    sample_period: float = bounded(0.1, gt=0.0, cap=5.0)  # s
    trigger: str = one_of("height", "gravity")
    trigger_height: float = bounded(0.5, ge=-_WORLD, le=_WORLD)  # m
    measurement_std: tuple[float, float, float] = bounded((0.002, 0.006, 0.002), gt=0.0)  # m
    accel_noise: float = bounded(0.5, ge=0.0)
    gate_chi2: float = bounded(16.27, gt=0.0)
    reinit_after_rejections: int = bounded(3, ge=1, cap=10_000)


@dataclass(frozen=True)
class ControllerConfig(Section):
    """Joint-space PD controller with optional computed-torque feed-forward.

    Attributes:
        rate_hz: control rate, Hz, > 0.
        natural_frequency: closed-loop PD natural frequency (bandwidth), rad/s, > 0.
        damping_ratio: closed-loop damping ratio, dimensionless, > 0 (1 = critical).
        feedforward: computed-torque (inverse-dynamics) feed-forward on/off.
        friction_compensation: add the model's dry joint friction (its ``frictionloss``) along
            the desired velocity's sign, smoothed as tanh(qd_d / friction_smoothing).
        friction_smoothing: joint speed over which that sign is smoothed, rad/s, > 0.
    """

    _section: ClassVar[str] = "controller"

    rate_hz: float = bounded(1000.0, gt=0.0, cap=100_000.0)  # Hz
    natural_frequency: float = bounded(60.0, gt=0.0)  # rad/s
    damping_ratio: float = bounded(1.0, gt=0.0)
    feedforward: bool = True
    friction_compensation: bool = True
    friction_smoothing: float = bounded(0.01, gt=0.0)  # rad/s


@dataclass(frozen=True)
class CatchingConfig(Section):
    """The closed catching loop: planning in flight, balancing, the episode (paper III-C.3).

    Attributes:
        replan_period: how often a plan is refined from the newest prediction, s, > 0.
        replan_cutoff: no refinement closer than this to the next contact, s, >= 0.
        final_window, final_replan_period: over the last ``final_window`` s before the
            catching contact, refine every ``final_replan_period`` s (0: no final window).
        rebound_settle: after a rebound, wait this long for fresh measurements before
            refining the catch, s, >= 0 (a refinement on too few measurements can commit the
            arm to a catch that a better estimate can no longer correct).
        impact_settle: measurements captured up to this long after the planned first contact
            are not used for the rebound's estimate (the real contact may come a little later
            and lasts about 12 ms), s, >= 0.
        rebound_prior: after a planned rebound, start the drag EKF from where the impact model
            says the ball leaves the plate (the measurements then correct it) instead of from
            the first fresh measurements alone.
        rebound_prior_std: (position m, velocity m/s) standard deviations of that prior.
        balance_kp: balancing stiffness, desired ball acceleration per metre off centre, 1/s^2.
        balance_kd: balancing damping, per m/s of ball speed on the plate, 1/s.
        max_tilt: the largest balancing tilt on top of the planned orientation, rad, > 0.
        ft_filter_hz: cut-off of the low-pass filter on the F/T ball-position estimate, Hz.
        ft_velocity_filter_hz: cut-off of the low-pass on its difference quotient (the ball's
            velocity on the plate), Hz.
        mount_wrench_filter_hz: on a compliant mount, cut-off of the two-stage low-pass on the
            ball's wrench before its contact point is taken (`control.mount_observer`), Hz.
        tilt_filter_hz: natural frequency of the critically damped filter that smooths the
            balancing tilt (bounds the plate's angular acceleration), Hz.
        contact_force: least normal force (N) that counts as the ball lying on the plate.
        balancing: ``lqr`` (LQR on the ball-on-plate model, tilting about the model's free
            pivot and, near the rim, shifting the plate; `control.lqr_balancing`) or ``pd``
            (the earlier law: PD on the ball, tilt about the plate centre).
        plate_estimator: ``kalman`` (F/T and camera fused, `control.plate_estimator`) or
            ``lowpass`` (the F/T estimate low-pass filtered; ``ft_filter_hz``).
        lqr_position, lqr_velocity, lqr_tilt_command: LQR weights on the ball's offset
            (1/m^2), its speed (s^2/m^2) and the tilt's angular acceleration (s^4/rad^2).
        max_tilt_accel: the LQR's largest angular acceleration of the balancing tilt, rad/s^2.
        max_shift: the largest balancing shift of the plate along its surface, m, >= 0.
        max_shift_accel: the LQR's largest acceleration of that shift, m/s^2.
        balance_speed_fraction: the balanced reference (plan plus balancing offsets) keeps
            every joint's speed within this fraction of its limit (or within the plan's own
            speed where the plan is faster): the balancing step of a period is scaled down
            until it does (`control.plate_balancer`), in (0, 1].
        balance_limits: where the balanced reference is held within the joints' speed
            (``balance_speed_fraction``), range and acceleration limits
            (`PlateBalancer._within_limits`): ``always`` (the default), ``compliant`` (on
            the compliant end effector only: the rigid plate's episodes as before issue 16) or
            ``never``.
        plate_accel_noise: the plate filter's white acceleration noise of the ball,
            m/s^2/sqrt(Hz).
        ft_position_std: std of one F/T contact-point estimate assumed by the filter, m.
        ft_alpha_std: its growth with the plate's angular acceleration, m per rad/s^2 (the
            plate's inertia under a mispredicted acceleration reads as a ball off centre).
        bounce_gap: after the catching contact, this long without the ball pressing on the
            plate (F/T) is a bounce, s, > 0 (a resting ball's contact chatters for up to 13 ms).
        recatch: after a detected bounce, plan a catch of the rebound (else the plan goes on).
        ft_bias_std: prior std of the F/T estimate's bias assumed by the filter, m.
        duration: least episode length from release, s (the judge looks at its last 0.5 s).
        max_duration: the episode goes on past ``duration`` while the ball lies on the plate
            but has not settled (`ballcatch.sim.judge.settle_time`), up to this long, s,
            >= duration.
    """

    _section: ClassVar[str] = "catching"

    replan_period: float = bounded(0.05, gt=0.0)  # s
    replan_cutoff: float = bounded(0.05, ge=0.0)  # s
    final_window: float = bounded(0.0, ge=0.0)  # s
    final_replan_period: float = bounded(0.01, gt=0.0)  # s
    rebound_settle: float = bounded(0.12, ge=0.0)  # s
    impact_settle: float = bounded(0.03, ge=0.0)  # s
    rebound_prior: bool = True
    rebound_prior_std: tuple[float, float] = bounded((0.01, 0.1), gt=0.0)  # m, m/s
    balance_kp: float = bounded(5.0, ge=0.0)  # 1/s^2
    balance_kd: float = bounded(3.0, ge=0.0)  # 1/s
    max_tilt: float = bounded(0.25, gt=0.0)  # rad
    ft_filter_hz: float = bounded(10.0, gt=0.0)  # Hz
    ft_velocity_filter_hz: float = bounded(3.0, gt=0.0)  # Hz
    mount_wrench_filter_hz: float = bounded(10.0, gt=0.0)  # Hz
    tilt_filter_hz: float = bounded(4.0, gt=0.0)  # Hz
    contact_force: float = bounded(2.0, gt=0.0)  # N
    balancing: str = one_of("lqr", "pd")
    plate_estimator: str = one_of("kalman", "lowpass")
    lqr_position: float = bounded(1000.0, gt=0.0)  # 1/m^2
    lqr_velocity: float = bounded(40.0, ge=0.0)  # s^2/m^2
    lqr_tilt_command: float = bounded(0.002, gt=0.0)  # s^4/rad^2
    max_tilt_accel: float = bounded(40.0, gt=0.0)  # rad/s^2
    max_shift: float = bounded(0.08, ge=0.0)  # m
    max_shift_accel: float = bounded(5.0, gt=0.0)  # m/s^2
    balance_speed_fraction: float = bounded(0.95, gt=0.0, le=1.0)
    balance_limits: str = one_of("always", "compliant", "never")
    plate_accel_noise: float = bounded(0.3, gt=0.0)  # m/s^2/sqrt(Hz)
    ft_position_std: float = bounded(0.0015, gt=0.0)  # m
    ft_alpha_std: float = bounded(0.0003, ge=0.0)  # m per rad/s^2
    bounce_gap: float = bounded(0.025, gt=0.0)  # s
    recatch: bool = True
    ft_bias_std: float = bounded(0.003, gt=0.0)  # m
    duration: float = bounded(3.0, gt=0.5, cap=60.0)  # s
    max_duration: float = bounded(6.0, gt=0.5, cap=120.0)  # s

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.max_duration < self.duration:
            raise ConfigError(
                "catching.max_duration",
                f"must be >= catching.duration = {_fmt(self.duration)}, "
                f"got {_fmt(self.max_duration)}",
            )


@dataclass(frozen=True)
class PlanningConfig(Section):
    """The catch planner (paper III-C.2 and beyond it; docs/planning.md).

    Strategies and timing:
        strategy_set: ``default`` (the moving first contact, then the direct catch) or
            ``paper`` (the paper's: direct first, then indirect, eq. 6-10). A set brings its
            own values for some of the settings below, in those left at their defaults
            (`ballcatch.planning.strategy.SET_SETTINGS`; ``paper``: the paper's stop, no free
            turn, its search, and a 0.1 s budget, as its plans take 30-200 ms); an explicit
            ``strategies`` list takes them all from here.
        strategies: an explicit list of registered strategy names, tried in order; overrides
            ``strategy_set`` when not empty (`ballcatch.planning.strategy.STRATEGIES`).
        timing: ``budget`` (deterministic: every plan takes effect ``budget`` s after the
            decision, the work is bounded by ``max_builds``; plans whose wall time exceeds the
            budget are counted late) or ``measured`` (a plan takes effect after its measured
            compute time; a plan that took longer than the time planned for is dropped).
        budget: simulated time a plan is given before it takes effect, s.
        max_builds: the work limit: full trajectories built and checked per planning call.
        retry_after_decline: plan again from newer predictions while the ball is in the air
            after a decision not to catch.
        replan_window: planning again in flight, a strategy first looks for its first contact
            within this much of the plan in force's, s (the whole search only if that fails).

    The paper's planner:
        deceleration: |a_e| after the catch, m/s^2 (paper: 30).
        min_stop_time: the stop after a catch lasts at least this long, s (the deceleration
            is lowered for slow catches): a ball that arrives dt late meets a plate that has
            slowed by |a_e| dt, so a gentle stop forgives timing errors (paper: 0).
        candidates: how many of its screened candidates a strategy hands on (the paper: its
            10 best-scored catch points; here 8 by default).
        candidate_spacing: least time between two candidates, s.
        candidate_step: sampling of the predicted trajectory for candidates, s.
        min_lead_time: least time from planning to the first contact, s.
        horizon: how far ahead candidates are looked for, s.
        check_dt: sampling of the full kinematic check, s; torque_dt: of the torque check, s.
        torque_margin, speed_margin: fractions of the torque and joint speed limits a plan
            may use.
        range_margin: from the catching contact on (the stop and the pose at rest), every
            joint keeps at least this far from both ends of its range, rad: room for the
            balancing, which tilts the plate with every joint (docs/planning.md, "Room at the
            range ends").
        floor_clearance: least height of the plate's lowest rim point, m.
        base_keep_out, base_height: the plate centre and the wrist centre stay this far from
            the base axis (m) below this height (m).
        arm_clearance: a ball at the plate centre keeps this far from the arm's collision
            geoms (`ballcatch.robot.clearance`) at every contact and at rest after the stop,
            m: a wrist folded back brings the forearm within the ball's reach.
        branch_tries: contact configurations built per candidate, best first.
        min_approach: shortest approach a robot at rest may take (it may wait before), s.
        level_time: least time from the catch to a level plate, s.
        second_contact_speed, second_contact_step: slowest downward ball speed at which an
            indirect catch's second contact is tried, and the step from there, m/s.
        min_transfer: least time from a rebound to the catch, s (the paper's indirect catch).
        refinable_transfer: least time from a moving rebound to the catch, s: time for the
            closed loop to measure the rebound; a catch sooner than ``catching.rebound_settle``
            + the budget + ``replan_cutoff`` after it is not refined and relies on the impact
            model.
        min_catch_speed: a catch after a rebound meets the ball falling at least this fast,
            m/s: near the top of its flight a few millimetres of height are tens of
            milliseconds of timing.
        min_stop_height: the lowest a level plate may stop after a catch, above
            ``floor_clearance``, m.

    The moving first contact and the second contact (beyond the paper):
        free_turn: leave the round plate's turn about its normal free: joint 6 (which turns
            the plate about it) stays where it is at every contact, instead of the least turn
            from the plate's current orientation (the paper's convention here). It makes no
            more throws plannable, but the closed loop catches more with it (docs/planning.md).
        rebound_restitution: the apparent restitution of a rebound off the moving,
            PD-controlled plate: the ball's normal speed relative to the plate's planned
            velocity after the impact over before (the arm yields a little; measured in the
            plant: 0.761 +- 0.007 over 35 rebounds at 2-4.5 m/s relative, docs/planning.md;
            checked by tests/planning/test_impact_in_plant.py).
        rebound_step: sampling of the moving first contact's times along the flight, s.
        exit_up: upward speeds of the ball after a moving first contact, m/s.
        exit_forward: its horizontal speeds on along the throw's horizontal direction
            (negative: back towards the thrower), m/s. A little forward speed left to the
            ball often asks less of the plate than none (first plans at t_b of 240 envelope
            throws: 214 with 0 alone, 234 with 0.15 alone, 235 with both; docs/planning.md).
        diverse_candidates: take first contacts exit velocity by exit velocity in turn,
            spread in time, instead of the least joint-speed loads first (these cluster: the
            least loaded first contacts may all send the ball where no catch is possible).
        catch_step: sampling of second-contact times along a rebound, s.
        refine_lead: the earliest a catch re-planned after a rebound may come, from now, s.
        ball_clearance: how far the plate keeps from the flying ball, m; over the last
            ``clearance_close`` s before a contact the gap may fall as the cube of the time
            left (a matched plate closes in so).
        stop_shapes: ``cartesian`` (eq. 7-8 with levelling) and/or ``joint`` (each joint on
            its own quintic to rest, the ball kept pressed), tried in order.
        joint_stop_time: duration of a joint-shaped stop, s.
        min_press: the ball's contact force while the plate stops, at least this fraction of
            its weight.
        press_friction: the contact force's tangential part at most this fraction of its
            normal part (inside the friction cone, with margin).
    """

    _section: ClassVar[str] = "planning"

    strategy_set: str = one_of("default", "paper")
    strategies: tuple[str, ...] = ()
    timing: str = one_of("budget", "measured")
    budget: float = bounded(0.010, gt=0.0)  # s
    max_builds: int = bounded(3, ge=1, cap=1000)
    retry_after_decline: bool = True
    replan_window: float = bounded(0.05, gt=0.0)  # s
    deceleration: float = bounded(30.0, gt=0.0)  # m/s^2
    min_stop_time: float = bounded(0.25, ge=0.0)  # s
    candidates: int = bounded(8, ge=1, cap=1000)
    candidate_spacing: float = bounded(0.02, ge=0.0)  # s
    candidate_step: float = bounded(0.005, ge=1e-4)  # s
    min_lead_time: float = bounded(0.1, ge=0.0)  # s
    horizon: float = bounded(1.2, gt=0.0, cap=10.0)  # s
    check_dt: float = bounded(0.002, ge=1e-4)  # s
    torque_dt: float = bounded(0.02, ge=1e-4)  # s
    torque_margin: float = bounded(0.9, gt=0.0, le=1.0)
    speed_margin: float = bounded(1.0, gt=0.0, le=1.0)
    range_margin: float = bounded(math.radians(5.0), ge=0.0, le=0.5)  # rad
    floor_clearance: float = bounded(0.05, ge=0.0)  # m
    base_keep_out: float = bounded(0.25, ge=0.0)  # m
    base_height: float = bounded(0.6, ge=-_WORLD, le=_WORLD)  # m
    arm_clearance: float = bounded(0.01, ge=0.0)  # m
    branch_tries: int = bounded(2, ge=1, cap=100)
    min_approach: float = bounded(0.15, gt=0.0)  # s
    level_time: float = bounded(0.15, gt=0.0)  # s
    second_contact_speed: float = bounded(1.0, gt=0.0)  # m/s
    second_contact_step: float = bounded(0.25, gt=0.0)  # m/s
    min_transfer: float = bounded(0.1, gt=0.0)  # s
    refinable_transfer: float = bounded(0.16, ge=0.0)  # s
    min_catch_speed: float = bounded(0.5, ge=0.0)  # m/s
    min_stop_height: float = bounded(0.2, ge=0.0)  # m
    free_turn: bool = True
    rebound_restitution: float = bounded(0.76, gt=0.0, lt=1.0)
    rebound_step: float = bounded(0.01, ge=1e-4)  # s
    exit_up: tuple[float, ...] = bounded((1.0, 1.5, 2.0), ge=0.0, cap=50.0)  # m/s
    exit_forward: tuple[float, ...] = bounded((0.0, 0.15), ge=-50.0, le=50.0)  # m/s
    diverse_candidates: bool = True
    catch_step: float = bounded(0.01, ge=1e-4)  # s
    refine_lead: float = bounded(0.04, gt=0.0)  # s
    ball_clearance: float = bounded(0.02, ge=0.0)  # m
    clearance_close: float = bounded(0.12, gt=0.0)  # s
    stop_shapes: tuple[str, ...] = ("cartesian", "joint")
    joint_stop_time: float = bounded(0.2, gt=0.0)  # s
    min_press: float = bounded(0.2, ge=0.0)
    press_friction: float = bounded(0.6, gt=0.0)

    def __post_init__(self) -> None:
        super().__post_init__()
        for shape in self.stop_shapes:
            if shape not in ("cartesian", "joint"):
                raise ConfigError(
                    "planning.stop_shapes", f"expected cartesian or joint, got {shape!r}"
                )
        if not self.stop_shapes:
            raise ConfigError("planning.stop_shapes", "must name at least one stop shape")
        for name in ("exit_up", "exit_forward"):
            if not getattr(self, name):
                raise ConfigError(f"planning.{name}", "must hold at least one speed")


@dataclass(frozen=True)
class CatchRegionConfig(Section):
    """Where the robot catches and where the throws come from: the box of plate-centre
    positions the planner may catch in, the plate tilts it considers, and the thrower's
    direction; together the grid of the w_j + w_d look-up table
    (`ballcatch.planning.lut.GridSpec.from_config`).

    A section of its own rather than fields of ``[planning]``: this is the scenario's geometry
    (where the robot stands relative to the thrower), not a planner setting. Every planner of
    a scenario shares it and the one table it defines (the envelope's ``paper`` and default
    planners, the ablations, the oracle each replace ``[planning]`` but not the region), and
    the table's cache key depends on these fields and the robot alone: changing one of them
    costs a table build (about 20 s on 2 cores for the default), changing ``[planning]`` never.

    Attributes:
        x, y, z: (low, high, step) of the plate centre, m, world frame: the catch region is
            the box [low, high] on each axis, tabulated every ``step`` (low < high, 0 < step
            <= high - low, a whole number of steps from low to high). A catch point outside it
            is refused ("outside the catch region").
        tilt_deg: (low, high, step) of the plate normal's tilt from vertical towards the
            thrower, deg, low and high in [0, 90): the table's orientation axis. A normal
            tilted away from the thrower, or beyond ``high``, scores 0.
        thrower_azimuth_deg: the direction from the robot base towards the thrower in the
            horizontal plane, deg, measured from +x towards +y (90: the thrower on +y, the
            paper's geometry and the default; 0: on +x). Tilts are taken towards it: a tilt
            a gives the normal (sin a cos b, sin a sin b, cos a) with b the azimuth, and a
            normal is looked up by its tilt in the vertical plane through that direction
            (a sideways component is ignored).

    The defaults are the grid the tables had before it was configurable: x 0.25-0.85 m,
    y -0.6-0.8 m, z 0.2-1.6 m every 5 cm, tilts 0-75 deg every 7.5 deg towards +y.
    """

    _section: ClassVar[str] = "catch_region"

    x: tuple[float, float, float] = bounded((0.25, 0.85, 0.05), ge=-_WORLD, le=_WORLD)
    y: tuple[float, float, float] = bounded((-0.6, 0.8, 0.05), ge=-_WORLD, le=_WORLD)
    z: tuple[float, float, float] = bounded((0.2, 1.6, 0.05), ge=-_WORLD, le=_WORLD)
    tilt_deg: tuple[float, float, float] = bounded((0.0, 75.0, 7.5), ge=0.0, lt=90.0)  # deg
    thrower_azimuth_deg: float = bounded(90.0, ge=-360.0, le=360.0)  # deg, from +x towards +y

    def __post_init__(self) -> None:
        super().__post_init__()
        for name in ("x", "y", "z", "tilt_deg"):
            low, high, step = getattr(self, name)
            path = f"{self._section}.{name}"
            if not low < high:
                raise ConfigError(
                    f"{path}[1]",
                    f"must be > the low end {name}[0] = {_fmt(low)}, got {_fmt(high)}",
                )
            if not step > 0.0:
                raise ConfigError(f"{path}[2]", f"the step must be > 0, got {_fmt(step)}")
            span = high - low
            if step > span * (1.0 + 1e-9):
                raise ConfigError(
                    f"{path}[2]",
                    f"the step must be <= the range {name}[1] - {name}[0] = {_fmt(span)}, "
                    f"got {_fmt(step)}",
                )
            steps = span / step
            if abs(steps - round(steps)) > 1e-6:
                raise ConfigError(
                    f"{path}[2]",
                    f"the step must divide the range {name}[1] - {name}[0] = {_fmt(span)} "
                    f"into whole steps, got {_fmt(step)} ({steps:.4g} steps)",
                )
        poses = math.prod(round((h - lo) / st) + 1 for lo, h, st in (self.x, self.y, self.z,
                                                                    self.tilt_deg))  # fmt: skip
        if poses > _MAX_GRID:
            raise ConfigError(
                "catch_region",
                f"the table would hold {poses} poses, more than {_MAX_GRID}: larger steps",
            )


@dataclass(frozen=True)
class SafetyConfig(Section):
    """The controller side's safety supervisor (`ballcatch.control.safety`, docs/catching.md).

    Attributes:
        enabled: take over with a protective stop on a violation; false: only watch (the
            checks are counted and the first event recorded, nothing is stopped).
        joint_margin: how far a measured joint angle may go past its range before a trip, rad,
            >= 0 (the commanded angle may not leave the range at all).
        speed_margin: a measured or commanded joint speed may exceed its limit by this
            fraction, >= 0.
        saturation_time: a commanded torque beyond its limit (before saturation) this long
            without a break trips, s, > 0 (the plans saturate a joint for up to 14 ms).
        floor_margin: the plate's lowest rim point and the wrist centre stay this high above
            the floor (z = 0), m, >= 0.
        keep_out_radius, keep_out_height: the plate centre and the wrist centre stay this far
            from the base axis (m) below this height (m): a cylinder about the base.
        measurement_timeout: while a plan is in force and the ball is in flight before its
            catching contact, this long without a ball measurement arriving trips, s, > 0.
        stop_deceleration: the protective stop's largest deceleration per joint, rad/s^2.
        stop_torque_fraction: the stop is slowed until the controller model's torque along it
            stays within this fraction of the torque limits, in (0, 1].
    """

    _section: ClassVar[str] = "safety"

    enabled: bool = True
    joint_margin: float = bounded(0.01, ge=0.0)  # rad
    speed_margin: float = bounded(0.05, ge=0.0)
    saturation_time: float = bounded(0.05, gt=0.0)  # s
    floor_margin: float = bounded(0.02, ge=0.0)  # m
    keep_out_radius: float = bounded(0.2, ge=0.0)  # m
    keep_out_height: float = bounded(0.6, ge=0.0)  # m
    measurement_timeout: float = bounded(0.25, gt=0.0)  # s
    stop_deceleration: tuple[float, float, float, float, float, float] = bounded(
        (20.0, 20.0, 50.0, 100.0, 100.0, 100.0), gt=0.0
    )  # rad/s^2
    stop_torque_fraction: float = bounded(0.9, gt=0.0, le=1.0)


@dataclass(frozen=True)
class ScenarioConfig(Section):
    """The complete scenario: one section per subsystem plus the random seed.

    Attributes:
        robot, ball, world, cameras, perception, estimation, controller, catching,
            planning, catch_region, safety: the sections (TOML tables of the same name).
        seed: random seed for all stochastic parts (noise, model mismatch), >= 0, 64-bit.
    """

    _section: ClassVar[str] = ""

    robot: RobotConfig = field(default_factory=RobotConfig)
    ball: BallConfig = field(default_factory=BallConfig)
    world: WorldConfig = field(default_factory=WorldConfig)
    cameras: CameraConfig = field(default_factory=CameraConfig)
    perception: PerceptionConfig = field(default_factory=PerceptionConfig)
    estimation: EstimationConfig = field(default_factory=EstimationConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    catching: CatchingConfig = field(default_factory=CatchingConfig)
    planning: PlanningConfig = field(default_factory=PlanningConfig)
    catch_region: CatchRegionConfig = field(default_factory=CatchRegionConfig)
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    seed: int = bounded(0, ge=0, le=_INT64_MAX)

    def __post_init__(self) -> None:
        super().__post_init__()
        dt = self.world.timestep
        if 8.0 * dt > self.ball.contact_time + 1e-12:
            raise ConfigError(
                "world.timestep",
                f"must resolve an impact with 8 steps: <= ball.contact_time / 8 = "
                f"{_fmt(self.ball.contact_time / 8.0)}, got {_fmt(dt)}",
            )
        steps = 1.0 / (self.controller.rate_hz * dt)
        if not math.isfinite(steps) or steps < 1.0 - 1e-9 or abs(steps - round(steps)) > 1e-6:
            raise ConfigError(
                "controller.rate_hz",
                f"must divide the plant rate 1 / world.timestep = {_fmt(1.0 / dt)} Hz, "
                f"got {_fmt(self.controller.rate_hz)}",
            )


# --------------------------------------------------------------------------------------------
# dict / TOML conversion
# --------------------------------------------------------------------------------------------


def _from_dict(cls: type, data: Any, path: str) -> Any:
    """Build dataclass ``cls`` from a mapping; missing keys take defaults."""
    if not isinstance(data, Mapping):
        raise ConfigError(path, f"expected a table, got {_describe(data)}")
    hints = _hints(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    kind = "key" if path else "section"
    kwargs: dict[str, Any] = {}
    for key, value in data.items():
        key_path = _join(path, str(key))
        if key not in names:
            raise ConfigError(key_path, f"unknown {kind} (known: {', '.join(names)})")
        tp = hints[key]
        if dataclasses.is_dataclass(tp) and not isinstance(value, tp):
            value = _from_dict(tp, value, key_path)
        kwargs[key] = value
    return cls(**kwargs)


def config_from_dict(data: Mapping[str, Any]) -> ScenarioConfig:
    """Build a validated :class:`ScenarioConfig` from nested mappings (e.g. parsed TOML).

    Missing sections and keys take their defaults; unknown ones raise :class:`ConfigError`.
    """
    return _from_dict(ScenarioConfig, data, "")


def _to_plain(value: Any) -> Any:
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: _to_plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, tuple):
        return [_to_plain(v) for v in value]
    return value


def config_to_dict(cfg: ScenarioConfig) -> dict[str, Any]:
    """Nested plain dict of ``cfg`` (tuples become lists), suitable for TOML or JSON."""
    return _to_plain(cfg)


def scenario_for(robot: str) -> ScenarioConfig:
    """The default scenario with the arm ``robot`` (a model folder name) instead of the RX90B."""
    return config_from_dict({"robot": {"name": robot}})


#: The largest input file read, bytes: a scenario or a throw is a few kB, a JSON Lines file of
#: a million throws about 100 MB.
MAX_INPUT_BYTES = 256 * 2**20


def read_input(path: str | os.PathLike[str], limit: int = MAX_INPUT_BYTES) -> bytes:
    """The bytes of an input file, refusing (with `ConfigError` naming the file) anything but
    a regular file (``/dev/zero``, a FIFO) and files larger than ``limit``; OSError for a
    file that cannot be opened (missing, a directory, no permission)."""
    name = os.fspath(path)
    with open(name, "rb") as fh:
        if not stat.S_ISREG(os.fstat(fh.fileno()).st_mode):
            raise ConfigError("", "not a regular file", file=name)
        raw = fh.read(limit + 1)
    if len(raw) > limit:
        raise ConfigError("", f"larger than {limit // 2**20} MB: not an input file", file=name)
    return raw


def read_toml(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The parsed contents of a TOML file.

    Raises:
        OSError: the file cannot be opened (missing, a directory, no permission).
        ConfigError: the file is not UTF-8 text or not valid TOML (named with its path).
    """
    name = os.fspath(path)
    raw = read_input(name, 16 * 2**20)
    try:
        return tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise ConfigError("", f"not a UTF-8 text file (byte {exc.start})", file=name) from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError("", f"invalid TOML: {exc}", file=name) from exc
    except RecursionError:
        raise ConfigError("", "invalid TOML: nested too deeply", file=name) from None
    except ValueError as exc:  # an integer of more digits than Python converts
        raise ConfigError("", f"invalid TOML: {str(exc).partition(';')[0]}", file=name) from None


def load_config(path: str | os.PathLike[str]) -> ScenarioConfig:
    """Read a scenario TOML file; missing sections/keys take defaults.

    Raises:
        FileNotFoundError (an OSError): the file does not exist; other OSErrors for a
            directory or an unreadable file.
        ConfigError: the file is not UTF-8, not valid TOML or holds an invalid value (message
            names the file and the dotted field path).
    """
    name = os.fspath(path)
    data = read_toml(name)
    try:
        return config_from_dict(data)
    except ConfigError as exc:
        raise ConfigError(exc.field_path, exc.reason, file=name) from None


def save_config(cfg: ScenarioConfig, path: str | os.PathLike[str]) -> None:
    """Write ``cfg`` as TOML (atomically); ``load_config`` of the result gives an equal object."""
    from ballcatch.atomic import write_atomic

    write_atomic(path, tomli_w.dumps(config_to_dict(cfg)))
