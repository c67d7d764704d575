"""The named strategy sets: which strategies each tries, in order, and the planner settings it
fixes. The one place their names are written; the scenario's ``planning.strategy_set`` choices,
`ballcatch.planning.strategy.STRATEGY_SETS` and `SET_SETTINGS` all come from here."""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType

#: Named strategy sets, tried in order; the first is the scenario's default.
STRATEGY_SETS: Mapping[str, tuple[str, ...]] = MappingProxyType(
    {
        "default": ("moving", "direct"),
        "paper": ("direct", "indirect"),
    }
)

#: Settings a strategy set brings (the paper's planner is the paper's, whatever the defaults
#: beyond it are): `ballcatch.config.PlanningConfig` takes them, when ``strategies`` is not
#: given, for the fields the scenario does not set. The paper's planner tries all its 10
#: candidates per strategy and gets the time that takes.
SET_SETTINGS: Mapping[str, Mapping[str, object]] = MappingProxyType(
    {
        "default": MappingProxyType({}),
        "paper": MappingProxyType(
            {
                # its plans take 30-70 ms on this machine (benchmarks/planning.py): they wait
                "budget": 0.1,
                "min_stop_time": 0.0,
                "stop_shapes": ("cartesian",),
                "max_builds": 10,
                "candidates": 10,
                "torque_dt": 0.01,
                "free_turn": False,
                "range_margin": 0.0,  # none in the paper (it would cost 10 of its 109 first plans)
            }
        ),
    }
)
