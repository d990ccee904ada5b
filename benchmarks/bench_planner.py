"""Planner benchmarks, measured side by side in one run (issue 3, item 8).

(a) real-time factor (simulated mission time / CPU time) of every bundled example, against the
    seed's ~12x (radar deception) and ~16x (formation) and the goal of 10,000x;
(b) rigid-formation scaling, N = 4, 16, 64, 256, 1024 at 10 Hz: CPU per planning step versus N,
    its ratio to N = 4, and whether 1,000 vehicles at 10 Hz plan faster than real time;
(c) the nonlinear-programming receding-horizon baseline (:mod:`nlp_baseline`, CasADi + IPOPT,
    multiple shooting, horizon 20, warm started) on the same mission with the same limits: CPU
    per step (median, p95) and constraint violations of each planner
    (:func:`planner.core.envelope.admissibility`), and the ratio.

CPU is ``time.process_time`` of this process. Never a test: run on demand,
``python benchmarks/bench_planner.py`` (a few minutes) or ``--quick`` (seconds; the smoke test).
"""

from __future__ import annotations

import argparse
import math
import platform
import sys
import time
from collections.abc import Callable
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import nlp_baseline

from planner.core.airframes import airframe
from planner.core.envelope import admissibility
from planner.core.plan import Plan
from planner.core.spec import InitialState, MissionSpec, VehicleSpec
from planner.engine.centralised import run_centralised
from planner.engine.distributed import run
from planner.engine.transport import InProcessTransport

ROOT = Path(__file__).resolve().parents[1]

#: The examples of issue 3, with the seed's real-time factor for the same kind of scenario.
EXAMPLES = (
    ("radar_deception_4.yaml", 89.0 / 7.5),
    ("formation_6.yaml", 48.0 / 3.0),
    ("reconfiguration_6.yaml", 48.0 / 3.0),
    ("formation_c172p_4.yaml", 48.0 / 3.0),
    ("radar_deception_c172p_4.yaml", 89.0 / 7.5),
)
GOAL_RTF = 10_000.0


def _plan_spec(spec: MissionSpec, distributed: bool = True) -> Plan:
    """Plan any registered mission type (planner.engine.registry; KeyError for an unknown one)."""
    from planner.engine import registry as generate

    return generate.plan_mission(spec, distributed=distributed)


def _violations(plan: Plan) -> tuple[int, int]:
    """(inadmissible samples, samples) over every vehicle and the phantom."""
    from planner.core.envelope import Envelope
    from planner.core.plan import Track

    items = [(v.envelope, v.track) for v in plan.vehicles]
    ph = plan.extras.get("phantom")
    if isinstance(ph, dict) and "envelope" in ph:
        items.append((Envelope.from_dict(ph["envelope"]), Track.from_dict(ph)))
    bad = total = 0
    for env, tr in items:
        adm = admissibility(env, tr.t_s, tr.airspeed_mps, tr.turn_rate_rps)
        bad += int(np.count_nonzero(~adm.ok))
        total += adm.ok.size
    return bad, total


def _cpu(fn: Callable[[], Any], repeat: int = 1) -> tuple[float, Any]:
    """Smallest CPU time of ``repeat`` calls, and the last result."""
    best = math.inf
    out = None
    for _ in range(repeat):
        c0 = time.process_time()
        out = fn()
        best = min(best, time.process_time() - c0)
    return best, out


def _table(rows: list[tuple[str, ...]]) -> str:
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    out = ["  ".join(c.rjust(w) for c, w in zip(r, widths, strict=True)) for r in rows]
    out.insert(1, "-" * len(out[0]))
    return "\n".join(out)


# --- (a) real-time factor per example ---------------------------------------------------------


def bench_examples(names: list[str], repeat: int) -> str:
    """Table (a): planning CPU and real-time factor of each example, distributed and central."""
    from mission.schema import load_mission

    seeds = dict(EXAMPLES)
    rows = [
        (
            "example",
            "N",
            "dt s",
            "steps",
            "mission s",
            "CPU s (dist)",
            "RTF dist",
            "RTF central",
            "x seed",
            "x goal",
            "violations",
        )
    ]
    for name in names:
        path = ROOT / "examples" / name
        if not path.exists():
            rows.append((name, "-", "-", "-", "-", "-", "missing", "-", "-", "-", "-"))
            continue
        try:
            spec = load_mission(path)
            cpu_d, plan = _cpu(lambda s=spec: _plan_spec(s, True), repeat)
            cpu_c, _ = _cpu(lambda s=spec: _plan_spec(s, False), repeat)
        except Exception as e:  # a broken example must not hide the others' figures
            rows.append((name, "-", "-", "-", "-", "-", f"error: {e}"[:60], "-", "-", "-", "-"))
            continue
        t = plan.vehicles[0].track.t_s
        sim = float(t[-1] - t[0])
        rtf_d = sim / max(cpu_d, 1e-9)
        rtf_c = sim / max(cpu_c, 1e-9)
        bad, total = _violations(plan)
        rows.append(
            (
                name.removesuffix(".yaml"),
                str(len(plan.vehicles)),
                f"{plan.dt_s:g}",
                str(len(t) - 1),
                f"{sim:.1f}",
                f"{cpu_d:.3f}",
                f"{rtf_d:,.0f}x",
                f"{rtf_c:,.0f}x",
                f"{rtf_d / seeds.get(name, math.nan):,.0f}",
                f"{rtf_d / GOAL_RTF:.2f}",
                f"{bad}/{total}",
            )
        )
    return _table(rows)


# --- (b) rigid-formation scaling ----------------------------------------------------------------


def grid_mission(n: int, dt_s: float = 0.1, spacing_m: float = 50.0) -> MissionSpec:
    """``n`` c172p on a square grid (``spacing_m``), heading north at 40 m/s, then a right turn."""
    env = airframe("c172p").envelope
    side = math.ceil(math.sqrt(n))
    vehicles = []
    offsets = {}
    for k in range(n):
        fwd = -(k // side) * spacing_m
        right = (k % side - (side - 1) / 2) * spacing_m
        vid = f"u{k}"
        offsets[vid] = {"forward_m": fwd, "right_m": right}
        vehicles.append(
            VehicleSpec(
                id=vid,
                sysid=1 + k % 254,
                airframe="c172p",
                envelope=env,
                initial=InitialState(fwd, right, 300.0, 0.0, 40.0),
                link=f"udpout:127.0.0.1:{14560 + k}",
            )
        )
    task = {
        "type": "rigid_formation",
        "dt_s": dt_s,
        "duration_max_s": 3600.0,
        "cruise_mps": 40.0,
        "acceptance_radius_m": 150.0,
        "waypoints": [{"north_m": 600.0, "east_m": 0.0}, {"north_m": 600.0, "east_m": 20000.0}],
        "offsets": offsets,
    }
    return MissionSpec(
        f"grid_{n}", {"lat_deg": 0.0, "lon_deg": 0.0, "alt_m": 0.0}, tuple(vehicles), None, task
    )


def bench_scaling(ns: list[int], steps: int) -> str:
    """Table (b): CPU per planning step of the rigid formation versus N, both engines."""
    from planner.engine.registry import build_problem

    rows = [
        (
            "N",
            "steps",
            "dist ms/step",
            "x N=4",
            "us/vehicle",
            "central ms/step",
            "x N=4",
            "RT factor @10Hz (dist)",
            "fallback",
            "violations",
        )
    ]
    base_d = base_c = None
    verdict = ""
    for n in ns:
        spec = grid_mission(n)
        prob = build_problem(spec)
        cpu_d, res = _cpu(lambda p=prob: run(p, InProcessTransport(), max_steps=steps))
        prob_c = build_problem(spec)
        cpu_c, _ = _cpu(lambda p=prob_c: run_centralised(p, max_steps=steps))
        k = max(len(res.choices), 1)
        per_d, per_c = cpu_d / k, cpu_c / k
        base_d = base_d or per_d
        base_c = base_c or per_c
        plan = prob.to_plan(res, {})
        bad, total = _violations(plan)
        rtf = spec.task["dt_s"] / per_d
        rows.append(
            (
                str(n),
                str(k),
                f"{1e3 * per_d:.3f}",
                f"{per_d / base_d:.1f}",
                f"{1e6 * per_d / n:.1f}",
                f"{1e3 * per_c:.3f}",
                f"{per_c / base_c:.1f}",
                f"{rtf:,.1f}x",
                str(res.fallback_steps),
                f"{bad}/{total}",
            )
        )
        if n >= 1000:
            rtf_c = spec.task["dt_s"] / per_c
            verdict = (
                f"{n} vehicles at 10 Hz, CPU per 100 ms step: distributed engine in one process "
                f"{1e3 * per_d:.1f} ms -> {'faster' if rtf > 1 else 'SLOWER'} than real time "
                f"({rtf:.2f}x); centralised vectorised {1e3 * per_c:.1f} ms -> "
                f"{'faster' if rtf_c > 1 else 'SLOWER'} than real time ({rtf_c:.2f}x); "
                f"~{1e3 * per_d / n:.3f} ms per agent if every vehicle runs its own agent"
            )
    return _table(rows) + ("\n" + verdict if verdict else "")


# --- (c) NLP baseline ---------------------------------------------------------------------------


def formation_from_spec(spec: MissionSpec) -> nlp_baseline.FormationMission:
    """The NLP's view of a rigid-formation mission (same envelopes, slots, path, timing)."""
    from planner.problems.rigid_formation.setup import fit_start, slots_array

    ids = [v.id for v in spec.vehicles]
    slots = slots_array(ids, spec.task["offsets"])
    start = fit_start(spec, slots)
    return nlp_baseline.FormationMission(
        envelopes=[v.envelope for v in spec.vehicles],
        offsets_m=slots,
        start=start,
        waypoints_m=np.array([[w["north_m"], w["east_m"]] for w in spec.task["waypoints"]]),
        cruise_mps=float(spec.task["cruise_mps"]),
        acceptance_radius_m=float(spec.task["acceptance_radius_m"]),
        dt_s=float(spec.task["dt_s"]),
        duration_max_s=float(spec.task["duration_max_s"]),
    )


def _stamp_steps(prob: Any) -> list[float]:
    """Record the CPU clock at the end of every planning step (each step calls ``advance`` once)."""
    stamps: list[float] = []
    inner = prob.advance

    def advance(shared: Any, control: Any) -> Any:
        out = inner(shared, control)
        stamps.append(time.process_time())
        return out

    prob.advance = advance
    return stamps


def bench_nlp(spec: MissionSpec, label: str, nlp_steps: int | None, horizon: int) -> str:
    """Table (c): skyform's planner and the NLP baseline on one rigid-formation mission."""
    from planner.engine.registry import build_problem

    if nlp_baseline.ca is None:
        return "(c) skipped: casadi is not installed (pip install -e '.[bench]')"
    mission = formation_from_spec(spec)
    steps = nlp_steps if nlp_steps is not None else 10**9
    ours = []
    for distributed in (True, False):
        prob = build_problem(spec)
        stamps = _stamp_steps(prob)
        c0 = time.process_time()
        if distributed:
            res = run(prob, InProcessTransport(), max_steps=steps)
        else:
            res = run_centralised(prob, max_steps=steps)
        cpu = time.process_time() - c0
        per = np.diff(np.concatenate([[c0], stamps]))  # CPU of each step, s
        plan = prob.to_plan(res, {})
        bad, tot = _violations(plan)
        ours.append(
            {
                "label": "skyform (distributed)" if distributed else "skyform (centralised)",
                "steps": len(res.choices),
                "sim_s": float(plan.vehicles[0].track.t_s[-1]),
                "median_ms": 1e3 * float(np.median(per)),
                "p95_ms": 1e3 * float(np.percentile(per, 95)),
                "cpu_s": cpu,
                "bad": f"{bad}/{tot}",
                "wp": int(res.shared[-1].wp),
            }
        )

    nlp = nlp_baseline.NlpFormationPlanner(mission, horizon=horizon)
    r = nlp.run(max_steps=nlp_steps)
    s = nlp_baseline.summarise(r, mission.envelopes)
    rows = [
        (
            "planner",
            "steps",
            "mission s",
            "ms/step median",
            "p95",
            "cold",
            "CPU s",
            "RTF",
            "violations",
            "viol >1e-6",
            "failed solves",
            "waypoints",
        ),
        *[
            (
                o["label"],
                str(o["steps"]),
                f"{o['sim_s']:.1f}",
                f"{o['median_ms']:.3f}",
                f"{o['p95_ms']:.3f}",
                "-",
                f"{o['cpu_s']:.3f}",
                f"{o['sim_s'] / max(o['cpu_s'], 1e-9):,.0f}x",
                o["bad"],
                "-",
                "-",
                str(o["wp"]),
            )
            for o in ours
        ],
        (
            f"NLP IPOPT H={horizon}",
            str(s["steps"]),
            f"{s['sim_s']:.1f}",
            f"{s['median_ms']:.2f}",
            f"{s['p95_ms']:.2f}",
            f"{s['cold_ms']:.1f}",
            f"{s['cpu_s']:.2f}",
            f"{s['rtf']:,.1f}x",
            f"{s['violating_samples']}/{s['samples']}",
            str(s["violating_samples_tol1e-6"]),
            str(s["failed_solves"]),
            str(s["reached"]),
        ),
    ]
    ratios = ", ".join(
        f"{o['label'].split('(')[1][:-1]} {s['median_ms'] / o['median_ms']:,.0f}x" for o in ours
    )
    foot = (
        f"mission {label}: N = {len(spec.vehicles)}, dt = {mission.dt_s:g} s; NLP max slot error "
        f"{s['max_slot_error_m']:.2f} m (soft formation constraint; skyform's is rigid)\n"
        f"CPU per step, NLP median / skyform median: {ratios} "
        f"(goal >= 100x with zero violations)"
    )
    return _table(rows) + "\n" + foot


def main(argv: list[str] | None = None) -> int:
    """Run (a), (b), (c) and print their tables."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="tiny sizes (smoke test, seconds)")
    ap.add_argument("--only", choices=("a", "b", "c"), action="append", help="run only these")
    ap.add_argument("--steps", type=int, default=300, help="planning steps per scaling run")
    ap.add_argument("--nlp-steps", type=int, default=None, help="NLP steps (default: mission)")
    ap.add_argument("--nlp-n16", action="store_true", help="also run the NLP on the N=16 grid")
    args = ap.parse_args(argv)
    parts = set(args.only or ("a", "b", "c"))
    quick = args.quick
    print(
        f"skyform planner benchmarks, {datetime.now(UTC):%Y-%m-%d %H:%M} UTC, "
        f"{platform.processor() or platform.machine()}, python {platform.python_version()}, "
        f"numpy {np.__version__}"
        + (
            f", casadi {nlp_baseline.ca.__version__}"
            if nlp_baseline.ca is not None
            else ", casadi absent"
        )
    )
    if quick:
        print("QUICK MODE: tiny sizes, figures not meaningful")
    if "a" in parts:
        names = ["formation_c172p_4.yaml"] if quick else [e for e, _ in EXAMPLES]
        print("\n(a) real-time factor per example (CPU = planning only; goal 10,000x)")
        print(bench_examples(names, repeat=1 if quick else 3))
    if "b" in parts:
        ns = [4, 16] if quick else [4, 16, 64, 256, 1024]
        steps = 10 if quick else args.steps
        print(f"\n(b) rigid-formation scaling at 10 Hz ({steps} steps, c172p grid at 50 m)")
        print(bench_scaling(ns, steps))
    if "c" in parts:
        from mission.schema import load_mission

        path = ROOT / "examples" / "formation_c172p_4.yaml"
        nlp_steps = 10 if quick else args.nlp_steps
        print("\n(c) NLP receding-horizon baseline (CasADi + IPOPT, multiple shooting, warm start)")
        if path.exists():
            print(bench_nlp(load_mission(path), path.stem, nlp_steps, horizon=20))
        else:
            print(f"(c) skipped: {path.name} missing")
        if args.nlp_n16 and not quick:
            spec = grid_mission(16, dt_s=float(load_mission(path).task["dt_s"]))
            print(bench_nlp(spec, "grid_16", nlp_steps, horizon=20))
    return 0


if __name__ == "__main__":
    sys.exit(main())
