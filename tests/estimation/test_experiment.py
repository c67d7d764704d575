"""The Fig. 4 experiment command."""

from __future__ import annotations

import json

from ballcatch.cli import main


def test_prediction_experiment_writes_json_and_figure(tmp_path, capsys):
    assert main(["experiment", "prediction", "--out", str(tmp_path), "--throws", "6"]) == 0
    report = json.loads((tmp_path / "prediction.json").read_text())
    assert (tmp_path / "fig4_prediction.png").stat().st_size > 20_000
    cases = report["cases"]
    assert len(cases) == 2 * 2 * 2 * 2  # estimators x T_s x references x axes
    keys = {"estimator", "T_s", "reference", "axis", "horizon", "median_m", "p95_m", "n"}
    assert all(set(c) == keys for c in cases)
    assert {c["estimator"] for c in cases} == {"rls", "drag_ekf"}
    assert {c["T_s"] for c in cases} == {0.05, 0.1} and {c["horizon"] for c in cases} == {0.5}
    assert all(c["n"] == 6 for c in cases)

    def median(estimator, T_s, axis):
        (case,) = [
            c
            for c in cases
            if (c["estimator"], c["T_s"], c["reference"], c["axis"])
            == (estimator, T_s, "truth", axis)
        ]
        return case["median_m"]

    # the paper's drag-free RLS misses by the drag it ignores; the drag-aware EKF does not
    assert median("rls", 0.1, "y") > 2 * median("drag_ekf", 0.1, "y")
    assert median("drag_ekf", 0.1, "y") < 0.02 and median("drag_ekf", 0.1, "z") < 0.02
    assert "median" in capsys.readouterr().out
