"""``skyform validate``/``plan``/``verify`` load only what they use (issue 13 item 7).

Hundreds of tests run the CLI as a subprocess, so its start-up is paid hundreds of times: a verb
that does not talk MAVLink, simulate or draw must not import the bridge stack (pymavlink,
mavsdk, ``autopilot_bridge.bridge``), the simulator (jsbsim), matplotlib or scipy.  Each verb
runs in a fresh interpreter through :func:`mission.cli.main`, then the modules it left loaded are
listed.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "examples" / "formation_c172p_4.yaml"  # plans in ~0.5 s
HEAVY = (
    "pymavlink",
    "mavsdk",
    "matplotlib",
    "jsbsim",
    "scipy",
    "autopilot_bridge.bridge",
    "autopilot_bridge.link",
)
"""Modules (and their submodules) a validate/plan/verify run without plots must not load."""


def _loaded_after(argv: list[str], cwd: Path) -> tuple[int, list[str]]:
    """Exit code of ``skyform ARGV`` run in a fresh interpreter, and the modules it loaded."""
    code = (
        "import json, sys\n"
        "from mission.cli import main\n"
        f"rc = main({argv!r})\n"
        "print(json.dumps([rc, sorted(sys.modules)]))\n"
    )
    r = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=120,
        check=False,
    )
    assert r.returncode == 0, r.stderr
    rc, mods = json.loads(r.stdout.splitlines()[-1])
    return rc, mods


def _heavy(mods: list[str]) -> list[str]:
    """The entries of ``mods`` that are one of :data:`HEAVY` or inside one."""
    return [m for m in mods if any(m == h or m.startswith(h + ".") for h in HEAVY)]


def test_the_check_sees_a_heavy_import(tmp_path: Path) -> None:
    """The listing is real: a run that plots does load matplotlib."""
    rc, mods = _loaded_after(
        ["plan", str(EXAMPLE), "-o", "p.json", "--plot", "p.png"], cwd=tmp_path
    )
    assert rc == 0
    assert "matplotlib" in _heavy(mods)


@pytest.mark.parametrize("verb", ["validate", "plan", "verify"])
def test_verb_does_not_import_the_bridge_sim_or_plotting(verb: str, tmp_path: Path) -> None:
    if verb == "verify":
        rc, _ = _loaded_after(["plan", str(EXAMPLE), "-o", "p.json"], cwd=tmp_path)
        assert rc == 0
        argv = ["verify", "p.json"]
    elif verb == "plan":
        argv = ["plan", str(EXAMPLE), "-o", "p.json"]
    else:
        argv = ["validate", str(EXAMPLE)]
    rc, mods = _loaded_after(argv, cwd=tmp_path)
    assert rc == 0
    assert f"mission.commands.{verb}" in mods  # the verb did run here
    assert _heavy(mods) == [], f"skyform {verb} loaded {_heavy(mods)}"


BRIDGE_EXPORTS = {
    "bridge": ("Bridge", "BridgeConfig", "VehicleReport", "setpoints_from_plan"),
    "failsafe": ("FailsafeConfig", "LossEvent", "VehicleStatus"),
    "link": ("CommandError", "CommandTimeoutError", "LinkConfig", "LinkError"),
    "profile": ("AutopilotProfile", "PrepareError", "ProfileConfig", "Setpoint"),
    "profiles": ("PROFILES", "get_profile"),
    "telemetry": ("VehicleState",),
}
"""What ``autopilot_bridge`` re-exports, by the submodule that defines it."""


def test_the_bridge_re_exports_still_resolve() -> None:
    """The bridge package loads its re-exports on first use: each one still resolves, to the
    object its submodule defines, and an unknown name is still an AttributeError."""
    import importlib

    import autopilot_bridge

    names = [n for ns in BRIDGE_EXPORTS.values() for n in ns]
    assert sorted(autopilot_bridge.__all__) == sorted(names)
    assert set(names) <= set(dir(autopilot_bridge))
    for sub, ns in BRIDGE_EXPORTS.items():
        home = importlib.import_module(f"autopilot_bridge.{sub}")
        for name in ns:
            assert getattr(autopilot_bridge, name) is getattr(home, name), name
    with pytest.raises(AttributeError):
        _ = autopilot_bridge.NoSuchName
