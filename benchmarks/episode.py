"""Where an episode's time goes: wall time per component and the real-time factor.

Runs the default toss (3 s simulated) in the closed loop with ``projected`` and ``synthetic``
perception, after one warm-up episode (numba kernels, the look-up table). Each episode's wall
time gives the real-time factor (simulated s per wall s); one more episode per source runs with
timers around the components' entry points, each component counted exclusive of the others it
calls (planning inside the catcher's control, say):

* physics: `World.step` (drag, MuJoCo's mj_step) and `World.sense` (encoders, F/T);
* images: the image source's `capture` (projected centres or synthetic images), and the
  drawing of a synthetic image's pixels when the tracker reads them (`SyntheticImage.region`,
  ``whole`` and ``draw``: the images are drawn on demand);
* tracking: the tracker on a frame pair (`TrackerPath.exchange`: colour tracker, triangulation);
* estimation: `Catcher.on_measurement` (trigger, the EKF's update);
* planning: `CatchPlanner.plan` and `refine_catch`;
* balancing: `PlateBalancer.offsets`;
* safety: `SafetySupervisor.supervise`;
* control: the rest of `Catcher.control` (the reference, computed torque + PD);
* logging: the per-period log row (`ballcatch.sim.episode._log_row`, ground truth read back);
* judging: `EpisodeLoop.finish` (the judge, the judged safety violations, the result);
* loop: what is left (the episode loop's own bookkeeping, timers included).

Then a campaign worker's start-up and per-episode overhead, in a fresh process as a pool worker
starts (`ballcatch.workers.init_worker`): importing the package, loading the look-up table,
the first episode (numba's cached kernels loaded, first calls), and per later episode what
`ballcatch.evaluation.campaign.run_job` spends outside the control loop (the scenario read
back, the reset: world, catcher and planner built; the judge and the record).

    python benchmarks/episode.py [--repeats N] [--out FILE]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import statistics
import subprocess
import sys
import time
from collections import defaultdict
from collections.abc import Iterator
from pathlib import Path

from common import write_report

os.environ.setdefault("MUJOCO_GL", "egl")

from ballcatch.config import ScenarioConfig
from ballcatch.control.catcher import Catcher
from ballcatch.control.plate_balancer import PlateBalancer
from ballcatch.control.safety import SafetySupervisor
from ballcatch.planning.lut import GridSpec, load_or_build
from ballcatch.planning.planner import CatchPlanner
from ballcatch.robot import robot_from_config
from ballcatch.sim import episode as episode_module
from ballcatch.sim import imaging, synthetic
from ballcatch.sim.episode import EpisodeLoop, run_episode
from ballcatch.sim.episode_hooks import TrackerPath
from ballcatch.sim.throws import DEFAULT_THROWS
from ballcatch.sim.world import World

DEFAULT_OUT = Path(__file__).resolve().parents[1] / "out" / "bench" / "episode.json"
SOURCES = ("projected", "synthetic")

#: (component, owner, attribute): the entry points timed, each on its class or module.
ENTRY_POINTS = (
    ("physics", World, "step"),
    ("physics", World, "sense"),
    ("images", imaging.ProjectedSource, "capture"),
    ("images", imaging.SyntheticSource, "capture"),
    ("images", synthetic.SyntheticImage, "region"),
    ("images", synthetic.SyntheticImage, "whole"),
    ("images", synthetic.SyntheticImage, "draw"),
    ("tracking", TrackerPath, "exchange"),
    ("estimation", Catcher, "on_measurement"),
    ("planning", CatchPlanner, "plan"),
    ("planning", CatchPlanner, "refine_catch"),
    ("balancing", PlateBalancer, "offsets"),
    ("safety", SafetySupervisor, "supervise"),
    ("control", Catcher, "control"),
    ("logging", episode_module, "_log_row"),
    ("judging", EpisodeLoop, "finish"),
)


class Timers:
    """Exclusive wall time per component: a call's time, less that of the timed calls inside."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = defaultdict(float)
        self.calls: dict[str, int] = defaultdict(int)
        self._stack: list[float] = []  # per open call: the time its timed children took

    def wrap(self, component: str, fn):
        def timed(*args, **kwargs):
            self._stack.append(0.0)
            start = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                elapsed = time.perf_counter() - start
                children = self._stack.pop()
                self.seconds[component] += elapsed - children
                self.calls[component] += 1
                if self._stack:
                    self._stack[-1] += elapsed

        return timed


@contextlib.contextmanager
def timed_entry_points(timers: Timers) -> Iterator[None]:
    """The entry points of `ENTRY_POINTS` wrapped by ``timers`` while the block runs."""
    saved = [(owner, name, owner.__dict__[name]) for _, owner, name in ENTRY_POINTS]
    try:
        for component, owner, name in ENTRY_POINTS:
            setattr(owner, name, timers.wrap(component, owner.__dict__[name]))
        yield
    finally:
        for owner, name, fn in saved:
            setattr(owner, name, fn)


def measure(cfg: ScenarioConfig, table, source: str, repeats: int) -> dict:
    """Wall times and the breakdown of the default toss with ``source`` perception."""
    throw = DEFAULT_THROWS["toss"]
    run_episode(cfg, throw, seed=0, perception=source, table=table)  # warm-up
    walls, simulated = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        episode = run_episode(cfg, throw, seed=0, perception=source, table=table)
        walls.append(time.perf_counter() - start)
        simulated = episode.result.details["duration_s"]
    timers = Timers()
    start = time.perf_counter()
    with timed_entry_points(timers):
        run_episode(cfg, throw, seed=0, perception=source, table=table)
    timed_wall = time.perf_counter() - start
    parts = {
        name: timers.seconds.get(name, 0.0) for name in dict.fromkeys(c for c, *_ in ENTRY_POINTS)
    }
    parts["loop"] = timed_wall - sum(parts.values())
    wall = statistics.median(walls)
    return {
        "simulated_s": simulated,
        "wall_s_median": round(wall, 3),
        "wall_s_min": round(min(walls), 3),
        "real_time_factor": round(simulated / wall, 3),
        "breakdown_s": {k: round(v, 4) for k, v in parts.items()},
        "breakdown_share": {k: round(v / timed_wall, 3) for k, v in parts.items()},
        "calls": dict(timers.calls),
        "timed_wall_s": round(timed_wall, 3),
    }


_STARTUP = """
import json, os, time
start = time.perf_counter()
from ballcatch.workers import init_worker
init_worker(os.getppid())
from ballcatch.config import ScenarioConfig, config_to_dict
from ballcatch.evaluation import campaign
from ballcatch.sim import episode
from ballcatch.sim.throws import DEFAULT_THROWS
imported = time.perf_counter()
cfg = ScenarioConfig()
campaign.worker_table(cfg)
loaded = time.perf_counter()
loop_s = []
step = episode.EpisodeLoop.step
def timed_step(self):
    t0 = time.perf_counter()
    try:
        return step(self)
    finally:
        loop_s[-1] += time.perf_counter() - t0
episode.EpisodeLoop.step = timed_step
job_s = []
for i in range(REPEATS + 1):
    loop_s.append(0.0)
    t0 = time.perf_counter()
    record = campaign.run_job(campaign.Job(i, DEFAULT_THROWS["toss"].to_dict(),
                                           config_to_dict(cfg), 0, "projected"))
    job_s.append(time.perf_counter() - t0)
    assert "result" in record, record
print(json.dumps({"import_s": imported - start, "table_s": loaded - imported,
                  "first_job_s": job_s[0],
                  "job_s": job_s[1:], "loop_s": loop_s[1:]}))
"""


def startup(repeats: int) -> dict:
    """A fresh worker's start-up and the per-episode overhead of `run_job` (s), measured in a
    child process (the projected toss)."""
    code = _STARTUP.replace("REPEATS", str(repeats))
    out = subprocess.run(
        [sys.executable, "-c", code], check=True, capture_output=True, text=True
    ).stdout
    r = json.loads(out.strip().splitlines()[-1])
    overheads = [job - loop for job, loop in zip(r["job_s"], r["loop_s"], strict=True)]
    return {
        "import_s": round(r["import_s"], 3),
        "table_s": round(r["table_s"], 3),
        "first_episode_extra_s": round(r["first_job_s"] - statistics.median(r["job_s"]), 3),
        "episode_overhead_ms_median": round(1e3 * statistics.median(overheads), 1),
        "episode_job_s_median": round(statistics.median(r["job_s"]), 3),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3, help="timed episodes per source")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = parser.parse_args(argv)
    cfg = ScenarioConfig()
    table = load_or_build(robot_from_config(cfg.robot), GridSpec.from_config(cfg))
    report = {"throw": "toss", "seed": 0}
    for source in SOURCES:
        r = measure(cfg, table, source, args.repeats)
        report[source] = r
        print(f"{source}: {r['simulated_s']:.2f} s simulated in {r['wall_s_median']:.2f} s "
              f"(median of {args.repeats}): {r['real_time_factor']:.2f}x real time")  # fmt: skip
        for name, seconds in sorted(r["breakdown_s"].items(), key=lambda kv: -kv[1]):
            share = r["breakdown_share"][name]
            print(f"  {name:11} {seconds:7.3f} s  {100 * share:5.1f} %  "
                  f"({r['calls'].get(name, 0)} calls)")  # fmt: skip
    report["worker_startup"] = w = startup(args.repeats)
    print(f"campaign worker: import {w['import_s']:.2f} s, look-up table {w['table_s']:.2f} s, "
          f"first episode +{w['first_episode_extra_s']:.2f} s; then per episode "
          f"{w['episode_overhead_ms_median']:.1f} ms outside the control loop "
          f"(of {w['episode_job_s_median']:.2f} s)")  # fmt: skip
    write_report(report, args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
