"""One catching episode in the plant: throw, perceive, estimate, plan, control, judge.

The plant steps at ``world.timestep`` (2 kHz); the cameras expose at 150 Hz and a measurement
reaches the controller side after the configured latency; the `Catcher` (controller side) runs
at the controller rate and sees only measurements and `RobotSensors`. Ground truth is read
here only to log it and for the outcome judge (`judge`), never handed to the catcher.

Randomness: the episode's seed is split (numpy SeedSequence) into independent streams for the
plant's sensor noise, the controller model's mismatch, the image source and the frame clock, so
that a seed fixes the whole episode and one stream's use does not shift another's.

Faults (``faults=``, `ballcatch.sim.faults`): the injector wraps the image source, the frame
clock and the F/T reading, acts on the tracker link (the link kinds run the episode with
``link="inproc"`` and their `LinkFaults`), and changes the tracker's camera model, the
controller's dynamics model or the plant's torque limit; its randomness is its own stream, so
the four above are those of the fault-free episode of the same seed.
"""

from __future__ import annotations

import bisect
import dataclasses
from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from ballcatch.config import ScenarioConfig, config_from_dict, config_to_dict
from ballcatch.control.catcher import Catcher
from ballcatch.control.joint_controller import JointController
from ballcatch.perception.measurement import BallMeasurement
from ballcatch.perception.stereo import StereoTracker
from ballcatch.planning.lut import GridSpec, ManipulabilityTable, load_or_build
from ballcatch.planning.planner import CatchPlanner
from ballcatch.planning.strategies import strategy_names
from ballcatch.robot import DynamicsModel
from ballcatch.robot.kinematics import Array
from ballcatch.sim.imaging import FrameClock, make_source
from ballcatch.sim.judge import Outcome, judge, lies_on_plate, settle_time
from ballcatch.sim.link_loop import LinkFaults, make_link
from ballcatch.sim.safety_judge import safety_violations
from ballcatch.sim.throws import Throw
from ballcatch.sim.tracking import control_decimation
from ballcatch.sim.world import World

#: Columns of the episode log, one row per control period; ``ball_px``, ``ball_py``: the ball
#: centre in the plate (tool site) frame's x and y, m.
LOG_COLUMNS = (
    ["t"]
    + [f"ball_{a}" for a in "xyz"]
    + [f"ball_v{a}" for a in "xyz"]
    + [f"plate_{a}" for a in "xyz"]
    + [f"plate_n{a}" for a in "xyz"]
    + [f"plate_v{a}" for a in "xyz"]
    + [f"q{i}" for i in range(1, 7)]
    + [f"q_ref{i}" for i in range(1, 7)]
    + [f"tau{i}" for i in range(1, 7)]
    + ["ball_on_plate", "ball_on_floor", "saturated_joints"]
    + ["ball_gap", "ball_offset", "relative_speed"]
    + ["ball_px", "ball_py"]
)


@dataclass
class Episode:
    """Everything one episode produced.

    Attributes:
        result: the result fields (as written to ``result.json``).
        log: (m, len(LOG_COLUMNS)) the time series, one row per control period (truth and the
            controller's reference); m follows the episode's length (`run_episode`).
        measurements: (k, 7) t_capture, t_arrival, x, y, z of every measurement delivered,
            and the index of its frame and 0 (reserved).
        catcher: the controller side's record (plans, latencies, balancing log).
        outcome: the judge's verdict with its details.
        frames: overview-camera frames for a video, if asked for.
    """

    result: dict
    log: Array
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


def run_episode(
    cfg: ScenarioConfig,
    throw: Throw,
    seed: int = 0,
    perception: str | None = None,
    table: ManipulabilityTable | None = None,
    video_fps: float | None = None,
    make_catcher=Catcher,
    faults=None,
    link: str | None = None,
    link_faults: LinkFaults | None = None,
) -> Episode:
    """Run one throw and judge it: for ``cfg.catching.duration`` s, and on from there while the
    ball lies on the plate but has not settled (`ballcatch.sim.judge.settle_time`), up to
    ``cfg.catching.max_duration`` s.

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
            format without sockets (`ballcatch.sim.link_loop`; ``result["link"]`` has its
            counters). A lost link calls ``catcher.on_link_lost``.
        link_faults: what to do to the link's bytes (`LinkFaults`), with ``link`` only.

    Raises:
        OSError: with ``link="tcp"``, if the tracker process cannot start or connect.
        ValueError: ``link_faults`` given with a fault of the link, or without ``link``.
    """
    cfg = with_ball_overrides(cfg, throw.ball)
    streams = [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(4)]
    injector = None
    if faults is not None:
        from ballcatch.sim.faults import FaultInjector

        injector = FaultInjector(faults, cfg)
        wire_faults = injector.link_faults()
        if wire_faults is not None:
            if link_faults is not None:
                raise ValueError(f"link_faults: the fault {faults.kind.value} acts on the link")
            link, link_faults = link or "inproc", wire_faults
    if link_faults is not None and link is None:
        raise ValueError("link_faults: need a link (link='inproc' or 'tcp')")
    world = World(cfg, streams[0])
    robot = world.robot
    belief = cfg if injector is None else injector.controller_config(cfg)
    dynamics = DynamicsModel.from_config(robot, belief, streams[1])
    controller = JointController(robot, dynamics, cfg.controller)
    planner = make_planner(cfg, robot, dynamics, table)
    catcher = make_catcher(cfg, robot, planner, controller, robot.ready)
    world.reset(
        q=robot.ready,
        ball_position=throw.position,
        ball_velocity=throw.velocity,
        ball_angular_velocity=throw.angular_velocity,
    )
    source_name = perception or cfg.perception.source
    source = make_source(source_name, cfg, world, streams[2])
    clock = FrameClock.from_config(cfg, streams[3])
    rig = world.cameras
    if injector is not None:  # the plant's cameras and clock; the tracker's camera model
        source, clock = injector.wrap_source(source), injector.wrap_clock(clock)
        rig = injector.tracker_rig(rig)
    tracker = StereoTracker(rig, cfg.perception, cfg.ball.radius)
    decimation = control_decimation(world, controller)
    renderer = _VideoRecorder(world, video_fps) if video_fps else None
    wire = None
    if link is not None:
        # the tracker's camera model (a calibration error's too) goes with it
        wire = make_link(link, rig, cfg.perception, cfg.ball.radius, link_faults)
    link_reported = False

    n_min = round(cfg.catching.duration / world.timestep)
    n_steps = round(cfg.catching.max_duration / world.timestep)
    log = np.empty((n_steps // decimation + 1, len(LOG_COLUMNS)))
    n_rows, measured, pending = 0, [], []
    seq = 0
    tau = np.zeros(6)
    saturated = np.zeros(6, dtype=bool)
    try:
        for step in range(n_steps + 1):
            t = world.time
            if injector is not None:
                injector.on_step(t, world)
            if t + 1e-9 >= clock.frame_time(seq):
                if not clock.dropped():
                    frame = source.capture(world, seq)
                    if wire is None:
                        result = tracker.process(frame, clock.arrival_time(frame.t_capture))
                        if isinstance(result, BallMeasurement):
                            bisect.insort(pending, result, key=lambda m: m.t_arrival)
                    else:  # through the link: what arrives, when it arrives
                        for m in wire.exchange(frame, clock.arrival_time(frame.t_capture)):
                            bisect.insort(pending, m, key=lambda m: m.t_arrival)
                seq += 1
            while pending and pending[0].t_arrival <= t + 1e-12:
                m = pending.pop(0)
                catcher.on_measurement(m)
                measured.append([m.t_capture, m.t_arrival, *m.position, seq, 0.0])
            done = step == n_steps
            if step % decimation == 0:
                if wire is not None and not link_reported and wire.lost(t):
                    link_reported = True
                    catcher.on_link_lost(t)
                sensors = world.sense()
                out = catcher.control(sensors if injector is None else injector.sense(sensors))
                tau, saturated = out.tau, out.saturated
                log[n_rows] = _log_row(world, catcher, tau, saturated)
                n_rows += 1
                done = done or (step >= n_min and _finished(log[:n_rows]))
            if renderer is not None:
                renderer.maybe_capture(t)
            if done:
                break
            world.step(tau)
    finally:
        if wire is not None:
            wire.close()
        if hasattr(source, "close"):
            source.close()
        if renderer is not None:
            renderer.close()
    log = log[:n_rows].copy()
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
    result = _result(cfg, throw, seed, source_name, catcher, outcome, log, robot.joint_limits)
    if wire is not None:
        result["link"] = wire.summary()
        result["link"]["controller_told_at"] = catcher.record.link_lost_at
    if injector is not None:
        result["fault"] = injector.record(dynamics, result)
    return Episode(
        result=result,
        log=log,
        measurements=np.array(measured).reshape(-1, 7),
        catcher=catcher.record,
        outcome=outcome,
        frames=[] if renderer is None else renderer.frames,
    )


def _add_safety(outcome: Outcome, catcher, log: Array, robot, cfg: ScenarioConfig) -> None:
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


def _finished(log: Array) -> bool:
    """Whether an episode past ``duration`` may stop: the ball does not lie on the plate (it
    needs no more time) or it has settled (`ballcatch.sim.judge.settle_time`)."""
    return not lies_on_plate(log[-1:])[0] or settle_time(log) is not None


def _log_row(world: World, catcher: Catcher, tau: Array, saturated: Array) -> list[float]:
    t = world.time
    ball = world.truth_ball()
    p_plate, R_plate = world.truth_plate_pose()
    v_plate = world.truth_plate_point_velocity(p_plate)
    q, _ = world.truth_joints()
    q_ref, _, _ = catcher.reference(t)
    contacts = world.truth_ball_contacts()
    # where the ball is relative to the plate: its centre's height over the plate surface minus
    # r_b (0 when it lies on it), its distance from the plate's axis, and its speed relative to
    # the plate point at its centre
    r = ball.position - p_plate
    gap = float(r @ R_plate[:, 2]) - world.cfg.ball.radius
    offset = float(np.linalg.norm(r - (r @ R_plate[:, 2]) * R_plate[:, 2]))
    relative = float(
        np.linalg.norm(ball.velocity - world.truth_plate_point_velocity(ball.position))
    )
    local = R_plate.T @ r  # the ball centre in the plate frame
    return [
        t,
        *ball.position,
        *ball.velocity,
        *p_plate,
        *R_plate[:, 2],
        *v_plate,
        *q,
        *q_ref,
        *tau,
        float("plate" in contacts),
        float("floor" in contacts),
        float(np.count_nonzero(saturated)),
        gap,
        offset,
        relative,
        float(local[0]),
        float(local[1]),
    ]


class _VideoRecorder:
    """Overview-camera frames at a fixed rate (MuJoCo offscreen rendering)."""

    def __init__(self, world: World, fps: float) -> None:
        import mujoco

        self.world, self.period = world, 1.0 / fps
        self.renderer = mujoco.Renderer(world.model, height=480, width=640)
        self.frames: list[np.ndarray] = []
        self._next = 0.0

    def maybe_capture(self, t: float) -> None:
        if t + 1e-9 < self._next:
            return
        self.renderer.update_scene(self.world.data, camera="overview")
        self.frames.append(self.renderer.render().copy())
        self._next += self.period

    def close(self) -> None:
        self.renderer.close()


def _error_at(prediction, t: float | None, log: Array) -> float | None:
    """How far ``prediction`` (a `BallPrediction`, or None) puts the ball from the true ball
    at time t (s; the log row nearest it), m; None without a prediction or a time."""
    if prediction is None or t is None:
        return None
    k = int(np.argmin(np.abs(log[:, 0] - t)))
    return float(np.linalg.norm(prediction.position(t) - log[k, 1:4]))


def _result(
    cfg, throw, seed, source, catcher: Catcher, outcome: Outcome, log: Array, joint_limits: Array
) -> dict:
    """The fields of ``result.json`` (docs/catching.md lists them); ``joint_limits`` (6, 2),
    rad, for the final plan's `range_clearance`."""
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
    return {
        "outcome": outcome.name,
        "settle_time_s": outcome.details.get("settle_time_s"),
        "strategy": "none" if plan is None else plan.strategy,
        "contacts": [] if plan is None else [c.to_dict() for c in plan.contacts],
        "t_a": est.t_a,
        "t_b": est.t_b,
        "t_r": rebounds[0].t if rebounds else None,
        "t_c": None if plan is None else plan.t_c,
        "t_d": None if plan is None else plan.t_d,
        "range_clearance": None if plan is None else plan.range_clearance(joint_limits),
        "prediction_error_at_catch": error,
        "prediction_error_at_catch_final": error_final,
        "plan_latency_ms": latencies[0] if latencies else None,
        "plan_latency_max_ms": max(latencies) if latencies else None,
        "plan_latencies_ms": [round(x, 3) for x in latencies],
        "late_plans": record.late_plans,
        "plans": len(record.plans),
        "replans": max(0, len(record.plans) - 1),
        "retries": sum(kind == "retry" for _, kind, _, _ in record.decisions),
        "bounces": len(record.bounces),
        "recatches": record.recatches,
        "first_decision": "none" if decided is None else decided.strategy,
        "safety": outcome.safety,
        "details": outcome.details,
        "seed": seed,
        "perception": source,
        "estimator": est.estimator_name,
        "planning": {  # as the planner ran: a strategy set may fix some settings
            "strategy_set": catcher.settings.strategy_set,
            "strategies": list(strategy_names(catcher.settings)),
            "timing": catcher.settings.timing,
            "budget": catcher.settings.budget,
            "range_margin": catcher.settings.range_margin,
        },
        "throw": {k: v for k, v in throw.to_dict().items() if k != "ball"},
        "rejections": dict(Counter(r.label for r in rejections)),
    }
