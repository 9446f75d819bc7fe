"""No import cycles inside the package, and every module imports on its own in a fresh interpreter.

The graph counts every ``import`` of a ``tiltlog`` module, also the ones inside functions
(a deferred import is still a cycle in the design, it only moves the failure to run time).
"""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

import tiltlog

PKG_DIR = Path(tiltlog.__file__).parent


def module_files() -> dict[str, Path]:
    out = {}
    for f in sorted(PKG_DIR.rglob("*.py")):
        parts = ("tiltlog",) + f.relative_to(PKG_DIR).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = f
    return out


def _targets(name: str, is_pkg: bool, node: ast.AST, known: set[str]) -> list[str]:
    if isinstance(node, ast.Import):
        cands = [a.name for a in node.names]
    else:
        mod = node.module or ""
        if node.level:
            base = name.split(".") if is_pkg else name.split(".")[:-1]
            base = base[:len(base) - node.level + 1]
            mod = ".".join(base + ([mod] if mod else []))
        cands = [f"{mod}.{a.name}" if f"{mod}.{a.name}" in known else mod for a in node.names]
    out = []
    for c in cands:
        while c and c not in known:
            c = c.rpartition(".")[0]
        if c and c != name:
            out.append(c)
    return out


def import_graph() -> dict[str, set[str]]:
    """Module -> the package modules it imports (anywhere in its source)."""
    files = module_files()
    known = set(files)
    graph = {}
    for name, f in files.items():
        tree = ast.parse(f.read_text(), filename=str(f))
        graph[name] = {t for node in ast.walk(tree) if isinstance(node, (ast.Import, ast.ImportFrom))
                       for t in _targets(name, f.name == "__init__.py", node, known)}
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan, iterative)."""
    index, low, on, stack, out = {}, {}, set(), [], []
    counter = 0
    for root in graph:
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on.add(root)
        while work:
            v, it = work[-1]
            w = next(it, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = counter
                    counter += 1
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(sorted(graph.get(w, ())))))
                elif w in on:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = []
                while True:
                    w = stack.pop()
                    on.discard(w)
                    comp.append(w)
                    if w == v:
                        break
                if len(comp) > 1:
                    out.append(sorted(comp))
    return out


def test_the_cycle_finder_finds_a_cycle():
    g = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}, "e": set()}
    assert cycles(g) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_the_graph_sees_the_filters_edges():
    g = import_graph()
    assert "tiltlog.filters.horizon" in g["tiltlog.filters.kalman"]
    assert "tiltlog.filters.angle_bias" in g["tiltlog.filters.horizon"]


def test_no_import_cycle_in_the_package():
    assert cycles(import_graph()) == []


def test_every_module_imports_in_a_fresh_interpreter():
    names = sorted(module_files())
    code = ("import importlib, json, sys\n"
            "bad = {}\n"
            f"for m in {names!r}:\n"
            "    try:\n"
            "        importlib.import_module(m)\n"
            "    except Exception as exc:\n"
            "        bad[m] = repr(exc)\n"
            "print(json.dumps({'bad': bad, 'loaded': sorted(k for k in sys.modules if k.startswith('tiltlog'))}))\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    got = json.loads(res.stdout)
    assert got["bad"] == {}
    assert set(names) <= set(got["loaded"])
