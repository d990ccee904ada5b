"""The verdict of ``skyform verify`` (:mod:`mission.verify.plan`): the worst sample of each
check (:class:`Worst`), per track (:class:`TrackVerdict`) and per plan (:class:`Verdict`),
and their two formats: ``--json`` (:meth:`Verdict.to_dict`) and the table
(:meth:`Verdict.table`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from mission.verify.margins import REL_TOL


@dataclass(frozen=True)
class Worst:
    """The worst sample of one check on one track.

    Attributes:
        name: constraint or consistency check name.
        margin: signed margin at the worst sample (>= -tol is fine), in ``unit``; for a
            consistency check, ``tol - residual``.
        unit: unit of ``margin``.
        t_s: time of the worst sample, s (for rates: the later sample of the pair).
        tol: tolerance of this check, in ``unit``.
        count: samples (or steps) that fail the check.
        residual: for consistency checks, the residual at the worst step, ``tol - margin``
            (``nan`` for envelope checks).
        first_t_s: time of the first failing sample (``nan`` when none fails).
        not_applied: why a required check could not be applied ('' when it was); such a check
            is not ok: a plan is compliant only when every check that applies to it ran.
    """

    name: str
    margin: float
    unit: str
    t_s: float
    tol: float
    count: int
    residual: float = math.nan
    first_t_s: float = math.nan
    not_applied: str = ""

    @classmethod
    def skipped(cls, name: str, unit: str, why: str) -> Worst:
        """A required check ``name`` (residuals in ``unit``) that could not be applied, and why
        (never ok)."""
        return cls(name, math.nan, unit, math.nan, math.nan, 0, not_applied=why)

    @property
    def ok(self) -> bool:
        """True when the check was applied and no sample fails it."""
        return self.count == 0 and not self.not_applied

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (infinite margins become ``null``)."""
        if self.not_applied:
            return {"applied": False, "not_applied": self.not_applied, "ok": False}
        d: dict[str, Any] = {
            "margin": _finite_or_none(self.margin),
            "unit": self.unit,
            "t_s": self.t_s,
            "tol": self.tol,
            "violations": self.count,
            "first_violation_t_s": None if math.isnan(self.first_t_s) else self.first_t_s,
            "ok": self.ok,
        }
        if not math.isnan(self.residual):
            d["residual"] = self.residual
        return d


@dataclass(frozen=True)
class TrackVerdict:
    """Verdict of one vehicle (or of the phantom).

    Attributes:
        id: vehicle id (``phantom`` for the phantom).
        kind: ``vehicle`` or ``phantom``.
        samples: number of samples.
        envelope: worst margin of each envelope constraint, in :data:`UNITS` order.
        consistency: worst residual of each consistency check.
        bad_samples: samples violating at least one envelope constraint.
        mission: worst residual of each mission constraint that applies (line of sight for
            radar deception, slot distances for a rigid formation); empty otherwise.
    """

    id: str
    kind: str
    samples: int
    envelope: list[Worst]
    consistency: list[Worst]
    bad_samples: int
    mission: list[Worst] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """True when every envelope constraint, consistency and mission check holds."""
        return all(w.ok for w in [*self.envelope, *self.consistency, *self.mission])


@dataclass(frozen=True)
class Verdict:
    """Verdict of a whole plan.

    Attributes:
        source: the plan file as given.
        mission: mission name.
        tracks: one verdict per vehicle, then the phantom when present.
        rel_tol: relative tolerance used on envelope margins.
    """

    source: str
    mission: str
    tracks: list[TrackVerdict] = field(default_factory=list)
    rel_tol: float = REL_TOL

    @property
    def ok(self) -> bool:
        """True when every track is compliant."""
        return all(t.ok for t in self.tracks)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready report (``skyform verify --json``)."""
        return {
            "plan": self.source,
            "mission": self.mission,
            "compliant": self.ok,
            "rel_tol": self.rel_tol,
            "tracks": [
                {
                    "id": t.id,
                    "kind": t.kind,
                    "samples": t.samples,
                    "compliant": t.ok,
                    "bad_samples": t.bad_samples,
                    "envelope": {w.name: w.to_dict() for w in t.envelope},
                    "consistency": {w.name: w.to_dict() for w in t.consistency},
                    "mission": {w.name: w.to_dict() for w in t.mission},
                }
                for t in self.tracks
            ],
        }

    def table(self) -> str:
        """Human-readable table: one row per track and check, the worst margin and its time."""
        rows = [("track", "check", "worst", "unit", "at t [s]", "tol", "fails", "first [s]", "")]
        for t in self.tracks:
            for w in [*t.envelope, *t.consistency, *t.mission]:
                if w.not_applied:
                    rows.append(
                        (t.id, w.name, f"not applied: {w.not_applied}", *[""] * 5, "NOT APPLIED")
                    )
                    continue
                if not math.isnan(w.residual):  # consistency: the residual, against its tol
                    worst = f"residual {w.residual:.3g}"
                elif math.isinf(w.margin):
                    worst = "margin inf"
                else:
                    worst = f"margin {w.margin:+.6g}"
                rows.append(
                    (
                        t.id,
                        w.name,
                        worst,
                        w.unit,
                        f"{w.t_s:.2f}",
                        f"{w.tol:.2g}",
                        str(w.count),
                        "" if math.isnan(w.first_t_s) else f"{w.first_t_s:.2f}",
                        "ok" if w.ok else "VIOLATION",
                    )
                )
        widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
        lines = [
            "  ".join(c.ljust(wd) for c, wd in zip(r, widths, strict=True)).rstrip() for r in rows
        ]
        lines.insert(1, "-" * len(lines[0]))
        n_bad = sum(not t.ok for t in self.tracks)
        skipped = sorted({w.name for t in self.tracks for w in t.mission if w.not_applied})
        if self.ok:
            verdict = (
                f"COMPLIANT: {len(self.tracks)} track(s), every sample inside its envelope, "
                "the plan consistent"
            )
        elif skipped:
            verdict = (
                f"NOT COMPLIANT: {n_bad} of {len(self.tracks)} track(s) fail or could not be "
                f"fully checked (not applied: {', '.join(skipped)})"
            )
        else:
            verdict = f"VIOLATION: {n_bad} of {len(self.tracks)} track(s) fail"
        return "\n".join([f"plan {self.source} (mission {self.mission})", *lines, verdict])


def _finite_or_none(x: float) -> float | None:
    return x if math.isfinite(x) else None
