"""The mismatch campaign: its grid and what a point changes (the plant's ball only, and the
estimator), common random numbers, the same records whatever the workers, resume, the paired
difference's arithmetic, and its command's refusals."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from ballcatch.config import ScenarioConfig, replace
from ballcatch.evaluation.grid import grid_jobs
from ballcatch.evaluation.mismatch import (
    MismatchSetting,
    grid,
    paired_difference,
    run_mismatch,
    summarize_mismatch,
)
from ballcatch.evaluation.records import completed
from ballcatch.evaluation.runner import RunOptions, episode_seed
from ballcatch.sim.distributions import PAPER


def test_the_grid_has_every_point_and_each_estimators_matched_point_first():
    keys = [p.key for p in grid([0.5, 1.0, 2.0], [0.0, 2.0], ["drag_ekf", "drag_ekf_k"])]
    assert keys == [
        "drag1-spin0-drag_ekf", "drag0.5-spin0-drag_ekf", "drag2-spin0-drag_ekf",
        "drag0.5-spin2-drag_ekf", "drag1-spin2-drag_ekf", "drag2-spin2-drag_ekf",
        "drag1-spin0-drag_ekf_k", "drag0.5-spin0-drag_ekf_k", "drag2-spin0-drag_ekf_k",
        "drag0.5-spin2-drag_ekf_k", "drag1-spin2-drag_ekf_k", "drag2-spin2-drag_ekf_k",
    ]  # fmt: skip
    # the matched reference is added when the axes leave it out; repeated values count once
    assert [p.key for p in grid([2.0, 2.0], [0.0], ["rls"])] == [
        "drag1-spin0-rls",
        "drag2-spin0-rls",
    ]
    assert [p.matched for p in grid([2.0], [0.0], ["rls"])] == [True, False]
    assert [p.key for p in grid([1.0], [-0.0, 2.0], ["rls"])] == ["drag1-spin0-rls",
                                                                 "drag1-spin2-rls"]  # fmt: skip
    for axes, name in (
        (([], [0.0], ["rls"]), "drag scales"),
        (([0.0], [0.0], ["rls"]), "drag scales"),
        (([math.nan], [0.0], ["rls"]), "drag scales"),
        (([1.0], [-1.0], ["rls"]), "spin rates"),
        (([1.0], [0.0], []), "estimators"),
        (([1.0], [0.0], ["kalman"]), "estimators"),
        (([1.0, 1.0000001], [0.0], ["rls"]), "too close"),  # the same key
        (([2.0], [1.0, 1.0000001], ["rls"]), "too close"),
    ):
        with pytest.raises(ValueError, match=name):
            grid(*axes)


def test_a_point_changes_the_plants_ball_and_the_estimator_and_nothing_else():
    cfg = ScenarioConfig()
    for point, spin in ((MismatchSetting(2.0, 3.0, "drag_ekf_k"), True),
                        (MismatchSetting(0.5, 0.0, "rls"), False)):  # fmt: skip
        changed = point.apply(cfg)
        assert changed.ball.plant_drag_scale == point.drag_scale
        assert changed.ball.spin is spin
        assert changed.estimation.estimator == point.estimator
        # the controller's prior (the configured ball: C_d, mass, radius) is untouched
        undo = replace(
            changed,
            ball=replace(changed.ball, plant_drag_scale=1.0, spin=False),
            estimation=replace(changed.estimation, estimator=cfg.estimation.estimator),
        )
        assert undo == cfg
    throw = PAPER.sample(1, seed=2)[0]
    still = MismatchSetting(2.0, 0.0, "drag_ekf").apply_throw(throw)
    assert still.to_dict() == throw.to_dict()
    # a throw that spun already does not spin at a point without spin (the matched point must
    # be spin-free whatever the throws file or distribution carried)
    spinning = dataclasses.replace(throw, angular_velocity=np.array([-5.0, 0.0, 1.0]))
    np.testing.assert_array_equal(
        MismatchSetting(1.0, 0.0, "drag_ekf").apply_throw(spinning).angular_velocity, 0.0
    )
    spun = MismatchSetting(1.0, 2.0, "drag_ekf").apply_throw(throw)
    w = np.asarray(spun.angular_velocity)
    assert np.array_equal(spun.position, throw.position)
    assert np.array_equal(spun.velocity, throw.velocity)
    assert np.linalg.norm(w) == pytest.approx(2 * math.pi * 2.0)
    assert w[2] == 0.0 and abs(w @ throw.velocity) < 1e-9  # horizontal, across the flight
    assert np.cross(w, throw.velocity)[2] > 0.0  # backspin: the Magnus force lifts
    assert spun.to_dict()["angular_velocity"] == pytest.approx(w.tolist())


def test_throw_i_has_the_same_seed_and_release_at_every_point():
    cfg, throws = ScenarioConfig(), PAPER.sample(3, seed=5)
    points = grid([0.5, 2.0], [0.0, 2.0], ["drag_ekf"])
    jobs = grid_jobs(cfg, points, throws, 11, None)
    assert len(jobs) == len(points) * len(throws)
    for i, throw in enumerate(throws):
        mine = [j for j in jobs if j.index == i]
        assert {j.seed for j in mine} == {episode_seed(11, i)}
        assert all(j.throw["position"] == throw.to_dict()["position"] for j in mine)
        assert all(j.throw["velocity"] == throw.to_dict()["velocity"] for j in mine)
        assert {j.key for j in mine} == {f"{p.key}/{i}" for p in points}
        for point, job in zip(points, mine, strict=True):  # the spin goes with the throw
            assert ("angular_velocity" in job.throw) == (point.spin_rps > 0.0)
            assert job.config["ball"]["spin"] == (point.spin_rps > 0.0)
            assert job.config["ball"]["plant_drag_scale"] == point.drag_scale


def test_the_campaign_resumes_on_two_workers_to_the_records_of_one(
    tmp_path, short_cfg, lut_table, lut_cache, monkeypatch
):
    monkeypatch.setenv("BALLCATCH_CACHE", str(lut_cache))
    throws = PAPER.sample(2, seed=4)
    points = [MismatchSetting(1.0, 0.0, "drag_ekf"), MismatchSetting(2.0, 0.0, "drag_ekf"),
              MismatchSetting(1.0, 3.0, "drag_ekf")]  # fmt: skip
    runs, summaries = {}, {}
    out = tmp_path / "1"
    options = RunOptions(seed=3, workers=1, progress=False)
    summaries[1] = run_mismatch(out, short_cfg, options, throws=throws, points=points)
    runs[1] = completed(out / "mismatch_records.jsonl", "key", str)
    assert len(runs[1]) == len(points) * len(throws)
    assert all("outcome" in r for r in runs[1].values()), runs[1]
    for r in runs[1].values():
        for name in ("prediction_error_at_catch", "prediction_error_at_catch_final"):
            assert r[name] is None or 0.0 <= r[name] < 1.0
    rows = {r["key"]: r for r in summaries[1]["points"]}
    assert rows["drag1-spin0-drag_ekf"]["matched"]
    assert rows["drag1-spin0-drag_ekf"]["vs_matched"]["difference"] == 0.0
    assert rows["drag2-spin0-drag_ekf"]["vs_matched"]["n"] == 2
    assert (tmp_path / "1" / "mismatch.png").stat().st_size > 10_000
    # interrupted after two records: the resume, on two workers, runs the rest to the same
    # records (what one worker gave) and the same summary
    two = tmp_path / "2"
    two.mkdir()
    (two / "manifest.json").write_text((out / "manifest.json").read_text())
    path = two / "mismatch_records.jsonl"
    lines = (out / "mismatch_records.jsonl").read_text().splitlines(keepends=True)
    path.write_text("".join(lines[:2]))
    again = run_mismatch(two, short_cfg, RunOptions(seed=3, workers=2, progress=False),
                         throws=throws, points=points)  # fmt: skip
    assert completed(path, "key", str) == runs[1]
    assert again["points"] == summaries[1]["points"]


def _record(point: str, index: int, outcome: str, error: float | None = None) -> dict:
    return {"key": f"{point}/{index}", "point": point, "index": index, "outcome": outcome,
            "reason": "" if outcome == "caught" else "lost", "strategy": "direct",
            "prediction_error_at_catch": error,
            "prediction_error_at_catch_final": error}  # fmt: skip


def test_the_paired_difference_counts_the_throws_judged_at_both_points():
    matched, drag2 = (p.key for p in grid([2.0], [0.0], ["drag_ekf"]))
    records = [
        *(_record(matched, i, o, 0.01 * (i + 1)) for i, o in
          enumerate(["caught", "caught", "dropped", "caught", "sim_error"])),
        *(_record(drag2, i, o, 0.1 * (i + 1)) for i, o in
          enumerate(["caught", "dropped", "caught", "dropped", "caught"])),
        {"key": f"{drag2}/5", "point": drag2, "index": 5, "error": "Traceback ..."},
    ]  # fmt: skip
    rows = {
        r["key"]: r
        for r in summarize_mismatch(grid([2.0], [0.0], ["drag_ekf"]), records, 6)["points"]
    }
    row = rows[drag2]
    assert (row["n"], row["caught"], row["errors"]) == (5, 3, 1)
    assert row["outcomes"] == {"caught": 3, "dropped": 2, "error": 1}
    # throw 4 is not judged at the matched point, throw 5 crashed: pairs of throws 0-3
    paired = row["vs_matched"]
    assert (paired["n"], paired["both"], paired["only_here"], paired["only_reference"],
            paired["neither"]) == (4, 1, 1, 2, 0)  # fmt: skip
    assert paired["difference"] == pytest.approx(2 / 4 - 3 / 4)
    assert paired == paired_difference([(True, True), (False, True), (True, False), (False, True)])
    assert row["prediction_error_at_catch"]["median"] == pytest.approx(0.3)
    assert row["prediction_error_at_catch"]["p90"] == pytest.approx(0.46)
    assert rows[matched]["rate"] == pytest.approx(3 / 4)
    assert rows[matched]["vs_matched"]["difference"] == 0.0
    # Newcombe's square-and-add interval: the worked example of Fagerland, Lydersen and Laake
    # (R contingencytables, Cavo et al. 2012: 59, 6 / 16, 80): -0.0621 (-0.1186 to -0.0046)
    cavo = [(True, True)] * 59 + [(True, False)] * 6 + [(False, True)] * 16 + [(False, False)] * 80
    result = paired_difference(cavo)
    assert result["difference"] == pytest.approx(-0.0621, abs=5e-5)
    assert result["ci95"] == pytest.approx([-0.1186, -0.0046], abs=5e-5)
    # no throw differs: a zero difference, with an interval of its width, not a point
    same = paired_difference([(True, True)] * 10 + [(False, False)] * 10)
    assert same["difference"] == 0.0 and same["ci95"][0] < -0.05 and same["ci95"][1] > 0.05
    assert paired_difference([])["difference"] is None
