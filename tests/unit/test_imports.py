"""The package's import graph has no cycle, and the light modules stay light.

The graph is read from the source (module-level ``import`` / ``from … import`` inside jamcli,
relative ones resolved), so the check is the same whatever order a user imports in; a cycle
(A imports B imports A) fails with its path."""

import ast
import subprocess
import sys
from pathlib import Path

import pytest

import jamcli

PKG = Path(jamcli.__file__).parent


def module_name(path):
    parts = list(path.relative_to(PKG.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def graph():
    """{module: set of jamcli modules it imports at module level}."""
    mods = {module_name(p): p for p in PKG.rglob("*.py")}
    out = {}
    for mod, path in mods.items():
        is_pkg = path.name == "__init__.py"
        base = mod.split(".") if is_pkg else mod.split(".")[:-1]
        deps = set()
        for node in ast.parse(path.read_text()).body:  # module level only
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    root = base[: len(base) - node.level + 1]
                    target = ".".join(root + ([node.module] if node.module else []))
                else:
                    target = node.module or ""
                names = [target] + [f"{target}.{a.name}" for a in node.names]
            else:
                continue
            # a module's own ancestor packages are initialised before it: no edge to them
            deps |= {n for n in names if n in mods and n != mod and not mod.startswith(n + ".")}
        out[mod] = deps
    return out


def find_cycle(g):
    """One cycle of ``g`` as a list of modules, or None."""
    state, stack = {}, []

    def visit(m):
        state[m] = 1
        stack.append(m)
        for d in sorted(g[m]):
            if state.get(d) == 1:
                return stack[stack.index(d) :] + [d]
            if d not in state and (c := visit(d)):
                return c
        stack.pop()
        state[m] = 2
        return None

    for m in sorted(g):
        if m not in state and (c := visit(m)):
            return c
    return None


def test_the_graph_is_read():
    g = graph()
    assert "jamcli.stages.runner" in g["jamcli.stages.modes"]
    assert "jamcli.physics.interactions.neighbors" in g["jamcli.physics.harmonic.eigen"]


def test_no_import_cycle():
    cycle = find_cycle(graph())
    assert cycle is None, " → ".join(cycle)


def test_the_cycle_finder_finds_one():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set()}) is None


@pytest.mark.parametrize("mod", ["jamcli.config", "jamcli.stages.registry", "jamcli.physics.names"])
def test_light_modules_do_not_import_numba(mod):
    code = f"import sys, {mod}; assert 'numba' not in sys.modules, 'numba imported'"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
