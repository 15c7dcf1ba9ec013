"""Spawn methods of the report's chapter 4: schedules (when particles are born) and
start offsets/velocities (where and how fast). ``make_schedule`` maps the preset name
``spawn.schedule`` to its module."""
from __future__ import annotations

import numpy as np

from ..emitters import SpawnSchedule
from ..params import SpawnParams


def make_schedule(params: SpawnParams, emitters: int, per_emitter: int, lifetime: float,
                  rng: np.random.Generator) -> SpawnSchedule:
    """The schedule named by ``params.schedule`` for ``emitters`` x ``per_emitter`` slots.
    (Modules are imported only when chosen: the pulse schedule brings scipy.stats, 0.2 s.)"""
    if params.schedule == "steady":
        phase = None
        if params.jitter > 0.0:
            phase = rng.uniform(0.0, params.jitter * lifetime / per_emitter, emitters)
        return SpawnSchedule.steady(emitters, per_emitter, lifetime, phase)
    if params.schedule == "pulse":
        from .pulse import PulseSchedule

        return PulseSchedule.create(emitters, per_emitter, lifetime, params, rng)
    if params.schedule == "arterial":
        from .arterial import ArterialSchedule

        return ArterialSchedule.create(emitters, per_emitter, lifetime, params)
    raise ValueError(f"spawn.schedule = {params.schedule!r} is not registered")
