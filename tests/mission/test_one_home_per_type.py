"""One home per mission type (issue 13 item 2): adding a type touches its planner package
(``planner/problems/<type>/``), its task module (``mission/tasks/<type>.py``) and the two
registries (``mission/tasks/__init__.py`` TASKS, ``planner/engine/registry.py`` BUILDERS),
nothing else.

For every type of TASKS the code of ``mission/``, ``planner/``, ``autopilot_bridge/`` and
``sim/`` outside those homes must not mention the type's name (an identifier, a part of an
import path, a word of a string) nor a plan-extras key only its plans carry
(:attr:`mission.tasks.base.MissionTask.plan_extras`; a string constant equal to it). The code
is read with :mod:`ast`: comments and docstrings do not count. A hit names the file and line;
the few legitimate mentions are in :data:`ALLOWED`, each with its reason.
"""

from __future__ import annotations

import ast
import re
from functools import cache
from pathlib import Path

import pytest

from mission.tasks import TASKS, plan_task
from planner.core.plan import Plan
from planner.engine.registry import BUILDERS

ROOT = Path(__file__).resolve().parents[2]
SCANNED = ("mission", "planner", "autopilot_bridge", "sim")
REGISTRIES = ("mission/tasks/__init__.py", "planner/engine/registry.py")

#: (file, type) -> why the file may mention the type. Each entry must still be needed.
ALLOWED = {
    # the plan format (docs/plan-format.md) documents and checks the phantom and radars
    # blocks: the one home of a plan file's structure
    ("mission/planfile.py", "radar_deception"): "plan format",
    # skyform verify checks the phantom's samples against its own envelope, as a vehicle's:
    # the phantom is a series of the plan format
    ("mission/verify/plan.py", "radar_deception"): "phantom envelope check",
    # the line-of-sight residual is a flown-track metric of the one verification home, shared
    # by the flight report and replay (mission.verify.tracks.los_residual)
    ("mission/verify/tracks.py", "radar_deception"): "shared LOS metric",
    # planner packages that build on another type's planner: an import between problems, not a
    # per-type branch (a new type may build on an existing one the same way)
    ("planner/problems/reconfiguration/problem.py", "rigid_formation"): "builds on it",
    ("planner/problems/leader_follower/problem.py", "rigid_formation"): "virtual leader",
    # leader_follower's own message pointing the user to the types that take an altitude
    ("mission/tasks/leader_follower.py", "rigid_formation"): "user message",
    ("mission/tasks/leader_follower.py", "reconfiguration"): "user message",
}


def _homes(name: str) -> tuple[str, ...]:
    return (f"planner/problems/{name}/", f"mission/tasks/{name}.py", *REGISTRIES)


def _docstrings(tree: ast.AST) -> set[int]:
    """ids of the docstring constants of a module, its classes and functions."""
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Module | ast.ClassDef | ast.FunctionDef | ast.AsyncFunctionDef):
            body = node.body
            if (
                body
                and isinstance(body[0], ast.Expr)
                and isinstance(body[0].value, ast.Constant)
                and isinstance(body[0].value.value, str)
            ):
                out.add(id(body[0].value))
    return out


@cache
def _words(path: Path) -> tuple[tuple[int, str, str], ...]:
    """(line, kind, text) of every identifier ("name") and non-docstring string ("str"), in
    line order."""
    tree = ast.parse(path.read_text(), str(path))
    docs = _docstrings(tree)
    out: list[tuple[int, str, str]] = []
    for node in ast.walk(tree):
        line = getattr(node, "lineno", 0)
        if isinstance(node, ast.Name):
            out.append((line, "name", node.id))
        elif isinstance(node, ast.Attribute):
            out.append((line, "name", node.attr))
        elif isinstance(node, ast.arg):
            out.append((line, "name", node.arg))
        elif isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
            out.append((line, "name", node.name))
        elif isinstance(node, ast.ImportFrom):
            out += [(line, "name", part) for part in (node.module or "").split(".")]
            out += [(line, "name", alias.name) for alias in node.names]
        elif isinstance(node, ast.Import):
            for alias in node.names:
                out += [(line, "name", part) for part in alias.name.split(".")]
        elif isinstance(node, ast.Constant) and isinstance(node.value, str):
            if id(node) not in docs:
                out.append((line, "str", node.value))
    return tuple(sorted(out))


def _sources() -> list[tuple[str, Path]]:
    out = []
    for top in SCANNED:
        for p in sorted((ROOT / top).rglob("*.py")):
            out.append((p.relative_to(ROOT).as_posix(), p))
    return out


def _mentions(name: str, keys: tuple[str, ...], rel: str, path: Path) -> list[str]:
    word = re.compile(rf"\b{re.escape(name)}\b")
    hits = []
    for line, kind, text in _words(path):
        if (kind == "name" and text == name) or (
            kind == "str" and (text in keys or word.search(text))
        ):
            hits.append(f"{rel}:{line}: {text[:80]!r}")
    return hits


def _hits(name: str) -> dict[str, list[str]]:
    """file -> its mentions of the type ``name`` outside the type's homes."""
    keys = TASKS[name].plan_extras
    out = {}
    for rel, path in _sources():
        if rel.startswith(_homes(name)):
            continue
        found = _mentions(name, keys, rel, path)
        if found:
            out[rel] = found
    return out


@pytest.mark.parametrize("name", sorted(TASKS))
def test_no_module_outside_its_homes_knows_the_type(name: str) -> None:
    hits = _hits(name)
    bad = [h for rel, found in hits.items() if (rel, name) not in ALLOWED for h in found]
    assert bad == [], (
        f"{name} (or its plan extras {TASKS[name].plan_extras}) mentioned outside "
        f"{', '.join(_homes(name))}: move it behind a MissionTask hook:\n" + "\n".join(bad)
    )
    stale = [rel for rel, t in ALLOWED if t == name and rel not in hits]
    assert stale == [], f"allow-list entries no longer needed for {name}: {stale}"


def test_every_type_has_its_homes() -> None:
    assert sorted(TASKS) == sorted(BUILDERS)
    for name in TASKS:
        assert (ROOT / "planner" / "problems" / name / "problem.py").is_file(), name
        assert (ROOT / "mission" / "tasks" / f"{name}.py").is_file(), name


def test_the_declared_extras_are_the_types_own() -> None:
    """Each type's ``plan_extras`` key is written by its planner package (a string constant
    there) and declared by no other type."""
    owner: dict[str, str] = {}
    for name, task in TASKS.items():
        written = set()
        for p in sorted((ROOT / "planner" / "problems" / name).rglob("*.py")):
            written |= {text for _, kind, text in _words(p) if kind == "str"}
        for key in task.plan_extras:
            assert key in written, f"{name} declares {key!r}, its planner never writes it"
            assert key not in owner, f"{key!r} declared by {owner.get(key)} and {name}"
            owner[key] = name


def test_a_plans_type_is_recognised_by_its_own_extras() -> None:
    """mission.tasks.plan_task (whose drawing hooks the plan figure asks): each declared key
    names its type; the keys several types write name none."""
    origin = {"lat_deg": 0.0, "lon_deg": 0.0, "alt_m": 0.0}
    for name, task in TASKS.items():
        for key in task.plan_extras:
            assert plan_task(Plan("m", origin, 0.1, [], {key: {}})) is task, (name, key)
    for key in ("offsets", "shapes", "formation", "wind", "traffic", "planning"):
        assert plan_task(Plan("m", origin, 0.1, [], {key: {}})) is None, key
    assert plan_task(Plan("m", origin, 0.1, [])) is None


def test_the_scan_sees_a_mention(tmp_path: Path) -> None:
    """The scanner finds a name in code, an import path and an extras key, and skips comments
    and docstrings (so the test above can fail)."""
    src = tmp_path / "m.py"
    src.write_text(
        '"""radar_deception in the docstring: ignored."""\n'
        "# radar_deception in a comment: ignored\n"
        "from planner.problems.radar_deception.output import x\n"
        'y = plan.extras.get("phantom")\n'
        'z = f"a {y} radar_deception plan"\n'
        "def f():\n"
        '    """phantom"""\n'
    )
    hits = _mentions("radar_deception", ("phantom",), "m.py", src)
    assert [h.split(":")[1] for h in hits] == ["3", "4", "5"]
