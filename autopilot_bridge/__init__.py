"""skyform autopilot bridge: MAVLink links to ArduPlane (pymavlink) and PX4 (mavsdk).

The usual entry points are re-exported here; see README.md for the profile contract.
"""

from autopilot_bridge.bridge import Bridge, BridgeConfig, VehicleReport, setpoints_from_plan
from autopilot_bridge.failsafe import FailsafeConfig, LossEvent, VehicleStatus
from autopilot_bridge.link import CommandError, CommandTimeoutError, LinkConfig, LinkError
from autopilot_bridge.profile import AutopilotProfile, PrepareError, ProfileConfig, Setpoint
from autopilot_bridge.profiles import PROFILES, get_profile
from autopilot_bridge.telemetry import VehicleState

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
