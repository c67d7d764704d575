"""The catchability oracle: for each throw, whether this arm can catch it at all.

The oracle knows the true flight (the plant's drag model, with ``[ball] spin`` its Magnus
lift and spin decay; no noise, no latency) and starts the robot at rest in its ready pose at
the moment the real system could first act (t_b on the true flight: the first camera frame
above the trigger height, plus T_s). It searches offline, far more densely than the real-time
planner may (`ORACLE_SETTINGS`): every registered strategy, first contacts every 2.5 ms, dozens
of exit velocities, every IK branch with the plate's free turn about its normal, Cartesian and
joint-shaped stops with gentle and paper decelerations, up to 60 builds per strategy, under the
planner's limits (joint ranges, speeds, torques from the plant's own inverse dynamics, floor,
base keep-out, the plate clear of the ball, the ball kept on the plate). Of the plans it finds
it keeps the one with the largest margin (the fraction of speed and torque limits left
unused).

It must not be optimistic: `judge_throw` with ``replay`` runs the kept plan in the plant with
exact ball measurements (`ballcatch.sim.replay`), without re-planning before the first contact
and with the catch after a rebound re-planned from the measured rebound, as the closed loop
does (open loop, a catch near the top of the rebound's flight is often tens of milliseconds
off: docs/planning.md), and reports whether the ball ends at rest on the plate. The share of
catchable throws whose replay is caught is the oracle's honesty figure (tests and
``benchmarks/oracle.py``).

What it is not: a proof that a throw it declines is uncatchable. It is a thorough search of the
strategies the planner has; a strategy nobody has written yet can widen it.
"""

from __future__ import annotations

import json
import os
import time
import traceback
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ballcatch.atomic import write_atomic, write_json
from ballcatch.config import (
    PlanningConfig,
    ScenarioConfig,
    config_from_dict,
    config_to_dict,
    replace,
)
from ballcatch.estimation.prediction import BallPrediction, DragPrediction
from ballcatch.evaluation.records import Record, RecordSchema
from ballcatch.evaluation.runner import (
    Experiment,
    RunOptions,
    episode_seed,
    in_job_order,
    make_manifest,
    pending,
    run_experiment,
    throws_sha256,
)
from ballcatch.evaluation.summary import stats, wilson_interval
from ballcatch.planning import lut
from ballcatch.planning.lut import ManipulabilityTable
from ballcatch.planning.plan import CatchPlan, Rejection, RobotState
from ballcatch.planning.strategies import strategy_names
from ballcatch.planning.strategy import STRATEGIES, PlanningContext, Problem
from ballcatch.robot import DynamicsModel, Robot, robot_from_config
from ballcatch.robot.mount import with_end_effector
from ballcatch.sim.episode import with_ball_overrides
from ballcatch.sim.flight import PlantFlight
from ballcatch.sim.replay import replay_plan
from ballcatch.sim.throws import Throw, throw_from_dict
from ballcatch.sim.world import plant_drag_constant

#: How the oracle searches (a dense `PlanningConfig`, whatever the scenario's real-time one);
#: a mapping changes fields of a strategy's sub-table (`ballcatch.config.replace`).
ORACLE_SETTINGS: dict[str, object] = {
    "candidate_step": 0.0025,
    "candidate_spacing": 0.01,
    "candidates": 60,
    "max_builds": 60,
    "branch_tries": 4,
    "catch_step": 0.005,
    "stop_shapes": ("cartesian", "joint"),
    "free_turn": True,
    "torque_dt": 0.005,
    "moving": {  # [planning.moving]
        "rebound_step": 0.0025,
        "exit_up": tuple(np.round(np.arange(0.25, 3.01, 0.25), 2)),
        "exit_forward": (-0.5, -0.25, 0.0, 0.15, 0.25, 0.5),
        "diverse_candidates": True,
    },
}

#: Feasible plans kept per strategy before the oracle moves on to the next (the best margin of
#: all is chosen).
PLANS_PER_STRATEGY = 6


def oracle_settings(settings: PlanningConfig) -> PlanningConfig:
    """The scenario's planner settings with the oracle's search (every registered strategy)."""
    from ballcatch.planning import strategies as _  # noqa: F401  (registers the built-in ones)

    return replace(settings, strategies=tuple(STRATEGIES), **ORACLE_SETTINGS)


def true_flight(
    cfg: ScenarioConfig, throw: Throw, horizon: float = 3.0
) -> DragPrediction | PlantFlight:
    """The ball's flight from release as the plant flies it (its drag, ``[ball]
    plant_drag_scale`` included, no noise); with ``[ball] spin`` and a spinning throw also
    its Magnus lift and spin decay (`ballcatch.sim.flight.PlantFlight`)."""
    cfg = with_ball_overrides(cfg, throw.ball)
    if cfg.ball.spin and np.any(throw.angular_velocity):
        return PlantFlight(
            cfg, 0.0, throw.position, throw.velocity, throw.angular_velocity, horizon=horizon
        )
    g = np.array([0.0, 0.0, -cfg.world.gravity])
    return DragPrediction(
        0.0, throw.position, throw.velocity, g, plant_drag_constant(cfg), horizon=horizon
    )


def start_time(cfg: ScenarioConfig, flight: BallPrediction) -> float | None:
    """t_b on the true flight: the first camera frame with the ball above the trigger height
    (the paper's height trigger, also for a scenario with the gravity trigger) plus T_s; None
    if it never rises above it."""
    frames = np.arange(0.0, flight.horizon, 1.0 / cfg.cameras.rate_hz)
    above = flight.position(frames)[:, 2] > cfg.estimation.trigger_height
    if not above.any():
        return None
    return float(frames[int(np.argmax(above))]) + cfg.estimation.sample_period


@dataclass(frozen=True)
class Verdict:
    """The oracle's answer for one throw.

    Attributes:
        catchable: a feasible plan was found.
        strategy: the strategy of the kept plan (``none`` if not catchable).
        reason: the binding limit when not catchable (`Rejection.label` of the candidate that
            came closest), "" when catchable.
        margin: the kept plan's margin (>= 0), or minus how far the closest candidate was over
            its limit (-0.1: 10 % over), or -1 when no candidate came with an amount.
        t_start: when the robot could first move, s.
        plan: the kept plan (None if not catchable).
        builds: plans built and checked; seconds: the search's wall time.
    """

    catchable: bool
    strategy: str
    reason: str
    margin: float
    t_start: float | None
    plan: CatchPlan | None
    builds: int
    seconds: float


def _binding(rejections: list[Rejection]) -> tuple[str, float]:
    """The reason and margin of a throw with no feasible plan: the rejection with the least
    excess over its limit, else the most common kind."""
    if not rejections:
        return "no candidate", -1.0
    measured = [r for r in rejections if r.excess is not None and r.excess > 0.0]
    if measured:
        closest = min(measured, key=lambda r: r.excess)
        return closest.label, -float(closest.excess)
    return Counter(r.label for r in rejections).most_common(1)[0][0], -1.0


def search(context: PlanningContext, flight: BallPrediction, t_start: float) -> Verdict:
    """The oracle's search from the ready pose at rest at t_start (module docstring)."""
    began = time.perf_counter()
    robot = context.robot
    problem = Problem(flight, RobotState(t_start, robot.ready, np.zeros(robot.n_joints)), context)
    plans: list[CatchPlan] = []
    rejections: list[Rejection] = []
    builds = 0
    for name in strategy_names(context.settings):
        strategy = STRATEGIES[name]()
        found = strategy.candidates(problem)
        rejections.extend(found.rejections)
        kept = 0
        for candidate in list(found.items)[: context.settings.max_builds]:
            result = strategy.build(problem, candidate)
            builds += 1
            if isinstance(result, CatchPlan):
                plans.append(result)
                kept += 1
                if kept >= PLANS_PER_STRATEGY:
                    break
            else:
                rejections.append(result)
    seconds = time.perf_counter() - began
    if plans:
        best = max(plans, key=lambda p: p.margin if p.margin is not None else -1.0)
        return Verdict(True, best.strategy, "", float(best.margin), t_start, best, builds, seconds)
    reason, margin = _binding(rejections)
    return Verdict(False, "none", reason, margin, t_start, None, builds, seconds)


def judge_throw(
    cfg: ScenarioConfig,
    throw: Throw,
    robot: Robot,
    table: ManipulabilityTable,
    replay: bool = False,
    seed: int = 0,
) -> tuple[Verdict, dict | None]:
    """The oracle's verdict on one throw and, with ``replay``, the outcome of its plan run in
    the plant with exact ball measurements (`ballcatch.sim.replay.replay_plan`)."""
    cfg = with_ball_overrides(cfg, throw.ball)
    dynamics = DynamicsModel.from_config(robot, cfg)  # the plant's own (nominal) model
    context = PlanningContext.from_config(
        cfg, robot, table, dynamics, oracle_settings(cfg.planning)
    )
    flight = true_flight(cfg, throw)
    t_start = start_time(cfg, flight)
    if t_start is None:
        return Verdict(
            False, "none", "never above the trigger height", -1.0, None, None, 0, 0.0
        ), None
    verdict = search(context, flight, t_start)
    outcome = None
    if replay and verdict.plan is not None:
        episode = replay_plan(cfg, throw, verdict.plan, seed=seed, table=table, refine=True)
        outcome = {
            "outcome": episode.result.outcome,
            "details": episode.result.details,
            "safety": episode.result.safety,
        }
    return verdict, outcome


# ---- the command: many throws, streamed, resumable ---------------------------------------


@dataclass(frozen=True)
class OracleJob:
    """One throw for the oracle: index, JSON throw, scenario dict, replay flag, replay seed."""

    index: int
    throw: dict
    config: dict
    replay: bool
    seed: int


_TABLE = None  # the look-up table, loaded once per worker process
_ROBOT = None
_SOLVER = None  # (robot name, kinematics solver) of _ROBOT


def run_oracle_job(job: OracleJob) -> dict:
    """One line of ``oracle.jsonl`` (a crash becomes an error record with its traceback)."""
    global _TABLE, _ROBOT, _SOLVER
    os.environ.setdefault("MUJOCO_GL", "egl")
    record: dict = {"index": job.index}
    try:
        cfg = config_from_dict(job.config)
        grid = lut.GridSpec.from_config(cfg)
        solver = (cfg.robot.name, cfg.robot.kinematics)
        if _ROBOT is None or _SOLVER != solver or _TABLE is None or _TABLE.grid != grid:
            _SOLVER = solver
            _ROBOT = robot_from_config(cfg.robot)
            _TABLE = lut.load_or_build(_ROBOT, grid, progress=False)
        throw = throw_from_dict(job.throw, f"throw {job.index}")
        robot = with_end_effector(_ROBOT, cfg.robot)
        verdict, replayed = judge_throw(cfg, throw, robot, _TABLE, job.replay, job.seed)
        record.update(
            catchable=verdict.catchable,
            strategy=verdict.strategy,
            reason=verdict.reason,
            margin=verdict.margin,
            t_start=verdict.t_start,
            contacts=[] if verdict.plan is None else [c.to_dict() for c in verdict.plan.contacts],
            builds=verdict.builds,
            seconds=verdict.seconds,
        )
        if replayed is not None:
            record["replay"] = replayed
    except Exception:
        record["error"] = traceback.format_exc()
    return record


#: Fields of an oracle record that depend on the machine.
MACHINE_FIELDS = ("seconds",)


def summarize_oracle(records: list[dict]) -> dict:
    """``oracle_summary.json``: the catchable share with its Wilson interval, by strategy, the
    binding limits of the others, margins, and the replay check."""
    good = [r for r in records if "error" not in r]
    n = len(good)
    catchable = [r for r in good if r["catchable"]]
    replayed = [r for r in catchable if "replay" in r]
    caught = sum(r["replay"]["outcome"] == "caught" for r in replayed)
    return {
        "n": n,
        "errors": len(records) - n,
        "catchable": len(catchable),
        "catchable_share": len(catchable) / n if n else None,
        "catchable_share_ci95": wilson_interval(len(catchable), n),
        "by_strategy": dict(Counter(r["strategy"] for r in catchable).most_common()),
        "reasons": dict(Counter(r["reason"] for r in good if not r["catchable"]).most_common()),
        "margin_catchable": stats([r["margin"] for r in catchable]),
        "seconds_per_throw": stats([r["seconds"] for r in good]),
        "replay": {
            "n": len(replayed),
            "caught": caught,
            "caught_share": caught / len(replayed) if replayed else None,
            "caught_share_ci95": wilson_interval(caught, len(replayed)),
            "outcomes": dict(Counter(r["replay"]["outcome"] for r in replayed).most_common()),
        },
        "settings": {k: list(v) if isinstance(v, tuple) else v for k, v in ORACLE_SETTINGS.items()},
    }


class OracleRecord(Record):
    """A line of ``oracle.jsonl``: the throw's index."""

    index: int


class OracleResult(OracleRecord):
    """An oracle record of a throw judged (`run_oracle_job`): the verdict, the kept plan's
    contacts, the search's builds and seconds, and with a replay its outcome."""

    catchable: bool
    strategy: str
    reason: str
    margin: int | float
    t_start: Any = None
    contacts: Any = None
    builds: Any = None
    seconds: Any = None
    replay: Any = None


class OracleError(OracleRecord):
    """An oracle record of a throw whose search raised: the traceback."""

    error: str


ORACLE_RECORD = RecordSchema(OracleResult, OracleError)


def _catchable(done: dict) -> dict:
    share = sum(bool(r.get("catchable")) for r in done.values()) / max(1, len(done))
    return {"catchable": f"{share:.0%}"}


def run_oracle(
    out: Path,
    cfg: ScenarioConfig | None = None,
    options: RunOptions | None = None,
    *,
    throws: list[Throw],
    replay: bool = False,
) -> dict:
    """Judge every throw not yet in ``out/oracle.jsonl`` (streamed there as they finish, in
    any order; the file is rewritten in input order at the end), then write
    ``out/oracle_summary.json``; returns the summary. ``options``: seed (the replays'
    episode seeds derive from it), workers, backend, ... (`RunOptions`; the oracle has no
    perception: its ``perception`` is not used). ``replay`` runs each catchable plan in the
    plant (about 3 s of computing per throw more; a resumed run replays the catchable throws
    judged without). The directory is a run directory (`ballcatch.evaluation.runner`); an
    errored throw is judged again once on resume.

    Raises:
        ValueError, ConfigError: as `ballcatch.evaluation.runner.run_experiment`.
    """
    cfg, o = cfg or ScenarioConfig(), options or RunOptions()
    manifest = make_manifest("oracle", o.seed, cfg, None, o.source, n_throws=len(throws),
                             throws_sha256=throws_sha256(throws), replay=replay)  # fmt: skip
    experiment = Experiment("oracle.jsonl", "index", int, ORACLE_RECORD, run_oracle_job,
                            "oracle", _catchable)  # fmt: skip
    config = config_to_dict(cfg)

    def jobs() -> list[OracleJob]:
        return [OracleJob(i, t.to_dict(), config, replay, episode_seed(o.seed, i))
                for i, t in enumerate(throws)]  # fmt: skip

    def select(every: list[OracleJob], done: dict) -> tuple[list, dict]:
        todo, attempts = pending(every, done, "index")
        again = {job.index for job in todo}
        todo += [
            job for job in every
            if job.index in done and job.index not in again
            and replay and done[job.index].get("catchable") and "replay" not in done[job.index]
        ]  # fmt: skip
        todo.sort(key=lambda job: job.index)
        for job in todo:  # a throw judged again (for its replay) is counted once
            done.pop(job.index, None)
        return todo, attempts

    def finish(done: dict, every: list[OracleJob]) -> dict:
        records = in_job_order(done, every, "index")
        write_atomic(out / "oracle.jsonl", "".join(json.dumps(r) + "\n" for r in records))
        summary = summarize_oracle(records)
        summary["workers"] = o.worker_count
        write_json(out / "oracle_summary.json", summary)
        return summary

    return run_experiment(out, experiment, manifest, o, jobs, finish, select)


__all__ = [
    "MACHINE_FIELDS",
    "ORACLE_RECORD",
    "ORACLE_SETTINGS",
    "OracleJob",
    "Verdict",
    "judge_throw",
    "oracle_settings",
    "run_oracle",
    "run_oracle_job",
    "search",
    "start_time",
    "summarize_oracle",
    "true_flight",
]
