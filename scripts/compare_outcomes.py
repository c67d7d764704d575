"""Compare two campaigns of the same throws episode by episode: outcomes and contacts.

    python scripts/compare_outcomes.py BEFORE/results.jsonl AFTER/results.jsonl [--tol-ms 1]

Where scripts/compare_records.py asks for the same bits, this asks for the same episodes: per
throw index, the outcome, the strategy, the number and kinds of contacts, and each contact's
time within ``--tol-ms`` (the control period is 1 ms) and place within ``--tol-mm``. It prints
the counts and every throw that differs; exit status 0 when none does.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def _records(path: Path) -> dict[int, dict]:
    lines = (json.loads(line) for line in path.read_text().splitlines() if line.strip())
    return {r["index"]: r for r in lines}


def _differences(a: dict, b: dict, tol_s: float, tol_m: float) -> list[str]:
    if "result" not in a or "result" not in b:
        return [] if ("error" in a) == ("error" in b) else ["one of them raised"]
    ra, rb = a["result"], b["result"]
    out = [
        f"{key}: {ra[key]} -> {rb[key]}"
        for key in ("outcome", "strategy", "first_decision")
        if ra.get(key) != rb.get(key)
    ]
    ca, cb = ra["contacts"], rb["contacts"]
    if [c["kind"] for c in ca] != [c["kind"] for c in cb]:
        out.append(f"contacts: {[c['kind'] for c in ca]} -> {[c['kind'] for c in cb]}")
        return out
    for i, (x, y) in enumerate(zip(ca, cb, strict=True)):
        if abs(x["t"] - y["t"]) > tol_s:
            out.append(f"contact {i} ({x['kind']}): t {x['t']:.4f} -> {y['t']:.4f} s")
        gap = max(abs(p - q) for p, q in zip(x["p_plate"], y["p_plate"], strict=True))
        if gap > tol_m:
            out.append(f"contact {i} ({x['kind']}): plate moved {1e3 * gap:.2f} mm")
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("before", type=Path)
    parser.add_argument("after", type=Path)
    parser.add_argument("--tol-ms", type=float, default=1.0, help="contact time tolerance, ms")
    parser.add_argument("--tol-mm", type=float, default=1.0, help="contact place tolerance, mm")
    args = parser.parse_args(argv)
    before, after = _records(args.before), _records(args.after)
    if set(before) != set(after):
        print(f"different throws: {len(before)} before, {len(after)} after")
        return 1
    tol_s, tol_m = 1e-3 * args.tol_ms, 1e-3 * args.tol_mm
    differing = {}
    for index in sorted(before):
        found = _differences(before[index], after[index], tol_s, tol_m)
        if found:
            differing[index] = found

    def caught(records: dict) -> int:
        return sum(r.get("result", {}).get("outcome") == "caught" for r in records.values())

    print(f"{len(before)} throws: caught {caught(before)} before, {caught(after)} after; "
          f"{len(before) - len(differing)} the same episode (outcome, strategy, contacts within "
          f"{args.tol_ms:g} ms and {args.tol_mm:g} mm), {len(differing)} differ")  # fmt: skip
    for index, found in differing.items():
        print(f"  throw {index}: " + "; ".join(found))
    return 1 if differing else 0


if __name__ == "__main__":
    sys.exit(main())
