"""The spin trial: MuJoCo's contact against the spinning-ball bounce law (ballcatch.spin_bounce).

MuJoCo's soft contact has no tangential restitution; with the scenario's contact parameters it
acts like e_t of about -0.63 (the ball leaves still slipping forward with 63 % of its slip),
the same at 2-4 m/s, 0-40 deg and 0-5 rev/s. These tests hold the plant to that calibration,
so that a change of contact parameters that moves it shows here (docs/catching.md)."""

from __future__ import annotations

import numpy as np
import pytest

from ballcatch.sim.spin_trial import spin_sweep, spin_trial

PLANT_E_T = -0.63


@pytest.mark.parametrize(
    ("speed", "incidence", "spin"),
    [
        (3.0, 0.0, [4 * np.pi, 0.0, 0.0]),  # 2 rev/s, head on
        (4.0, 30.0, [0.0, 10 * np.pi, 0.0]),  # 5 rev/s sidespin, 30 deg
        (2.0, 20.0, [0.0, 0.0, 0.0]),  # no spin: the incidence's slip alone
    ],
)
def test_the_plant_bounces_a_spinning_ball_as_the_law_with_its_tangential_restitution(
    cfg, speed, incidence, spin
):
    r = spin_trial(cfg, speed, incidence, np.array(spin), tangential_restitution=PLANT_E_T)
    assert r.slip_before > 0.5
    assert r.tangential_restitution == pytest.approx(PLANT_E_T, abs=0.03)
    np.testing.assert_allclose(r.velocity_after, r.law_velocity_after, atol=0.06)
    horizontal = [0, 1]  # the law keeps the spin about the normal; MuJoCo's torsion takes some
    np.testing.assert_allclose(
        np.array(r.spin_after)[horizontal], np.array(r.law_spin_after)[horizontal], atol=0.5
    )


def test_a_ball_without_slip_keeps_its_tangential_state(cfg):
    r = spin_trial(cfg, 3.0, 0.0, np.zeros(3))
    assert r.slip_before < 1e-9
    assert abs(r.velocity_after[1]) < 0.02 and abs(r.spin_after[0]) < 0.1


def test_bad_incidence_is_refused(cfg):
    with pytest.raises(ValueError, match="incidence_deg"):
        spin_trial(cfg, 3.0, 85.0, np.zeros(3))


def test_a_sweep_fits_the_plants_tangential_restitution_and_evaluates_the_law_with_it(cfg):
    results, e_t = spin_sweep(cfg, 3.0, [0.0, 2.0], [0.0, 30.0], axes=("x",))
    assert len(results) == 4
    assert e_t == pytest.approx(PLANT_E_T, abs=0.03)
    for r in results:
        np.testing.assert_allclose(r.velocity_after, r.law_velocity_after, atol=0.06)
    with pytest.raises(ValueError, match="axes"):
        spin_sweep(cfg, 3.0, [1.0], [0.0], axes=("z",))


def test_the_impact_test_command_runs_spin_trials(tmp_path, capsys):
    import json

    from ballcatch.cli import main

    out = tmp_path / "spin"
    args = ["impact-test", "--spin", "--spin-rps", "2", "--incidences", "0", "--out", str(out)]
    assert main(args) == 0
    text = capsys.readouterr().out
    assert "tangential restitution e_t = -0.6" in text
    data = json.loads((out / "spin.json").read_text())
    assert len(data["trials"]) == 2  # about x and about y
    assert main(["impact-test", "--spin", "--incidences", "85"]) == 2
