"""Closed loop against the real ArduPlane beside our SITL, on the same mission (issue 11 item 5).

Run: ``python benchmarks/bench_real_arduplane.py [--repeat 1] [--loss 0.0] [--json FILE]``
(needs the real SITL: ``../shared/ardupilot/arduplane`` or ``$SKYFORM_ARDUPLANE``).

The mission is ``examples/formation_ardupilot_plane_3.yaml``'s geometry (three
``ardupilot_plane`` in a 40 m vee, climbing 40 m on the first leg, then turning 90 degrees),
placed where the real aircraft are after their take-off.  In the same run, side by side:

* ``real ArduPlane``: three real ``arduplane`` processes (ArduPilot's own ``plane`` physics,
  TECS, L1) flown by ``skyform fly --confirm`` in real time over UDP loopback
  (tests/_real_ardupilot.py: take-off, herding into the slots, hand-over);
* ``skyform SITL``: ``skyform sim`` on the very same mission file: our JSBSim model of that
  aircraft (sim/aircraft/ardupilot_plane) with our ArduPlane personality, in lock step as fast
  as it goes.

Figures: pairwise-distance RMS of the formation against the plan (whole flight and after 30
s), the trackers' cross- and along-track RMS (measured minus reference, mean over vehicles),
the largest altitude error once the plan is level, and CPU seconds per simulated second of
flight for everything that flew it (real: the three autopilot processes plus ``skyform fly``;
ours: the ``skyform sim`` process, which is simulator, MAVLink endpoints, bridge and trackers
in one).  The real autopilot runs in real time, so its wall time per simulated second is 1.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from _real_ardupilot import fly_formation  # noqa: E402

from sim.arduplane import MISSING_REASON, find_arduplane  # noqa: E402

EXAMPLE = ROOT / "examples" / "formation_ardupilot_plane_3.yaml"


def example_geometry() -> dict[str, Any]:
    """Slots, waypoints relative to the lead's start, cruise and start height of the example."""
    m = yaml.safe_load(EXAMPLE.read_text())
    lead = m["vehicles"][0]["initial"]
    task = m["mission"]
    wps = []
    for w in task["waypoints"]:
        d = {"north_m": w["north_m"] - lead["north_m"], "east_m": w["east_m"] - lead["east_m"]}
        if "up_m" in w:
            d["up_m"] = w["up_m"]
        wps.append(d)
    slots = {k: (o["forward_m"], o["right_m"]) for k, o in task["offsets"].items()}
    return {
        "slots": slots,
        "waypoints": wps,
        "cruise_mps": float(task["cruise_mps"]),
        "start_up_m": float(lead["up_m"]),
    }


def _mean(xs: list[float | None]) -> float:
    v = [x for x in xs if x is not None and math.isfinite(x)]
    return sum(v) / len(v) if v else math.nan


def real_run(tmp: Path, geo: dict[str, Any], loss: float) -> dict[str, float]:
    """Fly the real autopilots; the figures from fly's report."""
    f = fly_formation(
        tmp,
        slots=geo["slots"],
        waypoints=geo["waypoints"],
        airframe="ardupilot_plane",
        cruise_mps=geo["cruise_mps"],
        start_up_m=geo["start_up_m"],
        link="udp",
        loss=loss,
    )
    rep = f.report
    if rep is None or f.returncode != 0:
        raise RuntimeError(f"real flight failed (exit {f.returncode}): {f.stdout}{f.stderr}")
    plan_s = float(rep["formation"]["t_end_s"])
    sp = rep["setpoints"]
    return {
        "mission": str(f.mission),
        "plan_s": plan_s,
        "formation_rms_m": rep["formation"]["rms_m"],
        "formation_rms_after_30s_m": rep["formation"]["rms_after_30s_m"],
        "spacing_m": rep["formation"]["spacing_m"],
        "cross_rms_m": _mean([v["cross_rms_m"] for v in sp.values()]),
        "along_rms_m": _mean([v["along_rms_m"] for v in sp.values()]),
        "alt_level_max_m": max(a["level_max_abs_m"] for a in rep["altitude"].values()),
        "compliant": bool(rep["compliant"]),
        "cpu_per_sim_s": (f.cpu_s + f.autopilot_cpu_s) / plan_s,
        "cpu_autopilots_per_sim_s": f.autopilot_cpu_s / plan_s,
        "cpu_fly_per_sim_s": f.cpu_s / plan_s,
        "wall_per_sim_s": f.wall_s / plan_s,
    }


def ours_run(tmp: Path, mission: str) -> dict[str, float]:
    """``skyform sim`` on the same mission file; the figures from its report."""
    import resource

    def cpu() -> float:
        ru = resource.getrusage(resource.RUSAGE_CHILDREN)
        return ru.ru_utime + ru.ru_stime

    out = tmp / "ours"
    c0, t0 = cpu(), time.monotonic()
    r = subprocess.run(
        [sys.executable, "-m", "mission", "sim", mission, "--out", str(out)],
        capture_output=True,
        text=True,
        check=False,
    )
    wall, used = time.monotonic() - t0, cpu() - c0
    if r.returncode != 0:
        raise RuntimeError(f"skyform sim failed (exit {r.returncode}): {r.stdout}{r.stderr}")
    rep = json.loads((out / "report.json").read_text())
    plan_s = float(rep["flight"]["plan_end_s"])
    alt = []
    for v in rep["vehicles"]:
        alt.append(v["tracking"]["altitude_error_max_m"])
    return {
        "plan_s": plan_s,
        "formation_rms_m": rep["formation"]["rms_m"],
        "formation_rms_after_30s_m": rep["formation"]["settled_rms_m"],
        "cross_rms_m": _mean([v["tracking"]["cross_rms_m"] for v in rep["vehicles"]]),
        "along_rms_m": _mean([v["tracking"]["along_rms_m"] for v in rep["vehicles"]]),
        "alt_max_m": max(alt),
        "compliant": bool(rep["compliant"]),
        "cpu_per_sim_s": used / plan_s,
        "wall_per_sim_s": wall / plan_s,
    }


def main(argv: list[str] | None = None) -> int:
    """Run the comparison and print the table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=1, help="flights of each (default 1)")
    ap.add_argument("--loss", type=float, default=0.0, help="datagram loss on the real links")
    ap.add_argument("--json", metavar="FILE", help="also write the figures as JSON")
    args = ap.parse_args(argv)
    if find_arduplane() is None:
        print(f"skipped: {MISSING_REASON}")
        return 0
    geo = example_geometry()
    rows: list[tuple[dict[str, float], dict[str, float]]] = []
    for k in range(args.repeat):
        with tempfile.TemporaryDirectory(prefix="bench-real-") as d:
            tmp = Path(d)
            real = real_run(tmp, geo, args.loss)
            ours = ours_run(tmp, real["mission"])
            rows.append((real, ours))
            print(f"run {k + 1}: real {real['plan_s']:.0f} s of plan, ours {ours['plan_s']:.0f} s")
    spacing = rows[0][0]["spacing_m"]
    print(f"\nmission: {EXAMPLE.name} geometry, spacing {spacing:.0f} m, loss {args.loss:g}")
    print(f"{'figure':<38}{'real ArduPlane':>16}{'skyform SITL':>16}{'real/ours':>11}")
    keys = [
        ("formation RMS, m", "formation_rms_m", "formation_rms_m"),
        ("formation RMS after 30 s, m", "formation_rms_after_30s_m", "formation_rms_after_30s_m"),
        ("cross-track RMS (tracker), m", "cross_rms_m", "cross_rms_m"),
        ("along-track RMS (tracker), m", "along_rms_m", "along_rms_m"),
        ("CPU s per simulated s", "cpu_per_sim_s", "cpu_per_sim_s"),
        ("wall s per simulated s", "wall_per_sim_s", "wall_per_sim_s"),
    ]
    for label, kr, ko in keys:
        for i, (real, ours) in enumerate(rows):
            a, b = real[kr], ours[ko]
            ratio = a / b if b else math.nan
            tag = label if i == 0 else ""
            print(f"{tag:<38}{a:>16.3f}{b:>16.3f}{ratio:>11.2f}")
    for real, ours in rows:
        print(
            f"real: altitude error once level <= {real['alt_level_max_m']:.2f} m; CPU split "
            f"autopilots {real['cpu_autopilots_per_sim_s']:.3f} + fly "
            f"{real['cpu_fly_per_sim_s']:.3f} s/s; compliant {real['compliant']}; ours: "
            f"altitude error <= {ours['alt_max_m']:.2f} m (whole flight); compliant "
            f"{ours['compliant']}"
        )
    if args.json:
        Path(args.json).write_text(json.dumps([{"real": r, "ours": o} for r, o in rows], indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
