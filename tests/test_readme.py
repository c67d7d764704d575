"""The README's quick start works as written: its shell commands run in a fresh directory and its
Python example runs, with the outcomes it promises."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

README = Path(__file__).parents[1] / "README.md"


def _quick_start() -> str:
    text = README.read_text()
    start = text.index("\n## Quick start\n")
    return text[start : text.index("\n## ", start + 1)]


def _blocks(section: str, language: str) -> list[str]:
    return re.findall(rf"```{language}\n(.*?)```", section, flags=re.S)


def test_the_quick_start_is_short_and_complete():
    section = _quick_start()
    assert len(_blocks(section, "sh")) == 2 and len(_blocks(section, "python")) == 1
    assert len(_blocks(section, "python")[0].strip().splitlines()) <= 6
    assert len(README.read_text().splitlines()) <= 250


def test_the_quick_start_commands_run_as_written(tmp_path):
    """Each command of the quick start, in a directory holding only a `.venv/bin/ballcatch`
    (this environment's), then what they promise: a caught throw with its files and replay
    page, a campaign's records and summary."""
    bin_dir = tmp_path / ".venv" / "bin"
    bin_dir.mkdir(parents=True)
    (bin_dir / "ballcatch").symlink_to(Path(sys.executable).parent / "ballcatch")
    env = {**os.environ, "MUJOCO_GL": "egl"}
    for block in _blocks(_quick_start(), "sh"):
        for line in block.strip().splitlines():
            done = subprocess.run(["bash", "-c", line], cwd=tmp_path, env=env,
                                  capture_output=True, text=True, timeout=600)  # fmt: skip
            assert done.returncode == 0, f"{line}\n{done.stdout}\n{done.stderr}"
    catch = tmp_path / "out" / "my_throw"
    assert json.loads((catch / "result.json").read_text())["outcome"] == "caught"
    for name in ("log.csv", "measurements.csv", "trajectory.png", "replay.html"):
        assert (catch / name).stat().st_size > 0, name
    campaign = tmp_path / "out" / "campaign"
    assert len((campaign / "results.jsonl").read_text().splitlines()) == 10
    assert json.loads((campaign / "summary.json").read_text())["n"] == 10


def test_the_python_example_runs(capsys):
    exec(compile(_blocks(_quick_start(), "python")[0], "README.md", "exec"), {})
    assert capsys.readouterr().out.startswith("caught ")
