"""SITL speed: bare JSBSim vs vehicles with inner loop and MAVLink endpoints, 1/4/16 aircraft.

Run: ``python benchmarks/bench_sim.py [--sim-s 60] [--repeat 3]``. Everything is measured in
this one run and printed side by side: steps per second (JSBSim steps of all aircraft per
second), real-time factor (simulated seconds per second, all aircraft advancing together) and
the overhead ratio SITL / bare. Single-process rows use this process's CPU time, so other load
on the machine does not skew them; the 16-aircraft multi-process rows (``sim.fleet.run_sitl``
vs a process pool of bare loops) use wall time. Bare and SITL runs are interleaved and the best
of ``--repeat`` counts. SITL vehicles fly in GUIDED (loiter guidance) and stream their default
telemetry (about 36 messages per simulated second each) to a UDP sink, so MAVLink encoding and
sending are included. Memory: RSS of the first and of each further vehicle, in a fresh process.
Goals (issue 4): overhead <= 2x, 16 aircraft >= 10x real time on 2 cores.
"""

from __future__ import annotations

import argparse
import math
import multiprocessing as mp
import os
import socket
import time

from planner.core.airframes import AIRFRAMES
from planner.core.frames import LocalFrame
from planner.core.spec import InitialState, MissionSpec, VehicleSpec, WindSpec
from sim.fleet import Fleet, run_sitl
from sim.vehicle import JsbsimVehicle

ORIGIN = {"lat_deg": 47.0, "lon_deg": 8.0, "alt_m": 500.0}
DT = 1 / 120


def rss_mb() -> float:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return math.nan


def mission(n: int, sink_port: int) -> MissionSpec:
    env = AIRFRAMES["c172p"].envelope
    vs = tuple(
        VehicleSpec(
            f"v{i}",
            i + 1,
            "c172p",
            env,
            InitialState(-60.0 * i, 0, 300, 0, 40),
            f"udpin:127.0.0.1:{sink_port}",
        )
        for i in range(n)
    )
    return MissionSpec("bench", ORIGIN, vs, WindSpec(0.0, 3.0), {})


def bare(n: int, sim_s: float, clock: object = time.process_time) -> float:
    """Seconds (CPU of this process by default) to advance n trimmed c172p by sim_s with plain
    fdm.run()."""
    org = LocalFrame(**ORIGIN)
    vs = [
        JsbsimVehicle("c172p", InitialState(-60.0 * i, 0, 300, 0, 40), org, WindSpec(0, 3))
        for i in range(n)
    ]
    runs = [v.fdm.run for v in vs]  # type: ignore[attr-defined]
    steps = int(sim_s / DT)
    t = clock()  # type: ignore[operator]
    for _ in range(steps // 3):
        for r in runs:
            r()
            r()
            r()
    return clock() - t  # type: ignore[operator]


def _bare_worker(args: tuple[int, float]) -> float:
    return bare(*args, clock=time.perf_counter)


def full(n: int, sim_s: float, sink_port: int) -> tuple[float, float]:
    """(CPU seconds, RSS MB per vehicle) for n vehicles with inner loop and endpoints."""
    m0 = rss_mb()
    fleet = Fleet(mission(n, sink_port), initial_mode="GUIDED")  # loitering in GUIDED
    m1 = rss_mb()
    t = time.process_time()
    fleet.run(speedup=math.inf, duration_s=sim_s)
    wall = time.process_time() - t
    tx = sum(sv.endpoint.tx_count for sv in fleet.vehicles)
    assert tx > 30 * sim_s * n * 0.8, f"telemetry not flowing ({tx})"
    fleet.close()
    return wall, (m1 - m0) / n


def _memory_worker(sink_port: int) -> tuple[float, float]:
    """In a fresh process: RSS of the first vehicle, and per vehicle for 16 more (MB)."""
    m0 = rss_mb()
    first = Fleet(mission(1, sink_port))
    m1 = rss_mb()
    more = Fleet(mission(16, sink_port))
    m2 = rss_mb()
    first.close()
    more.close()
    return m1 - m0, (m2 - m1) / 16


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sim-s", type=float, default=60.0, help="simulated seconds per case")
    ap.add_argument("--repeat", type=int, default=3, help="interleaved repeats; the best counts")
    args = ap.parse_args()
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(("127.0.0.1", 0))
    port = sink.getsockname()[1]
    cores = os.cpu_count() or 1
    sim_s = args.sim_s
    load = os.getloadavg()[0]
    print(
        f"SITL benchmark: c172p, dt 1/120 s, {sim_s:g} s simulated per case, {cores} cores, "
        f"load average {load:.1f} at start"
    )
    print("1-process rows: CPU time of this process (robust to other load);")
    print("multi-process rows: wall time (slowed by any other load on the machine)")
    print(f"{'case':34s} {'steps/s':>10s} {'x real time':>12s} {'full/bare':>10s}")
    for n in (1, 4, 16):
        # interleave bare and full runs and keep each one's best: other load on the machine
        # then inflates both alike instead of skewing the ratio
        wb, wf = math.inf, math.inf
        for _ in range(max(1, args.repeat)):
            wb = min(wb, bare(n, sim_s))
            wf = min(wf, full(n, sim_s, port)[0])
        steps = n * sim_s / DT
        print(f"{n:2d} aircraft, 1 process, bare JSBSim   {steps / wb:10.0f} {sim_s / wb:12.1f}")
        print(
            f"{n:2d} aircraft, 1 process, SITL         {steps / wf:10.0f} {sim_s / wf:12.1f}"
            f" {wf / wb:10.2f}"
        )
    with mp.get_context("spawn").Pool(1) as pool:
        m_first, m_each = pool.apply(_memory_worker, (port,))
    print(
        f"memory: first vehicle {m_first:.1f} MB (JSBSim + pymavlink), {m_each:.2f} MB per extra"
        " vehicle (fresh process)"
    )
    n = 16
    procs = min(cores, n)
    per = [n // procs + (1 if i < n % procs else 0) for i in range(procs)]
    ctx = mp.get_context("fork")
    spec = mission(n, port)
    wb, wf = math.inf, math.inf
    for _ in range(max(1, args.repeat)):
        with ctx.Pool(procs) as pool:  # slowest worker's loop
            wb = min(wb, max(pool.map(_bare_worker, [(k, sim_s) for k in per])))
        started: list[float] = []
        run_sitl(
            spec,
            initial_mode="GUIDED",
            speedup=math.inf,
            duration_s=sim_s,
            processes=procs,
            on_ready=lambda _a, st=started: st.append(time.perf_counter()),
        )
        wf = min(wf, time.perf_counter() - started[0])  # all vehicles built -> all stopped
    steps = n * sim_s / DT
    print(f"16 aircraft, {procs} processes, bare JSBSim {steps / wb:10.0f} {sim_s / wb:12.1f}")
    print(
        f"16 aircraft, {procs} processes, SITL       {steps / wf:10.0f} {sim_s / wf:12.1f}"
        f" {wf / wb:10.2f}"
    )
    print("goal: full/bare <= 2.0, 16 aircraft SITL >= 10x real time")
    sink.close()


if __name__ == "__main__":
    main()
