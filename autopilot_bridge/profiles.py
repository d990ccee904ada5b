"""The profile registry: profile name -> :class:`~autopilot_bridge.profile.AutopilotProfile`.

Above the profile modules (it imports them), so nothing in the package imports back up into a
module that imports it: the intra-package import graph stays acyclic
(``tests/bridge/test_bridge_imports.py``).
"""

from __future__ import annotations

from autopilot_bridge.ardupilot import ArduPlaneGuided, ArduPlaneGuidedHeading
from autopilot_bridge.profile import AutopilotProfile
from autopilot_bridge.px4 import Px4Offboard

#: profile name -> class (``ardupilot``, ``ardupilot-heading``, ``px4``)
PROFILES: dict[str, type[AutopilotProfile]] = {
    c.name: c for c in (ArduPlaneGuided, ArduPlaneGuidedHeading, Px4Offboard)
}


def get_profile(name: str) -> type[AutopilotProfile]:
    """The profile class called ``name`` (KeyError naming the known ones otherwise)."""
    try:
        return PROFILES[name]
    except KeyError:
        raise KeyError(
            f"unknown autopilot profile {name!r} (known: {', '.join(sorted(PROFILES))})"
        ) from None
