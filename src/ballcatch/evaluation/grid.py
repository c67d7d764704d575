"""Grid experiments: every point of a grid of settings run on the same seeded throws.

A grid point is a `Setting`: a ``key`` naming it, ``apply(cfg)`` giving its scenario and
``apply_throw(throw)`` its version of a throw (most settings leave the throw as it is). Throw
``i`` runs at every point with the same episode seed (`ballcatch.evaluation.runner.
episode_seed`), so the points differ by the setting alone (common random numbers). Records
stream to ``DIR/<kind>_records.jsonl``, one line per point and throw (key ``point/i``), into a
run directory (`ballcatch.evaluation.runner`: manifest, lock, records validated on read, an
episode that raised retried once on resume); a record depends on the throw, the point and the
seed only, not on the backend, the workers or the order. The mount sweep
(`ballcatch.evaluation.sweep`) and the mismatch campaigns (`ballcatch.evaluation.mismatch`)
are grid experiments."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

from ballcatch.config import ScenarioConfig, config_to_dict
from ballcatch.evaluation.campaign import Job, episode_fields
from ballcatch.evaluation.records import Record, RecordSchema
from ballcatch.evaluation.runner import (
    Experiment,
    RunOptions,
    episode_seed,
    in_job_order,
    make_manifest,
    run_experiment,
    throws_sha256,
)
from ballcatch.sim.throws import Throw

#: Result fields every grid record keeps besides ``outcome``, ``reason`` and ``strategy``.
RESULT_FIELDS = (
    "bounces",
    "settle_time_s",
    "prediction_error_at_catch",
    "prediction_error_at_catch_final",
)


class Setting(Protocol):
    """One grid point."""

    @property
    def key(self) -> str:
        """The point's name in the records (no ``/``)."""
        ...

    def apply(self, cfg: ScenarioConfig) -> ScenarioConfig:
        """The scenario at this point."""
        ...

    def apply_throw(self, throw: Throw) -> Throw:
        """The throw at this point."""
        ...


@dataclass(frozen=True)
class GridJob:
    """One episode of a grid experiment: the point's key, the throw's index and JSON forms
    (the throw as the point changed it, the point's scenario), the episode seed and the image
    source; ``key`` is ``point/index``."""

    key: str
    point: str
    index: int
    throw: dict
    config: dict
    seed: int
    perception: str | None


def judged(record: dict) -> bool:
    """Whether a grid record has a verdict on the catch: the episode ran (no ``error``) and
    MuJoCo kept its physics (not ``sim_error``); only those count in a rate."""
    return "error" not in record and record.get("outcome", "sim_error") != "sim_error"


def run_grid_job(job: GridJob) -> dict:
    """One closed-loop episode of a grid point, as a record: ``key``, ``point``, ``index``,
    the fields of `ballcatch.evaluation.campaign.episode_fields` and `RESULT_FIELDS` (or
    ``error`` with the traceback)."""
    base = {"key": job.key, "point": job.point, "index": job.index}
    fields, r = episode_fields(Job(job.index, job.throw, job.config, job.seed, job.perception))
    if "error" in fields:
        return {**base, **fields}
    return {**base, **fields, **{name: r.get(name) for name in RESULT_FIELDS}}


def grid_jobs(
    cfg: ScenarioConfig,
    points: Sequence[Setting],
    throws: list[Throw],
    seed: int,
    perception: str | None,
) -> list[GridJob]:
    """Every (point, throw) of the grid, point by point: throw ``i`` has the same episode
    seed at every point."""
    jobs = []
    for point in points:
        config = config_to_dict(point.apply(cfg))
        for i, throw in enumerate(throws):
            jobs.append(
                GridJob(f"{point.key}/{i}", point.key, i, point.apply_throw(throw).to_dict(),
                        config, episode_seed(seed, i), perception)
            )  # fmt: skip
    return jobs


class GridRecord(Record):
    """A line of ``<kind>_records.jsonl``: the point's key, the throw's index, and ``key``,
    ``point/index``."""

    key: str
    point: str
    index: int


class GridResult(GridRecord):
    """A grid record of an episode that ran (`run_grid_job`)."""

    outcome: str
    reason: str
    strategy: Any = None
    bounces: Any = None
    settle_time_s: Any = None
    prediction_error_at_catch: Any = None
    prediction_error_at_catch_final: Any = None


class GridError(GridRecord):
    """A grid record of an episode that raised: the traceback."""

    error: str


GRID_RECORD = RecordSchema(GridResult, GridError)


def _caught(done: dict) -> dict:
    k = sum(r.get("outcome") == "caught" for r in done.values())
    return {"caught": f"{k}/{len(done)}"}


def run_grid(
    out: Path,
    cfg: ScenarioConfig,
    options: RunOptions | None = None,
    *,
    kind: str,
    throws: list[Throw],
    points: Sequence[Setting],
    finish: Callable[[list[dict]], dict],
    fn: Callable[[GridJob], dict] = run_grid_job,
) -> dict:
    """Run every job of the grid not yet in ``out/<kind>_records.jsonl`` (module docstring),
    then, with the directory still locked, ``finish`` on the records (job order) and return
    what it returns (the experiment's summary, which it writes).

    Args:
        out: the run directory (created); its manifest has ``kind``, the seed, the throws'
            source and the base scenario's hash, and as extent the number of throws, their
            hash and the points' keys.
        options: seed, perception, workers, backend, ... (`RunOptions`; default its defaults).
        fn: runs one job (`run_grid_job`; a picklable top-level function).

    Raises:
        ValueError: no throws, no points, two points with one key, or ``workers`` < 1.
        ConfigError: as `ballcatch.evaluation.runner.run_experiment`.
    """
    o = options or RunOptions()
    if not throws:
        raise ValueError(f"throws: a {kind} needs at least one throw")
    keys = [p.key for p in points]
    if not keys or len(set(keys)) != len(keys):
        raise ValueError(f"points: need at least one, each with its own key, got {keys}")
    manifest = make_manifest(kind, o.seed, cfg, o.perception, o.source, n_throws=len(throws),
                             throws_sha256=throws_sha256(throws), points=keys)  # fmt: skip
    experiment = Experiment(f"{kind}_records.jsonl", "key", str, GRID_RECORD, fn, kind, _caught)
    return run_experiment(
        out, experiment, manifest, o, lambda: grid_jobs(cfg, points, throws, o.seed, o.perception),
        lambda done, every: finish(in_job_order(done, every, "key")),
    )  # fmt: skip
