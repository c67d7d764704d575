"""``ballcatch demo``: the default throws (a lob, a toss, a thrown ball) caught in turn."""

from __future__ import annotations

import argparse

from ballcatch.cli import common, inputs
from ballcatch.cli.catch import catch_summary, run_catch, video_flags
from ballcatch.cli.command import Command, Group


def run(args: argparse.Namespace) -> int:
    """The main job: the default throws caught in the closed loop with the chosen perception;
    each episode's outputs in its own folder of ``--out``."""
    from ballcatch.evaluation.episode_outputs import prepare_output
    from ballcatch.sim.throws import DEFAULT_THROWS

    cfg = inputs.load(args.config)
    out = inputs.out_dir("--out", args.out)
    perception = args.perception or cfg.perception.source
    print(f"ballcatch demo: the default throws, {perception} perception, seed {cfg.seed}")
    for name, throw in DEFAULT_THROWS.items():
        prepare_output(out / name, force=True)  # a demo replaces its own earlier outputs
        result = run_catch(cfg, throw, out / name, cfg.seed, perception, args.video, args.fps)
        print(catch_summary(name, result, out / name))
    return 0


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.set_defaults(func=run)


COMMAND = Command(
    "demo",
    Group.RUN,
    "the main job: catch the default throws, a lob, a toss and a thrown ball",
    add_arguments,
    parents=(
        common.config_flag(),
        video_flags(),
        common.perception_flag(),
        common.out_flag("output directory", default="out/demo"),
    ),
)
