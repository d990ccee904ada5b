"""skyform autopilot bridge: MAVLink links to ArduPlane (pymavlink) and PX4 (mavsdk).

The usual entry points are re-exported here; see README.md for the profile contract.  They are
loaded on first use (PEP 562 ``__getattr__``), so importing one light submodule, such as
:mod:`autopilot_bridge.connection` for ``skyform validate``, does not load pymavlink.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from autopilot_bridge.bridge import Bridge, BridgeConfig, VehicleReport, setpoints_from_plan
    from autopilot_bridge.failsafe import FailsafeConfig, LossEvent, VehicleStatus
    from autopilot_bridge.link import CommandError, CommandTimeoutError, LinkConfig, LinkError
    from autopilot_bridge.profile import AutopilotProfile, PrepareError, ProfileConfig, Setpoint
    from autopilot_bridge.profiles import PROFILES, get_profile
    from autopilot_bridge.telemetry import VehicleState

_HOME = {
    "Bridge": "bridge",
    "BridgeConfig": "bridge",
    "VehicleReport": "bridge",
    "setpoints_from_plan": "bridge",
    "FailsafeConfig": "failsafe",
    "LossEvent": "failsafe",
    "VehicleStatus": "failsafe",
    "CommandError": "link",
    "CommandTimeoutError": "link",
    "LinkConfig": "link",
    "LinkError": "link",
    "AutopilotProfile": "profile",
    "PrepareError": "profile",
    "ProfileConfig": "profile",
    "Setpoint": "profile",
    "PROFILES": "profiles",
    "get_profile": "profiles",
    "VehicleState": "telemetry",
}
"""Each re-exported name -> the submodule that defines it."""

__all__ = [
    "PROFILES",
    "AutopilotProfile",
    "Bridge",
    "BridgeConfig",
    "CommandError",
    "CommandTimeoutError",
    "FailsafeConfig",
    "LinkConfig",
    "LinkError",
    "LossEvent",
    "PrepareError",
    "ProfileConfig",
    "Setpoint",
    "VehicleReport",
    "VehicleState",
    "VehicleStatus",
    "get_profile",
    "setpoints_from_plan",
]


def __getattr__(name: str) -> object:
    """Load a re-exported name from its submodule on first use.

    name: the attribute asked for; raises AttributeError when it is not one of ``__all__``.
    """
    if name not in _HOME:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{_HOME[name]}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    """The module's names, the lazily loaded re-exports included."""
    return sorted({*globals(), *__all__})
