"""Airframes known without running a simulator: a small table of default envelopes.

Sources: stall speeds are the 1-g sea-level stall speeds Vs = sqrt(2 m g / (rho0 S CLmax)) of the
JSBSim 1.3.3 models shipped in the ``jsbsim`` package (mass after ``run_ic()``, CLmax from a static
alpha sweep), as measured in the project's JSBSim notes (shared/reference/jsbsim.md):
c172p 853 kg, 16.17 m^2, CLmax 1.47 -> 24.0 m/s; J3Cub 439 kg, 16.58 m^2, CLmax 1.61 -> 16.2 m/s;
pa28 898 kg, 14.86 m^2, CLmax 1.91 -> 22.5 m/s.  The other limits are conservative operating
choices for formation work (ArduPlane's default roll limit LIM_ROLL_CD is 45 deg; we keep 35-40
deg), documented per entry. ``skyform envelope AIRFRAME`` re-derives them by flying the model.
``ardupilot_plane`` (ArduPilot SITL's built-in ``plane``) is measured instead, by flying the real
autopilot (sim/measure_arduplane.py -> sim/data/arduplane_plane.json).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from planner.core.envelope import Envelope


@dataclass(frozen=True)
class Airframe:
    """A named airframe with its default envelope.

    Attributes:
        name: airframe name as written in mission files (the JSBSim model name where one exists).
        envelope: default limits.
        cruise_mps: a comfortable cruise airspeed inside the envelope.
        source: where the numbers come from.
    """

    name: str
    envelope: Envelope
    cruise_mps: float
    source: str


def _deg(x: float) -> float:
    return math.radians(x)


AIRFRAMES: dict[str, Airframe] = {
    "c172p": Airframe(
        "c172p",
        Envelope(
            v_stall_mps=24.0,
            v_min_mps=30.0,  # 1.25 Vs
            v_max_mps=55.0,  # ~107 KTAS, below Vno 129 KCAS, where the model trims easily
            bank_max_rad=_deg(35.0),
            r_min_m=250.0,  # bank 35 deg at 40 m/s gives 233 m
            accel_max_mps2=0.5,  # power-limited: full throttle gives ~0.7 m/s^2 at 40 m/s
            turn_accel_max_rps2=0.03,  # ~12 deg/s roll rate at 40 m/s
            stall_margin=1.2,
            climb_rate_max_mps=3.0,
        ),
        cruise_mps=40.0,
        source="JSBSim 1.3.3 c172p: static alpha sweep, shared/reference/jsbsim.md",
    ),
    "J3Cub": Airframe(
        "J3Cub",
        Envelope(
            v_stall_mps=16.2,
            v_min_mps=20.0,
            v_max_mps=30.0,  # the model trims poorly above ~60 kt
            bank_max_rad=_deg(35.0),
            r_min_m=150.0,
            accel_max_mps2=0.4,
            turn_accel_max_rps2=0.03,
            stall_margin=1.2,
            climb_rate_max_mps=2.0,
        ),
        cruise_mps=25.0,
        source="JSBSim 1.3.3 J3Cub: static alpha sweep, shared/reference/jsbsim.md",
    ),
    "pa28": Airframe(
        "pa28",
        Envelope(
            v_stall_mps=22.5,
            v_min_mps=28.0,
            v_max_mps=55.0,
            bank_max_rad=_deg(35.0),
            r_min_m=250.0,
            accel_max_mps2=0.5,
            turn_accel_max_rps2=0.03,
            stall_margin=1.2,
            climb_rate_max_mps=3.0,
        ),
        cruise_mps=40.0,
        source="JSBSim 1.3.3 pa28: static alpha sweep, shared/reference/jsbsim.md",
    ),
    # skyform's own small-UAV model, sim/aircraft/skywalker_x8 (Skywalker X8 flying wing, 3.364 kg,
    # 2.1 m span, aerodynamics of Gryte et al., ICUAS 2018, with a Beard & McLain 2012 stall
    # blend): static alpha sweep CLmax 0.811 at 11.5 deg, 0.75 m^2 -> Vs 9.41 m/s; held 45 deg
    # of bank at 14-16 m/s with the sim.vehicle inner loop (``skyform envelope skywalker_x8``).
    "skywalker_x8": Airframe(
        "skywalker_x8",
        Envelope(
            v_stall_mps=9.4,
            v_min_mps=12.0,  # 1.28 Vs
            v_max_mps=24.0,  # level top speed of the model's thrust ~26 m/s
            bank_max_rad=_deg(35.0),
            r_min_m=40.0,  # bank 35 deg at 14 m/s gives 29 m; keep room
            accel_max_mps2=1.0,  # full throttle gives ~5 m/s^2 at 18 m/s; keep it gentle
            turn_accel_max_rps2=0.1,
            stall_margin=1.2,
            climb_rate_max_mps=3.0,
        ),
        cruise_mps=18.0,
        source="skyform JSBSim model sim/aircraft/skywalker_x8 (Gryte et al. 2018 aerodynamics): "
        "static alpha sweep and inner-loop turn flights",
    ),
    # ArduPilot SITL's built-in "plane" (2 kg, SIM_Plane physics) flown by the real autopilot
    # (ArduPlane V4.7.0-dev, plane.parm): every limit below comes from
    # sim/data/arduplane_plane.json, written by sim/measure_arduplane.py from the autopilot's own
    # telemetry (method in its docstring); tests/planner/test_airframe_ardupilot_plane.py checks
    # this entry against that file.
    # Airspeeds: the autopilot speaks EAS (airspeed sensor, GUIDED_CHANGE_SPEED, AIRSPEED_MIN/MAX),
    # the planner TAS.  Measured EAS are converted with the ISA density at 600 m AMSL (the
    # missions' height over the 510 m home: TAS = 1.029 EAS), where a TAS limit is the stricter
    # one; the bridge converts back (ProfileConfig.airspeed_is_eas).
    # The JSBSim model sim/aircraft/ardupilot_plane reproduces the same physics for our SITL.
    "ardupilot_plane": Airframe(
        "ardupilot_plane",
        Envelope(
            # highest of 5 power-off slow-downs, 7.14-7.24 m/s EAS (mean 7.18): 7.24 EAS = 7.45
            # TAS at 600 m, rounded up.  Elevator-limited (full up elevator at alpha ~6 deg, long
            # before the wing's CLmax), i.e. the minimum steady 1-g flight speed
            v_stall_mps=7.5,
            # 1.6 Vs, and 11.7 m/s EAS at 600 m: above AIRSPEED_MIN 10 EAS up to ~3.5 km AMSL;
            # TECS held 12 (and 10) m/s EAS level, and 45 deg turns at 12 m/s EAS
            v_min_mps=12.0,
            # 27.2 m/s EAS at 600 m (<= AIRSPEED_MAX 30 EAS at any altitude above sea level);
            # TECS held 30 EAS at 89 % throttle, full throttle gives 31.9 EAS level
            v_max_mps=28.0,
            # 20 deg inside ROLL_LIMIT_DEG 65; held within 0.6 m of altitude at 12-29 m/s (55 and
            # 60 deg were held too from 16 m/s EAS up).  The aircraft slips in turns (SIM_Plane's
            # yaw damping on unit inertia): at 45 deg of bank it turns like a coordinated 36 deg
            bank_max_rad=_deg(45.0),
            # measured 125.2 m at 28 m/s EAS (29.2 TAS, above v_max) and 45 deg, rounded up to 5 m
            # (the coordinated formula would say 80 m: the slip makes it 1.44x wider)
            r_min_m=130.0,
            # TECS speed steps (p3 = 0) achieved 0.53-0.95 m/s^2 mean (10-90 %), 1.1-1.9 peak
            accel_max_mps2=0.4,
            # rolling into 45 deg (~92 deg/s roll rate) the turn rate changed at >= 0.50 rad/s^2
            turn_accel_max_rps2=0.15,
            stall_margin=1.2,
            # GUIDED_CHANGE_ALTITUDE +-50 m at cruise: 3.9-4.0 m/s mean, 4.8 peak (TECS_CLMB_MAX 5)
            climb_rate_max_mps=3.0,
        ),
        cruise_mps=22.0,  # AIRSPEED_CRUISE (22 TAS = 21.4 EAS at 600 m)
        source="ArduPilot SITL plane (ArduPlane V4.7.0-dev) flown by the real autopilot: "
        "sim/data/arduplane_plane.json by sim/measure_arduplane.py (power-off slow-downs, "
        "GUIDED level turns, TECS speed/altitude steps, roll steps); EAS -> TAS at 600 m AMSL",
    ),
}


def airframe(name: str) -> Airframe:
    """Look up an airframe by name (raises KeyError naming the known ones)."""
    try:
        return AIRFRAMES[name]
    except KeyError:
        known = ", ".join(sorted(AIRFRAMES))
        raise KeyError(f"unknown airframe {name!r} (known: {known})") from None
