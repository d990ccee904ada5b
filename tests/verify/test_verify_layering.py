"""mission/verify/ is one home for verification and depends only downward (issue 13).

Each module is imported in a fresh interpreter: importing a verifier must not pull in the
simulator (``sim``, ``jsbsim``), the bridge (``autopilot_bridge``, ``pymavlink``) or plotting
(``matplotlib``); limits reach the flown-compliance verifier as plain numbers.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
VERIFY = ROOT / "mission" / "verify"
FORBIDDEN = ("sim", "jsbsim", "autopilot_bridge", "pymavlink", "matplotlib")
MODULES = sorted(f"mission.verify.{p.stem}" for p in VERIFY.glob("*.py") if p.stem != "__init__")


def _imported_after(module: str) -> list[str]:
    """Top-level packages in sys.modules after importing ``module`` in a fresh interpreter."""
    code = (
        "import importlib, json, sys\n"
        f"importlib.import_module({module!r})\n"
        "print(json.dumps(sorted({m.split('.')[0] for m in sys.modules})))\n"
    )
    res = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=60,
        check=True,
    )
    return json.loads(res.stdout)


def test_the_package_has_its_modules() -> None:
    """The checks live here (a vacuous pass on an empty package is not a pass)."""
    assert {
        "mission.verify.plan",
        "mission.verify.flown",
        "mission.verify.tracks",
        "mission.verify.failsafe",
    } <= set(MODULES)


@pytest.mark.parametrize("module", MODULES)
def test_verify_module_imports_neither_sim_nor_bridge(module: str) -> None:
    loaded = set(_imported_after(module))
    assert not loaded & set(FORBIDDEN), (module, sorted(loaded & set(FORBIDDEN)))


def test_sim_and_bridge_do_not_hold_verifiers() -> None:
    """No second home: the flown-compliance verifier and the track metrics left sim/ and the
    bridge."""
    assert not (ROOT / "sim" / "compliance.py").exists()
    assert not (ROOT / "mission" / "verify.py").exists()
