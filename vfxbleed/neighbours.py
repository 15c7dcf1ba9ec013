"""Neighbour search behind one interface: fixed-radius neighbour rows with a Verlet skin.

Each particle slot i owns a row ``nbr[i, :cnt[i]]`` of the slots within (support + skin)
of it. Force kernels loop over a row and test the true distance against the support
radius, so entries that have drifted out of range cost a distance check, never a wrong
force. A row stays valid until some particle has moved more than half the skin from
where it was when its row was last written.

Full builds use scipy's cKDTree ``query_pairs`` (built with ``balanced_tree=False,
compact_nodes=False``): measured here it beat a hashed uniform grid in numba by 3-4x
(1k particles 1.2 vs 4.1 ms, 10k 16 vs 46 ms), because a cell of (support + skin) holds
six times more candidates than the sphere. Births and deaths do not rebuild: a dying
particle is struck from its neighbours' rows (its own row says which), a newborn's row
is filled by a direct scan of the live particles and it is appended to theirs. Emitters
give a birth almost every substep, and a rebuild each time cost more than all the
forces. The order within rows depends only on the sequence of builds and births, so
results are the same on any thread count.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from .numba_config import jit, pjit, prange

# direct scans for births while (newborns x live particles) stays below this; beyond,
# a full rebuild is cheaper
_SCAN_LIMIT = 4_000_000


@pjit
def count_within(P, live, nbr, cnt, H, out):
    """out[i] = number of neighbours of live particle i closer than H (m)."""
    H2 = H * H
    for a in prange(len(live)):
        i = live[a]
        c = 0
        for e in range(cnt[i]):
            j = nbr[i, e]
            dx = P[i, 0] - P[j, 0]
            dy = P[i, 1] - P[j, 1]
            dz = P[i, 2] - P[j, 2]
            if dx * dx + dy * dy + dz * dz < H2:
                c += 1
        out[i] = c


@jit
def _fill_rows(pairs, live, nbr, cnt):
    for e in range(pairs.shape[0]):
        i = live[pairs[e, 0]]
        j = live[pairs[e, 1]]
        nbr[i, cnt[i]] = j
        cnt[i] += 1
        nbr[j, cnt[j]] = i
        cnt[j] += 1


@pjit
def _sort_rows(nbr, cnt):
    """Each row in ascending slot order: neighbours are then read from memory in order."""
    for i in prange(len(cnt)):
        nbr[i, :cnt[i]] = np.sort(nbr[i, :cnt[i]])


@jit
def _strike(gone, nbr, cnt):
    """Remove every slot in ``gone`` from its neighbours' rows and empty its own row."""
    for a in range(len(gone)):
        i = gone[a]
        for e in range(cnt[i]):
            j = nbr[i, e]
            for f in range(cnt[j]):
                if nbr[j, f] == i:
                    cnt[j] -= 1
                    nbr[j, f] = nbr[j, cnt[j]]
                    break
        cnt[i] = 0


@jit
def _insert(P, born, is_born, live, R2, nbr, cnt, P_ref):
    """Rows of the newborn slots ``born`` by a scan of ``live``; each is appended to its
    older neighbours' rows (newborn pairs are written from both sides by their own
    scans). Returns False if a row would overflow (the caller rebuilds)."""
    cap = nbr.shape[1]
    for a in range(len(born)):
        i = born[a]
        for b in range(len(live)):
            j = live[b]
            if j == i:
                continue
            dx = P[i, 0] - P[j, 0]
            dy = P[i, 1] - P[j, 1]
            dz = P[i, 2] - P[j, 2]
            if dx * dx + dy * dy + dz * dz < R2:
                if cnt[i] >= cap:
                    return False
                nbr[i, cnt[i]] = j
                cnt[i] += 1
                if not is_born[j]:
                    if cnt[j] >= cap:
                        return False
                    nbr[j, cnt[j]] = i
                    cnt[j] += 1
        P_ref[i, 0] = P[i, 0]
        P_ref[i, 1] = P[i, 1]
        P_ref[i, 2] = P[i, 2]
    return True


@jit
def _max_moved2(P, live, P_ref):
    m = 0.0
    for a in range(len(live)):
        i = live[a]
        d = (P[i, 0] - P_ref[i, 0]) ** 2 + (P[i, 1] - P_ref[i, 1]) ** 2 \
            + (P[i, 2] - P_ref[i, 2]) ** 2
        if d > m:
            m = d
    return m


class NeighbourList:
    """Amortised fixed-radius neighbours of particle slots.

    support : kernel support radius H (m)
    skin : extra search distance (m)
    nbr (n, cap) int64, cnt (n,) int64 : the rows, by slot
    """

    def __init__(self, support: float, skin: float):
        self.support = float(support)
        self.skin = float(skin)
        self.nbr = np.zeros((0, 1), dtype=np.int64)
        self.cnt = np.zeros(0, dtype=np.int64)
        self.live = np.zeros(0, dtype=np.int64)
        self.P_ref = np.zeros((0, 3))
        self.builds = 0

    @property
    def radius(self) -> float:
        return self.support + self.skin

    def update(self, P: np.ndarray, live: np.ndarray, born: np.ndarray | None = None,
               died: np.ndarray | None = None, force: bool = False) -> bool:
        """Bring the rows up to date for positions ``P`` (n, 3) and live slots ``live``
        (k,) int, given the slots ``born`` and ``died`` since the last update (slots
        that died and were born again in between appear in both). Returns True when it
        rebuilt every row."""
        live = np.asarray(live, dtype=np.int64)
        n = len(P)
        if force or len(self.cnt) != n:
            self._build(P, live)
            return True
        if died is not None and len(died):
            _strike(np.asarray(died, np.int64), self.nbr, self.cnt)
        if born is not None and len(born):
            born = np.asarray(born, np.int64)
            if len(born) * len(live) > _SCAN_LIMIT:
                self._build(P, live)
                return True
            is_born = np.zeros(n, dtype=np.bool_)
            is_born[born] = True
            _strike(born, self.nbr, self.cnt)  # a reborn slot's old row is stale
            if not _insert(P, born, is_born, live, self.radius ** 2, self.nbr, self.cnt,
                           self.P_ref):
                self._build(P, live)
                return True
        self.live = live
        if len(live) and _max_moved2(P, live, self.P_ref) > (0.5 * self.skin) ** 2:
            self._build(P, live)
            return True
        return False

    def _build(self, P: np.ndarray, live: np.ndarray) -> None:
        n = len(P)
        self.live = np.array(live, dtype=np.int64)
        self.builds += 1
        self.P_ref = np.array(P, dtype=np.float64)
        pts = P[self.live]
        if len(pts) > 1:
            tree = cKDTree(pts, balanced_tree=False, compact_nodes=False)
            pairs = tree.query_pairs(self.radius, output_type="ndarray").astype(np.int64)
        else:
            pairs = np.zeros((0, 2), dtype=np.int64)
        per = np.bincount(pairs.ravel(), minlength=len(pts)) if len(pairs) else np.zeros(1, int)
        # room for births between builds: half as many again, and at least 16 more
        cap = int(max(per.max(initial=0) * 1.5, per.max(initial=0) + 16))
        self.nbr = np.zeros((n, cap), dtype=np.int64)
        self.cnt = np.zeros(n, dtype=np.int64)
        _fill_rows(pairs, self.live, self.nbr, self.cnt)
        _sort_rows(self.nbr, self.cnt)

