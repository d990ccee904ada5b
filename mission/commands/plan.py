"""``skyform plan MISSION -o plan.json [--plot plan.png]``: plan a mission, write the plan file.

The mission (YAML) is validated, the planner registered for its ``type``
(:mod:`planner.engine.registry`) runs the distributed engine (``--centralised`` for the vectorised
one, which gives the same plan), and the plan (``skyform.plan/1``, docs/plan-format.md) is
written atomically.  A summary goes to stdout: samples, time, goal reached, fallback steps,
messages and bytes per step, CPU time and real-time factor.  Exit 0 when written, 2 on bad input
(including a mission that cannot be planned safely: infeasible start, unsafe shape change).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from mission.errors import EXIT_OK, InputError, Problem
from planner.core.plan import Plan


def summary(plan: Plan) -> list[str]:
    """Human-readable lines about a plan and how it was planned."""
    v0 = plan.vehicles[0].track if plan.vehicles else None
    n = len(v0) if v0 is not None else 0
    dur = float(v0.t_s[-1] - v0.t_s[0]) if n else 0.0
    out = [f"plan {plan.mission}: {len(plan.vehicles)} vehicles, {n} samples, {dur:g} s"]
    st = plan.extras.get("planning", {})
    if st:
        done = st.get("completed")
        if done is not None:
            out.append(
                f"  goal {'reached' if done else 'NOT reached (time limit)'}"
                + (
                    f", waypoints reached {st['waypoints_reached']}"
                    if "waypoints_reached" in st
                    else ""
                )
            )
        if "fallback_steps" in st:
            out.append(
                f"  steps {st.get('steps', '?')}, feasibility fallback on {st['fallback_steps']}"
            )
        if "messages_per_step" in st:
            out.append(
                f"  traffic {st['messages_per_step']:.1f} messages/step, "
                f"{st['bytes_per_step']:.0f} bytes/step ({st.get('mode', '?')})"
            )
        if "cpu_s" in st:
            out.append(
                f"  cpu {st['cpu_s']:.3f} s ({1e6 * st.get('cpu_per_step_s', 0):.0f} us/step), "
                f"real-time factor {st.get('real_time_factor', 0):.0f}x"
            )
    return out


class _Planning:
    """An elapsed-time indicator on stderr while planning runs (the tqdm that ``skyform sim``
    uses for its progress bar), refreshed by a thread; silent when stderr is not a terminal or
    with ``--quiet``.  The planners have no common step hook, so it shows the time spent and
    the step budget, not a percentage."""

    def __init__(self, label: str, steps: int, enabled: bool) -> None:
        import threading

        from tqdm import tqdm

        self.bar = tqdm(
            total=None,
            desc=label,
            file=sys.stderr,
            disable=not enabled,
            bar_format="{desc}: planning (up to " + f"{steps}" + " steps) {elapsed}",
        )
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._tick, daemon=True)
        if enabled:
            self._thread.start()

    def _tick(self) -> None:
        while not self._stop.wait(0.5):
            self.bar.refresh()

    def __enter__(self) -> _Planning:
        return self

    def __exit__(self, *_: object) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join()
        self.bar.close()


def run(args: argparse.Namespace) -> int:
    """Handler: validate, plan, write (and plot)."""
    from mission.outputs import check_output_file, check_plot_file
    from mission.planfile import write_plan
    from mission.schema import load_mission
    from planner.engine.problem import InfeasibleStartError
    from planner.engine.registry import plan_mission

    # every output is checked before the (possibly long) planning starts
    check_output_file(args.output, "-o")
    if args.plot:
        check_plot_file(args.plot, "--plot")
        if Path(args.plot).resolve() == Path(args.output).resolve():
            raise InputError(Problem(args.plot, 0, "--plot", "is the same file as -o"))
    spec = load_mission(args.mission)
    steps = round(spec.task["duration_max_s"] / spec.task["dt_s"])
    quiet = getattr(args, "quiet", False) or not sys.stderr.isatty()
    try:
        with _Planning(f"plan {spec.name}", steps, enabled=not quiet):
            plan = plan_mission(spec, distributed=not args.centralised)
    except InfeasibleStartError as e:
        # only this says the mission cannot be planned safely (every planner package's typed
        # refusal subclasses it: CorridorError, AltitudeProfileError, ShapeChangeError); any
        # other exception, a bare ValueError or KeyError included, is a bug and exits 3 as one
        # (mission/cli.py)
        raise InputError(Problem(args.mission, 0, "mission", f"cannot plan: {e}")) from None
    write_plan(args.output, plan)
    if args.plot:
        from mission.plots import plot_plan

        plot_plan(plan, args.plot)
    for line in summary(plan):
        print(line)
    print(f"  wrote {args.output}" + (f" and {args.plot}" if args.plot else ""))
    sys.stdout.flush()
    return EXIT_OK


def register(sub: Any) -> None:
    """Add the ``plan`` verb to the CLI's subparsers."""
    p = sub.add_parser(
        "plan",
        help="plan a mission: write the feasible reference (plan JSON)",
        description=(
            "Plan a mission file (YAML): every vehicle's reference, each sample admissible for "
            "its envelope. Writes the plan (docs/plan-format.md); --plot also draws it."
        ),
    )
    p.add_argument("mission", metavar="MISSION", help="mission file (YAML)")
    p.add_argument("-o", "--output", required=True, metavar="PLAN", help="plan file to write")
    p.add_argument("--plot", metavar="IMAGE", help="also draw the plan (png, pdf, svg)")
    p.add_argument(
        "--quiet", action="store_true", help="no progress indicator (default: shown on a terminal)"
    )
    p.add_argument(
        "--centralised",
        action="store_true",
        help="vectorised centralised engine (same plan, no messages)",
    )
    p.set_defaults(func=run)
