"""The library's layout: no import cycle (imports inside functions included), and the layers import downwards."""

import ast
from pathlib import Path

import pytest

LIB = Path(__file__).resolve().parents[1] / "carl_lib"


def module_name(path: Path) -> str:
    parts = path.relative_to(LIB.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {module_name(p): p for p in LIB.rglob("*.py")}


def imports_of(path: Path) -> set[str]:
    """Every carl_lib module a file imports, at the top or inside functions."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [
                f"{node.module}.{a.name}" if f"{node.module}.{a.name}" in MODULES else node.module for a in node.names
            ]
        else:
            continue
        found.update(n for n in names if n.split(".")[0] == "carl_lib")
    return found


GRAPH = {name: imports_of(path) & set(MODULES) for name, path in MODULES.items()}


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module, or a module importing itself."""
    index, low, stack, on_stack, out = {}, {}, [], set(), []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1 or v in graph[v]:
                out.append(sorted(component))

    for v in graph:
        if v not in index:
            visit(v)
    return out


def test_cycle_finder_finds_a_cycle():
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_no_import_cycle():
    assert cycles(GRAPH) == []


@pytest.mark.parametrize(
    "lower",
    [
        "carl_lib.sim",
        "carl_lib.controllers",
        "carl_lib.evaluation",
        "carl_lib.congestion",
        "carl_lib.perturbation",
        "carl_lib.models",
    ],
)
def test_lower_layers_never_import_rl(lower):
    offenders = {
        m: sorted(i for i in deps if i.startswith(("carl_lib.rl", "carl_lib.authors")))
        for m, deps in GRAPH.items()
        if m.startswith(lower)
    }
    assert {m: d for m, d in offenders.items() if d} == {}


def test_config_imports_nothing_of_the_library():
    inside = {m for m in MODULES if m.startswith("carl_lib.config")}
    assert inside == {"carl_lib.config", "carl_lib.config.sections", "carl_lib.config.loader", "carl_lib.config.reads"}
    # the limits every reader shares (carl_lib.limits) are a leaf: the loader's bounds are theirs
    assert set().union(*(GRAPH[m] for m in inside)) <= inside | {"carl_lib.limits"}
    assert GRAPH["carl_lib.limits"] == set()
    assert GRAPH["carl_lib.config.sections"] <= {"carl_lib.limits"}  # the sections know nothing of files


PACKAGES = sorted(p.name for p in LIB.iterdir() if (p / "__init__.py").is_file())


def package_of(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and parts[1] in PACKAGES else None


BASE = {"config"}
"""What every package may import: the profiles' sections and loader, which import nothing of the library."""
PACKAGE_GRAPH = {
    package: {package_of(d) for m, deps in GRAPH.items() if package_of(m) == package for d in deps}
    - {package, None, *BASE}
    for package in PACKAGES
}

PACKAGE_ARROWS = {
    "config": set(),
    "controllers": set(),
    "models": set(),
    "perturbation": set(),
    "sim": {"controllers", "perturbation"},
    "congestion": {"models", "sim"},
    "i24": {"sim"},
    "evaluation": {"controllers", "models", "perturbation", "sim"},
    "reporting": {"controllers", "evaluation", "sim"},  # sim: HBEFA3's fuel formula, for FLOW's speeds
    "authors": {"congestion", "models", "sim"},  # models: the MLP files' checks, for their converted networks
    "rl": {"authors", "congestion", "controllers", "evaluation", "sim"},
    "stages": {
        "authors",
        "congestion",
        "controllers",
        "evaluation",
        "perturbation",
        "reporting",
        "rl",
    },  # authors: FLOW
    # windows; congestion: the classifier a shipped set of policies trained with
}
"""The packages' order: each imports exactly these packages of the library (and its top-level modules). A new
arrow is a decision: name it here."""


def test_packages_import_only_the_packages_named_below_them():
    assert set(PACKAGES) == set(PACKAGE_ARROWS)
    assert PACKAGE_GRAPH == PACKAGE_ARROWS


def test_no_package_cycle():
    assert cycles(PACKAGE_GRAPH) == []
    assert cycles({**PACKAGE_GRAPH, "sim": PACKAGE_GRAPH["sim"] | {"rl"}}) != []  # the finder sees one


def test_only_the_stages_know_the_notebooks_products():
    """Below :mod:`carl_lib.stages` the library takes files as arguments: no package module imports
    ``carl_lib.products`` (where the notebooks' products live) or names a notebook's folder."""
    import re

    notebook = re.compile(r"\b0[1-8]_[a-z_]+\b")  # a notebook folder, e.g. 06_rv_training
    below = [m for m in MODULES if package_of(m) not in (None, "stages")]
    assert below and {m for m in below if "carl_lib.products" in GRAPH[m]} == set()
    assert {m for m in below if notebook.search(MODULES[m].read_text())} == set()


SIMULATING = {
    "carl_lib.evaluation.grid",
    "carl_lib.evaluation.rollout",
    "carl_lib.evaluation.sweep",
    "carl_lib.sim.ring",
    "carl_lib.sim.control",
    "carl_lib.sim.sumo_ring",
    "carl_lib.sim.twin_ring",
}
"""What runs rings: the grid, the rollouts, the simulators."""


def test_reporting_draws_and_tabulates_and_never_simulates():
    """Rings run in the stages and below; reporting takes their records (a module may import a formula, e.g. the
    fuel model, not a simulator)."""
    reporting = [m for m in MODULES if package_of(m) == "reporting"]
    assert reporting and {m: GRAPH[m] & SIMULATING for m in reporting if GRAPH[m] & SIMULATING} == {}
    assert {m for m in reporting if "rl" in {package_of(d) for d in GRAPH[m]}} == set()
