"""Solver checkpoints inside the partial HDF5 cache: what ``vfxbleed bake --resume`` continues from.

After every finished frame the bake writes the whole solver state into the group
``checkpoint`` of ``<out>.partial`` (layout in ``docs/cache-format.md``): every
:class:`~vfxbleed.state.ParticleState` array, the random generators' states (numpy
``bit_generator.state`` as JSON text, never pickle), the spawn schedule, the clock
(``t``, ``frame``, ``substeps``, ``max_acc``), the emitter trajectory, and the solver's
derived caches (the neighbour list with its Verlet skin, the collider queries of the last
substep, the animated collider's time). Restoring the derived caches exactly, instead of
rebuilding them, is what makes a resumed bake identical bit for bit to an uninterrupted one
without changing when the solver rebuilds them.

Functions take a :class:`~vfxbleed.solver.Simulation` built afresh from the same scene and
seed and read or write its attributes. Attributes the constructor rebuilds from the scene
(``REBUILT``) are not saved; the simulation's scalars, arrays and generators, and those of
the objects it holds (state, neighbour list, query bank), of the spawn schedule and the
colliders' scalars are saved generically, so fields the solver gains later are carried
along. References to other objects (the bank's colliders and views) are skipped and listed
in the checkpoint's ``skipped`` attribute; arrays are restored in place, so views stay valid.

The group is written as ``checkpoint_next`` and renamed over ``checkpoint`` only when
complete, then the file is flushed: a bake killed at any moment leaves the checkpoint of
its last finished frame (or of the frame before, when it died between the frame and its
checkpoint; resuming then drops that frame and simulates it again).
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import fields, is_dataclass

import h5py
import numpy as np

from .errors import InputError

FORMAT = "vfxbleed.checkpoint"
VERSION = 1
GROUP = "checkpoint"
_NEXT = "checkpoint_next"

REBUILT = frozenset({"scene", "halfspace", "adhesion_table", "moving", "character",
                     "half", "part_rho", "part_acc"})
"""Simulation attributes the constructor rebuilds from the scene: never saved."""

IDENTITY = ("frames", "seed", "placement", "on_instability", "mesh_sha256", "preset_toml")
"""What a partial cache must share with a bake that resumes it (root attributes of the group)."""


class CheckpointError(InputError):
    """A partial cache that cannot be resumed by this bake (exit code 2); the message says why."""


def identity(params, character, placement, seed: int, on_instability: str = "stop") -> dict:
    """What a checkpoint must match to be resumed: the resolved preset, the seed, the mesh
    (vertices, faces and, when it moves, its poses at the first and last frame), the wound
    placement, the instability policy and the number of frames."""
    from .presets import to_toml

    h = hashlib.sha256()
    for a in (np.ascontiguousarray(character.vertices, np.float64),
              np.ascontiguousarray(character.faces, np.int64)):
        h.update(str(a.shape).encode())
        h.update(a.tobytes())
    animation = getattr(character, "animation", None)
    if animation is not None:
        fps = params.solver.fps
        offset = params.animation.time_offset
        for t in (offset, offset + params.solver.frames / fps):
            h.update(np.ascontiguousarray(animation.vertices(t), np.float64).tobytes())
    return {
        "preset_toml": to_toml(params),
        "seed": int(seed),
        "mesh_sha256": h.hexdigest(),
        "placement": repr((placement.at, placement.ray)) if placement is not None else "None",
        "on_instability": str(on_instability),
        "frames": int(params.solver.frames),
    }


# -- generic (de)serialisation of objects ---------------------------------------------------

def _scalar(value) -> bool:
    return isinstance(value, (bool, int, float, str, np.generic)) and not isinstance(value, np.void)


def _dataset(group: h5py.Group, name: str, value: np.ndarray) -> None:
    # uncompressed and contiguous: lzf chunks cost 2.5x the time of the whole save on small
    # scenes, and the finished cache leaves the checkpoint out anyway
    group.create_dataset(name, data=value)


def _plain_scalar(value):
    """A JSON value for a scalar; numpy scalars keep their dtype ({"numpy": "<f4", "value": x})."""
    if isinstance(value, np.generic):
        return {"numpy": value.dtype.str, "value": value.item()}
    return value


def _put(group: h5py.Group, obj, *, arrays: bool = True, nested: bool = False) -> list[str]:
    """Write the attributes of ``obj`` into ``group``: arrays as datasets, lists of arrays as
    subgroups of datasets and, with ``nested``, objects with attributes of their own as
    subgroups (one level); everything else in the group's one JSON attribute ``values``:
    scalars (exact: JSON floats round-trip float64), None, numpy Generators
    (``bit_generator.state``) and lists of scalars. Returns the names of what was skipped:
    callables and references to other objects (colliders, views into arrays saved here)."""
    values = {"scalars": {}, "none": [], "rng": {}, "lists": {}, "array_lists": [], "objects": []}
    skipped = []
    items = ({f.name: getattr(obj, f.name) for f in fields(obj)} if is_dataclass(obj)
             else dict(vars(obj)))
    for name, value in items.items():
        if isinstance(value, np.ndarray):
            if arrays and not value.dtype.hasobject:
                _dataset(group, name, value)
            elif arrays:
                skipped.append(name)
        elif value is None:
            values["none"].append(name)
        elif isinstance(value, np.random.Generator):
            values["rng"][name] = value.bit_generator.state
        elif _scalar(value):
            values["scalars"][name] = _plain_scalar(value)
        elif callable(value):
            skipped.append(name)
        elif isinstance(value, (list, tuple)) and all(_scalar(x) for x in value):
            values["lists"][name] = [_plain_scalar(x) for x in value]
        elif (arrays and isinstance(value, (list, tuple)) and value
              and all(isinstance(x, np.ndarray) for x in value)):
            sub = group.create_group(name)
            for i, x in enumerate(value):
                _dataset(sub, str(i), x)
            values["array_lists"].append(name)
        elif nested and hasattr(value, "__dict__") and not isinstance(value, type):
            skipped += [f"{name}.{n}" for n in _put(group.create_group(name), value)]
            values["objects"].append(name)
        else:
            skipped.append(name)
    group.attrs["values"] = json.dumps(values)
    return skipped


def _scalar_from(value):
    if isinstance(value, dict) and "numpy" in value:
        return np.dtype(value["numpy"]).type(value["value"])
    return value


def _values(group: h5py.Group) -> dict:
    return json.loads(group.attrs["values"])


def _load(group: h5py.Group, obj, where: str) -> None:
    """Set the attributes of ``obj`` from ``group`` (written by :func:`_put`). Arrays are
    copied into the existing arrays when shape and dtype agree, so views of them (the
    collider query bank's per-collider views) stay valid; otherwise replaced."""
    values = _values(group)
    for name, item in group.items():
        if name in values["objects"]:
            _load(item, getattr(obj, name), f"{where}.{name}")
        elif name in values["array_lists"]:
            setattr(obj, name, [np.array(item[str(i)][()]) for i in range(len(item))])
        else:
            value = np.array(item[()])
            current = getattr(obj, name, None)
            if (isinstance(current, np.ndarray) and current.shape == value.shape
                    and current.dtype == value.dtype):
                current[...] = value
            else:
                setattr(obj, name, value)
    for name, value in values["scalars"].items():
        setattr(obj, name, _scalar_from(value))
    for name in values["none"]:
        setattr(obj, name, None)
    for name, value in values["lists"].items():
        value = [_scalar_from(x) for x in value]
        setattr(obj, name, tuple(value) if isinstance(getattr(obj, name, None), tuple) else value)
    for name, state in values["rng"].items():
        gen = getattr(obj, name, None)
        if not isinstance(gen, np.random.Generator):
            raise CheckpointError(f"checkpoint: {where}.{name} is not a random generator in this bake")
        if gen.bit_generator.state["bit_generator"] != state["bit_generator"]:
            raise CheckpointError(f"checkpoint: {where}.{name} uses {state['bit_generator']}, this bake "
                                  f"{gen.bit_generator.state['bit_generator']}")
        gen.bit_generator.state = state


# -- save -----------------------------------------------------------------------------------

class _Attributes:
    """The attributes of the simulation a checkpoint saves (all but ``REBUILT`` and the
    emitter trajectory, which is a list of (time, array) pairs saved on its own)."""

    def __init__(self, sim):
        self.__dict__.update({k: v for k, v in vars(sim).items()
                              if k not in REBUILT and k != "emitter_history"})


def save(sim, file: h5py.File, ident: dict) -> None:
    """Write the checkpoint of ``sim`` (after its last finished frame) into ``file`` and flush.

    ``ident`` is :func:`identity` of the bake; a resume compares it with its own."""
    from . import __version__

    if _NEXT in file:
        del file[_NEXT]
    g = file.create_group(_NEXT)
    skipped = _put(g.create_group("simulation"), _Attributes(sim), nested=True)
    h = g.create_group("emitter_history")
    h.create_dataset("t", data=np.array([t for t, _ in sim.emitter_history], dtype=np.float64))
    for i, (_, positions) in enumerate(sim.emitter_history):
        h.create_dataset(str(i), data=positions)
    if sim.scene.schedule is not None:
        skipped += [f"schedule.{n}" for n in _put(g.create_group("schedule"), sim.scene.schedule)]
    cs = g.create_group("colliders")
    for i, c in enumerate(sim.scene.colliders):
        # scalars only (time, current frame interval, tolerances): poses follow from the time
        _put(cs.create_group(str(i)), c, arrays=False)
    cs.attrs["count"] = len(sim.scene.colliders)
    g.attrs["format"] = FORMAT
    g.attrs["version"] = np.int64(VERSION)
    g.attrs["frame"] = np.int64(sim.frame)
    g.attrs["skipped"] = json.dumps(sorted(skipped))
    g.attrs["vfxbleed_version"] = str(__version__)
    for key in IDENTITY:
        g.attrs[key] = ident[key]
    if GROUP in file:
        del file[GROUP]
    file.move(_NEXT, GROUP)
    file.flush()


# -- resume ---------------------------------------------------------------------------------

def _plain(value):
    if isinstance(value, bytes):
        return value.decode("utf-8")
    if isinstance(value, np.generic):
        return value.item()
    return value


def _first_difference(a: str, b: str) -> str:
    la, lb = a.splitlines(), b.splitlines()
    section = ""
    for x, y in zip(la + [""] * (len(lb) - len(la)), lb + [""] * (len(la) - len(lb))):
        if x.startswith("["):
            section = x
        if x != y:
            return f"{section} {x or '(missing)'!s} in the partial cache, {y or '(missing)'!s} now".strip()
    return "they differ"


def checkpoint_frame(file: h5py.File, path) -> int:
    """The frame the checkpoint in ``file`` was taken after; CheckpointError if there is none."""
    g = file.get(GROUP)
    if g is None or _plain(g.attrs.get("format")) != FORMAT:
        raise CheckpointError(f"{path}: no solver checkpoint to resume from (written by an older "
                              "vfxbleed, or not by a bake); bake again without --resume")
    if _plain(g.attrs.get("version")) != VERSION:
        raise CheckpointError(f"{path}: checkpoint version {_plain(g.attrs.get('version'))!r} is not "
                              f"supported (this vfxbleed reads {VERSION}); bake again without --resume")
    return int(g.attrs["frame"])


def check_identity(file: h5py.File, ident: dict, path) -> None:
    """CheckpointError naming the first setting in which the partial cache differs from ``ident``."""
    g = file[GROUP]
    names = {"preset_toml": "preset (resolved parameters)", "seed": "seed",
             "mesh_sha256": "character mesh", "placement": "wound placement (--at/--ray)",
             "on_instability": "--on-instability", "frames": "number of frames (solver.frames)"}
    for key in IDENTITY:
        saved = _plain(g.attrs.get(key))
        if saved != ident[key]:
            if key == "preset_toml":
                detail = _first_difference(str(saved), ident[key])
            elif key == "mesh_sha256":
                detail = "the mesh or its animation is not the one the partial cache was baked on"
            else:
                detail = f"{saved!r} in the partial cache, {ident[key]!r} now"
            raise CheckpointError(f"{path}: cannot resume: it belongs to a different bake "
                                  f"({names[key]}: {detail}); bake again without --resume, or "
                                  "resume with the original settings")


def restore(sim, file: h5py.File) -> None:
    """Load the checkpoint of ``file`` into ``sim``, built afresh from the same scene and seed."""
    g = file[GROUP]
    path = file.filename
    if len(sim.state) != len(g["simulation/state/alive"]):
        raise CheckpointError(f"{path}: checkpoint has {len(g['simulation/state/alive'])} particle "
                              f"slots, this bake {len(sim.state)}")
    _load(g["simulation"], sim, "simulation")
    h = g["emitter_history"]
    sim.emitter_history = [(float(t), np.array(h[str(i)][()])) for i, t in enumerate(h["t"][()])]
    if "schedule" in g:
        _load(g["schedule"], sim.scene.schedule, "schedule")
    cs = g["colliders"]
    if int(cs.attrs["count"]) != len(sim.scene.colliders):
        raise CheckpointError(f"{path}: checkpoint has {int(cs.attrs['count'])} colliders, this bake "
                              f"{len(sim.scene.colliders)}")
    for i, c in enumerate(sim.scene.colliders):
        t = _values(cs[str(i)])["scalars"].get("t")
        if t is not None:
            c.set_time(float(t))  # poses are a function of the time: interpolated, refitted afresh
        _load(cs[str(i)], c, c.name)  # then the scalars that depend on history (tolerances)
