"""Leader-follower benchmarks (issue 7, item 2), measured side by side in one run.

(a) planning the example ``examples/leader_follower_c172p_5.yaml`` (virtual leader with the
    distributed / centralised engine, then the laws in closed loop with the link cut):
    real-time factor = simulated time / CPU time, and the share of each part;
(b) the per-step closed-loop API (``update_graph`` + ``step``) versus N = 5 ... 200 vehicles on
    a grid at 60 m spacing, 10 Hz, visibility and communication from geometry, the root's link
    cut half way (one reassignment): CPU per step, per vehicle, real-time factor at 10 Hz, and
    side by side the plain reference tracker (:class:`planner.tracking.Tracker`, the same
    projection) on the same vehicles;
(c) the control-graph assignment alone (:func:`assign_control_graph`) and the reassignment
    with a new leader (:func:`reassign`: one assignment per candidate leader) versus N.

CPU is ``time.process_time`` of this process.  Never a test: run on demand,
``python benchmarks/bench_leader_follower.py`` (about a minute) or ``--quick`` (seconds).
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
from planner.core.envelope import admissibility
from planner.core.plan import Track
from planner.engine.registry import plan_mission
from planner.problems.leader_follower.closed_loop import run_closed_loop
from planner.problems.leader_follower.controller import (
    FlightState,
    LeaderFollowerController,
    VirtualLeader,
)
from planner.problems.leader_follower.graphs import (
    assign_control_graph,
    communication_from_geometry,
    reassign,
    visibility_from_geometry,
)
from planner.tracking import Measured, Tracker

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "leader_follower_c172p_5.yaml"


def part_a(repeat: int) -> None:
    """Real-time factor of planning the example, both engines."""
    print(f"(a) planning examples/leader_follower_c172p_5.yaml (best of {repeat})")
    spec = load_mission(EXAMPLE)
    head = f"{'engine':>12} {'steps':>6} {'mission s':>9} {'CPU s':>7} {'VL s':>6} {'loop s':>7}"
    head += f" {'RTF':>7} {'violations':>10}"
    print(head)
    print("-" * len(head))
    for distributed in (True, False):
        best = None
        for _ in range(repeat):
            plan = plan_mission(spec, distributed=distributed)
            st = plan.extras["planning"]
            if best is None or st["cpu_s"] < best[0]["cpu_s"]:
                best = (st, plan)
        assert best is not None
        st, plan = best
        bad = sum(
            int(np.count_nonzero(~admissibility(v.envelope, *_tvw(v.track)).ok))
            for v in plan.vehicles
        )
        total = sum(len(v.track) for v in plan.vehicles)
        print(
            f"{st['mode']:>12} {st['steps']:>6} {st['steps'] * plan.dt_s:>9.1f} "
            f"{st['cpu_s']:>7.3f} {st['cpu_virtual_leader_s']:>6.3f} "
            f"{st['cpu_closed_loop_s']:>7.3f} {st['real_time_factor']:>6.0f}x {bad:>5}/{total}"
        )
    print()


def _tvw(tr: Track) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return tr.t_s, tr.airspeed_mps, tr.turn_rate_rps


def _grid(n: int, spacing: float = 60.0) -> np.ndarray:
    side = math.ceil(math.sqrt(n))
    return np.array(
        [(-(k // side) * spacing, (k % side - 0.5 * (side - 1)) * spacing) for k in range(n)]
    )


def _straight_vl(duration: float, v: float = 40.0) -> VirtualLeader:
    t = np.arange(0.0, duration + 1.0, 1.0)
    z = np.zeros_like(t)
    return VirtualLeader(t, v * t, z, z, np.full_like(t, v), z)


def part_b(sizes: list[int], steps: int) -> None:
    """Per-step closed-loop API versus N, and the reference tracker side by side."""
    dt = 0.1
    print(
        f"(b) closed-loop step (update_graph + step) vs N, 10 Hz, {steps} steps, root cut at half"
    )
    head = (
        f"{'N':>5} {'LF ms/step':>10} {'x N=first':>9} {'us/vehicle':>10} {'RTF@10Hz':>9} "
        f"{'tracker ms/step':>15} {'LF/tracker':>10} {'reassign ms':>11} {'viol':>6}"
    )
    print(head)
    print("-" * len(head))
    env = airframe("c172p").envelope
    first = None
    for n in sizes:
        slots = _grid(n)
        slots = slots - slots.mean(axis=0)
        vl = _straight_vl(steps * dt + 10)
        ctl = LeaderFollowerController(
            [env] * n,
            slots,
            np.full(n, 300.0),
            vl,
            np.ones((n, n), bool),
            np.ones((n, n), bool),
            sensor_range_m=300.0,
            sensor_half_fov_rad=math.radians(110),
            comm_range_m=600.0,
        )
        root = int(np.argmax(slots[:, 0] - 1e-3 * np.abs(slots[:, 1])))
        ctl.set_root(root)
        init = [FlightState(0.0, float(a), float(b), 300.0, 0.0, 40.0) for a, b in slots]
        # cut: run_closed_loop counts the reassignment inside its time
        t0 = time.process_time()
        log = run_closed_loop(ctl, init, dt, steps * dt, [(steps * dt / 2, root)])
        cpu = time.process_time() - t0
        # the reassignment alone (same graphs as at the cut)
        vis = visibility_from_geometry(slots[:, 0], slots[:, 1], np.zeros(n), 300.0, 1.92)
        comm = communication_from_geometry(slots[:, 0], slots[:, 1], 600.0)
        g0 = assign_control_graph(vis, comm, slots, root)
        t1 = time.process_time()
        reassign(vis, comm, slots, {root}, g0)
        t_re = time.process_time() - t1
        bad = sum(
            int(np.count_nonzero(~admissibility(env, log.t[1:], log.v[1:, k], log.w[1:, k]).ok))
            for k in range(n)
        )
        per = cpu / steps
        # side by side: the reference tracker on the same vehicles (one Tracker each)
        tr = Track(
            t_s=np.array([0.0, 1e4]),
            north_m=np.array([0.0, 4e5]),
            east_m=np.zeros(2),
            up_m=np.full(2, 300.0),
            heading_rad=np.zeros(2),
            airspeed_mps=np.full(2, 40.0),
            turn_rate_rps=np.zeros(2),
        )
        trackers = [Tracker(env, tr) for _ in range(n)]
        t2 = time.process_time()
        for s in range(steps):
            t = s * dt
            for k, trk in enumerate(trackers):
                trk.update(Measured(t, 40.0 * t + slots[k, 0], slots[k, 1], 0.0, 0.0, 40.0))
        per_tr = (time.process_time() - t2) / steps
        first = first or per
        print(
            f"{n:>5} {1e3 * per:>10.3f} {per / first:>9.1f} {1e6 * per / n:>10.1f} "
            f"{dt / per:>8.1f}x {1e3 * per_tr:>15.3f} {per / per_tr:>10.2f} "
            f"{1e3 * t_re:>11.2f} {bad:>6}"
        )
    print()


def part_c(sizes: list[int]) -> None:
    """Control-graph assignment and reassignment alone versus N."""
    print("(c) control-graph assignment vs N (grid at 60 m, sensing 300 m +/-110 deg, comm 600 m)")
    head = f"{'N':>5} {'assign ms':>10} {'reassign ms':>12} {'depth':>6} {'SS':>5} {'SB':>5}"
    print(head)
    print("-" * len(head))
    for n in sizes:
        slots = _grid(n)
        vis = visibility_from_geometry(slots[:, 0], slots[:, 1], np.zeros(n), 300.0, 1.92)
        comm = communication_from_geometry(slots[:, 0], slots[:, 1], 600.0)
        root = int(np.argmax(slots[:, 0] - 1e-3 * np.abs(slots[:, 1])))
        t0 = time.process_time()
        g = assign_control_graph(vis, comm, slots, root)
        t_a = time.process_time() - t0
        t1 = time.process_time()
        reassign(vis, comm, slots, {root}, g)
        t_r = time.process_time() - t1
        print(
            f"{n:>5} {1e3 * t_a:>10.2f} {1e3 * t_r:>12.1f} {g.max_depth:>6} "
            f"{g.mode.count('ss'):>5} {g.mode.count('sb'):>5}"
        )
    print()


def main() -> int:
    """Run the parts asked for."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="tiny sizes (smoke test)")
    ap.add_argument("--only", action="append", choices=["a", "b", "c"], help="run one part")
    args = ap.parse_args()
    parts = set(args.only or ["a", "b", "c"])
    print(
        f"{datetime.now(UTC):%Y-%m-%d %H:%M} UTC, {platform.processor() or platform.machine()}, "
        f"Python {platform.python_version()}, numpy {np.__version__}\n"
    )
    if "a" in parts:
        part_a(1 if args.quick else 3)
    if "b" in parts:
        part_b([5, 10] if args.quick else [5, 10, 20, 50, 100, 200], 20 if args.quick else 300)
    if "c" in parts:
        part_c([5, 10] if args.quick else [5, 10, 20, 50, 100, 200])
    return 0


if __name__ == "__main__":
    sys.exit(main())
