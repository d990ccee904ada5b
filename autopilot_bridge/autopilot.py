"""Autopilot families: what a HEARTBEAT's ``autopilot`` field means to the bridge, one class each.

In the spirit of skybrush-server's per-autopilot classes, :class:`ArduPilot`, :class:`PX4` and
:class:`UnknownAutopilot` hold every quirk needed to *read* a vehicle: its flight-mode names
(pymavlink's own tables: ``mavutil.mode_mapping_apm`` for ArduPlane, the
``mavutil.PX4_CUSTOM_MAIN_MODE_*`` / ``PX4_CUSTOM_SUB_MODE_AUTO_*`` numbers for PX4), whether
its VFR_HUD airspeed is equivalent airspeed, its guided mode, and the modes in which the
autopilot (not a pilot, not a failsafe) flies the aircraft.  :func:`autopilot_for` picks the
class for a MAV_AUTOPILOT id; how a family is *commanded* lives on its profile
(:mod:`autopilot_bridge.ardupilot`, :mod:`autopilot_bridge.px4`), which names its family.

Imports nothing of the package (only pymavlink), so every other module may use it.
"""

from __future__ import annotations

from typing import ClassVar

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink


class Autopilot:
    """One autopilot family (class-level facts only; never instantiated)."""

    #: HEARTBEAT.autopilot (MAV_AUTOPILOT_*) of the family
    mav_autopilot: ClassVar[int] = mavlink.MAV_AUTOPILOT_GENERIC
    #: the family as messages name it
    label: ClassVar[str] = "unknown"
    #: VFR_HUD airspeed (and the speed commands) are equivalent airspeed, not true
    airspeed_is_eas: ClassVar[bool] = False
    #: the mode the bridge guides in ('' when none)
    guided_mode: ClassVar[str] = ""
    #: modes in which the autopilot itself flies the aircraft (``skyform fly``'s default check)
    autonomous_modes: ClassVar[tuple[str, ...]] = ()

    @classmethod
    def mode_name(cls, custom_mode: int) -> str:
        """The flight mode's name for HEARTBEAT.custom_mode ``custom_mode``."""
        return f"MODE_{int(custom_mode)}"

    @classmethod
    def in_guided(cls, custom_mode: int) -> bool:
        """True when HEARTBEAT.custom_mode ``custom_mode`` is :attr:`guided_mode`."""
        return bool(cls.guided_mode) and cls.mode_name(custom_mode) == cls.guided_mode


class ArduPilot(Autopilot):
    """ArduPlane: custom_mode is the mode number; VFR_HUD airspeed is EAS."""

    mav_autopilot = mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
    label = "ArduPilot"
    airspeed_is_eas = True
    guided_mode = "GUIDED"
    autonomous_modes = ("GUIDED", "LOITER", "CIRCLE", "AUTO", "CRUISE", "FBWB")
    #: ArduPlane's mode number -> name, as pymavlink spells them
    modes: ClassVar[dict[int, str]] = dict(mavutil.mode_mapping_apm)

    @classmethod
    def mode_name(cls, custom_mode: int) -> str:
        """ArduPlane's name of mode number ``custom_mode`` (``MODE_N`` when unknown)."""
        return cls.modes.get(int(custom_mode), f"MODE_{int(custom_mode)}")

    @classmethod
    def mode_number(cls, name: str) -> int:
        """ArduPlane's mode number of ``name`` (KeyError when it has none)."""
        for number, n in cls.modes.items():
            if n == name:
                return number
        raise KeyError(f"ArduPlane has no mode {name!r}")


def _pymavlink_px4_modes(prefix: str) -> dict[int, str]:
    """pymavlink's PX4 mode constants starting with ``prefix``: number -> name."""
    return {
        int(getattr(mavutil, k)): k.removeprefix(prefix)
        for k in sorted(dir(mavutil))
        if k.startswith(prefix)
    }


class PX4(Autopilot):
    """PX4: main mode in custom_mode byte 2, AUTO sub mode in byte 3; true airspeed."""

    mav_autopilot = mavlink.MAV_AUTOPILOT_PX4
    label = "PX4"
    airspeed_is_eas = False
    guided_mode = "OFFBOARD"
    autonomous_modes = ("OFFBOARD", "AUTO.LOITER", "AUTO.MISSION")
    #: main modes (custom_mode bits 16-23): MANUAL, ALTCTL, POSCTL, AUTO, ACRO, OFFBOARD, ...
    main_modes: ClassVar[dict[int, str]] = _pymavlink_px4_modes("PX4_CUSTOM_MAIN_MODE_")
    #: AUTO sub modes (bits 24-31): READY, TAKEOFF, LOITER, MISSION, RTL, LAND, RTGS, ...
    auto_modes: ClassVar[dict[int, str]] = _pymavlink_px4_modes("PX4_CUSTOM_SUB_MODE_AUTO_")
    AUTO: ClassVar[int] = mavutil.PX4_CUSTOM_MAIN_MODE_AUTO

    @staticmethod
    def custom_mode(main: int, sub: int = 0) -> int:
        """HEARTBEAT.custom_mode of main mode ``main`` and sub mode ``sub``."""
        return (int(main) << 16) | (int(sub) << 24)

    @classmethod
    def mode_name(cls, custom_mode: int) -> str:
        """``MAIN`` or ``AUTO.SUB`` (``PX4_N`` / ``AUTO.N`` for numbers pymavlink lacks)."""
        main = (int(custom_mode) >> 16) & 0xFF
        sub = (int(custom_mode) >> 24) & 0xFF
        name = cls.main_modes.get(main, f"PX4_{main}")
        if main == cls.AUTO:
            name += "." + cls.auto_modes.get(sub, str(sub))
        return name


class UnknownAutopilot(Autopilot):
    """Any other MAV_AUTOPILOT: modes by number, airspeed taken as true airspeed."""


#: the known families by MAV_AUTOPILOT id
FAMILIES: dict[int, type[Autopilot]] = {c.mav_autopilot: c for c in (ArduPilot, PX4)}


def autopilot_for(mav_autopilot: int) -> type[Autopilot]:
    """The family of HEARTBEAT.autopilot ``mav_autopilot`` (:class:`UnknownAutopilot` if none)."""
    return FAMILIES.get(int(mav_autopilot), UnknownAutopilot)
