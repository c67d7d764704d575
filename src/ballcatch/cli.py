"""The ``ballcatch`` command."""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import reprlib
import sys
import typing
from pathlib import Path

# headless rendering unless the user chose a backend (MuJoCo reads this at import)
os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np

from ballcatch.config import (
    ConfigError,
    EstimationConfig,
    InputError,
    ScenarioConfig,
    field_choices,
    load_config,
)

if typing.TYPE_CHECKING:
    from ballcatch.evaluation.grid import RunOptions

# --------------------------------------------------------------------------------------------
# Validation of flags: argparse types (checked before a command runs) and output paths
# --------------------------------------------------------------------------------------------

#: Upper limits of the count flags: more throws or workers than anyone runs, and the most a
#: machine's memory holds the results of.
MAX_THROWS, MAX_WORKERS = 1_000_000, 1024


class _UsageError(Exception):
    """argparse's own error (an unknown flag, a value of the wrong type or out of range)."""


class _Parser(argparse.ArgumentParser):
    """argparse whose errors reach `main` (one line, exit 2) instead of exiting with usage."""

    def error(self, message: str) -> typing.NoReturn:
        raise _UsageError(f"{message} (see {self.prog} --help)")


#: `ballcatch.ball_calibration.GRAVITY_MODES` (not imported: scipy would load on every command).
_GRAVITY_MODES = ("auto", "fit", "fixed")


def _count(low: int, high: int):
    """An argparse type: an integer in [low, high]."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            message = f"expected an integer, got {reprlib.repr(text)}"
            raise argparse.ArgumentTypeError(message) from None
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"must be in [{low}, {high}], got {value}")
        return value

    parse.__name__ = "count"
    return parse


def _real(low: float, high: float, *, open_low: bool = False):
    """An argparse type: a finite number in [low, high] (``(low, high]`` with ``open_low``)."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            message = f"expected a number, got {reprlib.repr(text)}"
            raise argparse.ArgumentTypeError(message) from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"must be finite, got {reprlib.repr(text)}")
        if value < low or value > high or (open_low and value == low):
            bounds = f"{'(' if open_low else '['}{low:g}, {high:g}]"
            raise argparse.ArgumentTypeError(f"must be in {bounds}, got {value:g}")
        return value

    parse.__name__ = "number"
    return parse


def _list(item, what: str):
    """An argparse type: comma-separated values, each parsed by ``item`` (at least one)."""

    def parse(text: str) -> list:
        parts = [part.strip() for part in text.split(",")]
        if not text.strip() or any(not part for part in parts):
            raise argparse.ArgumentTypeError(f"expected comma-separated {what}, got {text!r}")
        return [item(part) for part in parts]

    parse.__name__ = what
    return parse


def _one_of(choices: tuple[str, ...]):
    """An argparse type: one of ``choices``."""

    def parse(text: str) -> str:
        if text not in choices:
            raise argparse.ArgumentTypeError(f"expected one of {', '.join(choices)}, got {text!r}")
        return text

    return parse


_seed = _count(0, 2**63 - 1)
_throws = _count(1, MAX_THROWS)
_workers = _count(1, MAX_WORKERS)
_position = _real(-100.0, 100.0)  # m
_speed = _real(0.0, 30.0, open_low=True)  # m/s


def _host_port(text: str) -> str:
    """An argparse type: ``HOST:PORT`` (or ``:PORT``), the port in 1..65535."""
    host, colon, port = text.rpartition(":")
    if not colon or not port.isdigit() or not 1 <= int(port) <= 65535:
        raise argparse.ArgumentTypeError(f"expected HOST:PORT with a port in 1-65535, got {text!r}")
    if any(c.isspace() for c in host):
        raise argparse.ArgumentTypeError(f"expected HOST:PORT, got {text!r}")
    return text


def _out_dir(flag: str, path: str | Path) -> Path:
    """An output directory: refused (before any work) when it exists and is not a directory."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise ConfigError(flag, f"{path} exists and is not a directory")
    return path


def _out_file(flag: str, path: str | Path) -> Path:
    """An output file: refused when it is a directory or its directory does not exist."""
    path = Path(path)
    if path.is_dir():
        raise ConfigError(flag, f"{path} is a directory, not a file")
    if not path.parent.is_dir():
        raise ConfigError(flag, f"{path}: the directory {path.parent} does not exist")
    return path


def _read_json_input(name: str) -> object:
    """A JSON input file; errors name the file."""
    from ballcatch.sim.throws import read_json

    return read_json(name)


#: `ballcatch faults --kinds` (ballcatch.sim.faults.FAULT_KINDS; listed here so that the
#: parser does not import the simulation)
FAULT_KIND_NAMES = (
    "none", "occlusion", "frame_drops", "false_detections", "latency_spikes", "link_loss",
    "garbage_messages", "ft_noise", "calibration_error", "model_mismatch", "torque_limit",
)  # fmt: skip


#: `ballcatch experiment mismatch --estimators` (``[estimation] estimator``'s choices)
ESTIMATOR_NAMES = field_choices(EstimationConfig, "estimator")


def _load(path: str | None) -> ScenarioConfig:
    return load_config(path) if path else ScenarioConfig()


def _checked(cfg: ScenarioConfig, throws: list, source: str) -> list:
    """``throws`` once more against the scenario (`ballcatch.sim.throws.check_throws`: schema,
    ball overrides, a start in free space) before any episode runs; returns them."""
    from ballcatch.sim.throws import check_throws

    check_throws(cfg, throws, source)
    return throws


def cmd_render(args: argparse.Namespace) -> int:
    """Picture of the scene from both stereo cameras and the overview camera."""
    from ballcatch.sim.render import write_scene_pictures
    from ballcatch.sim.throws import Throw
    from ballcatch.sim.world import World

    cfg = _load(args.config)
    out = _out_dir("--out", args.out)
    _checked(cfg, [Throw(np.array(args.ball), np.zeros(3))], "--ball")
    world = World(cfg, np.random.default_rng(cfg.seed))
    world.reset(ball_position=args.ball)
    paths = write_scene_pictures(world, out)
    for name, path in paths.items():
        print(f"{name:>9}: {path}")
    return 0


def _catch_summary(name: str, result: dict, out: Path) -> str:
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


def _run_catch(
    cfg, throw, out: Path, seed: int, perception, video: bool, fps: float, link: str | None = None
) -> dict:
    from ballcatch.evaluation.episode_outputs import write_episode
    from ballcatch.sim.episode import run_episode

    episode = run_episode(
        cfg, throw, seed=seed, perception=perception, video_fps=fps if video else None, link=link
    )
    write_episode(episode, out, fps)
    return episode.result.to_dict()


def cmd_catch(args: argparse.Namespace) -> int:
    """One catching episode of a throw file; writes result.json, the log and the figures."""
    from ballcatch.sim.throws import DEFAULT_THROWS, load_throw

    cfg = _load(args.config)
    out = _out_dir("--out", args.out)
    throw = DEFAULT_THROWS[args.default] if args.default else load_throw(args.throw)
    _checked(cfg, [throw], args.throw or f"--default {args.default}")
    seed = cfg.seed if args.seed is None else args.seed
    from ballcatch.evaluation.episode_outputs import prepare_output

    prepare_output(out, force=args.force)
    link = "tcp" if args.link else None
    try:
        result = _run_catch(cfg, throw, out, seed, args.perception, args.video, args.fps, link)
    except OSError as error:
        if link is None:
            raise
        print(f"ballcatch: error: the tracker link could not start: {error}", file=sys.stderr)
        return 1
    print(_catch_summary(args.default or Path(args.throw).stem, result, out))
    if link is not None:
        r = result["link"]
        lost = f"lost at {r['lost_at']:.3f} s" if r["lost"] else "never lost"
        print(
            f"            link: {r['messages']} messages, {r['bytes']} bytes, "
            f"{r['garbage_bytes']} garbage bytes, {r['dropped']} dropped, "
            f"{r['late_measurements']} late, {lost}"
        )
    return 0


def _distribution(name: str):
    """A known distribution by name or one from a JSON file (errors name the file and field)."""
    from ballcatch.sim.distributions import DISTRIBUTIONS, load_distribution

    if name in DISTRIBUTIONS:
        return DISTRIBUTIONS[name]
    if not Path(name).exists():
        raise ConfigError(
            "--distribution",
            f"{name!r} is neither a known one ({', '.join(DISTRIBUTIONS)}) nor a file",
        )
    return load_distribution(name)


def cmd_throws(args: argparse.Namespace) -> int:
    """Draw throws from a distribution and write them as JSON Lines."""
    from ballcatch.sim.distributions import write_throws

    out = _out_file("--out", args.out)
    throws = _distribution(args.distribution).sample(args.n, args.seed)
    _checked(ScenarioConfig(), throws, f"--distribution {args.distribution}")
    write_throws(throws, out)
    print(f"wrote {len(throws)} throws ({args.distribution}, seed {args.seed}) to {args.out}")
    return 0


def cmd_campaign(args: argparse.Namespace) -> int:
    """Many seeded episodes on a process pool or Ray; results.jsonl and summary.json."""
    from ballcatch.evaluation.campaign import run_campaign

    cfg = _load(args.config)
    out = _out_dir("--out", args.out)
    throws, source = _throws_from_args(args, cfg)
    envelope = None
    if args.envelope:
        envelope = _read_json_input(args.envelope)
        if not isinstance(envelope, dict) or not isinstance(envelope.get("bins"), list):
            raise ConfigError("--envelope", f"{args.envelope}: not an envelope.json (no bins)")
    summary = run_campaign(
        throws,
        out,
        cfg,
        envelope=envelope,
        source=source,
        seed=args.seed,
        perception=args.perception,
        workers=args.workers,
        backend=args.backend,
        ray_address=args.ray_address,
        progress=not args.no_progress,
    )
    low, high = summary["catch_rate_ci95"]
    rate = summary["catch_rate"]
    print(
        f"ballcatch campaign: {summary['caught']} of {summary['n']} caught"
        + ("" if rate is None else f" ({rate:.1%}, 95 % CI {low:.1%}-{high:.1%})")
        + (f", {summary['errors']} errors" if summary["errors"] else "")
    )
    latency = summary.get("plan_latency_ms")
    if latency:
        print(
            f"  planning: {latency['n']} calls, median {latency['median']:.1f} ms, p95 "
            f"{latency['p95']:.1f} ms, max {latency['max']:.1f} ms; "
            f"{summary['late_plans']} later than the budget"
        )
    met = summary.get("met")
    if met:
        low, high = summary["caught_of_met_ci95"]
        print(
            f"  after the contact: {summary['caught']} of the {met} balls the plate met kept "
            f"({summary['caught_of_met']:.1%}, 95 % CI {low:.1%}-{high:.1%}); bounces in "
            f"{summary.get('episodes_with_bounces', 0)} episodes, "
            f"{summary.get('recatches', 0)} re-catches"
        )
    settle = summary.get("settle_time_s")
    if settle and settle["n"]:
        print(
            f"  settling: {settle['n']} caught balls settled, median {settle['median']:.2f} s, "
            f"p95 {settle['p95']:.2f} s, max {settle['max']:.2f} s after the contact; "
            f"{settle['caught_unsettled']} caught never settled"
        )
    for name, group in summary["by_strategy"].items():
        if group["n"]:
            print(f"  {name:9} {group['caught']} of {group['n']} caught")
    for reason, count in list(summary["failure_reasons"].items())[:6]:
        print(f"  {count:5} x {reason}")
    print(f"  wrote {out / 'results.jsonl'}, {out / 'summary.json'}, {out / 'report.html'}")
    return 0


def _throws_from_args(args: argparse.Namespace, cfg: ScenarioConfig) -> tuple[list, dict]:
    """The throws of a command with (--throws FILE | --n N --distribution D --seed S), checked
    against the scenario ``cfg`` (`_checked`), and their source for the run's manifest."""
    from ballcatch.evaluation.campaign import throws_source
    from ballcatch.sim.distributions import read_throws

    if args.throws:
        return _checked(cfg, read_throws(args.throws), args.throws), throws_source(path=args.throws)
    distribution = _distribution(args.distribution)
    throws = distribution.sample(args.n, args.seed)
    checked = _checked(cfg, throws, f"--distribution {args.distribution}")
    return checked, throws_source(distribution)


def cmd_oracle(args: argparse.Namespace) -> int:
    """Which throws this arm can catch at all: a thorough offline search with the true flight."""
    from ballcatch.evaluation.oracle import run_oracle

    cfg = _load(args.config)
    out = _out_dir("--out", args.out)
    throws, source = _throws_from_args(args, cfg)
    summary = run_oracle(
        throws,
        out,
        cfg,
        source=source,
        workers=args.workers,
        replay=args.replay,
        seed=args.seed,
        backend=args.backend,
        ray_address=args.ray_address,
        progress=not args.no_progress,
    )
    share, (low, high) = summary["catchable_share"], summary["catchable_share_ci95"]
    print(
        f"ballcatch oracle: {summary['catchable']} of {summary['n']} throws catchable"
        + ("" if share is None else f" ({share:.1%}, 95 % CI {low:.1%}-{high:.1%})")
    )
    for name, count in summary["by_strategy"].items():
        print(f"  {count:5} x {name}")
    for reason, count in list(summary["reasons"].items())[:6]:
        print(f"  {count:5} x not catchable: {reason}")
    replay = summary["replay"]
    if replay["n"]:
        print(
            f"  replayed in the plant: {replay['caught']} of {replay['n']} caught "
            f"({replay['caught_share']:.1%})"
        )
    print(f"  wrote {out / 'oracle.jsonl'} and {out / 'oracle_summary.json'}")
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    """The main job: the default throws (a lob, a toss, a thrown ball) caught in the closed
    loop, with synthetic stereo images and the colour tracker in the loop (``--perception``
    changes it)."""
    from ballcatch.sim.throws import DEFAULT_THROWS

    cfg = _load(args.config)
    out = _out_dir("--out", args.out)
    perception = args.perception or "synthetic"
    print(f"ballcatch demo: the default throws, {perception} perception, seed {cfg.seed}")
    from ballcatch.evaluation.episode_outputs import prepare_output

    for name, throw in DEFAULT_THROWS.items():
        prepare_output(out / name, force=True)  # a demo replaces its own earlier outputs
        result = _run_catch(cfg, throw, out / name, cfg.seed, perception, args.video, args.fps)
        print(_catch_summary(name, result, out / name))
    return 0


def cmd_coverage(args: argparse.Namespace) -> int:
    """Where both stereo cameras see the whole ball."""
    from ballcatch.perception.camera import stereo_coverage, stereo_rig

    cfg = _load(args.config)
    rig = stereo_rig(cfg.cameras)
    for camera in rig:
        print(
            f"{camera.name}: at {camera.p_world_cam.round(3).tolist()} m, "
            f"field of view {camera.fovx_deg:.1f} x {camera.fovy_deg:.1f} deg"
        )
    print("x [m]  y [m]  z range seen by both cameras [m]")
    for x, y, z_min, z_max in stereo_coverage(
        rig, cfg.ball.radius, [0.2, 0.5, 0.8], np.arange(-0.5, 3.01, 0.25), np.linspace(0, 3, 601)
    ):
        seen = "not seen" if z_min is None else f"{z_min:.2f} - {z_max:.2f}"
        print(f"{x:5.2f}  {y:5.2f}  {seen}")
    return 0


def cmd_drop_test(args: argparse.Namespace) -> int:
    """Measure the ball's restitution against floor and plate in the plant."""
    from ballcatch.sim.drop_test import measure_restitution

    cfg = _load(args.config)
    targets = {"floor": cfg.ball.restitution_floor, "plate": cfg.ball.restitution_plate}
    print("surface  impact [m/s]  c_r measured  target  error   apparent (absolute rebound)")
    for surface, target in targets.items():
        for speed in args.speeds:
            result = measure_restitution(cfg, surface, speed)
            error = result.restitution / target - 1.0
            print(
                f"{surface:7}  {speed:12.2f}  {result.restitution:12.4f}  {target:6.3f}  "
                f"{error:+6.2%}  {result.apparent:.4f}"
            )
    return 0


def cmd_impact_test(args: argparse.Namespace) -> int:
    """Impact tests of the scenario's end effector (and the rigid plate): effective
    restitution, peak force and travel against impact speed and mismatch."""
    from ballcatch.sim.impact_test import impact_sweep, plot_impact

    cfg = _load(args.config)
    if args.out:
        _out_dir("--out", args.out)
    if any(m >= args.moving_speed for m in args.mismatches):
        raise ConfigError("--mismatches", f"must be below --moving-speed {args.moving_speed}")
    setups = {cfg.robot.end_effector: cfg}
    if cfg.robot.end_effector != "rigid" and not args.no_rigid:
        rigid = dataclasses.replace(cfg, robot=dataclasses.replace(cfg.robot, end_effector="rigid"))
        setups = {"rigid": rigid, **setups}
    results = {}
    print("plate      v [m/s]  plate [m/s]  mismatch  e_eff   c_r contact  peak F [N]  "
          "travel [mm]  bounces")  # fmt: skip
    for label, setup in setups.items():
        try:
            rows = impact_sweep(setup, args.speeds, args.mismatches, args.moving_speed)
        except ValueError as error:
            raise ConfigError("--speeds", str(error)) from None
        results[label] = rows
        for r in rows:
            bottom = " (bottomed)" if r.bottomed else ""
            print(
                f"{label:9}  {r.impact_speed:7.2f}  {r.plate_speed:11.2f}  {r.mismatch:8.2f}  "
                f"{r.restitution:5.3f}   {r.contact_restitution:11.3f}  {r.peak_force:10.0f}  "
                f"{1000 * r.travel:11.1f}  {r.bounces:7d}{bottom}"
            )
    if args.out:
        out = Path(args.out)
        from ballcatch.atomic import write_json

        out.mkdir(parents=True, exist_ok=True)
        data = {label: [r.as_dict() for r in rows] for label, rows in results.items()}
        write_json(out / "impact.json", data)
        plot_impact(results, out / "impact.png")
        print(f"  wrote {out / 'impact.json'} and {out / 'impact.png'}")
    return 0


def _grid_run(args: argparse.Namespace, cfg: ScenarioConfig) -> tuple[list, RunOptions]:
    """A grid experiment's ``--n`` throws of ``--distribution`` (seeded with ``--seed``,
    checked against the scenario) and its run flags (`ballcatch.evaluation.grid`)."""
    from ballcatch.evaluation.campaign import throws_source
    from ballcatch.evaluation.grid import RunOptions

    distribution = _distribution(args.distribution)
    throws = _checked(cfg, distribution.sample(args.n, args.seed),
                      f"--distribution {args.distribution}")  # fmt: skip
    run = RunOptions(args.seed, args.perception, args.workers, args.backend, args.ray_address,
                     not args.no_progress, throws_source(distribution))  # fmt: skip
    return throws, run


def cmd_experiment_sweep(args: argparse.Namespace) -> int:
    """A grid of compliant-mount settings on the same seeded throws: sweep.json, sweep.png."""
    from ballcatch.evaluation.sweep import grid, run_sweep

    cfg = _load(args.config)
    out = _out_dir("--out", args.out)
    try:
        points = grid(args.stiffness, args.damping, args.travel, rigid=not args.no_rigid)
    except ValueError as error:
        raise ConfigError("--stiffness/--damping/--travel", str(error)) from None
    throws, run = _grid_run(args, cfg)
    summary = run_sweep(out, throws, points, cfg, run.seed, run.perception, run.workers,
                        run.backend, run.ray_address, run.progress, source=run.source)  # fmt: skip
    print(f"mount sweep, {summary['n_throws']} {args.distribution} throws per setting:")
    print("  setting                  allowance [m/s]  caught   rate (95 % CI)")
    for r in summary["points"]:
        low, high = r["ci95"]
        rate = "n/a" if r["rate"] is None else f"{100 * r['rate']:5.1f} %"
        print(
            f"  {r['key']:24} {r['allowance']:15.2f}  {r['caught']:3d}/{r['n']:<3d}  {rate} "
            f"({100 * low:.0f}-{100 * high:.0f})"
        )
    print(f"  best: {summary['best']}")
    print(f"  wrote {out / 'sweep.json'} and {out / 'sweep.png'}")
    return 0


def cmd_experiment_mismatch(args: argparse.Namespace) -> int:
    """The closed loop with the plant's drag and spin differing from the controller's prior:
    mismatch.json, mismatch.png."""
    from ballcatch.evaluation.mismatch import grid, run_mismatch

    cfg = _load(args.config)
    out = _out_dir("--out", args.out)
    try:
        points = grid(args.drag_scales, args.spin_rps, args.estimators)
    except ValueError as error:
        raise ConfigError("--drag-scales/--spin-rps/--estimators", str(error)) from None
    throws, run = _grid_run(args, cfg)
    summary = run_mismatch(out, throws, points, cfg, run)
    print(f"mismatch campaign, {summary['n_throws']} {args.distribution} throws per point, "
          f"{summary['perception']} perception, seed {args.seed}:")  # fmt: skip
    print("  point                      caught   rate % (95 % CI)   vs matched, points (95 % CI)"
          "   error at contact, mm, median/p90: t_b, executed")  # fmt: skip
    for r in summary["points"]:
        low, high = r["ci95"]
        rate = "  n/a" if r["rate"] is None else f"{100 * r['rate']:5.1f}"
        paired = r["vs_matched"]
        versus = "(reference)" if r["matched"] else "n/a"
        if not r["matched"] and paired["difference"] is not None:
            d_low, d_high = paired["ci95"]
            versus = (f"{100 * paired['difference']:+5.1f} ({100 * d_low:+5.1f} to "
                      f"{100 * d_high:+5.1f})")  # fmt: skip
        errors = ", ".join(
            "n/a" if e["median"] is None else f"{1000 * e['median']:.0f}/{1000 * e['p90']:.0f}"
            for e in (r["prediction_error_at_catch"], r["prediction_error_at_catch_final"])
        )
        print(f"  {r['key']:26} {r['caught']:3d}/{r['n']:<3d}  {rate} ({100 * low:3.0f}-"
              f"{100 * high:3.0f})     {versus:30} {errors}")  # fmt: skip
    print(f"  wrote {out / 'mismatch.json'} and {out / 'mismatch.png'}")
    return 0


def cmd_plot_envelopes(args: argparse.Namespace) -> int:
    """Several envelope.json files side by side (e.g. the rigid and the compliant plate)."""
    from ballcatch.evaluation.envelope import plot_envelopes

    labels = args.labels or [Path(f).parent.name for f in args.envelopes]
    if len(labels) != len(args.envelopes):
        raise ConfigError("--labels", f"need one per envelope ({len(args.envelopes)})")
    out = _out_file("--out", args.out)
    summaries = {}
    for label, name in zip(labels, args.envelopes, strict=True):
        summary = _read_json_input(name)
        if not (isinstance(summary, dict) and isinstance(summary.get("bins"), list)
                and "n_per_bin" in summary):  # fmt: skip
            raise ConfigError("", "not an envelope.json (no bins or n_per_bin)", file=name)
        summaries[label] = summary
    path = plot_envelopes(summaries, out)
    print(f"wrote {path}")
    return 0


class _TrackStream:
    """``track --send``: stream each frame's result; a failed link stops the sending, never the
    track (its CSV is written all the same)."""

    def __init__(self, sender) -> None:
        self.sender = sender
        self.error: str | None = None

    def connect(self) -> None:
        try:
            self.sender.connect(timeout=5.0)
        except OSError as error:
            self.fail(error)

    def fail(self, error: BaseException) -> None:
        sent = self.sender.messages_sent
        self.error = f"{str(error) or type(error).__name__} (after {sent} messages)"
        self.sender.close()

    def __call__(self, result) -> None:  # a measurement, or a heartbeat so the link stays alive
        from ballcatch.perception.measurement import BallMeasurement

        if self.error is not None:
            return
        try:
            if isinstance(result, BallMeasurement):
                self.sender.send(result)
            else:
                self.sender.send_heartbeat()
        except OSError as error:
            self.fail(error)


def cmd_track(args: argparse.Namespace) -> int:
    """Track the ball in two videos and write the 3D track as CSV."""
    from ballcatch.perception.calibration import CalibrationError, load_stereo_calibration
    from ballcatch.perception.link import MeasurementSender
    from ballcatch.perception.video import VideoError, track_videos, write_track_csv

    cfg = _load(args.config)
    _out_file("--out", args.out)
    stream = None
    try:
        rig = load_stereo_calibration(args.calib)
        if args.send:
            host, _, port = args.send.rpartition(":")
            sender = MeasurementSender(host or cfg.perception.link_host, int(port), args.token)
            stream = _TrackStream(sender)
            stream.connect()
        result = track_videos(
            args.left,
            args.right,
            rig,
            cfg.perception,
            cfg.ball.radius,
            stream,
            calibration=args.calib,
        )
    except (CalibrationError, VideoError, OSError, ValueError) as error:
        print(f"ballcatch: error: {_error_line(error)}", file=sys.stderr)
        return 2
    finally:
        if stream is not None:
            stream.sender.close()
    write_track_csv(result.measurements, args.out)
    frame = "world" if rig.registered else "camera 1"
    print(
        f"{result.frames} frame pairs at {result.fps:g} Hz: {len(result.measurements)} ball "
        f"positions ({frame} frame) written to {args.out}"
    )
    rejected = {k: v for k, v in result.stats.items() if k.startswith("rejected")}
    if rejected:
        print(
            "  no measurement: " + ", ".join(f"{k[9:]} x{v}" for k, v in sorted(rejected.items()))
        )
    if stream is not None and stream.error is not None:
        print(
            f"ballcatch track: warning: the link to {args.send} failed: {stream.error}; "
            f"the track was written to {args.out} all the same",
            file=sys.stderr,
        )
        return 1
    return 0


def cmd_make_videos(args: argparse.Namespace) -> int:
    """Synthetic stereo footage of a throw, for trying `ballcatch track`."""
    from ballcatch.sim.videos import write_flight_videos

    cfg = _load(args.config)
    _out_dir("--out", args.out)
    videos = write_flight_videos(cfg, args.out, source=args.source, seed=cfg.seed)
    print(f"{videos.frames} frames per camera at {cfg.cameras.rate_hz:g} Hz")
    for path in (videos.left, videos.right, videos.calibration, videos.truth):
        print(f"  wrote {path}")
    print(
        f"try: ballcatch track --left {videos.left} --right {videos.right} "
        f"--calib {videos.calibration} --out track.csv"
    )
    return 0


def _recordings(flag: str, data: str) -> dict:
    """The .tsv/.csv recordings of a directory, each read (errors name the line) before any
    output: ``{path: Recording}`` in path order."""
    from ballcatch.recordings import read_recording

    folder = Path(data)
    paths = sorted([*folder.glob("*.tsv"), *folder.glob("*.csv")]) if folder.is_dir() else []
    if not paths:
        raise ConfigError(flag, f"{folder}: no .tsv or .csv recordings")
    return {path: read_recording(path) for path in paths}


def cmd_calibrate_ball(args: argparse.Namespace) -> int:
    """Fit the ball's drag (and an effective gravity) to recorded flights; write ``[ball]``."""
    import tomli_w

    from ballcatch.atomic import write_atomic
    from ballcatch.ball_calibration import ball_section, calibrate, fits_gravity
    from ballcatch.recordings import free_flights

    cfg = _load(args.config)
    out = _out_file("--out", args.out)
    recordings = _recordings("--data", args.data)
    segments = [
        s
        for recording in recordings.values()
        for s in free_flights(recording, gravity=cfg.world.gravity)
        if s.duration >= args.min_duration
    ]
    if not segments:
        raise ConfigError("--data", f"{args.data}: no free flight of {args.min_duration:g} s")
    result = calibrate(segments, cfg.world.gravity)
    radius = cfg.ball.radius if args.radius is None else args.radius
    mass = cfg.ball.mass if args.mass is None else args.mass
    joint = result["joint"]
    with_gravity = fits_gravity(args.gravity, joint["gravity"], cfg.world.gravity)
    k = joint["k"] if with_gravity else result["k"]
    data = {"ball": ball_section(k["value"], radius, mass, cfg.world.air_density)}
    if with_gravity:
        data["world"] = {"gravity": joint["gravity"]["value"]}
    header = (
        f"# ballcatch calibrate-ball over {len(segments)} free flights of {args.data}\n"
        f"# k = {k['value']:.5f} +- {k['se']:.5f} 1/m (spread across flights "
        f"{k['spread']:.5f}); gravity "
        + (f"fitted {joint['gravity']['value']:.3f} +- {joint['gravity']['se']:.3f} m/s^2\n"
           if with_gravity else f"fixed at {cfg.world.gravity:g} m/s^2\n")
    )  # fmt: skip
    write_atomic(out, header + tomli_w.dumps(data))
    load_config(out)  # what was written loads
    print(f"calibrate-ball: {len(segments)} free flights from {len(recordings)} files")
    c_d = data["ball"]["drag_coefficient"]
    print(f"  k = {k['value']:.5f} +- {k['se']:.5f} 1/m  (C_d {c_d:.4f} for r {radius:g} m, "
          f"m {mass:g} kg)")  # fmt: skip
    g = joint["gravity"]
    print(f"  effective gravity {g['value']:.3f} +- {g['se']:.3f} m/s^2 "
          f"({'written' if with_gravity else 'not written'})")  # fmt: skip
    print(f"  wrote {out}")
    return 0


def cmd_experiment_real_flights(args: argparse.Namespace) -> int:
    """Every estimator on recorded flights: deviations after T_s and before the end."""
    from ballcatch.evaluation.real_flights import run_real_flights

    if args.gravity is not None and not args.calibrated:
        raise ConfigError("--gravity", "applies to the calibrated figures: add --calibrated")
    cfg = _load(args.config)
    out = _out_dir("--out", args.out)
    paths = list(_recordings("--data", args.data))
    report = run_real_flights(
        paths,
        out,
        cfg,
        args.rate,
        args.noise,
        args.seed,
        calibrated=args.calibrated,
        gravity=args.gravity or "auto",
    )
    print(f"real flights: {len(report['segments'])} free-flight segments from {len(paths)} files")
    tables = [("", report["table"])]
    if args.calibrated:
        tables.append((" [ball calibrated, leave-one-out]", report["calibrated"]["table"]))
    for suffix, table in tables:
        for case, title in (("after_Ts", "0.5 s after T_s (or the end)"),
                            ("before_end", "at the end, updated until")):  # fmt: skip
            print(f"  median |deviation| [mm] {title}{suffix}:")
            for label, row in table[case].items():
                mm = {axis: value * 1e3 for axis, value in row["median"].items()}
                print(f"    {label:28} x {mm['x']:5.1f}  y {mm['y']:5.1f}  z {mm['z']:5.1f}")
    print(f"  wrote {Path(args.out) / 'real_flights.json'} and a plot per segment")
    return 0


def cmd_experiment_envelope(args: argparse.Namespace) -> int:
    """The catch envelope: the oracle's share and both planners' rates per arrival speed."""
    from ballcatch.evaluation.envelope import run_envelope, speed_edges

    cfg = _load(args.config)
    out = _out_dir("--out", args.out)
    try:
        speed_edges(args.top_speed)
    except ValueError as error:
        raise ConfigError("--top-speed", str(error).partition(": ")[2]) from None
    summary = run_envelope(
        out, cfg, args.n_per_bin, args.seed, args.perception, args.workers, args.backend,
        args.ray_address, progress=not args.no_progress, kinds=tuple(args.kinds),
        top_speed=args.top_speed,
    )  # fmt: skip
    print(
        f"catch envelope, {summary['robot']}, {summary['n_per_bin']} throws per bin, "
        f"{summary['perception']} perception (share of throws, %):"
    )
    print("  speed [m/s]   catchable   default   paper")
    for b in summary["bins"]:
        shares = [b["oracle"]["share"], b["default"]["rate"], b["paper"]["rate"]]
        cells = ["   n/a" if x is None else f"{100 * x:6.0f}" for x in shares]
        speeds = f"{b['speed_low']:.1f}-{b['speed_high']:.1f}"
        print(f"  {speeds}      {cells[0]}     {cells[1]}  {cells[2]}")
    print(f"  wrote {out / 'envelope.json'} and {out / 'envelope.png'}")
    return 0


def cmd_faults(args: argparse.Namespace) -> int:
    """The fault campaign: N episodes per fault kind on the same throws; faults.json."""
    from ballcatch.evaluation.fault_campaign import run_faults

    cfg = _load(args.config)
    out = _out_dir("--out", args.out)
    summary = run_faults(out, cfg, args.n, args.seed, args.perception, args.workers,
                         progress=not args.no_progress, kinds=tuple(args.kinds),
                         backend=args.backend, ray_address=args.ray_address)  # fmt: skip
    print(f"fault campaign, {args.n} episodes per kind, {summary['campaign']['perception']} "
          "perception:")  # fmt: skip
    print("  fault               caught  rate     crashes  safety violations  supervisor trips")
    for r in summary["rows"]:
        rate = "  n/a" if r["catch_rate"] is None else f"{100 * r['catch_rate']:5.1f} %"
        kinds = ", ".join(f"{k} {v}" for k, v in r["trips_by_kind"].items())
        print(f"  {r['fault']:18} {r['caught']:3d}/{r['n']:<3d} {rate}  {r['crashes']:7d}  "
              f"{r['safety_violations']:17d}  {r['safety_trips']:16d}"
              + (f" ({kinds})" if kinds else ""))  # fmt: skip
    print(f"  wrote {out / 'faults.json'} and {out / 'report.html'}")
    return 0


def cmd_experiment_prediction(args: argparse.Namespace) -> int:
    """The Fig. 4 experiment: prediction error 0.5 s ahead, T_s = 50 and 100 ms."""
    from ballcatch.evaluation.prediction_experiment import write_prediction_experiment

    cfg = _load(args.config)
    out = _out_dir("--out", args.out)
    report = write_prediction_experiment(cfg, out, args.throws, args.seed)
    print(f"{report['throws']} throws, prediction 0.5 s after t_b (|predicted - reference|, m)")
    print("estimator  T_s    reference  axis   median    p95     n")
    for case in report["cases"]:
        median = "-" if case["median_m"] is None else f"{case['median_m']:.4f}"
        p95 = "-" if case["p95_m"] is None else f"{case['p95_m']:.4f}"
        print(
            f"{case['estimator']:9}  {case['T_s']:.2f}  {case['reference']:9}  {case['axis']:4}  "
            f"{median:>7}  {p95:>7}  {case['n']:4d}"
        )
    print(f"wrote {out / 'prediction.json'} and {out / 'fig4_prediction.png'}")
    return 0


def cmd_lut_build(args: argparse.Namespace) -> int:
    """Build (or find up to date) the manipulability look-up table."""
    import time

    from ballcatch.planning.lut import load_or_build, table_path
    from ballcatch.robot import robot_from_config

    cfg = _load(args.config)
    robot = robot_from_config(cfg.robot)
    directory = _out_dir("--dir", args.dir) if args.dir else None
    grid = _grid(cfg)
    path = table_path(robot, grid, directory)
    fresh = not path.is_file()
    start = time.perf_counter()
    table = load_or_build(robot, grid, directory=directory)
    took = time.perf_counter() - start
    reachable = float((table.score > 0).mean())
    print(f"{'built' if fresh else 'up to date'}: {path} ({took:.1f} s)")
    print(f"  {table.score.size} poses, {reachable:.0%} reachable, w_d,max = {table.wd_max:.4f}")
    return 0


def _grid(cfg):
    """The look-up table's grid: the scenario's ``[catch_region]``."""
    from ballcatch.planning.lut import GridSpec

    return GridSpec.from_config(cfg)


def cmd_plot_manipulability(args: argparse.Namespace) -> int:
    """Fig. 3: normalised w_d over yz-planes."""
    from ballcatch.planning.figures import plot_manipulability
    from ballcatch.planning.lut import load_or_build
    from ballcatch.robot import robot_from_config

    cfg = _load(args.config)
    out = _out_dir("--out", args.out)
    table = load_or_build(robot_from_config(cfg.robot), _grid(cfg))
    path = plot_manipulability(table, args.x, out / "fig3_manipulability.png")
    print(f"wrote {path}")
    return 0


def _add_run_flags(p: argparse.ArgumentParser, what: str) -> None:
    """The flags every many-episode command shares: workers, backend, Ray address, progress."""
    p.add_argument("--workers", type=_workers, help=f"parallel {what} (default: all cores)")
    p.add_argument("--backend", choices=("local", "ray"), default="local")
    p.add_argument("--ray-address", help="an existing Ray cluster (default: start one)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="ballcatch", description=__doc__)
    common = _Parser(add_help=False)
    common.add_argument("--config", help="scenario TOML file (default: the built-in scenario)")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser(
        "render", parents=[common], help="pictures of the scene from the stereo cameras"
    )
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument(
        "--ball",
        type=_position,
        nargs=3,
        default=[0.5, 1.0, 1.3],
        metavar=("X", "Y", "Z"),
        help="ball position, m (default: 0.5 1.0 1.3)",
    )
    p.set_defaults(func=cmd_render)

    catching = _Parser(add_help=False)
    catching.add_argument("--video", action="store_true", help="also an MP4 and snapshots")
    catching.add_argument("--fps", type=_real(0.0, 1000.0, open_low=True), default=30.0,
                          help="video frame rate, Hz (in (0, 1000])")  # fmt: skip

    p = sub.add_parser(
        "demo",
        parents=[common, catching],
        help="catch the default throws: a lob, a toss and a thrown ball (the main job; "
        "synthetic images unless --perception)",
    )
    p.add_argument(
        "--perception",
        choices=("ideal", "synthetic", "rendered"),
        help="image source (default: synthetic)",
    )
    p.add_argument("--out", default="out/demo", help="output directory (default: out/demo)")
    p.set_defaults(func=cmd_demo)

    p = sub.add_parser("throws", help="draw throws from a distribution (JSON Lines)")
    p.add_argument("--distribution", default="paper", help="paper, close or a JSON file")
    p.add_argument("--n", type=_throws, required=True, help="number of throws")
    p.add_argument("--seed", type=_seed, default=0)
    p.add_argument("--out", required=True, help="output .jsonl file")
    p.set_defaults(func=cmd_throws)

    p = sub.add_parser("campaign", parents=[common], help="a Monte Carlo campaign of episodes")
    source = p.add_mutually_exclusive_group(required=True)
    source.add_argument("--throws", help="JSON Lines file of throws")
    source.add_argument("--n", type=_throws, help="number of throws drawn from --distribution")
    p.add_argument("--distribution", default="paper", help="paper, close or a JSON file")
    p.add_argument("--seed", type=_seed, default=0, help="campaign seed (throws and episodes)")
    p.add_argument("--out", required=True, help="campaign directory")
    p.add_argument("--perception", choices=("ideal", "synthetic", "rendered"))
    _add_run_flags(p, "episodes")
    p.add_argument("--envelope", help="an envelope.json to show in the report beside the campaign")
    p.set_defaults(func=cmd_campaign)

    p = sub.add_parser(
        "faults", parents=[common], help="a fault campaign: N episodes per fault kind"
    )
    p.add_argument("--n", type=_throws, required=True, help="episodes per fault kind")
    p.add_argument("--seed", type=_seed, default=0, help="campaign seed (throws, faults)")
    p.add_argument("--out", required=True, help="campaign directory")
    p.add_argument("--perception", choices=("ideal", "synthetic", "rendered"))
    _add_run_flags(p, "episodes")
    p.add_argument("--kinds", nargs="+", choices=FAULT_KIND_NAMES,
                   default=list(FAULT_KIND_NAMES),
                   help="fault kinds (default: all; none is the fault-free baseline)")  # fmt: skip
    p.set_defaults(func=cmd_faults)

    p = sub.add_parser(
        "oracle", parents=[common], help="which throws the arm can catch at all (offline search)"
    )
    source = p.add_mutually_exclusive_group(required=True)
    source.add_argument("--throws", help="JSON Lines file of throws")
    source.add_argument("--n", type=_throws, help="number of throws drawn from --distribution")
    p.add_argument("--distribution", default="paper", help="paper, close or a JSON file")
    p.add_argument("--seed", type=_seed, default=0, help="seed of the throws and the replays")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument(
        "--replay", action="store_true", help="run each catchable plan in the plant (check)"
    )
    _add_run_flags(p, "throws")
    p.set_defaults(func=cmd_oracle)

    p = sub.add_parser("catch", parents=[common, catching], help="one catching episode")
    p.add_argument(
        "--perception",
        choices=("ideal", "synthetic", "rendered"),
        help="image source (default: the scenario's, ideal)",
    )
    which = p.add_mutually_exclusive_group(required=True)
    which.add_argument(
        "--throw",
        help='throw file: {"position": [x, y, z], "velocity": [vx, vy, vz]} (optional '
        '"angular_velocity": [wx, wy, wz] rad/s)',
    )
    which.add_argument(
        "--default", choices=("lob", "toss", "throw"), help="a default throw (make demo's)"
    )
    p.add_argument("--out", required=True, help="output directory (new or empty)")
    p.add_argument("--force", action="store_true",
                   help="clear --out first if it holds an earlier episode's outputs")  # fmt: skip
    p.add_argument("--seed", type=_seed, help="episode seed (default: the scenario's)")
    p.add_argument(
        "--link",
        action="store_true",
        help="run the tracker in its own process; the controller gets the measurements over "
        "the TCP link (docs/link-protocol.md)",
    )
    p.set_defaults(func=cmd_catch)

    p = sub.add_parser("track", parents=[common], help="3D ball track from two videos")
    p.add_argument("--left", required=True, help="video of camera 1")
    p.add_argument("--right", required=True, help="video of camera 2")
    p.add_argument("--calib", required=True, help="OpenCV stereo calibration YAML (M1, D1, ...)")
    p.add_argument("--out", required=True, help="output CSV (t,x,y,z,quality)")
    p.add_argument(
        "--send",
        type=_host_port,
        metavar="HOST:PORT",
        help="also stream each measurement over TCP to a controller (docs/link-protocol.md); "
        "a failed link stops the streaming, not the track (exit status 1)",
    )
    p.add_argument(
        "--token",
        help="the link's shared token (default: $BALLCATCH_LINK_TOKEN, else the built-in "
        "local one)",
    )
    p.set_defaults(func=cmd_track)

    p = sub.add_parser("make-videos", parents=[common], help="synthetic stereo videos of a throw")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--source", choices=["synthetic", "rendered"], default="synthetic")
    p.set_defaults(func=cmd_make_videos)

    p = sub.add_parser("experiment", help="the paper's experiments")
    experiments = p.add_subparsers(dest="experiment", required=True)
    e = experiments.add_parser(
        "prediction", parents=[common], help="Fig. 4: prediction 0.5 s ahead for T_s 50/100 ms"
    )
    e.add_argument("--out", required=True, help="output directory")
    e.add_argument("--throws", type=_throws, default=40, help="number of throws (default 40)")
    e.add_argument("--seed", type=_seed, default=0)
    e.set_defaults(func=cmd_experiment_prediction)

    e = experiments.add_parser(
        "envelope", parents=[common], help="catchable share and catch rates per arrival speed"
    )
    e.add_argument("--out", required=True, help="output directory")
    e.add_argument("--n-per-bin", type=_throws, default=20, help="throws per 0.5 m/s bin")
    e.add_argument("--perception", choices=("ideal", "synthetic", "rendered"))
    e.add_argument("--seed", type=_seed, default=0)
    _add_run_flags(e, "runs")
    e.add_argument("--kinds", nargs="+", choices=("oracle", "paper", "default"),
                   default=["oracle", "paper", "default"],
                   help="what to run per throw (default: all three)")  # fmt: skip
    e.add_argument("--top-speed", type=_real(0.0, 50.0), default=6.5,
                   help="last arrival-speed bin edge, m/s (bins of 0.5 m/s from 2.5)")  # fmt: skip
    e.set_defaults(func=cmd_experiment_envelope)

    e = experiments.add_parser(
        "sweep", parents=[common], help="catch rate over a grid of compliant-mount settings"
    )
    e.add_argument("--out", required=True, help="output directory")
    e.add_argument("--distribution", default="paper", help="throw distribution (name or file)")
    e.add_argument("--n", type=_throws, default=40, help="throws per setting")
    e.add_argument("--stiffness", type=_real(0.0, 1e7), nargs="+", default=[500.0, 1000.0, 2000.0],
                   help="spring rates, N/m")  # fmt: skip
    e.add_argument("--damping", type=_real(0.0, 1e5), nargs="+", default=[25.0, 50.0], help="N s/m")
    e.add_argument("--travel", type=_real(0.0, 0.2), nargs="+", default=[0.06], help="strokes, m")
    e.add_argument("--no-rigid", action="store_true", help="leave out the rigid baseline")
    e.add_argument("--perception", choices=("ideal", "synthetic", "rendered"))
    e.add_argument("--seed", type=_seed, default=0)
    _add_run_flags(e, "runs")
    e.set_defaults(func=cmd_experiment_sweep)

    e = experiments.add_parser(
        "mismatch", parents=[common],
        help="catch rate and prediction error with the plant's drag and spin off the prior",
    )  # fmt: skip
    e.add_argument("--out", required=True, help="output directory")
    e.add_argument("--distribution", default="paper", help="throw distribution (name or file)")
    e.add_argument("--n", type=_throws, default=40, help="throws per point")
    e.add_argument("--drag-scales", type=_list(_real(0.0, 10.0, open_low=True), "numbers"),
                   default=[0.5, 1.0, 2.0], metavar="S,S,...",
                   help="the plant's drag over the prior's (default 0.5,1,2)")  # fmt: skip
    e.add_argument("--spin-rps", type=_list(_real(0.0, 30.0), "numbers"), default=[0.0],
                   metavar="R,R,...", help="backspin rates, rev/s (default 0)")  # fmt: skip
    e.add_argument("--estimators", type=_list(_one_of(ESTIMATOR_NAMES), "estimators"),
                   default=["drag_ekf", "drag_ekf_k"], metavar="E,E,...",
                   help=f"of {', '.join(ESTIMATOR_NAMES)} (default: both drag EKFs)")  # fmt: skip
    e.add_argument("--perception", choices=("ideal", "synthetic", "rendered"))
    e.add_argument("--seed", type=_seed, default=0)
    _add_run_flags(e, "runs")
    e.set_defaults(func=cmd_experiment_mismatch)

    e = experiments.add_parser(
        "real-flights", parents=[common], help="every estimator on recorded real ball flights"
    )
    e.add_argument("--data", required=True, help="directory of .tsv (Qualisys) / .csv files")
    e.add_argument("--out", required=True, help="output directory")
    e.add_argument("--rate", type=_real(0.0, 100_000.0, open_low=True), default=150.0,
                   help="resampling rate, Hz")  # fmt: skip
    e.add_argument("--noise", type=_real(0.0, 1.0), default=0.0,
                   help="added measurement noise, m")  # fmt: skip
    e.add_argument("--seed", type=_seed, default=0)
    e.add_argument("--calibrated", action="store_true",
                   help="also with the ball calibrated on the others (leave-one-out)")  # fmt: skip
    e.add_argument("--gravity", choices=_GRAVITY_MODES, default=None,
                   help="with --calibrated: fit an effective gravity when the fitted "
                        "flights support it (auto, the default), always or never")  # fmt: skip
    e.set_defaults(func=cmd_experiment_real_flights)

    p = sub.add_parser("lut", help="look-up tables of the selection criteria")
    luts = p.add_subparsers(dest="lut", required=True)
    e = luts.add_parser("build", parents=[common], help="build the w_j + w_d table (cached)")
    e.add_argument("--dir", help="cache directory (default $BALLCATCH_CACHE or ~/.cache/ballcatch)")
    e.set_defaults(func=cmd_lut_build)

    p = sub.add_parser("plot", help="figures")
    plots = p.add_subparsers(dest="plot", required=True)
    e = plots.add_parser("manipulability", parents=[common], help="Fig. 3: w_d over yz-planes")
    e.add_argument("--x", type=_position, nargs="+", default=[0.45, 0.50, 0.55], help="planes, m")
    e.add_argument("--out", required=True, help="output directory")
    e.set_defaults(func=cmd_plot_manipulability)
    e = plots.add_parser("envelopes", help="envelope.json files side by side")
    e.add_argument("envelopes", nargs="+", help="envelope.json files (the same throws)")
    e.add_argument("--labels", nargs="+", help="a title per envelope (default: its folder)")
    e.add_argument("--out", required=True, help="the PNG to write")
    e.set_defaults(func=cmd_plot_envelopes)

    p = sub.add_parser("coverage", parents=[common], help="where both stereo cameras see the ball")
    p.set_defaults(func=cmd_coverage)

    p = sub.add_parser(
        "calibrate-ball", parents=[common], help="fit the ball's drag to recorded flights"
    )
    p.add_argument("--data", required=True, help="directory of .tsv (Qualisys) / .csv files")
    p.add_argument("--out", required=True, help="the TOML to write ([ball], maybe [world])")
    p.add_argument("--radius", type=_real(0.0, 0.5, open_low=True),
                   help="ball radius, m (default: the scenario's)")  # fmt: skip
    p.add_argument("--mass", type=_real(0.0, 20.0, open_low=True),
                   help="ball mass, kg (default: the scenario's)")  # fmt: skip
    p.add_argument("--gravity", choices=_GRAVITY_MODES, default="auto",
                   help="write the fitted gravity: if significant, always, never")  # fmt: skip
    p.add_argument("--min-duration", type=_real(0.05, 10.0), default=0.35,
                   help="shortest free flight used, s")  # fmt: skip
    p.set_defaults(func=cmd_calibrate_ball)

    p = sub.add_parser(
        "drop-test", parents=[common], help="measure the ball's restitution in the plant"
    )
    p.add_argument("--speeds", type=_speed, nargs="+",
                   default=[2.0, 3.0, 4.0, 5.0, 6.0], help="impact speeds, m/s")  # fmt: skip
    p.set_defaults(func=cmd_drop_test)

    p = sub.add_parser(
        "impact-test", parents=[common],
        help="restitution, peak force and travel of the end effector against impact speed",
    )  # fmt: skip
    p.add_argument("--speeds", type=_speed, nargs="+", default=[1.0, 2.0, 3.0, 4.0, 5.0, 6.0],
                   help="impact speeds onto the held plate, m/s")  # fmt: skip
    p.add_argument("--mismatches", type=_speed, nargs="+", default=[1.0, 1.5, 2.0, 2.5],
                   help="relative speeds left by a plate moving down, m/s")  # fmt: skip
    p.add_argument("--moving-speed", type=_speed, default=3.0,
                   help="the ball's speed in the moving-plate tests, m/s")  # fmt: skip
    p.add_argument("--no-rigid", action="store_true", help="only the scenario's end effector")
    p.add_argument("--out", help="directory for impact.json and impact.png")
    p.set_defaults(func=cmd_impact_test)
    return parser


def _error_line(error: BaseException) -> str:
    """One line for an expected error: an `InputError` (its text names the file, field or
    flag) or an OSError (its path and what is wrong)."""
    if isinstance(error, OSError) and error.filename is not None:
        text = f"{error.filename}: {error.strerror or error}"
    else:
        text = str(error)
    return " ".join(text.split())  # one line, whatever the message held


def main(argv: list[str] | None = None) -> int:
    """The command line. Every error a user's input can cause (a bad file, field or flag)
    ends with exit status 2 and one line ``ballcatch: error: ...`` on stderr; argparse's own
    (an unknown flag, a value of the wrong type or out of range) exit 2 the same way."""
    try:
        args = build_parser().parse_args(argv)
    except _UsageError as error:
        print(f"ballcatch: error: {error}", file=sys.stderr)
        return 2
    try:
        return args.func(args)
    except (InputError, OSError) as error:
        print(f"ballcatch: error: {_error_line(error)}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
