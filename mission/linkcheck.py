"""A ``skyform sim --link-*`` output folder's failsafe, judged from what the run wrote.

Reads the positions the bridge received (``flight.tlog``, through the bridge's tlog reader), the
failsafe events and guidance times (``report.json``) and the link's impairment (``link.json``),
and hands them to the judge, :func:`mission.verify.failsafe.check_failsafe` (the rule is in its
module docstring).
"""

from __future__ import annotations

import json
from pathlib import Path

from autopilot_bridge.tlog import read_tlog
from mission.verify.failsafe import FailsafeCheck, check_failsafe


def position_times(tlog: str | Path, sysids: dict[int, str]) -> dict[str, list[float]]:
    """Vehicle id -> ``time_boot_ms`` (s) of every position the log received from it, in
    arrival order.

    Args:
        tlog: the flight log.
        sysids: MAVLink system id -> vehicle id.
    """
    out: dict[str, list[float]] = {vid: [] for vid in sysids.values()}
    for rec in read_tlog(tlog):
        m = rec.msg
        if m.get_type() != "GLOBAL_POSITION_INT" or m.get_srcComponent() != 1:
            continue
        vid = sysids.get(m.get_srcSystem())
        if vid is not None:
            out[vid].append(m.time_boot_ms * 1e-3)
    return out


def check_run_folder(out: str | Path, sysids: dict[int, str]) -> FailsafeCheck:
    """:func:`check_failsafe` for a ``skyform sim --link-*`` output folder: its ``flight.tlog``,
    the losses and guidance times of ``report.json`` and the impairment of ``link.json``.

    Args:
        out: the output folder.
        sysids: MAVLink system id -> vehicle id.
    """
    out = Path(out)
    rep = json.loads((out / "report.json").read_text())
    link = json.loads((out / "link.json").read_text())
    imp = link["impairment"]
    spread = imp["jitter_s"] + (imp["reorder_s"] if imp["reorder"] > 0 else 0.0)
    return check_failsafe(
        position_times(out / "flight.tlog", sysids),
        link["losses"],
        rep["flight"]["t_guided_s"],
        rep["flight"]["t_end_s"],
        delay_s=imp["delay_s"],
        spread_s=spread,
    )
