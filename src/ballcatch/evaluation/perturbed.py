"""The default throws under small perturbations: a default catch must be robust, not lucky.

Each of the demo's throws (`ballcatch.sim.throws.DEFAULT_THROWS`) is moved by up to
``position`` (m) and its velocity changed by up to ``velocity`` (m/s), uniformly within a
ball, and run as episode ``seed`` for seeds 0 .. n-1 (the perturbation of throw k with seed s
from ``numpy.random.default_rng([s, k])``). A catch that survives 1 mm and 1 cm/s survives the
last bits of another machine's arithmetic too, which move a throw by far less
(docs/reproduction.md, "The same results on every machine").
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from ballcatch.config import ScenarioConfig, config_to_dict
from ballcatch.evaluation.backends import run_parallel
from ballcatch.evaluation.campaign import Job, run_job
from ballcatch.robot.kinematics import Array
from ballcatch.sim.throws import DEFAULT_THROWS, Throw


def within_ball(rng: np.random.Generator, radius: float) -> Array:
    """A point (3,) drawn uniformly from the ball of ``radius`` about the origin."""
    direction = rng.normal(size=3)
    direction /= np.linalg.norm(direction)
    return direction * radius * rng.uniform() ** (1.0 / 3.0)


def perturbed(throw: Throw, rng: np.random.Generator, position: float, velocity: float) -> Throw:
    """``throw`` moved by up to ``position`` m and its velocity changed by up to ``velocity``
    m/s (each uniform within a ball; its spin and ball overrides kept)."""
    return dataclasses.replace(
        throw,
        position=throw.position + within_ball(rng, position),
        velocity=throw.velocity + within_ball(rng, velocity),
    )


@dataclass(frozen=True)
class PerturbedThrow:
    """One perturbed default throw: its name, the episode seed and the throw."""

    name: str
    seed: int
    throw: Throw


def perturbed_defaults(
    n_seeds: int = 20, position: float = 1e-3, velocity: float = 1e-2
) -> list[PerturbedThrow]:
    """Every default throw perturbed (`perturbed`) once per seed 0 .. n_seeds-1, seed-major."""
    if n_seeds < 1:
        raise ValueError(f"n_seeds: must be >= 1, got {n_seeds}")
    if position < 0 or velocity < 0:
        raise ValueError(f"position, velocity: must be >= 0, got {position}, {velocity}")
    out = []
    for seed in range(n_seeds):
        for k, (name, throw) in enumerate(DEFAULT_THROWS.items()):
            rng = np.random.default_rng([seed, k])
            out.append(PerturbedThrow(name, seed, perturbed(throw, rng, position, velocity)))
    return out


def run_perturbed_defaults(
    cfg: ScenarioConfig,
    throws: list[PerturbedThrow],
    perception: str = "synthetic",
    workers: int = 2,
    progress: bool = True,
) -> Iterator[tuple[PerturbedThrow, dict]]:
    """Run every throw's episode (a process pool of ``workers``) and yield each with its
    record (`ballcatch.evaluation.campaign.run_job`: ``result`` or ``error``), in the order
    of ``throws``."""
    config = config_to_dict(cfg)
    jobs = [Job(i, t.throw.to_dict(), config, t.seed, perception) for i, t in enumerate(throws)]
    records: dict[int, dict] = {}
    stream = run_parallel(run_job, jobs, workers)
    if progress:
        from tqdm import tqdm

        stream = tqdm(stream, total=len(jobs), desc="perturbed default throws", unit="throw")
    for record in stream:
        records[record["index"]] = record
    for i, t in enumerate(throws):
        yield t, records[i]
