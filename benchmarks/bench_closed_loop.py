"""Closed-loop real-time factor: ``skyform sim``'s loop for 4 and 16 vehicles (issue 5 item 9).

Run: ``python benchmarks/bench_closed_loop.py [--sim-s 60] [--sizes 4 16] [--repeat 2]``.

For each fleet size N (c172p on a square grid at 50 m spacing flying a rigid formation north
at 40 m/s with a 90 degree right turn after 2 km; N = 4 is the bundled
``examples/formation_c172p_4.yaml``) it measures, in this one run and side by side:

* ``closed loop``: :func:`mission.flight.fly_sim` as ``skyform sim`` runs it (as fast as
  possible): lock-step JSBSim fleet + MAVLink endpoints, the bridge's hub thread parsing the
  telemetry over UDP loopback, one tracker per vehicle at 10 Hz, setpoints sent and their
  delivery awaited every tick.  Real-time factor = simulated seconds of guided flight / wall
  seconds (the prepare handshakes are excluded; they run paced at 2x).
* ``SITL alone``: the same fleet stepped by :meth:`sim.fleet.Fleet.step_until` with nobody
  connected (no telemetry is sent without a peer): the simulation's own ceiling in this
  process.
* the ratio of the two: what the closed loop (bridge, UDP, tracking, waiting) costs.

Wall time is the measure (the loop spans two threads and the kernel's UDP path); the best of
``--repeat`` runs counts.  CPU time of this process is printed beside it.
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

from mission.flight import FlightOptions, fly_sim
from mission.schema import load_mission, parse_mission_text, to_spec
from planner.core.spec import MissionSpec
from planner.engine.registry import plan_mission
from sim.fleet import Fleet

ROOT = Path(__file__).resolve().parents[1]


def grid_mission(n: int, spacing_m: float = 50.0) -> MissionSpec:
    """N c172p on a square grid (rows of ceil(sqrt N)), rigid formation, one right turn."""
    if n == 4:
        return load_mission(ROOT / "examples" / "formation_c172p_4.yaml")
    cols = math.ceil(math.sqrt(n))
    vehicles, offsets = [], []
    for i in range(n):
        r, c = divmod(i, cols)
        fwd, right = -spacing_m * r, spacing_m * (c - (cols - 1) / 2)
        vehicles.append(
            f"  - {{id: v{i}, sysid: {i + 1}, airframe: c172p, "
            f"link: udpout:127.0.0.1:{14600 + i},\n"
            f"     initial: {{north_m: {fwd}, east_m: {right}, up_m: 300, heading_deg: 0, "
            f"airspeed_mps: 40}}}}"
        )
        offsets.append(f"    v{i}: {{forward_m: {fwd}, right_m: {right}}}")
    text = "\n".join(
        [
            f"name: grid_{n}",
            "origin: {lat_deg: 46.9125, lon_deg: 7.4990, alt_m: 510.0}",
            "vehicles:",
            *vehicles,
            "mission:",
            "  type: rigid_formation",
            "  dt_s: 0.5",
            "  duration_max_s: 600",
            "  cruise_mps: 40",
            "  acceptance_radius_m: 150",
            "  waypoints:",
            "    - {north_m: 2000, east_m: 0}",
            "    - {north_m: 2000, east_m: 3000}",
            "  offsets:",
            *offsets,
        ]
    )
    return to_spec(parse_mission_text(text, f"<grid_{n}>"))


def sitl_alone(spec: MissionSpec, sim_s: float) -> tuple[float, float]:
    """(wall s, cpu s) to step the fleet ``sim_s`` simulated seconds with nobody connected."""
    links = {v.id: "udpout:127.0.0.1:0" for v in spec.vehicles}
    fleet = Fleet(spec, links=links)
    try:
        w0, c0 = time.perf_counter(), time.process_time()
        fleet.step_until(sim_s)
        return time.perf_counter() - w0, time.process_time() - c0
    finally:
        fleet.close()


def closed_loop(spec: MissionSpec, sim_s: float) -> tuple[float, float, float, int]:
    """(guided sim s, wall s, cpu s, stale ticks) of one ``fly_sim`` run of ``sim_s``."""
    plan = plan_mission(spec)
    c0 = time.process_time()
    rec = fly_sim(spec, plan, None, FlightOptions(duration_s=sim_s))
    cpu = time.process_time() - c0
    if rec.losses or rec.prepare_errors:
        raise RuntimeError(f"flight failed: {rec.losses or rec.prepare_errors}")
    return rec.t_end_s - rec.t_guided_s, rec.wall_s, cpu, rec.stale_ticks


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sim-s", type=float, default=60.0, help="simulated seconds per run")
    ap.add_argument("--sizes", type=int, nargs="+", default=[4, 16])
    ap.add_argument("--repeat", type=int, default=2)
    a = ap.parse_args()
    hdr = (
        f"{'N':>3}  {'closed loop RTF':>15}  {'wall s':>7}  {'cpu s':>6}  {'stale':>5}  "
        f"{'SITL alone RTF':>14}  {'closed/alone':>12}"
    )
    print(f"closed-loop real-time factor, {a.sim_s:g} s of plan per run, best of {a.repeat}")
    print(hdr)
    print("-" * len(hdr))
    for n in a.sizes:
        spec = grid_mission(n)
        best_cl = best_alone = 0.0
        best_row: tuple[float, float, float, int] | None = None
        for _ in range(a.repeat):
            sim, wall, cpu, stale = closed_loop(spec, a.sim_s)
            if sim / wall > best_cl:
                best_cl, best_row = sim / wall, (sim, wall, cpu, stale)
            w_alone, _ = sitl_alone(spec, a.sim_s)
            best_alone = max(best_alone, a.sim_s / w_alone)
        assert best_row is not None
        _, wall, cpu, stale = best_row
        print(
            f"{n:>3}  {best_cl:>14.1f}x  {wall:>7.2f}  {cpu:>6.2f}  {stale:>5d}  "
            f"{best_alone:>13.1f}x  {best_cl / best_alone:>12.2f}"
        )


if __name__ == "__main__":
    main()
