"""Spherical-formation benchmarks (issue 6, items 2, 3 and 5), measured side by side in one run.

(a) real-time factor (simulated time / CPU time) of the two examples, distributed engine
    (one agent object per vehicle, delayed messages between agents), and the formation figures;
(b) scaling with N (4, 8, 16, 32, 64 c172p on four orbits, delays 0-1 s, 10 Hz): CPU per
    planning step, its ratio to N = 4, real-time factor;
(c) delay-aware versus delay-free design (seed Fig. 3) on the same mission: largest relative
    phase error over the last 20 % of the plan, with delays 0-1 s and with no delay.

CPU is ``time.process_time`` of this process. Never a test: run on demand,
``python benchmarks/bench_spherical.py`` (about a minute) or ``--quick`` (seconds; smoke test).
"""

from __future__ import annotations

import argparse
import platform
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from mission.schema import load_mission
from planner.core.envelope import admissibility, admissibility_3d
from planner.engine.distributed import run
from planner.problems.spherical_formation.problem import (
    SphereAgent,
    SphericalFormationProblem,
    build_spherical_formation,
)
from planner.problems.spherical_formation.setup import setup_from_spec
from tests._orbit_workloads import sphere_spec

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ("spherical_4.yaml", "spherical_c172p_4_wind.yaml")


def _violations(agents: list[SphereAgent]) -> int:
    bad = 0
    for a in agents:
        x = a.array()
        ok3 = admissibility_3d(a.env, x[:, 0], x[:, 5], x[:, 6], x[:, 7]).ok
        ok2 = admissibility(a.env, x[:, 0], x[:, 5], x[:, 6]).ok
        bad += int((~(ok3 & ok2)).sum())
    return bad


def _timed(problem: SphericalFormationProblem) -> tuple[float, int, list[SphereAgent], dict]:
    t0 = time.process_time()
    res = run(problem)
    cpu = time.process_time() - t0
    agents = [a for a in res.agents if isinstance(a, SphereAgent)]
    return cpu, len(res.choices), agents, problem.metrics(res)["summary"]


def part_a(duration: float | None) -> None:
    print("(a) real-time factor per example (distributed, delayed messages)")
    print(
        f"{'example':30s} {'N':>3s} {'sim s':>7s} {'cpu s':>7s} {'RTF':>8s} "
        f"{'form err final':>15s} {'orbit err m':>12s} {'violations':>10s}"
    )
    for name in EXAMPLES:
        spec = load_mission(ROOT / "examples" / name)
        if duration is not None:
            spec.task["duration_max_s"] = duration
        p = build_spherical_formation(spec)
        cpu, steps, agents, summ = _timed(p)
        sim = steps * p.dt_s
        print(
            f"{name:30s} {len(agents):3d} {sim:7.0f} {cpu:7.2f} {sim / cpu:8.0f} "
            f"{summ['formation_error_rad']['final']:15.2e} "
            f"{summ['orbit_error_m']['final']:12.2f} {_violations(agents):10d}"
        )


def part_b(sizes: tuple[int, ...], duration: float) -> None:
    print(f"\n(b) scaling with N ({duration:g} s at 10 Hz, c172p, four orbits, delays 0-1 s)")
    print(
        f"{'N':>4s} {'cpu/step ms':>12s} {'ratio to N=4':>13s} {'per vehicle us':>15s} "
        f"{'RTF':>8s} {'violations':>10s}"
    )
    base = None
    for n in sizes:
        p = build_spherical_formation(sphere_spec(n, duration_s=duration, radius_m=1500.0))
        cpu, steps, agents, _ = _timed(p)
        per = cpu / max(steps, 1)
        base = base or per
        print(
            f"{n:4d} {per * 1e3:12.3f} {per / base:13.2f} {per / n * 1e6:15.1f} "
            f"{steps * p.dt_s / cpu:8.0f} {_violations(agents):10d}"
        )


def part_c(duration: float) -> None:
    print(f"\n(c) delay-aware vs delay-free design (spherical_c172p_4_wind, {duration:g} s)")
    print(
        f"{'delays':>10s} {'controller':>12s} {'form err final rad':>19s} "
        f"{'leader err final rad':>21s} {'violations':>10s}"
    )
    spec = load_mission(ROOT / "examples" / "spherical_c172p_4_wind.yaml")
    spec.task["duration_max_s"] = duration
    for dmax in (1.0, 0.0):
        spec.task["communication"]["delay"]["max_s"] = dmax
        for ctrl in ("delay_aware", "delay_free"):
            p = SphericalFormationProblem(setup_from_spec(spec, controller=ctrl))
            _, _, agents, summ = _timed(p)
            print(
                f"{f'0-{dmax:g} s':>10s} {ctrl:>12s} "
                f"{summ['formation_error_rad']['final']:19.2e} "
                f"{summ['leader_error_rad']['final']:21.2e} {_violations(agents):10d}"
            )


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="tiny sizes (smoke test)")
    args = ap.parse_args()
    print(
        f"bench_spherical: python {platform.python_version()}, {platform.machine()}, "
        f"{time.strftime('%Y-%m-%d %H:%M:%S')}"
    )
    if args.quick:
        part_a(30.0)
        part_b((4, 8), 10.0)
        part_c(60.0)
    else:
        part_a(None)
        part_b((4, 8, 16, 32, 64), 60.0)
        part_c(420.0)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
