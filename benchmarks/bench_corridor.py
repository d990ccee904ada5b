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
import platform
import sys
import time
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from mission.schema import load_mission
from planner.core.plan import inadmissible_samples
from planner.engine.registry import build_problem, measure_steps, plan_problem
from planner.problems.constraint_corridor.problem import (
    CorridorProblem,
    lane_corridor_spec,
    setup_from_spec,
)

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ("corridor_c172p_4.yaml", "mixed_fleet_3.yaml")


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
