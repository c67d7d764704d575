"""Helpers shared by the benchmark scripts (run as scripts: ``python benchmarks/NAME.py``)."""

from __future__ import annotations

import json
import statistics
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any


def per_call_us(fn: Callable[[], Any], calls: int, repeats: int) -> tuple[float, float]:
    """Median and best time of one call of ``fn``, microseconds, over ``repeats`` blocks of
    ``calls`` calls."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(calls):
            fn()
        times.append((time.perf_counter() - start) / calls * 1e6)
    return statistics.median(times), min(times)


def write_report(report: dict, path: Path) -> None:
    """Write the figures as JSON and say where."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(report, indent=2) + "\n")
    print(f"wrote {path}")
