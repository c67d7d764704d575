"""``ballcatch catch``: one catching episode of a throw file or a default throw."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ballcatch.cli import common, inputs
from ballcatch.cli.command import Command, Group
from ballcatch.config import ScenarioConfig


def video_flags() -> argparse.ArgumentParser:
    """``--video`` and ``--fps``: an episode's MP4 and snapshots."""
    p = common.Parser(add_help=False)
    p.add_argument("--video", action="store_true", help="also an MP4 and snapshots")
    p.add_argument("--fps", type=common.real(0.0, 1000.0, open_low=True), default=30.0,
                   help="video frame rate, Hz (in (0, 1000])")  # fmt: skip
    return p


def catch_summary(name: str, result: dict, out: Path) -> str:
    """The lines ``catch`` and ``demo`` print for one episode's ``result``."""
    r = result
    times = ", ".join(
        f"{k} {r[k]:.3f}" for k in ("t_a", "t_b", "t_r", "t_c", "t_d") if r.get(k) is not None
    )
    error = r["prediction_error_at_catch"]
    error_text = "n/a" if error is None else f"{error * 1000:.1f} mm"
    latency = r["plan_latency_ms"]
    latency_text = "n/a" if latency is None else f"{latency:.0f} ms"
    safety = r["safety"]  # counted in control periods (1 ms at the default 1 kHz)
    event = safety.get("first_event")
    trip = ""
    if event is not None:  # the supervisor's first event: a trip, or seen only (watching)
        what = "tripped" if safety.get("tripped") else "saw (watching only, nothing stopped)"
        trip = (f"            safety supervisor {what}: {event['kind']} ({event['source']} "
                f"{event['quantity']}) at {event['t']:.3f} s\n")  # fmt: skip
    return (
        f"  {name:9} {r['outcome']:12} strategy {r['strategy']:8} ({times} s)\n"
        f"            prediction error at the first contact {error_text}, first plan "
        f"{latency_text}, {r['replans']} refinements, {r['late_plans']} late plans\n"
        f"            control periods with a torque at its limit "
        f"{safety['torque_saturation_periods']}, with a joint within 2 % of its range's end "
        f"{safety['joint_limit_approach_periods']}\n"
        f"{trip}"
        f"            wrote {out}/"
    )


def run_catch(
    cfg: ScenarioConfig,
    throw,
    out: Path,
    seed: int,
    perception: str | None,
    video: bool,
    fps: float,
    link: str | None = None,
) -> dict:
    """One episode of ``throw`` written to ``out``; its result."""
    from ballcatch.evaluation.episode_outputs import write_episode
    from ballcatch.sim.episode import run_episode

    episode = run_episode(
        cfg, throw, seed=seed, perception=perception, video_fps=fps if video else None, link=link
    )
    write_episode(episode, out, fps, cfg=cfg)
    return episode.result.to_dict()


def run(args: argparse.Namespace) -> int:
    """One catching episode of a throw file; writes result.json, the log and the figures."""
    from ballcatch.evaluation.episode_outputs import prepare_output
    from ballcatch.sim.throws import DEFAULT_THROWS, load_throw

    cfg = inputs.load(args.config)
    out = inputs.out_dir("--out", args.out)
    throw = DEFAULT_THROWS[args.default] if args.default else load_throw(args.throw)
    inputs.checked(cfg, [throw], args.throw or f"--default {args.default}")
    seed = cfg.seed if args.seed is None else args.seed
    prepare_output(out, force=args.force)
    link = "tcp" if args.link else None
    try:
        result = run_catch(cfg, throw, out, seed, args.perception, args.video, args.fps, link)
    except OSError as error:
        if link is None:
            raise
        print(f"ballcatch: error: the tracker link could not start: {error}", file=sys.stderr)
        return 1
    print(catch_summary(args.default or Path(args.throw).stem, result, out))
    if link is not None:
        r = result["link"]
        lost = f"lost at {r['lost_at']:.3f} s" if r["lost"] else "never lost"
        print(
            f"            link: {r['messages']} messages, {r['bytes']} bytes, "
            f"{r['garbage_bytes']} garbage bytes, {r['dropped']} dropped, "
            f"{r['late_measurements']} late, {lost}"
        )
    return 0


def add_arguments(p: argparse.ArgumentParser) -> None:
    which = p.add_mutually_exclusive_group(required=True)
    which.add_argument(
        "--throw",
        help='throw file: {"position": [x, y, z], "velocity": [vx, vy, vz]} (optional '
        '"angular_velocity": [wx, wy, wz] rad/s)',
    )
    which.add_argument(
        "--default", choices=("lob", "toss", "throw"), help="a default throw (make demo's)"
    )
    p.add_argument("--force", action="store_true",
                   help="clear --out first if it holds an earlier episode's outputs")  # fmt: skip
    p.add_argument(
        "--link",
        action="store_true",
        help="run the tracker in its own process; the controller gets the measurements over "
        "the TCP link (docs/link-protocol.md)",
    )
    p.set_defaults(func=run)


COMMAND = Command(
    "catch",
    Group.RUN,
    "one catching episode of your throw (a JSON file) or a default one; result.json, the log "
    "and the figures",
    add_arguments,
    parents=(
        common.config_flag(),
        video_flags(),
        common.perception_flag(),
        common.out_flag("output directory (new or empty)"),
        common.seed_flag("episode seed (default: the scenario's)", default=None),
    ),
)
