"""What every mission task module builds on: the strict pydantic base, shared blocks (points,
slots, waypoints, the envelope block) and :class:`MissionTask`, the base of every ``mission:``
block with the hooks a mission type may give (checks, planner task dict, verifier rows, flight
controller, what its plans add to the plan figure).

Checks return :data:`Found`: ``(node path, message)`` pairs that :mod:`mission.schema` turns
into located ``FILE:LINE: path.to.field: message`` lines.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import fields as dc_fields
from typing import TYPE_CHECKING, Annotated, Any, ClassVar, Protocol, get_args

from pydantic import BaseModel, ConfigDict, Field

from planner.core.envelope import Envelope

if TYPE_CHECKING:
    import numpy as np
    from matplotlib.axes import Axes

    from mission.plots import TrackPanel
    from mission.verify.verdict import Worst
    from planner.core.plan import Plan, Track
    from planner.core.spec import MissionSpec

#: Problems found by a check: (node path in the file, message).
Found = list[tuple[tuple[Any, ...], str]]


class StrictModel(BaseModel):
    """Base of every mission-file model: unknown keys forbidden, strict types, finite numbers,
    frozen."""

    model_config = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False, frozen=True)


Finite = float
Positive = Annotated[float, Field(gt=0)]


# --- the envelope block -------------------------------------------------------------------------

#: Envelope fields a ``custom`` airframe (and the radar phantom) must give.
ENVELOPE_REQUIRED = (
    "v_stall_mps",
    "v_min_mps",
    "v_max_mps",
    "bank_max_deg",
    "r_min_m",
    "accel_max_mps2",
    "turn_accel_max_rps2",
)


class EnvelopeIn(StrictModel):
    """Envelope limits as written in a mission file (all optional: overrides)."""

    v_stall_mps: Finite | None = None
    v_min_mps: Finite | None = None
    v_max_mps: Finite | None = None
    bank_max_deg: Finite | None = None
    r_min_m: Finite | None = None
    accel_max_mps2: Finite | None = None
    turn_accel_max_rps2: Finite | None = None
    stall_margin: Finite | None = None
    climb_rate_max_mps: Finite | None = None
    flight_path_angle_max_deg: Finite | None = None
    vertical_accel_max_mps2: Finite | None = None

    def given(self) -> dict[str, float]:
        """The fields actually given (not None)."""
        return {k: v for k, v in self.model_dump().items() if v is not None}


def si_envelope(given: Mapping[str, float]) -> dict[str, float]:
    """Envelope fields as written (degrees) -> :class:`~planner.core.envelope.Envelope` keyword
    arguments (radians, ``_deg`` suffixes become ``_rad``)."""
    out = dict(given)
    if "bank_max_deg" in out:
        out["bank_max_rad"] = math.radians(out.pop("bank_max_deg"))
    if "flight_path_angle_max_deg" in out:
        out["flight_path_angle_max_rad"] = math.radians(out.pop("flight_path_angle_max_deg"))
    return out


def _envelope_problems(values: dict[str, float]) -> list[tuple[str, str]]:
    """(field as written in the file, message) for each inconsistency of an envelope."""
    env = object.__new__(Envelope)  # unchecked instance: Envelope() would raise on the first
    for f in dc_fields(Envelope):
        object.__setattr__(env, f.name, values.get(f.name, f.default))
    out = []
    for text in env.problems():
        name, _, msg = text.partition(": ")
        if name == "bank_max_rad":
            name = "bank_max_deg"
        if name == "flight_path_angle_max_rad":
            name = "flight_path_angle_max_deg"
        out.append((name, msg))
    return out


def check_envelope(
    loc: tuple[Any, ...], given: dict[str, float], base: dict[str, float] | None
) -> Found:
    """Problems of an envelope block at node path ``loc``.

    Args:
        loc: node path of the block in the file.
        given: the fields written (units as written, degrees).
        base: the airframe's default envelope (SI, ``Envelope.to_dict()``); None for a custom
            envelope, which must give every field of :data:`ENVELOPE_REQUIRED`.
    """
    found: Found = []
    if base is None:
        missing = [k for k in ENVELOPE_REQUIRED if k not in given]
        for k in missing:
            found.append(((*loc, k), "required field missing (the envelope is custom)"))
        if missing:
            return found
        values = si_envelope(given)
    else:
        values = {**base, **si_envelope(given)}
    for name, msg in _envelope_problems(values):
        if name in given:
            found.append(((*loc, name), msg))
        else:
            found.append((loc, f"{name} (airframe default): {msg}"))
    return found


# --- shared blocks ------------------------------------------------------------------------------


class Point2(StrictModel):
    """A horizontal point of the local frame."""

    north_m: Finite
    east_m: Finite


class Point3(StrictModel):
    """A point of the local frame."""

    north_m: Finite
    east_m: Finite
    up_m: Finite


class FormationWaypoint(StrictModel):
    """A waypoint of a formation: horizontal position, optionally the altitude to fly to."""

    north_m: Finite
    east_m: Finite
    up_m: Finite | None = None


class Slot(StrictModel):
    """A vehicle's slot in the formation's structure frame (forward along its heading)."""

    forward_m: Finite
    right_m: Finite


#: Smallest distance between two slots of a formation shape, m (docs/mission-format.md;
#: ``skyform verify`` checks the plan's slots against the same number).
MIN_SLOT_SPACING_M = 1.0


def check_offsets(loc: tuple[Any, ...], offsets: dict[str, Slot], ids: list[str]) -> Found:
    """Slots at node path ``loc``: exactly one per vehicle id of ``ids``, at least
    :data:`MIN_SLOT_SPACING_M` (m) apart."""
    found: Found = []
    missing = [i for i in ids if i not in offsets]
    extra = [k for k in offsets if k not in ids]
    if missing:
        found.append((loc, f"no slot for vehicle(s) {', '.join(missing)}"))
    for k in extra:
        found.append(((*loc, k), f"not a vehicle id (vehicles: {', '.join(ids)})"))
    slots = [(k, s) for k, s in offsets.items() if k in ids]
    for j, (ka, a) in enumerate(slots):
        for kb, b in slots[j + 1 :]:
            # the documented minimum (docs/mission-format.md); the planner enforces the real
            # separation during shape changes (planner.problems.reconfiguration.problem)
            d = math.hypot(a.forward_m - b.forward_m, a.right_m - b.right_m)
            if d < MIN_SLOT_SPACING_M:
                found.append(
                    (
                        (*loc, kb),
                        f"slot {d:g} m from vehicle {ka}'s: slots must be at least "
                        f"{MIN_SLOT_SPACING_M:g} m apart",
                    )
                )
    return found


# --- the mission block --------------------------------------------------------------------------

#: Smallest planning step, s: 20 Hz is finer than any autopilot's guidance loop needs (plans are
#: resampled for the trackers); below it planning time and plan size only grow.
DT_MIN_S = 0.05
#: Most planning steps a mission may ask for (``duration_max_s / dt_s``): an hour at 0.1 s.
#: Planning runs ~1-3 ms per step, so this bounds ``skyform plan`` to a minute or two and the
#: plan file to well under :data:`mission.planfile.MAX_PLAN_BYTES` for any fleet size validate
#: accepts.
MAX_STEPS = 36_000
#: Most vehicle-samples (vehicles x planning steps) a mission may ask for: its plan file stays
#: under :data:`mission.planfile.MAX_PLAN_BYTES` (32 MiB at ~200 bytes per vehicle-sample).
MAX_VEHICLE_SAMPLES = 150_000


class MissionTask(StrictModel):
    """Base of every ``mission:`` block: the planning step and horizon, and the hooks of a
    mission type (override them in its task module, ``mission/tasks/<type>.py``).

    Class attributes:
        formation: flown as one formation at a common speed (the members' straight-flight
            speed bands must overlap).
        varying_wind: its planner uses the time-varying wind and the altitude shear
            (:class:`planner.core.wind.WindField`); the others plan with the steady part only.
        plan_rows_rank: the order in which ``skyform verify`` asks the types' :meth:`plan_rows`
            (lowest first; the first that recognises a plan decides), and in which
            :func:`mission.tasks.plan_task` looks for the type of a plan.
        plan_extras: the plan-extras keys only this type's plans carry (docs/plan-format.md):
            plans do not name their type, :func:`mission.tasks.plan_task` recognises it by
            them. Keys several types write (``offsets``, ``shapes``, ``formation``, ``wind``,
            ``traffic``, ``planning``) are nobody's own.
        plot_snapshots: the plan figure's tracks panel joins the vehicles at every time mark
            (the formation's snapshots); off for types without a formation to show.

    The plan figure (:mod:`mission.plots`, the flight report's tracks panel too) asks the
    drawing hooks of the plan's type: :meth:`plot_extent`, :meth:`draw_under_tracks`,
    :meth:`draw_over_tracks`, :meth:`plot_series`, :meth:`plot_rows` and
    :meth:`draw_plot_rows`. They get matplotlib ``Axes`` (and a
    :class:`mission.plots.TrackPanel`) and use their methods: a task module never imports
    matplotlib (the CLI imports every task module at start).
    """

    formation: ClassVar[bool] = False
    varying_wind: ClassVar[bool] = False
    plan_rows_rank: ClassVar[int] = 9
    plan_extras: ClassVar[tuple[str, ...]] = ()
    plot_snapshots: ClassVar[bool] = True

    dt_s: Annotated[float, Field(ge=DT_MIN_S, le=2.0)]
    duration_max_s: Annotated[float, Field(gt=0, le=86400)]

    @classmethod
    def type_name(cls) -> str:
        """The ``mission.type`` value of this task (its ``type`` field's literal)."""
        (name,) = get_args(cls.model_fields["type"].annotation)
        return str(name)

    def problems(self, ids: list[str] | None, n_vehicles: int | None) -> Found:
        """Every planner-free problem of the block: the step limits, then :meth:`check`.

        Args:
            ids: the vehicle ids in mission order, None when a vehicle failed validation.
            n_vehicles: number of vehicle entries, None when ``vehicles`` is not a list.
        """
        return self.step_problems(n_vehicles) + self.check(ids, n_vehicles)

    def step_problems(self, n_vehicles: int | None) -> Found:
        """Planning steps within :data:`MAX_STEPS` and vehicle-samples within
        :data:`MAX_VEHICLE_SAMPLES`.

        Args:
            n_vehicles: number of vehicle entries, None when ``vehicles`` is not a list.
        """
        at = ("mission", "duration_max_s")
        steps = self.duration_max_s / self.dt_s
        if steps > MAX_STEPS:
            return [
                (
                    at,
                    f"{self.duration_max_s:g} s at dt_s {self.dt_s:g} s is "
                    f"{steps:.0f} planning steps, more than the {MAX_STEPS} "
                    "allowed: shorten duration_max_s or raise dt_s",
                )
            ]
        if n_vehicles and n_vehicles * steps > MAX_VEHICLE_SAMPLES:
            return [
                (
                    at,
                    f"{n_vehicles} vehicles x {steps:.0f} planning steps is "
                    f"{n_vehicles * steps:.0f} vehicle-samples, more than the "
                    f"{MAX_VEHICLE_SAMPLES} a plan file may hold (32 MiB): shorten "
                    "duration_max_s or raise dt_s",
                )
            ]
        return []

    def check(self, ids: list[str] | None, n_vehicles: int | None) -> Found:
        """The type's own planner-free checks (none by default).

        Args:
            ids: the vehicle ids in mission order, None when a vehicle failed validation.
            n_vehicles: number of vehicle entries, None when ``vehicles`` is not a list.
        """
        return []

    def check_envelopes(self, envelopes: Mapping[str, Envelope]) -> Found:
        """Checks against the vehicles' envelopes (none by default).

        Args:
            envelopes: vehicle id -> envelope, for the vehicles whose envelope resolves.
        """
        return []

    def task_dict(self) -> dict[str, Any]:
        """The block as the planner's plain SI dict (``MissionSpec.task``); by default the
        model's dump (override to turn degrees into radians)."""
        return self.model_dump()

    @classmethod
    def plan_rows(cls, plan: Plan, phantom: Track | None) -> dict[str, list[Worst]] | None:
        """``skyform verify``'s mission-constraint rows per vehicle id when ``plan`` is one of
        this type's plans (recognised by its extras: plans do not name their type), else None
        (the default: the type adds no rows).

        Args:
            plan: the plan.
            phantom: the plan's phantom track, None when it has none.
        """
        return None

    @classmethod
    def scheduled_link_cuts(cls, task: Mapping[str, Any]) -> dict[str, float]:
        """The link cuts the mission schedules: vehicle id -> plan time, s (none by default).

        Args:
            task: the mission's SI task dict (``MissionSpec.task``).
        """
        return {}

    @classmethod
    def flight_controller(cls, spec: MissionSpec, plan: Plan) -> FlightController | None:
        """The per-step controller that flies this type (None: one tracker per vehicle along
        its planned track).

        Args:
            spec: the mission (SI).
            plan: its plan.
        """
        return None

    # --- the plan figure (mission.plots); every hook draws nothing by default ------------------

    @classmethod
    def plot_extent(cls, plan: Plan) -> list[tuple[np.ndarray, np.ndarray]]:
        """Points beyond the vehicles' tracks that the tracks panel must span, as
        ``(north_m, east_m)`` array pairs, m (none by default).

        Args:
            plan: the plan.
        """
        return []

    @classmethod
    def draw_under_tracks(cls, panel: TrackPanel, plan: Plan) -> None:
        """Draw on the tracks panel before the vehicles' tracks (listed before them in its
        legend); nothing by default.

        Args:
            panel: the tracks panel (its ``ax``, marks and colours).
            plan: the plan.
        """

    @classmethod
    def draw_over_tracks(cls, panel: TrackPanel, plan: Plan) -> None:
        """Draw on the tracks panel after the vehicles' tracks (listed after them in its
        legend); nothing by default.

        Args:
            panel: the tracks panel (its ``ax``, marks and colours).
            plan: the plan.
        """

    @classmethod
    def plot_series(cls, plan: Plan) -> list[tuple[str, Envelope, Track]]:
        """More ``(label, envelope, track)`` series for the airspeed and turn-rate panels,
        after the vehicles', always shown and drawn in black (none by default).

        Args:
            plan: the plan.
        """
        return []

    @classmethod
    def plot_rows(cls, plan: Plan) -> int:
        """How many rows of two panels the type adds at the bottom of the plan figure (none by
        default); :meth:`draw_plot_rows` draws them.

        Args:
            plan: the plan.
        """
        return 0

    @classmethod
    def draw_plot_rows(
        cls, panel: TrackPanel, plan: Plan, rows: Sequence[tuple[Axes, Axes]]
    ) -> None:
        """Draw the type's :meth:`plot_rows` rows (and anything it adds to the tracks panel
        after its legend); nothing by default.

        Args:
            panel: the tracks panel.
            plan: the plan.
            rows: the two axes (middle and right column) of each added row, top first.
        """


class FormationTask(MissionTask):
    """Base of the formations flown through waypoints at a cruise speed (their plans carry
    their slots: ``offsets`` or ``shapes``)."""

    formation: ClassVar[bool] = True
    plan_rows_rank: ClassVar[int] = 2

    cruise_mps: Positive
    acceptance_radius_m: Positive
    waypoints: Annotated[list[FormationWaypoint], Field(min_length=1)]

    @classmethod
    def plan_rows(cls, plan: Plan, phantom: Track | None) -> dict[str, list[Worst]] | None:
        """Slot spacing and rigid slot distances of a formation plan
        (:func:`mission.tasks.slots.slot_rows`), None when it has no formation block or shapes.

        Args:
            plan: the plan.
            phantom: its phantom track (unused).
        """
        from mission.tasks.slots import slot_rows  # it builds on this module

        return slot_rows(plan)


class FlightController(Protocol):
    """What the closed-loop runner (:mod:`mission.flight`) needs of a per-step controller that
    flies a mission type from bridge telemetry instead of one tracker per vehicle."""

    def begin(self, holds: Mapping[str, Any], period_s: float) -> None:
        """Seed the controller with the hold setpoints sent before guidance.

        Args:
            holds: vehicle id -> :class:`planner.tracking.Setpoint` sent.
            period_s: command period, s.
        """

    def lose(self, vid: str) -> None:
        """Vehicle ``vid``'s link is lost (the bridge's failsafe loiters it)."""

    def step(self, states: Mapping[str, Any], t_s: float, active: Sequence[str]) -> dict[str, Any]:
        """Setpoints (:class:`planner.tracking.Setpoint`) at plan time ``t_s`` (s) for the
        ``active`` vehicle ids, from the measured ``states`` (vehicle id -> state)."""
        ...

    def graphs(self) -> list[dict[str, Any]]:
        """What the controller logs in the flight report (its control graphs)."""
        ...
