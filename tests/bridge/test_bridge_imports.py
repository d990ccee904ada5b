"""autopilot_bridge's own imports (issue 13 item 4): no cycle, every module importable alone.

The graph counts every import of a package module anywhere in a module (top level or inside a
function: a lazy import that closes a cycle is still a cycle).  Each module is also imported
first, alone, in a fresh interpreter, so an order-dependent import (one that only works when
another module happens to be loaded before it) fails here.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PKG = ROOT / "autopilot_bridge"
MODULES = sorted(
    "autopilot_bridge" if p.stem == "__init__" else f"autopilot_bridge.{p.stem}"
    for p in PKG.glob("*.py")
)


def _imports(path: Path) -> set[str]:
    """Package modules ``path`` imports anywhere (``from autopilot_bridge import X`` counts as
    the package, or as the submodule X when X is one)."""
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name.split(".")[0] == "autopilot_bridge"}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            if node.module == "autopilot_bridge":
                for a in node.names:
                    sub = f"autopilot_bridge.{a.name}"
                    out.add(sub if sub in MODULES else "autopilot_bridge")
            elif node.module.split(".")[0] == "autopilot_bridge":
                out.add(node.module)
        elif isinstance(node, ast.ImportFrom) and node.level:
            raise AssertionError(f"{path.name}: relative import (the project imports absolutely)")
    return out


def graph() -> dict[str, set[str]]:
    """Module -> the package modules it imports (the package __init__ included)."""
    g = {}
    for m in MODULES:
        name = "__init__" if m == "autopilot_bridge" else m.rpartition(".")[2]
        g[m] = _imports(PKG / f"{name}.py") - {m}
    return g


def find_cycle(g: dict[str, set[str]]) -> list[str] | None:
    """One import cycle of ``g`` as a path [a, b, ..., a], or None when it is acyclic."""
    state: dict[str, int] = {}  # 1 on the stack, 2 done
    stack: list[str] = []

    def visit(n: str) -> list[str] | None:
        state[n] = 1
        stack.append(n)
        for d in sorted(g.get(n, ())):
            if state.get(d) == 1:
                return [*stack[stack.index(d) :], d]
            if d not in state and (c := visit(d)) is not None:
                return c
        stack.pop()
        state[n] = 2
        return None

    for n in sorted(g):
        if n not in state and (c := visit(n)) is not None:
            return c
    return None


def test_the_cycle_finder_finds_a_cycle() -> None:
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": set()}) is None


def test_the_graph_sees_lazy_imports(tmp_path: Path) -> None:
    f = tmp_path / "m.py"
    f.write_text(
        "def f():\n    import autopilot_bridge.px4\n    from autopilot_bridge import link\n"
    )
    assert _imports(f) == {"autopilot_bridge.px4", "autopilot_bridge.link"}


def test_the_package_import_graph_is_acyclic() -> None:
    g = graph()
    assert len(g) >= 14 and "autopilot_bridge.profile" in g
    assert "autopilot_bridge.ardupilot" in g["autopilot_bridge.profiles"]
    cycle = find_cycle(g)
    assert cycle is None, " -> ".join(cycle or [])


def test_no_package_module_imports_the_package_init() -> None:
    # the package __init__ imports most modules: a module importing it back closes a cycle
    g = graph()
    assert [m for m, deps in g.items() if "autopilot_bridge" in deps] == []


def test_the_bridge_never_imports_mission_or_sim() -> None:
    for p in PKG.glob("*.py"):
        for node in ast.walk(ast.parse(p.read_text(encoding="utf-8"))):
            names = (
                [a.name for a in node.names]
                if isinstance(node, ast.Import)
                else [node.module or ""]
                if isinstance(node, ast.ImportFrom)
                else []
            )
            bad = [n for n in names if n.split(".")[0] in ("mission", "sim")]
            assert not bad, f"{p.name} imports {bad}"


@pytest.mark.parametrize("module", MODULES)
def test_each_module_imports_alone(module: str) -> None:
    r = subprocess.run(
        [sys.executable, "-c", f"import {module}"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert r.returncode == 0, r.stderr
