"""Process-pool workers that end with the process that started them (a killed campaign or
table build leaves no orphans): pass `die_with_parent` as the pool's initializer,
``ProcessPoolExecutor(n, initializer=die_with_parent, initargs=(os.getpid(),))``."""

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
