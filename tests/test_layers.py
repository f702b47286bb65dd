"""The package's architecture: imports point down the layers of docs/index.md, with no cycle.

Every import of every module of ``marl_gn`` is read from its source: top-level imports, imports
inside functions and ``TYPE_CHECKING`` blocks, and ``importlib.import_module`` with a literal or
f-string name. ``from P import name`` counts as an import of ``P.name`` when that is a module.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import marl_gn

ROOT = Path(marl_gn.__file__).parent
BASE = {
    "marl_gn",
    "marl_gn.keys",
    "marl_gn.io",
    "marl_gn.errors",
    "marl_gn.interrupts",
    "marl_gn.compat",
}
"""Leaf modules any layer may import: the version, TensorDict key names, atomic file writes, the
expected errors, the interrupt on SIGINT/SIGTERM, the private names of torch and TorchRL (for the
layers that use those libraries)."""
FACADE = {"marl_gn": {"marl_gn.control.export"}}
"""The package root's public shortcuts (``marl_gn.load_policy``, ``policy_env``,
``export_policy``): imported by ``__getattr__`` on first access, never when ``marl_gn`` is
imported (tested below), so the root stays a leaf of :data:`BASE` and these edges make no cycle."""
LAYERS: dict[str, set[str]] = {
    "marl_gn.config": set(),
    "marl_gn.runs": {"marl_gn.config"},
    "marl_gn.graph": set(),
    "marl_gn.envs": set(),
    "marl_gn.modules": {"marl_gn.graph"},
    "marl_gn.control": {
        "marl_gn.config",
        "marl_gn.runs",
        "marl_gn.graph",
        "marl_gn.envs",
        "marl_gn.modules",
    },
    "marl_gn.prediction": {  # the expert of action prediction is a trained control policy
        "marl_gn.config",
        "marl_gn.runs",
        "marl_gn.graph",
        "marl_gn.envs",
        "marl_gn.modules",
        "marl_gn.control",
    },
    "marl_gn.pipeline": {"marl_gn.config", "marl_gn.runs", "marl_gn.control", "marl_gn.prediction"},
    "marl_gn.analysis": {"marl_gn.config", "marl_gn.runs", "marl_gn.prediction"},
    "marl_gn.sweep": {
        "marl_gn.config",
        "marl_gn.runs",
        "marl_gn.analysis",
        "marl_gn.control",
        "marl_gn.prediction",
        "marl_gn.pipeline",
    },
    "marl_gn.commands": {
        "marl_gn.config",
        "marl_gn.runs",
        "marl_gn.graph",
        "marl_gn.envs",
        "marl_gn.modules",
        "marl_gn.control",
        "marl_gn.prediction",
        "marl_gn.pipeline",
        "marl_gn.analysis",
        "marl_gn.sweep",
    },
    "marl_gn.cli": {"marl_gn.config", "marl_gn.commands"},
    "marl_gn.cli_reference": {"marl_gn.cli", "marl_gn.commands"},
}
"""Each layer and the layers it may import (besides itself and :data:`BASE`)."""


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {module_name(p): p for p in sorted(ROOT.rglob("*.py"))}


def _is_module(name: str) -> bool:
    return name in MODULES


def _dynamic_target(call: ast.Call) -> str | None:
    """The module named by ``importlib.import_module(...)``: a literal, or an f-string's prefix."""
    arg = call.args[0] if call.args else None
    if isinstance(arg, ast.Constant) and isinstance(arg.value, str):
        return arg.value
    if isinstance(arg, ast.JoinedStr) and arg.values and isinstance(arg.values[0], ast.Constant):
        return str(arg.values[0].value).rstrip(".")
    return None


def imports_of(module: str) -> set[str]:
    """The ``marl_gn`` modules that ``module`` imports, anywhere in its source."""
    path = MODULES[module]
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*anchor, *([base] if base else [])])
            for alias in node.names:
                sub = f"{base}.{alias.name}"
                found.add(sub if _is_module(sub) else base)
        elif isinstance(node, ast.Call) and (
            (isinstance(node.func, ast.Attribute) and node.func.attr == "import_module")
            or (isinstance(node.func, ast.Name) and node.func.id in ("import_module", "__import__"))
        ):
            target = _dynamic_target(node)
            assert target is not None, f"{module}: an import by a name this test cannot read"
            found.add(target)
    return {m for m in found if m == "marl_gn" or m.startswith("marl_gn.")}


def layer_of(module: str) -> str:
    if module in BASE:
        return module
    for layer in sorted(LAYERS, key=len, reverse=True):
        if module == layer or module.startswith(layer + "."):
            return layer
    raise AssertionError(f"{module} belongs to no layer: add it to LAYERS in {__file__}")


def test_every_module_belongs_to_a_layer():
    for module in MODULES:
        layer_of(module)


@pytest.mark.parametrize("module", sorted(MODULES))
def test_imports_point_down(module):
    layer = layer_of(module)
    allowed = {layer, *BASE, *LAYERS.get(layer, ())}
    for target in sorted(imports_of(module) - FACADE.get(module, set())):
        assert target in MODULES or any(target.startswith(p + ".") for p in MODULES), (
            f"{module} imports {target}, which does not exist"
        )
        assert layer_of(target) in allowed, (
            f"{module} (layer {layer}) imports {target} (layer {layer_of(target)}): "
            f"{layer} may import {', '.join(sorted(allowed - {layer}))}"
        )


def test_no_import_cycle():
    graph = {
        m: {t for t in imports_of(m) - FACADE.get(m, set()) if t in MODULES and t != m}
        for m in MODULES
    }
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    path: list[str] = []

    def visit(m: str) -> None:
        state[m] = 1
        path.append(m)
        for t in sorted(graph[m]):
            if state.get(t) == 1:
                cycle = [*path[path.index(t) :], t]
                raise AssertionError("import cycle: " + " -> ".join(cycle))
            if t not in state:
                visit(t)
        path.pop()
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m)


def test_the_roots_shortcuts_are_imported_on_first_use_only():
    import subprocess
    import sys

    code = (
        "import sys, marl_gn; before = 'marl_gn.control' in sys.modules; "
        "marl_gn.load_policy; print(before, 'marl_gn.control.export' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "True"]
    assert imports_of("marl_gn") == FACADE["marl_gn"]


def test_the_reader_sees_imports_inside_functions_and_by_name(tmp_path):
    """The checks above would pass vacuously if the reader missed these forms."""
    assert "marl_gn.analysis.plots" in imports_of("marl_gn.commands.train")  # inside run()
    assert {"marl_gn.commands.show", "marl_gn.commands.sweep"} <= imports_of("marl_gn.cli")


def test_no_library_file_over_600_lines():
    """A smell detector, not a goal (STYLE.md point 9): a file is split along its concepts, and
    one past 600 lines is likely to hold two."""
    long = {m: n for m, p in MODULES.items() if (n := len(p.read_text().splitlines())) > 600}
    assert not long, f"files over 600 lines: {long}"


def test_the_training_loop_reads_in_one_screen():
    """``control.train`` is its four named steps (build, restore, loop, finish), not their code."""
    import inspect

    from marl_gn.control.trainer import train

    assert len(inspect.getsource(train).splitlines()) < 60
