"""The planner's value types: the robot state it starts from, the contacts of a plan, the plan,
and why a candidate was rejected.

A plan is an ordered list of contacts (`Contact`): zero or more rebounds (the ball bounces off
the plate, which sets where it goes) and one final catch (the plate meets the ball with its
velocity and keeps it). The paper's direct catch is ``[catch]``, its indirect catch
``[rebound (plate at rest), catch]``, the moving first contact of issue 12 ``[rebound (plate
moving), catch]``. Code that runs, logs or judges a plan iterates its contacts; nothing outside
a strategy's own module looks at the strategy's name.

A rejection is a value (`Rejection`: the limit, the joint, the time and the amount), so that
summaries count kinds of failure without parsing sentences.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np

from ballcatch.planning.trajectory import SampledJointTrajectory
from ballcatch.robot.kinematics import Array


@dataclass(frozen=True)
class RobotState:
    """The robot as the planner starts from it: time t (s), joints q (6,), qd (6,) and
    qdd (6,) (None: zero)."""

    t: float
    q: Array
    qd: Array
    qdd: Array | None = None

    @property
    def start(self) -> tuple[Array, Array, Array]:
        """(q, qd, qdd) for the first quintic of a plan."""
        return self.q, self.qd, np.zeros_like(self.q) if self.qdd is None else self.qdd

    @property
    def at_rest(self) -> bool:
        return bool(np.all(np.abs(self.qd) < 1e-6))


class ContactKind(StrEnum):
    """What a contact does with the ball."""

    REBOUND = "rebound"  # the ball bounces off; the plate's velocity and normal aim it
    CATCH = "catch"  # the plate moves with the ball and keeps it (the last contact)


@dataclass(frozen=True)
class Contact:
    """One planned contact of the plate with the ball.

    Attributes:
        kind: `ContactKind`.
        t: when the ball touches the plate, s.
        p_plate: (3,) plate centre then, m; normal: (3,) its unit normal.
        v_plate: (3,) plate-centre velocity then, m/s.
        v_ball: (3,) the ball's predicted velocity then, m/s.
        t_out: when the ball leaves the plate again (a rebound), s; None for a catch.
        v_out: (3,) the ball's predicted velocity when it leaves (a rebound), m/s.
        p_out: (3,) the ball centre's predicted position when it leaves (a rebound), m.
    """

    kind: ContactKind
    t: float
    p_plate: Array
    normal: Array
    v_plate: Array
    v_ball: Array
    t_out: float | None = None
    v_out: Array | None = None
    p_out: Array | None = None

    def to_dict(self) -> dict:
        """The JSON form (result.json, oracle.jsonl)."""

        def vec(x: Array | None) -> list[float] | None:
            return None if x is None else [float(v) for v in x]

        return {
            "kind": self.kind.value,
            "t": float(self.t),
            "p_plate": vec(self.p_plate),
            "normal": vec(self.normal),
            "v_plate": vec(self.v_plate),
            "v_ball": vec(self.v_ball),
            "t_out": None if self.t_out is None else float(self.t_out),
            "v_out": vec(self.v_out),
            "p_out": vec(self.p_out),
        }


class Limit(StrEnum):
    """What a rejected candidate ran into."""

    REGION = "outside the catch region"
    UNREACHABLE = "unreachable"
    SINGULAR = "singular"
    JOINT_RANGE = "joint range"
    RANGE_MARGIN = "joint range margin"  # from the catch on (`PlanningConfig.range_margin`)
    JOINT_SPEED = "joint speed"
    TORQUE = "torque"
    FLOOR = "floor"
    BASE = "base keep-out"
    ARM = "ball touches the arm"
    HITS_BALL = "plate hits the ball"
    NOT_PRESSED = "ball not kept on the plate"
    NO_TIME = "no time"
    WORK_LIMIT = "work limit"
    COMPLIANT = "the compliant mount absorbs a rebound"


class Phase(StrEnum):
    """Which part of a plan a rejection concerns."""

    CANDIDATE = "candidate"
    APPROACH = "approach"
    CONTACT = "contact"
    TRANSFER = "transfer"
    CATCH = "catch"
    STOP = "stop"
    PLAN = "plan"


@dataclass(frozen=True)
class Rejection:
    """Why a candidate failed: the limit, where (joint 1-6 or None), when, and by how much.

    Attributes:
        strategy: the strategy whose candidate it was.
        limit: `Limit`.
        phase: `Phase`.
        joint: 1-6 for a joint's limit, else None.
        t: time of the violation, s (None if it has none).
        value: the offending amount (rad, rad/s, N m, m; None if it has none).
        bound: the limit it exceeds, same unit (None if it has none).
    """

    strategy: str
    limit: Limit
    phase: Phase
    joint: int | None = None
    t: float | None = None
    value: float | None = None
    bound: float | None = None

    @property
    def label(self) -> str:
        """The kind without numbers, for counting: ``moving joint speed of joint3``."""
        where = f" of joint{self.joint}" if self.joint is not None else ""
        return f"{self.strategy} {self.limit.value}{where}"

    @property
    def excess(self) -> float | None:
        """How far beyond the limit, as a fraction of it (0.1: 10 % over), if it has one."""
        if self.value is None or self.bound is None or self.bound == 0.0:
            return None
        return abs(self.value) / abs(self.bound) - 1.0

    def __str__(self) -> str:
        parts = [self.label, f"({self.phase.value})"]
        if self.value is not None:
            parts.append(f"{self.value:.3g}" + ("" if self.bound is None else f"/{self.bound:.3g}"))
        if self.t is not None:
            parts.append(f"at t={self.t:.3f} s")
        return " ".join(parts)

    def to_dict(self) -> dict:
        return {
            "strategy": self.strategy,
            "limit": self.limit.value,
            "phase": self.phase.value,
            "joint": self.joint,
            "t": self.t,
            "value": self.value,
            "bound": self.bound,
        }


#: How far within `PlanningConfig.range_margin` a plan may come and still keep it, rad (the
#: full check's and the summaries' rounding allowance).
RANGE_TOLERANCE = 1e-9


@dataclass(frozen=True)
class CatchPlan:
    """The planner's decision.

    Attributes:
        strategy: the name of the strategy that made it, ``none`` for no catch.
        t_plan: when the plan starts (its trajectory starts there), s.
        contacts: the contacts in time order; empty for no catch.
        t_rest: when the plate is at rest with the ball after the catch (the paper's t_d), s.
        joints: the joint trajectory for the controller (None for no catch: the robot stays).
        margin: the smallest fraction of a speed or torque limit the plan leaves unused
            (0.2: every joint stays below 80 % of its speed and torque limits).
        rejections: why the candidates tried before this one failed, in order.
        tried: how many candidates were built and checked.
    """

    strategy: str
    t_plan: float
    contacts: tuple[Contact, ...] = ()
    t_rest: float | None = None
    joints: SampledJointTrajectory | None = None
    margin: float | None = None
    rejections: tuple[Rejection, ...] = field(default_factory=tuple)
    tried: int = 0

    @property
    def catches(self) -> bool:
        """Whether the plan catches the ball (else it is a decision not to try)."""
        return bool(self.contacts) and self.joints is not None

    @property
    def catch(self) -> Contact | None:
        """The final (catching) contact."""
        return self.contacts[-1] if self.contacts else None

    @property
    def first(self) -> Contact | None:
        return self.contacts[0] if self.contacts else None

    @property
    def t_c(self) -> float | None:
        """When the plate meets the ball to keep it (the catching contact), s."""
        return None if self.catch is None else self.catch.t

    @property
    def t_d(self) -> float | None:
        return self.t_rest

    def next_contact(self, t: float) -> Contact | None:
        """The first contact that has not begun by time t, or None."""
        return next((c for c in self.contacts if c.t > t), None)

    def rebounds(self) -> tuple[Contact, ...]:
        return tuple(c for c in self.contacts if c.kind is ContactKind.REBOUND)

    def range_clearance(self, joint_limits: Array) -> float | None:
        """How close any joint comes to either end of its range (``joint_limits`` (6, 2),
        rad) from the catching contact on (the stop and the pose at rest), rad; None for no
        catch. `PlanningConfig.range_margin` is the least a plan keeps."""
        if not self.catches or self.t_c is None:
            return None
        q = self.joints.q[self.joints.times >= self.t_c - 1e-9]
        if not len(q):
            q = self.joints.q[-1:]
        return float(np.min(np.minimum(q - joint_limits[:, 0], joint_limits[:, 1] - q)))


def no_catch(t_plan: float, rejections: tuple[Rejection, ...] = (), tried: int = 0) -> CatchPlan:
    """The decision not to catch (the robot stays where it is)."""
    return CatchPlan(strategy="none", t_plan=t_plan, rejections=rejections, tried=tried)
