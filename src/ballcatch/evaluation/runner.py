"""The run machinery of every experiment that runs many seeded jobs: the run directory, its
manifest and lock, resume, a process pool or Ray, a progress bar.

An experiment (a campaign, the oracle, the envelope, a grid experiment, the fault campaign) is
a list of jobs, each a frozen value with a key field (``index`` or ``key``), and a picklable
function that turns a job into a record (a dict). `run_experiment` runs the jobs into a run
directory ``DIR``:

- ``DIR/.lock`` is held for the run (a second run on the directory is refused at once);
- ``DIR/manifest.json`` names the run (`make_manifest`: kind, seed, throws, the scenario's
  hash, perception, robot; the code and the environment); a resume must match it
  (`check_manifest`);
- the records stream to ``DIR/<records>`` as they finish (JSON Lines, flushed: an interrupted
  run keeps what it did), each with its job's digest (``job``, `job_digest`) and its
  ``attempt``; on resume the file is read back and validated (`ballcatch.evaluation.records`),
  records of another run are refused (`check_resume`), and the jobs without a record, or
  whose record is a first attempt's error, run (`pending`);
- the experiment's ``finish`` turns the records into its summary with the directory still
  locked.

A record depends on its job alone (throw, scenario, seed, perception), never on the backend,
the number of workers or the order in which jobs finish: episode seeds derive from the run's
seed and the throw's index (`episode_seed`).
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import os
import platform
import subprocess
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from ballcatch.atomic import write_atomic, write_json
from ballcatch.config import ConfigError, ScenarioConfig, config_to_dict
from ballcatch.evaluation.backends import check_backend, run_parallel
from ballcatch.evaluation.records import RecordSchema, completed, cut_torn_line, warn
from ballcatch.sim.throws import Throw

T = TypeVar("T")

MANIFEST = "manifest.json"
LOCK = ".lock"
#: Manifest fields a resume must match (the rest, ``extent``, ``code``, ``created`` and
#: ``resumed``, describe the run without deciding its records: a run may grow, and a new code
#: version only warns).
COMPARED = ("kind", "seed", "throws", "config_sha256", "perception", "robot")
#: Job fields that do not change a job's result (the oracle's replay adds to a record).
_NOT_IN_DIGEST = ("replay",)


@dataclass(frozen=True)
class RunOptions:
    """How an experiment runs: the run's seed (episode seeds derive from it and the throw's
    index), the image source (None: the scenario's), parallel jobs (None: all cores; Ray: its
    cluster's CPUs when given an address), ``local`` (a process pool) or ``ray`` with an
    optional cluster address (``ray://host:10001`` or ``auto``; else a Ray instance of the
    run's own), a progress bar, and where the throws come from (`throws_source`, for the
    manifest; runs that draw their own throws, the envelope and the fault campaign, name
    theirs)."""

    seed: int = 0
    perception: str | None = None
    workers: int | None = None
    backend: str = "local"
    ray_address: str | None = None
    progress: bool = True
    source: dict | None = None

    @property
    def worker_count(self) -> int:
        """The parallel jobs: ``workers``, else the machine's cores."""
        return self.workers or os.cpu_count() or 1

    def check(self) -> None:
        """Refuse options no run can use, before anything runs or is written.

        Raises:
            ValueError: ``workers`` < 1.
            ConfigError: as `ballcatch.evaluation.backends.check_backend`.
        """
        if self.workers is not None and self.workers < 1:
            raise ValueError(f"workers: must be >= 1, got {self.workers}")
        check_backend(self.backend, self.ray_address)


def episode_seed(run_seed: int, index: int) -> int:
    """The episode seed of throw ``index``: independent of workers and order."""
    return int(np.random.SeedSequence([run_seed, index]).generate_state(1, np.uint64)[0])


# ---- the manifest -------------------------------------------------------------------------


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def config_sha256(config: dict) -> str:
    """The sha256 of a scenario's dict form (`config_to_dict`), keys sorted."""
    return _sha256(json.dumps(config, sort_keys=True).encode())


def throws_sha256(throws: list[Throw]) -> str:
    """The sha256 of the throws as `write_throws` writes them (a throws file it wrote has it)."""
    return _sha256("".join(json.dumps(t.to_dict()) + "\n" for t in throws).encode())


def throws_source(
    distribution=None, path: str | os.PathLike | None = None, name: str | None = None
) -> dict:
    """The ``throws`` entry of a manifest: a distribution (its name and parameters; the number
    drawn is not part of it, so a larger campaign of the same distribution resumes a smaller
    one) or a throws file (its sha256: another file, or the same file changed, is another
    run); neither: ``{"source": "list"}`` (the records' job digests alone check the throws)."""
    if distribution is not None:
        params = json.loads(json.dumps(distribution.to_dict()))
        return {"source": "distribution", "name": name or distribution.name, "params": params}
    if path is not None:
        return {"source": "file", "sha256": _sha256(Path(path).read_bytes())}
    return {"source": "list"}


def code_version() -> dict:
    """The package version and the git commit of its source checkout (``-dirty`` with
    uncommitted changes to tracked files; "unknown" when the package is not run from a git
    checkout of its own, e.g. installed from a wheel)."""
    try:
        version = metadata.version("ballcatch")
    except metadata.PackageNotFoundError:  # pragma: no cover - run from a source tree
        from ballcatch import __version__ as version
    commit = "unknown"
    root = Path(__file__).resolve().parents[3]  # src/ballcatch/evaluation/runner.py

    def git(*args: str) -> str:
        done = subprocess.run(["git", *args], cwd=root, capture_output=True, text=True,
                              timeout=5, check=True)  # fmt: skip
        return done.stdout.strip()

    try:
        own = (root / "pyproject.toml").is_file()
        if own and Path(git("rev-parse", "--show-toplevel")).resolve() == root:
            commit = git("rev-parse", "HEAD")
            if git("status", "--porcelain", "--untracked-files=no"):
                commit += "-dirty"
    except (OSError, subprocess.SubprocessError):
        pass
    return {"version": version, "git": commit}


def environment() -> dict:
    """What ran a result besides the code: the Python and the platform, the CPU (its model and
    the one numba compiles for), the BLAS libraries in use with their threads and kernels
    (threadpoolctl), and the version of every installed distribution (name -> version; a
    `make setup` environment holds requirements/lock.txt's). Results whose closed loops
    differ only here may still differ in their last bits (docs/reproduction.md)."""
    packages = {}
    for dist in metadata.distributions():
        name = dist.metadata["Name"]
        if name:
            packages[name.lower().replace("_", "-")] = dist.version
    try:
        from threadpoolctl import threadpool_info

        blas = [
            {k: info.get(k) for k in ("internal_api", "version", "num_threads", "architecture")}
            for info in threadpool_info()
            if info.get("user_api") == "blas"
        ]
    except ImportError:  # pragma: no cover - a runtime dependency
        blas = []
    try:
        import llvmlite.binding

        numba_cpu = os.environ.get("NUMBA_CPU_NAME") or llvmlite.binding.get_host_cpu_name()
    except (ImportError, AttributeError, RuntimeError):  # pragma: no cover
        numba_cpu = None
    return {
        "python": platform.python_version(),
        "platform": platform.platform(),
        "cpu": _cpu_model(),
        "numba_cpu": numba_cpu,
        "blas": blas,
        "packages": dict(sorted(packages.items())),
    }


def _cpu_model() -> str:
    """The CPU's model name (Linux's /proc/cpuinfo), else `platform.processor()`."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def make_manifest(
    kind: str,
    seed: int,
    cfg: ScenarioConfig,
    perception: str | None,
    throws: dict | None = None,
    **extent,
) -> dict:
    """A run directory's ``manifest.json`` (`COMPARED` fields, ``extent``: what the run covers
    now, e.g. the number of throws; ``code``; ``environment`` (`environment`); ``created``)."""
    return {
        "kind": kind,
        "seed": int(seed),
        "throws": throws or {"source": "list"},
        "config_sha256": config_sha256(config_to_dict(cfg)),
        "perception": perception or cfg.perception.source,
        "robot": cfg.robot.name,
        "extent": extent,
        "code": code_version(),
        "environment": environment(),
        "created": datetime.now(UTC).isoformat(timespec="seconds"),
    }


def check_manifest(out: Path, manifest: dict, results: Path) -> dict:
    """Write ``out/manifest.json`` for a new run; for a resumed one compare the `COMPARED`
    fields with the stored manifest and refuse a mismatch; a different code version is a
    warning line (the records' job digests still decide what is reused). Returns the manifest
    written (the first run's ``created``, a ``resumed`` entry per resume).

    Raises:
        ConfigError: (``--out``) naming the directory and the first field that differs, or a
            manifest that cannot be read.
    """
    path = out / MANIFEST
    if not path.exists():
        if results.is_file() and results.stat().st_size:
            # an older version's directory: its records' job digests decide; the manifest is
            # written by `run_directory` once the run went through (not for a refused one)
            warn(f"{out}: results without a {MANIFEST} (an older version); one is written "
                 "when this run ends")  # fmt: skip
        else:
            write_json(path, manifest)
        return manifest
    try:
        old = json.loads(path.read_text())
        if not isinstance(old, dict):
            raise ValueError("not a JSON object")
    except (OSError, UnicodeDecodeError, ValueError) as error:
        raise ConfigError("--out", f"{path}: unreadable manifest ({error}); use another --out "
                          "directory") from None  # fmt: skip
    for field in COMPARED:
        if old.get(field) != manifest[field]:
            raise ConfigError(
                "--out", f"{out} holds another run ({MANIFEST}: {field} {_short(old.get(field))} "
                f"there, {_short(manifest[field])} now); resume with the same arguments, or use "
                "another --out directory",
            )  # fmt: skip
    if old.get("code") != manifest["code"]:
        warn(f"{out}: resumed with another code version ({_short(old.get('code'))} there, "
             f"{_short(manifest['code'])} now)")  # fmt: skip
    before = old.get("environment")  # (none in a manifest of an older version)
    if before is not None and before.get("packages") != manifest["environment"]["packages"]:
        warn(f"{out}: resumed with other package versions than the run began with "
             f"({MANIFEST} keeps both)")  # fmt: skip
    resumed = [*old.get("resumed", []), {
        "at": datetime.now(UTC).isoformat(timespec="seconds"), "code": manifest["code"],
        "environment": manifest["environment"], "extent": manifest["extent"],
    }]  # fmt: skip
    new = {
        **manifest,
        "created": old.get("created", manifest["created"]),
        "environment": old.get("environment", manifest["environment"]),
        "resumed": resumed,
    }
    write_json(path, new)
    return new


def _short(value) -> str:
    text = json.dumps(value, sort_keys=True)
    return text if len(text) <= 80 else text[:77] + "..."


# ---- the lock and the directory -----------------------------------------------------------


class _Lock:
    """An exclusive ``flock`` on ``DIR/.lock`` (released when closed, or by the OS when the
    process dies)."""

    def __init__(self, out: Path) -> None:
        self.path = out / LOCK
        self.file = open(self.path, "a+")  # held for the run, closed by release
        try:
            import fcntl
        except ImportError:  # pragma: no cover - not POSIX: no lock
            return
        try:
            fcntl.flock(self.file.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            self.file.seek(0)
            holder = self.file.read().strip() or "?"
            self.file.close()
            raise ConfigError(
                "--out", f"{out}: another run holds its lock ({self.path}, process {holder}); "
                "wait for it to finish or use another --out directory",
            ) from None  # fmt: skip
        self.file.seek(0)
        self.file.truncate()
        self.file.write(f"{os.getpid()}\n")
        self.file.flush()

    def release(self) -> None:
        self.file.close()


@contextlib.contextmanager
def run_directory(out: Path, manifest: dict, results: Path) -> Iterator[dict]:
    """Hold ``out``'s lock for the run (a second run on the directory is refused at once) and
    check or write its manifest (`check_manifest`); yields the manifest."""
    if out.exists() and not out.is_dir():
        raise ConfigError("--out", f"{out}: is a file, not a directory")
    out.mkdir(parents=True, exist_ok=True)
    lock = _Lock(out)
    try:
        manifest = check_manifest(out, manifest, results)
        yield manifest
        if not (out / MANIFEST).exists():
            write_json(out / MANIFEST, manifest)
    finally:
        lock.release()


# ---- resume -------------------------------------------------------------------------------


def job_digest(job) -> str:
    """A short hash of everything a job's record depends on (throw, scenario, seed,
    perception, ...: the job's fields but `_NOT_IN_DIGEST`), stored in its record as ``job``."""
    fields = {k: v for k, v in dataclasses.asdict(job).items() if k not in _NOT_IN_DIGEST}
    return hashlib.sha256(json.dumps(fields, sort_keys=True).encode()).hexdigest()[:16]


def check_resume(path: Path, done: dict, jobs: list, key: str) -> None:
    """Refuse to resume from records of another run: every record kept in ``done`` whose key
    is a job's must carry that job's digest (`job_digest`).

    Raises:
        ConfigError: naming the file and the first mismatching record.
    """
    for job in jobs:
        record = done.get(getattr(job, key))
        if record is None:
            continue
        if record.get("job") != job_digest(job):
            why = (
                "was written for another run (its throw, scenario, seed or perception differ)"
                if "job" in record
                else "carries no job digest (written by an older version)"
            )
            raise ConfigError(
                "--out", f"{path}: record {getattr(job, key)!r} {why}; resume with the same "
                "arguments, or use another --out directory",
            )  # fmt: skip


def pending(every: list, done: dict, key: str) -> tuple[list, dict]:
    """The jobs to run: those without a record, and those whose record is the error of a
    first attempt (an episode that crashed is retried once on resume; a ``sim_error``
    outcome is a result, not retried); with the attempt number of each retry by key."""
    jobs, attempts = [], {}
    for job in every:
        record = done.get(getattr(job, key))
        if record is None:
            jobs.append(job)
        elif "error" in record and record.get("attempt", 1) < 2:
            jobs.append(job)
            attempts[getattr(job, key)] = record.get("attempt", 1) + 1
    return jobs, attempts


# ---- running ------------------------------------------------------------------------------


def stream_records(
    path: Path,
    fn: Callable[[Any], dict],
    jobs: list,
    done: dict,
    key: str,
    options: RunOptions,
    total: int | None = None,
    desc: str = "",
    postfix: Callable[[dict], dict] | None = None,
    attempts: dict | None = None,
) -> dict:
    """Run ``fn`` on the jobs (`run_parallel`, as ``options`` say) and append each record to
    the JSON Lines file ``path`` as it finishes (flushed, so an interrupted run keeps what it
    did); ``done`` (by the records' ``key``) gets them too and is returned. A tqdm bar (with
    ``options.progress``) counts them from ``len(done)`` to ``total`` and shows
    ``postfix(done)`` (a dict) beside. Each record gets its job's digest (``job``) and its
    ``attempt`` (``attempts`` by key, else 1: `pending`); when retries replaced records the
    file is rewritten at the end with one record per key (atomically)."""
    bar = None
    if options.progress and jobs:
        from tqdm import tqdm

        bar = tqdm(total=total or len(done) + len(jobs), initial=len(done), desc=desc)
    digests = {getattr(job, key): job_digest(job) for job in jobs}
    attempts = attempts or {}
    cut_torn_line(path)
    records = run_parallel(fn, jobs, options.worker_count, options.backend, options.ray_address)
    with path.open("a") as sink:
        for record in records:
            record["job"] = digests[record[key]]
            record["attempt"] = attempts.get(record[key], 1)
            sink.write(json.dumps(record) + "\n")
            sink.flush()
            done[record[key]] = record
            if bar is not None:
                bar.update(1)
                if postfix is not None:
                    bar.set_postfix(postfix(done))
    if bar is not None:
        bar.close()
    if attempts:
        write_atomic(path, "".join(json.dumps(r) + "\n" for r in done.values()))
    return done


@dataclass(frozen=True)
class Experiment:
    """What `run_experiment` needs to know of an experiment.

    Attributes:
        records: the records file's name in the run directory.
        key: the job field (and record field) naming a job: ``index`` or ``key``.
        kind: the key's type (``int`` or ``str``).
        schema: what a record holds (`ballcatch.evaluation.records`), checked on read.
        run_job: turns one job into its record (a picklable top-level function).
        desc: the progress bar's label.
        postfix: what the progress bar shows beside the count, from the records so far.
    """

    records: str
    key: str
    kind: type
    schema: RecordSchema
    run_job: Callable[[Any], dict]
    desc: str
    postfix: Callable[[dict], dict] | None = None


def run_experiment(
    out: Path,
    experiment: Experiment,
    manifest: dict,
    options: RunOptions,
    jobs: Callable[[], list],
    finish: Callable[[dict, list], T],
    select: Callable[[list, dict], tuple[list, dict]] | None = None,
) -> T:
    """Run an experiment's jobs into the run directory ``out`` (module docstring) and return
    what ``finish(done, every)`` makes of the records (by key, in file order) and every job,
    with the directory still locked.

    Args:
        manifest: the run's manifest (`make_manifest`).
        options: seed, perception, workers, backend, ... (`RunOptions`), checked first.
        jobs: every job of the run (called with the directory held).
        select: the jobs to run and their attempts, from every job and the records read back
            (default `pending`; it may drop records from ``done`` to run their jobs again).

    Raises:
        ValueError: ``workers`` < 1.
        ConfigError: (``--out``) another run's directory, one whose lock is held, a bad record;
            (``--backend``, ``--ray-address``) as `ballcatch.evaluation.backends.check_backend`.
    """
    options.check()
    path = out / experiment.records
    key = experiment.key
    with run_directory(out, manifest, path):
        done = completed(path, key, experiment.kind, experiment.schema)
        every = jobs()
        check_resume(path, done, every, key)
        todo, attempts = (select or (lambda e, d: pending(e, d, key)))(every, done)
        stream_records(path, experiment.run_job, todo, done, key, options, len(every),
                       experiment.desc, experiment.postfix, attempts)  # fmt: skip
        return finish(done, every)


def in_job_order(done: dict, every: list, key: str) -> list[dict]:
    """The records of the jobs in ``every`` that have one, in job order."""
    return [done[getattr(job, key)] for job in every if getattr(job, key) in done]
