"""Faults in the closed loop: ``skyform sim --link-*`` through a lossy, slow, fading relay.

Every case runs the real CLI as a subprocess (SITL fleet, bridge over UDP loopback through one
``sim.relay.UdpRelay`` per vehicle on the simulation clock) and judges what it wrote: flown
compliance in ``report.json``, the failsafe against the gaps in the tlog
(:func:`mission.verify.failsafe.check_failsafe`), the formation RMS.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from mission.linkcheck import check_run_folder

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "examples" / "formation_c172p_4.yaml"
SYSIDS = {1: "a", 2: "b", 3: "c", 4: "d"}


def _sim(out: Path, *args: str, timeout: float = 400) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "mission", "sim", str(EXAMPLE), "--quiet", "--out", str(out), *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
        cwd=ROOT,
    )


def _judge(out: Path) -> tuple[dict[str, Any], dict[str, Any], Any]:
    rep = json.loads((out / "report.json").read_text())
    link = json.loads((out / "link.json").read_text())
    fs = check_run_folder(out, SYSIDS)
    return rep, link, fs


def _violations(rep: dict[str, Any]) -> list[str]:
    out = []
    for v in rep["vehicles"]:
        for name, c in v["compliance"]["checks"].items():
            if not c["ok"]:
                out.append(f"{v['id']} {name} {c['violations'][:2]}")
        if not v["setpoints"]["admissible"]:
            out.append(f"{v['id']} setpoints")
    return out


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--link-loss", "1"], "--link-loss: must be within [0, 1)"),
        (["--link-loss", "nan"], "--link-loss: must be within [0, 1)"),
        (["--link-loss", "-0.1"], "--link-loss: must be within [0, 1)"),
        (["--link-delay-ms", "-5"], "--link-delay-ms: must be a finite number >= 0"),
        (["--link-delay-ms", "inf"], "--link-delay-ms: must be a finite number >= 0"),
        (["--link-jitter-ms", "x"], "--link-jitter-ms: not a number"),
        (["--link-dup", "1.5"], "--link-dup: must be within [0, 1)"),
        (["--link-burst", "0"], "--link-burst: expected LEN_S[/EVERY_S]"),
        (["--link-burst", "2/nan"], "--link-burst: expected LEN_S[/EVERY_S]"),
        (["--link-seed", "x"], "--link-seed"),
    ],
)
def test_bad_link_options_are_one_line_exit_2_and_nothing_is_written(
    args: list[str], needle: str, tmp_path: Path
) -> None:
    out = tmp_path / "out"
    r = _sim(out, *args, timeout=60)
    assert r.returncode == 2, r.stderr
    errors = [ln for ln in r.stderr.splitlines() if "error:" in ln]  # after argparse's usage
    assert len(errors) == 1 and needle in errors[0] and "Traceback" not in r.stderr
    assert not out.exists()


@pytest.mark.sitl
def test_a_slow_link_is_not_a_silent_one(tmp_path: Path) -> None:
    """1.6 s of one-way delay and nothing lost: positions keep arriving every 0.1 s, so no
    failsafe (the lock-step failsafe used to count the delay as silence and loitered all).

    Not judged here: compliance.  With a second or more of delay the GUIDED entry loiter
    turns before the bridge's wings-level override arrives (the 0-500 ms cases are clean)."""
    out = tmp_path / "slow"
    r = _sim(out, "--link-delay-ms", "1600", "--duration", "25", "--speedup", "8")
    assert r.returncode in (0, 1), r.stdout + r.stderr
    rep, link, fs = _judge(out)
    assert link["losses"] == [] and rep["losses"] == [], r.stdout
    assert fs.ok and max(fs.longest_s.values()) < 0.3


@pytest.mark.sitl
def test_fades_loiter_exactly_the_vehicles_whose_link_went_down(tmp_path: Path) -> None:
    """Gilbert-Elliott fades (2.5 s mean every 12 s) over 60 s: the failsafe fires for every
    telemetry gap over 1.5 s, at 1.5 s, and for no other; the loiters are accepted once the
    link is back; nothing violates the envelope."""
    out = tmp_path / "fades"
    r = _sim(
        out,
        "--link-burst",
        "2.5/12",
        "--link-loss",
        "0.05",
        "--link-delay-ms",
        "100",
        "--link-seed",
        "5",
        "--duration",
        "60",
        "--speedup",
        "6",
    )
    rep, link, fs = _judge(out)
    assert r.returncode in (0, 1), r.stdout + r.stderr  # the fades' losses are expected ones
    assert fs.ok, fs.problems
    assert fs.required and fs.fired, "seed 5 must take at least one vehicle out"
    assert set(fs.fired) >= {g.vehicle for g in fs.required}
    assert all(e["loitered"] and e["kind"] == "telemetry" for e in link["losses"])
    assert "link:" in r.stdout and "fade(s)" in r.stdout
    assert all(v["setpoints"]["admissible"] for v in rep["vehicles"])
    # a fade that outlasts the roll override leaves the aircraft to capture its fallback loiter
    # on its own: inside the envelope only if that point moved with it and the loiter turns
    # the way it turns (autopilot_bridge/ardupilot.py)
    assert not _violations(rep), _violations(rep)
    assert r.returncode == 0, r.stdout + r.stderr


@pytest.mark.sitl
@pytest.mark.slow
@pytest.mark.parametrize(
    ("loss", "delay_ms", "rms_max_m"), [("0.2", "250", 8.0), ("0.4", "500", 12.0)]
)
def test_whole_flight_through_a_lossy_slow_link(
    loss: str, delay_ms: str, rms_max_m: float, tmp_path: Path
) -> None:
    """The whole c172p diamond (213 s, the 90 degree turn) at 20 % / 250 ms and 40 % / 500 ms:
    zero flown-compliance violations, the failsafe exactly when the tlog says the link was
    down, the formation RMS bounded."""
    out = tmp_path / "run"
    r = _sim(out, "--link-loss", loss, "--link-delay-ms", delay_ms, timeout=900)
    rep, _link, fs = _judge(out)
    assert _violations(rep) == []
    assert fs.ok, fs.problems
    rms = rep["formation"]["rms_m"] if rep["formation"] else None
    if not fs.fired:
        assert r.returncode == 0, r.stdout + r.stderr
        assert rms is not None and math.isfinite(rms) and rms < rms_max_m
