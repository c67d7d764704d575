"""The balancing on the compliant mount within the joints' limits: two `paper` throws (seed 1,
indices 2 and 6 of ``ballcatch campaign --n 16 --seed 1``) whose balancing offsets asked joint 4
for up to 1.6 times its speed limit (the supervisor stopped the catch) and drove joint 5 into
its joint stop. Now the balanced reference stays within ``balance_speed_fraction`` of every
speed limit (or the plan's own speed), the supervisor does not trip and the truth shows no
violation: for each throw as the campaign drew it and moved by up to 1 mm and 1 cm/s (a
property of the catch, not of one trajectory's last bits). Throw 2's balancing needs the
limiter in every version of it (57-60 limited periods measured), throw 6's seldom (0-2)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ballcatch.config import load_config, replace
from ballcatch.control.catcher import Catcher
from ballcatch.evaluation.campaign import episode_seed
from ballcatch.evaluation.perturbed import perturbed
from ballcatch.sim.episode import run_episode
from ballcatch.sim.throws import throw_from_dict

COMPLIANT = Path(__file__).resolve().parents[2] / "configs" / "compliant.toml"
THROWS = {  # index in the campaign: the throw
    2: {
        "position": [0.5965737824895017, 2.314924965077547, 1.2371895764149257],
        "velocity": [-0.15647731876206766, -3.3031365943899615, 2.8716666113272025],
    },
    6: {
        "position": [0.6440470880441005, 2.3074523736769756, 1.3013707858622816],
        "velocity": [-0.2481595567188888, -2.258438033691685, 4.025708963122998],
    },
}


class _Watched(Catcher):
    """Keeps every reference the supervisor is shown, with the plan's own speeds."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.seen: list[tuple[float, np.ndarray, np.ndarray]] = []
        supervise = self.safety.supervise

        def watched(sensors, q_d, qd_d, output, expecting=False):
            plan_qd = self.reference(sensors.t)[1]
            self.seen.append((sensors.t, np.array(qd_d), np.array(plan_qd)))
            return supervise(sensors, q_d, qd_d, output, expecting)

        self.safety.supervise = watched


@pytest.mark.parametrize("moved", [False, True], ids=["as-drawn", "moved"])
@pytest.mark.parametrize("index", sorted(THROWS))
def test_the_compliant_catch_balances_within_the_speed_limits_and_does_not_trip(
    lut_table, index, moved
):
    cfg = load_config(COMPLIANT)
    assert cfg.safety.enabled  # the supervisor on, as in every episode
    seconds = 1.4  # the catch (0.66 / 0.87 s) and half a second of balancing and more
    cfg = replace(cfg, catching=replace(cfg.catching, duration=seconds, max_duration=seconds))
    throw = throw_from_dict(THROWS[index], "throw")
    if moved:
        throw = perturbed(throw, np.random.default_rng([index, 1]), 1e-3, 1e-2)
    made: list[_Watched] = []

    def make(*args):
        made.append(_Watched(*args))
        return made[-1]

    episode = run_episode(cfg, throw, seed=episode_seed(1, index), perception="projected",
                          table=lut_table, make_catcher=make)  # fmt: skip
    r = episode.result
    (catcher,) = made
    # the ball met and on the plate (0.19-0.69 s of the 1.4 s measured)
    assert r.t_c is not None and r.details["longest_on_plate_s"] > 0.1
    safety = r.safety
    assert safety["tripped"] is False and safety["first_event"] is None
    assert set(safety["checks"].values()) == {0}
    assert safety["violations"] == 0  # joint 5 stays out of its stop (judged on the truth)
    # the balanced reference: within 0.95 of every speed limit, or the plan's own speed
    limits = catcher.robot.velocity_limits
    fraction = cfg.catching.balance_speed_fraction
    balancing = [(qd, plan) for t, qd, plan in catcher.seen if t >= r.t_c]
    assert len(balancing) > 300
    qd = np.array([b[0] for b in balancing])
    plan = np.array([b[1] for b in balancing])
    allowed = np.maximum(fraction * limits, np.abs(plan)) + 1e-9
    assert np.all(np.abs(qd) <= allowed)
    assert np.max(np.abs(qd) / limits) < 1.0
    if index == 2:
        assert catcher.balancer.limited_periods > 10  # (it was needed)
