"""The package's layers: no module or package imports one that imports it back (directly or
through others, lazy imports inside functions included), and the hardware path (``control``,
``hardware``) never reaches the simulator or PyBullet."""

import ast
from pathlib import Path

import khepera_s2r

ROOT = Path(khepera_s2r.__file__).parent


def _module_name(path: Path) -> str:
    parts = path.relative_to(ROOT.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports() -> dict[str, set[str]]:
    """Every module of the package and the package modules it imports, anywhere in its body."""
    out = {}
    for path in ROOT.rglob("*.py"):
        name = _module_name(path)
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        found = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                found |= {a.name for a in node.names}
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
                    mod = f"{base}.{node.module}" if node.module else base
                else:
                    mod = node.module
                found.add(mod)
                found |= {f"{mod}.{a.name}" for a in node.names}   # "from . import x"
        out[name] = found
    return out


def unit(module: str) -> str:
    """The layer a module belongs to: its subpackage, or itself for a top-level module."""
    parts = module.split(".")
    return ".".join(parts[:2])


def test_no_upward_imports():
    graph: dict[str, set[str]] = {}
    mods = imports()
    for mod, deps in mods.items():
        if mod == "khepera_s2r":
            continue   # the root package: every module is below it
        for dep in deps:
            if dep.startswith("khepera_s2r.") and (dep in mods or dep.rpartition(".")[0] in mods):
                target = dep if dep in mods else dep.rpartition(".")[0]
                if unit(target) != unit(mod) and target != "khepera_s2r":
                    graph.setdefault(unit(mod), set()).add(unit(target))
    # depth-first search for a cycle among the layers
    state: dict[str, int] = {}

    def visit(node, path):
        state[node] = 1
        for nxt in graph.get(node, ()):
            if state.get(nxt) == 1:
                raise AssertionError("import cycle: " + " -> ".join(path + [node, nxt]))
            if nxt not in state:
                visit(nxt, path + [node])
        state[node] = 2

    for node in list(graph):
        if node not in state:
            visit(node, [])


def test_the_hardware_path_never_reaches_the_simulator():
    for mod, deps in imports().items():
        if unit(mod) in ("khepera_s2r.control", "khepera_s2r.hardware"):
            bad = sorted(d for d in deps if d.startswith("khepera_s2r.sim") or d == "pybullet")
            assert not bad, f"{mod} imports {bad}"
