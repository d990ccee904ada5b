"""Autopilot quirks live on their classes (issue 13 item 4).

Mode tables come from pymavlink, each family/profile class carries its own EAS/TAS, guided and
autonomous modes and stream requests, and no module of the stack branches on an autopilot's
name or MAV_AUTOPILOT id outside those classes (a source scan of mission/, sim/,
autopilot_bridge/, benchmarks/ and the test helpers).
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from autopilot_bridge.autopilot import PX4, ArduPilot, UnknownAutopilot, autopilot_for
from autopilot_bridge.profile import ProfileConfig
from autopilot_bridge.profiles import PROFILES, get_profile

ROOT = Path(__file__).resolve().parents[2]


def test_arduplane_mode_names_are_pymavlinks() -> None:
    for number, name in mavutil.mode_mapping_apm.items():
        assert ArduPilot.mode_name(number) == name
        assert ArduPilot.mode_number(name) == number
    assert ArduPilot.mode_name(200) == "MODE_200"
    with pytest.raises(KeyError):
        ArduPilot.mode_number("HOVER")


def test_px4_mode_names_are_pymavlinks() -> None:
    assert PX4.mode_name(PX4.custom_mode(mavutil.PX4_CUSTOM_MAIN_MODE_OFFBOARD)) == "OFFBOARD"
    assert PX4.mode_name(PX4.custom_mode(3)) == "POSCTL"
    auto, loiter_sub = mavutil.PX4_CUSTOM_MAIN_MODE_AUTO, mavutil.PX4_CUSTOM_SUB_MODE_AUTO_LOITER
    loiter = PX4.custom_mode(auto, loiter_sub)
    assert PX4.mode_name(loiter) == "AUTO.LOITER"
    mission = PX4.custom_mode(4, mavutil.PX4_CUSTOM_SUB_MODE_AUTO_MISSION)
    assert PX4.mode_name(mission) == "AUTO.MISSION"
    assert PX4.mode_name(PX4.custom_mode(4, 99)) == "AUTO.99"
    assert PX4.mode_name(PX4.custom_mode(42)) == "PX4_42"
    # every name pymavlink's own interpreter gives agrees (it drops the AUTO. prefix)
    for main in range(1, 9):
        for sub in range(0, 9):
            cm = PX4.custom_mode(main, sub if main == 4 else 0)
            ours = PX4.mode_name(cm).removeprefix("AUTO.")
            theirs = mavutil.interpret_px4_mode(0, cm)
            if theirs != "UNKNOWN":
                assert ours == {"FOLLOWME": "FOLLOW_TARGET"}.get(theirs, theirs), (main, sub)


def test_families_by_heartbeat_id() -> None:
    assert autopilot_for(mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA) is ArduPilot
    assert autopilot_for(mavlink.MAV_AUTOPILOT_PX4) is PX4
    assert autopilot_for(mavlink.MAV_AUTOPILOT_GENERIC) is UnknownAutopilot
    assert UnknownAutopilot.mode_name(15) == "MODE_15"
    assert (ArduPilot.airspeed_is_eas, PX4.airspeed_is_eas, UnknownAutopilot.airspeed_is_eas) == (
        True,
        False,
        False,
    )


def test_guided_mode_per_family() -> None:
    assert ArduPilot.in_guided(15) and not ArduPilot.in_guided(12)
    assert PX4.in_guided(PX4.custom_mode(6)) and not PX4.in_guided(PX4.custom_mode(4, 3))
    assert not UnknownAutopilot.in_guided(15)


def test_each_profile_names_its_family_and_its_airspeed() -> None:
    assert set(PROFILES) == {"ardupilot", "ardupilot-heading", "px4"}
    eas, tas = ProfileConfig(), ProfileConfig(airspeed_is_eas=False)
    for name in ("ardupilot", "ardupilot-heading"):
        cls = get_profile(name)
        assert cls.family is ArduPilot
        assert cls.speaks_eas(eas) and not cls.speaks_eas(tas)
    px4 = get_profile("px4")
    assert px4.family is PX4 and not px4.speaks_eas(eas) and not px4.speaks_eas(tas)
    with pytest.raises(KeyError, match="unknown autopilot profile 'inav'"):
        get_profile("inav")


def test_sitl_personalities_use_pymavlinks_modes() -> None:
    from sim.personality import ArduPlane, Px4

    for number, name in ArduPlane.MODES.items():
        assert mavutil.mode_mapping_apm[number] == name
    assert ArduPlane.GUIDED == ArduPilot.mode_number("GUIDED")
    for main, name in Px4.MAIN.items():
        assert PX4.main_modes[main] == name
    for sub, name in Px4.AUTO_SUB.items():
        assert PX4.auto_modes[sub] == name


#: a branch on an autopilot's name or id: `== "px4"`, `"px4" if`, `== MAV_AUTOPILOT_PX4`, ...
BRANCH = re.compile(
    r"""[=!]=\s*["'](px4|ardupilot|ardupilot-heading|ArduPlane|PX4|ArduPilot)["']"""
    r"""|["'](px4|ardupilot|ArduPlane|PX4)["']\s*[=!]="""
    r"""|["'](px4|ardupilot)["']\s+if\s"""
    r"""|[=!]=\s*(\w+\.)*MAV_AUTOPILOT_\w+|MAV_AUTOPILOT_\w+\s*[=!]="""
)


def test_the_scan_sees_a_branch() -> None:
    for line in (
        'family = "px4" if args.profile == "px4" else "ardupilot"',
        "if hb.autopilot == mavlink.MAV_AUTOPILOT_PX4:",
        'mode = x if self.sv.personality.name == "ArduPlane" else y',
    ):
        assert BRANCH.search(line), line
    assert not BRANCH.search("return FAMILIES.get(int(mav_autopilot), UnknownAutopilot)")


def test_no_autopilot_branches_outside_their_classes() -> None:
    files = [
        *(ROOT / "mission").rglob("*.py"),
        *(ROOT / "sim").rglob("*.py"),
        *(ROOT / "autopilot_bridge").rglob("*.py"),
        *(ROOT / "benchmarks").rglob("*.py"),
        *(ROOT / "tests").glob("_*.py"),
    ]
    assert len(files) > 40
    hits = [
        f"{p.relative_to(ROOT)}:{i}: {line.strip()}"
        for p in files
        for i, line in enumerate(p.read_text(encoding="utf-8").splitlines(), 1)
        if BRANCH.search(line)
    ]
    assert hits == []
