"""``skyform sitl MISSION [--speedup X] [--duration S] [--seed N] [--px4]``: serve a SITL fleet.

Starts every vehicle of the mission at its ``link`` address (a JSBSim aircraft with ArduPlane
GUIDED semantics, or PX4 with ``--px4``), like ArduPilot's sim_vehicle.py: real time by default
so MAVProxy or QGroundControl can watch, or ``--speedup`` times faster. Prints where each vehicle
listens, runs until ``--duration`` seconds of simulation time, Ctrl-C or SIGTERM (every worker
stopped, its ports free), then prints one summary line per vehicle (mode, messages, garbage and
refused frames, signing rejections). Exit 0; 2 for bad input (a port in use is named); 3 when a
vehicle died (one ``sitl: vehicle ... stopped: ...`` line each, the others are stopped).
"""

from __future__ import annotations

import argparse
import math
import sys

from mission.errors import EXIT_INTERNAL, EXIT_OK, InputError, Problem


def _positive(text: str) -> float:
    try:
        x = float(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from e
    if not x > 0 or not math.isfinite(x):
        raise argparse.ArgumentTypeError(f"must be a positive finite number, got {text!r}")
    return x


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``sitl`` verb."""
    p = sub.add_parser("sitl", help="serve a JSBSim SITL fleet over MAVLink (like sim_vehicle.py)")
    p.add_argument("mission", help="mission YAML file")
    p.add_argument("--speedup", type=_positive, default=1.0, help="x real time (default 1)")
    p.add_argument("--duration", type=_positive, default=math.inf, help="simulated seconds")
    p.add_argument("--seed", type=int, default=0, help="turbulence seed (default 0)")
    p.add_argument(
        "--px4",
        dest="personality",
        action="store_const",
        const="px4",
        default="ardupilot",
        help="PX4 personality instead of ArduPlane",
    )
    p.add_argument("--processes", type=int, default=None, help="worker processes (default: cores)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Handler: validate the mission, start the fleet, wait, print the summary."""
    from mission.schema import load_mission
    from sim.endpoint import parse_link, read_signing_key
    from sim.fleet import SitlLinkError, VehicleDiedError, key_path, run_sitl

    spec = load_mission(args.mission)
    problems: list[Problem] = []
    for i, v in enumerate(spec.vehicles):
        try:
            parse_link(v.link)
        except ValueError as e:
            problems.append(Problem(args.mission, 0, f"vehicles[{i}].link", str(e)))
        kp = key_path(spec, v)
        if kp:
            try:
                read_signing_key(kp)
            except (OSError, ValueError) as e:
                problems.append(Problem(args.mission, 0, f"vehicles[{i}].signing_key_file", str(e)))
    if problems:
        raise InputError(problems)

    def ready(addrs: dict[str, tuple[str, int]]) -> None:
        for v in spec.vehicles:
            host, port = addrs[v.id]
            kind, peer_host, peer_port = parse_link(v.link)
            where = (
                f"listening on udp {host}:{port}"
                if kind == "udpout"
                else f"sending to udp {peer_host}:{peer_port} from {host}:{port}"
            )
            print(
                f"vehicle {v.id} sysid {v.sysid} {v.airframe}: {where} (connect with {v.link})",
                flush=True,
            )
        speed = f"{args.speedup:g}x real time"
        dur = "until Ctrl-C" if math.isinf(args.duration) else f"for {args.duration:g} s"
        print(f"sitl: {len(spec.vehicles)} vehicles, {speed}, {dur}", flush=True)

    died: list[str] = []
    try:
        t, summaries = run_sitl(
            spec,
            speedup=args.speedup,
            duration_s=args.duration,
            seed=args.seed,
            personality=args.personality,
            processes=args.processes,
            on_ready=ready,
        )
    except VehicleDiedError as e:
        died, t, summaries = e.lines, e.t_s, e.summaries
    except SitlLinkError as e:  # a worker could not open a vehicle's link: a port in use, ...
        raise InputError([Problem(args.mission, 0, "vehicles", str(e))]) from e
    except OSError as e:  # port in use, bad host
        raise InputError([Problem(args.mission, 0, "vehicles.link", str(e))]) from e
    for line in died:
        print(f"sitl: {line}", file=sys.stderr, flush=True)
    print(f"sitl: stopped at t = {t:.1f} s", flush=True)
    for s in summaries:
        sig = s["signing"]
        sig_txt = (
            "signing off"
            if sig is None
            else "signing: rejected unsigned {unsigned} forged {forged} replayed {replayed}, "
            "accepted {accepted}".format(**sig)  # type: ignore[arg-type]
        )
        refused = f"bad {s.get('bad', 0)}, invalid {s.get('invalid', 0)}"
        print(
            f"vehicle {s['id']}: mode {s['mode']}, rx {s['rx']}, tx {s['tx']}, {refused}, {sig_txt}"
        )
    sys.stdout.flush()
    return EXIT_INTERNAL if died else EXIT_OK
