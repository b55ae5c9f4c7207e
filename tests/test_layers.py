"""The layer order of the suite, enforced: core < tasks < baselines < runner/CLI/tables.

Every ``import`` of the suite's own packages (at module level or inside a function) must
point to the same layer or one below: ``benchmark.core`` imports nothing else of the
suite, ``tasks`` imports only the core, ``baselines`` the core and ``tasks``, and the rest
of ``benchmark`` (runner, commands, evaluation, tables) anything. ``docs/architecture.md``
draws the diagram.
"""

from __future__ import annotations

import ast
import functools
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


# --- no import cycles, no command importing another, module-top imports of cheap modules

#: Third-party packages slow to import (or needing a GPU/renderer stack): a suite module
#: that imports one at module level is imported lazily, inside the function that needs it.
HEAVY = frozenset(
    {
        *("torch", "torchvision", "mani_skill", "sapien", "pybullet", "miniworld", "pyglet"),
        *("lerobot", "kornia", "cv2", "matplotlib", "submitit", "datasets", "mcap"),
        *("mcap_protobuf", "safetensors", "gymnasium", "pandas", "pyarrow", "scipy"),
    }
)
MODULES = {module_name(p): p for p in FILES}


def owner(name: str) -> str | None:
    """The suite module that ``import name`` loads (``a.b.c`` -> ``a.b`` if ``c`` is a name)."""
    while name and name not in MODULES:
        name = name.rpartition(".")[0]
    return name or None


def targets(node: ast.Import | ast.ImportFrom) -> list[str]:
    """Every name an import statement loads, as dotted names (for ``from m import x``: ``m.x``)."""
    if isinstance(node, ast.Import):
        return [a.name for a in node.names]
    if node.level or not node.module:
        return []
    return [f"{node.module}.{a.name}" for a in node.names]


def graph(files: dict[str, Path]) -> dict[str, set[str]]:
    """Module -> the suite modules it imports anywhere (module level or in a function)."""
    out = {}
    for mod, path in files.items():
        tree = ast.parse(path.read_text(), str(path))
        deps = {
            owner(t)
            for n in ast.walk(tree)
            if isinstance(n, ast.Import | ast.ImportFrom)
            for t in targets(n)
        }
        out[mod] = {d for d in deps if d and d != mod}
    return out


def cycles(g: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on, found = {}, {}, [], set(), []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(g.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                found.append(sorted(comp))

    for v in sorted(g):
        if v not in index:
            visit(v)
    return found


def test_no_import_cycles():
    assert cycles(graph(MODULES)) == [], "import cycles (break them by moving the shared code down)"


def test_cycle_check_finds_a_cycle():
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_no_command_imports_another_command():
    g = graph(MODULES)
    bad = [
        (m, d)
        for m, deps in g.items()
        for d in deps
        if d.startswith("benchmark.commands.")
        and m not in ("benchmark.cli",)
        and m != "benchmark.commands"
    ]
    assert bad == [], "commands share code through a module below them, not each other"


@functools.cache
def top_level_names(mod: str) -> tuple[str, ...]:
    """Every dotted name ``mod`` imports at module level."""
    names = []
    for node in ast.parse(MODULES[mod].read_text()).body:
        if isinstance(node, ast.Import | ast.ImportFrom):
            names += targets(node) + ([node.module] if isinstance(node, ast.ImportFrom) else [])
    return tuple(n for n in names if n)


@functools.cache
def heavy(mod: str) -> bool:
    """Whether importing ``mod`` imports a :data:`HEAVY` package at module level (cycles
    are refused by ``test_no_import_cycles``; the guard below only keeps this finite)."""
    if mod in _VISITING:
        return False
    _VISITING.add(mod)
    try:
        # importing a.b.c runs a/__init__.py and a/b/__init__.py first (tasks/__init__.py
        # registers the tasks with gymnasium)
        parents = [".".join(mod.split(".")[:k]) for k in range(1, mod.count(".") + 1)]
        if any(p in MODULES and heavy(p) for p in parents):
            return True
        for name in top_level_names(mod):
            dep = owner(name)
            if name.split(".")[0] in HEAVY or (dep and dep != mod and heavy(dep)):
                return True
        return False
    finally:
        _VISITING.discard(mod)


_VISITING: set[str] = set()


def test_suite_modules_that_import_fast_are_imported_at_module_top():
    local = []
    for path in MODULES.values():
        for fn in ast.walk(ast.parse(path.read_text(), str(path))):
            if not isinstance(fn, ast.FunctionDef | ast.AsyncFunctionDef):
                continue
            for node in ast.walk(fn):
                if isinstance(node, ast.Import | ast.ImportFrom):
                    deps = {owner(t) for t in targets(node)} - {None}
                    if deps and not any(heavy(d) for d in deps):
                        local.append(f"{path.relative_to(ROOT)}:{node.lineno}")
    assert local == [], "import these at module top (they import nothing heavy)"
