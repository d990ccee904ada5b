"""``skyform demo``: the main job on the bundled example mission, end to end.

Validates ``examples/formation_c172p_4.yaml`` (or ``--mission``) and summarises it (vehicles,
airframes, envelope limits, mission type, waypoints), then runs ``skyform sim`` on it: plan,
SITL fleet in lock step, closed-loop flight through the MAVLink bridge, report.  The flight runs
as fast as the machine allows (about half a minute for the 213 s example) unless ``--speedup``
paces it; the outputs go to ``./out/<mission name>`` (or ``--out``) and the last line says where
the report is.  Exit code as ``skyform sim``: 0 compliant, 1 not, 2 bad input.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

from mission.commands import sim
from mission.errors import InputError
from planner.core.spec import MissionSpec

#: The example mission ``skyform demo`` runs (a 4-ship c172p diamond, one 90 degree turn).
EXAMPLE = "formation_c172p_4.yaml"


def example_path(name: str = EXAMPLE) -> Path:
    """Path of a bundled example mission (the repository's ``examples/`` folder).

    Raises:
        InputError: the examples folder is not there (skyform not installed from a clone).
    """
    path = Path(__file__).resolve().parents[2] / "examples" / name
    if not path.is_file():
        raise InputError(
            f"{path}: example mission not found; install skyform from a clone of the repository "
            "(pip install -e .) or pass --mission FILE"
        )
    return path


def summary(spec: MissionSpec) -> list[str]:
    """Human-readable lines describing a validated mission (SI inside, friendly units out)."""
    o = spec.origin
    out = [
        f"mission {spec.name}  ({spec.source})",
        f"  origin  lat {o['lat_deg']:.5f} deg, lon {o['lon_deg']:.5f} deg, alt {o['alt_m']:g} m",
        f"  vehicles: {len(spec.vehicles)}",
        "    id      sysid  airframe  v_stall  v_min  v_max  bank  r_min  link",
        "                             [m/s]    [m/s]  [m/s]  [deg] [m]",
    ]
    for v in spec.vehicles:
        e = v.envelope
        out.append(
            f"    {v.id:<7} {v.sysid:>5}  {v.airframe:<8} {e.v_stall_mps:7.1f} {e.v_min_mps:6.1f} "
            f"{e.v_max_mps:6.1f} {math.degrees(e.bank_max_rad):5.0f} {e.r_min_m:6.0f}  {v.link}"
        )
    if spec.wind is not None:
        out.append(f"  wind    north {spec.wind.north_mps:g} m/s, east {spec.wind.east_mps:g} m/s")
    task = spec.task
    out.append(f"  task    {task['type']}, dt {task['dt_s']:g} s, max {task['duration_max_s']:g} s")
    if "waypoints" in task:
        pts = ", ".join(f"({w['north_m']:g}, {w['east_m']:g})" for w in task["waypoints"])
        out.append(f"  waypoints (north_m, east_m): {pts}")
    if "offsets" in task:
        slots = ", ".join(
            f"{k} ({s['forward_m']:g}, {s['right_m']:g})" for k, s in task["offsets"].items()
        )
        out.append(f"  slots (forward_m, right_m): {slots}")
    return out


def run(args: argparse.Namespace) -> int:
    """Handler: validate the example (or ``--mission``), print its summary, then fly it."""
    from mission.schema import load_mission

    path = Path(args.mission) if args.mission else example_path()
    spec = load_mission(path)
    print("\n".join(summary(spec)))
    out = Path(args.out) if args.out else Path("out") / spec.name
    print(f"demo: planning and flying {spec.name} closed loop (skyform sim) ...", flush=True)
    # the sim verb's own parser fills its defaults, so new sim options never break the demo
    from mission.cli import build_parser

    argv = ["sim", str(path), "--out", str(out), "--speedup", repr(args.speedup)]
    sim_args = build_parser(("sim",)).parse_args(argv + (["--quiet"] if args.quiet else []))
    code = sim.run(sim_args)
    print(f"demo: report at {out / 'report.json'} and {out / 'report.png'}")
    return code


def register(sub: Any) -> None:
    """Add the ``demo`` verb to the CLI's subparsers."""
    p = sub.add_parser(
        "demo",
        help="run the main job on the bundled example mission (plan + closed-loop SITL flight)",
        description=(
            f"Validate and summarise the bundled example mission examples/{EXAMPLE}, then plan "
            "it and fly it closed loop on a SITL fleet through the MAVLink bridge (skyform "
            "sim), writing the flight log and report to ./out/<mission name>."
        ),
    )
    p.add_argument("--mission", metavar="FILE", help="use this mission file instead")
    p.add_argument("--out", metavar="DIR", help="output folder (default ./out/<mission name>)")
    p.add_argument(
        "--speedup",
        type=sim._speedup,
        default=math.inf,
        metavar="X",
        help="pace the flight at X times real time (default: as fast as possible)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)
