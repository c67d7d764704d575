"""Compare the records of two sets of run directories: the same seeds must give the same
episodes (outcomes, contacts, times, counts), whatever changed in the code's structure.

    python scripts/compare_records.py BEFORE AFTER [--ignore REGEX ...]

BEFORE and AFTER hold the same run directories (campaign, faults, oracle, experiments: see
scripts/record_runs.sh). Every ``*.json`` and ``*.jsonl`` file under BEFORE is compared with
the file of the same relative path under AFTER, value by value, after dropping the fields that
measure the machine rather than the episode (wall times, plan latencies and what follows from
them, the environment, creation times, the git commit). Exit status 0 when all agree, 1 with a
list of the differing fields otherwise.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

#: Fields that depend on the machine and the moment, not on the episode: wall-clock plan
#: latencies (the default timing charges the budget, not the measured time, so they do not
#: change an episode), late-plan counts derived from them, run times and the environment.
VOLATILE = (
    r"latenc",
    r"late_plans",
    r"later_than",
    r"seconds",
    r"wall",
    r"^created$",
    r"^git$",
    r"^environment$",
    r"^elapsed",
)


def _load(path: Path) -> list:
    text = path.read_text()
    if path.suffix == ".jsonl":
        return [json.loads(line) for line in text.splitlines() if line.strip()]
    return [json.loads(text)]


def _strip(value, drop: re.Pattern):
    if isinstance(value, dict):
        return {k: _strip(v, drop) for k, v in value.items() if not drop.search(k)}
    if isinstance(value, list):
        return [_strip(v, drop) for v in value]
    return value


def _differences(a, b, where: str, out: list[str]) -> None:
    if isinstance(a, dict) and isinstance(b, dict):
        for key in sorted(set(a) | set(b)):
            if key not in a or key not in b:
                out.append(f"{where}.{key}: only in {'after' if key in b else 'before'}")
            else:
                _differences(a[key], b[key], f"{where}.{key}", out)
    elif isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _differences(x, y, f"{where}[{i}]", out)
    elif a != b:
        out.append(f"{where}: {a!r} -> {b!r}"[:300])


def compare(before: Path, after: Path, ignore: list[str]) -> list[str]:
    """The differing fields of the records under ``before`` and ``after`` (empty: the same)."""
    drop = re.compile("|".join((*VOLATILE, *ignore)))
    out: list[str] = []
    files = sorted(p for p in before.rglob("*") if p.suffix in (".json", ".jsonl"))
    if not files:
        out.append(f"{before}: no records")
    for path in files:
        rel = path.relative_to(before)
        other = after / rel
        if not other.exists():
            out.append(f"{rel}: missing after")
            continue
        # records of a parallel run arrive in any order: compare them by their key
        a, b = (_strip(_load(p), drop) for p in (path, other))
        if path.suffix == ".jsonl":
            a, b = (
                sorted(r, key=lambda r: json.dumps(r.get("key", r.get("index")))) for r in (a, b)
            )
        _differences(a, b, str(rel), out)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("before", type=Path)
    parser.add_argument("after", type=Path)
    parser.add_argument("--ignore", action="append", default=[], help="field name regex")
    args = parser.parse_args(argv)
    found = compare(args.before, args.after, args.ignore)
    n = sum(1 for _ in args.before.rglob("*.json*"))
    for line in found:
        print(line)
    print(f"{n} record files compared: " + (f"{len(found)} differences" if found else "the same"))
    return 1 if found else 0


if __name__ == "__main__":
    sys.exit(main())
