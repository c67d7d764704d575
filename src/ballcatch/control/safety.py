"""The controller side's safety supervisor: every torque the catcher sends passes it.

`SafetySupervisor` sits between the `Catcher` (planning, balancing, the joint controller) and the
plant. It reads only what the controller side has: the `RobotSensors` of each control period,
the commanded reference (q_d, qd_d) and the torques the control law asked for, and the arrival
times of the ball measurements. It knows nothing of the planner's plans beyond whether the
catcher still expects measurements. Every control period it checks (``[safety]``,
`ballcatch.config.SafetyConfig`):

* ``joint_range``: the commanded angle inside the joint's range, the measured one at most
  ``joint_margin`` past it;
* ``joint_speed``: commanded and measured joint speeds at most ``1 + speed_margin`` times their
  limits;
* ``torque``: the torque sent within the limits, and no joint's demanded torque (before
  saturation) beyond its limit for longer than ``saturation_time`` without a break;
* ``floor``: the plate's lowest rim point and the wrist centre (fk of the measured angles) at
  least ``floor_margin`` above the floor (z = 0);
* ``keep_out``: the plate centre and the wrist centre outside the cylinder of radius
  ``keep_out_radius`` about the base axis below ``keep_out_height``;
* ``lost_measurements``: while the catcher expects measurements (a plan in force, the ball in
  flight before its catching contact), none arrived for longer than ``measurement_timeout``;
* ``link_lost``: the measurement link reported its connection lost (`on_link_lost`) while the
  catch still needed the cameras (a loss once the ball lies on the plate is counted, not a trip).

On the first violation it trips (for the rest of the episode): it plans a `ProtectiveStop` from
the measured state and the joint controller tracks that instead of the catcher's reference.
With ``enabled = false`` it only watches: the checks are counted and the first event kept, and
nothing is stopped.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ballcatch import kernels
from ballcatch.config import SafetyConfig
from ballcatch.control.joint_controller import ControlOutput, JointController
from ballcatch.kernels import SAFETY_RANGE, SAFETY_SPEED, SAFETY_TORQUE, SAFETY_WORKSPACE
from ballcatch.robot import JOINT_NAMES, Robot
from ballcatch.robot.kinematics import Array
from ballcatch.robot.solver import AnalyticKinematics
from ballcatch.sensors import RobotSensors

#: The supervisor's checks, in the order they are evaluated within a control period.
CHECKS = (
    "joint_range",
    "joint_speed",
    "torque",
    "floor",
    "keep_out",
    "lost_measurements",
    "link_lost",
)


@dataclass(frozen=True)
class SafetyEvent:
    """One violation the supervisor saw.

    Attributes:
        t: time of the control period (or of the link's report), s.
        kind: one of `CHECKS`.
        source: ``commanded`` (the reference or the torque), ``measured`` (the sensors),
            ``measurements`` (their arrival) or ``link``.
        quantity: what was off: a joint name (``joint3``), ``plate``, ``wrist``, ``gap`` or
            ``link``.
        value: the value seen (rad, rad/s, N m, m or s), or None.
        limit: the limit it broke, in the same unit (signed for a joint range), or None.
    """

    t: float
    kind: str
    source: str
    quantity: str
    value: float | None = None
    limit: float | None = None

    def to_dict(self) -> dict:
        return {
            "t": round(float(self.t), 6),
            "kind": self.kind,
            "source": self.source,
            "quantity": self.quantity,
            "value": None if self.value is None else float(self.value),
            "limit": None if self.limit is None else float(self.limit),
        }


@dataclass(frozen=True)
class ProtectiveStop:
    """Every joint decelerated at a constant rate to rest from (q0, qd0) at t0, then held.

    The joints are synchronised (all reach rest together at the time the slowest needs at its
    largest deceleration, so that the arm stays on the line its velocity points along), except
    a joint that would then pass the end of its range: it brakes harder, as hard as needed to
    stop at the range's end, up to its largest deceleration. A joint that cannot stop inside
    its range even at that deceleration (``within_ranges`` false) brakes at it and its
    reference is held at the range's end: braking harder is not possible within the limits,
    and the plant's joint stop takes the rest.

    Attributes:
        t0: when the stop begins, s.
        q0, qd0: (n_joints,) the state it begins from, rad, rad/s.
        deceleration: (n_joints,) each joint's constant deceleration, rad/s^2 (>= 0).
        durations: (n_joints,) how long each joint brakes, s.
        lower, upper: (n_joints,) the joint ranges, rad.
        within_ranges: whether every joint comes to rest inside its range.
    """

    t0: float
    q0: Array
    qd0: Array
    deceleration: Array
    durations: Array
    lower: Array
    upper: Array
    within_ranges: bool

    @classmethod
    def plan(
        cls,
        t0: float,
        q0: Array,
        qd0: Array,
        robot: Robot,
        max_deceleration: Array,
        dynamics=None,
        torque_fraction: float = 1.0,
    ) -> ProtectiveStop:
        """The stop from (q0, qd0) (n_joints,) at t0 (s) within ``max_deceleration``
        (n_joints,) rad/s^2.

        With ``dynamics`` (the controller's `DynamicsModel`) the synchronised stop is slowed
        (its duration times 1.2 at a time, up to 30 times) until the model's torque at its
        start, middle and end stays within ``torque_fraction`` of the torque limits, or within
        what gravity and the velocity terms need there if that is more (no deceleration
        changes those).
        """
        q0 = np.asarray(q0, dtype=float).copy()
        qd0 = np.asarray(qd0, dtype=float).copy()
        a_max = np.broadcast_to(np.asarray(max_deceleration, dtype=float), (robot.n_joints,))
        lower, upper = robot.joint_limits[:, 0].copy(), robot.joint_limits[:, 1].copy()
        speed, direction = np.abs(qd0), np.sign(qd0)
        T = float(np.max(speed / a_max))
        if dynamics is not None and T > 0.0:
            allowed = torque_fraction * robot.torque_limits
            for _ in range(30):
                a = speed / T
                if _torque_fits(dynamics, q0, qd0, direction * a, T, allowed):
                    break
                T *= 1.2
        moving = speed > 0.0
        deceleration = np.where(moving, speed / T if T > 0.0 else 0.0, 0.0)
        within = True
        room = np.maximum(np.where(direction > 0, upper - q0, q0 - lower), 0.0)
        for j in np.flatnonzero(moving):
            if speed[j] ** 2 / (2.0 * deceleration[j]) <= room[j]:
                continue
            need = speed[j] ** 2 / (2.0 * room[j]) if room[j] > 0.0 else math.inf
            if need <= a_max[j] * (1.0 + 1e-12):
                deceleration[j] = need
            else:
                deceleration[j] = a_max[j]
                within = False
        durations = np.where(moving, speed / np.where(moving, deceleration, 1.0), 0.0)
        return cls(float(t0), q0, qd0, deceleration, durations, lower, upper, within)

    @property
    def t_end(self) -> float:
        """When every joint is at rest, s."""
        return self.t0 + float(np.max(self.durations))

    def evaluate(self, t: float) -> tuple[Array, Array, Array]:
        """The stop's (q, qd, qdd), each (n_joints,), at t (s); before t0 its start state."""
        s = np.minimum(max(t - self.t0, 0.0), self.durations)
        signed = np.sign(self.qd0) * self.deceleration
        qd = self.qd0 - signed * s
        q = self.q0 + self.qd0 * s - 0.5 * signed * s * s
        qdd = np.where(t - self.t0 < self.durations, -signed, 0.0)
        held = (q < self.lower) | (q > self.upper)
        if held.any():  # (within the ranges: rounding at a range's end)
            q = np.minimum(np.maximum(q, self.lower), self.upper)
            if not self.within_ranges:  # the reference waits at the range's end
                qd, qdd = np.where(held, 0.0, qd), np.where(held, 0.0, qdd)
        return q, qd, qdd

    def to_dict(self) -> dict:
        return {
            "t_start": round(self.t0, 6),
            "t_rest": round(self.t_end, 6),
            "deceleration": [round(float(a), 6) for a in self.deceleration],
            "within_ranges": self.within_ranges,
        }


def _torque_fits(dynamics, q0, qd0, signed, T, allowed) -> bool:
    """Whether the controller model's torque along the stop (q0, qd0, deceleration
    ``signed``, duration T) stays within ``allowed`` (or within what the velocity and gravity
    terms alone need there) at its start, middle and end."""
    for s in (0.0, 0.5 * T, T):
        q = q0 + qd0 * s - 0.5 * signed * s * s
        qd = qd0 - signed * s
        tau = np.abs(dynamics.inverse_dynamics(q, qd, -signed))
        floor = np.abs(dynamics.bias(q, qd))
        if np.any(tau > np.maximum(allowed, floor) + 1e-9):
            return False
    return True


class SafetySupervisor:
    """The checks of the module docstring, every control period, and the protective stop.

    Args:
        cfg: the ``[safety]`` section.
        robot: joint ranges, speed and torque limits, kinematics.
        controller: the joint controller (its rate, model and control law track the stop).

    Attributes:
        counts: control periods in which each check of `CHECKS` saw a violation (the stop's
            periods included; ``link_lost``: reports of the link).
        event: the first violation (`SafetyEvent`), or None.
        tripped: whether the protective stop has taken over (for the rest of the episode).
        stop: the `ProtectiveStop` once planned, or None.
    """

    def __init__(self, cfg: SafetyConfig, robot: Robot, controller: JointController) -> None:
        self.cfg, self.robot, self.controller = cfg, robot, controller
        self.counts = dict.fromkeys(CHECKS, 0)
        self.event: SafetyEvent | None = None
        self.tripped = False
        self.stop: ProtectiveStop | None = None
        # the limits as lists of floats: for six joints a loop over floats costs a fraction of
        # numpy's calls on (6,) arrays, and this runs every control period
        lower, upper = robot.joint_limits[:, 0], robot.joint_limits[:, 1]
        self._commanded_range = (lower - 1e-9).tolist(), (upper + 1e-9).tolist()
        self._measured_range = (
            (lower - cfg.joint_margin).tolist(),
            (upper + cfg.joint_margin).tolist(),
        )
        self._speed = ((1.0 + cfg.speed_margin) * robot.velocity_limits).tolist()
        self._torque = robot.torque_limits.tolist()
        self._torque_sent = (robot.torque_limits * (1.0 + 1e-9)).tolist()
        self._dt = 1.0 / controller.cfg.rate_hz
        self._longest = cfg.saturation_time + 1e-12  # s, the demanded torque's longest saturation
        self._saturated_periods = np.zeros(robot.n_joints, dtype=np.int64)
        # the same limits as rows of one array, and the plate's and keep-out's sizes, for the
        # compiled form of the checks (`kernels.safety_flags`)
        self._limits = np.array([*self._commanded_range, *self._measured_range, self._speed,
                                 self._torque_sent, self._torque])  # fmt: skip
        self._rows_shape = (6, robot.n_joints)
        self._shape = np.array(
            [robot.plate_radius, cfg.floor_margin, cfg.keep_out_radius, cfg.keep_out_height]
        )
        # the analytic solver's wrist centre is a step back from the plate's pose: the kernel
        # takes it from there (the same operations) instead of a second fk and numpy's
        kinematics = robot.kinematics
        self._d6 = kinematics.geometry.d6 if type(kinematics) is AnalyticKinematics else math.nan
        self._last_arrival = -math.inf
        self._armed_since: float | None = None
        self.link_lost_at: float | None = None  # s, when the link was reported lost

    # ---- inputs ------------------------------------------------------------------------------
    def on_measurement(self, t_arrival: float) -> None:
        """A ball measurement arrived at ``t_arrival`` (s)."""
        self._last_arrival = max(self._last_arrival, float(t_arrival))

    def on_link_lost(self, t: float, needed: bool = True) -> None:
        """The measurement link reported its connection lost at t (s): trip if the catch still
        ``needed`` the measurements; otherwise (the ball on the plate, balanced on the F/T
        sensor alone) count and record it (``link_lost_at``) without stopping."""
        self.counts["link_lost"] += 1
        self.link_lost_at = float(t)
        if needed:
            self._trip(SafetyEvent(float(t), "link_lost", "link", "link"))

    # ---- every control period ----------------------------------------------------------------
    def supervise(
        self,
        sensors: RobotSensors,
        q_d: Array,
        qd_d: Array,
        output: ControlOutput,
        expecting_measurements: bool = False,
    ) -> ControlOutput:
        """Check one control period; return ``output`` unchanged if nothing is wrong (and the
        stop has not taken over), else the torques of the protective stop."""
        if self.tripped:
            return self.stop_output(sensors)
        events = self._check(sensors, q_d, qd_d, output, expecting_measurements)
        if events:
            self._trip(events[0])
        return self.stop_output(sensors) if self.tripped else output

    def stop_output(self, sensors: RobotSensors) -> ControlOutput:
        """The joint controller's torques for the protective stop (planned from these sensors
        the first time), checked and counted like any other period."""
        if self.stop is None:
            self.stop = ProtectiveStop.plan(
                sensors.t, sensors.q, sensors.qd, self.robot, self.cfg.stop_deceleration,
                self.controller.dynamics, self.cfg.stop_torque_fraction,
            )  # fmt: skip
        q_d, qd_d, qdd_d = self.stop.evaluate(sensors.t)
        output = self.controller.torque(sensors, q_d, qd_d, qdd_d)
        self._check(sensors, q_d, qd_d, output, False)
        return output

    def reference(self, t: float) -> tuple[Array, Array, Array] | None:
        """The stop's (q, qd, qdd) at t once it has taken over, else None."""
        return None if self.stop is None else self.stop.evaluate(t)

    def summary(self) -> dict:
        """What ``result.json`` records under ``safety``: the supervisor's part."""
        return {
            "enabled": self.cfg.enabled,
            "tripped": self.tripped,
            "checks": dict(self.counts),
            "first_event": None if self.event is None else self.event.to_dict(),
            "link_lost_at": self.link_lost_at,
            "stop": None if self.stop is None else self.stop.to_dict(),
        }

    # ---- internals ---------------------------------------------------------------------------
    def _trip(self, event: SafetyEvent) -> None:
        if self.event is None:
            self.event = event
        if self.cfg.enabled:
            self.tripped = True

    def _check(
        self,
        sensors: RobotSensors,
        q_d: Array,
        qd_d: Array,
        output: ControlOutput,
        expecting: bool,
    ) -> list[SafetyEvent]:
        """Every check of `CHECKS` but the link's: the violations of this period (at most one
        per check, each counted). The compiled flags (`kernels.safety_flags`) say which checks
        saw something; only those run their float checks, which make the events."""
        t = sensors.t
        demanded = output.demanded if output.demanded is not None else output.tau
        flags = self._flags(sensors, q_d, qd_d, output.tau, demanded)
        if flags is None:  # inputs the kernel does not take: every float check
            self._count_saturation(_floats(demanded))
            flags = SAFETY_RANGE | SAFETY_SPEED | SAFETY_TORQUE | SAFETY_WORKSPACE
        found = self._flagged(t, flags, sensors, q_d, qd_d, output.tau, demanded) if flags else []
        event = self._measurements(t, expecting)
        if event is not None:
            found.append(event)
        for event in found:
            self.counts[event.kind] += 1
        return found

    def _flagged(self, t: float, flags: int, sensors: RobotSensors, q_d: Array, qd_d: Array,
                 tau: Array, demanded: Array) -> list[SafetyEvent]:  # fmt: skip
        """The events of the checks ``flags`` names (`kernels.safety_flags`), from their float
        checks, in the order of `CHECKS`."""
        events: list[SafetyEvent | None] = []
        if flags & SAFETY_RANGE:
            event = _joint_outside(t, "commanded", _floats(q_d), *self._commanded_range)
            if event is None:
                event = _joint_outside(t, "measured", _floats(sensors.q), *self._measured_range)
            events.append(event)
        if flags & SAFETY_SPEED:
            event = _joint_over(t, "joint_speed", "commanded", _floats(qd_d), self._speed)
            if event is None:
                event = _joint_over(t, "joint_speed", "measured", _floats(sensors.qd), self._speed)
            events.append(event)
        if flags & SAFETY_TORQUE:
            events.append(self._torque_check(t, tau, _floats(demanded)))
        if flags & SAFETY_WORKSPACE:
            events.extend(self._workspace(t, sensors.q))
        return [event for event in events if event is not None]

    def _flags(self, sensors: RobotSensors, q_d: Array, qd_d: Array, tau: Array, demanded: Array):
        """`kernels.safety_flags` of this period (the saturation counts updated), or None if
        the joint vectors do not make one (6, n_joints) array of floats."""
        rows = np.array((q_d, qd_d, sensors.q, sensors.qd, tau, demanded), dtype=float)
        if rows.shape != self._rows_shape:
            return None
        p, R = self.robot.fk(sensors.q)  # (while balancing, the balancer asked: the memo answers)
        wrist = p
        if self._d6 != self._d6:  # NaN: not the analytic solver
            wrist = np.asarray(self.robot.wrist_points(sensors.q), dtype=float).reshape(3)
        return kernels.safety_flags(rows, self._limits, self._saturated_periods, self._dt,
                                    self._longest, p, R, wrist, self._d6, self._shape)  # fmt: skip

    def _count_saturation(self, demanded: list[float]) -> None:
        """Each joint's consecutive periods of demanded torque beyond its limit, updated."""
        for j, (value, limit) in enumerate(zip(demanded, self._torque, strict=True)):
            self._saturated_periods[j] = self._saturated_periods[j] + 1 if abs(value) > limit else 0

    def _torque_check(self, t: float, tau: Array, demanded: list[float]) -> SafetyEvent | None:
        """``torque``: the torque sent beyond its limit, else a joint's demanded torque beyond
        its limit for longer than the saturation time (the counts already updated)."""
        event = _joint_over(t, "torque", "commanded", _floats(tau), self._torque_sent)
        if event is None:
            for j, periods in enumerate(self._saturated_periods.tolist()):
                if periods * self._dt > self._longest:
                    return SafetyEvent(t, "torque", "commanded", JOINT_NAMES[j], demanded[j],
                                       math.copysign(self._torque[j], demanded[j]))  # fmt: skip
        return event

    def _workspace(self, t: float, q: Array) -> list[SafetyEvent | None]:
        """``floor`` and ``keep_out`` for the plate and the wrist at the measured angles."""
        cfg, robot = self.cfg, self.robot
        p, R = robot.fk(q)  # (while balancing, the balancer asked already: the memo answers)
        plate = p.tolist()
        wrist = np.asarray(robot.wrist_points(q)).reshape(3).tolist()
        rim = plate[2] - robot.plate_radius * math.sqrt(max(0.0, 1.0 - float(R[2, 2]) ** 2))
        floor = None
        if rim < cfg.floor_margin:
            floor = SafetyEvent(t, "floor", "measured", "plate", rim, cfg.floor_margin)
        elif wrist[2] < cfg.floor_margin:
            floor = SafetyEvent(t, "floor", "measured", "wrist", wrist[2], cfg.floor_margin)
        keep_out = None
        for name, point in (("plate", plate), ("wrist", wrist)):
            radius = math.hypot(point[0], point[1])
            if radius < cfg.keep_out_radius and point[2] < cfg.keep_out_height:
                keep_out = SafetyEvent(t, "keep_out", "measured", name, radius, cfg.keep_out_radius)
                break
        return [floor, keep_out]

    def _measurements(self, t: float, expecting: bool) -> SafetyEvent | None:
        """``lost_measurements``: the gap since the last arrival (or since the catcher began to
        expect measurements, if later) beyond the timeout."""
        if not expecting:
            self._armed_since = None
            return None
        if self._armed_since is None:
            self._armed_since = t
        gap = t - max(self._last_arrival, self._armed_since)
        if gap > self.cfg.measurement_timeout + 1e-12:
            return SafetyEvent(t, "lost_measurements", "measurements", "gap", gap,
                               self.cfg.measurement_timeout)  # fmt: skip
        return None


def _floats(values: Array) -> list[float]:
    """A joint vector (n_joints,) as a list of floats (what the checks below loop over)."""
    return np.asarray(values, dtype=float).tolist()


def _joint_outside(t: float, source: str, q: list[float], lower: list[float], upper: list[float]):
    """A ``joint_range`` event for the first joint of ``q`` outside [lower, upper], or None."""
    for j, (value, low, high) in enumerate(zip(q, lower, upper, strict=True)):
        if value < low or value > high:
            limit = low if value < low else high
            return SafetyEvent(t, "joint_range", source, JOINT_NAMES[j], value, limit)
    return None


def _joint_over(t: float, kind: str, source: str, values: list[float], limits: list[float]):
    """A ``kind`` event for the first joint whose |value| exceeds its limit, or None."""
    for j, (value, limit) in enumerate(zip(values, limits, strict=True)):
        if abs(value) > limit:
            return SafetyEvent(t, kind, source, JOINT_NAMES[j], value, math.copysign(limit, value))
    return None
