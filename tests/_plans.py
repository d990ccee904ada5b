"""The bundled examples' plans, each planned once per test session (issue 13 item 7).

Many tests check properties of ``plan_mission(load_mission(example), distributed)`` for the same
few examples (the contract, the verifier, the task modules, each mission type's own tests);
planning them once per test run instead of once per test saves most of that time.  A test that
tests the CLI itself still runs it.

:func:`example_plan` returns exactly what :func:`planner.engine.registry.plan_mission` returns
for the example: the first call in a session plans it and stores the plan (pickled: every float
bit for bit) in the session's folder, ``$SKYFORM_TEST_PLAN_CACHE`` (made by ``tests/conftest.py``
and removed at the end); every call returns a fresh copy, so a test may change its plan freely.
The folder is shared by the pytest-xdist workers (a lock file per plan: one plans, the others
wait for it).  Outside a test session (no folder) it simply plans.
"""

from __future__ import annotations

import fcntl
import hashlib
import os
import pickle
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from planner.core.plan import Plan

CACHE_ENV = "SKYFORM_TEST_PLAN_CACHE"
"""Environment variable naming the session's plan folder (set by ``tests/conftest.py``)."""


def _key(example: Path, distributed: bool) -> str:
    """The cache key: the file's path and bytes, and the engine."""
    h = hashlib.sha256(str(example.resolve()).encode())
    h.update(example.read_bytes())
    h.update(b"distributed" if distributed else b"centralised")
    return h.hexdigest()[:32]


def example_plan(example: str | os.PathLike[str], distributed: bool = True) -> Plan:
    """``plan_mission(load_mission(example), distributed)``, planned once per session.

    Args:
        example: the mission file (YAML).
        distributed: plan with the distributed engine (True, plan_mission's default) or the
            centralised one.

    Returns:
        A fresh copy of the plan (the caller may change it).
    """
    from mission.schema import load_mission
    from planner.engine.registry import plan_mission

    path = Path(example)
    folder = os.environ.get(CACHE_ENV)
    if not folder or not Path(folder).is_dir():
        return plan_mission(load_mission(path), distributed=distributed)
    key = _key(path, distributed)
    stored = Path(folder) / f"{key}.pickle"
    with open(Path(folder) / f"{key}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # one process plans; the others wait, then read
        if not stored.exists():
            plan = plan_mission(load_mission(path), distributed=distributed)
            tmp = stored.with_suffix(f".{os.getpid()}.tmp")
            tmp.write_bytes(pickle.dumps(plan, protocol=pickle.HIGHEST_PROTOCOL))
            tmp.replace(stored)
        return pickle.loads(stored.read_bytes())
