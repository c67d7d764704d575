"""One catching episode in the plant: throw, perceive, estimate, plan, control, judge.

The plant steps at ``world.timestep`` (2 kHz); the cameras expose at 150 Hz and a measurement
reaches the controller side after the configured latency; the `Catcher` (controller side) runs
at the controller rate and sees only measurements and `RobotSensors`. Ground truth is read
here only to log it and for the outcome judge (`judge`), never handed to the catcher.

Randomness: the episode's seed is split (numpy SeedSequence) into independent streams for the
plant's sensor noise, the controller model's mismatch, the image source and the frame clock, so
that a seed fixes the whole episode and one stream's use does not shift another's.

`EpisodeLoop` runs one episode step by step (``reset()``, then ``step()`` until it returns
True, then ``close()`` and ``finish()``): one step is one control period. Its hooks
(`ballcatch.sim.episode_hooks.EpisodeHook`) are told of or replace the parts it builds and
steps; `run_episode` runs one to its end with the hooks of its options (`episode_hooks`).

Faults (``faults=``, `ballcatch.sim.faults`): the injector (a hook) wraps the image source,
the frame clock and the F/T reading, acts on the tracker link (the link kinds run the episode with
``link="inproc"`` and their `LinkFaults`), and changes the tracker's camera model, the
controller's dynamics model or the plant's torque limit; its randomness is its own stream, so
the four above are those of the fault-free episode of the same seed.
"""

from __future__ import annotations

import bisect
import dataclasses
import math
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ballcatch.config import FORMER_SOURCE_NAMES, ScenarioConfig, config_from_dict, config_to_dict
from ballcatch.control.catcher import Catcher
from ballcatch.control.joint_controller import JointController
from ballcatch.perception.measurement import BallMeasurement
from ballcatch.planning.lut import GridSpec, ManipulabilityTable, load_or_build
from ballcatch.planning.planner import CatchPlanner
from ballcatch.planning.strategies import strategy_names
from ballcatch.robot import DynamicsModel
from ballcatch.robot.kinematics import Array
from ballcatch.sim.episode_hooks import EpisodeHook, MeasurementPath, TrackerPath, VideoRecorder
from ballcatch.sim.episode_log import LOG_COLUMNS, EpisodeLog, log_columns
from ballcatch.sim.episode_result import EpisodeResult
from ballcatch.sim.faults import Fault, FaultInjector
from ballcatch.sim.imaging import FrameClock, make_source
from ballcatch.sim.judge import Outcome, judge, lies_on_plate, settle_time
from ballcatch.sim.link_loop import LinkFaults, LinkHook
from ballcatch.sim.safety_judge import safety_violations
from ballcatch.sim.throws import Throw
from ballcatch.sim.tracking import control_decimation
from ballcatch.sim.world import World

__all__ = [
    "LOG_COLUMNS",
    "Episode",
    "EpisodeLog",
    "EpisodeLoop",
    "EpisodeResult",
    "episode_hooks",
    "make_planner",
    "run_episode",
    "with_ball_overrides",
]


@dataclass
class Episode:
    """Everything one episode produced.

    Attributes:
        result: the result (`EpisodeResult.to_dict` is ``result.json``).
        log: the time series, one row per control period (truth and the controller's
            reference; `EpisodeLog`); its length follows the episode's (`EpisodeLoop`).
        measurements: (k, 7) t_capture, t_arrival, x, y, z of every measurement delivered,
            and the index of its frame and 0 (reserved).
        catcher: the controller side's record (plans, latencies, balancing log).
        outcome: the judge's verdict with its details.
        frames: overview-camera frames for a video, if asked for.
    """

    result: EpisodeResult
    log: EpisodeLog
    measurements: Array
    catcher: object
    outcome: Outcome
    frames: list = field(default_factory=list)


def with_ball_overrides(cfg: ScenarioConfig, ball: dict) -> ScenarioConfig:
    """The scenario with a throw's ``ball`` overrides applied (validated; errors name
    ``ball.<field>``)."""
    if not ball:
        return cfg
    data = config_to_dict(cfg)
    if all(k in data["ball"] and data["ball"][k] == v for k, v in ball.items()):
        return cfg  # applied already
    data["ball"].update(ball)
    return config_from_dict(data)


def make_planner(
    cfg: ScenarioConfig, robot, dynamics: DynamicsModel, table: ManipulabilityTable | None
) -> CatchPlanner:
    """The controller side's planner: the scenario's ``[planning]``, the controller's own
    (mismatched) dynamics model, the table of the scenario's ``[catch_region]`` (loaded or
    built if not given)."""
    table = table if table is not None else load_or_build(robot, GridSpec.from_config(cfg))
    return CatchPlanner.from_config(cfg, robot, table, dynamics)


class EpisodeLoop:
    """One episode stepped from outside: `reset`, then `step` until it returns True (`done`),
    then `close` and `finish` (`run_episode` does all four).

    The episode runs for ``cfg.catching.duration`` s, and on from there while the ball lies on
    the plate but has not settled (`ballcatch.sim.judge.settle_time`), up to
    ``cfg.catching.max_duration`` s. The hooks (`ballcatch.sim.episode_hooks.EpisodeHook`, in
    their order) are told of or replace the parts the loop builds and steps.

    Args:
        cfg: the scenario (the throw's ``ball`` overrides are applied: `with_ball_overrides`).
        throw: the ball's release state (t = 0).
        seed: fixes all randomness of the episode.
        perception: image source (default ``cfg.perception.source``).
        table: the w_j + w_d table (loaded or built from the cache if not given).
        make_catcher: builds the controller side from (cfg, robot, planner, controller,
            q_start): `Catcher`, or one that follows a given plan (`ballcatch.sim.replay`).
        hooks: the episode's hooks (faults, the tracker link, a video recorder, ...).

    After `reset` these are set: ``world`` (the plant), ``robot``, ``dynamics`` (the
    controller's model), ``controller``, ``catcher``, ``source``, ``clock``, ``path`` (tracker
    to catcher) and ``decimation`` (plant steps per control period).
    """

    def __init__(
        self,
        cfg: ScenarioConfig,
        throw: Throw,
        seed: int = 0,
        perception: str | None = None,
        table: ManipulabilityTable | None = None,
        make_catcher=Catcher,
        hooks: Sequence[EpisodeHook] = (),
    ) -> None:
        self.cfg = with_ball_overrides(cfg, throw.ball)
        self.throw, self.seed, self.table = throw, seed, table
        name = perception or self.cfg.perception.source
        self.perception = FORMER_SOURCE_NAMES.get(
            name, name
        )  # a former name is recorded as today's
        self.make_catcher = make_catcher
        self.hooks = tuple(hooks)
        self.world: World | None = None

    def reset(self) -> None:
        """Build the episode: the plant at the throw's release, the controller side at the
        robot's ``ready`` pose, the cameras, the frame clock and the measurement path (the
        same seed gives the same episode; `close` a run before resetting for another)."""
        cfg, hooks = self.cfg, self.hooks
        streams = [np.random.default_rng(s) for s in np.random.SeedSequence(self.seed).spawn(4)]
        self.world = world = World(cfg, streams[0])
        self.robot = robot = world.robot
        belief = cfg
        for hook in hooks:
            belief = hook.controller_config(belief)
        self.dynamics = DynamicsModel.from_config(robot, belief, streams[1])
        self.controller = JointController(robot, self.dynamics, cfg.controller)
        planner = make_planner(cfg, robot, self.dynamics, self.table)
        self.catcher = self.make_catcher(cfg, robot, planner, self.controller, robot.ready)
        throw = self.throw
        world.reset(
            q=robot.ready,
            ball_position=throw.position,
            ball_velocity=throw.velocity,
            ball_angular_velocity=throw.angular_velocity,
        )
        source = make_source(self.perception, cfg, world, streams[2])
        clock = FrameClock.from_config(cfg, streams[3])
        rig = world.cameras
        for hook in hooks:  # the plant's cameras and clock; the tracker's camera model
            source, clock, rig = (
                hook.wrap_source(source),
                hook.wrap_clock(clock),
                hook.tracker_rig(rig),
            )
        self.source, self.clock = source, clock
        path: MeasurementPath = TrackerPath(rig, cfg.perception, cfg.ball.radius)
        for hook in hooks:
            path = hook.measurement_path(path)
        self.path = path
        self.decimation = control_decimation(world, self.controller)
        self._n_min = round(cfg.catching.duration / world.timestep)
        self._n_steps = round(cfg.catching.max_duration / world.timestep)
        width = len(log_columns(robot.n_joints))
        self._rows = np.empty((self._n_steps // self.decimation + 1, width))
        self._n_rows, self._measured, self._pending = 0, [], []
        self._k, self._seq, self._done = 0, 0, False
        self._tau = np.zeros(robot.n_joints)
        self._saturated = np.zeros(robot.n_joints, dtype=bool)
        for hook in hooks:
            hook.on_reset(self)
        self._next_frame = self.clock.frame_time(0)  # s, the exposure of frame _seq

    @property
    def done(self) -> bool:
        """Whether the episode has ended (`step` returned True)."""
        return self._done

    @property
    def log(self) -> EpisodeLog:
        """The log so far (a view: the rows of the control periods run)."""
        return EpisodeLog(self._rows[: self._n_rows], self.robot.n_joints)

    def step(self) -> bool:
        """Run one control period: its plant steps from the controller's turn to the next
        one's (the frames and measurements due, the controller at the first, the plant
        stepped after each); True when the episode has ended (then do not step again)."""
        if self.world is None:
            raise RuntimeError("episode: reset() first")
        if self._done:
            raise RuntimeError("episode: it has ended; reset() to run another")
        while not self._plant_step():
            if self._k % self.decimation == 0:
                return False
        return True

    def _plant_step(self) -> bool:
        """One plant step (the controller's turn in every ``decimation``-th); True if the
        episode ended at it (then the plant is not stepped)."""
        world, hooks, catcher = self.world, self.hooks, self.catcher
        t = world.time
        if hooks:
            for hook in hooks:
                hook.before_step(t, world)
        if t + 1e-9 >= self._next_frame:
            self._capture()
        pending = self._pending
        if pending and pending[0].t_arrival <= t + 1e-12:
            self._deliver(t)
        k = self._k
        done = k == self._n_steps
        if k % self.decimation == 0:
            for hook in hooks:
                hook.before_control(t)
            sensors = world.sense()
            for hook in hooks:
                sensors = hook.sense(sensors)
            out = catcher.control(sensors)
            self._tau, self._saturated = out.tau, out.saturated
            _log_row(self._rows[self._n_rows], world, catcher, self._tau, self._saturated)
            self._n_rows += 1
            done = done or (k >= self._n_min and _finished(self.log))
        if hooks:
            for hook in hooks:
                hook.after_control(t, world)
        if done:
            self._done = True
            return True
        world.step(self._tau)
        self._k = k + 1
        return False

    def _deliver(self, t: float) -> None:
        """Hand the catcher the pending measurements that have arrived by t (s)."""
        pending, catcher = self._pending, self.catcher
        while pending and pending[0].t_arrival <= t + 1e-12:
            m = pending.pop(0)
            catcher.on_measurement(m)
            self._measured.append([m.t_capture, m.t_arrival, *m.position, self._seq, 0.0])

    def _capture(self) -> None:
        """The frame pair whose exposure has come, if it is not lost, through the measurement
        path; its measurements wait for their arrival."""
        clock = self.clock
        if not clock.dropped():
            frame = self.source.capture(self.world, self._seq)
            for m in self.path.exchange(frame, clock.arrival_time(frame.t_capture)):
                bisect.insort(self._pending, m, key=_arrival)
        self._seq += 1
        self._next_frame = clock.frame_time(self._seq)

    def close(self) -> None:
        """Release what the hooks (the link's among them) and the image source hold (also
        after an error; the episode can still be judged)."""
        for hook in self.hooks:
            hook.on_close()
        source = getattr(self, "source", None)
        if hasattr(source, "close"):
            source.close()

    def finish(self) -> Episode:
        """Judge the episode as run so far (normally once `done`) and gather its record."""
        world, robot, catcher, cfg = self.world, self.robot, self.catcher, self.cfg
        log = EpisodeLog(self._rows[: self._n_rows].copy(), robot.n_joints)
        # no catch attempted: the planner declined, or no throw was ever detected (a ball out of
        # the cameras' view never triggers): either way the robot stayed where it was
        attempted = catcher.record.plan is not None
        outcome = judge(log, robot.joint_limits, declined=not attempted)
        warnings = world.simulation_warnings()
        if warnings:  # MuJoCo reset an unstable state or ran out of contacts: no verdict holds
            outcome = dataclasses.replace(outcome, name="sim_error")
            outcome.details["simulation_warnings"] = warnings
        outcome.details["duration_s"] = round(float(world.time), 6)  # s, as simulated
        if not attempted:
            outcome.details["no_catch_reason"] = (
                "planner declined" if catcher.record.declined else "no throw detected"
            )
        _add_safety(outcome, catcher, log, robot, cfg)
        result = _result(
            cfg, self.throw, self.seed, self.perception, catcher, outcome, log, robot.joint_limits
        )
        for hook in self.hooks:
            result = hook.record(result)
        return Episode(
            result=result,
            log=log,
            measurements=np.array(self._measured).reshape(-1, 7),
            catcher=catcher.record,
            outcome=outcome,
        )


def episode_hooks(
    cfg: ScenarioConfig,
    faults: Fault | None = None,
    link: str | None = None,
    link_faults: LinkFaults | None = None,
    video_fps: float | None = None,
) -> list[EpisodeHook]:
    """The hooks of `run_episode`'s options, in their order: the tracker link (with a fault's
    `LinkFaults` for a fault of the link, ``"inproc"`` unless ``link`` says otherwise), the
    fault's `FaultInjector`, the `VideoRecorder`.

    Raises:
        ValueError: ``link_faults`` given with a fault of the link, or without ``link``.
    """
    hooks: list[EpisodeHook] = []
    injector = None if faults is None else FaultInjector(faults, cfg)
    wire_faults = None if injector is None else injector.link_faults()
    if wire_faults is not None:
        if link_faults is not None:
            raise ValueError(f"link_faults: the fault {faults.kind.value} acts on the link")
        link, link_faults = link or "inproc", wire_faults
    if link_faults is not None and link is None:
        raise ValueError("link_faults: need a link (link='inproc' or 'tcp')")
    if link is not None:
        hooks.append(LinkHook(link, link_faults))
    if injector is not None:
        hooks.append(injector)
    if video_fps:
        hooks.append(VideoRecorder(video_fps))
    return hooks


def run_episode(
    cfg: ScenarioConfig,
    throw: Throw,
    seed: int = 0,
    perception: str | None = None,
    table: ManipulabilityTable | None = None,
    video_fps: float | None = None,
    make_catcher=Catcher,
    faults: Fault | None = None,
    link: str | None = None,
    link_faults: LinkFaults | None = None,
) -> Episode:
    """Run one throw to its end and judge it (an `EpisodeLoop` with the hooks of the options:
    `episode_hooks`).

    Args:
        cfg: the scenario.
        throw: the ball's release state (t = 0).
        seed: fixes all randomness of the episode.
        perception: image source (default ``cfg.perception.source``).
        table: the w_j + w_d table (loaded or built from the cache if not given).
        video_fps: record overview frames at this rate (rendered with MuJoCo; slow).
        make_catcher: builds the controller side from (cfg, robot, planner, controller,
            q_start): `Catcher`, or one that follows a given plan (`ballcatch.sim.replay`).
        faults: a `ballcatch.sim.faults.Fault` to inject (None: none; the result then has no
            ``fault`` field and the episode is exactly the fault-free one). A fault of the
            link (``link_loss``, ``garbage_messages``) runs the episode through the link
            (``link``, default ``"inproc"``) with its own `LinkFaults`.
        link: None (the default): measurements go from the tracker to the catcher in this
            process. ``"tcp"``: the tracker runs in its own process and the catcher gets only
            what arrives over the TCP link; ``"inproc"``: the same exchange through the wire
            format without sockets (`ballcatch.sim.link_loop`; ``result.link`` has its
            counters). A lost link calls ``catcher.on_link_lost``.
        link_faults: what to do to the link's bytes (`LinkFaults`), with ``link`` only.

    Raises:
        OSError: with ``link="tcp"``, if the tracker process cannot start or connect.
        ValueError: ``link_faults`` given with a fault of the link, or without ``link``.
    """
    cfg = with_ball_overrides(cfg, throw.ball)
    hooks = episode_hooks(cfg, faults, link, link_faults, video_fps)
    loop = EpisodeLoop(cfg, throw, seed, perception, table, make_catcher, hooks)
    try:
        loop.reset()
        while not loop.step():
            pass
    finally:
        loop.close()
    episode = loop.finish()
    for hook in hooks:
        if isinstance(hook, VideoRecorder):
            episode.frames = hook.frames
    return episode


def _add_safety(outcome: Outcome, catcher, log: EpisodeLog, robot, cfg: ScenarioConfig) -> None:
    """Into the outcome: the safety supervisor's record (`SafetySupervisor.summary`) and the
    violations judged from the truth (`safety_violations`); a trip explains a failure."""
    violations = safety_violations(log, robot, cfg.safety)
    outcome.safety["violations"] = violations["total"]
    outcome.safety["violations_judged"] = violations
    outcome.details["safety_violations"] = violations["total"]
    supervisor = getattr(catcher, "safety", None)
    if supervisor is None:
        return
    outcome.safety.update(supervisor.summary())
    if supervisor.tripped:
        outcome.details["safety_trip"] = supervisor.event.to_dict()


def _arrival(m: BallMeasurement) -> float:
    """A measurement's arrival time, s (the order of the pending ones)."""
    return m.t_arrival


def _finished(log: EpisodeLog | Array) -> bool:
    """Whether an episode past ``duration`` may stop: the ball does not lie on the plate (it
    needs no more time) or it has settled (`ballcatch.sim.judge.settle_time`)."""
    return not lies_on_plate(log[-1:])[0] or settle_time(log) is not None


def _log_row(row: Array, world: World, catcher: Catcher, tau: Array, saturated: Array) -> None:
    """Write this control period's log row (`log_columns`) into ``row``: the plant's truth
    (read from its live views, `World.truth_views`), the controller's reference and the torques
    sent. The 3-vector arithmetic is in plain floats, written out, each sum in the order numpy's
    dot, cross and matmul take (the values are numpy's to the bit)."""
    t = world.time
    truth = world.truth_views
    bx, by, bz = truth.ball_position.tolist()
    ball_v = truth.ball_velocity.tolist()
    plate = truth.plate_position.tolist()
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = truth.plate_rotation.tolist()
    w0, w1, w2, v0, v1, v2 = world.truth_plate_twist_floats()
    # where the ball is relative to the plate: its centre's height over the plate surface minus
    # r_b (0 when it lies on it), its distance from the plate's axis, and its speed relative to
    # the plate point at its centre
    rx, ry, rz = bx - plate[0], by - plate[1], bz - plate[2]
    height = rx * r02 + ry * r12 + rz * r22
    px, py, pz = rx - height * r02, ry - height * r12, rz - height * r22
    # the slip: the ball's velocity less that of the plate point at it (v + w x r)
    sx = ball_v[0] - (v0 + (w1 * rz - w2 * ry))
    sy = ball_v[1] - (v1 + (w2 * rx - w0 * rz))
    sz = ball_v[2] - (v2 + (w0 * ry - w1 * rx))
    q_ref, _, _ = catcher.reference(t)
    contacts = world.truth_ball_contacts()
    row[:] = [
        t,
        bx,
        by,
        bz,
        *ball_v,
        *plate,
        r02,
        r12,
        r22,
        # the plate centre's velocity (the twist's point: v + w x 0, kept so that the signs of
        # zeros are those of the general formula)
        v0 + (w1 * 0.0 - w2 * 0.0),
        v1 + (w2 * 0.0 - w0 * 0.0),
        v2 + (w0 * 0.0 - w1 * 0.0),
        *world.truth_joint_positions(),
        *q_ref.tolist(),
        *tau.tolist(),
        float("plate" in contacts),
        float("floor" in contacts),
        float(np.count_nonzero(saturated)),
        height - world.cfg.ball.radius,
        math.sqrt(px * px + py * py + pz * pz),
        math.sqrt(sx * sx + sy * sy + sz * sz),
        r00 * rx + r10 * ry + r20 * rz,  # the ball centre in the plate frame: x, y
        r01 * rx + r11 * ry + r21 * rz,
    ]


def _error_at(prediction, t: float | None, log: EpisodeLog) -> float | None:
    """How far ``prediction`` (a `BallPrediction`, or None) puts the ball from the true ball
    at time t (s; the log row nearest it), m; None without a prediction or a time."""
    if prediction is None or t is None:
        return None
    k = int(np.argmin(np.abs(log.t - t)))
    return float(np.linalg.norm(prediction.position(t) - log.ball_position[k]))


def _result(
    cfg,
    throw: Throw,
    seed: int,
    source: str,
    catcher: Catcher,
    outcome: Outcome,
    log: EpisodeLog,
    joint_limits: Array,
) -> EpisodeResult:
    """The episode's result (docs/catching.md lists its fields); ``joint_limits``
    (n_joints, 2), rad, for the final plan's `range_clearance`."""
    record = catcher.record
    plan = record.plan
    est = catcher.estimator
    t_first = None if plan is None else plan.first.t
    # the prediction the arm executed at the first contact: that of the last plan adopted
    # before it (a refinement's, else the first plan's)
    executed = [
        made
        for adopted, made in zip(record.plans, record.plan_predictions, strict=True)
        if t_first is not None and adopted.t_plan <= t_first
    ]
    error = _error_at(est.prediction_at_tb(), t_first, log)
    error_final = _error_at(executed[-1] if executed else None, t_first, log)
    latencies = record.plan_latencies_ms
    decided = record.first_decision
    rejections = () if decided is None else decided.rejections
    rebounds = () if plan is None else plan.rebounds()
    return EpisodeResult(
        outcome=outcome.name,
        settle_time_s=outcome.details.get("settle_time_s"),
        strategy="none" if plan is None else plan.strategy,
        contacts=[] if plan is None else [c.to_dict() for c in plan.contacts],
        t_a=est.t_a,
        t_b=est.t_b,
        t_r=rebounds[0].t if rebounds else None,
        t_c=None if plan is None else plan.t_c,
        t_d=None if plan is None else plan.t_d,
        range_clearance=None if plan is None else plan.range_clearance(joint_limits),
        prediction_error_at_catch=error,
        prediction_error_at_catch_final=error_final,
        plan_latency_ms=latencies[0] if latencies else None,
        plan_latency_max_ms=max(latencies) if latencies else None,
        plan_latencies_ms=[round(x, 3) for x in latencies],
        late_plans=record.late_plans,
        plans=len(record.plans),
        replans=max(0, len(record.plans) - 1),
        retries=sum(kind == "retry" for _, kind, _, _ in record.decisions),
        bounces=len(record.bounces),
        recatches=record.recatches,
        first_decision="none" if decided is None else decided.strategy,
        safety=outcome.safety,
        details=outcome.details,
        seed=seed,
        perception=source,
        estimator=est.estimator_name,
        planning={  # as the planner ran: a strategy set may fix some settings
            "strategy_set": catcher.settings.strategy_set,
            "strategies": list(strategy_names(catcher.settings)),
            "timing": catcher.settings.timing,
            "budget": catcher.settings.budget,
            "range_margin": catcher.settings.range_margin,
        },
        throw={k: v for k, v in throw.to_dict().items() if k != "ball"},
        rejections=dict(Counter(r.label for r in rejections)),
    )
