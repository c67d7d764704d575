"""The bit-level fingerprint of a few episodes: whether a speed-up left them exactly as they were.

    python scripts/episode_fingerprint.py write FILE.npz
    python scripts/episode_fingerprint.py check FILE.npz

Runs the default lob, toss and throw with ``projected`` and ``synthetic`` perception (seed 0)
and keeps each episode's log (every control period's row) and measurements. ``check`` runs
them again and reports, per episode, whether both are bit-identical to FILE's and, if not, the
largest difference per log column and the outcome and t_c of both. Exit status 0 when all are
identical. A change that reorders floating-point sums may move the last bits (and a closed
loop amplifies them), so a difference here calls for scripts/compare_records.py on seeded
campaigns, not necessarily for a revert.
"""

from __future__ import annotations

import os
import sys

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")

from ballcatch.config import ScenarioConfig
from ballcatch.planning.lut import GridSpec, load_or_build
from ballcatch.robot import robot_from_config
from ballcatch.sim.episode import run_episode
from ballcatch.sim.episode_log import LOG_COLUMNS
from ballcatch.sim.throws import DEFAULT_THROWS

SOURCES = ("projected", "synthetic")


def fingerprints() -> dict[str, np.ndarray]:
    cfg = ScenarioConfig()
    table = load_or_build(robot_from_config(cfg.robot), GridSpec.from_config(cfg))
    out: dict[str, np.ndarray] = {}
    for source in SOURCES:
        for name, throw in DEFAULT_THROWS.items():
            ep = run_episode(cfg, throw, seed=0, perception=source, table=table)
            key = f"{source}_{name}"
            out[f"{key}_log"] = np.asarray(ep.log.data)
            out[f"{key}_measurements"] = ep.measurements
            out[f"{key}_outcome"] = np.array([ep.result.outcome, str(ep.result.t_c)])
    return out


def check(path: str) -> int:
    before = dict(np.load(path))
    after = fingerprints()
    same = True
    for key in sorted(k[: -len("_log")] for k in before if k.endswith("_log")):
        a, b = before[f"{key}_log"], after[f"{key}_log"]
        ma, mb = before[f"{key}_measurements"], after[f"{key}_measurements"]
        identical = a.shape == b.shape and np.array_equal(a, b) and np.array_equal(ma, mb)
        outcome_a, outcome_b = before[f"{key}_outcome"], after[f"{key}_outcome"]
        verdict = "identical" if identical else "DIFFERENT"
        print(f"{key:20} {verdict}  before {outcome_a[0]} t_c {outcome_a[1]}  "
              f"after {outcome_b[0]} t_c {outcome_b[1]}")  # fmt: skip
        if identical:
            continue
        same = False
        if a.shape != b.shape:
            print(f"  log shape {a.shape} -> {b.shape}")
            n = min(len(a), len(b))
            a, b = a[:n], b[:n]
        diff = np.abs(a - b).max(axis=0)
        for column, d in zip(LOG_COLUMNS, diff, strict=False):
            if d > 0:
                print(f"  {column:24} max |diff| {d:.3g}")
        if ma.shape != mb.shape or not np.array_equal(ma, mb):
            print(f"  measurements differ ({ma.shape} -> {mb.shape})")
    return 0 if same else 1


def main(argv: list[str]) -> int:
    if len(argv) != 2 or argv[0] not in ("write", "check"):
        print(__doc__)
        return 2
    if argv[0] == "write":
        np.savez_compressed(argv[1], **fingerprints())
        print(f"wrote {argv[1]}")
        return 0
    return check(argv[1])


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
