"""The fault campaign: faults.json with its schema and a paired baseline, a resume that runs
nothing twice, crashes recorded as outcomes, a link loss that reaches the controller, and the
command line."""

from __future__ import annotations

import dataclasses
import json

import pytest

from ballcatch.cli import FAULT_KIND_NAMES, main
from ballcatch.config import ScenarioConfig
from ballcatch.control.catcher import Catcher
from ballcatch.evaluation import fault_campaign
from ballcatch.evaluation.fault_campaign import fault_jobs, run_faults
from ballcatch.sim.distributions import PAPER
from ballcatch.sim.episode import run_episode
from ballcatch.sim.faults import FAULT_KINDS, Fault, FaultKind

ROW_KEYS = {"fault", "n", "caught", "crashes", "safety_violations", "outcomes"}


@pytest.fixture(scope="module")
def short_cfg():
    """1.5 s episodes: enough to plan and reach the ball, and cheap."""
    cfg = ScenarioConfig()
    return dataclasses.replace(
        cfg, catching=dataclasses.replace(cfg.catching, duration=1.5, max_duration=1.5)
    )


def test_the_cli_knows_every_kind():
    assert FAULT_KIND_NAMES == FAULT_KINDS


def test_a_small_fault_campaign_writes_faults_json(tmp_path, short_cfg, lut_table, monkeypatch):
    monkeypatch.setattr(fault_campaign, "_table", lambda cfg: lut_table)
    kinds = ("none", "link_loss", "garbage_messages")
    out = tmp_path / "faults"
    summary = run_faults(out, short_cfg, n=1, seed=3, workers=1, progress=False, kinds=kinds)
    written = json.loads((out / "faults.json").read_text())
    assert written["rows"] == summary["rows"]
    assert [r["fault"] for r in written["rows"]] == list(kinds)
    for row in written["rows"]:
        assert ROW_KEYS <= set(row)
        assert row["n"] == 1 and row["crashes"] == 0 and row["safety_violations"] == 0
        assert sum(row["outcomes"].values()) == 1
    records = [json.loads(line) for line in (out / "fault_records.jsonl").read_text().splitlines()]
    assert {r["key"] for r in records} == {f"{k}/0" for k in kinds}
    by_kind = {r["fault"]: r for r in records}
    assert by_kind["none"]["fault_record"] is None
    loss = by_kind["link_loss"]["fault_record"]
    assert loss["applied"]["link_lost_at"] is not None and loss["applied"]["lost_messages"] > 0
    assert by_kind["garbage_messages"]["fault_record"]["applied"]["garbage_bytes"] > 0
    assert "fault campaign" in (out / "report.html").read_text()
    # a resume runs nothing again
    calls = []
    monkeypatch.setattr(fault_campaign, "run_fault_job", lambda job: calls.append(job) or {})
    again = run_faults(out, short_cfg, n=1, seed=3, workers=1, progress=False, kinds=kinds)
    assert calls == [] and again["rows"] == summary["rows"]


def test_the_same_throws_and_seeds_under_every_kind(short_cfg):
    jobs = fault_jobs(short_cfg, 2, 5, None, ("none", "occlusion"))
    by = {(j.fault, j.index): j for j in jobs}
    for i, throw in enumerate(PAPER.sample(2, 5)):
        assert by["none", i].throw == by["occlusion", i].throw == throw.to_dict()
        assert by["none", i].seed == by["occlusion", i].seed


def test_an_episode_that_raises_is_a_crash_with_its_text(tmp_path, short_cfg, monkeypatch):
    import ballcatch.sim.episode as episode

    def boom(*args, **kwargs):
        raise RuntimeError("injected crash")

    monkeypatch.setattr(episode, "run_episode", boom)
    monkeypatch.setattr(fault_campaign, "_table", lambda cfg: None)
    summary = run_faults(tmp_path, short_cfg, n=2, workers=1, progress=False,
                         kinds=("none", "ft_noise"), report=False)  # fmt: skip
    for row in summary["rows"]:
        assert row["crashes"] == 2 and row["outcomes"] == {"error": 2} and row["caught"] == 0
        assert row["catch_rate"] is None and "RuntimeError: injected crash" in row["errors"][0]


def test_a_link_loss_tells_the_catcher(short_cfg, lut_table):
    told = []

    class Listening(Catcher):
        def on_link_lost(self, t: float) -> None:
            told.append(t)

    fault = Fault(FaultKind.LINK_LOSS, {"interval": [0.2, 0.35]}, seed=1)
    episode = run_episode(short_cfg, PAPER.sample(1, 0)[0], seed=1, table=lut_table,
                          make_catcher=Listening, faults=fault)  # fmt: skip
    assert told == [pytest.approx(0.2, abs=1e-3)]
    arrivals = episode.measurements[:, 1]
    assert not ((arrivals >= 0.2) & (arrivals < 0.35)).any()
    assert (arrivals >= 0.35).any()
    assert episode.result["fault"]["applied"]["lost_messages"] > 10


def test_the_command_refuses_bad_counts(tmp_path, capsys):
    assert main(["faults", "--n", "0", "--out", str(tmp_path)]) == 2
    assert "--n" in capsys.readouterr().err
    assert main(["faults", "--n", "1", "--workers", "0", "--out", str(tmp_path)]) == 2
