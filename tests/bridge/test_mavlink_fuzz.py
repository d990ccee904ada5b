"""MAVLink fuzz suite (issue 12): seeded, bounded batches of hostile datagrams against the SITL
endpoint and the bridge's telemetry path; after every batch the target must be healthy.

Generator and targets: tests/_mavfuzz.py. SITL: a lock-step one-vehicle fleet (ArduPlane in
GUIDED, and PX4) and the real ``skyform sitl`` as a subprocess; health = it still heartbeats,
ACKs GET_HOME_POSITION, its flown state is finite and no message handler raised. Bridge: a
MavLink + Hub + TelemetryTracker fed by a socket playing the vehicle; health = no unexplained
NaN in the tracker's state, a valid telemetry set is then reported exactly, a command still
round-trips, the hub thread is alive. The default counts keep this file well under a minute on
two cores; the ``slow`` variants throw ten times more (``benchmarks/bench_fuzz.py`` millions).
"""

from __future__ import annotations

import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests._mavfuzz import (
    BRIDGE_MESSAGES,
    GCS_SYSID,
    SITL_MESSAGES,
    BridgeTarget,
    Fuzzer,
    SitlTarget,
    reset_parser,
)

from pymavlink.dialects.v20 import ardupilotmega as mavlink  # isort: skip
from _ports import free_udp_ports

M = mavlink
ROOT = Path(__file__).resolve().parents[2]


def _fuzz_sitl(personality: str, seed: int, batches: int, per_batch: int) -> SitlTarget:
    t = SitlTarget(personality)
    fz = Fuzzer(seed)
    try:
        for b in range(batches):
            for k in range(per_batch):
                t.send(fz.datagram(SITL_MESSAGES))
                if k % 10 == 9:
                    t.step(0.025)  # the endpoint reads its socket every service period
            t.step(0.1)
            h = t.health()
            assert h.ok, f"seed {seed} batch {b}: {h.problems}"
        ep = t.sv.endpoint
        # the batches did reach the code: garbage was counted, messages were handled
        assert ep.bad_count > 0 and ep.rx_count > batches * per_batch // 2
        assert sum(fz.counts[n] for n in SITL_MESSAGES) > batches * per_batch // 2
        return t
    except BaseException:
        t.close()
        raise


@pytest.mark.sitl
@pytest.mark.parametrize("seed", [1, 2])
def test_fuzzed_arduplane_sitl_stays_healthy(seed):
    t = _fuzz_sitl("ardupilot", seed, batches=8, per_batch=150)
    try:
        assert t.sv.endpoint.invalid_count + t.sv.personality.invalid > 0  # NaNs were refused
    finally:
        t.close()


@pytest.mark.sitl
def test_fuzzed_px4_sitl_stays_healthy():
    _fuzz_sitl("px4", 3, batches=6, per_batch=150).close()


@pytest.mark.sitl
@pytest.mark.slow
@pytest.mark.parametrize("seed", [11, 12, 13])
def test_fuzzed_sitl_stays_healthy_long(seed):
    _fuzz_sitl("ardupilot", seed, batches=40, per_batch=300).close()


def _fuzz_bridge(kind: str, seed: int, batches: int, per_batch: int) -> None:
    t = BridgeTarget(kind)
    fz = Fuzzer(seed, sysid=GCS_SYSID, src_system=7)  # the vehicle's frames, aimed at us
    try:
        for b in range(batches):
            for k in range(per_batch):
                t.send(fz.datagram(BRIDGE_MESSAGES))
                if k % 50 == 49:
                    time.sleep(0.002)  # let the hub keep up (the socket buffer is 1 MB)
            h = t.health()
            assert h.ok, f"seed {seed} batch {b}: {h.problems}"
        st = t.link.stats
        assert st.bad > 0 and st.invalid > 0 and st.received > batches * per_batch // 4
        assert t.tracker.rejected == 0  # the link dropped every bad one before the tracker
    finally:
        t.close()


@pytest.mark.parametrize("kind,seed", [("udpout", 4), ("udpin", 5)])
def test_fuzzed_bridge_telemetry_path_stays_healthy(kind, seed):
    _fuzz_bridge(kind, seed, batches=6, per_batch=300)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [14, 15])
def test_fuzzed_bridge_telemetry_path_stays_healthy_long(seed):
    _fuzz_bridge("udpout", seed, batches=30, per_batch=1000)


def _recv_all(s: socket.socket, seconds: float) -> list:
    p = M.MAVLink(None)
    out = []
    t_end = time.monotonic() + seconds
    while time.monotonic() < t_end:
        try:
            data = s.recv(65536)
        except TimeoutError:
            continue
        reset_parser(p)
        out += [m for m in p.parse_buffer(data) or [] if m.get_type() != "BAD_DATA"]
    return out


@pytest.mark.sitl
def test_fuzzed_skyform_sitl_process_survives_and_exits_0(tmp_path):
    """The real CLI: two vehicles, one of them fuzzed; no worker dies, both still answer."""
    ports = free_udp_ports(4)
    text = (ROOT / "examples" / "formation_c172p_4.yaml").read_text()
    for i, p in enumerate(ports):
        text = text.replace(f"udpout:127.0.0.1:1456{i + 1}", f"udpout:127.0.0.1:{p}")
    path = tmp_path / "m.yaml"
    path.write_text(text)
    proc = subprocess.Popen(
        [sys.executable, "-m", "mission", "sitl", str(path), "--speedup", "4"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    s.settimeout(0.2)
    try:
        for _ in range(5):
            assert proc.stdout.readline(), proc.stderr.read()
        mav = M.MAVLink(None, srcSystem=GCS_SYSID, srcComponent=190)
        fz = Fuzzer(6, sysid=1)
        for port in (ports[0], ports[2]):  # a and c: one per worker
            for k in range(1500):
                s.sendto(fz.datagram(SITL_MESSAGES), ("127.0.0.1", port))
                if k % 100 == 99:
                    time.sleep(0.01)
            fz.sysid = 3
        for vid, port in ((1, ports[0]), (3, ports[2])):
            s.sendto(mav.heartbeat_encode(6, 8, 0, 0, 0).pack(mav), ("127.0.0.1", port))
            cmd = mav.command_long_encode(
                vid, 1, M.MAV_CMD_GET_HOME_POSITION, 0, 0, 0, 0, 0, 0, 0, 0
            )
            s.sendto(cmd.pack(mav), ("127.0.0.1", port))
            got = _recv_all(s, 1.5)
            assert any(m.get_type() == "HEARTBEAT" and m.get_srcSystem() == vid for m in got)
            assert any(
                m.get_type() == "COMMAND_ACK"
                and m.command == M.MAV_CMD_GET_HOME_POSITION
                and m.result == 0
                for m in got
            )
        assert proc.poll() is None
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=30)
    finally:
        s.close()
        proc.kill() if proc.poll() is None else None
    assert proc.returncode == 0, err
    assert "stopped:" not in err and "Traceback" not in err
    assert "vehicle a: mode" in out and "vehicle c: mode" in out


@pytest.mark.sitl
def test_bench_fuzz_runs_with_a_small_count():
    r = subprocess.run(
        [sys.executable, "benchmarks/bench_fuzz.py", "--bytes", "20000", "--messages", "1500"],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
    )
    assert r.returncode == 0, r.stdout + r.stderr
    out = r.stdout
    for target in ("sitl (ArduPlane)", "bridge telemetry"):
        assert f"target {target}" in out
    assert out.count("crashes: 0\n") == 2 and out.count("health checks failed: 0 of") == 2
    assert "COMMAND_LONG" in out and "GLOBAL_POSITION_INT" in out
    assert "Traceback" not in r.stderr
