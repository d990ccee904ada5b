"""Nonlinear-programming receding-horizon baseline for the rigid formation (CasADi + IPOPT).

This is the approach seed 000 argues against, written the way it is usually done, so the
planner's cost can be measured against it on the same mission and the same limits:

* every member is a unicycle with state (north, east, heading, airspeed, turn rate) and controls
  (dV/dt, d omega/dt), held constant over a step; a virtual leader with the same model carries
  the formation frame;
* multiple shooting: the states at every node are decision variables, an RK4 step of the
  dynamics is an equality constraint between consecutive nodes;
* the members' envelope constraints at every node: speed band, stall floor with the level-turn
  load factor (V^4 >= (m Vs)^4 (1 + (V w / g)^2)), bank limit |V w| <= g tan(bank_max), radius
  limit r_min |w| <= V; the acceleration and turn-acceleration bounds are bounds on the controls;
* cost: squared slot error of every member relative to the leader (rigid formation), heading
  misalignment, the leader's velocity error to ``cruise`` towards the current waypoint, and a
  small control effort;
* horizon ``H`` steps (20 by default), solved every step, warm started from the previous
  solution shifted by one step (primal and dual), the first control applied.

CPU time is measured per solve with ``time.process_time``. Samples of every member are returned
so the caller checks them with :func:`planner.core.envelope.admissibility` (IPOPT only satisfies
inequality constraints to its tolerance, so small violations are expected and reported).

Run alone: ``python benchmarks/nlp_baseline.py [--n 4] [--steps 120]`` (c172p envelopes, square
formation at 50 m spacing, one 90 degree turn).
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from planner.core.envelope import Envelope, admissibility

# One thread for IPOPT's linear algebra: the planner runs on one core too, and extra BLAS
# threads only burn CPU on these small problems (measured: ~2x the CPU per solve at N = 16).
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

try:  # optional benchmark dependency (the `bench` extra)
    import casadi as ca
except ImportError:  # pragma: no cover - depends on the environment
    ca = None


@dataclass(frozen=True)
class FormationMission:
    """The rigid-formation mission, in plain numbers (what both planners are given).

    Attributes:
        envelopes: one per member.
        offsets_m: (N, 2) slots as (forward_m, right_m) in the structure frame.
        start: (north_m, east_m, heading_rad, airspeed_mps) of the structure reference point.
        waypoints_m: (W, 2) north/east of the reference point's path.
        cruise_mps: team-goal speed.
        acceptance_radius_m: waypoint acceptance radius.
        dt_s: step, s.
        duration_max_s: stop after this, s.
    """

    envelopes: list[Envelope]
    offsets_m: np.ndarray
    start: tuple[float, float, float, float]
    waypoints_m: np.ndarray
    cruise_mps: float
    acceptance_radius_m: float
    dt_s: float
    duration_max_s: float


@dataclass
class NlpResult:
    """Outcome of a receding-horizon NLP run.

    Attributes:
        t_s: sample times (steps + 1,).
        states: (steps + 1, N, 5) member states (north, east, heading, V, omega).
        leader: (steps + 1, 5) leader states.
        cpu_s: CPU seconds per solve (the first one is the cold start).
        statuses: IPOPT return status per solve.
        slot_error_m: largest member slot error per sample, m.
        reached: waypoints reached.
    """

    t_s: np.ndarray
    states: np.ndarray
    leader: np.ndarray
    cpu_s: list[float] = field(default_factory=list)
    statuses: list[str] = field(default_factory=list)
    slot_error_m: np.ndarray = field(default_factory=lambda: np.zeros(0))
    reached: int = 0

    @property
    def failed_solves(self) -> int:
        """Solves IPOPT did not report as successful."""
        return sum(
            s not in ("Solve_Succeeded", "Solved_To_Acceptable_Level") for s in self.statuses
        )

    def violations(self, envelopes: list[Envelope], tol: float = 1e-9) -> tuple[int, int]:
        """(inadmissible samples, total samples) over all members, by planner.core.envelope."""
        bad = 0
        total = 0
        for i, env in enumerate(envelopes):
            adm = admissibility(env, self.t_s, self.states[:, i, 3], self.states[:, i, 4], tol)
            bad += int(np.count_nonzero(~adm.ok))
            total += adm.ok.size
        return bad, total


def _rk4(f, x, u, dt: float):  # CasADi symbolic or numpy
    k1 = f(x, u)
    k2 = f(x + 0.5 * dt * k1, u)
    k3 = f(x + 0.5 * dt * k2, u)
    k4 = f(x + dt * k3, u)
    return x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)


def _unicycle_np(x: np.ndarray, u: np.ndarray) -> np.ndarray:
    return np.array([x[3] * math.cos(x[2]), x[3] * math.sin(x[2]), x[4], u[0], u[1]])


class NlpFormationPlanner:
    """Receding-horizon NLP for the rigid formation (see the module docstring)."""

    def __init__(
        self,
        mission: FormationMission,
        horizon: int = 20,
        w_slot: float = 1.0,
        w_goal: float = 1.0,
        w_heading: float = 100.0,
        w_effort: float = 1.0,
        max_iter: int = 200,
    ) -> None:
        if ca is None:
            raise RuntimeError("casadi is not installed (pip install 'skyform[bench]')")
        self.m = mission
        self.H = horizon
        n = len(mission.envelopes)
        self.N = n
        self.n_agents = n + 1  # leader first
        dt = mission.dt_s
        H = horizon
        A = self.n_agents
        envs = mission.envelopes
        lead_vmin = min(e.v_min_mps for e in envs)
        lead_vmax = max(e.v_max_mps for e in envs)
        lead_w = max(e.omega_max_rps for e in envs)
        lead_a = max(e.accel_max_mps2 for e in envs)
        lead_al = max(e.turn_accel_max_rps2 for e in envs)

        xs = ca.SX.sym("x", 5)
        us = ca.SX.sym("u", 2)
        f = ca.Function(
            "f",
            [xs, us],
            [ca.vertcat(xs[3] * ca.cos(xs[2]), xs[3] * ca.sin(xs[2]), xs[4], us[0], us[1])],
        )
        step = ca.Function("F", [xs, us], [_rk4(f, xs, us, dt)])

        X = ca.SX.sym("X", 5 * A, H)  # nodes 1..H
        U = ca.SX.sym("U", 2 * A, H)  # controls over steps 0..H-1
        P = ca.SX.sym("P", 5 * A + 2)  # current states, then the leader's desired velocity
        x0 = P[: 5 * A]
        vdes = P[5 * A :]
        g_list = []
        lbg: list[float] = []
        ubg: list[float] = []
        cost = 0
        off = mission.offsets_m
        for k in range(H):
            prev = x0 if k == 0 else X[:, k - 1]
            for a in range(A):
                xa = X[5 * a : 5 * a + 5, k]
                ua = U[2 * a : 2 * a + 2, k]
                g_list.append(xa - step(prev[5 * a : 5 * a + 5], ua))
                lbg += [0.0] * 5
                ubg += [0.0] * 5
            lead = X[0:5, k]
            ln, le, lh, lv = lead[0], lead[1], lead[2], lead[3]
            ch, sh = ca.cos(lh), ca.sin(lh)
            cost += w_goal * ((lv * ch - vdes[0]) ** 2 + (lv * sh - vdes[1]) ** 2)
            for i in range(n):
                xi = X[5 * (i + 1) : 5 * (i + 2), k]
                fwd, right = float(off[i, 0]), float(off[i, 1])
                sn = ln + fwd * ch - right * sh
                se = le + fwd * sh + right * ch
                cost += w_slot * ((xi[0] - sn) ** 2 + (xi[1] - se) ** 2)
                cost += w_heading * (1 - ca.cos(xi[2] - lh))
                env = envs[i]
                v, w = xi[3], xi[4]
                vs = env.stall_margin * env.v_stall_mps
                if vs > 0:  # stall with load factor, scaled by (m Vs)^4
                    g_list.append((v / vs) ** 4 - 1 - (v * w / env.g_mps2) ** 2)
                    lbg.append(0.0)
                    ubg.append(ca.inf)
                lim = env.g_mps2 * math.tan(env.bank_max_rad)
                g_list.append(v * w)  # bank limit on the lateral acceleration
                lbg.append(-lim)
                ubg.append(lim)
                g_list.append(ca.vertcat(env.r_min_m * w - v, -env.r_min_m * w - v))  # radius
                lbg += [-ca.inf, -ca.inf]
                ubg += [0.0, 0.0]
            for a in range(A):
                ua = U[2 * a : 2 * a + 2, k]
                e = envs[a - 1] if a else None
                amax = e.accel_max_mps2 if e else lead_a
                almax = e.turn_accel_max_rps2 if e else lead_al
                cost += w_effort * ((ua[0] / amax) ** 2 + (ua[1] / almax) ** 2)

        # variable layout: vec(X) then vec(U), column-major as CasADi reshapes
        xl = np.empty((5 * A, H))
        xu = np.empty((5 * A, H))
        for a in range(A):
            e = envs[a - 1] if a else None
            vmin, vmax = (e.v_min_mps, e.v_max_mps) if e else (lead_vmin, lead_vmax)
            wmax = e.omega_max_rps if e else lead_w
            xl[5 * a : 5 * a + 5, :] = np.array([[-np.inf], [-np.inf], [-np.inf], [vmin], [-wmax]])
            xu[5 * a : 5 * a + 5, :] = np.array([[np.inf], [np.inf], [np.inf], [vmax], [wmax]])
        ul = np.empty((2 * A, H))
        uu = np.empty((2 * A, H))
        for a in range(A):
            e = envs[a - 1] if a else None
            amax = e.accel_max_mps2 if e else lead_a
            almax = e.turn_accel_max_rps2 if e else lead_al
            ul[2 * a : 2 * a + 2, :] = np.array([[-amax], [-almax]])
            uu[2 * a : 2 * a + 2, :] = np.array([[amax], [almax]])
        self.lbx = np.concatenate([xl.ravel(order="F"), ul.ravel(order="F")])
        self.ubx = np.concatenate([xu.ravel(order="F"), uu.ravel(order="F")])
        self.lbg = np.array(lbg, dtype=float)
        self.ubg = np.array(ubg, dtype=float)
        z = ca.vertcat(ca.reshape(X, -1, 1), ca.reshape(U, -1, 1))
        nlp = {"x": z, "f": cost, "g": ca.vertcat(*g_list), "p": P}
        opts = {
            "ipopt.print_level": 0,
            "print_time": False,
            "ipopt.max_iter": max_iter,
            "ipopt.sb": "yes",
        }
        self.solver = ca.nlpsol("nlp", "ipopt", nlp, opts)
        warm = dict(opts)
        warm.update(
            {
                "ipopt.warm_start_init_point": "yes",
                "ipopt.warm_start_bound_push": 1e-6,
                "ipopt.warm_start_mult_bound_push": 1e-6,
                "ipopt.mu_init": 1e-4,
            }
        )
        self.warm_solver = ca.nlpsol("nlpw", "ipopt", nlp, warm)
        self.nx = 5 * A * H

    def _shift(self, z: np.ndarray) -> np.ndarray:
        """The previous solution moved one step ahead (last node/control repeated)."""
        A, H = self.n_agents, self.H
        X = z[: self.nx].reshape((5 * A, H), order="F")
        U = z[self.nx :].reshape((2 * A, H), order="F")
        X = np.concatenate([X[:, 1:], X[:, -1:]], axis=1)
        U = np.concatenate([U[:, 1:], np.zeros((2 * A, 1))], axis=1)
        return np.concatenate([X.ravel(order="F"), U.ravel(order="F")])

    def _initial_guess(self, x0: np.ndarray) -> np.ndarray:
        """Hold the current speed and heading over the horizon (cold start)."""
        A, H, dt = self.n_agents, self.H, self.m.dt_s
        X = np.empty((5 * A, H))
        for a in range(A):
            s = x0[5 * a : 5 * a + 5].copy()
            s[4] = 0.0
            for k in range(H):
                s = _rk4(_unicycle_np, s, np.zeros(2), dt)
                X[5 * a : 5 * a + 5, k] = s
        return np.concatenate([X.ravel(order="F"), np.zeros(2 * A * H)])

    def run(self, max_steps: int | None = None) -> NlpResult:
        """Plan until the last waypoint is reached, the time limit, or ``max_steps``."""
        m = self.m
        A, n = self.n_agents, self.N
        dt = m.dt_s
        steps_limit = round(m.duration_max_s / dt)
        if max_steps is not None:
            steps_limit = min(steps_limit, max_steps)
        n0, e0, h0, v0 = m.start
        ch, sh = math.cos(h0), math.sin(h0)
        x = np.zeros(5 * A)
        x[0:5] = [n0, e0, h0, v0, 0.0]
        for i in range(n):
            fwd, right = m.offsets_m[i]
            x[5 * (i + 1) : 5 * (i + 2)] = [
                n0 + fwd * ch - right * sh,
                e0 + fwd * sh + right * ch,
                h0,
                v0,
                0.0,
            ]
        wps = np.asarray(m.waypoints_m, dtype=float)
        wp = 0
        hist = [x.copy()]
        res = NlpResult(np.zeros(0), np.zeros(0), np.zeros(0))
        z = None
        lam_x = lam_g = None
        for _ in range(steps_limit):
            d = wps[wp] - x[0:2]
            dist = float(np.hypot(*d))
            if dist < m.acceptance_radius_m:
                wp += 1
                res.reached = wp
                if wp >= len(wps):
                    break
                d = wps[wp] - x[0:2]
                dist = float(np.hypot(*d))
            vdes = m.cruise_mps * d / max(dist, 1e-9)
            p = np.concatenate([x, vdes])
            c0 = time.process_time()
            if z is None:
                sol = self.solver(
                    x0=self._initial_guess(x),
                    p=p,
                    lbx=self.lbx,
                    ubx=self.ubx,
                    lbg=self.lbg,
                    ubg=self.ubg,
                )
                stats = self.solver.stats()
            else:
                sol = self.warm_solver(
                    x0=self._shift(z),
                    lam_x0=lam_x,
                    lam_g0=lam_g,
                    p=p,
                    lbx=self.lbx,
                    ubx=self.ubx,
                    lbg=self.lbg,
                    ubg=self.ubg,
                )
                stats = self.warm_solver.stats()
            res.cpu_s.append(time.process_time() - c0)
            res.statuses.append(str(stats.get("return_status", "?")))
            z = np.asarray(sol["x"]).ravel()
            lam_x = np.asarray(sol["lam_x"]).ravel()
            lam_g = np.asarray(sol["lam_g"]).ravel()
            u0 = z[self.nx : self.nx + 2 * A]
            nxt = np.empty_like(x)
            for a in range(A):
                # the first control is applied to the model itself (clipped to its bounds, as an
                # autopilot would), so the recorded samples are what the vehicles would fly
                ua = np.clip(
                    u0[2 * a : 2 * a + 2],
                    self.lbx[self.nx + 2 * a : self.nx + 2 * a + 2],
                    self.ubx[self.nx + 2 * a : self.nx + 2 * a + 2],
                )
                nxt[5 * a : 5 * a + 5] = _rk4(_unicycle_np, x[5 * a : 5 * a + 5], ua, dt)
            x = nxt
            hist.append(x.copy())
        arr = np.array(hist).reshape(len(hist), A, 5)
        res.t_s = np.arange(len(hist)) * dt
        res.leader = arr[:, 0, :]
        res.states = arr[:, 1:, :]
        lead = res.leader
        ch, sh = np.cos(lead[:, 2]), np.sin(lead[:, 2])
        err = np.zeros(len(hist))
        for i in range(n):
            fwd, right = m.offsets_m[i]
            sn = lead[:, 0] + fwd * ch - right * sh
            se = lead[:, 1] + fwd * sh + right * ch
            err = np.maximum(err, np.hypot(res.states[:, i, 0] - sn, res.states[:, i, 1] - se))
        res.slot_error_m = err
        return res


def default_mission(n: int = 4, dt_s: float = 0.5, spacing_m: float = 50.0) -> FormationMission:
    """c172p members on a square grid (``spacing_m``), one 90 degree turn, 40 m/s cruise."""
    from planner.core.airframes import airframe

    env = airframe("c172p").envelope
    side = math.ceil(math.sqrt(n))
    offs = np.array(
        [(-(k // side) * spacing_m, (k % side - (side - 1) / 2) * spacing_m) for k in range(n)]
    )
    return FormationMission(
        envelopes=[env] * n,
        offsets_m=offs,
        start=(0.0, 0.0, 0.0, 40.0),
        waypoints_m=np.array([[2000.0, 0.0], [2000.0, 2000.0]]),
        cruise_mps=40.0,
        acceptance_radius_m=150.0,
        dt_s=dt_s,
        duration_max_s=600.0,
    )


def summarise(res: NlpResult, envelopes: list[Envelope]) -> dict[str, float]:
    """CPU per step (cold, warm median, warm p95), violations and slot error of a run."""
    warm = res.cpu_s[1:] or res.cpu_s
    bad, total = res.violations(envelopes)
    bad6, _ = res.violations(envelopes, tol=1e-6)
    q = np.percentile(warm, 95) if warm else math.nan
    sim = float(res.t_s[-1]) if res.t_s.size else 0.0
    return {
        "steps": len(res.cpu_s),
        "sim_s": sim,
        "cold_ms": 1e3 * res.cpu_s[0] if res.cpu_s else math.nan,
        "median_ms": 1e3 * statistics.median(warm) if warm else math.nan,
        "p95_ms": 1e3 * float(q),
        "cpu_s": float(sum(res.cpu_s)),
        "rtf": sim / max(sum(res.cpu_s), 1e-12),
        "violating_samples": bad,
        "violating_samples_tol1e-6": bad6,
        "samples": total,
        "failed_solves": res.failed_solves,
        "max_slot_error_m": float(np.max(res.slot_error_m)) if res.slot_error_m.size else 0.0,
        "reached": res.reached,
    }


def main(argv: list[str] | None = None) -> int:
    """Run the baseline alone on the default mission and print its figures."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=4, help="formation members")
    ap.add_argument("--steps", type=int, default=None, help="stop after this many steps")
    ap.add_argument("--horizon", type=int, default=20)
    ap.add_argument("--dt", type=float, default=0.5)
    args = ap.parse_args(argv)
    if ca is None:
        print("nlp_baseline: skipped: casadi is not installed (pip install 'skyform[bench]')")
        return 0
    mission = default_mission(args.n, args.dt)
    planner = NlpFormationPlanner(mission, horizon=args.horizon)
    res = planner.run(args.steps)
    s = summarise(res, mission.envelopes)
    for k, v in s.items():
        print(f"{k:>26}: {v:.4g}" if isinstance(v, float) else f"{k:>26}: {v}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
