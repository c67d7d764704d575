"""Process-pool workers that end with the process that started them (a killed campaign or
table build leaves no orphans) and run their linear algebra on one thread: pass `init_worker`
as the pool's initializer, ``ProcessPoolExecutor(n, initializer=init_worker,
initargs=(os.getpid(),))``."""

from __future__ import annotations

import os


def die_with_parent(parent: int) -> None:
    """A pool worker's initializer: the worker ends when its parent does (a killed campaign
    leaves no orphans). On Linux the kernel sends it SIGKILL when the parent dies
    (``prctl(PR_SET_PDEATHSIG)``); everywhere, a daemon thread also checks once a second that
    the parent is still the one that started it."""
    import signal
    import threading
    import time

    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)  # PR_SET_PDEATHSIG = 1
    except (OSError, AttributeError):  # pragma: no cover - not Linux
        pass
    if os.getppid() != parent:  # died before prctl took effect
        os._exit(1)

    def watch() -> None:
        while True:
            time.sleep(1.0)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, name="die-with-parent", daemon=True).start()


def init_worker(parent: int) -> None:
    """A pool worker's initializer: `die_with_parent`, and BLAS on one thread.

    The pool already gives every core a worker; BLAS threads on top of that only compete for
    the same cores, and the matrices of an episode (3x3 to 12x12) are far too small to gain
    from threads: a 6-state Riccati solve takes about 3 ms of CPU on two OpenBLAS threads
    against 0.4 ms on one (benchmarks/episode.py measures an episode's start-up). The results
    do not depend on the thread count (docs/reproduction.md, condition (c))."""
    from threadpoolctl import threadpool_limits

    die_with_parent(parent)
    threadpool_limits(limits=1, user_api="blas")
