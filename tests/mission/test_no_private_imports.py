"""No private name crosses a module boundary (issue 13): nothing in the four packages or the
benchmarks imports a ``_name`` (dunders aside) from another of our modules."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
OURS = ("mission", "planner", "sim", "autopilot_bridge")


def _private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def private_imports(root: Path) -> list[str]:
    """``path:line: from module import names`` for every private import from our packages."""
    out = []
    for top in (*OURS, "benchmarks"):
        for path in sorted((root / top).rglob("*.py")):
            for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
                if not isinstance(node, ast.ImportFrom) or node.level or not node.module:
                    continue
                parts = node.module.split(".")
                if parts[0] not in OURS:
                    continue
                bad = [p for p in parts if _private(p)]
                bad += [a.name for a in node.names if _private(a.name)]
                if bad:
                    rel = path.relative_to(root)
                    out.append(f"{rel}:{node.lineno}: from {node.module} import {', '.join(bad)}")
    return out


def test_no_private_name_is_imported_across_modules():
    assert private_imports(ROOT) == []


def test_the_scan_sees_a_private_import(tmp_path):
    (tmp_path / "mission").mkdir()
    (tmp_path / "mission" / "x.py").write_text(
        "from mission import __version__\nfrom numpy import _private\n"
        "from mission.plots import _secret, public\nfrom planner._core import y\n"
    )
    assert private_imports(tmp_path) == [
        "mission/x.py:3: from mission.plots import _secret",
        "mission/x.py:4: from planner._core import _core",
    ]
