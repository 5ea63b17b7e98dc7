"""The architecture as the imports say it: no import circle, and no module importing upward.

Every ``import`` and ``from ... import`` counts, the ones inside functions too (a lazy import is
still a dependency). Layers, bottom up: the simulator package, the controller package, then the
evolution package's subpackages in :data:`EVOLUTION_LAYERS` order. A module may import its own
layer or a lower one; inside a layer the modules must form no circle.
"""

from __future__ import annotations

import ast
from collections.abc import Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("vsr_sim_pkg", "vsr_controller_pkg", "vsr_evolution_pkg")
#: vsr_evolution_pkg's layers, bottom up (the first dotted part after the package name).
EVOLUTION_LAYERS = (
    "analysis",
    "evolution",
    "experiments",
    "graph",
    "workflows",
    "cli",
)


def _modules() -> dict[str, Path]:
    found = {}
    for package in PACKAGES:
        base = ROOT / package
        for path in sorted((base / package).rglob("*.py")):
            parts = list(path.relative_to(base).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            found[".".join(parts)] = path
    return found


MODULES = _modules()


def _resolve(module: str, node: ast.ImportFrom) -> str:
    if node.level == 0:
        return node.module or ""
    package = module.split(".")
    if MODULES[module].name != "__init__.py":
        package = package[:-1]
    base = package[: len(package) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def _imports(module: str, source: str | None = None) -> Iterator[str]:
    """The project modules ``module`` (its file, or ``source``) imports (the longest known
    prefix of each name)."""
    if source is None:
        source = MODULES[module].read_text()
    tree = ast.parse(source, filename=str(MODULES[module]))
    for node in ast.walk(tree):
        names: list[str] = []
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            target = _resolve(module, node)
            names = [f"{target}.{alias.name}" for alias in node.names] + [target]
        for name in names:
            parts = name.split(".")
            while parts and ".".join(parts) not in MODULES:
                parts.pop()
            if parts and ".".join(parts) != module:
                yield ".".join(parts)


GRAPH = {module: sorted(set(_imports(module))) for module in MODULES}


def _rank(module: str) -> tuple[int, int]:
    parts = module.split(".")
    package = PACKAGES.index(parts[0])
    if parts[0] != "vsr_evolution_pkg" or len(parts) == 1:
        return package, 0 if len(parts) > 1 or parts[0] != "vsr_evolution_pkg" else -1
    return package, EVOLUTION_LAYERS.index(parts[1])


def test_every_subpackage_of_vsr_evolution_pkg_has_a_layer() -> None:
    tops = {m.split(".")[1] for m in MODULES if m.startswith("vsr_evolution_pkg.")}
    assert tops <= set(EVOLUTION_LAYERS), f"no layer for {sorted(tops - set(EVOLUTION_LAYERS))}"


@pytest.mark.parametrize("module", sorted(MODULES))
def test_no_module_imports_from_a_higher_layer(module: str) -> None:
    upward = [
        target
        for target in GRAPH[module]
        if _rank(target) > _rank(module) and target != module.rsplit(".", 1)[0]
    ]
    assert not upward, f"{module} imports from a higher layer: {upward}"


def test_no_import_circle() -> None:
    state: dict[str, int] = {}  # 1 = on the current path, 2 = done
    path: list[str] = []

    def visit(module: str) -> None:
        state[module] = 1
        path.append(module)
        for target in GRAPH[module]:
            if state.get(target) == 1:
                circle = [*path[path.index(target) :], target]
                pytest.fail("import circle: " + " -> ".join(circle))
            if target not in state:
                visit(target)
        path.pop()
        state[module] = 2

    for module in sorted(MODULES):
        if module not in state:
            visit(module)


def test_the_checker_sees_lazy_relative_and_package_imports() -> None:
    """The rules are only as good as the import reader: it must see every form of import."""
    module = "vsr_evolution_pkg.evolution.runs"
    source = (
        "import vsr_sim_pkg.world\n"
        "from . import es\n"
        "from .settings import RUN_SETTINGS\n"
        "from vsr_evolution_pkg.experiments import specs\n"
        "def f():\n    from vsr_evolution_pkg.cli.common import print_json\n"
    )
    found = set(_imports(module, source))
    assert found == {
        "vsr_sim_pkg.world",
        "vsr_evolution_pkg.evolution.es",
        "vsr_evolution_pkg.evolution.settings",
        "vsr_evolution_pkg.experiments.specs",
        "vsr_evolution_pkg.cli.common",
        "vsr_evolution_pkg.evolution",
        "vsr_evolution_pkg.experiments",
    }
    assert _rank("vsr_evolution_pkg.cli.common") > _rank(module) > _rank("vsr_sim_pkg.world")
