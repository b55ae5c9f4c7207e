"""The layer order of the suite, enforced: core < tasks < baselines < runner/CLI/tables.

Every ``import`` of the suite's own packages (at module level or inside a function) must
point to the same layer or one below: ``benchmark.core`` imports nothing else of the
suite, ``tasks`` imports only the core, ``baselines`` the core and ``tasks``, and the rest
of ``benchmark`` (runner, commands, evaluation, tables) anything. ``docs/architecture.md``
draws the diagram.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LAYERS = ("benchmark.core", "tasks", "baselines", "benchmark")  # bottom to top


def layer(module: str) -> int | None:
    for rank, prefix in enumerate(LAYERS):
        if module == prefix or module.startswith(prefix + "."):
            return rank
    return None


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports(path: Path) -> list[tuple[int, str]]:
    """(line, module) of every absolute import of the suite in ``path``."""
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out.extend((node.lineno, a.name) for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.append((node.lineno, node.module))
    return [(line, m) for line, m in out if layer(m) is not None]


FILES = sorted(p for pkg in ("benchmark", "tasks", "baselines") for p in (ROOT / pkg).rglob("*.py"))


@pytest.mark.parametrize("path", FILES, ids=lambda p: str(p.relative_to(ROOT)))
def test_no_upward_import(path):
    own = layer(module_name(path))
    upward = [f"line {line}: {m}" for line, m in imports(path) if layer(m) > own]
    assert not upward, f"{module_name(path)} ({LAYERS[own]}) imports a higher layer: {upward}"


def test_the_check_sees_upward_imports(tmp_path):
    probe = tmp_path / "probe.py"
    probe.write_text(
        "import numpy\nfrom baselines.agents import build\n\n\n"
        "def f():\n    from benchmark import evaluation\n"
    )
    found = imports(probe)
    assert found == [(2, "baselines.agents"), (6, "benchmark")]
    assert [layer(m) > layer("tasks.probe") for _, m in found] == [True, True]
    assert layer("benchmark.core.config") < layer("tasks") < layer("baselines") < layer("benchmark")
