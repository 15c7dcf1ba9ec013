"""Neighbour rows stay complete through births, deaths and fast movers."""
from __future__ import annotations

import numpy as np
import pytest

from vfxbleed.neighbours import NeighbourList, crowded


def _check(nb, P, alive, H):
    live = np.flatnonzero(alive)
    d2 = np.sum((P[live, None, :] - P[None, live, :]) ** 2, axis=2)
    for a, i in enumerate(live):
        row = nb.nbr[i, :nb.cnt[i]]
        assert len(set(row.tolist())) == len(row), "duplicate entry"
        assert i not in row
        assert alive[row].all(), "a dead slot left in a row"
        want = set(live[(d2[a] < H * H)].tolist()) - {i}
        assert want <= set(row.tolist()), f"slot {i} misses {sorted(want - set(row.tolist()))}"


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_rows_hold_every_pair_within_the_support(seed):
    rng = np.random.default_rng(seed)
    n, H = 400, 0.1
    P = rng.uniform(0.0, 0.6, (n, 3))
    alive = rng.random(n) < 0.7
    nb = NeighbourList(H, 0.2 * H)
    nb.update(P, np.flatnonzero(alive), force=True)
    speed = np.where(rng.random(n) < 0.2, 0.05, 0.004)  # a fifth are fast movers
    rebuilt = 0
    for step in range(60):
        live = np.flatnonzero(alive)
        P[live] += speed[live, None] * rng.normal(size=(len(live), 3))
        died = live[rng.random(len(live)) < 0.03]
        alive[died] = False
        dead = np.flatnonzero(~alive)
        born = dead[rng.random(len(dead)) < 0.1]
        P[born] = rng.uniform(0.0, 0.6, (len(born), 3))
        alive[born] = True
        rebuilt += nb.update(P, np.flatnonzero(alive), born=born, died=died)
        _check(nb, P, alive, H)
    assert rebuilt < 10  # births, deaths and movers are handled without full rebuilds


def test_crowded_marks_points_too_close_to_old_or_earlier_new_points():
    old = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    new = np.array([[0.05, 0.0, 0.0],   # near old[0]
                    [0.5, 0.0, 0.0],    # free
                    [0.52, 0.0, 0.0],   # near new[1], the later of the pair
                    [-3.0, 2.0, 1.0]])  # free, outside the old points' box
    assert crowded(new, old, 0.1).tolist() == [True, False, True, False]
    rng = np.random.default_rng(4)
    a, b = rng.uniform(0, 1, (300, 3)), rng.uniform(0, 1, (40, 3))
    d_old = np.min(np.linalg.norm(b[:, None] - a[None], axis=2), axis=1)
    d_new = np.array([np.min(np.linalg.norm(b[:k] - b[k], axis=1), initial=np.inf)
                      for k in range(len(b))])
    np.testing.assert_array_equal(crowded(b, a, 0.07), (d_old < 0.07) | (d_new < 0.07))
