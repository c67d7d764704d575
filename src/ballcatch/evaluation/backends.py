"""Where a run's jobs execute: a local process pool or Ray, records yielded as they finish.

``local`` runs the jobs on a pool of worker processes that die with their parent (one worker:
in this process); ``ray`` on a Ray instance of the run's own, or on a cluster at a given
address (probed first: an address nothing answers at fails in seconds, not minutes).
"""

from __future__ import annotations

import os
import socket
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed

from ballcatch.config import ConfigError
from ballcatch.workers import init_worker

BACKENDS = ("local", "ray")
#: How long a ``--ray-address`` may take to answer, s.
RAY_CONNECT_TIMEOUT = 10.0
#: The client's opening of an HTTP/2 connection and an empty SETTINGS frame: a gRPC server
#: (Ray's GCS and its client server are) answers with a SETTINGS frame of its own.
_H2_HELLO = b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n" + b"\x00\x00\x00\x04\x00\x00\x00\x00\x00"


def run_parallel(
    fn: Callable, jobs: list, workers: int, backend: str = "local", address: str | None = None
) -> Iterator[dict]:
    """Run ``fn`` (a picklable top-level function) on every job on a process pool of
    ``workers`` or on Ray, yielding the records in the order they finish."""
    if backend == "local":
        return _run_local(fn, jobs, min(workers, max(1, len(jobs))))
    return _run_ray(fn, jobs, workers, address)


def _run_local(fn: Callable, jobs: list, workers: int) -> Iterator[dict]:
    if workers == 1:
        for job in jobs:
            yield fn(job)
        return
    with ProcessPoolExecutor(workers, initializer=init_worker, initargs=(os.getpid(),)) as pool:
        futures = [pool.submit(fn, job) for job in jobs]
        for future in as_completed(futures):
            yield future.result()


def _import_ray():
    try:
        import ray
    except ImportError:
        raise ConfigError(
            "--backend", "ray: the ray package is not installed; install the extra with "
            "pip install 'ballcatch[ray]', or use --backend local",
        ) from None  # fmt: skip
    return ray


def _probe(address: str, timeout: float | None = None) -> None:
    """Refuse a Ray address where nothing answers within ``timeout``, or something that is
    not a gRPC server (no HTTP/2 SETTINGS frame back), before `ray.init`, which retries such
    an address for minutes in native code that no timeout or signal interrupts. ``auto`` and
    addresses without a port are left to Ray, and so is the handshake when Ray uses TLS
    (``RAY_USE_TLS``)."""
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
    if backend not in BACKENDS:
        raise ConfigError("--backend", f"expected one of {', '.join(BACKENDS)}, got {backend!r}")
    if backend == "ray":
        ray = _import_ray()
        if address and not ray.is_initialized():
            _probe(address)


def _run_ray(fn: Callable, jobs: list, workers: int | None, address: str | None) -> Iterator[dict]:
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
        remote = ray.remote(fn)
        pending = [remote.remote(job) for job in jobs]
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            yield ray.get(ready[0])
    finally:
        if started:
            ray.shutdown()
