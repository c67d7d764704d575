"""`make bench` writes the figures of its run into docs/benchmarks.md (benchmarks/document.py):
one table per report with the command, and the hand-written prose around it kept."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _document():
    spec = importlib.util.spec_from_file_location("document", ROOT / "benchmarks" / "document.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_generated_block_lists_every_figure_with_its_command_and_keeps_the_prose(tmp_path):
    document = _document()
    bench = tmp_path / "bench"
    bench.mkdir()
    (bench / "planning.json").write_text(json.dumps({"load_ms": 9.87654, "plans": {"a": [1, 2]}}))
    (bench / "campaign.json").write_text(json.dumps({"runs": {"local, 1 worker": {"wall_s": 3}}}))
    doc = tmp_path / "benchmarks.md"
    doc.write_text("# Benchmarks\n\nHand-written reading.\n")
    document.update(doc, bench)
    first = doc.read_text()
    assert first.startswith("# Benchmarks\n\nHand-written reading.\n")
    assert "Measured by `.venv/bin/python benchmarks/planning.py` (" in first
    assert "| load_ms | 9.877 |" in first and "| plans / a | 1, 2 |" in first
    assert "| runs / local, 1 worker / wall_s | 3 |" in first
    assert first.index("### planning") < first.index("### campaign")  # the suite's order
    (bench / "planning.json").write_text(json.dumps({"load_ms": 1.5}))
    doc.write_text(doc.read_text() + "\nMore prose after.\n")
    document.update(doc, bench)  # replaces the block, keeps what is around it
    second = doc.read_text()
    assert second.count(document.START) == 1 and "| load_ms | 1.5 |" in second
    assert "9.877" not in second and second.endswith("More prose after.\n")
    (bench / "campaign.json").unlink()  # a benchmark run on its own: the others' tables stay
    document.update(doc, bench)
    third = doc.read_text()
    assert "| runs / local, 1 worker / wall_s | 3 |" in third and "| load_ms | 1.5 |" in third
    assert third.count("### campaign") == 1 and third.count(document.END) == 1
    assert third.index("### planning") < third.index("### campaign")
