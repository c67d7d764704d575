"""Scenario configuration: frozen, validated pydantic models with TOML load/save.

Every physical parameter of the default ball-catching scenario lives here. Units are SI
(m, kg, s, rad, N) unless a field says otherwise (px, Hz); each field's description says its
unit and meaning (``BallConfig.model_fields["radius"].description``).

Each section is a `ConfigModel`: frozen, unknown fields refused, its field types strict (a
number where a number is due, ``true``/``false`` for a flag), its ranges ``Field``
constraints, cross-field checks model validators. Every error is one :class:`ConfigError`
naming the dotted field path, e.g. ``ball.radius: must be > 0, got -0.1``
(`from_validation_error`), for ``config_from_dict``, ``load_config``, direct construction and
`replace` alike. The throw files and distributions (`ballcatch.sim.throws`,
`ballcatch.sim.distributions`) use the same base and translator.

Typical use::

    cfg = load_config("scenario.toml")          # missing sections/keys take defaults
    cfg = replace(cfg, seed=3)
    save_config(cfg, "scenario_seed3.toml")
"""

from __future__ import annotations

import math
import numbers
import os
import re
import reprlib
import stat
import tomllib
import typing
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Annotated, Any, ClassVar, Literal, NoReturn, TypeVar

import annotated_types
import tomli_w
from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    ValidationError,
    field_validator,
    model_validator,
)
from pydantic.fields import FieldInfo
from pydantic_core import PydanticCustomError

from ballcatch.atomic import write_atomic
from ballcatch.planning.strategy_sets import SET_SETTINGS, STRATEGY_SETS

__all__ = [
    "STRATEGY_SETTINGS",
    "BallConfig",
    "CameraConfig",
    "CatchRegionConfig",
    "CatchingConfig",
    "ConfigError",
    "ConfigModel",
    "ControllerConfig",
    "EstimationConfig",
    "InputError",
    "InputModel",
    "PerceptionConfig",
    "PlanningConfig",
    "RobotConfig",
    "SafetyConfig",
    "ScenarioConfig",
    "WorldConfig",
    "config_from_dict",
    "config_to_dict",
    "field_choices",
    "field_limits",
    "from_validation_error",
    "invalid",
    "load_config",
    "read_input",
    "read_toml",
    "replace",
    "save_config",
    "scenario_for",
    "strategy_settings",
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


# --------------------------------------------------------------------------------------------
# Messages and strict field types
# --------------------------------------------------------------------------------------------


def _fmt(x: float) -> str:
    """Compact number formatting for messages: 0.0 -> '0', 0.01 -> '0.01', nan -> 'nan'."""
    if isinstance(x, float) and x.is_integer():
        return str(int(x))
    return repr(x)


def _describe(value: Any) -> str:
    return f"{type(value).__name__} {reprlib.repr(value)}"


def _join(prefix: str, name: str) -> str:
    if not name:
        return prefix
    if name.startswith("["):
        return f"{prefix}{name}"
    return f"{prefix}.{name}" if prefix else name


#: The pydantic error type of a check of this module; its context holds the reason and where
#: below the error's location it applies (``"[1]"``, ``"world.timestep"``).
_INVALID = "ballcatch_invalid"


def invalid(reason: str, at: str = "") -> NoReturn:
    """Fail a validator with ``reason`` as the message, at ``at`` (a dotted path or ``[i]``)
    below the field or model being validated (`from_validation_error` reports it so)."""
    raise PydanticCustomError(_INVALID, "{reason}", {"reason": reason, "at": at})


def _to_float(value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        invalid(f"expected a number, got {_describe(value)}")
    try:
        x = float(value)
    except OverflowError:  # an integer beyond any float
        invalid(f"must be finite, got {_describe(value)}")
    if not math.isfinite(x):
        invalid(f"must be finite, got {_fmt(x)}")
    return x


def _to_int(value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        invalid(f"expected an integer, got {_describe(value)}")
    if isinstance(value, numbers.Integral):
        return int(value)
    if not float(value).is_integer():
        invalid(f"expected an integer, got {_describe(value)}")
    return int(value)


def _to_bool(value: Any) -> bool:
    if not isinstance(value, bool):
        invalid(f"expected true or false, got {_describe(value)}")
    return value


def _to_str(value: Any) -> str:
    if not isinstance(value, str):
        invalid(f"expected a string, got {_describe(value)}")
    if not value:
        invalid("must not be empty")
    return value


#: Field types: a value of exactly this kind (an int for a float, an integral float for an
#: int), converted; anything else is refused in this module's words.
Float = Annotated[float, BeforeValidator(_to_float)]
Int = Annotated[int, BeforeValidator(_to_int)]
Bool = Annotated[bool, BeforeValidator(_to_bool)]
Str = Annotated[str, BeforeValidator(_to_str)]

_ITEM_CONVERTERS: dict[type, Callable[[Any], Any]] = {
    float: _to_float,
    int: _to_int,
    str: _to_str,
}


def _item_type(tp: Any) -> type:
    while typing.get_origin(tp) is Annotated:
        tp = typing.get_args(tp)[0]
    return tp


@dataclass(frozen=True)
class Items:
    """A tuple field's shape, checked before its items' types and limits: exactly ``n`` items
    (a TOML array of n numbers) or, with ``n`` None, a list of at most `_MAX_LIST`."""

    n: int | None = None

    def __get_pydantic_core_schema__(self, source: Any, handler: Any) -> Any:
        from pydantic_core import core_schema

        args = typing.get_args(source)
        item = _item_type(args[0])
        convert = _ITEM_CONVERTERS[item]

        def check(value: Any) -> tuple[Any, ...]:
            if self.n is None:
                if not isinstance(value, list | tuple):
                    invalid(f"expected a list, got {_describe(value)}")
                if len(value) > _MAX_LIST:
                    invalid(f"must hold at most {_MAX_LIST} items, got {len(value)}")
            else:
                if not isinstance(value, list | tuple):
                    invalid(f"expected {self.n} numbers, got {_describe(value)}")
                if len(value) != self.n:
                    invalid(f"expected {self.n} numbers, got {len(value)}")
            out = []
            for i, v in enumerate(value):
                try:
                    out.append(convert(v))
                except PydanticCustomError as error:
                    invalid(str(error), f"[{i}]")
            return tuple(out)

        return core_schema.no_info_before_validator_function(check, handler(source))


@dataclass(frozen=True)
class Cap:
    """A sanity limit above a one-sided range (``gt``/``ge``): the largest value that is
    physically plausible (a ball radius of 3 m, gravity of 1e12) and that the simulation
    handles; reported on its own ("must be <= 0.5, got 3"), for each item of a tuple."""

    limit: float

    def __get_pydantic_core_schema__(self, source: Any, handler: Any) -> Any:
        from pydantic_core import core_schema

        def check(value: Any) -> Any:
            for x in value if isinstance(value, tuple) else (value,):
                if x > self.limit:
                    invalid(f"must be <= {_fmt(self.limit)}, got {_fmt(x)}")
            return value

        return core_schema.no_info_after_validator_function(check, handler(source))


def _section_of(cls: type[BaseModel]) -> Callable[[Any], Any]:
    def check(value: Any) -> Any:
        if not isinstance(value, cls):
            invalid(f"expected {cls.__name__}, got {_describe(value)}")
        return value

    return check


# --------------------------------------------------------------------------------------------
# The base model and the error translator
# --------------------------------------------------------------------------------------------


class InputModel(BaseModel):
    """Base of every validated input model (the scenario's sections, a throw, a distribution):
    frozen, unknown fields refused. Its ``ValidationError`` reads as one :class:`ConfigError`
    through `from_validation_error`."""

    model_config = ConfigDict(frozen=True, extra="forbid")


class ConfigModel(InputModel):
    """A scenario section: constructing one raises :class:`ConfigError` (one line:
    ``<_section>.<field>: <reason>``), never pydantic's ``ValidationError``. Change fields
    with `replace`."""

    #: The TOML table name, the prefix of error paths.
    _section: ClassVar[str] = ""

    def __init__(self, **data: Any) -> None:
        try:
            super().__init__(**data)
        except ValidationError as error:
            raise from_validation_error(error, prefix=self._section, model=type(self)) from None

    @classmethod
    def _tables(cls) -> Mapping[str, type[ConfigModel]]:
        """Sub-tables beyond the declared fields, by name (`PlanningConfig`: the strategies'
        settings)."""
        return {}

    @classmethod
    def _moved(cls, key: str) -> str | None:
        """Why ``key``, not a field, is refused when it is a field that moved, or None."""
        return None


Model = TypeVar("Model", bound=BaseModel)


def replace(model: Model, **changes: Any) -> Model:
    """A copy of ``model`` with ``changes``, validated as a new one (`ConfigError` if not
    valid). The fields ``model`` was given and those changed count as set
    (``model_fields_set``); the others keep taking their defaults (and a strategy set's
    settings, `PlanningConfig`)."""
    known = (*type(model).model_fields, *(model.model_extra or {}))
    unknown = [name for name in changes if name not in known]
    if unknown:
        raise TypeError(f"{type(model).__name__} has no field {unknown[0]!r}")
    data = {name: getattr(model, name) for name in model.model_fields_set}
    for name, change in changes.items():
        current = getattr(model, name)
        if isinstance(current, BaseModel) and isinstance(change, Mapping):
            change = replace(current, **change)  # a sub-table's fields changed
        data[name] = change
    return type(model)(**data)


def _annotation_metadata(tp: Any) -> list[Any]:
    """The metadata of an ``Annotated`` type, nested ``Annotated`` and ``Field`` flattened."""
    out: list[Any] = []
    while typing.get_origin(tp) is Annotated:
        tp, *meta = typing.get_args(tp)
        for m in meta:
            out.extend(m.metadata if isinstance(m, FieldInfo) else [m])
    return out


def _leaf(model: type[BaseModel] | None, loc: tuple[Any, ...]) -> tuple[list[Any], int, Any]:
    """The constraints of what ``loc`` names in ``model`` (nested models followed), how many of
    ``loc``'s parts name the field (a tuple's item index not counted) and its annotation."""
    metadata: list[Any] = []
    annotation: Any = None
    depth = 0
    cls = model
    for depth, part in enumerate(loc, start=1):
        if cls is None or not isinstance(part, str) or part not in cls.model_fields:
            return [], len(loc), None
        info = cls.model_fields[part]
        annotation = info.annotation
        metadata = list(info.metadata)
        inner = _item_type(annotation)
        if isinstance(inner, type) and issubclass(inner, BaseModel):
            cls = inner
            continue
        if typing.get_origin(inner) is tuple and depth < len(loc):
            args = typing.get_args(inner)
            item = args[0] if len(args) == 2 and args[1] is Ellipsis else args[loc[depth]]
            return _annotation_metadata(item), depth, annotation
        return metadata + _annotation_metadata(annotation), depth, annotation
    return metadata, depth, annotation


def _limits(metadata: Iterable[Any]) -> dict[str, Any]:
    meta: dict[str, Any] = {}
    for m in metadata:
        if isinstance(m, annotated_types.Gt | annotated_types.Ge):
            meta["min"] = m.gt if isinstance(m, annotated_types.Gt) else m.ge
            meta["min_exclusive"] = isinstance(m, annotated_types.Gt)
        elif isinstance(m, annotated_types.Lt | annotated_types.Le):
            meta["max"] = m.lt if isinstance(m, annotated_types.Lt) else m.le
            meta["max_exclusive"] = isinstance(m, annotated_types.Lt)
        elif isinstance(m, Cap):
            meta["cap"] = m.limit
    return meta


def field_limits(section: type[BaseModel], name: str) -> dict[str, Any]:
    """A field's limits (of each item, for a tuple): keys ``min``, ``min_exclusive``,
    ``max``, ``max_exclusive``, ``cap`` (`Cap`), those it has."""
    info = section.model_fields[name]
    metadata = [*info.metadata, *_annotation_metadata(info.annotation)]
    inner = _item_type(info.annotation)
    if typing.get_origin(inner) is tuple:
        metadata += _annotation_metadata(typing.get_args(inner)[0])
    return _limits(metadata)


def field_choices(section: type[BaseModel], name: str) -> tuple[str, ...]:
    """The choices of a section's choice field, the default first
    (``field_choices(EstimationConfig, "estimator")``)."""
    return typing.get_args(_item_type(section.model_fields[name].annotation))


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


_COMPARISONS = {"gt": ">", "ge": ">=", "lt": "<", "le": "<="}


def _loc_path(prefix: str, loc: Iterable[Any]) -> str:
    path = prefix
    for part in loc:
        path = f"{path}[{part}]" if isinstance(part, int) else _join(path, str(part))
    return path


def from_validation_error(
    error: ValidationError,
    *,
    prefix: str = "",
    file: str | None = None,
    known: Iterable[str] = (),
    kind: type[ConfigError] | None = None,
    model: type[BaseModel] | None = None,
) -> ConfigError:
    """The first error of a pydantic ``ValidationError`` as a :class:`ConfigError` (or the
    subclass ``kind``): ``field_path`` is ``prefix`` and the error's location, dotted, with
    ``[i]`` for list items; ``reason`` says what is wrong in this module's words ("missing",
    "must be > 0, got -1", "must be finite, got nan", "unknown field 'x' (known: ...)").

    With ``model`` (the model validated), a range is said whole ("must be in (0, 1), got 1"),
    a range of a tuple's items is reported for the field, and a choice names the choices."""
    errors = error.errors(include_url=False)
    # an unknown key first: it often explains a missing one (a misspelt name)
    first = next((e for e in errors if e["type"] == "extra_forbidden"), errors[0])
    loc, kind_name, value = tuple(first["loc"]), first["type"], first.get("input")
    ctx = first.get("ctx") or {}
    path = _loc_path(prefix, loc)
    if kind_name == _INVALID:
        path = _join(path, ctx.get("at", ""))
        reason = ctx["reason"]
    elif kind_name == "missing":
        reason = "missing"
    elif kind_name == "extra_forbidden":
        path = _loc_path(prefix, loc[:-1])
        names = ", ".join(known or (model.model_fields if model is not None else ()))
        reason = f"unknown field {loc[-1]!r}" + (f" (known: {names})" if names else "")
    elif kind_name == "finite_number":
        reason = f"must be finite, got {value}"
    elif kind_name in ("greater_than", "greater_than_equal", "less_than", "less_than_equal"):
        got = _fmt(value) if isinstance(value, numbers.Real) else reprlib.repr(value)
        metadata, depth, _ = _leaf(model, loc)
        limits = _range_text(_limits(metadata)) if model is not None else None
        if limits is None:
            ((op, limit),) = ((k, v) for k, v in ctx.items() if k in _COMPARISONS)
            limits = f"{_COMPARISONS[op]} {_fmt(limit)}"
        else:
            path = _loc_path(prefix, loc[:depth])
        reason = f"must be {limits}, got {got}"
    elif kind_name == "literal_error" and model is not None:
        _, _, annotation = _leaf(model, loc)
        choices = ", ".join(typing.get_args(_item_type(annotation)))
        reason = f"must be one of {choices}, got {value!r}"
    elif kind_name in ("value_error", "assertion_error"):
        reason = str(ctx.get("error", first["msg"]))
    else:
        msg = first["msg"]
        reason = f"{msg[:1].lower()}{msg[1:]}, got {_describe(value)}"
    return (kind or ConfigError)(path, reason, file=file)


# --------------------------------------------------------------------------------------------
# Sections
# --------------------------------------------------------------------------------------------

Choice = BeforeValidator(_to_str)  # a choice field's value is a string first
#: A world position's coordinate, m.
Coord = Annotated[Float, Field(ge=-_WORLD, le=_WORLD)]
PositiveFloat = Annotated[Float, Field(gt=0.0)]
Vec3 = Annotated[tuple[Coord, Coord, Coord], Items(3)]


class RobotConfig(ConfigModel):
    """Robot arm and its sensors.

    The F/T defaults are those of an ATI Gamma-class sensor (SI-65-5 calibration: resolution
    1/80 N and 1/1333 N m), its 1 kHz readings taken as noisy by about two counts; the bias is
    a tenth of a newton (docs/catching.md, "Sensors").
    """

    _section: ClassVar[str] = "robot"

    name: Str = Field(
        "rx90b",
        description="robot model folder name (under the package's robot models: rx90b, tx90; "
        "`ballcatch.robot.model.known_robots`)",
    )
    kinematics: Annotated[Literal["auto", "analytic", "numerical"], Choice] = Field(
        "auto",
        description="the kinematics solver (`ballcatch.robot.solver`): auto (closed form where "
        "the arm has a spherical wrist of the supported structure, else numerical), analytic or "
        "numerical (damped least squares on the model's chain; any six-hinge arm, slower: about "
        "0.7 ms per pose for all IK branches)",
    )
    mass_mismatch: Float = Field(
        0.05,
        ge=0.0,
        lt=1.0,
        description="controller-model link masses are scaled by 1 + U(-m, m)",
    )
    inertia_mismatch: Float = Field(
        0.05,
        ge=0.0,
        lt=1.0,
        description="controller-model link inertias are scaled by 1 + U(-m, m)",
    )
    encoder_position_noise: Float = Field(
        0.0, ge=0.0, description="joint encoder position noise std, rad"
    )
    encoder_velocity_noise: Float = Field(
        0.0, ge=0.0, description="joint encoder velocity noise std, rad/s"
    )
    ft_force_noise: Float = Field(
        0.025, ge=0.0, description="wrist force/torque sensor force noise std per reading, N"
    )
    ft_torque_noise: Float = Field(
        0.0015, ge=0.0, description="wrist force/torque sensor torque noise std per reading, N m"
    )
    ft_force_bias: Float = Field(
        0.1,
        ge=0.0,
        description="std of the sensor's constant force offset in each episode (what is left "
        "of drift after the tare before the throw), N",
    )
    ft_torque_bias: Float = Field(
        0.005, ge=0.0, description="std of the sensor's constant torque offset, N m"
    )
    end_effector: Annotated[Literal["rigid", "compliant"], Choice] = Field(
        "rigid",
        description="rigid (the plate on the F/T sensor on the flange, the paper's) or "
        "compliant (the plate on a sprung, damped linear guide along its normal: "
        "`ballcatch.robot.mount`, the robot model's README)",
    )
    mount_stiffness: Float = Field(
        1000.0, gt=0.0, description="spring rate of the compliant mount along the normal, N/m"
    )
    mount_damping: Float = Field(60.0, ge=0.0, description="its viscous damping, N s/m")
    mount_travel: Float = Field(
        0.06,
        gt=0.0,
        le=0.2,
        description="how far the plate can be pushed in from where it rests normal-up, m",
    )
    mount_moving_mass: Float = Field(
        0.6,
        gt=0.0,
        description="what the spring carries, kg: the compliant end effector's own, lighter "
        "plate (the same radius) and the guide's carriage. The F/T sensor sits on the flange, "
        "before the spring, so its mass does not move with the plate",
    )
    mount_tilt_stiffness: Float = Field(
        0.0,
        ge=0.0,
        description="stiffness of two tilt axes of the mount (about the plate's x and y "
        "through the sensor face), N m/rad; 0 leaves them out (rigid in tilt)",
    )
    mount_tilt_damping: Float = Field(0.0, ge=0.0, description="their damping, N m s/rad")

    @field_validator("name")
    @classmethod
    def _folder_name(cls, name: str) -> str:
        if not re.fullmatch(r"[A-Za-z0-9_][A-Za-z0-9_.-]*", name) or ".." in name:
            invalid(f"must be a robot model folder name (e.g. rx90b), got {name!r}")
        return name


class BallConfig(ConfigModel):
    """The ball; defaults are a size-7 basketball."""

    _section: ClassVar[str] = "ball"

    radius: Annotated[Float, Cap(0.5)] = Field(0.119, gt=0.0, description="m (size 7: 0.119 m)")
    mass: Annotated[Float, Cap(20.0)] = Field(0.62, gt=0.0, description="kg (size 7: 0.62 kg)")
    hollow: Bool = Field(
        True,
        description="true for thin-shell inertia 2/3 m r^2, false for solid 2/5 m r^2",
    )
    drag_coefficient: Float = Field(
        0.5, ge=0.0, description="aerodynamic drag coefficient C_d, dimensionless"
    )
    restitution_plate: Float = Field(
        0.8,
        gt=0.0,
        lt=1.0,
        description="coefficient of restitution c_r against the plate (paper, appendix A2)",
    )
    restitution_floor: Float = Field(
        0.85, gt=0.0, lt=1.0, description="coefficient of restitution against the floor"
    )
    sliding_friction: Float = Field(
        0.8, ge=0.0, description="Coulomb sliding friction coefficient, dimensionless"
    )
    torsional_friction: Float = Field(0.005, ge=0.0, description="MuJoCo torsional friction, m")
    rolling_friction: Float = Field(0.0005, ge=0.0, description="MuJoCo rolling friction, m")
    contact_time: Annotated[Float, Cap(0.5)] = Field(
        0.012,
        gt=0.0,
        description="duration of an impact, s (a basketball on a hard surface: 10-20 ms); the "
        "plant's timestep must resolve it with at least 8 steps",
    )
    spin: Bool = Field(
        False,
        description="Magnus lift and spin decay on the ball in the plant on/off (off: the "
        "plant's ball feels gravity, drag and contacts only). The controller side never reads "
        "it (it assumes a spin-free ball); only the plant and the evaluation do",
    )
    lift_slope: Annotated[Float, Cap(10.0)] = Field(
        1.0,
        ge=0.0,
        description="a of the lift coefficient C_L(S) = a S / (1 + a S / C_L,max) with spin "
        "parameter S = r |omega| / |v|: dC_L/dS at S = 0, dimensionless",
    )
    lift_max: Annotated[Float, Cap(2.0)] = Field(
        0.5,
        gt=0.0,
        description="C_L,max, the lift coefficient C_L tends to at large S, dimensionless",
    )
    spin_decay_time: Annotated[Float, Cap(1e9)] = Field(
        30.0,
        gt=0.0,
        description="tau of the exponential spin decay omega(t) = omega_0 exp(-t / tau) (an "
        "aerodynamic torque -I omega / tau), s",
    )
    plant_drag_scale: Annotated[Float, Cap(10.0)] = Field(
        1.0,
        gt=0.0,
        description="the plant's drag constant is this factor times the one of this ball "
        "(`ballcatch.ball.drag_constant`), dimensionless; the controller side keeps assuming "
        "the configured ball (for studies of a model mismatch)",
    )


class WorldConfig(ConfigModel):
    """Simulation world."""

    _section: ClassVar[str] = "world"

    timestep: Float = Field(0.0005, ge=1e-5, le=0.01, description="physics integration step, s")
    gravity: Annotated[Float, Cap(50.0)] = Field(
        9.81, gt=0.0, description="gravitational acceleration magnitude, m/s^2, along -z"
    )
    air_density: Annotated[Float, Cap(100.0)] = Field(1.2, ge=0.0, description="kg/m^3")
    drag: Bool = Field(True, description="quadratic air drag on the ball on/off")


class CameraConfig(ConfigModel):
    """Stereo camera pair (paper, section II-B).

    The two cameras sit on a horizontal baseline parallel to the world x axis, centred at
    ``(baseline_centre_x, baseline_y, height_z)``, both verging on ``fixation_point``.
    """

    _section: ClassVar[str] = "cameras"

    width: Annotated[Int, Cap(16384)] = Field(1280, gt=0, description="image width, px")
    height: Annotated[Int, Cap(16384)] = Field(1024, gt=0, description="image height, px")
    focal_length_px: Annotated[Float, Cap(1e6)] = Field(
        667.0, gt=0.0, description="focal length, px (8 mm lens on 12 um pixels: 8e-3 / 12e-6)"
    )
    rate_hz: Annotated[Float, Cap(10_000.0)] = Field(150.0, gt=0.0, description="frame rate, Hz")
    latency: Annotated[Float, Cap(1.0)] = Field(
        0.010,
        ge=0.0,
        description="capture-to-arrival latency of a ball measurement at the controller, s "
        "(exposure readout, image processing, network; the paper's figure is not given)",
    )
    baseline: Annotated[Float, Cap(_WORLD)] = Field(
        2.0, gt=0.0, description="distance between the two camera centres, m"
    )
    baseline_y: Float = Field(
        3.5,
        ge=-_WORLD,
        le=_WORLD,
        description="world y of the baseline, m (paper: baseline 3.5 m from the robot base)",
    )
    baseline_centre_x: Float = Field(
        0.5, ge=-_WORLD, le=_WORLD, description="world x of the baseline centre, m"
    )
    height_z: Float = Field(1.5, ge=-_WORLD, le=_WORLD, description="world z of the cameras, m")
    fixation_point: Vec3 = Field(
        (0.5, 0.5, 0.8), description="point both optical axes pass through, m, world frame"
    )
    pixel_noise: Annotated[Float, Cap(100.0)] = Field(
        0.5, ge=0.0, description="image-point measurement noise std, px"
    )


HsvLevel = Annotated[Int, Field(ge=0, le=255)]
Hsv = Annotated[tuple[HsvLevel, HsvLevel, HsvLevel], Items(3)]


#: The image sources (`ballcatch.sim.imaging.make_source`; ``[perception] source``,
#: ``--perception``) and their former names, read as the current ones.
PERCEPTION_SOURCES = ("projected", "synthetic", "rendered")
FORMER_SOURCE_NAMES = {"ideal": "projected"}


class PerceptionConfig(ConfigModel):
    """Ball perception: image source, colour tracker, triangulation, timing, TCP link."""

    _section: ClassVar[str] = "perception"

    source: Annotated[Literal["projected", "synthetic", "rendered", "ideal"], Choice] = Field(
        "projected",
        description="projected (the projected ball centre + cameras.pixel_noise, no image), "
        "synthetic (OpenCV image synthesizer, the colour tracker) or rendered (MuJoCo "
        "offscreen rendering, the colour tracker); ideal, projected's former name, is read as "
        "projected",
    )

    latency_jitter: Annotated[Float, Cap(1.0)] = Field(
        0.002, ge=0.0, description="extra latency drawn from U(0, jitter) per measurement, s"
    )
    drop_probability: Float = Field(
        0.0, ge=0.0, lt=1.0, description="probability that a frame pair is lost"
    )
    hsv_low: Hsv = Field(
        (0, 120, 50), description="OpenCV HSV threshold of the ball's colour, low (H in 0..179)"
    )
    hsv_high: Hsv = Field((16, 255, 255), description="its high end")
    window_size: Annotated[Int, Cap(16384)] = Field(
        180, ge=16, description="side of the search window after a detection, px (paper: 180)"
    )
    min_blob_area: Annotated[Int, Cap(16384**2)] = Field(
        100, gt=0, description="smallest plausible ball area in the image, px"
    )
    max_blob_area: Annotated[Int, Cap(16384**2)] = Field(
        60_000, gt=0, description="largest plausible ball area in the image, px"
    )
    min_fill_ratio: Float = Field(
        0.55,
        gt=0.0,
        le=1.0,
        description="least blob area over its bounding-box area (a disc: pi/4 = 0.785, an "
        "upright box: 1)",
    )
    max_fill_ratio: Float = Field(
        0.9, gt=0.0, le=1.0, description="most blob area over its bounding-box area"
    )
    max_aspect_ratio: Float = Field(
        1.6, ge=1.0, description="longer over shorter bounding-box side"
    )
    max_epipolar_error: Float = Field(
        3.0, gt=0.0, description="largest distance of a match from its epipolar line, px"
    )
    max_size_mismatch: Float = Field(
        1.6,
        ge=1.0,
        description="largest ratio between a blob's area and the area the ball would have at "
        "the triangulated position (either way)",
    )
    floor_height: Float = Field(
        0.0,
        ge=-_WORLD,
        le=_WORLD,
        description="world z of the floor, m: with a registered rig, a triangulated ball "
        "centre less than 0.75 ball radii above it is refused (a ball-coloured object on the "
        "floor, not the ball)",
    )
    correct_sphere_centroid: Bool = Field(
        True, description="shift image centroids onto the projected ball centre"
    )
    synthetic_noise: Float = Field(
        2.0, ge=0.0, description="for the synthetic source: sensor noise, grey levels"
    )
    synthetic_clutter: Annotated[Int, Cap(1000)] = Field(
        0, ge=0, description="for the synthetic source: shapes of other colours in the background"
    )
    synthetic_distractors: Annotated[Int, Cap(1000)] = Field(
        0, ge=0, description="for the synthetic source: ball-coloured boxes and cones on the floor"
    )
    link_host: Str = Field("127.0.0.1", description="the controller's measurement server (TCP)")
    link_port: Int = Field(47474, ge=0, le=65535, description="its port")

    @field_validator("source", mode="before")
    @classmethod
    def _former_source_name(cls, value: Any) -> Any:
        return FORMER_SOURCE_NAMES.get(value, value) if isinstance(value, str) else value

    @model_validator(mode="after")
    def _ordered(self) -> PerceptionConfig:
        for low, high in (("min_blob_area", "max_blob_area"), ("min_fill_ratio", "max_fill_ratio")):
            if getattr(self, low) > getattr(self, high):
                invalid(
                    f"must be <= perception.{high} = {_fmt(getattr(self, high))}, "
                    f"got {_fmt(getattr(self, low))}",
                    low,
                )
        for k, (low, high) in enumerate(zip(self.hsv_low, self.hsv_high, strict=True)):
            if low > high:
                invalid(f"must be <= hsv_high[{k}] = {high}, got {low}", f"hsv_low[{k}]")
        return self


class EstimationConfig(ConfigModel):
    """Throw trigger and trajectory estimator (paper III-B, IV-A)."""

    _section: ClassVar[str] = "estimation"

    estimator: Annotated[Literal["drag_ekf", "rls", "drag_ekf_k"], Choice] = Field(
        "drag_ekf",
        description="drag_ekf (quadratic drag, covariance, gating, keeps updating) or rls (the "
        "paper's recursive least squares, eq. 1-3, frozen at t_b) or drag_ekf_k (the drag EKF "
        "with the drag constant in its state, prior from [ball])",
    )
    sample_period: Annotated[Float, Cap(5.0)] = Field(
        0.1,
        gt=0.0,
        description="T_s = t_b - t_a, s (paper: 100 ms, and 50 ms as the second case)",
    )
    trigger: Annotated[Literal["height", "gravity"], Choice] = Field(
        "height",
        description="height (the paper's) or gravity (vertical acceleration matches -g)",
    )
    trigger_height: Float = Field(
        0.5, ge=-_WORLD, le=_WORLD, description="threshold of the height trigger, m (paper: 0.5)"
    )
    measurement_std: Annotated[tuple[PositiveFloat, PositiveFloat, PositiveFloat], Items(3)] = (
        Field(
            (0.002, 0.006, 0.002), description="position noise per world axis assumed by the EKF, m"
        )
    )
    accel_noise: Float = Field(
        0.5, ge=0.0, description="the EKF's white acceleration noise, m/s^2/sqrt(Hz)"
    )
    gate_chi2: Float = Field(
        16.27,
        gt=0.0,
        description="the EKF's Mahalanobis gate (squared; 16.27 = 99.9 % for 3 dof)",
    )
    reinit_after_rejections: Annotated[Int, Cap(10_000)] = Field(
        3,
        ge=1,
        description="this many gated measurements in a row re-start the estimator from fresh "
        "measurements (a bounce)",
    )


class ControllerConfig(ConfigModel):
    """Joint-space PD controller with optional computed-torque feed-forward."""

    _section: ClassVar[str] = "controller"

    rate_hz: Annotated[Float, Cap(100_000.0)] = Field(
        1000.0, gt=0.0, description="control rate, Hz"
    )
    natural_frequency: Float = Field(
        60.0, gt=0.0, description="closed-loop PD natural frequency (bandwidth), rad/s"
    )
    damping_ratio: Float = Field(
        1.0, gt=0.0, description="closed-loop damping ratio, dimensionless (1 = critical)"
    )
    feedforward: Bool = Field(
        True, description="computed-torque (inverse-dynamics) feed-forward on/off"
    )
    friction_compensation: Bool = Field(
        True,
        description="add the model's dry joint friction (its frictionloss) along the desired "
        "velocity's sign, smoothed as tanh(qd_d / friction_smoothing)",
    )
    friction_smoothing: Float = Field(
        0.01, gt=0.0, description="joint speed over which that sign is smoothed, rad/s"
    )


class CatchingConfig(ConfigModel):
    """The closed catching loop: planning in flight, balancing, the episode (paper III-C.3)."""

    _section: ClassVar[str] = "catching"

    replan_period: Float = Field(
        0.05, gt=0.0, description="how often a plan is refined from the newest prediction, s"
    )
    replan_cutoff: Float = Field(
        0.05, ge=0.0, description="no refinement closer than this to the next contact, s"
    )
    final_window: Float = Field(
        0.0,
        ge=0.0,
        description="over the last final_window s before the catching contact, refine every "
        "final_replan_period s (0: no final window)",
    )
    final_replan_period: Float = Field(
        0.01, gt=0.0, description="the refinement period in the final window, s"
    )
    rebound_settle: Float = Field(
        0.12,
        ge=0.0,
        description="after a rebound, wait this long for fresh measurements before refining "
        "the catch, s (a refinement on too few measurements can commit the arm to a catch that "
        "a better estimate can no longer correct)",
    )
    impact_settle: Float = Field(
        0.03,
        ge=0.0,
        description="measurements captured up to this long after the planned first contact "
        "are not used for the rebound's estimate (the real contact may come a little later and "
        "lasts about 12 ms), s",
    )
    rebound_prior: Bool = Field(
        True,
        description="after a planned rebound, start the drag EKF from where the impact model "
        "says the ball leaves the plate (the measurements then correct it) instead of from the "
        "first fresh measurements alone",
    )
    rebound_prior_std: Annotated[tuple[PositiveFloat, PositiveFloat], Items(2)] = Field(
        (0.01, 0.1),
        description="(position m, velocity m/s) standard deviations of that prior",
    )
    balance_kp: Float = Field(
        5.0,
        ge=0.0,
        description="balancing stiffness, desired ball acceleration per metre off centre, 1/s^2",
    )
    balance_kd: Float = Field(
        3.0, ge=0.0, description="balancing damping, per m/s of ball speed on the plate, 1/s"
    )
    max_tilt: Float = Field(
        0.25,
        gt=0.0,
        description="the largest balancing tilt on top of the planned orientation, rad",
    )
    ft_filter_hz: Float = Field(
        10.0,
        gt=0.0,
        description="cut-off of the low-pass filter on the F/T ball-position estimate, Hz",
    )
    ft_velocity_filter_hz: Float = Field(
        3.0,
        gt=0.0,
        description="cut-off of the low-pass on its difference quotient (the ball's velocity "
        "on the plate), Hz",
    )
    mount_wrench_filter_hz: Float = Field(
        10.0,
        gt=0.0,
        description="on a compliant mount, cut-off of the two-stage low-pass on the ball's "
        "wrench before its contact point is taken (`control.mount_observer`), Hz",
    )
    tilt_filter_hz: Float = Field(
        4.0,
        gt=0.0,
        description="natural frequency of the critically damped filter that smooths the "
        "balancing tilt (bounds the plate's angular acceleration), Hz",
    )
    contact_force: Float = Field(
        2.0, gt=0.0, description="least normal force that counts as the ball lying on the plate, N"
    )
    balancing: Annotated[Literal["lqr", "pd"], Choice] = Field(
        "lqr",
        description="lqr (LQR on the ball-on-plate model, tilting about the model's free pivot "
        "and, near the rim, shifting the plate; `control.lqr_balancing`) or pd (PD on the ball, "
        "tilt about the plate centre)",
    )
    plate_estimator: Annotated[Literal["kalman", "lowpass"], Choice] = Field(
        "kalman",
        description="kalman (F/T and camera fused, `control.plate_estimator`) or lowpass (the "
        "F/T estimate low-pass filtered; ft_filter_hz)",
    )
    lqr_position: Float = Field(
        1000.0, gt=0.0, description="LQR weight on the ball's offset, 1/m^2"
    )
    lqr_velocity: Float = Field(40.0, ge=0.0, description="LQR weight on its speed, s^2/m^2")
    lqr_tilt_command: Float = Field(
        0.002,
        gt=0.0,
        description="LQR weight on the tilt's angular acceleration, s^4/rad^2",
    )
    max_tilt_accel: Float = Field(
        40.0,
        gt=0.0,
        description="the LQR's largest angular acceleration of the balancing tilt, rad/s^2",
    )
    max_shift: Float = Field(
        0.08,
        ge=0.0,
        description="the largest balancing shift of the plate along its surface, m",
    )
    max_shift_accel: Float = Field(
        5.0, gt=0.0, description="the LQR's largest acceleration of that shift, m/s^2"
    )
    balance_speed_fraction: Float = Field(
        0.95,
        gt=0.0,
        le=1.0,
        description="the balanced reference (plan plus balancing offsets) keeps every joint's "
        "speed within this fraction of its limit (or within the plan's own speed where the plan "
        "is faster): the balancing step of a period is scaled down until it does "
        "(`control.plate_balancer`)",
    )
    balance_limits: Annotated[Literal["always", "compliant", "never"], Choice] = Field(
        "always",
        description="where the balanced reference is held within the joints' speed "
        "(balance_speed_fraction), range and acceleration limits "
        "(`PlateBalancer._within_limits`): always, compliant (on the compliant end effector "
        "only) or never",
    )
    plate_accel_noise: Float = Field(
        0.3,
        gt=0.0,
        description="the plate filter's white acceleration noise of the ball, m/s^2/sqrt(Hz)",
    )
    ft_position_std: Float = Field(
        0.0015,
        gt=0.0,
        description="std of one F/T contact-point estimate assumed by the filter, m",
    )
    ft_alpha_std: Float = Field(
        0.0003,
        ge=0.0,
        description="its growth with the plate's angular acceleration, m per rad/s^2 (the "
        "plate's inertia under a mispredicted acceleration reads as a ball off centre)",
    )
    bounce_gap: Float = Field(
        0.025,
        gt=0.0,
        description="after the catching contact, this long without the ball pressing on the "
        "plate (F/T) is a bounce, s (a resting ball's contact chatters for up to 13 ms)",
    )
    recatch: Bool = Field(
        True,
        description="after a detected bounce, plan a catch of the rebound (else the plan goes on)",
    )
    ft_bias_std: Float = Field(
        0.003,
        gt=0.0,
        description="prior std of the F/T estimate's bias assumed by the filter, m",
    )
    duration: Annotated[Float, Cap(60.0)] = Field(
        3.0,
        gt=0.5,
        description="least episode length from release, s (the judge looks at its last 0.5 s)",
    )
    max_duration: Annotated[Float, Cap(120.0)] = Field(
        6.0,
        gt=0.5,
        description="the episode goes on past duration while the ball lies on the plate but "
        "has not settled (`ballcatch.sim.judge.settle_time`), up to this long, s, >= duration",
    )

    @model_validator(mode="after")
    def _durations(self) -> CatchingConfig:
        if self.max_duration < self.duration:
            invalid(
                f"must be >= catching.duration = {_fmt(self.duration)}, "
                f"got {_fmt(self.max_duration)}",
                "max_duration",
            )
        return self


#: Each strategy's settings model by the strategy's name, read from the sub-table
#: ``[planning.<name>]`` (`PlanningConfig`); filled by `strategy_settings` in the strategies'
#: modules when `ballcatch.planning.strategies` is imported.
STRATEGY_SETTINGS: dict[str, type[ConfigModel]] = {}

Settings = TypeVar("Settings", bound="ConfigModel")


def strategy_settings(name: str) -> Callable[[type[Settings]], type[Settings]]:
    """Class decorator: register a strategy's settings model as ``[planning.<name>]`` (its
    ``_section`` is ``planning.<name>``, the prefix of its error paths)."""

    def add(cls: type[Settings]) -> type[Settings]:
        if name in STRATEGY_SETTINGS and STRATEGY_SETTINGS[name] is not cls:
            raise ValueError(f"strategy settings {name!r} registered twice")
        cls._section = f"planning.{name}"
        STRATEGY_SETTINGS[name] = cls
        return cls

    return add


def _strategy_tables() -> Mapping[str, type[ConfigModel]]:
    import ballcatch.planning.strategies  # noqa: F401  (registers the strategies' settings)

    return STRATEGY_SETTINGS


class PlanningConfig(ConfigModel):
    """The catch planner (paper III-C.2 and beyond it; docs/planning.md).

    The fields come in three groups: strategies and timing (``strategy_set`` to
    ``replan_window``), the paper's planner (``deceleration`` to ``min_stop_height``), and the
    moving first contact and the second contact beyond the paper (``free_turn`` on). A
    strategy's own settings are its sub-table, ``[planning.<strategy>]``, read into the model it
    registers (`strategy_settings`): ``cfg.planning.moving.exit_up``; a strategy that
    registers none has no sub-table.

    A strategy set (`ballcatch.planning.strategy_sets.SET_SETTINGS`; ``paper``: the paper's
    stop, no free turn, its search, and a 0.1 s budget, as its plans take 30-200 ms) brings its
    own values for some fields: those the scenario does not set (not in ``model_fields_set``:
    a value written in the file or given to the constructor or `replace` stays, whatever it
    is). An explicit ``strategies`` list takes them all from here.
    """

    _section: ClassVar[str] = "planning"
    #: the strategies' sub-tables are kept as extra fields (each an instance of its model)
    model_config = ConfigDict(extra="allow")

    def __init__(self, **data: Any) -> None:
        tables = _strategy_tables()
        for key, value in data.items():
            if key in type(self).model_fields:
                continue
            if key in tables:
                if isinstance(value, Mapping):
                    data[key] = _from_dict(tables[key], value, _join(self._section, key))
                elif not isinstance(value, tables[key]):
                    raise ConfigError(
                        _join(self._section, key),
                        f"expected {tables[key].__name__}, got {_describe(value)}",
                    )
                continue
            moved = self._moved(key)
            if moved is not None:
                raise ConfigError(_join(self._section, key), moved)
            names = ", ".join([*type(self).model_fields, *tables])
            raise ConfigError(self._section, f"unknown field {key!r} (known: {names})")
        super().__init__(**data)
        extra = self.__pydantic_extra__
        assert extra is not None
        for name, model in tables.items():
            if name not in extra:
                extra[name] = model()  # its defaults, not set

    @classmethod
    def _tables(cls) -> Mapping[str, type[ConfigModel]]:
        return _strategy_tables()

    @classmethod
    def _moved(cls, key: str) -> str | None:
        """Where a key that belongs to a strategy's sub-table went, or None."""
        for name, model in _strategy_tables().items():
            if key in model.model_fields:
                return f"moved to [planning.{name}] {key}"
        return None

    strategy_set: Annotated[Literal[tuple(STRATEGY_SETS)], Choice] = Field(  # type: ignore[valid-type]
        next(iter(STRATEGY_SETS)),
        description="default (the moving first contact, then the direct catch) or paper (the "
        "paper's: direct first, then indirect, eq. 6-10); a set brings its own values for some "
        "of the settings it does not set (`ballcatch.planning.strategy_sets.SET_SETTINGS`)",
    )
    strategies: Annotated[tuple[Str, ...], Items()] = Field(
        (),
        description="an explicit list of registered strategy names, tried in order; overrides "
        "strategy_set when not empty (`ballcatch.planning.strategy.STRATEGIES`)",
    )
    timing: Annotated[Literal["budget", "measured"], Choice] = Field(
        "budget",
        description="budget (deterministic: every plan takes effect budget s after the "
        "decision, the work is bounded by max_builds; plans whose wall time exceeds the budget "
        "are counted late) or measured (a plan takes effect after its measured compute time; a "
        "plan that took longer than the time planned for is dropped)",
    )
    budget: Float = Field(
        0.010, gt=0.0, description="simulated time a plan is given before it takes effect, s"
    )
    max_builds: Annotated[Int, Cap(1000)] = Field(
        3,
        ge=1,
        description="the work limit: full trajectories built and checked per planning call",
    )
    retry_after_decline: Bool = Field(
        True,
        description="plan again from newer predictions while the ball is in the air after a "
        "decision not to catch",
    )
    replan_window: Float = Field(
        0.05,
        gt=0.0,
        description="planning again in flight, a strategy first looks for its first contact "
        "within this much of the plan in force's, s (the whole search only if that fails)",
    )
    deceleration: Float = Field(
        30.0, gt=0.0, description="|a_e| after the catch, m/s^2 (paper: 30)"
    )
    min_stop_time: Float = Field(
        0.25,
        ge=0.0,
        description="the stop after a catch lasts at least this long, s (the deceleration is "
        "lowered for slow catches): a ball that arrives dt late meets a plate that has slowed "
        "by |a_e| dt, so a gentle stop forgives timing errors (paper: 0)",
    )
    candidates: Annotated[Int, Cap(1000)] = Field(
        8,
        ge=1,
        description="how many of its screened candidates a strategy hands on (the paper: its 10 "
        "best-scored catch points)",
    )
    candidate_spacing: Float = Field(
        0.02, ge=0.0, description="least time between two candidates, s"
    )
    candidate_step: Float = Field(
        0.005, ge=1e-4, description="sampling of the predicted trajectory for candidates, s"
    )
    min_lead_time: Float = Field(
        0.1, ge=0.0, description="least time from planning to the first contact, s"
    )
    horizon: Annotated[Float, Cap(10.0)] = Field(
        1.2, gt=0.0, description="how far ahead candidates are looked for, s"
    )
    check_dt: Float = Field(0.002, ge=1e-4, description="sampling of the full kinematic check, s")
    torque_dt: Float = Field(0.02, ge=1e-4, description="sampling of the torque check, s")
    torque_margin: Float = Field(
        0.9, gt=0.0, le=1.0, description="fraction of the torque limits a plan may use"
    )
    speed_margin: Float = Field(
        1.0, gt=0.0, le=1.0, description="fraction of the joint speed limits a plan may use"
    )
    range_margin: Float = Field(
        math.radians(5.0),
        ge=0.0,
        le=0.5,
        description="from the catching contact on (the stop and the pose at rest), every joint "
        "keeps at least this far from both ends of its range, rad: room for the balancing, "
        'which tilts the plate with every joint (docs/planning.md, "Room at the range ends")',
    )
    floor_clearance: Float = Field(
        0.05, ge=0.0, description="least height of the plate's lowest rim point, m"
    )
    base_keep_out: Float = Field(
        0.25,
        ge=0.0,
        description="the plate centre and the wrist centre stay this far from the base axis "
        "below base_height, m",
    )
    base_height: Float = Field(
        0.6, ge=-_WORLD, le=_WORLD, description="the height of that keep-out, m"
    )
    arm_clearance: Float = Field(
        0.01,
        ge=0.0,
        description="a ball at the plate centre keeps this far from the arm's collision geoms "
        "(`ballcatch.robot.clearance`) at every contact and at rest after the stop, m: a wrist "
        "folded back brings the forearm within the ball's reach",
    )
    branch_tries: Annotated[Int, Cap(100)] = Field(
        2, ge=1, description="contact configurations built per candidate, best first"
    )
    min_approach: Float = Field(
        0.15,
        gt=0.0,
        description="shortest approach a robot at rest may take (it may wait before), s",
    )
    level_time: Float = Field(
        0.15, gt=0.0, description="least time from the catch to a level plate, s"
    )
    min_transfer: Float = Field(
        0.1,
        gt=0.0,
        description="least time from a rebound to the catch, s (the paper's indirect catch)",
    )
    min_catch_speed: Float = Field(
        0.5,
        ge=0.0,
        description="a catch after a rebound meets the ball falling at least this fast, m/s: "
        "near the top of its flight a few millimetres of height are tens of milliseconds of "
        "timing",
    )
    min_stop_height: Float = Field(
        0.2,
        ge=0.0,
        description="the lowest a level plate may stop after a catch, above floor_clearance, m",
    )
    free_turn: Bool = Field(
        True,
        description="leave the round plate's turn about its normal free: joint 6 (which turns "
        "the plate about it) stays where it is at every contact, instead of the least turn from "
        "the plate's current orientation (the paper's convention here). It makes no more throws "
        "plannable, but the closed loop catches more with it (docs/planning.md)",
    )
    rebound_restitution: Float = Field(
        0.76,
        gt=0.0,
        lt=1.0,
        description="the apparent restitution of a rebound off the moving, PD-controlled plate: "
        "the ball's normal speed relative to the plate's planned velocity after the impact over "
        "before (the arm yields a little; measured in the plant, docs/planning.md; checked by "
        "tests/planning/test_impact_in_plant.py)",
    )
    catch_step: Float = Field(
        0.01, ge=1e-4, description="sampling of second-contact times along a rebound, s"
    )
    refine_lead: Float = Field(
        0.04,
        gt=0.0,
        description="the earliest a catch re-planned after a rebound may come, from now, s",
    )
    ball_clearance: Float = Field(
        0.02,
        ge=0.0,
        description="how far the plate keeps from the flying ball, m; over the last "
        "clearance_close s before a contact the gap may fall as the cube of the time left (a "
        "matched plate closes in so)",
    )
    clearance_close: Float = Field(
        0.12, gt=0.0, description="that closing time before a contact, s"
    )
    stop_shapes: Annotated[tuple[Str, ...], Items()] = Field(
        ("cartesian", "joint"),
        description="cartesian (eq. 7-8 with levelling) and/or joint (each joint on its own "
        "quintic to rest, the ball kept pressed), tried in order",
    )
    joint_stop_time: Float = Field(0.2, gt=0.0, description="duration of a joint-shaped stop, s")
    min_press: Float = Field(
        0.2,
        ge=0.0,
        description="the ball's contact force while the plate stops, at least this fraction of "
        "its weight",
    )
    press_friction: Float = Field(
        0.6,
        gt=0.0,
        description="the contact force's tangential part at most this fraction of its normal "
        "part (inside the friction cone, with margin)",
    )

    @model_validator(mode="after")
    def _lists(self) -> PlanningConfig:
        for shape in self.stop_shapes:
            if shape not in ("cartesian", "joint"):
                invalid(f"expected cartesian or joint, got {shape!r}", "stop_shapes")
        if not self.stop_shapes:
            invalid("must name at least one stop shape", "stop_shapes")
        return self

    @model_validator(mode="after")
    def _strategy_set(self) -> PlanningConfig:
        """Take the strategy set's settings for the fields not set (they stay unset)."""
        if not self.strategies:
            for name, value in SET_SETTINGS[self.strategy_set].items():
                if name not in self.model_fields_set:
                    object.__setattr__(self, name, value)
        return self


Tilt = Annotated[Float, Field(ge=0.0, lt=90.0)]
GridAxis = Annotated[tuple[Coord, Coord, Coord], Items(3)]


class CatchRegionConfig(ConfigModel):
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

    Each axis is (low, high, step) with low < high, 0 < step <= high - low and a whole number
    of steps from low to high. The defaults: x 0.25-0.85 m, y -0.6-0.8 m, z 0.2-1.6 m every
    5 cm, tilts 0-75 deg every 7.5 deg towards +y.
    """

    _section: ClassVar[str] = "catch_region"

    x: GridAxis = Field(
        (0.25, 0.85, 0.05),
        description="(low, high, step) of the plate centre's x, m, world frame: a catch point "
        'outside the box is refused ("outside the catch region")',
    )
    y: GridAxis = Field((-0.6, 0.8, 0.05), description="(low, high, step) of its y, m")
    z: GridAxis = Field((0.2, 1.6, 0.05), description="(low, high, step) of its z, m")
    tilt_deg: Annotated[tuple[Tilt, Tilt, Tilt], Items(3)] = Field(
        (0.0, 75.0, 7.5),
        description="(low, high, step) of the plate normal's tilt from vertical towards the "
        "thrower, deg: the table's orientation axis. A normal tilted away from the thrower, or "
        "beyond high, scores 0",
    )
    thrower_azimuth_deg: Float = Field(
        90.0,
        ge=-360.0,
        le=360.0,
        description="the direction from the robot base towards the thrower in the horizontal "
        "plane, deg, measured from +x towards +y (90: the thrower on +y, the paper's geometry; "
        "0: on +x). A tilt a gives the normal (sin a cos b, sin a sin b, cos a) with b the "
        "azimuth; a normal is looked up by its tilt in the vertical plane through that "
        "direction (a sideways component is ignored)",
    )

    @model_validator(mode="after")
    def _grid(self) -> CatchRegionConfig:
        for name in ("x", "y", "z", "tilt_deg"):
            low, high, step = getattr(self, name)
            if not low < high:
                invalid(
                    f"must be > the low end {name}[0] = {_fmt(low)}, got {_fmt(high)}", f"{name}[1]"
                )
            if not step > 0.0:
                invalid(f"the step must be > 0, got {_fmt(step)}", f"{name}[2]")
            span = high - low
            if step > span * (1.0 + 1e-9):
                invalid(
                    f"the step must be <= the range {name}[1] - {name}[0] = {_fmt(span)}, "
                    f"got {_fmt(step)}",
                    f"{name}[2]",
                )
            steps = span / step
            if abs(steps - round(steps)) > 1e-6:
                invalid(
                    f"the step must divide the range {name}[1] - {name}[0] = {_fmt(span)} "
                    f"into whole steps, got {_fmt(step)} ({steps:.4g} steps)",
                    f"{name}[2]",
                )
        axes = (self.x, self.y, self.z, self.tilt_deg)
        poses = math.prod(round((high - low) / step) + 1 for low, high, step in axes)
        if poses > _MAX_GRID:
            invalid(f"the table would hold {poses} poses, more than {_MAX_GRID}: larger steps")
        return self


class SafetyConfig(ConfigModel):
    """The controller side's safety supervisor (`ballcatch.control.safety`, docs/catching.md)."""

    _section: ClassVar[str] = "safety"

    enabled: Bool = Field(
        True,
        description="take over with a protective stop on a violation; false: only watch (the "
        "checks are counted and the first event recorded, nothing is stopped)",
    )
    joint_margin: Float = Field(
        0.01,
        ge=0.0,
        description="how far a measured joint angle may go past its range before a trip, rad "
        "(the commanded angle may not leave the range at all)",
    )
    speed_margin: Float = Field(
        0.05,
        ge=0.0,
        description="a measured or commanded joint speed may exceed its limit by this fraction",
    )
    saturation_time: Float = Field(
        0.05,
        gt=0.0,
        description="a commanded torque beyond its limit (before saturation) this long without "
        "a break trips, s (the plans saturate a joint for up to 14 ms)",
    )
    floor_margin: Float = Field(
        0.02,
        ge=0.0,
        description="the plate's lowest rim point and the wrist centre stay this high above the "
        "floor (z = 0), m",
    )
    keep_out_radius: Float = Field(
        0.2,
        ge=0.0,
        description="the plate centre and the wrist centre stay this far from the base axis "
        "below keep_out_height, m: a cylinder about the base",
    )
    keep_out_height: Float = Field(0.6, ge=0.0, description="the height of that cylinder, m")
    measurement_timeout: Float = Field(
        0.25,
        gt=0.0,
        description="while a plan is in force and the ball is in flight before its catching "
        "contact, this long without a ball measurement arriving trips, s",
    )
    stop_deceleration: Annotated[
        tuple[
            PositiveFloat, PositiveFloat, PositiveFloat, PositiveFloat, PositiveFloat, PositiveFloat
        ],
        Items(6),
    ] = Field(
        (20.0, 20.0, 50.0, 100.0, 100.0, 100.0),
        description="the protective stop's largest deceleration per joint, rad/s^2",
    )
    stop_torque_fraction: Float = Field(
        0.9,
        gt=0.0,
        le=1.0,
        description="the stop is slowed until the controller model's torque along it stays "
        "within this fraction of the torque limits",
    )


def _section_field(cls: type[ConfigModel]) -> Any:
    """A scenario field holding section ``cls`` (an instance of it: a table is read by
    `config_from_dict`), its default the section's defaults."""
    return Field(default_factory=cls, description=f"the [{cls._section}] table")


class ScenarioConfig(ConfigModel):
    """The complete scenario: one section per subsystem (TOML tables of the same name) plus the
    random seed."""

    _section: ClassVar[str] = ""

    robot: Annotated[RobotConfig, BeforeValidator(_section_of(RobotConfig))] = _section_field(
        RobotConfig
    )
    ball: Annotated[BallConfig, BeforeValidator(_section_of(BallConfig))] = _section_field(
        BallConfig
    )
    world: Annotated[WorldConfig, BeforeValidator(_section_of(WorldConfig))] = _section_field(
        WorldConfig
    )
    cameras: Annotated[CameraConfig, BeforeValidator(_section_of(CameraConfig))] = _section_field(
        CameraConfig
    )
    perception: Annotated[PerceptionConfig, BeforeValidator(_section_of(PerceptionConfig))] = (
        _section_field(PerceptionConfig)
    )
    estimation: Annotated[EstimationConfig, BeforeValidator(_section_of(EstimationConfig))] = (
        _section_field(EstimationConfig)
    )
    controller: Annotated[ControllerConfig, BeforeValidator(_section_of(ControllerConfig))] = (
        _section_field(ControllerConfig)
    )
    catching: Annotated[CatchingConfig, BeforeValidator(_section_of(CatchingConfig))] = (
        _section_field(CatchingConfig)
    )
    planning: Annotated[PlanningConfig, BeforeValidator(_section_of(PlanningConfig))] = (
        _section_field(PlanningConfig)
    )
    catch_region: Annotated[CatchRegionConfig, BeforeValidator(_section_of(CatchRegionConfig))] = (
        _section_field(CatchRegionConfig)
    )
    safety: Annotated[SafetyConfig, BeforeValidator(_section_of(SafetyConfig))] = _section_field(
        SafetyConfig
    )
    seed: Int = Field(
        0,
        ge=0,
        le=_INT64_MAX,
        description="random seed for all stochastic parts (noise, model mismatch), 64-bit",
    )

    @model_validator(mode="after")
    def _rates(self) -> ScenarioConfig:
        dt = self.world.timestep
        if 8.0 * dt > self.ball.contact_time + 1e-12:
            invalid(
                f"must resolve an impact with 8 steps: <= ball.contact_time / 8 = "
                f"{_fmt(self.ball.contact_time / 8.0)}, got {_fmt(dt)}",
                "world.timestep",
            )
        steps = 1.0 / (self.controller.rate_hz * dt)
        if not math.isfinite(steps) or steps < 1.0 - 1e-9 or abs(steps - round(steps)) > 1e-6:
            invalid(
                f"must divide the plant rate 1 / world.timestep = {_fmt(1.0 / dt)} Hz, "
                f"got {_fmt(self.controller.rate_hz)}",
                "controller.rate_hz",
            )
        return self


# --------------------------------------------------------------------------------------------
# dict / TOML conversion
# --------------------------------------------------------------------------------------------


def _from_dict(cls: type[ConfigModel], data: Any, path: str) -> Any:
    """Build model ``cls`` from a mapping; missing keys take defaults (and are not set)."""
    if not isinstance(data, Mapping):
        raise ConfigError(path, f"expected a table, got {_describe(data)}")
    tables = cls._tables()
    names = [*cls.model_fields, *tables]
    kind = "key" if path else "section"
    kwargs: dict[str, Any] = {}
    for key, value in data.items():
        key_path = _join(path, str(key))
        if key not in names:
            moved = cls._moved(str(key))
            raise ConfigError(key_path, moved or f"unknown {kind} (known: {', '.join(names)})")
        if key in tables:
            kwargs[key] = _from_dict(tables[key], value, key_path)
            continue
        tp = _item_type(cls.model_fields[key].annotation)
        if isinstance(tp, type) and issubclass(tp, ConfigModel) and not isinstance(value, tp):
            value = _from_dict(tp, value, key_path)
        kwargs[key] = value
    return cls(**kwargs)


def config_from_dict(data: Mapping[str, Any]) -> ScenarioConfig:
    """Build a validated :class:`ScenarioConfig` from nested mappings (e.g. parsed TOML).

    Missing sections and keys take their defaults; unknown ones raise :class:`ConfigError`.
    The keys given are the fields set (``model_fields_set``).
    """
    return _from_dict(ScenarioConfig, data, "")


def _to_plain(value: Any) -> Any:
    if isinstance(value, BaseModel):
        names = (*type(value).model_fields, *(value.model_extra or {}))
        return {name: _to_plain(getattr(value, name)) for name in names}
    if isinstance(value, tuple):
        return [_to_plain(v) for v in value]
    return value


def config_to_dict(cfg: ConfigModel) -> dict[str, Any]:
    """Nested plain dict of ``cfg`` (tuples become lists), every field, suitable for TOML or
    JSON."""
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

    write_atomic(path, tomli_w.dumps(config_to_dict(cfg)))
