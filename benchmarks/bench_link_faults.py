"""Faults in the closed loop: the c172p formation flown through lossy, slow, fading links.

Runs ``skyform sim`` (the real CLI, a subprocess per case) on the c172p formation examples over
a grid of link impairments (``--link-loss`` x ``--link-delay-ms``, plus Gilbert-Elliott fades)
and judges every case from what it wrote: flown-compliance violations (report.json), whether
the failsafe loitered exactly the vehicles whose telemetry stopped for more than 1.5 s
(:func:`mission.linkcheck.check_run_folder` on the tlog), the vehicles lost, the formation RMS
(pairwise-distance error of the vehicles still in formation).  Cases fan out over a
``dask.distributed.LocalCluster`` (one process per worker) when Dask is installed
(``pip install -e '.[bench]'``), else run one after another.

    python benchmarks/bench_link_faults.py                 # the grid (~20 min on 2 cores)
    python benchmarks/bench_link_faults.py --quick         # one short case (smoke test)
    python benchmarks/bench_link_faults.py --json out.json # also write the rows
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

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

EXAMPLES = ("formation_c172p_4",)
LOSSES = (0.0, 0.05, 0.2, 0.4)
DELAYS_MS = (0.0, 100.0, 250.0, 500.0)
#: (mean fade length s, mean time between fades s) rows flown besides the grid
FADES = ((2.5, 12.0),)


def run_case(case: dict[str, Any]) -> dict[str, Any]:
    """Fly one case (a subprocess) and judge it; a JSON-ready row."""
    from mission.linkcheck import check_run_folder
    from mission.schema import load_mission

    mission = ROOT / "examples" / f"{case['example']}.yaml"
    with tempfile.TemporaryDirectory(prefix="skyform-linkfaults-") as tmp:
        out = Path(tmp) / "run"
        cmd = [
            sys.executable,
            "-m",
            "mission",
            "sim",
            str(mission),
            "--quiet",
            "--out",
            str(out),
            "--link-loss",
            str(case["loss"]),
            "--link-delay-ms",
            str(case["delay_ms"]),
            "--link-seed",
            str(case.get("seed", 0)),
        ]
        if case.get("fade"):
            cmd += ["--link-burst", f"{case['fade'][0]}/{case['fade'][1]}"]
        if case.get("duration_s"):
            cmd += ["--duration", str(case["duration_s"])]
        w0 = time.monotonic()
        r = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, check=False)
        wall = time.monotonic() - w0
        row: dict[str, Any] = {**case, "exit": r.returncode, "wall_s": round(wall, 1)}
        if not (out / "report.json").exists():
            row["error"] = (r.stderr.strip().splitlines() or ["no report"])[-1]
            return row
        rep = json.loads((out / "report.json").read_text())
        link = json.loads((out / "link.json").read_text())
        spec = load_mission(mission)
        sysids = {v.sysid: v.id for v in spec.vehicles}
        fs = check_run_folder(out, sysids)
        violations = [
            f"{v['id']}:{name}"
            for v in rep["vehicles"]
            for name, c in v["compliance"]["checks"].items()
            if not c["ok"]
        ]
        form = rep.get("formation") or {}
        down = sum(x["dropped"]["down"] for x in link["vehicles"].values())
        total = down + sum(x["forwarded"]["down"] for x in link["vehicles"].values())
        up_gaps = [
            (vid, a, b)
            for vid, x in link["vehicles"].items()
            for d, a, b in x["gaps"]
            if d == "up" and b - a > 1.5
        ]
        row.update(
            {
                "t_end_s": rep["flight"]["t_end_s"],
                "downlink_lost": down / total if total else 0.0,
                "violations": violations,
                "setpoints_ok": all(v["setpoints"]["admissible"] for v in rep["vehicles"]),
                "failsafe_ok": fs.ok,
                "failsafe_problems": fs.problems,
                "gaps_over_1_5_s": len(fs.required),
                "longest_gap_s": max(fs.longest_s.values()) if fs.longest_s else None,
                "lost": sorted(fs.fired),
                "loiters_acked": all(e.get("loiter_acked") for e in link["losses"]),
                "uplink_gaps_over_1_5_s": len(up_gaps),
                "formation_rms_m": form.get("rms_m"),
                "formation_max_m": form.get("max_abs_m"),
                "fades": sum(len(x["fades"]) for x in link["vehicles"].values()),
            }
        )
        return row


def cases(quick: bool) -> list[dict[str, Any]]:
    """The grid (or one short case with ``quick``)."""
    if quick:
        return [{"example": EXAMPLES[0], "loss": 0.2, "delay_ms": 100.0, "duration_s": 15.0}]
    out = [
        {"example": ex, "loss": p, "delay_ms": d}
        for ex in EXAMPLES
        for p in LOSSES
        for d in DELAYS_MS
    ]
    out += [
        {"example": ex, "loss": 0.05, "delay_ms": 100.0, "fade": list(f), "seed": s}
        for ex in EXAMPLES
        for f in FADES
        for s in (1, 5)
    ]
    return out


def run_all(todo: list[dict[str, Any]], workers: int) -> list[dict[str, Any]]:
    """Every case, on a Dask LocalCluster when there is one to use."""
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError:
        Client = LocalCluster = None
    if LocalCluster is None or workers <= 1 or len(todo) == 1:
        return [run_case(c) for c in todo]
    with (
        LocalCluster(
            n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None
        ) as cluster,
        Client(cluster) as client,
    ):
        futs = client.map(run_case, todo, pure=False)
        return client.gather(futs)


def _f(x: float | None, fmt: str = ".2f") -> str:
    return "-" if x is None or (isinstance(x, float) and not math.isfinite(x)) else format(x, fmt)


def table(rows: list[dict[str, Any]]) -> str:
    """The markdown table of benchmarks/README.md."""
    head = (
        "| loss | delay ms | fades | downlink lost | violations | gaps > 1.5 s | failsafe | "
        "lost | formation RMS m | max m |\n|---|---|---|---|---|---|---|---|---|---|"
    )
    lines = [head]
    for r in rows:
        if "error" in r:
            lines.append(f"| {r['loss']:.0%} | {r['delay_ms']:g} | | error: {r['error']} |")
            continue
        fade = ""
        if r.get("fade"):
            fade = f"{r['fade'][0]:g} s every {r['fade'][1]:g} s (seed {r['seed']})"
        viol = str(len(r["violations"]))
        if r["violations"]:
            viol += " " + ", ".join(r["violations"])
        lines.append(
            f"| {r['loss']:.0%} | {r['delay_ms']:g} | {fade} | {r['downlink_lost']:.1%} | "
            f"{viol} | "
            f"{r['gaps_over_1_5_s']} (longest {_f(r['longest_gap_s'], '.1f')} s) | "
            f"{'ok' if r['failsafe_ok'] else 'WRONG'} | {','.join(r['lost']) or '-'} | "
            f"{_f(r['formation_rms_m'])} | {_f(r['formation_max_m'], '.1f')} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Run the grid, print the table; exit 1 when a case violates or the failsafe is wrong."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="one short case (smoke test)")
    ap.add_argument("--workers", type=int, default=2, help="Dask workers (default 2)")
    ap.add_argument("--json", metavar="FILE", help="also write the rows as JSON")
    args = ap.parse_args(argv)
    w0 = time.monotonic()
    rows = run_all(cases(args.quick), args.workers)
    print(table(rows))
    print(f"\n{len(rows)} case(s) in {time.monotonic() - w0:.0f} s wall")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1) + "\n")
    bad = [r for r in rows if "error" in r or r["violations"] or not r["failsafe_ok"]]
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
