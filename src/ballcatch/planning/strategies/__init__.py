"""The built-in catch strategies; importing this package registers them
(`ballcatch.planning.strategy.register`). A new strategy is a new module here, imported below."""

from ballcatch.planning.strategies import direct, indirect, moving  # noqa: F401
