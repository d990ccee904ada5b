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
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

TESTS = Path(__file__).resolve().parent
ROOT = TESTS.parent
for _p in (str(TESTS), str(ROOT)):
    if _p not in sys.path:
        sys.path.insert(0, _p)

SITL_FOLDERS = ("sim", "real_autopilot")
"""Folders of ``tests/`` whose every test is a SITL flight (ours or the real ArduPlane)."""


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Mark every test collected under one of :data:`SITL_FOLDERS` with ``sitl``.

    config: the pytest configuration (unused); items: the collected tests, marked in place.
    """
    for item in items:
        rel = item.path.resolve().relative_to(TESTS).parts
        if len(rel) > 1 and rel[0] in SITL_FOLDERS:
            item.add_marker(pytest.mark.sitl)
