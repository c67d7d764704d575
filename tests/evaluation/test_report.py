"""The campaign report: a self-contained page whose every image loads in a real browser with
no script errors (headless Chromium, which `make test` installs if missing)."""

from __future__ import annotations

import re
import shutil
import subprocess

import numpy as np

from ballcatch.config import ScenarioConfig, replace
from ballcatch.evaluation import campaign as campaign_module
from ballcatch.evaluation.campaign import run_campaign
from ballcatch.evaluation.envelope import summarize_envelope
from ballcatch.evaluation.runner import RunOptions
from ballcatch.sim.distributions import CLOSE, PAPER
from ballcatch.sim.throws import Throw


def test_the_report_is_self_contained_and_loads_in_headless_chromium(
    tmp_path, lut_table, monkeypatch
):
    monkeypatch.setattr(campaign_module, "_TABLE", lut_table)
    cfg = ScenarioConfig()
    cfg = replace(cfg, catching=replace(cfg.catching, duration=1.5))
    # and one out of reach: a failure for the reasons figure (the others may all be caught)
    out_of_reach = Throw(np.array([2.5, 2.5, 1.2]), np.array([0.0, -1.0, 3.0]))
    throws = CLOSE.sample(1, seed=2) + PAPER.sample(1, seed=2) + [out_of_reach]
    envelope = summarize_envelope(
        [{"key": f"{b}/0/{kind}", "bin": b, "index": 0, "kind": kind, "catchable": True,
          "strategy": "moving", "reason": "", "margin": 0.2, "outcome": "caught",
          "planned": True, "rejections": {}, "plan_latencies_ms": [5.0], "late_plans": 0}
         for b in range(8) for kind in ("oracle", "default", "paper")], 1,
    )  # fmt: skip
    summary = run_campaign(
        tmp_path, cfg, RunOptions(workers=1, progress=False), throws=throws, envelope=envelope
    )
    page = (tmp_path / "report.html").read_text()
    assert f"{summary['n']} episodes" in page and "Catch envelope" in page
    assert "settle_time_s (caught; " in page  # the settle-time row of the figures' table
    # nothing from outside: no external scripts, style sheets or images
    assert not re.search(r'(src|href)="(?!data:)', page)
    browser = shutil.which("chromium") or shutil.which("chromium-browser")
    assert browser, "chromium is missing: `make test` installs Debian's chromium package"
    dom = subprocess.run(
        [browser, "--headless=new", "--no-sandbox", "--disable-gpu",
         "--virtual-time-budget=5000", "--dump-dom", (tmp_path / "report.html").as_uri()],
        capture_output=True, text=True, timeout=120, check=True,
    ).stdout  # fmt: skip
    body = re.search(r"<body([^>]*)>", dom).group(1)
    attributes = dict(re.findall(r'data-([a-z-]+)="(\d+)"', body))
    assert int(attributes["images-total"]) >= 5  # rates, reasons, Fig. 4, Fig. 5, envelope
    assert attributes["images-loaded"] == attributes["images-total"]
    assert attributes["script-errors"] == "0"
