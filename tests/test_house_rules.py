"""The house's rules, checked over the whole package: no function longer than a screenful or two,
and one validation system (every pydantic model of ballcatch on the inputs' base)."""

from __future__ import annotations

import ast
import importlib
import inspect
import pkgutil
from pathlib import Path

import pydantic

import ballcatch
from ballcatch.config import InputModel

SRC = Path(ballcatch.__file__).parent
MAX_FUNCTION_LINES = 120


def test_no_function_in_the_package_is_over_120_lines():
    long = [
        f"{path.relative_to(SRC)}:{node.name} ({node.end_lineno - node.lineno + 1} lines)"
        for path in sorted(SRC.rglob("*.py"))
        for node in ast.walk(ast.parse(path.read_text()))
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))
        and node.end_lineno - node.lineno + 1 > MAX_FUNCTION_LINES
    ]
    assert not long, long


def test_every_validated_model_is_an_input_model():
    """Scenario sections, throws, distributions, strategy settings and run records alike: one
    base (frozen, unknown fields refused, errors read as one line)."""
    found, stray = [], []
    for module in pkgutil.walk_packages(ballcatch.__path__, "ballcatch."):
        if module.name.endswith("__main__"):
            continue
        for _, cls in inspect.getmembers(importlib.import_module(module.name), inspect.isclass):
            if issubclass(cls, pydantic.BaseModel) and cls.__module__.startswith("ballcatch."):
                (found if issubclass(cls, InputModel) else stray).append(cls.__qualname__)
    assert len(found) > 20  # the scenario's sections alone are a dozen
    assert not stray, stray
