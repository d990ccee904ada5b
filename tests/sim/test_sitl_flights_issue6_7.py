"""Closed-loop JSBSim SITL flights of the issue 6 / 7 examples (circular, corridor,
leader-follower with a cut link, mixed fleet), each planned, verified and flown through the
bridge over UDP loopback with :func:`mission.flight.fly_sim`, judged by :mod:`mission.report`.

One flight per module-scoped fixture (lock step, as fast as the machine goes); the assertions
are on the simulator's own states (flown compliance), the setpoints actually sent, and the
geometry each mission type promises: separation on the orbits, the corridor's path-dependent
bounds, the leader-follower reassignment after the leader's link is cut and the lost vehicle's
loiter.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from autopilot_bridge.ardupilot import LOITER_FACTOR_FLOOR
from mission.flight import FlightOptions, FlightRecord, fly_sim
from mission.report import FlightReport, build_report
from mission.schema import load_mission
from mission.verify.plan import verify_plan
from planner.core.frames import wrap_pi
from planner.core.loiter import safe_loiter_plan
from planner.core.plan import Plan
from planner.engine.registry import plan_mission

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


class Flight:
    """A planned and flown example with its report."""

    def __init__(self, name: str, duration_s: float, tmp: Path, **kw: Any) -> None:
        self.spec = load_mission(EXAMPLES / f"{name}.yaml")
        self.plan: Plan = plan_mission(self.spec)
        self.verdict = verify_plan(self.plan)
        self.rec: FlightRecord = fly_sim(
            self.spec, self.plan, tmp / "flight.tlog", FlightOptions(duration_s=duration_s, **kw)
        )
        self.rep: FlightReport = build_report(self.rec)

    def flown(self, vid: str) -> dict[str, np.ndarray]:
        """The simulator's states of one vehicle as arrays."""
        st = self.rec.flown[vid]
        return {
            k: np.array([getattr(s, k) for s in st], dtype=float)
            for k in ("t_s", "north_m", "east_m", "up_m", "heading_rad", "roll_rad")
        }

    def pos(self) -> tuple[np.ndarray, np.ndarray]:
        """(t, positions (K, N, 3)) of every vehicle on the common sample grid."""
        ids = [v.id for v in self.spec.vehicles]
        fl = [self.flown(v) for v in ids]
        k = min(len(f["t_s"]) for f in fl)
        t = fl[0]["t_s"][:k]
        for f in fl:
            assert np.allclose(f["t_s"][:k], t)  # one sampler for the whole fleet
        p = np.stack(
            [np.stack([f["north_m"][:k], f["east_m"][:k], f["up_m"][:k]], -1) for f in fl], 1
        )
        return t, p


def _fly(tmp_path_factory: pytest.TempPathFactory, name: str, duration_s: float, **kw: Any):
    return Flight(name, duration_s, tmp_path_factory.mktemp(name), **kw)


def _min_pair_distance(p: np.ndarray, members: list[int] | None = None) -> float:
    idx = list(range(p.shape[1])) if members is None else members
    best = math.inf
    for a in range(len(idx)):
        for b in range(a + 1, len(idx)):
            d = np.linalg.norm(p[:, idx[a]] - p[:, idx[b]], axis=1)
            best = min(best, float(d.min()))
    return best


def _assert_compliant(f: Flight, vids: list[str] | None = None) -> None:
    """Flown compliance of every (or the listed) vehicle, every setpoint admissible."""
    for v in f.rep.vehicles:
        if vids is not None and v.id not in vids:
            continue
        assert v.compliance.compliant, (v.id, v.compliance.violated, v.compliance.lines())
        assert v.setpoints_ok, (v.id, v.setpoints_bad, v.worst)


def _assert_clean_run(f: Flight, t_end: float) -> None:
    assert f.verdict.ok, "the plan does not verify"
    assert f.rec.t_end_s >= t_end - 0.05
    assert not f.rec.prepare_errors
    assert f.rec.stale_ticks == 0
    # the simulator flew every vehicle from plan t = 0
    for vid, st in f.rec.flown.items():
        assert st[0].t_s == pytest.approx(0.0, abs=0.06), vid


# --------------------------------------------------------------------------------------------
# circular formation (issue 6): two concentric orbits, 100 m separation guaranteed
# --------------------------------------------------------------------------------------------
CIRC_S = 740.0  # the plan's last join completes at 718 s (vehicle e, outer orbit)


@pytest.fixture(scope="module")
def circular(tmp_path_factory):
    return _fly(tmp_path_factory, "circular_c172p_6", CIRC_S)


def test_circular_flies_compliant(circular):
    _assert_clean_run(circular, CIRC_S)
    _assert_compliant(circular)
    assert circular.rep.compliant and circular.rep.exit_code == 0
    assert not circular.rec.losses


def test_circular_flown_separation_and_formation(circular):
    """The mission's 100 m separation holds on the simulator's states (the plan keeps >= 128 m,
    the trackers' errors must not eat the rest), and the flight follows the plan in its wind
    (the tracker steers the plan's ground course, not its air heading: with the heading the
    cross-track error swung +-20 m once per orbit and the formation RMS was 10.6 m)."""
    _, p = circular.pos()
    need = float(circular.spec.task["min_separation_m"])
    assert _min_pair_distance(p) >= need
    assert circular.rep.formation_settled_rms_m < 4.0
    assert circular.rep.formation.max_abs_m < 40.0


def test_circular_every_vehicle_joins_and_holds_its_slot_and_direction(circular):
    """Every vehicle joins its slot within the flight; from its join on, its flown bearing about
    the centre is its slot's (phase error) and it flies its orbit's direction."""
    circ = circular.plan.extras["circular"]
    for orbit in circ["orbits"]:
        for vid, off in orbit["members"].items():
            t_join = circ["vehicles"][vid]["joined_t_s"]
            assert t_join is not None and t_join <= CIRC_S - 15.0, vid
            f = circular.flown(vid)
            late = f["t_s"] >= t_join
            assert late.sum() >= 20, vid
            z = f["north_m"][late] + 1j * f["east_m"][late]
            want = orbit["phase0_rad"] + off + orbit["rate_rps"] * f["t_s"][late]
            phase_err = np.asarray(wrap_pi(np.angle(z) - want))
            assert float(np.max(np.abs(phase_err))) < math.radians(2.0), vid  # 31 m at 900 m
            assert np.all(np.abs(np.abs(z) - orbit["radius_m"]) < 40.0), vid
            turn = np.diff(np.unwrap(np.angle(z)))
            assert np.all(np.sign(turn) == np.sign(orbit["rate_rps"])), vid


# --------------------------------------------------------------------------------------------
# constraint corridor (issue 7.1): through the gap, every path-dependent bound on flown states
# --------------------------------------------------------------------------------------------
CORR_S = 125.0  # the gap (s = 3000..4500 m) is flown from ~75 s to ~112 s


@pytest.fixture(scope="module")
def corridor(tmp_path_factory):
    return _fly(tmp_path_factory, "corridor_c172p_4", CORR_S)


def test_corridor_flies_compliant(corridor):
    _assert_clean_run(corridor, CORR_S)
    _assert_compliant(corridor)
    assert corridor.rep.compliant and not corridor.rec.losses
    assert corridor.rep.formation_settled_rms_m < 5.0


def _knots(knots: list[dict[str, float]], key: str, s: np.ndarray) -> np.ndarray:
    return np.interp(s, [k["s_m"] for k in knots], [k[key] for k in knots])


def test_corridor_bounds_hold_on_the_flown_states(corridor):
    """Distance to each vehicle's own path and every bounded neighbour distance, on the
    simulator's states, at the plan's path parameter s(t) of the sample time (the trackers hold
    the planned timing; the bounds vary over hundreds of metres of s)."""
    cor = corridor.plan.extras["corridor"]
    ref_t = np.asarray(cor["reference"]["t_s"])
    ref_s = np.asarray(cor["reference"]["s_m"])
    t, p = corridor.pos()
    s = np.interp(t, ref_t, ref_s)
    assert s[-1] > 4500.0  # through the gap and out of it
    ids = [v.id for v in corridor.spec.vehicles]
    worst_c = math.inf
    for k, vid in enumerate(ids):
        pts = np.array([[w["north_m"], w["east_m"]] for w in cor["paths"][vid]])
        d = np.full(len(t), np.inf)
        for j in range(len(pts) - 1):
            a, b = pts[j], pts[j + 1]
            seg = b - a
            u = ((p[:, k, 0] - a[0]) * seg[0] + (p[:, k, 1] - a[1]) * seg[1]) / float(seg @ seg)
            u = np.maximum(u, 0.0) if j == len(pts) - 2 else np.clip(u, 0.0, 1.0)
            d = np.minimum(
                d, np.hypot(p[:, k, 0] - a[0] - u * seg[0], p[:, k, 1] - a[1] - u * seg[1])
            )
        width = _knots(cor["bounds"]["corridor_by_vehicle"][vid], "half_width_m", s)
        worst_c = min(worst_c, float(np.min(width - d)))
    worst_s = math.inf
    in_gap = (s >= 3100.0) & (s <= 4400.0)  # the example's narrow stretch: [20, 40] m
    narrow = []  # flown distances in the gap of the pairs whose band is at most 40 m there
    for sp in cor["bounds"]["spacing"]:
        i, j = (ids.index(x) for x in sp["between"])
        d = np.hypot(p[:, i, 0] - p[:, j, 0], p[:, i, 1] - p[:, j, 1])
        lo = _knots(sp["knots"], "min_m", s)
        hi = _knots(sp["knots"], "max_m", s)
        worst_s = min(worst_s, float(np.min(d - lo)), float(np.min(hi - d)))
        if in_gap.any() and float(hi[in_gap].max()) <= 40.0:
            narrow.append((float(d[0]), float(d[in_gap].max())))
    assert worst_c >= 0.0 and worst_s >= 0.0, (worst_c, worst_s)
    # the line abreast really closed up from 60 m to at most 40 m through the gap
    assert in_gap.sum() > 100 and len(narrow) >= 3, narrow
    assert all(d0 > 55.0 and dg <= 40.0 for d0, dg in narrow), narrow


# --------------------------------------------------------------------------------------------
# mixed fleet (issue 7.3): J3Cub + two Skywalker X8 in one formation
# --------------------------------------------------------------------------------------------
MIX_S = 100.0


@pytest.fixture(scope="module")
def mixed(tmp_path_factory):
    return _fly(tmp_path_factory, "mixed_fleet_3", MIX_S)


def test_mixed_fleet_flies_compliant(mixed):
    _assert_clean_run(mixed, MIX_S)
    assert {v.airframe for v in mixed.spec.vehicles} == {"J3Cub", "skywalker_x8"}
    _assert_compliant(mixed)
    assert mixed.rep.compliant and not mixed.rec.losses
    assert mixed.rep.formation_settled_rms_m < 8.0
    # each airframe flown inside its own limits: the Cub's narrow speed band is the team's
    cub = next(v for v in mixed.rep.vehicles if v.id == "cub")
    assert cub.compliance.checks["stall_speed"].worst_margin > 0.0


# --------------------------------------------------------------------------------------------
# leader-follower (issue 7.2): the leader's link is cut at 120 s (the mission's schedule)
# --------------------------------------------------------------------------------------------
LF_S = 185.0  # the lost vehicle has settled on its loiter circle ~40 s after the loss
T_CUT = 120.0


@pytest.fixture(scope="module")
def leader_follower(tmp_path_factory):
    return _fly(tmp_path_factory, "leader_follower_c172p_5", LF_S)


def test_lf_link_cut_detected_and_loitered(leader_follower):
    rec = leader_follower.rec
    _assert_clean_run(leader_follower, LF_S)
    assert rec.link_cuts == {"a": T_CUT}
    (ev,) = rec.losses
    assert ev.vehicle == "a" and ev.kind == "telemetry" and ev.loitered
    assert 1.35 <= ev.vehicle_t_s - T_CUT < 2.0  # the failsafe's 1.5 s on the vehicle clock
    assert leader_follower.rep.unexpected_losses == []
    # no setpoint went to a after the bridge declared it lost
    assert max(leader_follower.rec.commands["a"].t_s) < ev.vehicle_t_s + 1e-6


def test_lf_reassigns_a_new_graph_without_the_lost_leader(leader_follower):
    ids = [v.id for v in leader_follower.spec.vehicles]
    graphs = leader_follower.rec.graphs
    first = graphs[0]
    assert first["root"] == "a" and first["t_s"] < 5.0
    assert all(first["vehicles"][v]["mode"] in ("sb", "ss") for v in ids[1:])
    ev = leader_follower.rec.losses[0]
    after = [g for g in graphs if g["t_s"] >= ev.vehicle_t_s - 1e-6]
    assert after and after[0]["t_s"] == pytest.approx(ev.vehicle_t_s, abs=0.11)
    g = after[-1]
    assert g["root"] in ids[1:]
    assert g["vehicles"]["a"]["mode"] == "lost"
    for v in ids[1:]:
        if v != g["root"]:
            assert g["vehicles"][v]["mode"] in ("sb", "ss")
            assert "a" not in g["vehicles"][v]["leaders"]
    # until the loss, nobody was reassigned away from a as the root
    assert all(gg["root"] == "a" for gg in graphs if gg["t_s"] < ev.vehicle_t_s - 1e-6)


def test_lf_rest_re_form_without_envelope_violation(leader_follower):
    """b..e fly compliantly through the whole flight, the cut and the reassignment included,
    and close on their slots (about the virtual leader) after re-forming under the new graph."""
    f = leader_follower
    rest = ["b", "c", "d", "e"]
    _assert_compliant(f, rest)
    _, p = f.pos()
    assert _min_pair_distance(p) >= float(f.spec.task["min_separation_m"])  # a included
    # the report's formation error is over the vehicles still in formation
    assert f.rep.formation is not None and all("a" not in pr for pr in f.rep.formation.pairs)
    assert f.rep.formation_rms_m < 5.0 and f.rep.formation_settled_rms_m < 5.0
    for vid in rest:
        c = f.rec.commands[vid].arrays()
        err = np.hypot(c["along_m"], c["cross_m"])
        tail = c["t_s"] >= LF_S - 15.0
        assert float(err[tail].max()) < 20.0, (vid, float(err[tail].max()))


def test_lf_lost_vehicle_loiters(leader_follower):
    """a, lost, flies the bridge failsafe's DO_REPOSITION loiter: a clockwise circle of the
    failsafe's radius, joined on a tangent a few seconds past where it was lost (the centre is
    about a radius from the loss point, not on it)."""
    f = leader_follower
    ev = f.rec.losses[0]
    a = f.flown("a")
    r = safe_loiter_plan(f.spec.vehicles[0].envelope, 40.0, LOITER_FACTOR_FLOOR).radius_m
    late = a["t_s"] >= ev.vehicle_t_s + 20.0
    assert late.sum() > 600
    n, e = a["north_m"][late], a["east_m"][late]
    # algebraic circle fit: n^2 + e^2 = 2 cn n + 2 ce e + c
    m = np.stack([2 * n, 2 * e, np.ones_like(n)], 1)
    (cn, ce, c), *_ = np.linalg.lstsq(m, n * n + e * e, rcond=None)
    radius = math.sqrt(c + cn * cn + ce * ce)
    assert radius == pytest.approx(r, rel=0.05)
    assert float(np.max(np.abs(np.hypot(n - cn, e - ce) - radius))) < 0.05 * r
    d_loss = math.hypot(cn - ev.position_m[0], ce - ev.position_m[1])
    assert 0.95 * r <= d_loss <= math.hypot(r, 40.0 * 8.0), (d_loss, r)
    assert np.all(a["roll_rad"][late] > math.radians(15.0))  # turning right, all the time
    assert np.all(np.abs(a["up_m"][late] - ev.position_m[2]) < 15.0)


def test_lf_lost_vehicle_loiter_is_compliant_too(leader_follower):
    """The lost vehicle's flight, the autopilot's own loiter entry included, stays inside its
    envelope: the failsafe's tangent entry never asks the autopilot for its roll limit, which
    at 40 m/s would be a circle tighter than the c172p's r_min (35 deg: 233 m < 250 m)."""
    res = next(v for v in leader_follower.rep.vehicles if v.id == "a")
    assert res.compliance.compliant, (res.compliance.violated, res.compliance.lines())
    assert res.setpoints_ok
    assert leader_follower.rep.compliant and leader_follower.rep.exit_code == 0
    d = leader_follower.rep.to_dict()
    assert d["compliant"] is True and d["link_cuts"] == {"a": 120.0}
    roots = [g["root"] for g in json.loads(json.dumps(d))["control_graphs"]]
    assert roots[0] == "a" and roots[-1] != "a"


def test_link_cuts_come_from_the_mission_unless_given():
    from mission.controllers import link_cuts

    spec = load_mission(EXAMPLES / "leader_follower_c172p_5.yaml")
    assert link_cuts(spec, None) == {"a": 120.0}  # the mission's scheduled loss
    assert link_cuts(spec, {}) == {}  # explicitly none
    assert link_cuts(spec, {"c": 30}) == {"c": 30.0}
    with pytest.raises(ValueError, match="unknown vehicle id 'z'"):
        link_cuts(spec, {"z": 1.0})
    with pytest.raises(ValueError, match="finite and >= 0"):
        link_cuts(spec, {"b": -1.0})
    assert link_cuts(load_mission(EXAMPLES / "corridor_c172p_4.yaml"), None) == {}


def test_cut_link_option_on_a_tracked_formation(tmp_path):
    """``FlightOptions.cut_links`` on a tracker-flown mission: the cut vehicle is declared lost
    by the telemetry failsafe and loiters inside its envelope, the others fly on; the flight is
    compliant, and the loss is expected (listed, not a violation)."""
    f = Flight("formation_c172p_4", 45.0, tmp_path, cut_links={"d": 10.0})
    assert f.rec.link_cuts == {"d": 10.0}
    (ev,) = f.rec.losses
    assert ev.vehicle == "d" and ev.kind == "telemetry" and ev.loitered
    assert 1.35 <= ev.vehicle_t_s - 10.0 < 2.0
    _assert_compliant(f)
    assert f.rep.compliant and f.rep.unexpected_losses == []
    assert all("d" not in pr for pr in f.rep.formation.pairs)
    assert f.rep.formation_rms_m < 5.0
    assert max(f.rec.commands["d"].t_s) < ev.vehicle_t_s + 1e-6
    assert min(len(f.rec.commands[v].t_s) for v in "abc") > 400  # 10 Hz to the end


@pytest.mark.parametrize("w", [0.0, 0.05, -0.08])
def test_tangent_loiter_centre_puts_the_dead_reckoned_vehicle_on_the_circle(w):
    from planner.core.loiter import tangent_loiter_centre

    n0, e0, chi0, v, r, ahead = 100.0, -50.0, 0.7, 40.0, 325.0, 6.0
    cn, ce = tangent_loiter_centre(n0, e0, chi0, v, w, r, ahead)
    # integrate the steady turn independently
    ts = np.linspace(0.0, ahead, 6001)
    chi = chi0 + w * ts
    n = n0 + np.trapezoid(v * np.cos(chi), ts)
    e = e0 + np.trapezoid(v * np.sin(chi), ts)
    assert math.hypot(n - cn, e - ce) == pytest.approx(r, abs=1e-3)
    # the centre is on the right of the course there: a clockwise circle tangent to it
    bearing_to_centre = math.atan2(ce - e, cn - n)
    assert float(wrap_pi(bearing_to_centre - chi[-1])) == pytest.approx(math.pi / 2, abs=1e-6)
