"""The package's structure: no import cycles, imports only down the layers, installed packages.

Layers, lowest first (issue 12): the base (errors, files, runtime settings, the process pool,
recorded paths, data products, the thesis's published values) <- model <- loop <- data /
nonparametric / sensors <- estimation <- plots <- thesis (problem builders, reproduction) /
batch / problem files <- cli. A module may import from its own layer or below. Every ``import``
counts, at module level or inside a function.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest
from setuptools import find_packages

ROOT = Path(__file__).resolve().parents[1]

BASE = {"bikeopt", "bikeopt.errors", "bikeopt.io", "bikeopt.limits", "bikeopt.runtime",
        "bikeopt.parallel", "bikeopt.portable", "bikeopt.products", "bikeopt.temporaries",
        "bikeopt.cache", "bikeopt.thesis", "bikeopt.thesis.published"}
LAYERS = [("base", None), ("model", "bikeopt.model"), ("loop", "bikeopt.loop"),
          ("data", ("bikeopt.data", "bikeopt.nonparametric", "bikeopt.sensors")),
          ("estimation", "bikeopt.estimation"), ("plots", "bikeopt.plots"),
          ("thesis/batch", ("bikeopt.thesis", "bikeopt.batch", "bikeopt.problems")),
          ("cli", "bikeopt.cli")]


def layer(module: str) -> int:
    """Rank of a module's layer (0 = base)."""
    if module in BASE:
        return 0
    for rank, (_, prefixes) in enumerate(LAYERS):
        if prefixes is None:
            continue
        for prefix in (prefixes,) if isinstance(prefixes, str) else prefixes:
            if module == prefix or module.startswith(prefix + "."):
                return rank
    raise AssertionError(f"{module} is in no layer of tests/test_layers.py")


def modules() -> dict[str, Path]:
    """Every module of bikeopt and of the problem files (installed as bikeopt.problems)."""
    found = {}
    for path in sorted((ROOT / "bikeopt").rglob("*.py")):
        parts = path.relative_to(ROOT).with_suffix("").parts
        found[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    for path in sorted((ROOT / "problems").glob("*.py")):
        stem = path.stem
        found["bikeopt.problems" + ("" if stem == "__init__" else f".{stem}")] = path
    return found


def imports(module: str, path: Path, known: set) -> set[str]:
    """The bikeopt modules ``module`` imports (submodules resolved, packages as themselves)."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [f"{node.module}.{a.name}" if f"{node.module}.{a.name}" in known
                     else node.module for a in node.names]
        else:
            continue
        out.update(n for n in names if n in known and n != module)
    return out


GRAPH = {m: imports(m, p, set(modules())) for m, p in modules().items()}


def test_every_module_has_a_layer():
    for module in GRAPH:
        layer(module)


def test_imports_go_down_the_layers():
    against = [f"{m} ({LAYERS[layer(m)][0]}) imports {d} ({LAYERS[layer(d)][0]})"
               for m, deps in sorted(GRAPH.items()) for d in sorted(deps) if layer(d) > layer(m)]
    assert not against, "\n".join(against)


def test_no_import_cycles():
    # Tarjan's strongly connected components: any component of more than one module is a cycle.
    index, low, stack, on, cycles = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in GRAPH[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            part = []
            while True:
                w = stack.pop()
                on.discard(w)
                part.append(w)
                if w == v:
                    break
            if len(part) > 1:
                cycles.append(sorted(part))

    for v in sorted(GRAPH):
        if v not in index:
            visit(v)
    assert not cycles, cycles


def test_the_layer_check_can_fail():
    # A model module importing the estimation layer is reported.
    assert layer("bikeopt.estimation.fit") > layer("bikeopt.model.riders")
    with pytest.raises(AssertionError):
        layer("bikeopt.nowhere")


def test_the_package_list_of_pyproject_names_every_package():
    tomllib = pytest.importorskip("tomllib")  # Python 3.11+
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    found = find_packages(str(ROOT), include=["bikeopt*"]) + ["bikeopt.problems"]
    assert sorted(config["packages"]) == sorted(found)
    assert config["package-dir"] == {"bikeopt.problems": "problems"}

