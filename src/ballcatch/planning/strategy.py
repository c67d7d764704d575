"""The catch-strategy contract: a protocol, a registry by name, and what a strategy is given.

A strategy turns a ball prediction and the robot's state into plans of one shape (the paper's
direct catch, its indirect catch, a moving first contact, ...). It has two steps, so that the
planner can bound the work of a planning call (`ballcatch.planning.planner`):

* ``candidates(problem)``: cheap, vectorised screening of where and how it could meet the ball,
  best first, with the rejections of what it screened out;
* ``build(problem, candidate)``: the full plan of one candidate (trajectory, feasibility), or
  the `Rejection` of it. Each call counts as one build against ``planning.max_builds``.

A new strategy is a new module in ``ballcatch.planning.strategies`` with a class decorated by
`register`; that package looks strategies up by name (`ballcatch.planning.strategies.
strategy_names`), and ``tests/planning/test_strategy_conformance.py`` checks each like every
other.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import ClassVar, Generic, Protocol, TypeVar, runtime_checkable

import numpy as np

from ballcatch.config import PlanningConfig, ScenarioConfig, replace
from ballcatch.estimation.prediction import BallPrediction
from ballcatch.planning.feasibility import Feasibility
from ballcatch.planning.lut import ManipulabilityTable
from ballcatch.planning.measures import ManipulabilityModel
from ballcatch.planning.plan import CatchPlan, Rejection, RobotState
from ballcatch.planning.strategy_sets import SET_SETTINGS
from ballcatch.robot import DynamicsModel, Robot
from ballcatch.robot.kinematics import Array


@dataclass(frozen=True)
class BallModel:
    """What the planner assumes of the ball and the plate it meets: radius r_b (m), mass (kg),
    restitution c_r on the plate (the paper's A2, for its indirect catch), the apparent
    restitution of a moving rebound (`PlanningConfig.rebound_restitution`), the contact's
    duration (s), and the relative normal speed a compliant mount absorbs without a rebound
    (m/s, `mount_allowance`; 0 for the rigid plate: a catch must match the ball's velocity)
    and whether there is one."""

    radius: float
    mass: float
    restitution: float
    rebound_restitution: float
    contact_time: float
    mismatch_allowance: float = 0.0
    #: The plate sits on a compliant mount: a contact within the allowance is a catch, and no
    #: contact can be planned as a rebound (the mount absorbs it, or bottoms out).
    compliant: bool = False


#: |a_e| at most of the stop after a catch on a compliant mount, m/s^2: what
#: `mount_allowance` leaves room in the stroke for (the spring also carries the stop).
COMPLIANT_STOP_DECELERATION = 5.0


def mount_allowance(cfg: ScenarioConfig) -> float:
    """The mismatch allowance (m/s) of the scenario's end effector: 0 for the rigid plate; for
    the compliant mount `ballcatch.impact.mismatch_allowance` of its spring, damper, stroke
    and moving mass, with the stop's deceleration on the spring too."""
    robot = cfg.robot
    if robot.end_effector == "rigid":
        return 0.0
    from ballcatch.impact import mismatch_allowance

    return mismatch_allowance(
        robot.mount_stiffness,
        robot.mount_damping,
        robot.mount_travel,
        robot.mount_moving_mass,
        cfg.ball.mass,
        stop_deceleration=COMPLIANT_STOP_DECELERATION,
        normal_gravity=cfg.world.gravity,
    )


@dataclass(frozen=True, eq=False)
class PlanningContext:
    """Everything a strategy needs besides the ball and the robot state: the robot, the
    look-up table, the controller's dynamics model, the settings, the ball model, gravity, the
    feasibility checks and the catch region (the table's grid box: the scenario's
    ``[catch_region]``, `ballcatch.planning.lut.GridSpec.from_config`)."""

    robot: Robot
    table: ManipulabilityTable
    dynamics: DynamicsModel
    settings: PlanningConfig
    ball: BallModel
    gravity: Array
    feasibility: Feasibility
    table_model: ManipulabilityModel
    region: tuple[Array, Array]

    @classmethod
    def create(
        cls,
        robot: Robot,
        table: ManipulabilityTable,
        dynamics: DynamicsModel,
        settings: PlanningConfig,
        ball: BallModel,
        gravity: float = 9.81,
    ) -> PlanningContext:
        from ballcatch import kernels

        kernels.warm_up()
        xs, ys, zs, _ = table.grid.axes()
        g = np.array([0.0, 0.0, -gravity])
        settings = effective_settings(settings)
        return cls(
            robot=robot,
            table=table,
            dynamics=dynamics,
            settings=settings,
            ball=ball,
            gravity=g,
            feasibility=Feasibility(robot, dynamics, settings, ball.radius, robot.plate_radius, g),
            table_model=ManipulabilityModel(robot, dynamics, wd_max=table.wd_max),
            region=(np.array([xs[0], ys[0], zs[0]]), np.array([xs[-1], ys[-1], zs[-1]])),
        )

    @classmethod
    def from_config(
        cls,
        cfg: ScenarioConfig,
        robot: Robot,
        table: ManipulabilityTable,
        dynamics: DynamicsModel,
        settings: PlanningConfig | None = None,
    ) -> PlanningContext:
        ball = BallModel(
            radius=cfg.ball.radius,
            mass=cfg.ball.mass,
            restitution=cfg.ball.restitution_plate,
            rebound_restitution=(settings or cfg.planning).rebound_restitution,
            contact_time=cfg.ball.contact_time,
            mismatch_allowance=mount_allowance(cfg),
            compliant=cfg.robot.end_effector == "compliant",
        )
        return cls.create(robot, table, dynamics, settings or cfg.planning, ball, cfg.world.gravity)

    def configurations(self, P: Array, R: Array, reference: Array) -> tuple[Array, Array]:
        """The IK configurations (N, B, 6) of plate poses P (N, 3), R (N, 3, 3) and which are
        valid (N, B) (B: the solver's ``n_branches``), 2 pi twins nearest ``reference`` ((6,),
        or one per pose (N, 6)). With ``free_turn`` joint 6 is set to the reference's: a round
        plate's turn about its normal is free and only joint 6 makes it, so the plate keeps its
        centre and normal (its rotation about the normal follows from the configuration,
        `Robot.fk`)."""
        reference = np.asarray(reference, dtype=float)
        per_row = reference.ndim == 2
        Q, valid = self.robot.ik_batch(P, R, reference=reference[:, None] if per_row else reference)
        if self.settings.free_turn:
            Q[..., 5] = reference[:, None, 5] if per_row else reference[5]
        return Q, valid

    def configurations_on_branch(
        self, P: Array, R: Array, branch: Array, reference: Array
    ) -> tuple[Array, Array]:
        """`configurations` on one given IK branch per pose: (N, 6) and valid (N,)."""
        reference = np.asarray(reference, dtype=float)
        Q, valid = self.robot.ik_on_branch(P, R, branch, reference)
        if self.settings.free_turn:
            Q[:, 5] = reference[..., 5]
        return Q, valid

    def inside_region(self, points: Array) -> Array:
        """Whether plate positions (..., 3) lie inside the catch region, (...)."""
        low, high = self.region
        return np.all((points >= low) & (points <= high), axis=-1)


@dataclass
class Problem:
    """One planning call: the ball's predicted flight, the robot state the plan starts from,
    the context, and (planning again in flight) the plan in force, near which a strategy looks
    first (`focus`)."""

    prediction: BallPrediction
    state: RobotState
    context: PlanningContext
    previous: CatchPlan | None = None

    @property
    def settings(self) -> PlanningConfig:
        return self.context.settings

    def focus(self, strategy: str, times: Array) -> Array:
        """The candidate times (s) a strategy should try: with a plan of its own in force, only
        those within ``replan_window`` of that plan's first contact (a refinement, not another
        plan); else all."""
        previous = self.previous
        if previous is None or previous.strategy != strategy or previous.first is None:
            return times
        return times[np.abs(times - previous.first.t) <= self.settings.replan_window + 1e-9]


@dataclass(frozen=True)
class Candidate:
    """A place and way to meet the ball that passed a strategy's screens: the first contact's
    time t (s) and the strategy's score (higher is better). Strategies subclass it with what
    their ``build`` needs."""

    t: float
    score: float


#: The candidate type of a strategy (a `Candidate` subclass with what its ``build`` needs).
C = TypeVar("C", bound=Candidate)


@dataclass(frozen=True)
class Candidates(Generic[C]):
    """A strategy's screened candidates, best first, and the rejections of the others."""

    items: Sequence[C] = ()
    rejections: Sequence[Rejection] = field(default_factory=tuple)


@runtime_checkable
class CatchStrategy(Protocol[C]):
    """The contract of a catch strategy (module docstring), over its candidate type ``C``:
    ``build`` is given only the candidates its own ``candidates`` returned."""

    name: ClassVar[str]

    def candidates(self, problem: Problem) -> Candidates[C]:
        """The candidates of this strategy for the problem, best first."""
        ...

    def build(self, problem: Problem, candidate: C) -> CatchPlan | Rejection:
        """The plan of one candidate, starting at ``problem.state``, or why it fails."""
        ...


#: Registered strategies by name (`register`).
STRATEGIES: dict[str, type] = {}


def effective_settings(settings: PlanningConfig) -> PlanningConfig:
    """``settings`` with what its strategy set fixes (`SET_SETTINGS`, taken by
    `PlanningConfig` for the fields the scenario does not set) made explicit: set, so that they
    stay through a `ballcatch.config.replace` that names the strategies. Unchanged when it
    names its strategies explicitly."""
    if settings.strategies:
        return settings
    fixed = {name: getattr(settings, name) for name in SET_SETTINGS[settings.strategy_set]}
    return replace(settings, **fixed)


def register(cls: type) -> type:
    """Class decorator: make a strategy known by its ``name``."""
    name = getattr(cls, "name", None)
    if not isinstance(name, str) or not name:
        raise TypeError(f"{cls.__name__}: a strategy needs a class attribute 'name'")
    if name in STRATEGIES and STRATEGIES[name] is not cls:
        raise ValueError(f"strategy {name!r} is registered twice")
    STRATEGIES[name] = cls
    return cls
