"""Constraint-corridor and mixed-fleet benchmarks, measured side by side in one run (issue 7).

(a) real-time factor (simulated mission time / CPU time of planning it) of
    examples/corridor_c172p_4.yaml and examples/mixed_fleet_3.yaml with the distributed engine
    (what ``skyform plan`` runs) and the vectorised centralised one, best of 3; the corridor's
    planning-time geometry check (flyable paths, every bound on the s grid, speed intervals) is
    timed on its own and included in the real-time factor;
(b) scaling with N: N c172p abreast on parallel lanes 30 m apart (squeezing to 24 m through a
    gap, then a 10 degree turn; paths stretched by max(1, N/32) so the outer lanes' lane changes
    fit), 10 Hz, 300 planning steps: setup CPU, CPU per step of both engines, their ratio to
    N = 4 and the real-time factor at 10 Hz (steps only, and with the setup over the whole
    mission).

CPU is ``time.process_time`` of this process. Never a test: run on demand,
``python benchmarks/bench_corridor.py`` (about a minute) or ``--quick`` (seconds; the smoke
test runs it).
"""

from __future__ import annotations

import argparse
import math
import platform
import sys
import time
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from mission.schema import load_mission
from planner.core.airframes import airframe
from planner.core.plan import inadmissible_samples
from planner.core.spec import InitialState, MissionSpec, VehicleSpec
from planner.engine.registry import build_problem, measure_steps, plan_problem
from planner.problems.constraint_corridor.problem import CorridorProblem
from planner.problems.constraint_corridor.setup import setup_from_spec

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ("corridor_c172p_4.yaml", "mixed_fleet_3.yaml")


# scaling workload of part (b)
def lane_corridor_spec(
    n: int,
    spacing_m: float = 60.0,
    squeeze: float = 0.5,
    turn_deg: float = 10.0,
    airframe_name: str = "c172p",
    dt_s: float = 0.1,
    airspeed_mps: float | None = None,
    length_scale: float = 1.0,
) -> MissionSpec:
    """``n`` identical airframes abreast on parallel lanes ``spacing_m`` apart that squeeze to
    ``squeeze * spacing_m`` through a gap and widen again, then a ``turn_deg`` right turn on
    concentric radii (inner radius 1.6 r_min); corridor 10 m plus 10 % of the outer lane's offset
    (60 m more in the turn), neighbour bands
    +/- 30 % of the lane spacing (wider in the turn); ``length_scale`` stretches the paths (wide
    teams need longer legs for their lane changes)."""
    af = airframe(airframe_name)
    env = af.envelope
    v0 = af.cruise_mps if airspeed_mps is None else airspeed_mps
    offs = [(i - 0.5 * (n - 1)) * spacing_m for i in range(n)]
    r_c = 1.6 * env.r_min_m + max(offs)
    th = math.radians(turn_deg)
    k = length_scale
    cen = [(0.0, 0.0), (1500.0, 0.0), (2300.0, 0.0), (3300.0, 0.0), (4100.0, 0.0), (5600.0, 0.0)]
    cen = [(k * a, k * b) for a, b in cen]
    cen.append((k * (5600.0 + 2500.0 * math.cos(th)), k * 2500.0 * math.sin(th)))
    sc = [1.0, 1.0, squeeze, squeeze, 1.0, 1.0, 1.0]

    def lane(b0: float) -> list[dict[str, float]]:
        pts = []
        for k, (pn, pe) in enumerate(cen):
            h0 = math.atan2(pe - cen[k - 1][1], pn - cen[k - 1][0]) if k else None
            h1 = math.atan2(cen[k + 1][1] - pe, cen[k + 1][0] - pn) if k + 1 < len(cen) else None
            h0 = h1 if h0 is None else h0
            h1 = h0 if h1 is None else h1
            assert h0 is not None and h1 is not None
            b = b0 * sc[k] / math.cos(0.5 * (h1 - h0))
            hb = 0.5 * (h0 + h1)
            pts.append({"north_m": pn - b * math.sin(hb), "east_m": pe + b * math.cos(hb)})
        return pts

    vehicles = []
    paths = {}
    for i, b in enumerate(offs):
        p = lane(b)
        vid = f"u{i}"
        vehicles.append(
            VehicleSpec(
                id=vid,
                sysid=1 + i % 254,
                airframe=airframe_name,
                envelope=env,
                initial=InitialState(p[0]["north_m"], p[0]["east_m"], 300.0, 0.0, v0),
                link=f"udpout:127.0.0.1:{20000 + i}",
            )
        )
        paths[vid] = {"waypoints": p, "turn_radius_m": r_c - b}
    knots = [k * x for x in (0.0, 1400.0, 2400.0, 3200.0, 4200.0, 5000.0, 5300.0, 7000.0, 7500.0)]
    scale = [1.0, 1.0, squeeze, squeeze, 1.0, 1.0, 1.0, 1.0, 1.0]
    turn = [1.0] * 6 + [1.6, 1.6, 1.0]
    spacing = [
        {
            "between": [f"u{i}", f"u{i + 1}"],
            "bounds": [
                {"s_m": s, "min_m": 0.7 * spacing_m * f, "max_m": 1.3 * spacing_m * f * t}
                for s, f, t in zip(knots, scale, turn, strict=True)
            ],
        }
        for i in range(n - 1)
    ]
    w = 10.0 + 0.1 * max(offs)  # the lane changes of the outer lanes cut more
    task = {
        "type": "constraint_corridor",
        "dt_s": dt_s,
        "duration_max_s": 900.0,
        "cruise_mps": v0,
        "paths": paths,
        "corridor": [
            {"s_m": 0.0, "half_width_m": w},
            {"s_m": k * 5000.0, "half_width_m": w},
            {"s_m": k * 5300.0, "half_width_m": 60.0 + w},
            {"s_m": k * 7000.0, "half_width_m": 60.0 + w},
            {"s_m": k * 7500.0, "half_width_m": w},
        ],
        "spacing": spacing,
    }
    return MissionSpec(
        name=f"lanes_{n}",
        origin={"lat_deg": 47.0, "lon_deg": 8.0, "alt_m": 500.0},
        vehicles=tuple(vehicles),
        wind=None,
        task=task,
    )


def part_a(repeats: int) -> None:
    print(f"(a) real-time factor per example (best of {repeats})")
    print(
        f"{'example':24s} {'engine':12s} {'setup s':>9s} {'plan s':>9s} {'sim s':>7s} "
        f"{'RTF':>9s} {'violations':>10s}"
    )
    for name in EXAMPLES:
        spec = load_mission(ROOT / "examples" / name)
        for distributed in (True, False):
            best = None
            for _ in range(repeats):
                t0 = time.process_time()
                prob = build_problem(spec)
                t1 = time.process_time()
                plan = plan_problem(prob, distributed=distributed)
                t2 = time.process_time()
                if best is None or t2 - t0 < best[0] + best[1]:
                    best = (t1 - t0, t2 - t1, plan)
            assert best is not None
            setup, cpu, plan = best
            sim = float(plan.vehicles[0].track.t_s[-1])
            rtf = sim / (setup + cpu)
            eng = "distributed" if distributed else "centralised"
            print(
                f"{name[:-5]:24s} {eng:12s} {setup:9.4f} {cpu:9.4f} {sim:7.1f} {rtf:9.0f} "
                f"{inadmissible_samples(plan):10d}"
            )


def part_b(sizes: list[int], steps: int) -> None:
    print(f"\n(b) corridor scaling, 10 Hz, {steps} steps")
    print(
        f"{'N':>5s} {'setup s':>9s} {'dist us/step':>13s} {'x N=4':>7s} "
        f"{'cent us/step':>13s} {'x N=4':>7s} {'RTF dist':>9s} {'RTF cent':>9s} "
        f"{'RTF mission':>12s}"
    )
    base: tuple[float, float] | None = None
    for n in sizes:
        k = max(1.0, n / 32)
        spec = lane_corridor_spec(n, spacing_m=30.0, squeeze=0.8, airspeed_mps=38.0, length_scale=k)
        t0 = time.process_time()
        prob = CorridorProblem(setup_from_spec(spec, grid_step_m=min(k, 2.0)))
        setup = time.process_time() - t0
        dist = measure_steps(prob, steps, distributed=True)
        cent = measure_steps(prob, steps, distributed=False)
        d, c = dist["cpu_per_step_s"], cent["cpu_per_step_s"]
        base = base or (d, c)
        mission_s = prob.setup.sync.end / 38.0  # the whole mission at the start speed
        rtf_m = mission_s / (setup + mission_s / prob.dt_s * d)
        print(
            f"{n:5d} {setup:9.3f} {1e6 * d:13.1f} {d / base[0]:7.1f} {1e6 * c:13.1f} "
            f"{c / base[1]:7.1f} {prob.dt_s / d:9.0f} {prob.dt_s / c:9.0f} {rtf_m:12.0f}"
        )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="tiny sizes (the smoke test)")
    ap.add_argument("--only", action="append", choices=["a", "b"], help="run one part")
    args = ap.parse_args(argv)
    parts = args.only or ["a", "b"]
    print(
        f"bench_corridor {datetime.now(UTC):%Y-%m-%d %H:%M} UTC, python "
        f"{platform.python_version()}, numpy {np.__version__}, {platform.machine()}"
    )
    if "a" in parts:
        part_a(1 if args.quick else 3)
    if "b" in parts:
        part_b([4, 16] if args.quick else [4, 16, 64, 256], 30 if args.quick else 300)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
