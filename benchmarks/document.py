"""Write the figures of the last benchmark run into docs/benchmarks.md.

Reads every ``out/bench/NAME.json`` that the benchmark scripts of ``make bench`` wrote and
replaces the part of docs/benchmarks.md between the markers ``<!-- generated: start -->`` and
``<!-- generated: end -->`` (appended if absent) with one table per benchmark: each figure
(nested keys joined with " / "), its value, and the command that measured it. The prose around
the markers is written by hand and reads these figures.
"""

from __future__ import annotations

import datetime
import json
import platform
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BENCH = ROOT / "out" / "bench"
DOC = ROOT / "docs" / "benchmarks.md"
START, END = "<!-- generated: start -->", "<!-- generated: end -->"
ORDER = (
    "benchmarks",
    "accuracy",
    "perception",
    "estimation",
    "planning",
    "oracle",
    "ablation",
    "catching",
    "envelope",
    "campaign",
)
SCRIPT = {"benchmarks": "run.py"}


def _flatten(value, prefix: str = "") -> list[tuple[str, str]]:
    if isinstance(value, dict):
        rows = []
        for key, item in value.items():
            rows += _flatten(item, f"{prefix} / {key}" if prefix else str(key))
        return rows
    if isinstance(value, list) and value and all(isinstance(x, int | float) for x in value):
        return [(prefix, ", ".join(_number(x) for x in value))]
    if isinstance(value, list):
        rows = []
        for i, item in enumerate(value):
            rows += _flatten(item, f"{prefix} [{i}]")
        return rows
    return [(prefix, _number(value) if isinstance(value, int | float) else str(value))]


def _number(x) -> str:
    if isinstance(x, bool) or isinstance(x, int):
        return str(x)
    return f"{x:.4g}"


def generated(bench: Path = BENCH) -> str:
    """The generated block for the reports in ``bench``."""
    # the reports of the suite only: a report left by a script outside `make bench` may be old
    names = [n for n in ORDER if (bench / f"{n}.json").is_file()]
    stamp = datetime.datetime.now().strftime("%Y-%m-%d %H:%M")
    parts = [
        START,
        "",
        f"## Figures of the last run (written by `make bench`, {stamp}, {platform.machine()}, "
        f"Python {platform.python_version()})",
        "",
    ]
    for name in names:
        script = SCRIPT.get(name, f"{name}.py")
        figures = _flatten(json.loads((bench / f"{name}.json").read_text()))
        parts += [f"### {name}", "", f"Measured by `.venv/bin/python benchmarks/{script}`.", ""]
        parts += ["| figure | value |", "| --- | ---: |"]
        parts += [f"| {key} | {value} |" for key, value in figures]
        parts.append("")
    parts.append(END)
    return "\n".join(parts) + "\n"


def update(doc: Path = DOC, bench: Path = BENCH) -> None:
    """Replace (or append) the generated block of ``doc`` from the reports in ``bench``."""
    text = doc.read_text() if doc.is_file() else "# Benchmarks\n"
    block = generated(bench)
    if START in text and END in text:
        head, rest = text.split(START, 1)
        tail = rest.split(END, 1)[1]
        text = head + block.rstrip("\n") + tail
    else:
        text = text.rstrip("\n") + "\n\n" + block
    doc.write_text(text)


def main() -> int:
    update()
    print(f"wrote {DOC}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
