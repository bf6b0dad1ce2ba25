"""The package's imports run one way, folder by folder: kernels -> core -> sim -> io -> sweeps -> live -> app
-> envs -> cli.

Read from the source with `ast` (nothing is imported): every import of a
module of the package must point to a layer at or below its own, the runtime
imports must form no cycle, viser is imported only by the UI (``app/``), and
an import inside a function is allowed only where a comment on its line or
the line above says ``deferred`` (and why). The test prints the graph.
"""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent.parent / "octarm_app"

# Layers, bottom first; a module may import its own layer and those below.
LAYERS = (
    ("kernels", ("octarm_app.kernels",)),
    ("core", ("octarm_app._version", "octarm_app.core")),
    ("sim", ("octarm_app.sim",)),
    ("io", ("octarm_app.io",)),
    ("sweeps", ("octarm_app.sweeps",)),
    ("fitting", ("octarm_app.fitting",)),
    ("live", ("octarm_app.live",)),
    ("app", ("octarm_app.app",)),
    ("envs", ("octarm_app.envs",)),  # Gymnasium environments; their browser view is the app's scene
    ("cli", ("octarm_app.cli", "octarm_app.__main__")),
    ("package", ("octarm_app",)),  # the root's public API may gather from every layer
)
UI_ONLY = ("viser",)


def module_name(path: Path, package: Path = PACKAGE) -> str:
    parts = path.relative_to(package.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def layer_of(module: str) -> int:
    best, rank = -1, None
    for i, (_, prefixes) in enumerate(LAYERS):
        for prefix in prefixes:
            if (module == prefix or module.startswith(prefix + ".")) and len(prefix) > best:
                best, rank = len(prefix), i
    assert rank is not None, f"{module} is in no layer: add it to LAYERS"
    return rank


def _resolve(module: str, is_package: bool, node: ast.ImportFrom) -> list[str]:
    if node.level == 0:
        base = node.module or ""
    else:
        parts = module.split(".")
        if not is_package:
            parts = parts[:-1]
        parts = parts[: len(parts) - (node.level - 1)]
        base = ".".join(parts + ([node.module] if node.module else []))
    if node.module is None:  # from . import a, b: each name is a module
        return [f"{base}.{alias.name}" for alias in node.names]
    return [base]


def _type_checking_nodes(tree: ast.Module) -> set[int]:
    ids = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            ids.update(id(n) for n in ast.walk(node))
    return ids


def collect():
    """(runtime module-level edges, function-level imports without a reason, external imports)."""
    edges: dict[str, set[str]] = {}
    undeferred: list[str] = []
    external: list[tuple[str, str]] = []
    for path in sorted(PACKAGE.rglob("*.py")):
        module = module_name(path)
        text = path.read_text()
        lines = text.splitlines()
        tree = ast.parse(text)
        skip = _type_checking_nodes(tree)
        in_function = {
            id(n)
            for f in ast.walk(tree)
            if isinstance(f, (ast.FunctionDef, ast.AsyncFunctionDef))
            for n in ast.walk(f)
        }
        edges.setdefault(module, set())
        for node in ast.walk(tree):
            if id(node) in skip or not isinstance(node, (ast.Import, ast.ImportFrom)):
                continue
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            else:
                targets = _resolve(module, path.name == "__init__.py", node)
            for target in targets:
                if not target.startswith("octarm_app"):
                    external.append((module, target))
                    continue
                if target == "octarm_app.__future__":
                    continue
                if id(node) in in_function:
                    context = " ".join(lines[max(0, node.lineno - 2) : node.lineno])
                    if "deferred" not in context:
                        undeferred.append(f"{module}:{node.lineno} imports {target} inside a function")
                    continue
                edges[module].add(target)
    return edges, undeferred, external


def _known(target: str, modules: set[str]) -> str:
    """The package module an import names (``from .kernels import arm`` names octarm_app.kernels.arm)."""
    while target not in modules and "." in target:
        target = target.rsplit(".", 1)[0]
    return target


def against_layers(graph: dict[str, set[str]]) -> list[str]:
    return [
        f"{m} ({LAYERS[layer_of(m)][0]}) imports {t} ({LAYERS[layer_of(t)][0]})"
        for m, ts in sorted(graph.items())
        for t in sorted(ts)
        if layer_of(t) > layer_of(m)
    ]


def find_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Cycles found by a depth-first search over the imports."""
    cycles: list[list[str]] = []
    state: dict[str, int] = {}

    def visit(m: str, stack: list[str]) -> None:
        state[m] = 1
        for t in sorted(graph.get(m, ())):
            if state.get(t) == 1:
                cycles.append(stack[stack.index(t) :] + [t])
            elif t not in state:
                visit(t, stack + [t])
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m, [m])
    return cycles


def test_imports_run_one_way_without_cycles():
    edges, undeferred, external = collect()
    modules = set(edges)
    graph = {m: {_known(t, modules) for t in ts} - {m} for m, ts in edges.items()}
    against = against_layers(graph)
    cycles = find_cycles(graph)
    ui = [
        f"{m} imports {t}"
        for m, t in external
        if t.split(".")[0] in UI_ONLY and LAYERS[layer_of(m)][0] != "app"
    ]
    print("\nimport graph (module [layer] -> package modules it imports):")
    for m in sorted(graph, key=lambda m: (layer_of(m), m)):
        print(f"  {m} [{LAYERS[layer_of(m)][0]}] -> {', '.join(sorted(graph[m])) or '-'}")
    assert not against, "imports against the layers:\n" + "\n".join(against)
    assert not cycles, "import cycles:\n" + "\n".join(" -> ".join(c) for c in cycles)
    assert not ui, "viser outside octarm_app.app:\n" + "\n".join(ui)
    assert not undeferred, (
        "imports inside functions (say 'deferred' and why, or move them up):\n" + "\n".join(undeferred)
    )


def test_the_checker_sees_violations():
    """The rules bite: an upward import and a cycle in a made-up graph are both reported."""
    graph = {
        "octarm_app.core.params": {"octarm_app.app.server"},  # core importing the UI
        "octarm_app.app.server": {"octarm_app.live.engine"},
        "octarm_app.live.engine": {"octarm_app.live.commands"},
        "octarm_app.live.commands": {"octarm_app.live.engine"},  # a cycle within one layer
    }
    assert against_layers(graph) == ["octarm_app.core.params (core) imports octarm_app.app.server (app)"]
    assert [set(c) for c in find_cycles(graph)] == [{"octarm_app.live.commands", "octarm_app.live.engine"}]
    node = ast.parse("from ..app import server\n").body[0]
    assert _resolve("octarm_app.core.params", False, node) == ["octarm_app.app"]
    assert _resolve("octarm_app.io.presets", False, ast.parse("from .. import core\n").body[0]) == [
        "octarm_app.core"
    ]


MAX_MODULE_LINES = 400  # outside kernels/, whose Numba loops read best whole
MAX_CLASS_LINES = 300


def oversized(package: Path = PACKAGE) -> list[str]:
    """Modules over MAX_MODULE_LINES lines (kernels/ aside) and classes over MAX_CLASS_LINES."""
    found = []
    for path in sorted(package.rglob("*.py")):
        text = path.read_text()
        name = module_name(path, package)
        lines = len(text.splitlines())
        if not name.startswith("octarm_app.kernels") and lines > MAX_MODULE_LINES:
            found.append(f"{name}: {lines} lines (at most {MAX_MODULE_LINES})")
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, ast.ClassDef) and node.end_lineno is not None:
                size = node.end_lineno - node.lineno + 1
                if size > MAX_CLASS_LINES:
                    found.append(f"{name}.{node.name}: {size} lines (at most {MAX_CLASS_LINES})")
    return found


def test_modules_and_classes_stay_small():
    """A module a newcomer reads in one sitting: split one that grows past the limit by what it does."""
    too_big = oversized()
    assert not too_big, "split these:\n" + "\n".join(too_big)


def test_the_size_rule_bites(tmp_path):
    package = tmp_path / "octarm_app"
    (package / "kernels").mkdir(parents=True)
    (package / "big.py").write_text("x = 1\n" * (MAX_MODULE_LINES + 1))
    (package / "kernels" / "loop.py").write_text("x = 1\n" * (MAX_MODULE_LINES + 1))
    (package / "wide.py").write_text("class Wide:\n" + "    x = 1\n" * MAX_CLASS_LINES)
    assert oversized(package) == [
        f"octarm_app.big: {MAX_MODULE_LINES + 1} lines (at most {MAX_MODULE_LINES})",
        f"octarm_app.wide.Wide: {MAX_CLASS_LINES + 1} lines (at most {MAX_CLASS_LINES})",
    ]
