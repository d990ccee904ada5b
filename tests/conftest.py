"""Suite-wide pytest set-up: the shared helpers' import path and the ``sitl`` marker by folder.

The tests live in folders by concern (``tests/planner``, ``tests/mission``, ``tests/verify``,
``tests/bridge``, ``tests/sim``, ``tests/real_autopilot``, ``tests/benchmarks``); the shared
helper modules (``tests/_*.py``) stay here in ``tests/``.  Test modules import them in two
forms: ``from _ports import ...`` and ``from tests._sitl import ...``.  pytest's default
"prepend" import mode only puts a test module's own folder on ``sys.path``, so the first form
needs ``tests/`` itself on the path and the second the repository root: both are added below,
once, before any test module is imported.

Every test under a folder named in :data:`SITL_FOLDERS` flies our SITL or the real ArduPlane and
is marked ``sitl`` here; flying tests in the other folders carry ``@pytest.mark.sitl``
themselves.  ``python -m pytest -m "not sitl"`` runs the rest (the fast part).

Speed (issue 13 item 7), without changing what any test checks:

* The fast part runs on every core with pytest-xdist: ``addopts`` asks for ``-n auto
  --dist loadgroup`` and :func:`pytest_xdist_auto_num_workers` answers with the core count when
  the ``-m`` expression leaves out every ``sitl`` test, and 0 (no workers: one process, in
  order, as before) otherwise, so the full suite and every SITL flight still run serially.
  Every ``sitl`` test is also in one ``xdist_group``, so an explicit ``-n 2`` keeps the flights
  on one worker, in order.  ``-n 0`` (or ``PYTEST_XDIST_AUTO_NUM_WORKERS``) overrides.
* Each session has a scratch folder in the temporary directory, removed at its end: the
  bundled examples' plans, each planned once (:func:`_plans.example_plan`, shared by the
  workers), and, when the environment says ``PYTHONDONTWRITEBYTECODE``, a byte-code cache for
  the CLI subprocesses the tests start (``PYTHONPYCACHEPREFIX``: hundreds of
  ``python -m mission ...`` would otherwise compile every module from source each time;
  nothing is written next to the sources).
"""

from __future__ import annotations

import ast
import itertools
import os
import shutil
import sys
import tempfile
from pathlib import Path

import pytest

TESTS = Path(__file__).resolve().parent
ROOT = TESTS.parent
for _p in (str(TESTS), str(ROOT)):
    if _p not in sys.path:
        sys.path.insert(0, _p)

from _plans import CACHE_ENV as PLAN_CACHE_ENV  # noqa: E402 (needs tests/ on the path)

SITL_FOLDERS = ("sim", "real_autopilot")
"""Folders of ``tests/`` whose every test is a SITL flight (ours or the real ArduPlane)."""

SITL_GROUP = "sitl"
"""The ``xdist_group`` of every ``sitl`` test: one worker flies them all, in order."""

_SESSION_ENV = "SKYFORM_TEST_SESSION_DIR"  # the session's scratch folder (removed at its end)


def selects_sitl(markexpr: str) -> bool:
    """Whether a ``-m`` expression can select a test marked ``sitl``.

    markexpr: the expression ('' selects everything).  True unless the expression is False for
    every test carrying ``sitl``, whatever its other markers; an expression this cannot read
    (not plain ``and``/``or``/``not``/names) counts as selecting SITL tests.
    """
    if not markexpr.strip():
        return True
    try:
        tree = ast.parse(markexpr, mode="eval").body
    except SyntaxError:
        return True
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Name):
            names.add(node.id)
        elif not isinstance(node, ast.BoolOp | ast.UnaryOp | ast.And | ast.Or | ast.Not | ast.Load):
            return True
        elif isinstance(node, ast.UnaryOp) and not isinstance(node.op, ast.Not):
            return True
    others = sorted(names - {"sitl"})
    if len(others) > 10:
        return True

    def value(node: ast.expr, marks: dict[str, bool]) -> bool:
        if isinstance(node, ast.Name):
            return marks[node.id]
        if isinstance(node, ast.UnaryOp):
            return not value(node.operand, marks)
        assert isinstance(node, ast.BoolOp)
        vals = (value(v, marks) for v in node.values)
        return all(vals) if isinstance(node.op, ast.And) else any(vals)

    return any(
        value(tree, {"sitl": True, **dict(zip(others, bits, strict=True))})
        for bits in itertools.product((False, True), repeat=len(others))
    )


@pytest.hookimpl(optionalhook=True)
def pytest_xdist_auto_num_workers(config: pytest.Config) -> int | None:
    """Workers for ``-n auto``: every core when no ``sitl`` test can be selected, else 0.

    config: the pytest configuration (its ``-m`` expression).  0 means no workers: the run is
    the plain serial one.  ``PYTEST_XDIST_AUTO_NUM_WORKERS`` set: pytest-xdist's own answer.
    """
    if os.environ.get("PYTEST_XDIST_AUTO_NUM_WORKERS"):
        return None
    if selects_sitl(config.option.markexpr or ""):
        return 0
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return cores if (cores or 1) > 1 else 0


def pytest_configure(config: pytest.Config) -> None:
    """Make the session's scratch folder: the examples' plans (:mod:`_plans`) and, when the
    environment forbids writing byte code, a byte-code cache for the CLI subprocesses.

    config: the pytest configuration (its clean-up removes the folder and restores the
    environment).  Only the first process of a session makes it; an xdist worker inherits it.
    """
    if os.environ.get(_SESSION_ENV):
        return
    folder = Path(tempfile.mkdtemp(prefix="skyform-pytest-"))
    (folder / "plans").mkdir()
    changed = {_SESSION_ENV: str(folder), PLAN_CACHE_ENV: str(folder / "plans")}
    if os.environ.get("PYTHONDONTWRITEBYTECODE") and not os.environ.get("PYTHONPYCACHEPREFIX"):
        changed |= {"PYTHONPYCACHEPREFIX": str(folder / "pycache"), "PYTHONDONTWRITEBYTECODE": None}
    saved = {k: os.environ.get(k) for k in changed}
    _set_environ(changed)

    def clean_up() -> None:
        _set_environ(saved)
        shutil.rmtree(folder, ignore_errors=True)

    config.add_cleanup(clean_up)


def _set_environ(values: dict[str, str | None]) -> None:
    """Set each variable to its value (None: unset)."""
    for k, v in values.items():
        if v is None:
            os.environ.pop(k, None)
        else:
            os.environ[k] = v


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Mark every test collected under one of :data:`SITL_FOLDERS` with ``sitl``, and put
    every ``sitl`` test in the xdist group :data:`SITL_GROUP`.

    config: the pytest configuration (unused); items: the collected tests, marked in place.
    """
    for item in items:
        rel = item.path.resolve().relative_to(TESTS).parts
        if len(rel) > 1 and rel[0] in SITL_FOLDERS:
            item.add_marker(pytest.mark.sitl)
        if item.get_closest_marker("sitl") is not None:
            item.add_marker(pytest.mark.xdist_group(SITL_GROUP))
