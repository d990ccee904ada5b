"""Derive an airframe's flight envelope from its JSBSim model, and cache the results as data.

Two parts:

1. **Static** (no flying): mass after ``run_ic()``, wing area, and a static alpha sweep. For each
   angle of attack the model is initialised (``ic/alpha-deg``, zero pitch rate, controls neutral,
   1000 m AMSL) and its aerodynamic forces evaluated without integrating; the lift coefficient is
   ``CL = fwz_aero / (qbar S)`` (JSBSim reports the wind-axis aerodynamic z force as lift,
   positive up). CLmax is the largest CL
   of the sweep and ``alpha_clmax`` where it occurs; the 1-g stall speed is the sea-level
   equivalent airspeed ``Vs = sqrt(2 m g0 / (rho0 S CLmax))``.
2. **Flown**: the model is flown by :class:`sim.vehicle.JsbsimVehicle`'s inner loop in steady
   coordinated turns at a few airspeeds. At each airspeed the bank target is raised in steps;
   a bank counts as *held* when, over the last part of the flight, altitude stays within
   :data:`ALT_TOL_M`, airspeed within :data:`SPEED_TOL_MPS`, bank within :data:`BANK_TOL_RAD`
   of the target, with no stall flag and alpha below ``alpha_clmax``. The largest held bank and
   its measured turn rate are reported per airspeed.

Recommendations (:func:`recommend`): ``v_min = 1.25 Vs`` rounded up to 0.5 m/s (the 1.2 stall
margin of the envelope plus room: a case 3 % inside the theoretical limit still stalled);
``bank_max`` = 35 deg, or less where a flown speed held less than ``bank_max + 5 deg`` (speeds at
which the envelope's stall limit, ``V >= 1.2 Vs sqrt(n)``, allows no more bank than was held are
skipped);
``r_min`` = 1.1 x the tightest radius the resulting envelope admits (minimum over airspeed of
``V / omega_max(V)`` under the bank and stall limits), rounded up to 5 m. Limits the model
cannot tell (``v_max``, acceleration, turn acceleration, climb rate) come from
:data:`planner.core.airframes.AIRFRAMES` when the airframe is there, else conservative fractions.

Cache: :data:`CACHE_PATH` (``sim/data/envelopes.json``), format ``skyform.envelopes/1``::

    {"format": "skyform.envelopes/1", "jsbsim_version": "1.3.3",
     "airframes": {NAME: <DerivedEnvelope.to_dict()>, ...}}

Each entry holds the measured numbers (``mass_kg``, ``wing_area_m2``, ``cl_max``,
``alpha_clmax_deg``, ``v_stall_mps``, ``stall_flag_property``, ``turns``: a list of
``{airspeed_mps, bank_held_deg, turn_rate_dps, radius_m, alt_dev_m, speed_dev_mps}``) and the
recommended ``envelope`` (the :meth:`planner.core.envelope.Envelope.to_dict` keys) with
``cruise_mps``
and ``source``. Non-finite numbers (an unheld turn's radius) are written as the strings
``"inf"``/``"nan"`` so the file stays standard JSON. Written atomically (temporary file +
rename). Regenerate with
``python -m sim.envelope_derive [NAME ...]`` or ``skyform envelope NAME --update-cache``.
"""

from __future__ import annotations

import json
import math
import os
import sys
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from planner.core.airframes import AIRFRAMES
from planner.core.envelope import G0_MPS2, Envelope
from sim.atomic import write_text

FT_M = 0.3048
LBS_N = 4.4482216152605
SLUG_KG = 14.593902937
RHO0 = 1.225  # ISA sea-level density, kg/m^3

#: Folder holding project JSBSim models as ``aircraft/<name>/<name>.xml`` (a JSBSim root).
SIM_ROOT = Path(__file__).resolve().parent
#: The cached derived envelopes (override with the SKYFORM_ENVELOPES environment variable).
CACHE_PATH = SIM_ROOT / "data" / "envelopes.json"
CACHE_FORMAT = "skyform.envelopes/1"

#: Hold tolerances for a steady turn (over the measuring window).
ALT_TOL_M = 10.0
SPEED_TOL_MPS = 1.0
BANK_TOL_RAD = math.radians(3.0)
#: Bank ladder flown at each airspeed, deg.
BANK_STEPS_DEG = (15.0, 20.0, 25.0, 30.0, 35.0, 40.0, 45.0, 50.0, 55.0, 60.0)
#: Turn flight: settle time, then measuring window, s.
SETTLE_S = 20.0
MEASURE_S = 10.0

STALL_PROPERTY = "aero/stall-hyst-norm"


@dataclass(frozen=True)
class TurnPoint:
    """The steadiest turn held at one airspeed.

    Attributes:
        airspeed_mps: commanded true airspeed, m/s.
        bank_held_deg: largest bank of the ladder held within tolerance, deg (0: none held).
        turn_rate_dps: mean measured turn rate at that bank, deg/s.
        radius_m: airspeed / turn rate, m (inf when none held).
        alt_dev_m, speed_dev_mps: worst altitude and airspeed deviations at that bank.
        failed_at_deg: first bank of the ladder not held (nan when all were), deg.
        failure: why it was not held ('' when all were).
    """

    airspeed_mps: float
    bank_held_deg: float
    turn_rate_dps: float
    radius_m: float
    alt_dev_m: float
    speed_dev_mps: float
    failed_at_deg: float
    failure: str


@dataclass(frozen=True)
class DerivedEnvelope:
    """What the JSBSim model says about an airframe, plus the recommended envelope.

    Attributes:
        name: airframe / JSBSim model name.
        model_root: 'package' (the jsbsim package's aircraft) or 'project' (sim/aircraft).
        mass_kg: mass after ``run_ic()`` (default loading), kg.
        wing_area_m2: reference wing area, m^2.
        cl_max: largest lift coefficient of the static alpha sweep (controls neutral).
        alpha_clmax_deg: angle of attack of ``cl_max``, deg.
        v_stall_mps: 1-g stall speed, sea-level equivalent airspeed, m/s.
        stall_flag_property: the model's stall indicator property ('' when it has none).
        turns: steady turns flown at a few airspeeds.
        envelope: the recommended envelope (:meth:`Envelope.to_dict` keys).
        cruise_mps: a comfortable cruise airspeed, m/s.
        source: how the numbers were obtained.
    """

    name: str
    model_root: str
    mass_kg: float
    wing_area_m2: float
    cl_max: float
    alpha_clmax_deg: float
    v_stall_mps: float
    stall_flag_property: str
    turns: tuple[TurnPoint, ...] = field(default_factory=tuple)
    envelope: dict[str, float] = field(default_factory=dict)
    cruise_mps: float = 0.0
    source: str = ""

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (the cache entry)."""
        d = asdict(self)
        d["turns"] = [_finite_json(asdict(t)) for t in self.turns]
        return _finite_json(d)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> DerivedEnvelope:
        """Inverse of :meth:`to_dict`."""
        d = dict(d)
        turns = tuple(TurnPoint(**_json_float(t)) for t in d.pop("turns", []))
        return cls(**d, turns=turns)

    def as_envelope(self) -> Envelope:
        """The recommended :class:`Envelope`."""
        return Envelope.from_dict(self.envelope)


def _finite_json(d: dict[str, Any]) -> dict[str, Any]:
    # JSON has no inf/nan: write them as strings so the file stays standard JSON
    out: dict[str, Any] = {}
    for k, v in d.items():
        if isinstance(v, float) and not math.isfinite(v):
            out[k] = str(v)
        else:
            out[k] = v
    return out


def _json_float(d: dict[str, Any]) -> dict[str, Any]:
    return {k: (float(v) if v in ("inf", "-inf", "nan") else v) for k, v in d.items()}


# --- model location ---------------------------------------------------------------------------


def model_root(name: str) -> str | None:
    """JSBSim root dir for ``name``: the project's sim/ folder, or None for the package's.

    Raises:
        KeyError: no such model in either place.
    """
    if (SIM_ROOT / "aircraft" / name / f"{name}.xml").is_file():
        return str(SIM_ROOT)
    import jsbsim

    if (Path(jsbsim.get_default_root_dir()) / "aircraft" / name / f"{name}.xml").is_file():
        return None
    raise KeyError(
        f"no JSBSim model named {name!r} (looked in {SIM_ROOT}/aircraft and the package)"
    )


def _model_xml(name: str, root: str | None) -> Path:
    import jsbsim

    base = Path(root) if root else Path(jsbsim.get_default_root_dir())
    return base / "aircraft" / name / f"{name}.xml"


def _fdm(name: str, root: str | None) -> Any:
    os.environ.setdefault("JSBSIM_DEBUG", "0")
    import jsbsim

    f = jsbsim.FGFDMExec(root)
    f.set_debug_level(0)
    f.disable_output()
    if not f.load_model(name):
        raise KeyError(f"JSBSim cannot load model {name!r}")
    f.disable_output()
    return f


# --- static part --------------------------------------------------------------------------------


@dataclass(frozen=True)
class AlphaSweep:
    """Static lift curve of a model.

    Attributes:
        alpha_deg: angles of attack, deg.
        cl: lift coefficient per angle.
        mass_kg: mass, kg.
        wing_area_m2: wing area, m^2.
    """

    alpha_deg: np.ndarray
    cl: np.ndarray
    mass_kg: float
    wing_area_m2: float

    @property
    def i_max(self) -> int:
        """Index of CLmax."""
        return int(np.argmax(self.cl))

    @property
    def cl_max(self) -> float:
        """Largest lift coefficient."""
        return float(self.cl[self.i_max])

    @property
    def alpha_clmax_deg(self) -> float:
        """Angle of attack at CLmax, deg."""
        return float(self.alpha_deg[self.i_max])

    @property
    def drops_after_max(self) -> bool:
        """True when CL falls by > 5 % within the sweep past CLmax (an observable stall)."""
        tail = self.cl[self.i_max :]
        return bool(tail.size > 1 and tail.min() < 0.95 * self.cl_max)

    def v_stall_mps(self) -> float:
        """1-g sea-level stall speed (equivalent airspeed), m/s."""
        return math.sqrt(2 * self.mass_kg * G0_MPS2 / (RHO0 * self.wing_area_m2 * self.cl_max))


def alpha_sweep(
    name: str, alpha_deg: Sequence[float] | None = None, airspeed_mps: float | None = None
) -> AlphaSweep:
    """Static lift curve of model ``name`` (controls neutral, zero rates, 1000 m AMSL).

    Some models' lift depends on airspeed (Reynolds or propwash terms), so by default the sweep
    is evaluated at the stall speed itself: a first sweep at 30 m/s (15 m/s for models under
    50 kg) gives Vs, then two more sweeps at that true airspeed converge it.

    Args:
        name: JSBSim model name.
        alpha_deg: angles to evaluate, deg (default -4 to 30 deg by 0.25 deg).
        airspeed_mps: evaluate at this true airspeed only (no stall-speed iteration), m/s.

    Raises:
        KeyError: unknown model.
        ValueError: the model is not a fixed-wing aircraft (no wing area or no lift).
    """
    root = model_root(name)
    f = _fdm(name, root)
    alphas = np.arange(-4.0, 30.001, 0.25) if alpha_deg is None else np.asarray(alpha_deg, float)
    f["ic/h-sl-ft"] = 1000.0 / FT_M
    f["ic/terrain-elevation-ft"] = 0.0
    f["ic/lat-geod-deg"] = 47.0
    f["ic/long-gc-deg"] = 8.0
    f["ic/psi-true-deg"] = 0.0
    f["ic/gamma-deg"] = 0.0
    f["ic/vt-fps"] = 30.0 / FT_M
    f.run_ic()
    mass = float(f["inertia/mass-slugs"]) * SLUG_KG
    s = float(f["metrics/Sw-sqft"]) * FT_M**2
    rho = float(f["atmosphere/rho-slugs_ft3"]) * SLUG_KG / FT_M**3
    if not s > 0.0:
        raise ValueError(f"JSBSim model {name!r} has no wing area: not a fixed-wing aircraft")

    def sweep(v_mps: float) -> AlphaSweep:
        f["ic/vt-fps"] = v_mps / FT_M
        cls: list[float] = []
        # sweep upwards so models with stall hysteresis see the usual alpha history
        for a in alphas:
            f["ic/alpha-deg"] = float(a)
            f["ic/beta-deg"] = 0.0
            f["ic/q-rad_sec"] = 0.0
            f.run_ic()
            qs = float(f["aero/qbar-psf"]) * float(f["metrics/Sw-sqft"])
            cls.append(float(f["forces/fwz-aero-lbs"]) / qs if qs > 0 else 0.0)
        return AlphaSweep(alphas, np.asarray(cls), mass, s)

    if airspeed_mps is not None:
        return sweep(airspeed_mps)
    out = sweep(15.0 if mass < 50.0 else 30.0)
    if not (math.isfinite(out.cl_max) and out.cl_max > 0.2):
        raise ValueError(
            f"JSBSim model {name!r} makes no usable lift (CLmax {out.cl_max:.3g}): "
            "not a fixed-wing aircraft"
        )
    for _ in range(2):
        out = sweep(out.v_stall_mps() * math.sqrt(RHO0 / rho))
    return out


def stall_flag_property(name: str) -> str:
    """The model's stall indicator ('aero/stall-hyst-norm' when it declares hysteresis limits)."""
    root = model_root(name)
    text = _model_xml(name, root).read_text(encoding="utf-8", errors="replace")
    return STALL_PROPERTY if "<hysteresis_limits" in text else ""


# --- flown part ---------------------------------------------------------------------------------


def fly_turn(
    name: str,
    airspeed_mps: float,
    bank_rad: float,
    *,
    altitude_m: float = 1000.0,
    settle_s: float = SETTLE_S,
    measure_s: float = MEASURE_S,
    alpha_limit_rad: float = math.inf,
) -> dict[str, float | str | bool]:
    """Fly one steady coordinated turn and say whether it was held.

    Returns a dict: ``held`` (bool), ``why`` (str), ``turn_rate_rps`` (mean over the window),
    ``alt_dev_m``, ``speed_dev_mps``, ``bank_dev_rad`` (worst over the window), ``alpha_max_rad``,
    ``stalled`` (the stall flag set at any time).
    """
    from planner.core.frames import LocalFrame
    from planner.core.spec import InitialState
    from sim.vehicle import JsbsimVehicle

    origin = LocalFrame(47.0, 8.0, altitude_m)
    try:
        v = JsbsimVehicle(
            name, InitialState(0.0, 0.0, 0.0, 0.0, airspeed_mps), origin, root_dir=model_root(name)
        )
    except RuntimeError as e:  # sim.vehicle.TrimError
        return {
            "held": False,
            "why": f"cannot trim at {airspeed_mps:.1f} m/s ({e.__class__.__name__})",
            "turn_rate_rps": math.nan,
            "alt_dev_m": math.inf,
            "speed_dev_mps": math.inf,
            "bank_dev_rad": math.inf,
            "alpha_max_rad": math.nan,
            "stalled": False,
        }
    v.bank_limit_rad = max(v.bank_limit_rad, bank_rad + math.radians(5.0))
    v.set_targets(roll_rad=bank_rad, airspeed_mps=airspeed_mps, altitude_m=altitude_m)
    per_s = round(1.0 / v.dt_s)
    sub = max(1, per_s // 10)  # sample at ~10 Hz
    n_settle = int(settle_s * per_s)
    n_meas = int(measure_s * per_s)
    stalled = False
    alpha_max = -math.inf
    w, dh, dv, dphi, thr = [], [], [], [], []
    for i in range(0, n_settle + n_meas, sub):
        v.step(sub)
        s = v.state()
        stalled = stalled or (math.isfinite(s.stall_flag) and s.stall_flag > 0.5)
        alpha_max = max(alpha_max, s.alpha_rad)
        if s.up_m < -200.0:  # spiralling away: no point flying on
            break
        if i >= n_settle:
            w.append(s.turn_rate_rps)
            dh.append(abs(s.up_m))
            dv.append(abs(s.airspeed_mps - airspeed_mps))
            dphi.append(abs(s.roll_rad - bank_rad))
            thr.append(s.throttle_norm)
    if not w:
        return {
            "held": False,
            "why": "lost altitude (> 200 m) while settling",
            "turn_rate_rps": math.nan,
            "alt_dev_m": math.inf,
            "speed_dev_mps": math.inf,
            "bank_dev_rad": math.inf,
            "alpha_max_rad": alpha_max,
            "stalled": stalled,
        }
    out: dict[str, float | str | bool] = {
        "turn_rate_rps": float(np.mean(w)),
        "alt_dev_m": float(max(dh)),
        "speed_dev_mps": float(max(dv)),
        "bank_dev_rad": float(max(dphi)),
        "alpha_max_rad": alpha_max,
        "stalled": stalled,
    }
    why = []
    if stalled:
        why.append("stall flag set")
    if alpha_max >= alpha_limit_rad:
        why.append(f"alpha {math.degrees(alpha_max):.1f} deg >= alpha_clmax")
    if out["alt_dev_m"] > ALT_TOL_M:  # type: ignore[operator]
        why.append(f"altitude off by {out['alt_dev_m']:.1f} m")
    if out["speed_dev_mps"] > SPEED_TOL_MPS:  # type: ignore[operator]
        # power-limited (full throttle) or the inner loop's speed hold oscillating
        cause = "full throttle" if max(thr) >= 0.99 else f"throttle <= {max(thr):.2f}"
        why.append(f"airspeed off by {out['speed_dev_mps']:.2f} m/s ({cause})")
    if out["bank_dev_rad"] > BANK_TOL_RAD:  # type: ignore[operator]
        why.append(f"bank off by {math.degrees(out['bank_dev_rad']):.1f} deg")  # type: ignore[arg-type]
    out["held"] = not why
    out["why"] = "; ".join(why)
    return out


def turn_ladder(
    name: str,
    airspeed_mps: float,
    alpha_limit_rad: float,
    banks_deg: Sequence[float] = BANK_STEPS_DEG,
) -> TurnPoint:
    """Raise the bank along ``banks_deg`` at one airspeed until a turn is not held."""
    best: dict[str, Any] | None = None
    best_bank = 0.0
    for b in banks_deg:
        r = fly_turn(name, airspeed_mps, math.radians(b), alpha_limit_rad=alpha_limit_rad)
        if not r["held"]:
            w = float(best["turn_rate_rps"]) if best else math.nan
            return TurnPoint(
                airspeed_mps,
                best_bank,
                math.degrees(w) if best else 0.0,
                airspeed_mps / abs(w) if best and w else math.inf,
                float(best["alt_dev_m"]) if best else math.nan,
                float(best["speed_dev_mps"]) if best else math.nan,
                float(b),
                str(r["why"]),
            )
        best, best_bank = r, float(b)
    assert best is not None
    w = float(best["turn_rate_rps"])
    return TurnPoint(
        airspeed_mps,
        best_bank,
        math.degrees(w),
        airspeed_mps / abs(w),
        float(best["alt_dev_m"]),
        float(best["speed_dev_mps"]),
        math.nan,
        "",
    )


# --- recommendation -----------------------------------------------------------------------------


def _ceil_to(x: float, step: float) -> float:
    return math.ceil(x / step - 1e-9) * step


#: Recommended bank: at most this, deg; and this much below every bank held, deg.
BANK_CAP_DEG = 35.0
BANK_MARGIN_DEG = 5.0


def _stall_bank_deg(v_mps: float, v_stall_mps: float, margin: float = 1.2) -> float:
    """Largest level-turn bank with V >= margin * Vs * sqrt(n), deg (0 below margin * Vs)."""
    n_max = (v_mps / (margin * v_stall_mps)) ** 2
    return math.degrees(math.acos(1.0 / n_max)) if n_max > 1.0 else 0.0


def recommend(
    name: str, v_stall_mps: float, turns: Sequence[TurnPoint], cruise_mps: float
) -> dict[str, float]:
    """The recommended envelope (Envelope.to_dict keys) from the derived numbers."""
    base = AIRFRAMES[name].envelope if name in AIRFRAMES else None
    v_min = _ceil_to(1.25 * v_stall_mps, 0.5)
    bank = BANK_CAP_DEG
    for t in turns:
        # where the envelope's own stall limit already allows no more than was held, the held
        # bank says nothing new about the bank limit
        if _stall_bank_deg(t.airspeed_mps, v_stall_mps) > t.bank_held_deg:
            bank = min(bank, t.bank_held_deg - BANK_MARGIN_DEG)
    bank = max(bank, 10.0)  # the model held little: keep a usable but gentle limit
    v_max = base.v_max_mps if base else max(cruise_mps * 1.3, v_min * 1.5)
    v_max = max(v_max, v_min + 1.0)
    trial = Envelope(
        v_stall_mps=v_stall_mps,
        v_min_mps=v_min,
        v_max_mps=v_max,
        bank_max_rad=math.radians(bank),
        r_min_m=1e-3,
        accel_max_mps2=base.accel_max_mps2 if base else 0.5,
        turn_accel_max_rps2=base.turn_accel_max_rps2 if base else 0.03,
        stall_margin=1.2,
        climb_rate_max_mps=base.climb_rate_max_mps if base else 2.0,
    )
    vs = np.linspace(v_min, v_max, 513)
    with np.errstate(divide="ignore"):
        radius = vs / trial.turn_rate_max(vs)
    r_min = _ceil_to(1.1 * float(np.min(radius)), 5.0)
    return trial.with_overrides(r_min_m=r_min).to_dict()


def _cruise(name: str, v_stall: float) -> float:
    return AIRFRAMES[name].cruise_mps if name in AIRFRAMES else round(1.7 * v_stall, 1)


def derive(
    name: str, fly: bool = True, speeds_mps: Sequence[float] | None = None
) -> DerivedEnvelope:
    """Derive the envelope of JSBSim model ``name`` (static sweep, then turn flights).

    Args:
        name: JSBSim model name (project models under sim/aircraft first).
        fly: also fly the turn ladders (else ``turns`` is empty and the recommended bank limit
            is simply the 35 deg cap, unchecked by flight).
        speeds_mps: airspeeds of the turn ladders (default: v_min, midway, cruise).

    Raises:
        KeyError: unknown model.
        ValueError: the model is not a fixed-wing aircraft (no wing area or no lift).
    """
    root = model_root(name)
    sweep = alpha_sweep(name)
    vs = sweep.v_stall_mps()
    cruise = _cruise(name, vs)
    alpha_lim = math.radians(sweep.alpha_clmax_deg)
    turns: list[TurnPoint] = []
    if fly:
        v_min = _ceil_to(1.25 * vs, 0.5)
        speeds = speeds_mps or sorted({v_min, round(0.5 * (v_min + cruise), 1), cruise})
        turns = [turn_ladder(name, float(v), alpha_lim) for v in speeds]
    env = recommend(name, vs, turns if turns else [_no_turn()], cruise)
    return DerivedEnvelope(
        name=name,
        model_root="project" if root else "package",
        mass_kg=sweep.mass_kg,
        wing_area_m2=sweep.wing_area_m2,
        cl_max=sweep.cl_max,
        alpha_clmax_deg=sweep.alpha_clmax_deg,
        v_stall_mps=vs,
        stall_flag_property=stall_flag_property(name),
        turns=tuple(turns),
        envelope=env,
        cruise_mps=cruise,
        source=(
            f"derived from JSBSim {_jsbsim_version()} model {name} "
            f"({'sim/aircraft' if root else 'jsbsim package'}): "
            "static alpha sweep, turn ladders flown by sim.vehicle inner loop"
            + ("" if turns else " (not flown)")
        ),
    )


def _no_turn() -> TurnPoint:
    return TurnPoint(0.0, 35.0, 0.0, math.inf, 0.0, 0.0, math.nan, "not flown")


def _jsbsim_version() -> str:
    import jsbsim

    return str(jsbsim.__version__)


# --- cache --------------------------------------------------------------------------------------


def cache_path() -> Path:
    """The cache file in use (SKYFORM_ENVELOPES overrides :data:`CACHE_PATH`)."""
    env = os.environ.get("SKYFORM_ENVELOPES")
    return Path(env) if env else CACHE_PATH


def load_cache(path: str | os.PathLike[str] | None = None) -> dict[str, DerivedEnvelope]:
    """Cached derived envelopes by name ({} when there is no cache file).

    Raises:
        ValueError: the file exists but is not a ``skyform.envelopes/1`` document.
    """
    p = Path(path) if path else cache_path()
    if not p.is_file():
        return {}
    try:
        doc = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as e:
        raise ValueError(f"{p}: not a readable envelope cache: {e}") from e
    if not isinstance(doc, dict) or doc.get("format") != CACHE_FORMAT:
        raise ValueError(f"{p}: format is not {CACHE_FORMAT!r}")
    return {k: DerivedEnvelope.from_dict(v) for k, v in doc.get("airframes", {}).items()}


def write_cache(
    entries: dict[str, DerivedEnvelope], path: str | os.PathLike[str] | None = None
) -> Path:
    """Merge ``entries`` into the cache file, atomically (temp file beside it, then rename)."""
    p = Path(path) if path else cache_path()
    merged = {**load_cache(p), **entries}
    doc = {
        "format": CACHE_FORMAT,
        "jsbsim_version": _jsbsim_version(),
        "airframes": {k: merged[k].to_dict() for k in sorted(merged)},
    }
    return write_text(p, json.dumps(doc, indent=2, sort_keys=False) + "\n")


def airframe_limits(airframe: str) -> tuple[Envelope, float]:
    """The envelope and alpha at CLmax of a named airframe, for the flown-compliance verifier
    (``mission.verify.flown.ComplianceLimits.from_envelope(env, alpha_clmax_rad)``).

    The envelope is planner.core.airframes' curated one where it has the airframe, else the
    cached derivation's.  Alpha at CLmax (rad) comes from the envelope cache
    (sim/data/envelopes.json) first, else from a static alpha sweep of the JSBSim model (a
    fraction of a second); nan when the airframe is curated but has no JSBSim model.

    Args:
        airframe: airframe name as written in mission files.

    Returns:
        (envelope, alpha_clmax_rad).

    Raises:
        KeyError: unknown airframe.
    """
    cache = load_cache()
    alpha = math.nan
    env: Envelope | None = AIRFRAMES[airframe].envelope if airframe in AIRFRAMES else None
    if airframe in cache:
        d = cache[airframe]
        alpha = math.radians(d.alpha_clmax_deg)
        env = env or d.as_envelope()
    else:
        try:
            sweep = alpha_sweep(airframe)
            alpha = math.radians(sweep.alpha_clmax_deg)
        except KeyError:
            if env is None:
                raise KeyError(f"unknown airframe {airframe!r}") from None
        if env is None:
            env = derive(airframe, fly=False).as_envelope()
    return env, alpha


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m sim.envelope_derive [NAME ...]``: derive and cache (default: every model of
    planner.core.airframes that JSBSim has, plus the project's own models)."""
    names = list(argv if argv is not None else sys.argv[1:])
    if not names:
        names = [n for n in AIRFRAMES if _has_model(n)]
        names += [
            d.name
            for d in sorted((SIM_ROOT / "aircraft").iterdir())
            if (d / f"{d.name}.xml").is_file() and d.name not in names
        ]
    out = {}
    for n in names:
        d = derive(n)
        print(f"{n}: Vs {d.v_stall_mps:.2f} m/s, CLmax {d.cl_max:.3f} at {d.alpha_clmax_deg:g} deg")
        if d.turns and not any(t.bank_held_deg > 0 for t in d.turns):
            print(f"{n}: not cached: the inner loop held no turn ({d.turns[0].failure})")
            continue
        out[n] = d
    print(f"wrote {write_cache(out)}")
    return 0


def _has_model(name: str) -> bool:
    try:
        model_root(name)
    except KeyError:
        return False
    return True


if __name__ == "__main__":
    sys.exit(main())
