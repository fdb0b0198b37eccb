"""The package's layout: imports never run in a circle, and nothing imports the CLI.

Every import of a ``facebones`` module by another, at module level or inside a function, is an
edge; a cycle among them is a layout fault (a function-level import hides it from Python, not from a
reader). Imports of a package's ``__init__`` are facades (re-exports) and are not edges.
"""

import ast
import sys
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1] / "facebones"
#: Cycles known and kept for now, each as a sorted tuple of module names.
KNOWN_CYCLES: set = set()


def _modules() -> dict:
    out = {}
    for f in ROOT.rglob("*.py"):
        parts = f.relative_to(ROOT.parent).with_suffix("").parts
        out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = f
    return out


def _edges(mods: dict) -> dict:
    edges = defaultdict(set)
    packages = {name for name, f in mods.items() if f.name == "__init__.py"}
    for name, f in mods.items():
        pkg = name if f.name == "__init__.py" else name.rsplit(".", 1)[0]
        for node in ast.walk(ast.parse(f.read_text())):
            if not isinstance(node, ast.ImportFrom):
                continue
            if node.level:
                base = pkg.split(".")[: len(pkg.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            elif node.module and node.module.startswith("facebones"):
                target = node.module
            else:
                continue
            for cand in (target, *(f"{target}.{a.name}" for a in node.names)):
                if cand in mods and cand != name and cand not in packages:
                    edges[name].add(cand)
    return edges


def _cycles(edges: dict, nodes) -> list:
    """Strongly connected components with more than one module (Tarjan)."""
    sys.setrecursionlimit(10_000)
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in edges[v]:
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
                out.append(tuple(sorted(comp)))

    for v in nodes:
        if v not in index:
            visit(v)
    return out


def test_no_import_cycles():
    mods = _modules()
    cycles = set(_cycles(_edges(mods), sorted(mods)))
    assert cycles <= KNOWN_CYCLES, sorted(cycles - KNOWN_CYCLES)


def test_the_checker_finds_a_cycle():
    edges = defaultdict(set, {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}})
    assert _cycles(edges, ["a", "b", "c", "d"]) == [("a", "b", "c")]


def test_nothing_imports_the_cli():
    edges = _edges(_modules())
    assert not [m for m, targets in edges.items() if "facebones.cli" in targets]
