"""The evaluation package's layout: its modules import each other at module level without a
circle, and no function is longer than a screenful or two."""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[2] / "src" / "ballcatch" / "evaluation"
MAX_FUNCTION_LINES = 120


def _modules() -> dict[str, ast.Module]:
    return {p.stem: ast.parse(p.read_text()) for p in sorted(PACKAGE.glob("*.py"))}


def _evaluation_module(node: ast.Import | ast.ImportFrom) -> list[str]:
    """The evaluation modules an import statement names."""
    if isinstance(node, ast.ImportFrom):
        if node.module == "ballcatch.evaluation":
            return [alias.name for alias in node.names]
        if node.module and node.module.startswith("ballcatch.evaluation."):
            return [node.module.split(".")[2]]
        return []
    return [a.name.split(".")[2] for a in node.names if a.name.startswith("ballcatch.evaluation.")]


def test_evaluation_modules_import_each_other_at_module_level_without_a_circle():
    modules = _modules()
    graph: dict[str, set[str]] = {}
    for name, tree in modules.items():
        graph[name] = {
            target
            for node in tree.body
            if isinstance(node, (ast.Import, ast.ImportFrom))
            for target in _evaluation_module(node)
        }
        for node in ast.walk(tree):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                lazy = [
                    target
                    for sub in ast.walk(node)
                    if isinstance(sub, (ast.Import, ast.ImportFrom))
                    for target in _evaluation_module(sub)
                ]
                assert not lazy, f"{name}.{node.name} imports {lazy} in the function"
    assert graph["campaign"] >= {"runner", "records", "report"}
    visiting, done = [], set()

    def visit(name: str) -> None:
        assert name not in visiting, f"import circle: {' -> '.join([*visiting, name])}"
        if name in done:
            return
        visiting.append(name)
        for target in sorted(graph.get(name, ())):
            visit(target)
        visiting.pop()
        done.add(name)

    for name in graph:
        visit(name)


def test_no_function_of_the_evaluation_package_is_over_the_limit():
    long = [
        f"{name}.{node.name}: {node.end_lineno - node.lineno + 1} lines"
        for name, tree in _modules().items()
        for node in ast.walk(tree)
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))
        and node.end_lineno - node.lineno + 1 > MAX_FUNCTION_LINES
    ]
    assert not long
