"""One JSBSim fixed-wing aircraft with an inner-loop autopilot (bank, altitude, airspeed, yaw).

:class:`JsbsimVehicle` loads a JSBSim model (the package's own aircraft, or a project folder
holding ``aircraft/<model>/<model>.xml``), starts the engine, trims it in level flight at the
mission's initial state, then flies targets given by :meth:`JsbsimVehicle.set_targets`:

* lateral (the most recent of these wins): a bank angle, a turn rate (bank
  ``phi = atan(V_true * omega / g)``), or a heading to hold (turn rate proportional to the heading
  error); always clipped to :attr:`JsbsimVehicle.bank_limit_rad`;
* altitude (AMSL, m) through pitch: climb-rate command from the altitude error, pitch from the
  climb-rate error, elevator from a PI pitch loop with pitch-rate damping;
* true airspeed (m/s) through throttle (PI about the trim throttle);
* sideslip damping with the rudder (beta feedback plus a yaw-rate damper about the coordinated
  yaw rate), which removes most of the turn-rate shortfall of an uncoordinated turn.

The loop runs every ``control_every`` JSBSim steps (default 3: 40 Hz at the default 120 Hz
integration rate); property nodes are cached because ``fdm[name]`` lookups dominate otherwise.

Wind: the mission's steady wind (towards north/east) from t = 0 (the aircraft starts with its
trimmed air-relative velocity, the wind added to its ground velocity, so there is no start-up
transient); a wind that varies with altitude and time (``WindSpec.variation`` / ``gradient``)
is flown as :class:`planner.core.wind.WindField`, evaluated at every control step; plus optional
turbulence. Turbulence is our own deterministic Dryden-like model:
per axis a first-order Gauss-Markov process (the Dryden spectrum's first-order approximation)
with correlation length ``length_m`` and standard deviation ``sigma_mps``, advanced with the
true airspeed, drawn from ``numpy.random.default_rng(seed)`` so a seed reproduces the gusts.
Turbulence keys (``WindSpec.turbulence``): ``sigma_mps`` (horizontal, default 1.0),
``sigma_w_mps`` (vertical, default 0.5 * sigma_mps), ``length_m`` (default 300, about
MIL-F-8785C's low-altitude L_u at 1000 ft). An empty dict, or ``sigma_mps: 0``, means none.
JSBSim's own turbulence is not used: its random generator is not seeded per instance in 1.3.3.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

import numpy as np

from planner.core.envelope import G0_MPS2
from planner.core.frames import FT_M, LocalFrame, wrap_2pi, wrap_pi
from planner.core.spec import InitialState, WindSpec

_STALL_PROPS = ("aero/stall-hyst-norm",)


@dataclass(frozen=True)
class FlownState:
    """Flown state of one vehicle at one instant (SI; angles in rad, clockwise heading).

    Attributes:
        t_s: simulation time, s.
        north_m, east_m, up_m: position in the mission's local frame, m.
        lat_deg, lon_deg: geodetic position, deg.
        alt_m: altitude above mean sea level, m.
        heading_rad: true heading (nose direction), [0, 2 pi).
        course_rad: course over ground, [0, 2 pi).
        airspeed_mps: true airspeed, m/s.
        cas_mps: calibrated airspeed, m/s.
        groundspeed_mps: horizontal ground speed, m/s.
        climb_rate_mps: vertical speed, positive up, m/s.
        roll_rad, pitch_rad: Euler angles, rad (roll positive right wing down).
        turn_rate_rps: heading rate psi-dot, rad/s (positive right).
        alpha_rad, beta_rad: angle of attack and sideslip, rad.
        nz_g: normal load factor (1 in level flight), g.
        elevator_norm: elevator position normalised to [-1, 1], JSBSim sign (-1 = full nose up).
        throttle_norm: throttle command, [0, 1].
        stall_flag: the model's stall indicator (``aero/stall-hyst-norm``: 0 flying, 1 stalled),
            nan when the model has none.
        wind_north_mps, wind_east_mps: wind at the aircraft (steady + gust), towards, m/s.
    """

    t_s: float
    north_m: float
    east_m: float
    up_m: float
    lat_deg: float
    lon_deg: float
    alt_m: float
    heading_rad: float
    course_rad: float
    airspeed_mps: float
    cas_mps: float
    groundspeed_mps: float
    climb_rate_mps: float
    roll_rad: float
    pitch_rad: float
    turn_rate_rps: float
    alpha_rad: float
    beta_rad: float
    nz_g: float
    elevator_norm: float
    throttle_norm: float
    stall_flag: float
    wind_north_mps: float
    wind_east_mps: float


@dataclass(frozen=True)
class Gains:
    """Inner-loop gains (units: control-norm per rad, per rad/s, per m/s, ...).

    Attributes:
        roll_kp, roll_ki, roll_kd: aileron per rad of bank error, per rad*s, per rad/s roll rate.
        pitch_kp, pitch_ki, pitch_kq: elevator per rad pitch error, per rad*s, per rad/s.
        alt_k: climb-rate command per m of altitude error, 1/s.
        climb_kp, climb_ki: pitch command per m/s of climb-rate error, rad/(m/s), rad/m.
        speed_kp, speed_ki: throttle per m/s of airspeed error, per m.
        beta_k: rudder per rad of sideslip.
        yaw_kr: rudder per rad/s of yaw rate beyond the coordinated rate.
        turn_ki: extra bank per rad of integrated turn-rate error (turn-rate mode only), 1/s.
        heading_k: turn-rate command per rad of heading error, 1/s.
        yaw_ref_mps: above this true airspeed the rudder gains scale with (yaw_ref / V)^2,
            i.e. inversely with dynamic pressure (0: no scheduling), m/s.
        pitch_max_rad: pitch command limit, rad.
        climb_max_mps: climb/sink command limit, m/s.
    """

    roll_kp: float = 2.0
    roll_ki: float = 0.3
    roll_kd: float = 0.4
    pitch_kp: float = 3.0
    pitch_ki: float = 1.0
    pitch_kq: float = 1.0
    alt_k: float = 0.15
    climb_kp: float = 0.04
    climb_ki: float = 0.01
    speed_kp: float = 0.08
    speed_ki: float = 0.02
    beta_k: float = 2.0
    yaw_kr: float = 0.3
    turn_ki: float = 0.5
    heading_k: float = 0.5
    yaw_ref_mps: float = 0.0
    pitch_max_rad: float = math.radians(15.0)
    climb_max_mps: float = 3.0


#: Per-model gains; unknown models use the defaults.
MODEL_GAINS: dict[str, Gains] = {
    "c172p": Gains(beta_k=8.0, yaw_kr=1.0, yaw_ref_mps=40.0),
    # the Cub's rudder is strong: the c172p's sideslip gains make it diverge
    "J3Cub": Gains(roll_kp=2.5, roll_kd=0.5, speed_kp=0.12, climb_max_mps=2.0),
}


class TrimError(RuntimeError):
    """JSBSim could not trim the model at the requested state."""


def _fdm(root_dir: str | None) -> object:
    os.environ.setdefault("JSBSIM_DEBUG", "0")  # silence the banner printed by the constructor
    import jsbsim

    f = jsbsim.FGFDMExec(root_dir)
    f.set_debug_level(0)
    return f


class JsbsimVehicle:
    """A trimmed JSBSim aircraft flying inner-loop targets.

    Args:
        model: JSBSim model name (``c172p``, ``J3Cub``, or one under ``root_dir``).
        initial: state at t = 0 (local frame; airspeed is true airspeed).
        origin: the mission's local frame.
        wind: steady wind plus optional turbulence, or None.
        dt_s: JSBSim integration step, s.
        root_dir: JSBSim root holding ``aircraft/<model>/<model>.xml``; None = the package's.
        seed: seed of the turbulence generator.
        control_every: run the inner loop every this many JSBSim steps.
        gains: inner-loop gains (default: :data:`MODEL_GAINS` for the model, else ``Gains()``).

    Raises:
        TrimError: the model cannot be trimmed at the initial state.
        ValueError: the model cannot be loaded.
    """

    def __init__(
        self,
        model: str,
        initial: InitialState,
        origin: LocalFrame,
        wind: WindSpec | None = None,
        dt_s: float = 1 / 120,
        root_dir: str | None = None,
        seed: int = 0,
        control_every: int = 3,
        gains: Gains | None = None,
    ) -> None:
        import jsbsim

        self.model = model
        self.origin = origin
        self._local = origin.fast  # state() runs at telemetry rate for every vehicle
        self.dt_s = float(dt_s)
        self.control_every = max(1, int(control_every))
        self.gains = gains or MODEL_GAINS.get(model, Gains())
        #: largest bank the inner loop commands, rad (ArduPlane ROLL_LIMIT_DEG default 45)
        self.bank_limit_rad = math.radians(45.0)
        f = _fdm(root_dir)
        self._f = f
        f.disable_output()  # models with <output> would write CSV files into the cwd
        f.set_dt(self.dt_s)
        try:
            ok = f.load_model(model)
        except Exception as e:  # jsbsim raises a BaseError subclass
            raise ValueError(f"cannot load JSBSim model {model!r}: {e}") from e
        if not ok:
            raise ValueError(f"cannot load JSBSim model {model!r} (root {root_dir or 'package'})")
        f.disable_output()
        pm = f.get_property_manager()
        self._pm = pm
        lat, lon, alt = origin.to_geodetic(initial.north_m, initial.east_m, initial.up_m)
        self._set("ic/lat-geod-deg", lat)
        self._set("ic/long-gc-deg", lon)
        self._set("ic/h-sl-ft", alt / FT_M)
        self._set("ic/terrain-elevation-ft", 0.0)
        self._set("ic/vt-fps", initial.airspeed_mps / FT_M)
        self._set("ic/psi-true-deg", math.degrees(initial.heading_rad) % 360.0)
        self._set("ic/gamma-deg", 0.0)
        f.run_ic()
        self._set("fcs/mixture-cmd-norm", 1.0)
        self._set("propulsion/magneto_cmd", 3)
        self._set("propulsion/starter_cmd", 1)
        self._set("fcs/throttle-cmd-norm", 0.8)
        self._set("propulsion/set-running", -1)
        f.run()
        try:
            f["simulation/do_simple_trim"] = 1
        except jsbsim.TrimFailureError as e:
            raise TrimError(
                f"JSBSim cannot trim {model} in level flight at "
                f"{initial.airspeed_mps:.1f} m/s true airspeed, {alt:.0f} m AMSL: {e}"
            ) from e
        self._thr_trim = float(f["fcs/throttle-cmd-norm"])
        self._theta_trim = float(f["attitude/theta-rad"])
        self._alpha_trim = float(f["aero/alpha-rad"])
        # Re-initialise with the wind: same attitude and air-relative body velocity, the wind
        # added to the ground velocity (JSBSim's trim zeroes the wind).
        self._wind_n = wind.north_mps if wind else 0.0
        self._wind_e = wind.east_mps if wind else 0.0
        # a mission wind that varies with altitude and time (planner.core.wind.WindField): flown as
        # the same field the planner uses, evaluated at every control step
        self._field = None
        if wind is not None and not getattr(wind, "steady", True):
            from planner.core.wind import WindField

            self._field = WindField.from_spec(wind)
            self._wind_n, self._wind_e = self._field.at(initial.up_m, 0.0)
        if self._wind_n or self._wind_e:
            self._reinit_with_wind(self._wind_n / FT_M, self._wind_e / FT_M)
        self._init_turbulence(wind, seed)
        self._cache_nodes()
        self._stall_node = next((pm.get_node(p) for p in _STALL_PROPS if pm.hasNode(p)), None)
        g_node = "accelerations/gravity-ft_sec2"
        self._g = float(f[g_node]) * FT_M if pm.hasNode(g_node) else G0_MPS2
        # targets
        self._lat_mode = "roll"
        self._roll_c = 0.0
        self._omega_c = 0.0
        self._heading_c = initial.heading_rad
        self._v_c = float(initial.airspeed_mps)
        self._h_c = alt
        self._pitch_c: float | None = None
        self._thr_c: float | None = None
        # integrators
        self._i_roll = 0.0
        self._i_turn = 0.0
        self._i_pitch = 0.0
        self._i_climb = 0.0
        self._i_speed = 0.0
        self._n = 0
        self._t0 = float(f.get_sim_time())

    # --- setup helpers ---------------------------------------------------------------------
    def _set(self, name: str, value: float) -> None:
        """Write a property that must exist (a misspelt write would silently create one)."""
        if not self._pm.hasNode(name):
            raise ValueError(f"JSBSim model {self.model!r} has no property {name!r}")
        self._f[name] = value

    def _reinit_with_wind(self, wn_fps: float, we_fps: float) -> None:
        f = self._f
        phi, th, psi = f["attitude/phi-rad"], f["attitude/theta-rad"], f["attitude/psi-rad"]
        u, v, w = f["velocities/u-fps"], f["velocities/v-fps"], f["velocities/w-fps"]
        cph, sph, cth, sth = math.cos(phi), math.sin(phi), math.cos(th), math.sin(th)
        cps, sps = math.cos(psi), math.sin(psi)
        # rows of the NED -> body rotation applied to the (north, east, 0) wind
        wb = (
            cth * cps * wn_fps + cth * sps * we_fps,
            (sph * sth * cps - cph * sps) * wn_fps + (sph * sth * sps + cph * cps) * we_fps,
            (cph * sth * cps + sph * sps) * wn_fps + (cph * sth * sps - sph * cps) * we_fps,
        )
        self._set("ic/phi-rad", phi)
        self._set("ic/theta-rad", th)
        self._set("ic/psi-true-rad", psi)
        self._set("ic/vw-mag-fps", math.hypot(wn_fps, we_fps))
        self._set("ic/vw-dir-deg", math.degrees(math.atan2(we_fps, wn_fps)))  # towards
        self._set("ic/u-fps", u + wb[0])
        self._set("ic/v-fps", v + wb[1])
        self._set("ic/w-fps", w + wb[2])
        f.run_ic()

    def _init_turbulence(self, wind: WindSpec | None, seed: int) -> None:
        turb = dict(wind.turbulence) if wind else {}
        sigma = float(turb.get("sigma_mps", 1.0)) if turb else 0.0
        self._turb_sigma = (sigma, sigma, float(turb.get("sigma_w_mps", 0.5 * sigma)))
        self._turb_len = float(turb.get("length_m", 300.0))
        self._turb_on = sigma > 0.0
        self._rng = np.random.default_rng(seed)
        self._gust = [0.0, 0.0, 0.0]

    def _cache_nodes(self) -> None:
        g = self._pm.get_node
        names = {
            "vt": "velocities/vt-fps",
            "vc": "velocities/vc-fps",
            "phi": "attitude/phi-rad",
            "theta": "attitude/theta-rad",
            "psi": "attitude/psi-rad",
            "p": "velocities/p-rad_sec",
            "q": "velocities/q-rad_sec",
            "r": "velocities/r-rad_sec",
            "h": "position/h-sl-ft",
            "hdot": "velocities/h-dot-fps",
            "beta": "aero/beta-rad",
            "alpha": "aero/alpha-rad",
            "psidot": "velocities/psidot-rad_sec",
            "vn": "velocities/v-north-fps",
            "ve": "velocities/v-east-fps",
            "lat": "position/lat-geod-deg",
            "lon": "position/long-gc-deg",
            "nz": "accelerations/Nz",
            "ail": "fcs/aileron-cmd-norm",
            "elev": "fcs/elevator-cmd-norm",
            "rud": "fcs/rudder-cmd-norm",
            "thr": "fcs/throttle-cmd-norm",
            "wn": "atmosphere/wind-north-fps",
            "we": "atmosphere/wind-east-fps",
            "wd": "atmosphere/wind-down-fps",
        }
        for key, name in names.items():
            if not self._pm.hasNode(name):
                raise ValueError(f"JSBSim model {self.model!r} has no property {name!r}")
            setattr(self, f"_n_{key}", g(name))
        pos = "fcs/elevator-pos-norm"
        self._n_elev_pos = g(pos) if self._pm.hasNode(pos) else None

    # --- targets -----------------------------------------------------------------------------
    def set_targets(
        self,
        *,
        roll_rad: float | None = None,
        turn_rate_rps: float | None = None,
        airspeed_mps: float | None = None,
        altitude_m: float | None = None,
        heading_rad: float | None = None,
        pitch_rad: float | None = None,
        throttle_norm: float | None = None,
    ) -> None:
        """Set inner-loop targets; None leaves a target unchanged.

        Args:
            roll_rad: bank angle to hold (lateral mode 'roll'), rad.
            turn_rate_rps: turn rate to hold (lateral mode 'turn_rate'), rad/s, + right.
            airspeed_mps: true airspeed, m/s.
            altitude_m: altitude above mean sea level, m.
            heading_rad: heading to hold (lateral mode 'heading'), rad clockwise from north.
            pitch_rad: hold this pitch instead of the altitude (cleared by ``altitude_m``), rad.
            throttle_norm: hold this throttle instead of the airspeed (cleared by
                ``airspeed_mps``), [0, 1].

        Of roll, turn rate and heading, the one given last becomes the lateral mode (given
        together, heading beats turn rate beats roll).

        Raises:
            ValueError: a target that is not a finite number (nothing is changed): NaN or inf
                never reaches the flight model.
        """
        given = {
            "roll_rad": roll_rad,
            "turn_rate_rps": turn_rate_rps,
            "airspeed_mps": airspeed_mps,
            "altitude_m": altitude_m,
            "heading_rad": heading_rad,
            "pitch_rad": pitch_rad,
            "throttle_norm": throttle_norm,
        }
        for name, x in given.items():
            if x is not None and not math.isfinite(x):
                raise ValueError(f"set_targets: {name} must be finite, got {x!r}")
        if roll_rad is not None:
            self._lat_mode, self._roll_c = "roll", float(roll_rad)
        if turn_rate_rps is not None:
            if self._lat_mode != "turn_rate":
                self._i_turn = 0.0
            self._lat_mode, self._omega_c = "turn_rate", float(turn_rate_rps)
        if heading_rad is not None:
            self._lat_mode, self._heading_c = "heading", float(heading_rad)
        if airspeed_mps is not None:
            self._v_c, self._thr_c = float(airspeed_mps), None
        if altitude_m is not None:
            if self._pitch_c is not None:
                self._i_climb = 0.0
            self._h_c, self._pitch_c = float(altitude_m), None
        if pitch_rad is not None:
            self._pitch_c = float(pitch_rad)
        if throttle_norm is not None:
            self._thr_c = min(max(float(throttle_norm), 0.0), 1.0)

    @property
    def targets(self) -> dict[str, float | str]:
        """Current targets: lateral mode and its value, airspeed (m/s), altitude AMSL (m)."""
        return {
            "lateral": self._lat_mode,
            "roll_rad": self._roll_c,
            "turn_rate_rps": self._omega_c,
            "heading_rad": self._heading_c,
            "airspeed_mps": self._v_c,
            "altitude_m": self._h_c,
            "pitch_rad": math.nan if self._pitch_c is None else self._pitch_c,
            "throttle_norm": math.nan if self._thr_c is None else self._thr_c,
        }

    @property
    def time_s(self) -> float:
        """Simulation time since the start, s."""
        return self._n * self.dt_s

    # --- stepping ------------------------------------------------------------------------------
    def step(self, n: int = 1) -> None:
        """Advance ``n`` JSBSim steps, running the inner loop every ``control_every`` steps."""
        run = self._f.run
        every = self.control_every
        dtc = every * self.dt_s
        k = self._n
        for _ in range(n):
            if k % every == 0:
                self._n = k  # the controller sees the current time
                self._control(dtc)
            run()
            k += 1
        self._n = k

    def _bank_command(self, v: float, dt: float) -> float:
        lim = self.bank_limit_rad
        if self._lat_mode == "roll":
            phi_c = self._roll_c
        elif self._lat_mode == "turn_rate":
            # coordinated-turn bank plus a slow integral on the turn-rate error (sideslip and
            # the load-factor pitch make the flown rate fall ~2 % short otherwise)
            e = self._omega_c - self._n_psidot.get_double_value()
            self._i_turn = min(max(self._i_turn + self.gains.turn_ki * e * dt, -0.1), 0.1)
            phi_c = math.atan(v * self._omega_c / self._g) + self._i_turn
        else:
            err = float(wrap_pi(self._heading_c - self._n_psi.get_double_value()))
            omega = self.gains.heading_k * err
            phi_c = math.atan(v * omega / self._g)
        return min(max(phi_c, -lim), lim)

    def _control(self, dt: float) -> None:
        # one pass of every loop; locals instead of attribute lookups (this runs 40x per second
        # for every aircraft, so it is a visible share of the SITL's cost)
        k = self.gains
        v = self._n_vt.get_double_value() * FT_M
        phi = self._n_phi.get_double_value()
        theta = self._n_theta.get_double_value()
        if self._turb_on or self._field is not None:
            self._wind(v, dt)
        # lateral: PI on bank with roll-rate damping
        e_phi = self._bank_command(v, dt) - phi
        i_roll = min(max(self._i_roll + e_phi * dt, -0.5), 0.5)
        self._i_roll = i_roll
        ail = k.roll_kp * e_phi + k.roll_ki * i_roll - k.roll_kd * self._n_p.get_double_value()
        # directional: sideslip feedback and yaw damper about the coordinated yaw rate
        cphi = math.cos(phi)
        r_coord = self._g * math.sin(phi) * math.cos(theta) / (v if v > 1.0 else 1.0)
        rud = -k.beta_k * self._n_beta.get_double_value() - k.yaw_kr * (
            self._n_r.get_double_value() - r_coord
        )
        if k.yaw_ref_mps > 0.0 and v > k.yaw_ref_mps:
            # rudder power grows with dynamic pressure: keep the loop gain of the tuning speed
            # (unscheduled, the c172p's damper diverges into a yaw oscillation above ~48 m/s)
            rud *= (k.yaw_ref_mps / v) ** 2
        # longitudinal: altitude -> climb rate -> pitch -> elevator
        if self._pitch_c is None:
            h = self._n_h.get_double_value() * FT_M
            hdot = self._n_hdot.get_double_value() * FT_M
            cmax = k.climb_max_mps
            hdot_c = min(max(k.alt_k * (self._h_c - h), -cmax), cmax)
            e_climb = hdot_c - hdot
            i_climb = min(max(self._i_climb + e_climb * dt, -20.0), 20.0)
            self._i_climb = i_climb
            # more lift in a bank: feed forward the trim alpha scaled by the load factor
            theta_c = (
                self._theta_trim
                + self._alpha_trim * (1.0 / (cphi if cphi > 0.3 else 0.3) - 1.0)
                + k.climb_kp * e_climb
                + k.climb_ki * i_climb
            )
        else:
            theta_c = self._pitch_c
        pmax = k.pitch_max_rad
        e_th = min(max(theta_c, -pmax), pmax) - theta
        i_pitch = min(max(self._i_pitch + e_th * dt, -0.5), 0.5)
        self._i_pitch = i_pitch
        elev = k.pitch_kq * self._n_q.get_double_value() - (
            k.pitch_kp * e_th + k.pitch_ki * i_pitch
        )
        # speed: PI about trim throttle (anti-windup: integrate only while not saturated the
        # wrong way)
        if self._thr_c is None:
            e_v = self._v_c - v
            thr = self._thr_trim + k.speed_kp * e_v + k.speed_ki * self._i_speed
            if 0.0 < thr < 1.0 or (thr >= 1.0 and e_v < 0) or (thr <= 0.0 and e_v > 0):
                self._i_speed += e_v * dt
            thr = min(max(thr, 0.0), 1.0)
        else:
            thr = self._thr_c
        self._n_ail.set_double_value(min(max(ail, -1.0), 1.0))
        self._n_rud.set_double_value(min(max(rud, -1.0), 1.0))
        self._n_elev.set_double_value(min(max(elev, -1.0), 1.0))
        self._n_thr.set_double_value(thr)

    def _wind(self, v: float, dt: float) -> None:
        """Write the wind at the aircraft: the mission's field plus seeded gusts."""
        wn, we = self._wind_n, self._wind_e
        if self._field is not None:
            up = self._n_h.get_double_value() * FT_M - self.origin.alt_m
            wn, we = self._field.at(up, self._n * self.dt_s)
        g = self._gust
        if self._turb_on:
            a_h = math.exp(-max(v, 1.0) * dt / self._turb_len)
            a_w = math.exp(-max(v, 1.0) * dt / (0.5 * self._turb_len))
            noise = self._rng.standard_normal(3)
            for i, a in enumerate((a_h, a_h, a_w)):
                g[i] = a * g[i] + self._turb_sigma[i] * math.sqrt(1.0 - a * a) * float(noise[i])
        self._n_wn.set_double_value((wn + g[0]) / FT_M)
        self._n_we.set_double_value((we + g[1]) / FT_M)
        self._n_wd.set_double_value(g[2] / FT_M)

    # --- state -----------------------------------------------------------------------------
    def state(self) -> FlownState:
        """The current flown state (local position about the mission's origin, WGS-84)."""
        lat = self._n_lat.get_double_value()
        lon = self._n_lon.get_double_value()
        alt = self._n_h.get_double_value() * FT_M
        n, e, u = self._local.to_local(lat, lon, alt)
        vn = self._n_vn.get_double_value() * FT_M
        ve = self._n_ve.get_double_value() * FT_M
        elev = (
            self._n_elev_pos.get_double_value()
            if self._n_elev_pos is not None
            else self._n_elev.get_double_value()
        )
        stall = self._stall_node.get_double_value() if self._stall_node is not None else math.nan
        return FlownState(
            t_s=self.time_s,
            north_m=n,
            east_m=e,
            up_m=u,
            lat_deg=lat,
            lon_deg=lon,
            alt_m=alt,
            heading_rad=float(wrap_2pi(self._n_psi.get_double_value())),
            course_rad=float(wrap_2pi(math.atan2(ve, vn))),
            airspeed_mps=self._n_vt.get_double_value() * FT_M,
            cas_mps=self._n_vc.get_double_value() * FT_M,
            groundspeed_mps=math.hypot(vn, ve),
            climb_rate_mps=self._n_hdot.get_double_value() * FT_M,
            roll_rad=self._n_phi.get_double_value(),
            pitch_rad=self._n_theta.get_double_value(),
            turn_rate_rps=self._n_psidot.get_double_value(),
            alpha_rad=self._n_alpha.get_double_value(),
            beta_rad=self._n_beta.get_double_value(),
            nz_g=self._n_nz.get_double_value(),
            elevator_norm=elev,
            throttle_norm=self._n_thr.get_double_value(),
            stall_flag=stall,
            wind_north_mps=self._n_wn.get_double_value() * FT_M,
            wind_east_mps=self._n_we.get_double_value() * FT_M,
        )

    def body_rates(self) -> tuple[float, float, float]:
        """Body rates (p, q, r), rad/s."""
        return (
            self._n_p.get_double_value(),
            self._n_q.get_double_value(),
            self._n_r.get_double_value(),
        )

    @property
    def fdm(self) -> object:
        """The underlying ``jsbsim.FGFDMExec`` (for diagnostics; do not step it directly)."""
        return self._f
