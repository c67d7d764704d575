"""Monte Carlo campaigns: many seeded episodes on a process pool or on Ray, streamed to disk.

Throw ``i`` of a campaign runs with the episode seed ``SeedSequence([seed, i])`` (as an integer),
so its result depends on the throw, the scenario and the campaign seed only: not on the backend,
the number of workers or the order in which episodes finish. Results go to
``DIR/results.jsonl`` as they finish, one line per throw,
``{"index": i, "throw": {...}, "result": {...}}`` (or ``"error": traceback`` for an episode that
crashed), so that an interrupted campaign resumes where it stopped: indices already in the file
are not run again. ``DIR/summary.json`` is written from the whole file at the end
(`ballcatch.evaluation.summary`), and the HTML report.

The wall-clock plan latencies (``plan_latency_ms``, ``plan_latency_max_ms``,
``plan_latencies_ms``) and the count of plans later than their budget (``late_plans``) are the
only fields of a result that depend on the machine (with ``[planning] timing = "measured"``
the whole episode does).
"""

from __future__ import annotations

import contextlib
import json
import os
import traceback
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ballcatch.atomic import write_json
from ballcatch.config import ScenarioConfig, config_from_dict, config_to_dict
from ballcatch.sim.throws import Throw, throw_from_dict
from ballcatch.workers import die_with_parent

BACKENDS = ("local", "ray")
MACHINE_FIELDS = ("plan_latency_ms", "plan_latency_max_ms", "plan_latencies_ms", "late_plans")


def episode_seed(campaign_seed: int, index: int) -> int:
    """The episode seed of throw ``index``: independent of workers and order."""
    return int(np.random.SeedSequence([campaign_seed, index]).generate_state(1, np.uint64)[0])


@dataclass(frozen=True)
class Job:
    """One episode to run: the throw's index and JSON form, the scenario's dict form, the
    episode seed and the image source."""

    index: int
    throw: dict
    config: dict
    seed: int
    perception: str | None


_TABLE = None  # the look-up table, loaded once per worker process
_TABLE_ROBOT = None  # the robot it was built for


def run_job(job: Job) -> dict:
    """Run one episode; a crash becomes an error record with its traceback."""
    global _TABLE, _TABLE_ROBOT
    os.environ.setdefault("MUJOCO_GL", "egl")
    record = {"index": job.index, "throw": job.throw}
    try:
        from ballcatch.planning.lut import GridSpec, load_or_build
        from ballcatch.robot import robot_from_config
        from ballcatch.sim.episode import run_episode

        cfg = config_from_dict(job.config)
        grid = GridSpec.from_config(cfg)  # a sweep may change the catch region per job
        if _TABLE is None or (_TABLE.grid, _TABLE_ROBOT) != (grid, cfg.robot.name):
            _TABLE = load_or_build(robot_from_config(cfg.robot), grid, progress=False)
            _TABLE_ROBOT = cfg.robot.name
        throw = throw_from_dict(job.throw, f"throw {job.index}")
        episode = run_episode(cfg, throw, seed=job.seed, perception=job.perception, table=_TABLE)
        record["result"] = episode.result.to_dict()
    except Exception:
        record["error"] = traceback.format_exc()
    return record


def episode_fields(job: Job) -> tuple[dict, dict]:
    """Run one episode (`run_job`) for an experiment's record: the fields every experiment
    keeps (``outcome``, ``reason``, ``strategy``, or ``error`` with the traceback) and the
    whole result (empty on an error)."""
    from ballcatch.evaluation.summary import failure_reason

    record = run_job(job)
    if "error" in record:
        return {"error": record["error"]}, {}
    r = record["result"]
    reason = "" if r["outcome"] == "caught" else failure_reason(r)
    return {"outcome": r["outcome"], "reason": reason, "strategy": r["strategy"]}, r


def stream_records(
    path: Path,
    fn,
    jobs: list,
    done: dict,
    key: str,
    workers: int,
    backend: str = "local",
    address: str | None = None,
    progress: bool = True,
    total: int | None = None,
    desc: str = "",
    postfix=None,
    attempts: dict | None = None,
) -> dict:
    """Run ``fn`` on the jobs (`run_parallel`) and append each record to the JSON Lines file
    ``path`` as it finishes (flushed, so an interrupted run keeps what it did); ``done`` (by the
    records' ``key``) gets them too and is returned. A tqdm bar counts them from ``len(done)``
    to ``total`` and shows ``postfix(done)`` (a dict) beside. Each record gets its job's digest
    (``job``) and its ``attempt`` (``attempts`` by key, else 1: `pending`); when retries
    replaced records the file is rewritten at the end with one record per key (atomically)."""
    bar = None
    if progress and jobs:
        from tqdm import tqdm

        bar = tqdm(total=total or len(done) + len(jobs), initial=len(done), desc=desc)
    digests = {_job_key(job, key): job_digest(job) for job in jobs}
    attempts = attempts or {}
    cut_torn_line(path)
    with path.open("a") as sink:
        for record in run_parallel(fn, jobs, workers, backend, address):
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
        from ballcatch.atomic import write_atomic

        write_atomic(path, "".join(json.dumps(r) + "\n" for r in done.values()))
    return done


#: Job fields that do not change a job's result (the oracle's replay adds to a record).
_NOT_IN_DIGEST = ("replay",)


def _job_key(job, key: str):
    return getattr(job, key)


def job_digest(job) -> str:
    """A short hash of everything a job's record depends on (throw, scenario, seed,
    perception, ...: the job's fields but `_NOT_IN_DIGEST`), stored in its record as ``job``."""
    import dataclasses
    import hashlib

    fields = {k: v for k, v in dataclasses.asdict(job).items() if k not in _NOT_IN_DIGEST}
    return hashlib.sha256(json.dumps(fields, sort_keys=True).encode()).hexdigest()[:16]


def check_resume(path: Path, done: dict, jobs: list, key: str) -> None:
    """Refuse to resume from records of another run: every record kept in ``done`` whose key
    is a job's must carry that job's digest (`job_digest`).

    Raises:
        ConfigError: naming the file and the first mismatching record.
    """
    from ballcatch.config import ConfigError

    for job in jobs:
        record = done.get(_job_key(job, key))
        if record is None:
            continue
        if record.get("job") != job_digest(job):
            why = (
                "was written for another run (its throw, scenario, seed or perception differ)"
                if "job" in record
                else "carries no job digest (written by an older version)"
            )
            raise ConfigError(
                "--out", f"{path}: record {_job_key(job, key)!r} {why}; resume with the same "
                "arguments, or use another --out directory",
            )  # fmt: skip


# ---- the run directory: manifest, lock, records validated on read ------------------------

MANIFEST = "manifest.json"
LOCK = ".lock"
#: Manifest fields a resume must match (the rest, ``extent``, ``code``, ``created`` and
#: ``resumed``, describe the run without deciding its records: a run may grow, and a new code
#: version only warns).
COMPARED = ("kind", "seed", "throws", "config_sha256", "perception", "robot")


def _sha256(data: bytes) -> str:
    import hashlib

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
    import subprocess
    from importlib import metadata

    try:
        version = metadata.version("ballcatch")
    except metadata.PackageNotFoundError:  # pragma: no cover - run from a source tree
        from ballcatch import __version__ as version
    commit = "unknown"
    root = Path(__file__).resolve().parents[3]  # src/ballcatch/evaluation/campaign.py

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
    import platform
    from importlib import metadata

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
    import platform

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
    from datetime import UTC, datetime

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


def _warn(message: str) -> None:
    import sys

    print(f"ballcatch: warning: {message}", file=sys.stderr)


def check_manifest(out: Path, manifest: dict, results: Path) -> dict:
    """Write ``out/manifest.json`` for a new run; for a resumed one compare the `COMPARED`
    fields with the stored manifest and refuse a mismatch; a different code version is a
    warning line (the records' job digests still decide what is reused). Returns the manifest
    written (the first run's ``created``, a ``resumed`` entry per resume).

    Raises:
        ConfigError: (``--out``) naming the directory and the first field that differs, or a
            manifest that cannot be read.
    """
    from datetime import UTC, datetime

    from ballcatch.atomic import write_json
    from ballcatch.config import ConfigError

    path = out / MANIFEST
    if not path.exists():
        if results.is_file() and results.stat().st_size:
            # an older version's directory: its records' job digests decide; the manifest is
            # written by `run_directory` once the run went through (not for a refused one)
            _warn(f"{out}: results without a {MANIFEST} (an older version); one is written "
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
        _warn(f"{out}: resumed with another code version ({_short(old.get('code'))} there, "
              f"{_short(manifest['code'])} now)")  # fmt: skip
    before = old.get("environment")  # (none in a manifest of an older version)
    if before is not None and before.get("packages") != manifest["environment"]["packages"]:
        _warn(f"{out}: resumed with other package versions than the run began with "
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


class _Lock:
    """An exclusive ``flock`` on ``DIR/.lock`` (released when closed, or by the OS when the
    process dies)."""

    def __init__(self, out: Path) -> None:
        from ballcatch.config import ConfigError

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
    from ballcatch.atomic import write_json
    from ballcatch.config import ConfigError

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


@dataclass(frozen=True)
class RecordSchema:
    """What a record of a results file must hold: ``fields`` always, ``payload`` unless it is
    an error record (``"error": traceback``); by name, the type (a tuple: any of them)."""

    fields: dict
    payload: dict

    def problem(self, record) -> str | None:
        """Why ``record`` is not a valid one (None if it is)."""
        if not isinstance(record, dict):
            return f"expected a JSON object, got {type(record).__name__}"
        wanted = dict(self.fields)
        if "error" in record:
            wanted["error"] = str
        else:
            wanted.update(self.payload)
        if "job" in record:
            wanted["job"] = str
        for name, kind in wanted.items():
            if name not in record:
                return f"missing {name!r}"
            value = record[name]
            kinds = kind if isinstance(kind, tuple) else (kind,)
            if (isinstance(value, bool) and bool not in kinds) or not isinstance(value, kinds):
                names = " or ".join(k.__name__ for k in kinds)
                return f"{name!r}: expected {names}, got {value!r:.40}"
        return None


#: Campaign records (`run_job`).
CAMPAIGN_RECORD = RecordSchema({"index": int, "throw": dict}, {"result": dict})


def cut_torn_line(path: Path) -> None:
    """Cut a JSON Lines file back to its last newline (an interrupted write leaves a torn last
    line; appending to it would merge the next record into it)."""
    if not path.is_file():
        return
    data = path.read_bytes()
    if data and not data.endswith(b"\n"):
        with path.open("r+b") as f:
            f.truncate(data.rfind(b"\n") + 1)


def completed(
    path: Path, key: str = "index", kind: type = int, schema: RecordSchema | None = None
) -> dict:
    """The records already in a JSON Lines results file, by ``kind(record[key])``; a later
    record of a key (a retry) replaces an earlier one. Every line is validated (``schema``,
    default: the key alone): a torn or unreadable last line (an interrupted write) is cut off
    the file with a warning; a bad line before it is an error.

    Raises:
        ConfigError: ``FILE:LINE: not a valid record (why)``.
    """
    from ballcatch.config import ConfigError

    done: dict = {}
    if not path.is_file():
        return done
    schema = schema or RecordSchema({key: kind}, {})
    data = path.read_bytes()
    lines = data.split(b"\n")
    keep = 0  # bytes of whole valid lines
    for number, raw in enumerate(lines, 1):
        last = number == len(lines) or (number == len(lines) - 1 and lines[-1] == b"")
        if not raw.strip():
            keep += len(raw) + 1
            continue
        try:
            record = json.loads(raw.decode())
            why = schema.problem(record)
            value = None if why else kind(record[key])
        except (UnicodeDecodeError, json.JSONDecodeError, TypeError, ValueError) as error:
            why = f"not JSON ({error})" if not isinstance(error, TypeError) else str(error)
        if why is None and number == len(lines):
            why = "no newline at its end"  # torn: the write stopped within the line
        if why is not None:
            if last:
                _warn(f"{path}:{number}: torn or unreadable last line cut ({why})")
                with path.open("r+b") as f:
                    f.truncate(keep)
                break
            raise ConfigError(
                f"{path}:{number}", f"not a valid record ({why}); remove the line to run it "
                "again, or use another --out directory",
            )  # fmt: skip
        done[value] = record
        keep += len(raw) + 1
    return done


def pending(every: list, done: dict, key: str) -> tuple[list, dict]:
    """The jobs to run: those without a record, and those whose record is the error of a
    first attempt (an episode that crashed is retried once on resume; a ``sim_error``
    outcome is a result, not retried); with the attempt number of each retry by key."""
    jobs, attempts = [], {}
    for job in every:
        record = done.get(_job_key(job, key))
        if record is None:
            jobs.append(job)
        elif "error" in record and record.get("attempt", 1) < 2:
            jobs.append(job)
            attempts[_job_key(job, key)] = record.get("attempt", 1) + 1
    return jobs, attempts


def _run_local(jobs: list, workers: int, fn=None) -> Iterator[dict]:
    fn = fn or run_job
    if workers == 1:
        for job in jobs:
            yield fn(job)
        return
    from concurrent.futures import ProcessPoolExecutor, as_completed

    with ProcessPoolExecutor(workers, initializer=die_with_parent, initargs=(os.getpid(),)) as pool:
        futures = [pool.submit(fn, job) for job in jobs]
        for future in as_completed(futures):
            yield future.result()


def run_parallel(
    fn, jobs: list, workers: int, backend: str = "local", address: str | None = None
) -> Iterator[dict]:
    """Run ``fn`` (a picklable top-level function) on every job on a process pool or Ray,
    yielding the records in the order they finish."""
    if backend == "local":
        return _run_local(jobs, min(workers, max(1, len(jobs))), fn)
    return _run_ray(jobs, workers, address, fn)


#: How long a ``--ray-address`` may take to answer, s.
RAY_CONNECT_TIMEOUT = 10.0


def _import_ray():
    from ballcatch.config import ConfigError

    try:
        import ray
    except ImportError:
        raise ConfigError(
            "--backend", "ray: the ray package is not installed; install the extra with "
            "pip install 'ballcatch[ray]', or use --backend local",
        ) from None  # fmt: skip
    return ray


#: The client's opening of an HTTP/2 connection and an empty SETTINGS frame: a gRPC server
#: (Ray's GCS and its client server are) answers with a SETTINGS frame of its own.
_H2_HELLO = b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n" + b"\x00\x00\x00\x04\x00\x00\x00\x00\x00"


def _probe(address: str, timeout: float | None = None) -> None:
    """Refuse a Ray address where nothing answers within ``timeout``, or something that is
    not a gRPC server (no HTTP/2 SETTINGS frame back), before `ray.init`, which retries such
    an address for minutes in native code that no timeout or signal interrupts. ``auto`` and
    addresses without a port are left to Ray, and so is the handshake when Ray uses TLS
    (``RAY_USE_TLS``)."""
    import socket

    from ballcatch.config import ConfigError

    timeout = RAY_CONNECT_TIMEOUT if timeout is None else timeout
    hostport = address.split("://", 1)[-1].rstrip("/")
    host, sep, port = hostport.rpartition(":")
    if not sep or not port.isdigit():
        return
    tls = os.environ.get("RAY_USE_TLS", "0").lower() in ("1", "true")
    try:
        with socket.create_connection((host.strip("[]") or "127.0.0.1", int(port)), timeout) as c:
            if tls:
                return
            c.settimeout(timeout)
            c.sendall(_H2_HELLO)
            head = b""
            while len(head) < 9:
                chunk = c.recv(9 - len(head))
                if not chunk:
                    break
                head += chunk
    except OSError as error:
        raise ConfigError(
            "--ray-address", f"{address}: no Ray cluster answers there ({error or 'timed out'})"
        ) from None
    if len(head) < 9 or head[3] != 0x04:
        raise ConfigError("--ray-address", f"{address}: what answers there is not a Ray "
                          "cluster (no gRPC handshake)")  # fmt: skip


def check_backend(backend: str, address: str | None = None) -> None:
    """Refuse an unknown backend, the ray backend without ray installed, or a Ray address
    nothing answers at, before anything runs or is written.

    Raises:
        ConfigError: one line naming ``--backend`` or ``--ray-address``.
    """
    from ballcatch.config import ConfigError

    if backend not in BACKENDS:
        raise ConfigError("--backend", f"expected one of {', '.join(BACKENDS)}, got {backend!r}")
    if backend == "ray":
        ray = _import_ray()
        if address and not ray.is_initialized():
            _probe(address)


def _run_ray(jobs: list, workers: int | None, address: str | None, fn=None) -> Iterator[dict]:
    from ballcatch.config import ConfigError

    ray = _import_ray()
    started = False
    if not ray.is_initialized():
        if address:
            _probe(address)
        # without an address a Ray instance of its own, never a cluster that `ray start`
        # happens to run on this machine (which a bare `ray.init()` would join)
        kwargs = {"address": address} if address else {"address": "local", "num_cpus": workers}
        try:
            ray.init(include_dashboard=False, log_to_driver=False, **kwargs)
        except (ConnectionError, TimeoutError, RuntimeError, ValueError) as error:
            where = f"{address}: " if address else ""
            raise ConfigError("--ray-address" if address else "--backend",
                              f"{where}Ray did not start ({error})") from None  # fmt: skip
        started = True
    try:
        remote = ray.remote(fn or run_job)
        pending = [remote.remote(job) for job in jobs]
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            yield ray.get(ready[0])
    finally:
        if started:
            ray.shutdown()


def run_campaign(
    throws: list[Throw],
    out: Path,
    cfg: ScenarioConfig | None = None,
    seed: int = 0,
    perception: str | None = None,
    workers: int | None = None,
    backend: str = "local",
    ray_address: str | None = None,
    progress: bool = True,
    report: bool = True,
    envelope: dict | None = None,
    source: dict | None = None,
) -> dict:
    """Run every throw not yet in ``out/results.jsonl``, append the results as they finish,
    then write ``out/summary.json`` and ``out/report.html``; returns the summary.

    The directory is locked for the run (a second run on it is refused) and holds a
    ``manifest.json`` a resume must match (`check_manifest`); errored episodes of an earlier
    run are retried once (`pending`).

    Args:
        throws: the campaign's throws, in index order.
        out: the campaign directory (created).
        cfg: the scenario (default: the built-in one).
        seed: the campaign seed (episode seeds derive from it and the index).
        perception: image source for every episode (default: the scenario's).
        workers: parallel episodes (default: all cores; Ray: its cluster's CPUs when given an
            address).
        backend: ``local`` (a process pool) or ``ray``.
        ray_address: an existing Ray cluster (``ray://host:10001`` or ``auto``); else a local
            Ray instance is started for the campaign.
        progress: show a progress bar with the running catch rate.
        report: write the HTML report (`ballcatch.evaluation.report`; it runs one episode
            again for its example figures).
        envelope: an ``envelope.json`` summary the report shows beside the campaign.
        source: where the throws come from, for the manifest (`throws_source`).
    """
    if workers is not None and workers < 1:
        raise ValueError(f"workers: must be >= 1, got {workers}")
    check_backend(backend, ray_address)
    cfg = cfg or ScenarioConfig()
    results_path = out / "results.jsonl"
    manifest = make_manifest("campaign", seed, cfg, perception, source, n_throws=len(throws),
                             throws_sha256=throws_sha256(throws))  # fmt: skip
    with run_directory(out, manifest, results_path):
        return _run_campaign(throws, out, cfg, seed, perception, workers, backend, ray_address,
                             progress, report, envelope)  # fmt: skip


def _run_campaign(throws, out, cfg, seed, perception, workers, backend, ray_address, progress,
                  report, envelope) -> dict:  # fmt: skip
    from ballcatch.evaluation.summary import summarize

    results_path = out / "results.jsonl"
    done = completed(results_path, schema=CAMPAIGN_RECORD)
    config = config_to_dict(cfg)
    every = [
        Job(i, throw.to_dict(), config, episode_seed(seed, i), perception)
        for i, throw in enumerate(throws)
    ]
    check_resume(results_path, done, every, "index")
    jobs, attempts = pending(every, done, "index")
    workers = workers or os.cpu_count() or 1

    def catch_rate(done: dict) -> dict:
        caught = sum(r.get("result", {}).get("outcome") == "caught" for r in done.values())
        return {"catch_rate": f"{caught / max(1, len(done)):.1%}"}

    stream_records(results_path, run_job, jobs, done, "index", workers, backend, ray_address,
                   progress, len(throws), "campaign", catch_rate, attempts)  # fmt: skip
    records = [done[i] for i in sorted(done) if i < len(throws)]
    summary = summarize(records)
    summary["campaign"] = {
        "seed": seed,
        "perception": perception or cfg.perception.source,
        "backend": backend,
        "workers": workers,
    }
    write_json(out / "summary.json", summary)
    if report:
        from ballcatch.evaluation.report import write_report
        from ballcatch.planning.lut import GridSpec, load_or_build
        from ballcatch.robot import robot_from_config

        grid = GridSpec.from_config(cfg)
        table = (
            _TABLE
            if _TABLE is not None and (_TABLE.grid, _TABLE_ROBOT) == (grid, cfg.robot.name)
            else load_or_build(robot_from_config(cfg.robot), grid, progress=False)
        )
        write_report(out, summary, records, cfg, table, envelope)
    return summary
