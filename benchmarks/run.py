"""Benchmark suite: plant stepping, the closed control loop, and the per-call cost of the pieces.

Run with ``make bench`` (or ``.venv/bin/python benchmarks/run.py [--quick]``). Prints a table and
writes every figure to ``out/bench/benchmarks.json``. Nothing printed is hard-coded: all numbers
are measured in this run. See ``docs/benchmarks.md`` for what each figure means.

Method: every measurement is warmed up first, then repeated; each repeat times a block of calls
with ``time.perf_counter`` (garbage collector paused, as ``timeit`` does) and the median and
minimum over the repeats are reported. Loop benchmarks run whole episodes from the same initial
state (robot at home at rest, ball in flight) so that bare and full loops step the same physics.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import gc
import json
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from ballcatch.config import ScenarioConfig
from ballcatch.control.joint_controller import JointController
from ballcatch.control.trajectory import JointTrajectory
from ballcatch.robot import TOOL_SITE, DynamicsModel
from ballcatch.sim.tracking import control_decimation, track
from ballcatch.sim.world import World

REPO = Path(__file__).resolve().parents[1]
DEFAULT_OUT = REPO / "out" / "bench" / "benchmarks.json"

#: Ball released in flight towards the robot's side (it stays airborne for the whole episode).
BALL_POSITION = np.array([2.0, 2.5, 1.5])
BALL_VELOCITY = np.array([0.0, -3.0, 4.0])
#: Episode length of the loop benchmarks, s of simulated time.
EPISODE = 1.0
#: Tracked motion: hold, home -> home + OFFSET on every joint -> home (quintic, rest to rest).
OFFSET = 0.5
MOVE_START, MOVE_DURATION = 0.1, 0.4


@dataclass(frozen=True)
class Settings:
    repeats: int  # timed repeats per measurement
    warmup: int  # untimed repeats first
    calls: int  # calls per repeat in the per-call benchmarks
    episode: float  # simulated seconds per repeat in the loop benchmarks


@dataclass(frozen=True)
class Timing:
    """Seconds per unit (one call, one step, one pose): median and minimum over the repeats."""

    median: float
    min: float
    repeats: int
    units_per_repeat: int

    def as_dict(self) -> dict[str, Any]:
        return {
            "median_us": self.median * 1e6,
            "min_us": self.min * 1e6,
            "repeats": self.repeats,
            "units_per_repeat": self.units_per_repeat,
        }


# ---- timing helpers --------------------------------------------------------------------------


def time_block(
    block: Callable[[], None],
    units: int,
    settings: Settings,
    setup: Callable[[], None] | None = None,
    after: Callable[[], None] | None = None,
) -> Timing:
    """Time ``block`` (which performs ``units`` units of work) over the repeats.

    ``setup`` and ``after`` (untimed) run before and after each repeat, e.g. to reset the world
    and to record its final state.
    """
    samples = []
    for i in range(settings.warmup + settings.repeats):
        if setup is not None:
            setup()
        gc_was_enabled = gc.isenabled()
        gc.disable()
        try:
            t0 = time.perf_counter()
            block()
            elapsed = time.perf_counter() - t0
        finally:
            if gc_was_enabled:
                gc.enable()
        if after is not None:
            after()
        if i >= settings.warmup:
            samples.append(elapsed / units)
    return Timing(statistics.median(samples), min(samples), settings.repeats, units)


def time_calls(
    fn: Callable[[], Any],
    settings: Settings,
    setup: Callable[[], None] | None = None,
    calls: int | None = None,
) -> Timing:
    """Per-call cost of ``fn()``, called ``calls`` times per repeat."""
    n = calls or settings.calls

    def block() -> None:
        for _ in range(n):
            fn()

    return time_block(block, n, settings, setup)


# ---- the scene -------------------------------------------------------------------------------


@dataclass
class Bench:
    """The objects under test, built once."""

    cfg: ScenarioConfig
    world: World
    dynamics: DynamicsModel
    controller: JointController
    trajectory: JointTrajectory
    gravity_home: np.ndarray


def build_bench() -> Bench:
    cfg = ScenarioConfig()
    world = World(cfg, np.random.default_rng(0))
    robot = world.robot
    dynamics = DynamicsModel(robot, np.random.default_rng(1), 0.05, 0.05)
    controller = JointController(robot, dynamics, cfg.controller)
    q0 = robot.home
    q1 = q0 + OFFSET
    trajectory = JointTrajectory.rest_to_rest(
        [q0, q1, q0], [MOVE_DURATION, MOVE_DURATION], t0=MOVE_START
    )
    controller.set_trajectory(trajectory)  # checked against the limits here, once
    # Home gravity torques of the nominal (unperturbed) model hold the arm for bare stepping.
    gravity_home = DynamicsModel(robot).gravity(q0)
    return Bench(cfg, world, dynamics, controller, trajectory, gravity_home)


def episode_steps(bench: Bench, settings: Settings) -> int:
    return round(settings.episode / bench.world.timestep)


def reset_episode(bench: Bench) -> None:
    bench.world.reset(ball_position=BALL_POSITION, ball_velocity=BALL_VELOCITY)


# ---- 1-3: loops --------------------------------------------------------------------------------


def bench_bare_loop(bench: Bench, settings: Settings) -> Timing:
    """Bare ``mj_step`` of the plant's model, ctrl fixed to the home gravity torques, no drag."""
    world = bench.world
    model, data = world.model, world.data
    n = episode_steps(bench, settings)
    actuators = [model.actuator(name).id for name in world.robot.joint_names]

    def setup() -> None:
        reset_episode(bench)
        data.ctrl[actuators] = bench.gravity_home

    def block() -> None:
        step = mujoco.mj_step
        for _ in range(n):
            step(model, data)

    return time_block(block, n, settings, setup)


def bench_full_loop(bench: Bench, settings: Settings) -> tuple[Timing, dict[str, float]]:
    """sense -> controller.update -> world.step (drag included) while tracking the motion.

    Also returns the tracking error of the last timed episode (true joints, read untimed at the
    end, after the timing) as a check that the loop timed is a loop that works.
    """
    world, controller = bench.world, bench.controller
    decimation = control_decimation(world, controller)
    n = episode_steps(bench, settings)
    n_control = max(1, n // decimation)
    q_final: list[np.ndarray] = []

    def setup() -> None:
        reset_episode(bench)

    def block() -> None:
        for _ in range(n_control):
            sensors = world.sense()
            out = controller.update(sensors)
            for _ in range(decimation):
                world.step(out.tau)

    def record() -> None:
        q_final.append(world.truth_joints()[0])

    timing = time_block(block, n_control * decimation, settings, setup, after=record)
    q_end_desired = bench.trajectory.evaluate(world.time)[0]
    check = {
        "decimation": decimation,
        "final_time_s": world.time,
        "final_abs_error_rad": float(np.max(np.abs(q_final[-1] - q_end_desired))),
    }
    return timing, check


def bench_track(bench: Bench, settings: Settings) -> tuple[Timing, dict[str, float]]:
    """`ballcatch.sim.tracking.track` over one episode (the full loop plus its logging)."""
    world, controller = bench.world, bench.controller
    n = episode_steps(bench, settings)
    logs = []

    def block() -> None:
        logs.append(track(world, controller, bench.trajectory, n * world.timestep))

    timing = time_block(block, n, settings, lambda: reset_episode(bench))
    log = logs[-1]
    check = {
        "rms_error_rad_max_joint": float(np.max(log.rms_error())),
        "max_error_rad": float(np.max(log.max_error())),
        "saturated_steps": int(np.sum(log.saturated_steps)),
    }
    return timing, check


# ---- 4: per-call costs -----------------------------------------------------------------------


def bench_calls(bench: Bench, settings: Settings) -> dict[str, Any]:
    world, dynamics, controller = bench.world, bench.dynamics, bench.controller
    robot = world.robot
    q = robot.home + 0.5 * OFFSET  # generic pose: halfway through the tracked move
    qd = np.full(6, 0.8)
    qdd = np.full(6, 2.0)
    p, R = robot.fk(q)
    n_ik_solutions = len(robot.ik(p, R))
    rng = np.random.default_rng(2)
    lower, upper = robot.joint_limits[:, 0], robot.joint_limits[:, 1]
    batch = rng.uniform(lower, upper, size=(1000, 6))
    t_mid = MOVE_START + 1.5 * MOVE_DURATION  # halfway back: evaluate() walks both segments
    world.reset(q=q, ball_position=BALL_POSITION, ball_velocity=BALL_VELOCITY)
    sensors = dataclasses.replace(world.sense(), t=t_mid)
    fewer = max(1, settings.calls // 10)  # for the expensive calls

    results: dict[str, Any] = {}
    results["robot.fk(q)"] = time_calls(lambda: robot.fk(q), settings)
    batch_timing = time_calls(lambda: robot.fk(batch), settings, calls=fewer)
    results["robot.fk(Q) per pose, Q (1000, 6)"] = Timing(
        batch_timing.median / len(batch),
        batch_timing.min / len(batch),
        batch_timing.repeats,
        batch_timing.units_per_repeat * len(batch),
    )
    results["robot.fk(Q) whole batch, Q (1000, 6)"] = batch_timing
    results["robot.jacobian(q)"] = time_calls(lambda: robot.jacobian(q), settings)
    results["robot.ik(p, R)"] = time_calls(lambda: robot.ik(p, R), settings, calls=fewer)
    results["dynamics.inverse_dynamics"] = time_calls(
        lambda: dynamics.inverse_dynamics(q, qd, qdd), settings
    )
    results["dynamics.mass_matrix"] = time_calls(lambda: dynamics.mass_matrix(q), settings)
    results["trajectory.evaluate(t)"] = time_calls(
        lambda: bench.trajectory.evaluate(t_mid), settings
    )
    results["controller.update"] = time_calls(lambda: controller.update(sensors), settings)
    results["world.sense"] = time_calls(world.sense, settings)

    # Stepping calls: reset before each repeat so the ball is in flight and the arm near home.
    tau = bench.gravity_home
    actuators = [world.model.actuator(name).id for name in robot.joint_names]

    def reset_with_ctrl() -> None:
        reset_episode(bench)
        world.data.ctrl[actuators] = tau

    results["world.step (drag + mj_step)"] = time_calls(
        lambda: world.step(tau), settings, setup=reset_with_ctrl
    )
    model, data = world.model, world.data
    results["mujoco.mj_step"] = time_calls(
        lambda: mujoco.mj_step(model, data), settings, setup=reset_with_ctrl
    )
    return {"timings": results, "ik_solutions": n_ik_solutions}


def bench_reference(bench: Bench, settings: Settings) -> dict[str, Timing]:
    """For comparison with the analytic kinematics: MuJoCo's compiled FK and site Jacobian on the
    controller's robot-only model (``dynamics.model``, a scratch ``MjData``), same pose."""
    model = bench.dynamics.model
    data = mujoco.MjData(model)
    data.qpos[:] = bench.world.robot.home + 0.5 * OFFSET
    site = model.site(TOOL_SITE).id
    jacp, jacr = np.zeros((3, model.nv)), np.zeros((3, model.nv))

    def fk() -> None:
        mujoco.mj_kinematics(model, data)

    def jacobian() -> None:
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        mujoco.mj_jacSite(model, data, jacp, jacr, site)

    return {
        "mj_kinematics (robot-only model)": time_calls(fk, settings),
        "mj_kinematics + mj_comPos + mj_jacSite": time_calls(jacobian, settings),
    }


# ---- report ----------------------------------------------------------------------------------


def environment() -> dict[str, Any]:
    cpu = platform.processor() or ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {
        "date": datetime.datetime.now().isoformat(timespec="seconds"),
        "python": platform.python_version(),
        "mujoco": mujoco.__version__,
        "numpy": np.__version__,
        "platform": platform.platform(),
        "cpu": cpu,
        "cpu_count": os.cpu_count(),
    }


def loop_row(name: str, timing: Timing, timestep: float) -> dict[str, Any]:
    steps_per_s = 1.0 / timing.median
    return {
        "name": name,
        **timing.as_dict(),
        "steps_per_s_median": steps_per_s,
        "steps_per_s_best": 1.0 / timing.min,
        "real_time_factor": steps_per_s * timestep,
    }


def print_report(report: dict[str, Any]) -> None:
    env = report["environment"]
    print(
        f"ballcatch benchmarks  {env['date']}  python {env['python']}  mujoco {env['mujoco']}  "
        f"numpy {env['numpy']}  {env['cpu_count']} cpus  {env['cpu']}"
    )
    loops = report["loops"]
    print(
        f"\nLoops ({loops['episode_steps']} plant steps per episode, timestep "
        f"{loops['timestep_s'] * 1e3:g} ms, median / best of {loops['repeats']} episodes)"
    )
    print(f"  {'loop':<40} {'us/step':>9} {'best':>9} {'steps/s':>10} {'x real time':>12}")
    for row in loops["rows"]:
        print(
            f"  {row['name']:<40} {row['median_us']:9.2f} {row['min_us']:9.2f} "
            f"{row['steps_per_s_median']:10.0f} {row['real_time_factor']:12.1f}"
        )
    ratio = loops["full_over_bare"]
    print(
        f"  full/bare throughput: {ratio['throughput_ratio']:.3f} "
        f"(a full step costs {ratio['cost_ratio']:.2f}x a bare mj_step; "
        f"overhead {ratio['overhead_us_per_step']:.1f} us/step)"
    )
    check = loops["checks"]
    print(
        f"  check: track() max |error| {check['track']['max_error_rad']:.4f} rad, "
        f"saturated steps {check['track']['saturated_steps']}; "
        f"full loop final |error| {check['full_loop']['final_abs_error_rad']:.2e} rad"
    )
    calls = report["calls"]
    print(f"\nPer call (median / best of {calls['repeats']} repeats)")
    print(f"  {'call':<40} {'us':>10} {'best':>10} {'calls/repeat':>13}")
    for name, row in calls["timings"].items():
        print(
            f"  {name:<40} {row['median_us']:10.3f} {row['min_us']:10.3f} "
            f"{row['units_per_repeat']:13d}"
        )
    print(f"  (robot.ik returned {calls['ik_solutions']} solutions for the test pose)")
    print("\nReference: MuJoCo's compiled kinematics, same pose")
    for name, row in report["reference"].items():
        print(
            f"  {name:<40} {row['median_us']:10.3f} {row['min_us']:10.3f} "
            f"{row['units_per_repeat']:13d}"
        )


def run(settings: Settings) -> dict[str, Any]:
    bench = build_bench()
    timestep = bench.world.timestep
    bare = bench_bare_loop(bench, settings)
    full, full_check = bench_full_loop(bench, settings)
    tracked, track_check = bench_track(bench, settings)
    calls = bench_calls(bench, settings)
    reference = bench_reference(bench, settings)
    return {
        "environment": environment(),
        "settings": dataclasses.asdict(settings),
        "loops": {
            "episode_steps": episode_steps(bench, settings),
            "timestep_s": timestep,
            "repeats": settings.repeats,
            "ball_position": BALL_POSITION.tolist(),
            "ball_velocity": BALL_VELOCITY.tolist(),
            "bare_ctrl": "nominal-model gravity torques at home (held fixed)",
            "rows": [
                loop_row("bare mujoco.mj_step", bare, timestep),
                loop_row("full: sense + controller.update + step", full, timestep),
                loop_row("sim.tracking.track (with logging)", tracked, timestep),
            ],
            "full_over_bare": {
                "throughput_ratio": bare.median / full.median,
                "cost_ratio": full.median / bare.median,
                "overhead_us_per_step": (full.median - bare.median) * 1e6,
            },
            "checks": {"full_loop": full_check, "track": track_check},
        },
        "calls": {
            "repeats": settings.repeats,
            "timings": {name: t.as_dict() for name, t in calls["timings"].items()},
            "ik_solutions": calls["ik_solutions"],
        },
        "reference": {name: t.as_dict() for name, t in reference.items()},
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats and calls (smoke run)")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="JSON output file")
    args = parser.parse_args(argv)
    if args.quick:
        settings = Settings(repeats=3, warmup=1, calls=200, episode=EPISODE)
    else:
        settings = Settings(repeats=15, warmup=2, calls=2000, episode=EPISODE)
    report = run(settings)
    print_report(report)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=2) + "\n")
    print(f"\nwrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
