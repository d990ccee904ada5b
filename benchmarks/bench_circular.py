"""Circular-formation benchmarks (issue 6, items 1, 3 and 5), measured side by side in one run.

(a) real-time factor (simulated time / CPU time) of ``examples/circular_c172p_6.yaml`` with the
    distributed engine (one agent object per vehicle, contracts on the shared board) and the
    centralised loop (same plan), plus the separation and join figures;
(b) scaling with N (3, 6, 12, 24, 48 c172p joining orbits of 12 from a ring 1.5 km outside the
    outer orbit, 10 Hz, :func:`tests._orbit_workloads.ring_spec`): CPU per
    planning step,
    its ratio to N = 3, join attempts, vehicles joined, real-time factor.

CPU is ``time.process_time`` of this process (planning only). Never a test: run on demand,
``python benchmarks/bench_circular.py`` (a couple of minutes on 2 cores) or ``--quick``.
"""

from __future__ import annotations

import argparse
import platform
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from mission.schema import load_mission
from planner.core.plan import Plan, inadmissible_samples
from planner.core.spec import MissionSpec
from planner.engine.registry import plan_problem
from planner.problems.circular_formation.problem import build_circular_formation
from tests._orbit_workloads import ring_spec

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "circular_c172p_6.yaml"


def _timed(spec_fn: Callable[[], MissionSpec], distributed: bool) -> tuple[float, Plan]:
    prob = build_circular_formation(spec_fn())
    t0 = time.process_time()
    plan = plan_problem(prob, distributed=distributed)
    return time.process_time() - t0, plan


def part_a() -> None:
    print("(a) real-time factor of the example (c172p, 5 Hz, 4 m/s wind)")
    print(
        f"{'engine':12s} {'sim s':>7s} {'cpu s':>7s} {'RTF':>7s} {'joined':>7s} "
        f"{'last join s':>11s} {'min dist m':>10s} {'violations':>10s}"
    )
    for distributed in (True, False):
        cpu, plan = _timed(lambda: load_mission(EXAMPLE), distributed)
        st = plan.extras["planning"]
        circ = plan.extras["circular"]
        last = max((v["joined_t_s"] or np.nan) for v in circ["vehicles"].values())
        sim = st["steps"] * plan.dt_s
        print(
            f"{'distributed' if distributed else 'centralised':12s} {sim:7.0f} {cpu:7.2f} "
            f"{sim / cpu:7.0f} {st['vehicles_joined']:4d}/{len(plan.vehicles):<2d} {last:11.1f} "
            f"{circ['min_distance_m']:10.1f} {inadmissible_samples(plan):10d}"
        )
    print(
        "  (min dist: smallest distance between any two vehicles at any sample; guaranteed "
        f">= {circ['min_separation_m']:g} m)"
    )


def part_b(sizes: tuple[int, ...], duration: float) -> None:
    print(f"\n(b) scaling with N (ring start, orbits of 12, 10 Hz, up to {duration:g} s)")
    print(
        f"{'N':>4s} {'orbits':>6s} {'steps':>6s} {'cpu/step ms':>12s} {'ratio to N=3':>13s} "
        f"{'attempts':>9s} {'joined':>7s} {'last join s':>11s} {'min dist m':>10s} {'RTF':>7s}"
    )
    base = None
    for n in sizes:
        cpu, plan = _timed(lambda n=n: ring_spec(n, per_orbit=12, duration_s=duration), False)
        st = plan.extras["planning"]
        circ = plan.extras["circular"]
        per = cpu / max(st["steps"], 1)
        base = base or per
        joined = [v["joined_t_s"] for v in circ["vehicles"].values() if v["joined_t_s"]]
        last = max(joined) if joined else float("nan")
        print(
            f"{n:4d} {len(circ['orbits']):6d} {st['steps']:6d} {1e3 * per:12.3f} "
            f"{per / base:13.2f} {st['join_attempts']:9d} {st['vehicles_joined']:4d}/{n:<2d} "
            f"{last:11.1f} {circ['min_distance_m']:10.1f} {st['steps'] * plan.dt_s / cpu:7.0f}"
        )


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="tiny sizes (smoke test)")
    ap.add_argument("--only", action="append", choices=("a", "b"), help="run one part")
    args = ap.parse_args()
    parts = set(args.only or ("a", "b"))
    print(
        f"# bench_circular on {platform.processor() or platform.machine()}, "
        f"python {platform.python_version()}, numpy {np.__version__}"
    )
    if "a" in parts:
        part_a()
    if "b" in parts:
        if args.quick:
            part_b((3, 6), 600.0)
        else:
            part_b((3, 6, 12, 24, 48), 2400.0)
    return 0


if __name__ == "__main__":
    sys.exit(main())
