"""Impact tests in the plant: the rigid plate gives the ball's own restitution back, the
compliant mount absorbs a mismatched contact (effective restitution below 0.2, within its
stroke at the planner's allowance), and the planner's travel model is within its band."""

from __future__ import annotations

import pytest

from ballcatch.cli import main
from ballcatch.config import ScenarioConfig, replace
from ballcatch.impact import mount_travel
from ballcatch.planning.strategy import COMPLIANT_STOP_DECELERATION, mount_allowance
from ballcatch.sim.impact_trial import impact_trial


def compliant() -> ScenarioConfig:
    cfg = ScenarioConfig()
    return replace(cfg, robot=replace(cfg.robot, end_effector="compliant"))


@pytest.mark.parametrize("speed", [1.0, 3.0])
def test_the_rigid_plate_gives_the_balls_restitution_back(speed):
    result = impact_trial(ScenarioConfig(), speed)
    assert 0.76 <= result.restitution <= 0.84  # c_r = 0.8: the held arm yields little
    assert result.contact_restitution == pytest.approx(0.8, abs=0.02)
    assert result.travel == 0.0 and not result.bottomed


@pytest.mark.parametrize("speed, plate_speed", [(1.0, 0.0), (3.0, 2.0)])
def test_the_compliant_mount_absorbs_a_one_metre_per_second_mismatch(speed, plate_speed):
    result = impact_trial(compliant(), speed, plate_speed)
    assert result.mismatch == pytest.approx(1.0, abs=0.2)  # the arm follows within a few %
    assert result.restitution < 0.2
    assert result.contact_restitution == pytest.approx(0.8, abs=0.05)  # the ball's own
    assert 0.0 < result.travel < compliant().robot.mount_travel


def test_at_the_planners_allowance_the_mount_stays_within_its_stroke():
    cfg = compliant()
    allowance = mount_allowance(cfg)
    result = impact_trial(cfg, allowance)
    assert not result.bottomed
    assert result.restitution < 0.2
    r = cfg.robot
    model = mount_travel(allowance, r.mount_stiffness, r.mount_damping, r.mount_moving_mass,
                         cfg.ball.mass, stop_deceleration=COMPLIANT_STOP_DECELERATION)  # fmt: skip
    # the plate held: no braking load, so the model (which budgets it) is above the measurement
    assert result.travel < model < result.travel + 0.02


def test_the_impact_test_command_prints_and_writes_its_table(tmp_path, capsys):
    config = tmp_path / "compliant.toml"
    config.write_text('[robot]\nend_effector = "compliant"\n')
    out = tmp_path / "impact"
    args = ["impact-test", "--config", str(config), "--speeds", "2", "--mismatches", "1",
            "--out", str(out)]  # fmt: skip
    assert main(args) == 0
    text = capsys.readouterr().out
    assert "rigid" in text and "compliant" in text
    assert (out / "impact.json").is_file() and (out / "impact.png").stat().st_size > 10_000
    assert main(["impact-test", "--mismatches", "4", "--moving-speed", "3"]) == 2
