"""``skyform envelope AIRFRAME [--json]``: derive an airframe's envelope from its JSBSim model.

Prints mass, wing area, CLmax and its alpha (static alpha sweep), the 1-g stall speed, the
largest bank and turn rate held in steady turns flown by the inner loop at a few airspeeds, and
the recommended envelope (v_min with margin, bank limit, r_min). ``--update-cache`` stores the
result in the envelope cache (sim/data/envelopes.json) that mission validation reads;
``--cached`` prints the cached entry instead of deriving. Method: :mod:`sim.envelope_derive`.

Exit 0 on success; 2 (one line on stderr) for an unknown airframe or a model that cannot fly.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import Any

from mission.errors import EXIT_OK, InputError, Problem


def _fail(name: str, msg: str) -> InputError:
    return InputError(Problem(name, 0, "", msg))


def _text(d: Any) -> str:
    e = d.envelope
    lines = [
        f"{d.name} ({d.model_root} JSBSim model)",
        f"  mass {d.mass_kg:.3f} kg, wing area {d.wing_area_m2:.3f} m^2",
        f"  CLmax {d.cl_max:.3f} at alpha {d.alpha_clmax_deg:g} deg; "
        f"1-g stall speed {d.v_stall_mps:.2f} m/s (sea-level EAS)",
        f"  stall flag: {d.stall_flag_property or 'none'}",
    ]
    if d.turns:
        lines.append("  steady turns held (inner loop):")
        for t in d.turns:
            extra = f"; {t.failed_at_deg:g} deg not held: {t.failure}" if t.failure else ""
            lines.append(
                f"    {t.airspeed_mps:5.1f} m/s: bank {t.bank_held_deg:4.0f} deg, "
                f"turn rate {t.turn_rate_dps:5.2f} deg/s, radius {t.radius_m:6.1f} m{extra}"
            )
    lines.append(
        f"  recommended: v_min {e['v_min_mps']:.1f} m/s (stall margin {e['stall_margin']:g}), "
        f"v_max {e['v_max_mps']:.1f} m/s, bank_max {math.degrees(e['bank_max_rad']):.0f} deg, "
        f"r_min {e['r_min_m']:.0f} m"
    )
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """Handler: derive (or read the cached) envelope and print it."""
    from sim import envelope_derive as ed
    from sim.vehicle import TrimError

    name = args.airframe
    if args.cached:
        try:
            cache = ed.load_cache()
        except ValueError as e:
            raise _fail(str(ed.cache_path()), str(e)) from None
        if name not in cache:
            raise _fail(
                name,
                f"no cached envelope for {name!r} (cached: {', '.join(sorted(cache)) or 'none'})",
            )
        d = cache[name]
    else:
        try:
            ed.model_root(name)
        except KeyError:
            raise _fail(name, f"unknown airframe {name!r}: no JSBSim model of that name") from None
        if args.update_cache:  # before the (minutes long) derivation: the cache can be written
            from mission.outputs import check_output_file

            check_output_file(ed.cache_path(), "--update-cache")
        try:
            d = ed.derive(name, fly=not args.no_fly)
        except (TrimError, ValueError) as e:  # ValueError: derive's "not a fixed-wing model"
            raise _fail(name, f"cannot derive the envelope: {e}") from None
        if args.update_cache:
            path = ed.write_cache({name: d})
            print(f"cached in {path}", file=sys.stderr)
    if args.json:
        print(json.dumps(d.to_dict(), indent=2))
    else:
        print(_text(d))
    return EXIT_OK


def register(sub: Any) -> None:
    """Add the ``envelope`` verb to the CLI's subparsers."""
    p = sub.add_parser(
        "envelope",
        help="derive an airframe's flight envelope from its JSBSim model",
        description=(
            "Derive mass, wing area, CLmax and its alpha, the 1-g stall speed and the turns the "
            "inner loop can hold from a JSBSim model, and recommend v_min, bank_max and r_min."
        ),
    )
    p.add_argument("airframe", metavar="AIRFRAME", help="JSBSim model name, e.g. c172p")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.add_argument("--no-fly", action="store_true", help="static sweep only (no turn flights)")
    p.add_argument(
        "--update-cache", action="store_true", help="store the result in sim/data/envelopes.json"
    )
    p.add_argument("--cached", action="store_true", help="print the cached result, derive nothing")
    p.set_defaults(func=run)
