"""The built-in catch strategies, and the strategies of a planner's settings by name. Importing
this package registers them (`ballcatch.planning.strategy.register`). A new strategy is a new
module here, imported below."""

from __future__ import annotations

from typing import Any

from ballcatch.config import ConfigError, PlanningConfig
from ballcatch.planning.strategies import direct, indirect, moving  # noqa: F401  (registers)
from ballcatch.planning.strategy import STRATEGIES, CatchStrategy
from ballcatch.planning.strategy_sets import STRATEGY_SETS


def strategy_names(settings: PlanningConfig) -> tuple[str, ...]:
    """The strategies a planner with these settings tries, in order; unknown names are a
    `ConfigError` naming the field."""
    names = settings.strategies or STRATEGY_SETS[settings.strategy_set]
    field_name = "planning.strategies" if settings.strategies else "planning.strategy_set"
    for name in names:
        if name not in STRATEGIES:
            raise ConfigError(
                field_name, f"unknown strategy {name!r} (known: {', '.join(sorted(STRATEGIES))})"
            )
    return tuple(names)


def make_strategies(settings: PlanningConfig) -> list[CatchStrategy[Any]]:
    """One instance of each strategy of ``settings``, in order (`strategy_names`)."""
    return [STRATEGIES[name]() for name in strategy_names(settings)]
