"""The mount sweep: the same records whatever the workers (a local process pool of one or two,
and, in a slow test, a real two-node Ray cluster started with ``ray start``), its summary and
map, its grid's validation and its command."""

from __future__ import annotations

import json
import os
import shutil
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from ballcatch.cli import main
from ballcatch.evaluation.runner import RunOptions
from ballcatch.evaluation.sweep import grid, run_sweep
from ballcatch.sim.distributions import PAPER

POINTS = grid([1000.0], [50.0], [0.06], rigid=True)


def records(path: Path) -> dict:
    return {r["key"]: r for r in map(json.loads, path.read_text().splitlines())}


def test_the_sweep_gives_the_same_records_on_one_or_two_workers(
    tmp_path, short_cfg, lut_table, lut_cache, monkeypatch
):
    """The two-worker run resumes the one-worker run cut to its first record: the rest is
    computed on two workers and must be the same. (On Ray: the campaign's test runs the same
    `run_parallel` on a Ray instance, and the slow test below the sweep itself on a two-node
    Ray cluster.)"""
    monkeypatch.setenv("BALLCATCH_CACHE", str(lut_cache))
    throws = PAPER.sample(2, seed=4)
    runs, summaries = {}, {}
    one, two = tmp_path / "one", tmp_path / "two"
    summaries["one"] = run_sweep(one, short_cfg, RunOptions(seed=3, workers=1, progress=False),
                                 throws=throws, points=POINTS)  # fmt: skip
    runs["one"] = records(one / "sweep_records.jsonl")
    two.mkdir()
    (two / "manifest.json").write_text((one / "manifest.json").read_text())
    first = (one / "sweep_records.jsonl").read_text().splitlines(keepends=True)[0]
    (two / "sweep_records.jsonl").write_text(first)
    summaries["two"] = run_sweep(two, short_cfg, RunOptions(seed=3, workers=2, progress=False),
                                 throws=throws, points=POINTS)  # fmt: skip
    runs["two"] = records(two / "sweep_records.jsonl")
    assert len(runs["one"]) == len(POINTS) * len(throws)
    assert all("outcome" in r for r in runs["one"].values())
    assert runs["one"] == runs["two"]
    assert summaries["one"]["points"] == summaries["two"]["points"]
    rows = {r["key"]: r for r in summaries["one"]["points"]}
    assert rows["rigid"]["allowance"] == 0.0 and rows["k1000-c50-t0.06"]["allowance"] > 1.0
    assert summaries["one"]["best"] == "k1000-c50-t0.06"
    assert (tmp_path / "one" / "sweep.png").stat().st_size > 10_000
    # a finished sweep resumes without running anything again
    options = RunOptions(seed=3, progress=False)
    again = run_sweep(tmp_path / "one", short_cfg, options, throws=throws, points=POINTS)
    assert again["points"] == summaries["one"]["points"]


def test_a_bad_grid_is_refused_with_the_axis_named(capsys):
    with pytest.raises(ValueError, match="damping"):
        grid([1000.0], [], [0.06], rigid=False)
    with pytest.raises(ValueError, match="stiffness"):
        grid([-1.0], [50.0], [0.06], rigid=False)
    assert main(["experiment", "sweep", "--out", "x", "--travel", "0", "--n", "1"]) == 2
    assert "travel" in capsys.readouterr().err


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow
def test_the_sweep_on_a_real_two_node_ray_cluster_matches_the_local_run(
    tmp_path, short_cfg, lut_table, lut_cache, ray_exclusive, monkeypatch
):
    """A head started with ``ray start --head`` and a second worker node joined to it on the
    same machine (docs/evaluation.md, "Scaling out"): the sweep sent to its address gives the
    local run's records."""
    ray = shutil.which("ray", path=str(Path(sys.executable).parent)) or shutil.which("ray")
    assert ray is not None, "the ray command line (pip install ballcatch[ray])"
    port = _free_port()
    env = {**os.environ, "BALLCATCH_CACHE": str(lut_cache), "RAY_USAGE_STATS_ENABLED": "0"}
    address = f"127.0.0.1:{port}"
    common = ["--num-cpus", "1", "--disable-usage-stats"]
    try:
        subprocess.run(
            [ray, "start", "--head", "--port", str(port), "--include-dashboard", "false", *common],
            check=True,
            env=env,
            capture_output=True,
            timeout=120,
        )
        subprocess.run([ray, "start", "--address", address, *common], check=True, env=env,
                       capture_output=True, timeout=120)  # fmt: skip
        throws = PAPER.sample(2, seed=4)
        monkeypatch.setenv("BALLCATCH_CACHE", str(lut_cache))
        on_ray = RunOptions(seed=3, backend="ray", ray_address=address, progress=False)
        cluster = run_sweep(tmp_path / "cluster", short_cfg, on_ray, throws=throws, points=POINTS)
        local = run_sweep(tmp_path / "local", short_cfg, RunOptions(seed=3, workers=2,
                          progress=False), throws=throws, points=POINTS)  # fmt: skip
        assert records(tmp_path / "cluster" / "sweep_records.jsonl") == records(
            tmp_path / "local" / "sweep_records.jsonl"
        )
        assert cluster["points"] == local["points"]
    finally:
        subprocess.run([ray, "stop", "--force"], env=env, capture_output=True, timeout=120)
