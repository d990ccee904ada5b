"""Figures of a plan (and, optionally, of what was flown), in the spirit of seed 000's figures.

One figure: on the left the tracks in the local plane (east on x, north on y, equal aspect) with
vehicle markers and heading arrows at regular times and formation snapshots joining the vehicles
at those times; on the right, per vehicle, airspeed and turn rate over time with their bounds:
v_min/v_max, the stall floor ``stall_margin * Vs * sqrt(n)`` at the flown load factor, and the
+/- turn-rate limit of the envelope at the flown speed.

What a mission type adds (radar deception's phantom, radars and lines of sight, a circular
formation's orbits, a corridor's or a spherical formation's extra row...) is drawn by its task
module (``mission/tasks/<type>.py``) through the drawing hooks of
:class:`mission.tasks.base.MissionTask`; this module asks the hooks of the plan's type
(:func:`mission.tasks.plan_task`) and knows no type itself. The desired slots (``offsets`` or
``shapes``, written by every formation type) are drawn here.

Uses matplotlib's object API (no pyplot state, Agg rendering) and writes the file atomically.
"""

from __future__ import annotations

import io
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from mission.atomic import write_bytes
from mission.tasks import plan_task
from mission.tasks.base import MissionTask
from planner.core.envelope import Envelope
from planner.core.plan import Plan, Track

#: Largest number of airspeed/turn-rate rows drawn (the tracks panel always shows everyone).
MAX_SERIES = 8

#: Largest number of points drawn per line (longer series are strided).
MAX_POINTS = 4000

_COLORS = ("C0", "C1", "C2", "C3", "C4", "C5", "C6", "C8", "C9")


def nice_interval(duration_s: float, markers: int = 8) -> float:
    """A 1/2/5 x 10^k interval giving about ``markers`` marks over ``duration_s``."""
    if duration_s <= 0:
        return 1.0
    raw = duration_s / markers
    k = 10 ** math.floor(math.log10(raw))
    for m in (1, 2, 5, 10):
        if m * k >= raw:
            return float(m * k)
    return float(10 * k)


def _stride(n: int) -> int:
    return max(1, math.ceil(n / MAX_POINTS))


def _marker_indices(t: np.ndarray, interval: float) -> np.ndarray:
    """Indices of the samples nearest to 0, interval, 2*interval, ... (within the track)."""
    if t.size == 0:
        return np.zeros(0, dtype=int)
    marks = np.arange(t[0], t[-1] + 1e-9, interval)
    idx = np.searchsorted(t, marks)
    return np.unique(np.clip(idx, 0, t.size - 1))


def _offset_shapes(plan: Plan) -> list[tuple[str, dict[str, tuple[float, float]]]]:
    """Desired formation shapes found in the plan's extras: (label, {id: (forward, right)}).

    Accepts ``offsets`` as the plan format writes it (a list of {from_waypoint, offsets}), a
    single {id: {forward_m, right_m}} mapping, and ``shapes`` like the mission file's.
    """

    def parse(d: Any) -> dict[str, tuple[float, float]]:
        out: dict[str, tuple[float, float]] = {}
        if isinstance(d, Mapping):
            for k, v in d.items():
                try:
                    out[str(k)] = (float(v["forward_m"]), float(v["right_m"]))
                except (KeyError, TypeError, ValueError):
                    continue
        return out

    def parse_list(items: Any) -> list[tuple[str, dict[str, tuple[float, float]]]]:
        got = []
        for j, sh in enumerate(items):
            if isinstance(sh, Mapping):
                s = parse(sh.get("offsets"))
                if s:
                    got.append((f"from wp {sh.get('from_waypoint', j)}", s))
        return got

    shapes: list[tuple[str, dict[str, tuple[float, float]]]] = []
    for key in ("offsets", "shapes"):
        block = plan.extras.get(key)
        if isinstance(block, Mapping):
            s = parse(block)
            if s:
                shapes.append((key, s))
        elif isinstance(block, Sequence) and not isinstance(block, str):
            shapes += parse_list(block)
    return shapes


def _snapshot_outline(n: np.ndarray, e: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A closed outline through the vehicles at one instant (convex hull, else a polyline)."""
    if n.size >= 3:
        try:
            from scipy.spatial import ConvexHull

            hull = ConvexHull(np.column_stack([e, n]))
            v = np.append(hull.vertices, hull.vertices[0])
            return n[v], e[v]
        except Exception:  # collinear or degenerate: fall through to the polyline
            pass
    order = np.lexsort((e, n))
    return n[order], e[order]


def _arrow_length(default: float, tr: Track, interval: float) -> float:
    """Heading arrow length: a share of the figure, never longer than half a marker spacing."""
    if not len(tr):
        return default
    return min(default, 0.5 * float(np.mean(np.abs(tr.airspeed_mps))) * interval)


@dataclass(frozen=True)
class TrackPanel:
    """The tracks panel (east right, north up, m) as a mission type's drawing hooks get it
    (:meth:`mission.tasks.base.MissionTask.draw_under_tracks` and the others), with the
    figure's conventions so that what a type adds looks like the rest.

    Attributes:
        ax: the panel's axes.
        interval_s: time between the marks on the tracks, s.
        arrow_m: the longest heading arrow, m (a share of the panel's span).
    """

    ax: Axes
    interval_s: float
    arrow_m: float

    @staticmethod
    def color(j: int) -> str:
        """The figure's colour of the ``j``-th vehicle (or radar, path...), cycling."""
        return _COLORS[j % len(_COLORS)]

    @staticmethod
    def stride(n: int) -> int:
        """The step through ``n`` samples that draws at most :data:`MAX_POINTS` of them."""
        return _stride(n)

    def marks(self, t: np.ndarray) -> np.ndarray:
        """Indices of the samples of times ``t`` (s) nearest to every ``interval_s``."""
        return _marker_indices(t, self.interval_s)

    def draw_headings(self, tr: Track, idx: np.ndarray, color: str) -> None:
        """Heading arrows of ``tr`` at its samples ``idx`` (at most ``arrow_m`` long and
        never longer than half a mark spacing)."""
        a = _arrow_length(self.arrow_m, tr, self.interval_s)
        self.ax.quiver(
            tr.east_m[idx],
            tr.north_m[idx],
            a * np.sin(tr.heading_rad[idx]),
            a * np.cos(tr.heading_rad[idx]),
            color=color,
            angles="xy",
            scale_units="xy",
            scale=1.0,
            width=0.003,
            zorder=3,
        )


def _task_of(plan: Plan) -> type[MissionTask]:
    """The task model whose drawing hooks draw ``plan`` (the base's no-op hooks when its type
    is not recognised)."""
    return plan_task(plan) or MissionTask


def draw_tracks(
    ax: Axes, plan: Plan, flown: Mapping[str, Track] | None, interval: float
) -> TrackPanel:
    """Draw the plan's tracks on ``ax`` (east right, north up, m), the flown ones over them, with
    time marks every ``interval`` s and what the plan's mission type adds (its task module's
    :meth:`~mission.tasks.base.MissionTask.draw_under_tracks` and
    :meth:`~mission.tasks.base.MissionTask.draw_over_tracks`); also used by the flight report.
    Returns the panel as the type's other drawing hooks get it."""
    task = _task_of(plan)
    vehicles = plan.vehicles
    many = len(vehicles) > 32
    span = 1.0
    all_n = [v.track.north_m for v in vehicles]
    all_e = [v.track.east_m for v in vehicles]
    for n, e in task.plot_extent(plan):
        all_n.append(n)
        all_e.append(e)
    cat_n = np.concatenate(all_n) if all_n else np.zeros(1)
    cat_e = np.concatenate(all_e) if all_e else np.zeros(1)
    if cat_n.size:
        span = max(float(np.ptp(cat_n)), float(np.ptp(cat_e)), 1.0)
    panel = TrackPanel(ax, interval, 0.03 * span)

    task.draw_under_tracks(panel, plan)
    # formation snapshots, under everything else (unless the type draws its own geometry)
    if len(vehicles) >= 2 and task.plot_snapshots:
        t0 = vehicles[0].track.t_s
        for k in _marker_indices(t0, interval):
            pts_n, pts_e = [], []
            for v in vehicles:
                if k < len(v.track):
                    pts_n.append(v.track.north_m[k])
                    pts_e.append(v.track.east_m[k])
            on, oe = _snapshot_outline(np.array(pts_n), np.array(pts_e))
            ax.plot(oe, on, color="0.6", lw=0.7, zorder=1)

    for j, v in enumerate(vehicles):
        tr = v.track
        c = panel.color(j)
        s = _stride(len(tr))
        ax.plot(
            tr.east_m[::s],
            tr.north_m[::s],
            color=c,
            lw=0.8 if many else 1.3,
            zorder=2,
            label=None if many else f"{v.id}",
        )
        if flown and v.id in flown:
            f = flown[v.id]
            sf = _stride(len(f))
            ax.plot(
                f.east_m[::sf],
                f.north_m[::sf],
                color=c,
                lw=1.0,
                ls="--",
                zorder=2,
                label=None if many else f"{v.id} flown",
            )
        if not many:
            k = _marker_indices(tr.t_s, interval)
            ax.plot(tr.east_m[k], tr.north_m[k], "o", color=c, ms=3.5, zorder=3)
            panel.draw_headings(tr, k, c)
    task.draw_over_tracks(panel, plan)

    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    ax.set_title(f"tracks (marks every {interval:g} s)")
    ax.grid(True, lw=0.3)
    if not many:
        ax.legend(fontsize=7, loc="best")
    return panel


def _distinct_shapes(
    shapes: list[tuple[str, dict[str, tuple[float, float]]]],
) -> list[tuple[str, dict[str, tuple[float, float]]]]:
    """Merge consecutive identical shapes (a rigid formation repeats one per waypoint)."""
    out: list[tuple[str, dict[str, tuple[float, float]]]] = []
    for label, slots in shapes:
        if out and out[-1][1] == slots:
            first = out[-1][0].split(" - ")[0]
            out[-1] = (f"{first} - {label.split()[-1]}", slots)
        else:
            out.append((label, slots))
    return out


def _draw_shapes(
    ax: Axes, shapes: list[tuple[str, dict[str, tuple[float, float]]]], ids: list[str]
) -> None:
    """The desired slots of each shape side by side (right on x, forward on y), m."""
    shapes = _distinct_shapes(shapes)[:8]
    color = {vid: _COLORS[j % len(_COLORS)] for j, vid in enumerate(ids)}
    allr = np.concatenate([[p[1] for p in sl.values()] for _, sl in shapes])
    allf = np.concatenate([[p[0] for p in sl.values()] for _, sl in shapes])
    width = max(float(np.ptp(allr)), float(np.ptp(allf)) * 0.5, 1e-3)
    gap = 0.5 * width
    label_ids = len(ids) <= 12
    for j, (label, slots) in enumerate(shapes):
        keys = list(slots)
        r = np.array([slots[k][1] for k in keys])
        f = np.array([slots[k][0] for k in keys])
        x = r + j * (width + gap)
        ax.scatter(x, f, s=18, c=[color.get(k, "0.3") for k in keys], zorder=3)
        if label_ids:
            for xx, ff, k in zip(x, f, keys, strict=True):
                ax.annotate(k, (xx, ff), textcoords="offset points", xytext=(3, 2), fontsize=6)
        ax.text(
            j * (width + gap) + 0.5 * (float(np.min(allr)) + float(np.max(allr))),
            float(np.max(allf)) + 0.15 * width,
            label,
            ha="center",
            fontsize=7,
        )
    ax.set_aspect("equal", adjustable="datalim")
    ax.tick_params(labelsize=6)
    ax.set_xlabel("formation slots: right [m] (shapes side by side)", fontsize=7)
    ax.set_ylabel("forward [m]", fontsize=7)
    ax.grid(True, lw=0.3)


def _draw_series(
    ax_v: Axes,
    ax_w: Axes,
    label: str,
    env: Envelope,
    tr: Track,
    flown: Track | None,
    color: str,
    last: bool,
) -> None:
    s = _stride(len(tr))
    t, v, w = tr.t_s[::s], tr.airspeed_mps[::s], tr.turn_rate_rps[::s]
    g = env.g_mps2
    n = np.sqrt(1.0 + (v * w / g) ** 2)
    stall = env.stall_margin * env.v_stall_mps * np.sqrt(n)
    ax_v.plot(t, v, color=color, lw=1.2, label="plan")
    ax_v.axhline(env.v_min_mps, color="r", lw=0.8, ls="--")
    ax_v.axhline(env.v_max_mps, color="r", lw=0.8, ls="--")
    if env.v_stall_mps > 0:
        ax_v.plot(t, stall, color="m", lw=0.8, ls=":", label="stall floor")
    w_lim = np.degrees(env.turn_rate_max(v))
    ax_w.plot(t, np.degrees(w), color=color, lw=1.2, label="plan")
    ax_w.plot(t, w_lim, color="r", lw=0.8, ls="--")
    ax_w.plot(t, -w_lim, color="r", lw=0.8, ls="--")
    if flown is not None and len(flown):
        sf = _stride(len(flown))
        ax_v.plot(
            flown.t_s[::sf],
            flown.airspeed_mps[::sf],
            color="k",
            lw=0.8,
            ls="-",
            alpha=0.6,
            label="flown",
        )
        ax_w.plot(
            flown.t_s[::sf],
            np.degrees(flown.turn_rate_rps[::sf]),
            color="k",
            lw=0.8,
            alpha=0.6,
            label="flown",
        )
    pad = 0.05 * (env.v_max_mps - env.v_min_mps)
    lo = min(float(np.min(v)) if v.size else env.v_min_mps, env.v_min_mps)
    if env.v_stall_mps > 0 and stall.size:  # show the floor when it comes near the band
        band = env.v_max_mps - env.v_min_mps
        lo = min(lo, max(float(np.min(stall)), env.v_min_mps - 0.25 * band))
    hi = max(float(np.max(v)) if v.size else env.v_max_mps, env.v_max_mps)
    ax_v.set_ylim(lo - pad, hi + pad)
    ax_v.set_ylabel(f"{label}\nV [m/s]", fontsize=8)
    ax_w.set_ylabel("turn rate [deg/s]", fontsize=8)
    for ax in (ax_v, ax_w):
        ax.grid(True, lw=0.3)
        ax.tick_params(labelsize=7)
        if last:
            ax.set_xlabel("t [s]")
        else:
            ax.tick_params(labelbottom=False)


def render_plan(
    plan: Plan, flown: Mapping[str, Track] | None = None, title: str | None = None
) -> Figure:
    """Build the plan figure (see the module docstring); ``flown`` maps vehicle id -> track."""
    task = _task_of(plan)
    vehicles = [(v.id, v.envelope, v.track) for v in plan.vehicles]
    extra = task.plot_series(plan)  # always shown, in black (radar deception's phantom)
    series = vehicles + extra
    shown = series
    note = ""
    if len(series) > MAX_SERIES:
        shown = vehicles[: max(MAX_SERIES - len(extra), 0)] + extra
        note = f" (speed/turn panels: {len(shown)} of {len(series)})"
    n_extra_rows = task.plot_rows(plan)  # e.g. a constraint corridor's or a spherical formation's
    rows = max(len(shown), 1) + n_extra_rows
    fig = Figure(figsize=(15, max(6.0, 1.9 * rows)), layout="constrained")
    gs = fig.add_gridspec(rows, 3, width_ratios=(1.5, 1, 1))
    shapes = _offset_shapes(plan)
    if shapes and rows >= 3:  # the slots get the bottom-left cell, the tracks the rest
        ax_tr = fig.add_subplot(gs[:-1, 0])
        ax_sh: Axes | None = fig.add_subplot(gs[-1, 0])
    else:
        ax_tr = fig.add_subplot(gs[:, 0])
        ax_sh = ax_tr.inset_axes((0.02, 0.02, 0.3, 0.25)) if shapes else None
    durations = [float(tr.t_s[-1] - tr.t_s[0]) for _, _, tr in series if len(tr)]
    interval = nice_interval(max(durations) if durations else 1.0)
    panel = draw_tracks(ax_tr, plan, flown, interval)
    if ax_sh is not None:
        _draw_shapes(ax_sh, shapes, [v.id for v in plan.vehicles])
    first_v = first_w = None
    n_vehicles_shown = len(shown) - len(extra)
    for j, (label, env, tr) in enumerate(shown):
        is_vehicle = j < n_vehicles_shown
        color = TrackPanel.color(j) if is_vehicle else "k"
        ax_v = fig.add_subplot(gs[j, 1], sharex=first_v)
        ax_w = fig.add_subplot(gs[j, 2], sharex=first_w)
        first_v = first_v or ax_v
        first_w = first_w or ax_w
        f = flown.get(label) if flown and is_vehicle else None
        _draw_series(ax_v, ax_w, label, env, tr, f, color, last=j == len(shown) - 1)
        if j == 0:
            ax_v.set_title("airspeed, v_min/v_max (--), stall floor (:)", fontsize=8)
            ax_w.set_title("turn rate, +/- limit at the flown speed (--)", fontsize=8)
    if n_extra_rows:
        first_row = rows - n_extra_rows
        extra_axes = [
            (fig.add_subplot(gs[r, 1]), fig.add_subplot(gs[r, 2])) for r in range(first_row, rows)
        ]
        task.draw_plot_rows(panel, plan, extra_axes)
    fig.suptitle((title or f"plan {plan.mission}") + note, fontsize=11)
    return fig


def plot_plan(
    plan: Plan,
    path: str | os.PathLike[str],
    flown: Mapping[str, Track] | None = None,
    title: str | None = None,
    dpi: int = 110,
) -> None:
    """Draw ``plan`` (and the ``flown`` tracks by vehicle id, if given) into ``path``.

    The format follows the suffix (png, pdf, svg); the file is written atomically, so a reader
    never sees half an image and a failure leaves any previous file in place.
    """
    fmt = Path(path).suffix.lstrip(".").lower() or "png"
    fig = render_plan(plan, flown, title)
    buf = io.BytesIO()
    fig.savefig(buf, format=fmt, dpi=dpi)
    write_bytes(path, buf.getvalue())
