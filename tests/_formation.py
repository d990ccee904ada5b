"""Helpers for the formation tests: missions built in code, plan checks, random missions."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from hypothesis import strategies as st

from planner.core.envelope import G0_MPS2, Envelope
from planner.core.frames import wrap_pi
from planner.core.plan import Plan
from planner.core.plan import inadmissible_samples as violations  # noqa: F401 (the tests import it)
from planner.core.spec import InitialState, MissionSpec, VehicleSpec, WindSpec
from planner.problems.rigid_formation.problem import FormationProblem


class AdversarialFormation(FormationProblem):
    """A formation whose team goal asks for random, often infeasible, rates every step."""

    def __init__(self, setup, seed: int) -> None:
        super().__init__(setup)
        self._rng = np.random.default_rng(seed)

    rejected = 0

    def finished(self, shared, step):
        return shared.t >= self.setup.duration_max - 1e-9  # fly the whole time, whatever

    def evaluate_all(self, agents, shared, candidates):
        masks = super().evaluate_all(agents, shared, candidates)
        self.rejected += int((~masks.all(axis=0)).sum())
        return masks

    def goal_rates(self, st):
        r = self._rng
        return (
            float(r.uniform(-3, 3) * self.a_lim),
            float(r.uniform(-3, 3) * self.beta_nom),
            float(r.uniform(-1, 3) * (self.gamma[0] if self.gamma else 0.0)),
        )


def make_spec(
    envs: list[Envelope],
    slots: np.ndarray,
    *,
    heading: float = 0.0,
    v0: float,
    waypoints: list[tuple[float, float]],
    dt: float,
    duration: float,
    cruise: float,
    acceptance: float,
    ref: tuple[float, float] = (0.0, 0.0),
    wind: tuple[float, float] | None = None,
    shapes: list[tuple[int, np.ndarray]] | None = None,
    up: float = 100.0,
) -> MissionSpec:
    """A MissionSpec with vehicles exactly at their slots (shapes[0] for a reconfiguration)."""
    n = len(envs)
    ids = [f"v{i}" for i in range(n)]
    first = shapes[0][1] if shapes else slots
    c, s = math.cos(heading), math.sin(heading)
    vehicles = []
    for i in range(n):
        a, b = first[i]
        vehicles.append(
            VehicleSpec(
                id=ids[i],
                sysid=i + 1,
                airframe="custom",
                envelope=envs[i],
                initial=InitialState(
                    north_m=ref[0] + a * c - b * s,
                    east_m=ref[1] + a * s + b * c,
                    up_m=up,
                    heading_rad=heading,
                    airspeed_mps=v0,
                ),
                link=f"udpout:127.0.0.1:{15000 + i}",
            )
        )

    def offs(sl: np.ndarray) -> dict[str, dict[str, float]]:
        return {
            ids[i]: {"forward_m": float(sl[i][0]), "right_m": float(sl[i][1])} for i in range(n)
        }

    task: dict[str, Any] = {
        "type": "reconfiguration" if shapes else "rigid_formation",
        "dt_s": dt,
        "duration_max_s": duration,
        "cruise_mps": cruise,
        "acceptance_radius_m": acceptance,
        "waypoints": [{"north_m": float(a), "east_m": float(b)} for a, b in waypoints],
    }
    if shapes:
        task["shapes"] = [{"from_waypoint": k, "offsets": offs(sl)} for k, sl in shapes]
    else:
        task["offsets"] = offs(slots)
    return MissionSpec(
        name="test",
        origin={"lat_deg": 47.0, "lon_deg": 8.0, "alt_m": 500.0},
        vehicles=tuple(vehicles),
        wind=WindSpec(*wind) if wind else None,
        task=task,
    )


def positions(plan: Plan) -> np.ndarray:
    """(samples, N, 2) north/east of every vehicle."""
    return np.stack([np.stack([v.track.north_m, v.track.east_m], 1) for v in plan.vehicles], 1)


def pair_distances(p: np.ndarray) -> np.ndarray:
    """(samples, pairs) distances between all vehicle pairs."""
    i, j = np.triu_indices(p.shape[1], 1)
    return np.hypot(*(p[:, i] - p[:, j]).transpose(2, 0, 1))


def rigid_residual(plan: Plan, slots: np.ndarray) -> float:
    """Largest |distance(i, j) - slot distance(i, j)| over samples and pairs, m."""
    d = pair_distances(positions(plan))
    i, j = np.triu_indices(slots.shape[0], 1)
    d0 = np.hypot(*(slots[i] - slots[j]).T)
    return float(np.max(np.abs(d - d0[None, :]))) if d.size else 0.0


def kinematic_errors(plan: Plan, wind: tuple[float, float] = (0.0, 0.0)) -> tuple[float, float]:
    """Consistency of each track with itself (the arrays are not independent numbers), as the
    largest fraction of the bounds any motion within the envelope satisfies (the bounds
    ``skyform verify`` uses; <= 1 is consistent):

    * position increments vs the trapezoid of airspeed * heading unit + wind, bound
      (accel_max + min(g tan bank_max, v_max^2 / r_min)) dt^2 / 4;
    * heading increments vs the trapezoid of the turn rates, bound turn_accel_max dt^2 / 4.
    """
    e_pos = 0.0
    e_head = 0.0
    for v in plan.vehicles:
        tr, env = v.track, v.envelope
        dt = np.diff(tr.t_s)
        h, sp, w = tr.heading_rad, tr.airspeed_mps, tr.turn_rate_rps
        vn = sp * np.cos(h) + wind[0]
        ve = sp * np.sin(h) + wind[1]
        dn = np.diff(tr.north_m) - 0.5 * (vn[1:] + vn[:-1]) * dt
        de = np.diff(tr.east_m) - 0.5 * (ve[1:] + ve[:-1]) * dt
        lateral = min(env.g_mps2 * math.tan(env.bank_max_rad), env.v_max_mps**2 / env.r_min_m)
        tol_p = (env.accel_max_mps2 + lateral) * dt**2 / 4 + 1e-6
        dh = wrap_pi(np.diff(h))
        tol_h = env.turn_accel_max_rps2 * dt**2 / 4 + 1e-9
        if dn.size:
            e_pos = max(e_pos, float(np.max(np.hypot(dn, de) / tol_p)))
            e_head = max(e_head, float(np.max(np.abs(dh - 0.5 * (w[1:] + w[:-1]) * dt) / tol_h)))
    return e_pos, e_head


@st.composite
def random_formation(draw: Any, reconfigure: bool = False, n_max: int = 20) -> MissionSpec:
    """A random feasible-start formation mission: 2..n_max vehicles, random envelopes
    (different per vehicle, sharing a speed band around the start speed), random slots,
    heading, position, waypoints, wind, sample period."""
    n = draw(st.integers(2, n_max))
    rnd = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    scale = draw(st.sampled_from([1.0, 10.0, 40.0]))  # robots ... light aircraft, m/s
    vs = draw(st.sampled_from([0.0, 0.2, 0.4, 0.6])) * scale * rnd.uniform(0.8, 1.0)
    vmin0 = max(1.2 * vs * draw(st.floats(1.0, 1.3)), 0.2 * scale)
    vmax0 = vmin0 * draw(st.floats(1.5, 2.5))
    v0 = draw(st.floats(vmin0 * 1.05, vmax0 * 0.95))
    envs = []
    for _ in range(n):
        vmin = vmin0 * rnd.uniform(0.9, 1.0)
        stall = min(vs * rnd.uniform(0.8, 1.0), vmin / 1.2)
        bank = math.radians(rnd.uniform(25, 70))
        r_turn = v0 * v0 / (G0_MPS2 * math.tan(bank))
        envs.append(
            Envelope(
                v_stall_mps=stall,
                v_min_mps=vmin,
                v_max_mps=vmax0 * rnd.uniform(1.0, 1.1),
                bank_max_rad=bank,
                r_min_m=max(r_turn * rnd.uniform(0.3, 1.5), 0.05 * v0),
                accel_max_mps2=rnd.uniform(0.01, 0.05) * vmax0,
                turn_accel_max_rps2=rnd.uniform(0.02, 0.5),
            )
        )
    d = v0 * draw(st.floats(0.05, 1.0))  # slot spacing, m (0.05 .. 1 s of flight)

    def lattice() -> np.ndarray:
        cells = rnd.choice(49, size=n, replace=False)
        g = np.stack([cells // 7 - 3, cells % 7 - 3], 1).astype(float) * d
        return g + rnd.uniform(-0.15, 0.15, g.shape) * d

    dt = draw(st.sampled_from([0.1, 0.25, 0.5, 1.0]))
    steps = draw(st.integers(40, 120)) if not reconfigure else draw(st.integers(100, 250))
    heading = draw(st.floats(-math.pi, math.pi))
    ref = (float(rnd.uniform(-1, 1) * 50 * d), float(rnd.uniform(-1, 1) * 50 * d))
    n_wp = draw(st.integers(1, 4))
    reach = v0 * steps * dt
    wps = [
        (ref[0] + float(rnd.uniform(-1, 1) * reach), ref[1] + float(rnd.uniform(-1, 1) * reach))
        for _ in range(n_wp)
    ]
    if reconfigure:  # reach waypoint 0 at once, so the first shape change starts at t = 0
        wps[0] = ref
    wind = None
    if draw(st.booleans()):
        wind = (float(rnd.uniform(-0.2, 0.2) * vmin0), float(rnd.uniform(-0.2, 0.2) * vmin0))
    shapes = None
    slots = lattice()
    if reconfigure:
        # shape k is the target once waypoint k-1 is reached (the last one after the last)
        shapes = [(0, slots)] + [(k, lattice()) for k in range(1, max(n_wp, 2))]
    return make_spec(
        envs,
        slots,
        heading=heading,
        v0=v0,
        waypoints=wps,
        dt=dt,
        duration=steps * dt,
        cruise=draw(st.floats(vmin0, vmax0)),
        acceptance=reach * 0.1 + d,
        ref=ref,
        wind=wind,
        shapes=shapes,
    )
