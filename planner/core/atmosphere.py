"""The ISA troposphere, as far as airspeeds need it: equivalent <-> true airspeed.

Plans, the trackers and skyform's SITL use true airspeed; ArduPlane speaks equivalent airspeed
(its airspeed sensor, GUIDED_CHANGE_SPEED, AIRSPEED_MIN/MAX).  One conversion, used by the
bridge, the measurement of real autopilots and the tests: EAS = TAS sqrt(rho / rho0) with the
ISA density ratio sigma = (1 - h / 44330.8 m)^4.2559 (altitude above mean sea level).
"""

from __future__ import annotations

import math

_ISA_H0_M = 44330.8
_ISA_EXP = 4.2559


def density_ratio(alt_amsl_m: float) -> float:
    """ISA density ratio rho / rho0 at ``alt_amsl_m`` (m; clamped below -500 m)."""
    return max(1.0 - max(alt_amsl_m, -500.0) / _ISA_H0_M, 1e-3) ** _ISA_EXP


def eas_to_tas(eas_mps: float, alt_amsl_m: float) -> float:
    """Equivalent -> true airspeed (m/s) with the ISA density ratio at ``alt_amsl_m`` (m)."""
    return eas_mps / math.sqrt(density_ratio(alt_amsl_m))


def tas_to_eas(tas_mps: float, alt_amsl_m: float) -> float:
    """True -> equivalent airspeed (m/s), the inverse of :func:`eas_to_tas`."""
    return tas_mps * math.sqrt(density_ratio(alt_amsl_m))
