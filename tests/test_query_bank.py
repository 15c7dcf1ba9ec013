"""The query bank skips particles that cannot be near a mesh; that must be exact.

A particle is queried again only once the lower bound on its distance to the skin (lowered
by how far it and the skin moved) falls inside the query band. Skipped particles would
have been misses, so a bake that queries everyone every substep must give the very same
state, bit for bit.
"""
from __future__ import annotations

import numpy as np
import pytest

from vfxbleed import solver
from vfxbleed.presets import load_preset
from vfxbleed.scene import build_scene, load_character


def _run(overrides, frames, query_everyone):
    params = load_preset("cut", overrides)
    scene = build_scene(params, load_character(None, 1.0, params.animation), seed=5)
    sim = solver.Simulation(scene, seed=5)
    if query_everyone:
        bank = sim.queries
        moved = bank.moved

        def forget_bounds(live, step, speeds, dt):
            moved(live, step, speeds, dt)
            bank.bound[:] = 0.0  # every particle may be near: query all of them

        bank.moved = forget_bounds
    skipped = []
    for _ in range(frames):
        sim.run_frame()
        live = np.flatnonzero(sim.state.alive)
        skipped.append(int((sim.queries.bound[-1, live] >= sim.queries.reach).sum()))
    return sim, skipped


@pytest.mark.parametrize("overrides", [
    ["wound.lifetime=0.6", "wound.particles_per_emitter=12", "adhesion.method=none"],
    ["animation.builtin=\"arm_swing\"", "wound.lifetime=0.6", "wound.particles_per_emitter=12"],
], ids=["static, drops falling away", "arm_swing"])
def test_skipping_far_particles_changes_nothing(overrides):
    fast, skipped = _run(overrides, 12, query_everyone=False)
    full, _ = _run(overrides, 12, query_everyone=True)
    assert max(skipped) > 0, "no particle was ever far enough to be skipped: test is vacuous"
    for name, arr in fast.state.arrays().items():
        np.testing.assert_array_equal(arr, getattr(full.state, name), err_msg=name)
    assert fast.substeps == full.substeps
