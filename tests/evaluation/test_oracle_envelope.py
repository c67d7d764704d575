"""The oracle and envelope commands: their files, summaries and figures, and bad arguments."""

from __future__ import annotations

import json

import pytest

from ballcatch.cli import main
from ballcatch.evaluation.envelope import (
    SPEED_EDGES,
    bin_distribution,
    envelope_throws,
    plot_envelope,
    summarize_envelope,
)
from ballcatch.evaluation.oracle import summarize_oracle


def test_the_oracle_command_writes_one_line_per_throw_in_input_order(
    tmp_path, lut_cache, lut_table, monkeypatch, capsys
):
    monkeypatch.setenv("BALLCATCH_CACHE", str(lut_cache))
    out = tmp_path / "oracle"
    args = ["oracle", "--n", "3", "--distribution", "paper", "--seed", "2", "--out", str(out)]
    assert main([*args, "--workers", "1", "--no-progress"]) == 0
    lines = [json.loads(x) for x in (out / "oracle.jsonl").read_text().splitlines()]
    assert [r["index"] for r in lines] == [0, 1, 2]
    for r in lines:
        assert {"index", "catchable", "strategy", "reason", "margin"} <= set(r)
        assert (r["strategy"] != "none") == r["catchable"] and (r["reason"] == "") == r["catchable"]
    summary = json.loads((out / "oracle_summary.json").read_text())
    assert summary["n"] == 3 and summary["catchable"] == sum(r["catchable"] for r in lines)
    assert "catchable" in capsys.readouterr().out
    # resumed: nothing is judged again
    assert main([*args, "--workers", "1", "--no-progress"]) == 0
    assert len((out / "oracle.jsonl").read_text().splitlines()) == 3


@pytest.mark.parametrize(
    ("extra", "message"),
    [(["--n", "-3"], "--n"), (["--n", "2", "--workers", "0"], "--workers")],
)
def test_bad_oracle_arguments_are_named(tmp_path, capsys, extra, message):
    assert main(["oracle", *extra, "--out", str(tmp_path / "o")]) == 2
    assert message in capsys.readouterr().err


def test_the_oracle_summary_counts_replays_and_binding_limits():
    records = [
        {"index": 0, "catchable": True, "strategy": "moving", "reason": "", "margin": 0.3,
         "seconds": 1.0, "replay": {"outcome": "caught"}},
        {"index": 1, "catchable": True, "strategy": "direct", "reason": "", "margin": 0.1,
         "seconds": 2.0, "replay": {"outcome": "dropped"}},
        {"index": 2, "catchable": False, "strategy": "none", "margin": -0.2, "seconds": 0.5,
         "reason": "moving joint speed of joint3"},
        {"index": 3, "error": "Traceback"},
    ]  # fmt: skip
    s = summarize_oracle(records)
    assert (s["n"], s["errors"], s["catchable"]) == (3, 1, 2)
    assert s["by_strategy"] == {"moving": 1, "direct": 1}
    assert s["reasons"] == {"moving joint speed of joint3": 1}
    assert (s["replay"]["n"], s["replay"]["caught"]) == (2, 1)


def test_envelope_throws_arrive_in_their_speed_bin():
    import numpy as np

    g = np.array([0.0, 0.0, -9.81])
    throws = envelope_throws(3, seed=5)
    assert len(throws) == 3 * (len(SPEED_EDGES) - 1)
    for b, _, throw in throws:
        d = bin_distribution(SPEED_EDGES[b], SPEED_EDGES[b + 1])
        assert d.speed == (SPEED_EDGES[b], SPEED_EDGES[b + 1])
        # drag-free: the speed at the aim lies in the bin (some flight time T after release)
        T = np.linspace(0.3, 1.0, 701)[:, None]
        speeds = np.linalg.norm(throw.velocity + g * T, axis=1)
        assert ((speeds >= SPEED_EDGES[b] - 1e-6) & (speeds <= SPEED_EDGES[b + 1] + 1e-6)).any()


def test_the_envelope_summary_and_figure(tmp_path):
    records = []
    for b in range(len(SPEED_EDGES) - 1):
        for i in range(4):
            catchable = i < 3
            records.append(
                {
                    "key": f"{b}/{i}/oracle",
                    "bin": b,
                    "index": i,
                    "kind": "oracle",
                    "catchable": catchable,
                    "strategy": "moving" if catchable else "none",
                    "reason": "" if catchable else "moving joint speed",
                    "margin": 0.1,
                }
            )
            for kind, caught in (("default", i < 2), ("paper", i < 1 and b < 3)):
                records.append({"key": f"{b}/{i}/{kind}", "bin": b, "index": i, "kind": kind,
                                "outcome": "caught" if caught else "dropped", "strategy": "x",
                                "reason": "" if caught else "dropped: rolled off the plate",
                                "planned": i < 3, "rejections": {}, "plan_latencies_ms": [5.0],
                                "late_plans": 0})  # fmt: skip
    s = summarize_envelope(records, 4)
    first = s["bins"][0]
    assert first["oracle"]["share"] == 0.75 and first["default"]["rate"] == 0.5
    assert first["default"]["planned_of_catchable"] == 3 and first["paper"]["caught"] == 1
    assert s["bins"][-1]["paper"]["rate"] == 0.0
    assert first["default"]["reasons"] == {"dropped: rolled off the plate": 2}
    assert first["oracle"]["reasons"] == {"moving joint speed": 1}
    path = plot_envelope(s, tmp_path / "envelope.png")
    assert path.stat().st_size > 10_000


def test_the_envelope_extends_to_faster_bins_and_runs_only_the_kinds_asked():
    from ballcatch.config import ScenarioConfig
    from ballcatch.evaluation.envelope import _jobs, speed_edges

    edges = speed_edges(8.0)
    assert edges[: len(SPEED_EDGES)] == SPEED_EDGES and edges[-1] == 8.0 and len(edges) == 12
    with pytest.raises(ValueError, match=r"multiple of 0\.5"):
        speed_edges(7.3)
    # the first bins' throws are the same whatever the top speed
    short, long = envelope_throws(2, 5), envelope_throws(2, 5, edges)
    assert [t.to_dict() for *_, t in short] == [t.to_dict() for *_, t in long[: len(short)]]
    jobs = _jobs(ScenarioConfig(), 2, 5, "projected", ("oracle",), edges)
    assert {j.kind for j in jobs} == {"oracle"} and len(jobs) == 2 * (len(edges) - 1)
    slow = "moving joint speed of joint3"
    records = [{"bin": j.bin, "index": j.index, "kind": "oracle", "catchable": j.bin < 3,
                "reason": "" if j.bin < 3 else slow} for j in jobs]  # fmt: skip
    summary = summarize_envelope(records, 2, edges)
    assert [b["oracle"]["share"] for b in summary["bins"][:4]] == [1.0, 1.0, 1.0, 0.0]
    assert summary["bins"][0]["default"]["n"] == 0 and summary["bins"][0]["default"]["rate"] is None


def test_the_envelope_command_refuses_a_bad_top_speed(tmp_path, capsys):
    args = ["experiment", "envelope", "--out", str(tmp_path), "--top-speed", "7.2"]
    assert main(args) == 2
    assert "--top-speed" in capsys.readouterr().err
