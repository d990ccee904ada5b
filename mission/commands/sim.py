"""``skyform sim MISSION [--speedup X] [--out DIR] [--profile P]``: plan and fly it closed loop.

Plans the mission (:func:`planner.engine.registry.plan_mission`), starts its SITL fleet in this
process
(JSBSim vehicles at their initial states, stepped in lock step on the simulation clock), and
flies the plan through the autopilot bridge over real UDP loopback: every control tick the
bridge's telemetry goes into one :class:`planner.tracking.Tracker` per vehicle, whose setpoints
(always inside the envelope) go back out as MAVLink guidance (:mod:`mission.flight`).  As fast
as the machine allows by default, or paced at ``--speedup`` times real time.

DIR (default ``./out/<mission name>``) receives ``flight.tlog`` (every vehicle, both
directions), ``plan.json``, ``report.json`` and ``report.png`` (:mod:`mission.report`), each
written atomically.  Exit 0 when the flight is compliant (flown compliance of every vehicle,
every setpoint admissible, nobody lost), 1 when not, 2 for bad input.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

from mission.errors import InputError, Problem

#: default pace of a flight with an impaired link (x real time; see ``run``)
LINK_SPEEDUP = 4.0


def _speedup(text: str) -> float:
    try:
        x = float(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from e
    if not x > 0 or math.isnan(x):
        raise argparse.ArgumentTypeError(f"must be > 0 (inf: as fast as possible), got {text!r}")
    return x


def _probability(text: str) -> float:
    """A probability in [0, 1) (``--link-loss``, ``--link-dup``, ``--link-reorder``)."""
    try:
        x = float(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from e
    if not 0.0 <= x < 1.0:  # also refuses nan
        raise argparse.ArgumentTypeError(f"must be within [0, 1), got {text!r}")
    return x


def _milliseconds(text: str) -> float:
    """A finite duration >= 0 in ms, returned in s (``--link-delay-ms``, ``--link-jitter-ms``)."""
    try:
        x = float(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from e
    if not (math.isfinite(x) and x >= 0):
        raise argparse.ArgumentTypeError(f"must be a finite number >= 0, got {text!r}")
    return x / 1000.0


def _fade(text: str) -> tuple[float, float]:
    """``LEN_S/EVERY_S`` (``--link-burst``): mean fade length and mean time between fades, s."""
    a, sep, b = text.partition("/")
    try:
        length, every = float(a), float(b) if sep else 30.0
    except ValueError:
        length = every = math.nan
    if not (math.isfinite(length) and length > 0 and math.isfinite(every) and every > 0):
        raise argparse.ArgumentTypeError(
            f"expected LEN_S[/EVERY_S] (mean fade length and mean time between fades, s, both "
            f"> 0), got {text!r}"
        )
    return length, every


def link_impairment(args: argparse.Namespace) -> Any:
    """The :class:`sim.relay.LinkImpairment` the ``--link-*`` options ask for (None: none)."""
    from sim.relay import LinkImpairment

    given = [
        getattr(args, k, None)
        for k in ("link_loss", "link_delay_ms", "link_jitter_ms", "link_dup", "link_reorder")
    ]
    burst = getattr(args, "link_burst", None)
    if all(x is None for x in given) and burst is None:
        return None
    loss, delay, jitter, dup, reorder = (0.0 if x is None else x for x in given)
    return LinkImpairment(
        loss=loss,
        delay_s=delay,
        jitter_s=jitter,
        duplicate=dup,
        reorder=reorder,
        burst_s=burst[0] if burst else 0.0,
        burst_every_s=burst[1] if burst else 30.0,
        seed=getattr(args, "link_seed", 0),
    )


def plan_or_fail(spec: Any, mission: str) -> Any:
    """Plan ``spec``; a mission that cannot be planned is bad input (exit 2)."""
    from planner.engine.problem import InfeasibleStartError
    from planner.engine.registry import plan_mission

    try:
        return plan_mission(spec)
    except InfeasibleStartError as e:
        # typed only: any other exception is a bug and exits 3 as one (mission/cli.py)
        raise InputError(Problem(mission, 0, "mission", f"cannot plan: {e}")) from None


def check_links(spec: Any, mission: str) -> None:
    """Every vehicle link must be a UDP connection string the SITL can serve."""
    from sim.endpoint import parse_link

    problems = []
    for i, v in enumerate(spec.vehicles):
        try:
            parse_link(v.link)
        except ValueError as e:
            problems.append(Problem(mission, 0, f"vehicles[{i}].link", str(e)))
    if problems:
        raise InputError(problems)


class _Progress:
    """tqdm bar over simulated plan time, on stderr."""

    def __init__(self, total_s: float, enabled: bool, label: str) -> None:
        from tqdm import tqdm

        self.bar = tqdm(
            total=round(total_s, 1),
            unit="sim s",
            desc=label,
            file=sys.stderr,
            disable=not enabled,
            mininterval=0.5,
            bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.1f}/{total:.1f} sim s "
            "[{elapsed}<{remaining}, {rate_fmt}]",
        )
        self.n = 0.0

    def __call__(self, t_s: float, _end_s: float) -> None:
        t = round(t_s, 1)
        if t > self.n:
            self.bar.update(t - self.n)
            self.n = t

    def close(self) -> None:
        self.bar.close()


def run(args: argparse.Namespace) -> int:
    """Handler: validate, plan, fly, judge, write; exit 0 compliant, 1 not."""
    from autopilot_bridge import PrepareError
    from mission.flight import FlightOptions, fly_sim, plan_end_s
    from mission.planfile import write_plan
    from mission.report import build_report, write_report
    from mission.schema import load_mission

    spec = load_mission(args.mission)
    check_links(spec, args.mission)
    out = Path(args.out) if args.out else Path("out") / spec.name
    from mission.outputs import check_output_dir  # before planning: the outputs can be written

    check_output_dir(out, "--out", ("flight.tlog", "plan.json", "report.json", "report.png"))
    plan = plan_or_fail(spec, args.mission)
    ids = [v.id for v in spec.vehicles]
    cuts: dict[str, float] = {}
    for vid, t_cut in getattr(args, "cut_link", None) or []:
        if vid not in ids:
            raise InputError(
                Problem("--cut-link", 0, vid, f"not a vehicle of the mission ({', '.join(ids)})")
            )
        cuts[vid] = t_cut
    link = link_impairment(args)
    speedup = args.speedup
    if link is not None and math.isinf(speedup):
        # the bridge's own timers (ACK timeouts and retries, loiter retries, the fallback
        # loiter's refresh) run on the wall clock scaled by the pace: unpaced, a simulated
        # fade would outlast them many times over
        speedup = LINK_SPEEDUP
    opts = FlightOptions(
        profile=args.profile,
        speedup=0.0 if math.isinf(speedup) else speedup,
        seed=args.seed,
        duration_s=args.duration,
        cut_links=cuts or None,
        link=link,
    )
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise InputError(Problem(str(out), 0, "--out", str(e))) from None
    write_plan(out / "plan.json", plan)
    total = plan_end_s(plan) if args.duration is None else min(plan_end_s(plan), args.duration)
    bar = _Progress(total, not args.quiet, f"sim {spec.name}")
    try:
        rec = fly_sim(spec, plan, out / "flight.tlog", opts, bar)
    except PrepareError as e:
        bar.close()
        print(f"skyform sim: vehicles not ready: {e}", file=sys.stderr)
        return 1
    except OSError as e:
        bar.close()
        raise InputError(Problem(args.mission, 0, "vehicles.link", str(e))) from None
    bar.close()
    rep = build_report(rec)
    write_report(rep, out)
    for line in rep.summary_lines():
        print(line)
    wrote = "flight.tlog, plan.json, report.json, report.png"
    if opts.link is not None:
        write_link_report(out / "link.json", opts.link, rec)
        for line in link_summary_lines(opts.link, rec):
            print(line)
        wrote += ", link.json"
    print(f"  wrote {out}/{wrote}")
    sys.stdout.flush()
    return rep.exit_code


def link_report(link: Any, rec: Any) -> dict[str, Any]:
    """JSON-ready account of an impaired-link flight: the impairment, what each relay did
    (counts, fades, delivery gaps, simulation seconds) and the failsafe losses it caused."""
    import dataclasses

    acked = {b.id: b.loiter_acked for b in rec.bridge}
    return {
        "schema": "skyform.link-report/1",
        "impairment": dataclasses.asdict(link),
        "mean_loss": link.mean_loss,
        "vehicles": {
            vid: {
                "forwarded": st.forwarded,
                "dropped": st.dropped,
                "duplicated": st.duplicated,
                "reordered": st.reordered,
                "fades": [[round(a, 3), round(b, 3)] for a, b in st.fades],
                "gaps": [[d, round(a, 3), round(b, 3)] for d, a, b in st.gaps],
            }
            for vid, st in rec.relays.items()
        },
        "losses": [
            {
                "vehicle": ev.vehicle,
                "kind": ev.kind,
                "reason": ev.reason,
                "t_s": ev.vehicle_t_s,
                "loitered": ev.loitered,
                "loiter_acked": acked.get(ev.vehicle),
            }
            for ev in rec.losses
        ],
    }


def write_link_report(path: Path, link: Any, rec: Any) -> None:
    """Write :func:`link_report` atomically."""
    import json

    from mission.atomic import write_text

    write_text(path, json.dumps(link_report(link, rec), indent=1, allow_nan=False) + "\n")


def link_summary_lines(link: Any, rec: Any) -> list[str]:
    """What the impaired link did, for the terminal."""
    down = sum(st.dropped["down"] for st in rec.relays.values())
    sent = down + sum(st.forwarded["down"] for st in rec.relays.values())
    fades = sum(len(st.fades) for st in rec.relays.values())
    out = [f"  link: {link.describe()}: {down}/{sent} downlink datagrams lost, {fades} fade(s)"]
    for ev in rec.losses:
        at = f" at t = {ev.vehicle_t_s:.1f} s" if ev.vehicle_t_s is not None else ""
        out.append(f"  link: vehicle {ev.vehicle} failsafe{at}: {ev.reason}")
    return out


def register(sub: Any) -> None:
    """Add the ``sim`` verb."""
    p = sub.add_parser(
        "sim",
        help="plan a mission and fly it closed loop on a SITL fleet through the bridge",
        description=(
            "Plan the mission, start its JSBSim SITL fleet in lock step, and fly the plan "
            "closed loop through the MAVLink bridge over UDP loopback (trackers on measured "
            "state, setpoints inside the envelope). Writes flight.tlog, plan.json, report.json "
            "and report.png into DIR. Exit 0 compliant, 1 not, 2 bad input."
        ),
    )
    p.add_argument("mission", metavar="MISSION", help="mission file (YAML)")
    p.add_argument(
        "--speedup",
        type=_speedup,
        default=math.inf,
        metavar="X",
        help="pace at X times real time (default: as fast as possible; with --link-* "
        f"options {LINK_SPEEDUP:g}x, so the bridge's timers keep pace with the simulated link)",
    )
    p.add_argument("--out", metavar="DIR", help="output folder (default ./out/<mission name>)")
    p.add_argument(
        "--profile",
        choices=("ardupilot", "ardupilot-heading", "px4"),
        default="ardupilot",
        help="autopilot profile (the SITL speaks the matching protocol; default ardupilot)",
    )
    p.add_argument("--seed", type=int, default=0, help="turbulence seed (default 0)")
    p.add_argument(
        "--duration",
        type=_speedup,
        default=None,
        metavar="S",
        help="stop after S seconds of plan time (default: the whole plan)",
    )
    p.add_argument(
        "--cut-link",
        type=_cut,
        action="append",
        metavar="ID@T",
        help="cut vehicle ID's downlink at plan time T s to exercise the failsafe loiter "
        "(repeatable; default: the mission's own scheduled losses)",
    )
    g = p.add_argument_group(
        "link faults",
        "put a lossy radio (sim.relay.UdpRelay, on the simulation clock) between the bridge and "
        "every vehicle; any of these turns it on",
    )
    g.add_argument(
        "--link-loss",
        type=_probability,
        metavar="P",
        help="drop each datagram with probability P in [0, 1), each direction",
    )
    g.add_argument(
        "--link-delay-ms", type=_milliseconds, metavar="D", help="one-way delay, ms (>= 0)"
    )
    g.add_argument(
        "--link-jitter-ms",
        type=_milliseconds,
        metavar="J",
        help="extra uniform random delay 0..J ms (reorders datagrams)",
    )
    g.add_argument(
        "--link-dup", type=_probability, metavar="P", help="deliver a datagram twice, probability P"
    )
    g.add_argument(
        "--link-reorder",
        type=_probability,
        metavar="P",
        help="hold a datagram back 50 ms so later ones overtake it, probability P",
    )
    g.add_argument(
        "--link-burst",
        type=_fade,
        metavar="LEN_S[/EVERY_S]",
        help="fades (Gilbert-Elliott): the link goes down both ways for LEN_S s on average, "
        "every EVERY_S s on average (default 30)",
    )
    g.add_argument(
        "--link-seed", type=int, default=0, metavar="N", help="seed of the link faults (default 0)"
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def _cut(text: str) -> tuple[str, float]:
    """Parse ``ID@T`` (vehicle id, plan time in s) for ``--cut-link``."""
    vid, sep, t = text.rpartition("@")
    try:
        t_s = float(t)
    except ValueError:
        t_s = math.nan
    if not sep or not vid or not math.isfinite(t_s) or t_s < 0:
        raise argparse.ArgumentTypeError(f"expected ID@SECONDS, got {text!r}")
    return vid, t_s
