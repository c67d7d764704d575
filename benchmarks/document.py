"""Write the figures of the last benchmark run into docs/benchmarks.md.

Reads every ``out/bench/NAME.json`` that the benchmark scripts of ``make bench`` wrote and
replaces the part of docs/benchmarks.md between the markers ``<!-- generated: start -->`` and
``<!-- generated: end -->`` (appended if absent) with one table per benchmark: each figure
(nested keys joined with " / "), its value, the command that measured it and when. A benchmark
without a report keeps its table from before. The prose around the markers is written by hand
and reads these figures.
"""

from __future__ import annotations

import datetime
import json
import platform
import re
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
    "range_margin",
    "kinematics",
    "oracle",
    "ablation",
    "balancing",
    "compliant",
    "catching",
    "envelope",
    "episode",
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


def _sections(block: str) -> dict[str, str]:
    """The per-report sections (``### name`` to the next one) of an earlier generated block,
    each "Measured by" line given the block's date if it has none of its own."""
    header = re.search(r"\d{4}-\d\d-\d\d \d\d:\d\d", block.split("\n### ", 1)[0])
    sections = {}
    for part in block.split("\n### ")[1:]:
        name = part.split("\n", 1)[0].strip()
        section = "### " + part.rstrip("\n")
        if header:
            section = re.sub(r"^(Measured by `[^`]*`)\.$", rf"\1 ({header.group()}).", section,
                             flags=re.MULTILINE)  # fmt: skip
        sections[name] = section
    return sections


def generated(bench: Path = BENCH, earlier: str = "") -> str:
    """The generated block for the reports in ``bench``: one section per report of the suite,
    stamped with when its report was written; a report that is absent keeps its section from
    the ``earlier`` block (a benchmark run on its own refreshes only its own figures)."""
    # the reports of the suite only: a report left by a script outside `make bench` may be old
    kept = _sections(earlier)
    stamp = datetime.datetime.now().strftime("%Y-%m-%d %H:%M")
    parts = [
        START,
        "",
        f"## Figures of the last runs (written {stamp}, {platform.machine()}, "
        f"Python {platform.python_version()}; each section says when its report was written)",
        "",
    ]
    for name in ORDER:
        report = bench / f"{name}.json"
        if not report.is_file():
            if name in kept:
                parts += [kept[name], ""]
            continue
        script = SCRIPT.get(name, f"{name}.py")
        written = datetime.datetime.fromtimestamp(report.stat().st_mtime)
        figures = _flatten(json.loads(report.read_text()))
        parts += [
            f"### {name}",
            "",
            f"Measured by `.venv/bin/python benchmarks/{script}` "
            f"({written.strftime('%Y-%m-%d %H:%M')}).",
            "",
        ]
        parts += ["| figure | value |", "| --- | ---: |"]
        parts += [f"| {key} | {value} |" for key, value in figures]
        parts.append("")
    parts.append(END)
    return "\n".join(parts) + "\n"


def update(doc: Path = DOC, bench: Path = BENCH) -> None:
    """Replace (or append) the generated block of ``doc`` from the reports in ``bench``."""
    text = doc.read_text() if doc.is_file() else "# Benchmarks\n"
    if START in text and END in text:
        head, rest = text.split(START, 1)
        earlier, tail = rest.split(END, 1)
        text = head + generated(bench, earlier).rstrip("\n") + tail
    else:
        text = text.rstrip("\n") + "\n\n" + generated(bench)
    doc.write_text(text)


def main() -> int:
    update()
    print(f"wrote {DOC}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
