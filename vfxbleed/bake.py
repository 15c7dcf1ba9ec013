"""A bake: preset -> scene -> solver frames -> writers.

Writers are fed every finished frame. On success they finish (the HDF5 cache is renamed
from its ``.partial`` name into place); on Ctrl-C, SIGTERM or an error they abort, keeping
the finished frames in the partial file, whose path :class:`BakeInterrupted` carries. With
every frame the solver state is checkpointed into the partial file (``checkpoint.py``), so
``bake(..., resume=True)`` continues an interrupted bake where it stopped. After every
frame the state is checked for a blow-up (non-finite values, particles far outside the
scene, density far above rest): :class:`BakeUnstable` stops the bake, or the unstable
particles are dropped (``on_instability="drop"``).
"""
from __future__ import annotations

import signal
import threading
import time
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Callable

import numpy as np

from . import __version__
from .errors import InputError
from .io.base import BakeInfo, FrameData, Writer
from .presets import to_toml
from .scene import Character, Placement, build_scene
from .solver import Simulation


@dataclass
class BakeProgress:
    """What a progress display shows after each frame."""

    frame: int
    frames: int
    live: int
    sim_time: float
    wall_time: float


@dataclass
class BakeResult:
    frames: int
    live: int
    sim_time: float
    wall_time: float
    substeps: int
    emitters: int
    resumed_from: int = 0  # frames already in the partial cache a resumed bake continued


class BakeInterrupted(Exception):
    """The bake stopped early; finished frames are kept at ``partial``."""

    def __init__(self, partial: str | None, frames_done: int, signal_name: str | None = None):
        self.partial, self.frames_done, self.signal_name = partial, frames_done, signal_name
        by = f" by {signal_name}" if signal_name else ""
        where = f"; the {frames_done} finished frames are in {partial}" if partial else ""
        super().__init__(f"bake interrupted{by}{where}")


def bake(params, character: Character, writers: list[Writer], *, placement: Placement = Placement(),
         seed: int = 0, preset_name: str = "", progress: Callable[[BakeProgress], None] | None = None,
         resume: bool = False, on_instability: str = "stop",
         warn: Callable[[str], None] | None = None) -> BakeResult:
    """Simulate ``params.solver.frames`` frames and feed them to ``writers``.

    resume : continue the interrupted bake whose partial HDF5 cache the first
        :class:`~vfxbleed.io.hdf5.HDF5Writer` of ``writers`` would write, from the solver
        checkpoint of its last finished frame (``vfxbleed.checkpoint``); the other writers
        are first fed the frames already in the partial cache. Without a partial cache the
        bake starts at frame 1 (``warn`` says so). CheckpointError (bad input) when the
        partial cache belongs to a different bake.
    on_instability : "stop" (raise :class:`BakeUnstable` at the first unstable frame, keeping
        the frames before it) or "drop" (kill the unstable particles, ``warn`` about them)
    warn : receives warning messages (default: ``warnings.warn``)
    """
    import warnings

    from . import checkpoint
    from .io.hdf5 import HDF5Writer

    if on_instability not in INSTABILITY_POLICIES:
        raise ValueError(f"on_instability must be one of {INSTABILITY_POLICIES}, got {on_instability!r}")
    if warn is None:
        def warn(message: str) -> None:
            warnings.warn(message, BakeWarning, stacklevel=3)
    scene = build_scene(params, character, placement, seed=seed)
    sim = Simulation(scene, seed=seed)
    frames = params.solver.frames
    info = BakeInfo(
        fps=params.solver.fps, frame_start=1, frame_end=frames, seed=seed, preset_name=preset_name,
        preset_toml=to_toml(params), particle_radius=params.solver.particle_radius,
        particle_mass=params.particle_mass,
        mesh_points=np.asarray(character.vertices, np.float32),
        mesh_faces=np.asarray(character.faces, np.int32),
        extra={"vfxbleed_version": __version__},
    )
    cache = next((w for w in writers if isinstance(w, HDF5Writer)), None)
    ident = checkpoint.identity(params, character, placement, seed, on_instability) if cache else None
    guard = _Guard(sim, on_instability)
    started: list[Writer] = []
    t0 = time.perf_counter()
    first = 0        # frames already in the partial cache when resuming
    done = 0         # frames simulated by this call
    keep = False     # a partial cache that existed before this call is never deleted
    with _Signals() as signals:
        try:
            if resume and cache is None:
                raise InputError("--resume needs the HDF5 cache: the solver checkpoint is kept in it")
            if resume and cache.partial_path.exists():
                keep = True
                file = cache.resume()
                started.append(cache)
                path = cache.partial_path
                first = checkpoint.checkpoint_frame(file, path)
                checkpoint.check_identity(file, ident, path)
                numbers = sorted(int(k) for k in file["frames"].keys() if k.isdigit())
                if [n for n in numbers if n <= first] != list(range(1, first + 1)):
                    raise checkpoint.CheckpointError(
                        f"{path}: frames 1-{first} of the checkpoint are not all in the cache; "
                        "bake again without --resume")
                checkpoint.restore(sim, file)
                cache.keep_frames(first)
            elif resume:
                warn(f"{cache.partial_path}: no partial cache to resume; baking from frame 1")
            for w in writers:
                if w not in started:
                    w.begin(info)
                    started.append(w)
            if first:
                _replay(cache, first, [w for w in writers if w is not cache])
            for _ in range(first, frames):
                data: FrameData = sim.run_frame()
                data = guard.check_frame(data, warn)
                with signals.writing():  # SIGINT/SIGTERM wait until the frame is fully written
                    for w in writers:
                        if w is not cache:
                            w.write_frame(data)
                    if cache is not None:  # last: the cache's frame and its checkpoint together
                        cache.write_frame(data)
                        checkpoint.save(sim, cache.file, ident)
                done += 1
                if progress:
                    progress(BakeProgress(data.frame, frames, len(data.id), sim.t,
                                          time.perf_counter() - t0))
            with signals.writing(finishing=True):
                if cache is not None:  # the finished cache is a copy without the checkpoint
                    cache.finish_without = (*cache.finish_without, checkpoint.GROUP)
                for w in writers:
                    w.finish()
        except BaseException as exc:
            for w in started:
                w.abort()
            import os

            partials = [p for p in (getattr(w, "partial_path", None) for w in started)
                        if p and os.path.exists(p)]
            if not (done or first or keep):  # nothing finished: a partial file would only be clutter
                for p in partials:
                    os.remove(p)
                partials = []
            partial = str(partials[0]) if partials and (done or first) else None
            if isinstance(exc, KeyboardInterrupt):
                raise BakeInterrupted(partial, first + done, getattr(exc, "signal_name", None)) from None
            if isinstance(exc, BakeUnstable):
                exc.partial, exc.frames_done = partial, first + done
            raise
    return BakeResult(frames=frames, live=int(sim.state.alive.sum()), sim_time=sim.t,
                      wall_time=time.perf_counter() - t0, substeps=sim.substeps,
                      emitters=len(scene.binding) if scene.binding is not None else 0,
                      resumed_from=first)


def _replay(cache, last: int, writers: list[Writer]) -> None:
    """Feed frames 1..last of the partial cache being resumed to ``writers`` (VDB, USD and
    preview files of a resumed bake then hold every frame, as if never interrupted)."""
    if not writers:
        return
    from .io.hdf5 import ParticleCache

    reader = ParticleCache(cache.partial_path, cache.file)  # shares the open file: not closed
    for frame in range(1, last + 1):
        data = reader.read_frame(frame)
        for w in writers:
            w.write_frame(data)


# -- interruption -------------------------------------------------------------------------------

class Terminated(KeyboardInterrupt):
    """SIGTERM (a render farm stopping the job), raised like Ctrl-C's KeyboardInterrupt."""

    signal_name = "SIGTERM"


class _Signals:
    """During a bake in the main thread, SIGINT and SIGTERM stop it like Ctrl-C, but never
    while a frame is being written (the signal waits until the frame and its checkpoint are
    on disk, so the partial cache holds no half frame). Handlers someone else installed are
    left alone; the previous handlers are restored afterwards."""

    def __init__(self):
        self.old: dict = {}
        self.critical = False
        self.pending: int | None = None

    def __enter__(self) -> "_Signals":
        if threading.current_thread() is not threading.main_thread():
            return self
        for sig, default in ((signal.SIGINT, signal.default_int_handler), (signal.SIGTERM, signal.SIG_DFL)):
            current = signal.getsignal(sig)
            if current is default:
                self.old[sig] = current
                signal.signal(sig, self._handler)
        return self

    def __exit__(self, *exc) -> None:
        for sig, handler in self.old.items():
            signal.signal(sig, handler)
        self.old.clear()

    def _handler(self, signum, frame) -> None:
        if self.critical:
            self.pending = signum
            return
        raise _interrupt(signum)

    @contextmanager
    def writing(self, finishing: bool = False):
        self.critical = True
        try:
            yield
        finally:
            self.critical = False
        signum, self.pending = self.pending, None
        if signum is not None and not finishing:  # once finished there is nothing to stop
            raise _interrupt(signum)


def _interrupt(signum: int) -> KeyboardInterrupt:
    if signum == signal.SIGTERM:
        return Terminated()
    exc = KeyboardInterrupt()
    exc.signal_name = "SIGINT"
    return exc


# -- numerical safety -------------------------------------------------------------------------

INSTABILITY_POLICIES = ("stop", "drop")

DENSITY_LIMIT = 3.0
"""Unstable: a particle denser than this many times the rest density (a weakly compressible
fluid stays within a few percent of rest; 3x means the equation of state lost)."""

BOUND_MARGIN = 3.0
"""Unstable: a particle farther than max(BOUND_MARGIN m, 2 x the scene's size) outside the
bounds of the colliders (character, container) at the current frame. Blood that falls or
spurts stays within it (a 5 m/s spurt from shoulder height lands about 2.5 m away)."""

DT_FLOOR = 1e-9
"""Unstable: the adaptive substep fell below this (s): the frame would never end."""


class BakeWarning(UserWarning):
    """Something a bake did that the artist should know (unstable particles dropped, ...)."""


class BakeUnstable(Exception):
    """The simulation became unstable at ``frame``; the frames before it are kept at ``partial``.

    counts : {"non-finite" | "outside" | "dense": particles}; detail : measured values
    """

    exit_code = 3

    def __init__(self, frame: int, counts: dict, detail: str, cause: str):
        self.frame, self.counts, self.detail, self.cause = frame, counts, detail, cause
        self.partial: str | None = None
        self.frames_done = 0
        super().__init__(frame)

    def __str__(self) -> str:
        kept = (f"Frames 1-{self.frames_done} are kept in {self.partial} (a resume would repeat "
                "the blow-up: change the settings and bake again)." if self.partial
                else "No frame was finished.")
        return f"frame {self.frame}: the simulation became unstable: {self.detail}. {self.cause} {kept}"


_CAUSES = {
    "non-finite": "The integration diverged: the substep is too long for the fluid's stiffness and "
                  "forces; lower solver.substep or solver.cfl (or fluid.speed_of_sound, which sets "
                  "the stiffness).",
    "dense": "The fluid is compressed far beyond rest: the equation of state is too soft for the "
             "flow; raise fluid.speed_of_sound (with a smaller solver.substep or solver.cfl) or "
             "lower spawn.gush_speed.",
    "outside": "Particles left the scene: lower spawn.gush_speed or adhesion.strength if they are "
               "flung out, or lower solver.substep / solver.cfl if a blow-up threw them.",
    "substep": "The adaptive substep collapsed (accelerations or speeds ran away); lower "
               "solver.substep or solver.cfl, or raise fluid.speed_of_sound.",
}


def _kill(sim: Simulation, slots: np.ndarray) -> None:
    """Remove particles between substeps: ``alive = False`` and a full neighbour rebuild, so
    no neighbour row still holds them (the solver strikes only the deaths it expires
    itself); their slots are reborn by the schedule like expired ones."""
    s = sim.state
    s.alive[slots] = False
    sim.neighbours.update(s.P, np.flatnonzero(s.alive), force=True)


class _Guard:
    """Checks each substep (non-finite state, collapsed substep) and each frame (non-finite,
    outside the scene, over-dense) and stops or drops per ``policy``. Wraps ``sim.substep``
    on this instance only; reads the state, and writes only ``alive`` when dropping."""

    def __init__(self, sim: Simulation, policy: str):
        self.sim, self.policy = sim, policy
        self.dropped = 0  # non-finite particles dropped during the current frame's substeps
        self._substep = sim.substep
        sim.substep = self.substep

    def substep(self, dt: float) -> None:
        sim = self.sim
        if not (dt >= DT_FLOOR):
            raise BakeUnstable(sim.frame, {"substep": 1}, f"substep {dt:.3g} s, below {DT_FLOOR:g} s",
                               _CAUSES["substep"])
        self._substep(dt)
        s = sim.state
        live = np.flatnonzero(s.alive)
        bad = live[~(np.isfinite(s.P[live]).all(axis=1) & np.isfinite(s.v[live]).all(axis=1))]
        if len(bad):
            if self.policy == "stop":
                raise BakeUnstable(sim.frame, {"non-finite": len(bad)},
                                   f"{len(bad)} particles with non-finite position or velocity "
                                   f"at t = {sim.t:.6g} s", _CAUSES["non-finite"])
            _kill(sim, bad)
            self.dropped += len(bad)

    def bounds(self) -> np.ndarray:
        """(2, 3) allowed box: collider bounds (finite parts) + the margin (BOUND_MARGIN)."""
        sim = self.sim
        lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
        for c in sim.scene.colliders:
            b = np.asarray(c.bounds(), dtype=np.float64)
            lo = np.where(np.isfinite(b[0]), np.minimum(lo, b[0]), lo)
            hi = np.where(np.isfinite(b[1]), np.maximum(hi, b[1]), hi)
        if sim.scene.vertices is not None:
            V = np.asarray(sim.scene.vertices, dtype=np.float64)
            lo, hi = np.minimum(lo, V.min(axis=0)), np.maximum(hi, V.max(axis=0))
        known = np.isfinite(lo) & np.isfinite(hi)
        size = float(np.max(hi[known] - lo[known])) if known.any() else 0.0
        margin = max(BOUND_MARGIN, 2.0 * size)
        return np.stack([np.where(known, lo - margin, -np.inf), np.where(known, hi + margin, np.inf)])

    def check_frame(self, data: FrameData, warn: Callable[[str], None]) -> FrameData:
        """The finished frame's data, after the frame checks (maybe without dropped particles)."""
        sim = self.sim
        s = sim.state
        rho0 = sim.scene.params.fluid.rest_density
        live = np.flatnonzero(s.alive)
        P, v, rho = s.P[live], s.v[live], s.density[live]
        finite = np.isfinite(P).all(axis=1) & np.isfinite(v).all(axis=1) & np.isfinite(rho)
        lo, hi = self.bounds()
        outside = finite & ((P < lo) | (P > hi)).any(axis=1)
        dense = finite & (rho > DENSITY_LIMIT * rho0)
        masks = {"non-finite": ~finite, "outside": outside, "dense": dense}
        counts = {k: int(m.sum()) for k, m in masks.items() if m.any()}
        dropped, self.dropped = self.dropped, 0
        if not counts:
            if dropped:
                warn(f"frame {sim.frame}: dropped {dropped} unstable particles (non-finite {dropped})")
            return data
        parts = []
        if "non-finite" in counts:
            parts.append(f"{counts['non-finite']} particles with non-finite position, velocity or density")
        if "outside" in counts:
            far = np.max(np.maximum(lo - P[outside], P[outside] - hi))
            parts.append(f"{counts['outside']} outside the scene bounds (up to {far:.3g} m beyond "
                         "the margin round the character and colliders)")
        if "dense" in counts:
            parts.append(f"{counts['dense']} denser than {DENSITY_LIMIT:g}x rest density (up to "
                         f"{np.max(rho[dense]) / rho0:.3g}x)")
        worst = next(k for k in ("non-finite", "dense", "outside") if k in counts)
        if self.policy == "stop":
            raise BakeUnstable(sim.frame, counts, ", ".join(parts), _CAUSES[worst])
        bad = live[~finite | outside | dense]
        _kill(sim, bad)
        counts["non-finite"] = counts.get("non-finite", 0) + dropped
        warn(f"frame {sim.frame}: dropped {len(bad) + dropped} unstable particles ("
             + ", ".join(f"{k} {n}" for k, n in counts.items()) + f"): {', '.join(parts)}")
        return sim.frame_data()
