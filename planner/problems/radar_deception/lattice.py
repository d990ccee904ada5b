"""The local backup of a radar-deception UAV: an exact integer lattice for lam' and lam''.

Each UAV's own control is the jerk ``d^3 lam / dt^3`` in {-J, 0, +J}.  On the lattice below
its state is two integers and :func:`steer` is the backup law that brings ``(lam', lam'')`` to
(0, 0) exactly; :class:`LocalBackup` memoises its tails (every later state's tail is a suffix).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

BoolArray = NDArray[np.bool_]

# --- the local (per-UAV) state: lam and an exact integer lattice for lam', lam'' ----------
#
# lam''' (the local control) is J * j with j in {-1, 0, +1} held over a step, so lam'' is
# continuous (the UAV's acceleration, hence its turn rate, never jumps).  With lam'' = n2 * q2,
# q2 = J dt and lam' = n1 * q1, q1 = J dt^2 / 2, one step is the integer map
#     n2' = n2 + j,    n1' = n1 + 2 n2 + j
# (exact).  n1 + n2 mod 2 is invariant and the start (0, 0) is even, so every reachable state is
# even.  The local backup is the integer law :func:`steer` towards n1 = 0: it reaches (0, 0)
# exactly in finitely many steps (checked exhaustively in the tests), and its tail from the next
# state is the suffix of the tail from this one (integers: no rounding at all).

OPTIONS = np.array([-1, 0, 1])


def stop_error(n1: int, n2: int, target: int) -> int:
    """Where n1 ends (minus ``target``) if lam'' is ramped to 0 from now on."""
    return n1 - target + (n2 * abs(n2))


def steer(n1: int, n2: int, target: int, nmax: int) -> int:
    """The integer law driving lam' (n1) to ``target`` with |lam''| <= nmax: the option j in
    {-1, 0, 1} whose predicted stop error is smallest; ties prefer braking, then j = 0."""
    best, best_cost = 0, math.inf
    brake = -1 if n2 > 0 else (1 if n2 < 0 else 0)
    for j in (-1, 0, 1):
        m2 = n2 + j
        if abs(m2) > nmax:
            continue
        m1 = n1 + 2 * n2 + j
        cost = abs(stop_error(m1, m2, target)) + (0.0 if j == brake else 0.5 if j == 0 else 0.75)
        if cost < best_cost:
            best, best_cost = j, cost
    return best


#: longest local backup accepted (steps); beyond this a state counts as not recoverable
TAIL_MAX = 4000


class LocalBackup:
    """Memoised local backup tails: from (n1, n2), the integer sequence to (0, 0)."""

    def __init__(self, nmax: int) -> None:
        self.nmax = int(nmax)
        self._memo: dict[tuple[int, int], NDArray[np.int64] | None] = {}
        self._opt_memo: dict[tuple[int, int], tuple[NDArray[np.int64], BoolArray]] = {}

    def options(self, n1: int, n2: int) -> tuple[NDArray[np.int64], BoolArray]:
        """From (n1, n2), per option j in :data:`OPTIONS`: the sequence (O, L+1, 3) (row 0 the
        current state with j, then the option's backup tail, zero-padded) and which options
        have a backup (memoised per state)."""
        key = (n1, n2)
        got = self._opt_memo.get(key)
        if got is not None:
            return got
        tails = [self.tail(n1 + 2 * n2 + j, n2 + j) for j in OPTIONS.tolist()]
        valid = np.array([t is not None for t in tails])
        length = 1 + max((t.shape[0] for t in tails if t is not None), default=1)
        seq = np.zeros((OPTIONS.size, length, 3), dtype=np.int64)
        for o, t in enumerate(tails):
            seq[o, 0] = (n1, n2, OPTIONS[o])
            if t is not None:
                seq[o, 1 : 1 + t.shape[0]] = t
        seq.setflags(write=False)
        valid.setflags(write=False)
        self._opt_memo[key] = (seq, valid)
        return seq, valid

    def tail(self, n1: int, n2: int) -> NDArray[np.int64] | None:
        """(L+1, 3) rows (n1, n2, j) from (n1, n2) until (0, 0) (last row j = 0), or None when
        the backup does not reach (0, 0) within :data:`TAIL_MAX` steps or breaks |n2| <= nmax.

        Every state on the way is memoised as a suffix of the same array (the law is Markov:
        the tail of a later state *is* the suffix)."""
        memo = self._memo
        key = (n1, n2)
        if key in memo:
            return memo[key]
        rows: list[tuple[int, int, int]] = []
        a, b = n1, n2
        rest: NDArray[np.int64] | None = None
        found = False
        if abs(b) <= self.nmax:
            for _ in range(TAIL_MAX):
                if (a, b) in memo:
                    rest, found = memo[(a, b)], True
                    break
                if (a, b) == (0, 0):
                    rest, found = np.zeros((1, 3), dtype=np.int64), True
                    break
                j = steer(a, b, 0, self.nmax)
                rows.append((a, b, j))
                a, b = a + 2 * b + j, b + j
        if not found or rest is None:
            # only the start is marked: a later state on this path may still have a short tail
            memo[key] = None
            return None
        head = np.array(rows, dtype=np.int64).reshape(-1, 3)
        out = np.concatenate([head, rest])
        for i, r in enumerate(rows):
            memo[(r[0], r[1])] = out[i:]
        memo.setdefault((0, 0), np.zeros((1, 3), dtype=np.int64))
        return out
