"""The failsafe judge (mission.verify.failsafe) on known arrival times, and the run-folder reader
(mission.linkcheck) on a real tlog of pymavlink frames.

The closed-loop cases (``skyform sim --link-*``) are tests/bridge/test_link_faults.py; these pin the
rule of the module docstring: a gap longer than timeout + spread + slack must fire the
failsafe inside its window; a failsafe without such a gap, or of another kind, is a problem.
"""

from __future__ import annotations

import json
import struct
import time
from pathlib import Path

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mission.linkcheck import check_run_folder, position_times
from mission.verify.failsafe import DEFAULT_SLACK_S, check_failsafe

T_GUIDED_S = 5.0
T_END_S = 60.0


def _arrivals(gap_from_s: float | None = None, gap_s: float = 0.0) -> list[float]:
    """Positions every 0.1 s over the guidance, none in [gap_from_s, gap_from_s + gap_s)."""
    t = np.round(np.arange(0.0, T_END_S + 1e-9, 0.1), 3)
    if gap_from_s is not None:
        t = t[(t <= gap_from_s + 1e-9) | (t >= gap_from_s + gap_s - 1e-9)]
    return [float(x) for x in t]


def _loss(vid: str, t_s: float, kind: str = "telemetry") -> dict:
    return {"vehicle": vid, "kind": kind, "t_s": t_s}


def test_a_steady_link_needs_no_failsafe() -> None:
    res = check_failsafe({"a": _arrivals(), "b": _arrivals()}, [], T_GUIDED_S, T_END_S)
    assert res.ok and not res.gaps and not res.required
    assert res.longest_s["a"] == res.longest_s["b"] and 0.09 < res.longest_s["a"] < 0.11


def test_a_long_gap_must_fire_inside_its_window() -> None:
    positions = {"a": _arrivals(20.0, 3.0), "b": _arrivals()}
    fire_lo = 20.0 + 1.5  # last position + timeout (no delay)
    ok = check_failsafe(positions, [_loss("a", fire_lo + 0.05)], T_GUIDED_S, T_END_S)
    assert ok.ok, ok.problems
    assert [(g.vehicle, g.start_s) for g in ok.required] == [("a", 20.0)]
    assert ok.fired == {"a": fire_lo + 0.05}

    missed = check_failsafe(positions, [], T_GUIDED_S, T_END_S)
    assert missed.problems == [
        f"vehicle a: no telemetry from t = 20.00 s for 3.00 s, but no failsafe by "
        f"t = {fire_lo + DEFAULT_SLACK_S:.2f} s"
    ]
    late = check_failsafe(positions, [_loss("a", fire_lo + 1.0)], T_GUIDED_S, T_END_S)
    assert not late.ok and "no failsafe by" in late.problems[0]


def test_a_failsafe_without_a_gap_or_of_another_kind_is_a_problem() -> None:
    positions = {"a": _arrivals(), "b": _arrivals(30.0, 1.0)}  # 1 s: below the 1.5 s timeout
    early = check_failsafe(positions, [_loss("b", 31.0)], T_GUIDED_S, T_END_S)
    assert early.problems == [
        "vehicle b: telemetry failsafe at t = 31.00 s without a gap of more than "
        f"{1.5 - DEFAULT_SLACK_S:.2f} s before it (longest 1.00 s)"
    ]
    other = check_failsafe(positions, [_loss("a", 10.0, "heartbeat")], T_GUIDED_S, T_END_S)
    assert other.problems == ["vehicle a: heartbeat failsafe (a link fault explains none)"]


def test_delay_and_spread_move_the_window() -> None:
    positions = {"a": _arrivals(20.0, 4.0)}
    fire = 20.0 + 0.5 + 1.5 + 0.2  # delay 0.5 s, 0.2 s of the 0.3 s spread
    assert check_failsafe(
        positions, [_loss("a", fire)], T_GUIDED_S, T_END_S, delay_s=0.5, spread_s=0.3
    ).ok
    # without the delay the same event is too late for the window
    assert not check_failsafe(positions, [_loss("a", fire)], T_GUIDED_S, T_END_S).ok


def _tlog(path: Path, arrivals: dict[int, list[float]]) -> None:
    """A tlog of GLOBAL_POSITION_INT frames from each sysid at the given vehicle times."""
    t0 = int(time.time() * 1e6)
    recs = []
    for sysid, times in arrivals.items():
        mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=1)
        for t in times:
            msg = mav.global_position_int_encode(
                round(t * 1e3), 470000000, 80000000, 0, 0, 0, 0, 0, 0
            )
            recs.append((t, struct.pack(">Q", t0 + round(t * 1e6)) + bytes(msg.pack(mav))))
    recs.sort(key=lambda r: r[0])
    path.write_bytes(b"".join(r for _, r in recs))


def test_run_folder_reads_the_log_report_and_link(tmp_path: Path) -> None:
    a = _arrivals(20.0, 3.0)
    b = _arrivals()
    _tlog(tmp_path / "flight.tlog", {1: a, 2: b})
    got = position_times(tmp_path / "flight.tlog", {1: "a", 2: "b"})
    assert set(got) == {"a", "b"}
    np.testing.assert_allclose(got["a"], a, rtol=0, atol=1e-9)  # whole milliseconds
    np.testing.assert_allclose(got["b"], b, rtol=0, atol=1e-9)
    (tmp_path / "report.json").write_text(
        json.dumps({"flight": {"t_guided_s": T_GUIDED_S, "t_end_s": T_END_S}})
    )
    link = {
        "impairment": {"delay_s": 0.0, "jitter_s": 0.0, "reorder": 0.0, "reorder_s": 0.0},
        "losses": [],
    }
    (tmp_path / "link.json").write_text(json.dumps(link))
    res = check_run_folder(tmp_path, {1: "a", 2: "b"})
    assert not res.ok and res.problems[0].startswith("vehicle a: no telemetry from t = 20.00 s")
    link["losses"] = [_loss("a", 21.55)]
    (tmp_path / "link.json").write_text(json.dumps(link))
    assert check_run_folder(tmp_path, {1: "a", 2: "b"}).ok
