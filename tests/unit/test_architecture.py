"""The layers of docs/architecture.md hold: who imports whom, and no cycles.

Read from the sources with ``ast`` (nothing is imported), so a new module
that breaks a layer or closes a cycle fails here, not in a user's process.
Imports under ``if TYPE_CHECKING:`` are annotations, never executed, and
are not edges (as import-linter's ``exclude_type_checking_imports``).
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
FOLDERS = {"pathfollow": "pathfollow", "plants": "pathfollow.plants",
           "controllers": "pathfollow.controllers", "fmus": "pathfollow.fmus",
           "ssp": "pathfollow.ssp"}
_LIBRARY = {"pathfollow.plants", "pathfollow.controllers", "pathfollow.fmus", "pathfollow.ssp"}
ALLOWED = {  # layer -> the layers it may import
    "pathfollow.plants": set(),
    "pathfollow.controllers": {"pathfollow.plants"},
    "pathfollow.fmus": {"pathfollow.plants", "pathfollow.controllers"},
    "pathfollow.ssp": set(),
    "pathfollow": _LIBRARY,  # the application's modules: scenarios, runs, results, exports
    "pathfollow.sweep": {"pathfollow", *_LIBRARY},
    "pathfollow.check": {"pathfollow", *_LIBRARY},
    "pathfollow.studies": {"pathfollow", *_LIBRARY},  # research: no command imports it
    "pathfollow.cli": {"pathfollow", "pathfollow.sweep", "pathfollow.check", *_LIBRARY},
}


def _modules() -> dict[str, Path]:
    modules = {}
    for folder, package in FOLDERS.items():
        for path in (ROOT / folder).rglob("*.py"):
            rel = path.relative_to(ROOT / folder)
            if rel.parts[0] == "build":
                continue
            name = ".".join((package, *rel.with_suffix("").parts))
            modules[name.removesuffix(".__init__")] = path
    return modules


MODULES = _modules()


def _type_checking(node: ast.AST) -> bool:
    """``if TYPE_CHECKING:`` or ``if typing.TYPE_CHECKING:``."""
    test = node.test if isinstance(node, ast.If) else None
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or \
        (isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _runtime_nodes(tree: ast.AST):
    """Every node of ``tree`` except the bodies of ``if TYPE_CHECKING:`` (their ``else`` runs)."""
    pending = [tree]
    while pending:
        node = pending.pop()
        yield node
        if _type_checking(node):
            pending.extend(node.orelse)
        else:
            pending.extend(ast.iter_child_nodes(node))


def _imports(name: str, path: Path) -> set[str]:
    """Our modules that ``name`` imports (resolved to the longest known module)."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in _runtime_nodes(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")[:len(package.split(".")) - node.level + 1]
                base = ".".join([*parts, base] if base else parts)
            # "from . import car" imports the submodule, not the package's body
            subs = [f"{base}.{a.name}" for a in node.names if f"{base}.{a.name}" in MODULES]
            targets = subs if len(subs) == len(node.names) else [*subs, base]
        else:
            continue
        for target in targets:
            while target and target not in MODULES:
                target = target.rpartition(".")[0]
            if target and target != name:
                found.add(target)
    return found


GRAPH = {name: _imports(name, path) for name, path in MODULES.items()}


def _layer(module: str) -> str:
    for layer in sorted(ALLOWED, key=len, reverse=True):
        if module == layer or module.startswith(layer + "."):
            return layer
    raise AssertionError(module)


@pytest.mark.parametrize("module", sorted(MODULES))
def test_each_module_imports_only_the_layers_below(module):
    layer = _layer(module)
    wrong = sorted(t for t in GRAPH[module]
                   if _layer(t) != layer and _layer(t) not in ALLOWED[layer])
    assert wrong == [], f"{module} ({layer}) imports {wrong}"


def test_no_import_cycles():
    """Depth-first search for a back edge in the module graph."""
    state: dict[str, int] = {}  # 1 on the stack, 2 done
    stack: list[str] = []

    def visit(module: str) -> list[str] | None:
        state[module] = 1
        stack.append(module)
        for target in sorted(GRAPH[module]):
            if state.get(target) == 1:
                return stack[stack.index(target):] + [target]
            if target not in state and (cycle := visit(target)):
                return cycle
        stack.pop()
        state[module] = 2
        return None

    for module in sorted(GRAPH):
        if module not in state:
            cycle = visit(module)
            assert cycle is None, " -> ".join(cycle)


def test_the_graph_is_read():
    """The checks above see the real imports (not an empty graph)."""
    assert "pathfollow.controllers.path_law" in GRAPH["pathfollow.controllers.tfl"]
    assert "pathfollow.plants.model" in GRAPH["pathfollow.controllers.path_law"]
    assert "pathfollow.ssp.reader" in GRAPH["pathfollow.ssp.packing"]
    assert "pathfollow.sweep" in GRAPH["pathfollow.cli"]
    assert "pathfollow.plots" in GRAPH["pathfollow.compare"]
    assert "pathfollow.compare" not in GRAPH["pathfollow.plots"]  # an annotation only


def test_every_package_of_the_application_is_a_layer():
    """A new package under ``pathfollow/`` gets its place in ``ALLOWED`` on purpose
    (otherwise it would inherit the application's rules unseen)."""
    packages = {name for name, path in MODULES.items()
                if path.name == "__init__.py" and path.parent.parent == ROOT / "pathfollow"}
    assert packages == {"pathfollow.sweep", "pathfollow.check", "pathfollow.studies"}
    assert packages <= set(ALLOWED)


def test_every_package_is_installed():
    """pyproject's explicit package list names every folder with an ``__init__.py``
    (a missing one works in an editable install and breaks a wheel)."""
    import tomllib
    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
                 ["packages"])
    found = set()
    for folder, package in FOLDERS.items():
        for init in (ROOT / folder).rglob("__init__.py"):
            rel = init.parent.relative_to(ROOT / folder)
            if rel.parts and rel.parts[0] == "build":
                continue
            found.add(".".join((package, *rel.parts)))
    assert found == listed
