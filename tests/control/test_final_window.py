"""The approach's final window: refinements every ``final_replan_period`` over the last
``final_window`` before the catching contact, else every ``replan_period``."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from ballcatch.config import ConfigError, ScenarioConfig, config_from_dict, config_to_dict, replace
from ballcatch.control.catcher import Catcher
from ballcatch.planning.plan import CatchPlan, Contact, ContactKind


def _plan(t_catch: float) -> CatchPlan:
    zero = np.zeros(3)
    catch = Contact(ContactKind.CATCH, t_catch, zero, np.array([0.0, 0.0, 1.0]), zero, zero)
    return CatchPlan(strategy="direct", t_plan=0.0, contacts=(catch,))


@pytest.mark.parametrize(
    ("window", "t", "period"),
    [(0.0, 0.95, 0.05), (0.1, 0.85, 0.05), (0.1, 0.95, 0.01), (0.1, 1.05, 0.05)],
)
def test_the_period_shortens_only_inside_the_window(window, t, period):
    cfg = ScenarioConfig()
    cfg = replace(cfg, catching=replace(cfg.catching, final_window=window))
    catcher = SimpleNamespace(cfg=cfg)
    assert Catcher._replan_period(catcher, t, _plan(1.0)) == pytest.approx(period)


def test_a_final_period_must_be_positive():
    data = config_to_dict(ScenarioConfig())
    data["catching"]["final_replan_period"] = 0.0
    with pytest.raises(ConfigError, match=r"catching\.final_replan_period"):
        config_from_dict(data)
