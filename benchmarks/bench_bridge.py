"""Bridge throughput and latency: planner output -> the vehicle's receipt, UDP loopback.

``python benchmarks/bench_bridge.py [--seconds 5] [--cases 1x10,10x20,100x20,100x50]``

For each case N vehicles x R Hz, a second process plays N vehicles, one UDP socket each, like
the SITL's endpoints: it answers as an ArduPlane in GUIDED (HEARTBEAT 1 Hz, COMMAND_ACK for
every command, GLOBAL_POSITION_INT + ATTITUDE + VFR_HUD at 10 Hz each, so the bridge's hub also
carries the downlink of a real fleet) and timestamps every SET_ATTITUDE_TARGET on arrival
(the kernel's SO_TIMESTAMPNS receive stamp, CLOCK_REALTIME, the clock the sender reads with
``time.time_ns``), so the stub's own speed does not enter the figure.
The main process runs the real :class:`autopilot_bridge.bridge.Bridge` (prepare, then the
ArduPlane roll profile) and a planner loop that calls ``Bridge.submit`` for all N vehicles every
1/R s.  Latency = receipt time - the start of the ``submit`` call that produced the frame (so
the last vehicle of a batch pays for the N-1 before it).  Drops = frames sent and never
received.  Frames are matched per vehicle by MAVLink sequence number, in order.
"""

from __future__ import annotations

import argparse
import gc
import math
import multiprocessing as mp
import os
import socket
import struct
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from autopilot_bridge.bridge import Bridge, BridgeConfig
from autopilot_bridge.failsafe import FailsafeConfig
from autopilot_bridge.profile import ProfileConfig, Setpoint
from planner.core.airframes import airframe
from planner.core.spec import InitialState, VehicleSpec

ORIGIN = {"lat_deg": 47.0, "lon_deg": 8.0, "alt_m": 500.0}
SAT = 82  # SET_ATTITUDE_TARGET
#: Linux SO_TIMESTAMPNS (= SCM_TIMESTAMPNS): the kernel stamps each datagram on arrival
SO_TIMESTAMPNS = 35


def _vehicles(n: int, ports_q: mp.Queue, stop: mp.Event, out_q: mp.Queue) -> None:
    """N minimal GUIDED ArduPlanes on UDP sockets; logs SET_ATTITUDE_TARGET arrivals."""
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    socks, mavs = [], []
    for i in range(n):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", 0))
        s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        s.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
        s.setblocking(False)
        socks.append(s)
        mavs.append(mavlink.MAVLink(None, srcSystem=i + 1, srcComponent=1))
    ports_q.put([s.getsockname()[1] for s in socks])
    import selectors

    sel = selectors.DefaultSelector()
    for i, s in enumerate(socks):
        sel.register(s, selectors.EVENT_READ, i)
    peers: list[tuple[str, int] | None] = [None] * n
    log: list[list[tuple[int, int]]] = [[] for _ in range(n)]
    parsers = [mavlink.MAVLink(None) for _ in range(n)]
    next_tel = time.monotonic()
    next_hb = time.monotonic()
    boot = time.monotonic()
    while not stop.is_set():
        for key, _ in sel.select(0.005):
            i = key.data
            s = socks[i]
            while True:
                try:
                    data, anc, _flags, addr = s.recvmsg(65535, 256)
                except BlockingIOError:
                    break
                # arrival = the kernel's stamp (CLOCK_REALTIME), not when this stub got to it
                t = time.time_ns()
                for level, kind, blob in anc:
                    if level == socket.SOL_SOCKET and kind == SO_TIMESTAMPNS:
                        sec, nsec = struct.unpack("qq", blob[:16])
                        t = sec * 1_000_000_000 + nsec
                peers[i] = addr
                j = 0
                while j + 10 <= len(data):  # frames: header only, parse later if needed
                    ln = data[j + 1]
                    flen = 12 + ln + (13 if data[j + 2] & 1 else 0)
                    mid = data[j + 7] | (data[j + 8] << 8) | (data[j + 9] << 16)
                    if mid == SAT:
                        log[i].append((data[j + 4], t))
                    elif mid in (75, 76):
                        for m in parsers[i].parse_buffer(data[j : j + flen]) or []:
                            ack = mavs[i].command_ack_encode(m.command, 0, 0, 0, 255, 190)
                            s.sendto(bytes(ack.pack(mavs[i])), addr)
                    j += flen
        now = time.monotonic()
        if now >= next_hb:
            next_hb = now + 1.0
            for i, s in enumerate(socks):
                if peers[i] is not None:
                    hb = mavs[i].heartbeat_encode(1, 3, 129, 15, 4)
                    s.sendto(bytes(hb.pack(mavs[i])), peers[i])
        if now >= next_tel:
            next_tel = now + 0.1
            ms = int((now - boot) * 1000)
            for i, s in enumerate(socks):
                if peers[i] is None:
                    continue
                m = mavs[i]
                buf = b"".join(
                    bytes(x.pack(m))
                    for x in (
                        m.global_position_int_encode(
                            ms, 470000000, 80000000 + 1000 * i, 800000, 300000, 4000, 0, 0, 0
                        ),
                        m.attitude_encode(ms, 0.0, 0.05, 0.0, 0.0, 0.0, 0.0),
                        m.vfr_hud_encode(40.0, 40.0, 0, 60, 300.0, 0.0),
                    )
                )
                s.sendto(buf, peers[i])
    out_q.put(log)


def run_case(n: int, rate_hz: float, seconds: float, freeze_gc: bool = True) -> dict[str, float]:
    ctx = mp.get_context("fork")
    ports_q, out_q = ctx.Queue(), ctx.Queue()
    stop = ctx.Event()
    proc = ctx.Process(target=_vehicles, args=(n, ports_q, stop, out_q), daemon=True)
    proc.start()
    ports = ports_q.get(timeout=30)
    env = airframe("c172p").envelope
    specs = [
        VehicleSpec(
            f"v{i}", i + 1, "c172p", env, InitialState(0, 0, 300, 0, 40), f"udpout:127.0.0.1:{p}"
        )
        for i, p in enumerate(ports)
    ]
    # keep-alive at the 5 Hz floor: the planner itself streams at rate_hz (a keep-alive at the
    # planner's own rate would race it and double the traffic)
    cfg = BridgeConfig(
        profile_config=ProfileConfig(rate_hz=5.0),
        failsafe=FailsafeConfig(planner_timeout_s=5.0, telemetry_timeout_s=5.0),
        freeze_gc=freeze_gc,
    )
    b = Bridge(specs, ORIGIN, cfg).start()
    sent: list[list[tuple[int, int]]] = [[] for _ in range(n)]
    # bound before the taps go in: the hub thread already sends heartbeats through them (a tap
    # reaching for an unbound name killed the hub, and the run never started: no HEARTBEAT)
    tap_time = [0]
    in_batch = [False]
    for i in range(n):  # note the sequence number of every attitude frame the planner sends
        link = b.link(f"v{i}")

        class Tap:
            def __init__(self, idx: int) -> None:
                self.idx = idx
                self.t_submit = 0

            def record(self, frame: bytes, t_unix_s: float | None = None) -> None:
                if t_unix_s is None and in_batch[0] and frame[7] == SAT and frame[8] == 0:
                    sent[self.idx].append((frame[4], tap_time[0]))

        link.recorder = Tap(i)
    send_batch = b._send_batch

    def tagged(batch):  # frames sent inside a planner batch (not hub keep-alives)
        in_batch[0] = True
        try:
            send_batch(batch)
        finally:
            in_batch[0] = False

    b._send_batch = tagged
    try:
        b.prepare(timeout_s=20)
        period = 1.0 / rate_hz
        sps = {f"v{i}": Setpoint(40.0, math.radians(3.0), 300.0) for i in range(n)}
        gc_full = [0]

        def on_gc(phase: str, info: dict[str, int]) -> None:
            if phase == "stop" and info["generation"] == 2:
                gc_full[0] += 1

        gc.callbacks.append(on_gc)
        cpu0 = time.process_time()
        t0 = time.monotonic()
        k = 0
        overrun = 0
        while time.monotonic() - t0 < seconds:
            tap_time[0] = time.time_ns()  # same clock as the kernel's receive stamps
            b.submit(sps)
            k += 1
            lag = t0 + k * period - time.monotonic()
            if lag > 0:
                time.sleep(lag)
            else:
                overrun += 1
        wall = time.monotonic() - t0
        cpu = time.process_time() - cpu0
        gc.callbacks.remove(on_gc)
        time.sleep(0.3)  # let the last frames land
    finally:
        stop.set()
        got = out_q.get(timeout=30)
        proc.join(10)
        b.close(loiter=False)
    lat: list[float] = []
    drops = 0
    total = 0
    for i in range(n):
        rx = got[i]
        j = 0
        for seq, ts in sent[i]:
            total += 1
            # receiver frames before this one that do not match belong to keep-alives
            while j < len(rx) and rx[j][0] != seq:
                j += 1
            if j == len(rx):
                drops += 1
                j = 0 if not rx else j
                continue
            lat.append((rx[j][1] - ts) / 1e6)
            j += 1
    a = np.array(lat) if lat else np.array([math.nan])
    return {
        "n": n,
        "rate": rate_hz,
        "sent": total,
        "dropped": drops,
        "p50_ms": float(np.percentile(a, 50)),
        "p99_ms": float(np.percentile(a, 99)),
        "max_ms": float(np.max(a)),
        "msgs_per_s": total / wall,
        "cpu_pct": 100 * cpu / wall,
        "overruns": overrun,
        "gc_full_passes": gc_full[0],
        "freeze_gc": freeze_gc,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=5.0)
    ap.add_argument("--cases", default="1x10,10x20,50x20,100x20,100x50")
    ap.add_argument(
        "--compare-gc",
        action="store_true",
        help="run every case twice, side by side: without gc.freeze (the bridge before issue 12) "
        "and with it",
    )
    args = ap.parse_args()
    print(
        f"bridge latency, planner submit -> vehicle receipt, UDP loopback, "
        f"{os.cpu_count()} cores, {args.seconds:g} s per case"
    )
    print(
        f"{'N':>4} {'Hz':>4} {'gc':>6} {'sent':>7} {'drop':>5} {'msg/s':>7} {'p50 ms':>7} "
        f"{'p99 ms':>7} {'max ms':>7} {'CPU %':>6} {'late':>5} {'full gc':>7}"
    )
    modes = [False, True] if args.compare_gc else [True]
    for case in args.cases.split(","):
        n, r = case.split("x")
        for freeze in modes:
            gc.unfreeze()  # each case starts from the same collector state
            res = run_case(int(n), float(r), args.seconds, freeze_gc=freeze)
            print(
                f"{res['n']:>4} {res['rate']:>4g} {'freeze' if freeze else 'plain':>6} "
                f"{res['sent']:>7} {res['dropped']:>5} "
                f"{res['msgs_per_s']:>7.0f} {res['p50_ms']:>7.2f} {res['p99_ms']:>7.2f} "
                f"{res['max_ms']:>7.2f} {res['cpu_pct']:>6.0f} {res['overruns']:>5} "
                f"{res['gc_full_passes']:>7}",
                flush=True,
            )


if __name__ == "__main__":
    main()
