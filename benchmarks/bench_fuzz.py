"""MAVLink fuzzing at volume: random bytes and field-fuzzed messages against both targets.

``python benchmarks/bench_fuzz.py [--bytes 1000000] [--messages 100000] [--seed 1]``

Targets (the classes of ``tests/_mavfuzz.py``, the same the fuzz tests use):

* ``sitl (ArduPlane)``: a one-vehicle SITL fleet (ArduPlane, started in GUIDED) stepped in lock
  step, fed over UDP on 127.0.0.1;
* ``bridge telemetry``: the bridge's MavLink + Hub + TelemetryTracker, fed by a UDP socket
  playing the vehicle.

Each target gets ``--bytes`` of random datagrams (junk with MAVLink start bytes sprinkled in,
and corrupted frames: truncated, bit flips, wrong length, wrong CRC, junk before, cut-short
frames), then ``--messages`` field-fuzzed messages of every type it handles (NaN, inf,
extremes, random values by pymavlink field type; several frames per datagram). A health check
(tests/_mavfuzz.py ``health``) runs every 5 % of the way and at the end. Printed per target:
bytes and datagrams sent, messages by type, COMMAND_ACK results (SITL), what the target
counted (garbage, refused, parsed), health checks failed, crashes (exceptions that escaped a
step or a handler, a dead hub thread), and the duration.
"""

from __future__ import annotations

import argparse
import logging
import sys
import time
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tests._mavfuzz import (  # noqa: E402
    BRIDGE_MESSAGES,
    GCS_SYSID,
    SITL_MESSAGES,
    BridgeTarget,
    Fuzzer,
    SitlTarget,
)

RESULT_NAMES = {
    0: "ACCEPTED",
    1: "TEMPORARILY_REJECTED",
    2: "DENIED",
    3: "UNSUPPORTED",
    4: "FAILED",
    5: "IN_PROGRESS",
}


class _Count(logging.Handler):
    """Counts ERROR records (the bridge logs a handler's or ticker's exception there)."""

    def __init__(self) -> None:
        super().__init__(logging.ERROR)
        self.n = 0

    def emit(self, record: logging.LogRecord) -> None:
        self.n += 1


def _random_bytes(fz: Fuzzer, total: int) -> list[bytes]:
    """Datagrams of junk and corrupted frames totalling ``total`` bytes."""
    out, n = [], 0
    names = SITL_MESSAGES + BRIDGE_MESSAGES
    while n < total:
        if fz.rng.random() < 0.6:
            d = fz.junk(int(fz.rng.integers(1, 1200)))
        else:
            d = fz.corrupt(fz.frame(fz.message(names[fz.rng.integers(len(names))])))
        out.append(d)
        n += len(d)
    return out


def _messages(fz: Fuzzer, names: tuple[str, ...], count: int) -> list[bytes]:
    """``count`` field-fuzzed frames, 1-4 per datagram."""
    out, n = [], 0
    while n < count:
        k = min(count - n, int(fz.rng.integers(1, 5)))
        out.append(
            b"".join(fz.frame(fz.message(names[fz.rng.integers(len(names))])) for _ in range(k))
        )
        n += k
    return out


def _report(name: str, stats: dict[str, object]) -> None:
    print(f"target {name}")
    for k, v in stats.items():
        if isinstance(v, Counter):
            print(f"  {k}:")
            for key, c in sorted(v.items(), key=lambda kv: -kv[1]):
                print(f"    {key:32s} {c:8d}")
        else:
            print(f"  {k}: {v}")


def run_sitl(n_bytes: int, n_messages: int, seed: int) -> dict[str, object]:
    """Fuzz the SITL target; its counters."""
    t0 = time.perf_counter()
    fz = Fuzzer(seed)
    raw = _random_bytes(fz, n_bytes)
    msg_counts_before = Counter(fz.counts)
    msgs = _messages(fz, SITL_MESSAGES, n_messages)
    t = SitlTarget()
    crashes = failed = checks = 0
    acks: Counter[str] = Counter()
    plan = raw + msgs
    every = max(1, len(plan) // 20)
    try:
        for i, d in enumerate(plan):
            t.send(d)
            if i % 20 == 19:
                try:
                    t.step(0.025)
                except Exception as e:  # an exception escaping the vehicle: a crash
                    crashes += 1
                    print(f"  crash: {type(e).__name__}: {e}")
                    t.close()
                    t = SitlTarget()
                t.receive()
            if i % every == every - 1 or i == len(plan) - 1:
                h = t.health()
                checks += 1
                failed += not h.ok
                for r, c in h.acks.items():
                    acks[RESULT_NAMES.get(r, str(r))] += c
                if not h.ok:
                    print(f"  health check failed: {h.problems}")
        ep = t.sv.endpoint
        crashes += ep.error_count
        counts = Counter({k: v for k, v in (fz.counts - msg_counts_before).items()})
        return {
            "bytes sent (with health checks)": f"{t.bytes_sent} in {t.datagrams_sent} datagrams "
            f"({sum(map(len, raw))} random / corrupted, {sum(map(len, msgs))} of messages)",
            "field-fuzzed messages": sum(counts[n] for n in SITL_MESSAGES),
            "messages by type": Counter({n: counts[n] for n in SITL_MESSAGES}),
            "COMMAND_ACK results": acks,
            "endpoint counted": f"parsed {ep.rx_count}, garbage {ep.bad_count}, "
            f"refused {ep.invalid_count + t.sv.personality.invalid}",
            "simulated s": f"{t.fleet.time_s:.1f}",
            "health checks failed": f"{failed} of {checks}",
            "crashes": crashes,
            "duration s": f"{time.perf_counter() - t0:.1f}",
        }
    finally:
        t.close()


def run_bridge(n_bytes: int, n_messages: int, seed: int) -> dict[str, object]:
    """Fuzz the bridge's telemetry path; its counters."""
    t0 = time.perf_counter()
    errors = _Count()
    logging.getLogger("autopilot_bridge").addHandler(errors)
    fz = Fuzzer(seed + 1000, sysid=GCS_SYSID, src_system=7)
    raw = _random_bytes(fz, n_bytes)
    before = Counter(fz.counts)
    msgs = _messages(fz, BRIDGE_MESSAGES, n_messages)
    t = BridgeTarget()
    failed = checks = 0
    plan = raw + msgs
    every = max(1, len(plan) // 20)
    try:
        for i, d in enumerate(plan):
            t.send(d)
            if i % 200 == 199:
                t.settle(0.5)  # keep within the socket buffer: every datagram is read
            if i % every == every - 1 or i == len(plan) - 1:
                h = t.health()
                checks += 1
                failed += not h.ok
                if not h.ok:
                    print(f"  health check failed: {h.problems}")
        st = t.link.stats
        counts = fz.counts - before
        crashes = errors.n + (t.hub.error is not None)
        return {
            "bytes sent (with health checks)": f"{t.bytes_sent} in {t.datagrams_sent} datagrams "
            f"({sum(map(len, raw))} random / corrupted, {sum(map(len, msgs))} of messages)",
            "field-fuzzed messages": sum(counts[n] for n in BRIDGE_MESSAGES),
            "messages by type": Counter({n: counts[n] for n in BRIDGE_MESSAGES}),
            "link counted": f"parsed {st.received}, garbage {st.bad}, refused {st.invalid}",
            "tracker rejected": t.tracker.rejected,
            "health checks failed": f"{failed} of {checks}",
            "crashes": crashes,
            "duration s": f"{time.perf_counter() - t0:.1f}",
        }
    finally:
        t.close()
        logging.getLogger("autopilot_bridge").removeHandler(errors)


def main(argv: list[str] | None = None) -> int:
    """Run both targets and print their counts; exit 1 on a crash or a failed health check."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bytes", type=int, default=1_000_000, help="random bytes per target")
    ap.add_argument("--messages", type=int, default=100_000, help="fuzzed messages per target")
    ap.add_argument("--seed", type=int, default=1)
    a = ap.parse_args(argv)
    bad = 0
    for name, fn in (("sitl (ArduPlane)", run_sitl), ("bridge telemetry", run_bridge)):
        stats = fn(a.bytes, a.messages, a.seed)
        _report(name, stats)
        bad += int(stats["crashes"]) + int(str(stats["health checks failed"]).split()[0])  # type: ignore[arg-type]
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main())
