"""Wedges: many variations of one bake, each baked into its own cache on Dask distributed.

A wedge is one set of overrides (``{"adhesion.strength": 3, "fluid.viscosity": 1e-5}``) and
a seed applied to a preset. ``wedge_product`` makes the cartesian product of ``--vary``
lists, ``read_wedge_list`` reads an explicit list (JSON or TOML). Wedges are numbered in
that order, like the index of a Houdini wedge: ``w0000``, ``w0001``, ... The seed is the
innermost axis, so the seeds of one set of overrides sit side by side.

Each wedge bakes ``<out>/<preset>_<id>.h5`` (written as ``.partial`` and renamed when done,
like every bake) with the root attributes ``wedge_id``, ``wedge_overrides`` and
``wedge_setup`` (JSON); ``<out>/wedges.json`` lists every wedge with its status and is
rewritten atomically after each one finishes. Layout and use: docs/wedge.md.

Presets are resolved and validated on the submitting machine (a wedge that does not validate
fails there and is never sent); workers receive the resolved ``BakeParams``, so farm nodes
need the same vfxbleed, but not the presets. Dask is imported only when wedges run.
"""
from __future__ import annotations

import itertools
import json
import math
import os
import socket
import time
import tomllib
import traceback
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Callable

from . import __version__
from .errors import InputError, PresetError
from .io.hdf5 import HDF5Writer
from .params import BakeParams
from .presets import apply_overlay, load_preset, parse_set, to_toml
from .scene import Placement

WEDGES_FILE = "wedges.json"
"""The wedge list in the output folder."""
CONTACT_SHEET_FILE = "contact_sheet.png"
FORMAT = "vfxbleed.wedges"
"""Value of ``format`` at the top of wedges.json."""
VERSION = 1
PARTIAL_SUFFIX = ".partial"
ID_DIGITS = 4
"""Wedge ids are ``w`` and the index padded to this many digits (w0000), like $F4."""
WORKER_ENV = {"NUMBA_NUM_THREADS": "1"}
"""Environment of the local cluster's worker processes: one worker per core, one numba
thread each, so n workers keep n cores busy instead of n x cores threads fighting for them."""
DONE, SKIPPED, FAILED, PENDING = "done", "skipped", "failed", "pending"
"""Wedge statuses: baked by this run, complete from an earlier run, failed, not baked yet."""


# --- which wedges ---------------------------------------------------------------------------


def wedge_id(index: int) -> str:
    """``3`` -> ``'w0003'``."""
    return f"w{int(index):0{ID_DIGITS}d}"


def split_values(text: str) -> list[str]:
    """Comma-separated values, keeping commas inside [...] and quotes: ``'1,[0,1,0],"a,b"'``
    -> ``['1', '[0,1,0]', '"a,b"']``."""
    items, depth, quote, start = [], 0, "", 0
    for i, ch in enumerate(text):
        if quote:
            quote = "" if ch == quote else quote
        elif ch in "\"'":
            quote = ch
        elif ch == "[":
            depth += 1
        elif ch == "]":
            depth -= 1
        elif ch == "," and depth == 0:
            items.append(text[start:i])
            start = i + 1
    items.append(text[start:])
    return [item.strip() for item in items]


def parse_vary(expr: str) -> tuple[str, list]:
    """``'adhesion.strength=1,3,5'`` -> ``('adhesion.strength', [1, 3, 5])``; each value is a
    TOML literal or a bare word (a string), as in ``--set``."""
    key, sep, raw = expr.partition("=")
    key = key.strip()
    if not sep or "." not in key or not raw.strip():
        raise PresetError("--vary", expr, "", "expected section.key=value,value,...")
    values = []
    for item in split_values(raw):
        if not item:
            raise PresetError("--vary", expr, "", "empty value in the list")
        values.append(parse_set(f"{key}={item}")[key.split(".", 1)[0]][key.split(".", 1)[1]])
    return key, values


def wedge_product(varies: list[tuple[str, list]]) -> list[dict]:
    """Overrides of every combination, the last key varying fastest (itertools.product)."""
    keys = [key for key, _ in varies]
    if len(set(keys)) != len(keys):
        raise PresetError("--vary", ", ".join(keys), "", "a key is varied twice")
    return [dict(zip(keys, combo)) for combo in itertools.product(*(values for _, values in varies))]


def flat_overrides(entry: Any, source: str) -> dict:
    """``{"adhesion": {"strength": 3}}`` or ``{"adhesion.strength": 3}`` -> the latter."""
    if not isinstance(entry, dict):
        raise PresetError(source, "wedge", entry, "expected a table of section.key = value")
    flat = {}
    for key, value in entry.items():
        if isinstance(value, dict):
            for name, inner in value.items():
                flat[f"{key}.{name}"] = inner
        elif "." in key:
            flat[key] = value
        else:
            raise PresetError(source, key, value, "expected section.key")
    return flat


def read_wedge_list(path: str | os.PathLike) -> list[dict]:
    """Overrides per wedge from a JSON file (a list of objects) or a TOML file (``[[wedge]]``
    tables); see docs/wedge.md."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise InputError(f"{path}: cannot read wedge list ({exc.strerror or exc})") from None
    if path.suffix.lower() == ".toml":
        try:
            entries = tomllib.loads(text).get("wedge")
        except tomllib.TOMLDecodeError as exc:
            raise InputError(f"{path}: not valid TOML: {exc}") from None
        if not isinstance(entries, list):
            raise InputError(f"{path}: expected [[wedge]] tables")
    else:
        try:
            entries = json.loads(text)
        except json.JSONDecodeError as exc:
            raise InputError(f"{path}: not valid JSON: {exc}") from None
        if not isinstance(entries, list):
            raise InputError(f"{path}: expected a JSON list of objects")
    if not entries:
        raise InputError(f"{path}: the wedge list is empty")
    return [flat_overrides(entry, f"{path} wedge {i}") for i, entry in enumerate(entries)]


def override_set(key: str, value: Any) -> dict:
    """``('adhesion.strength', 3)`` -> ``{'adhesion': {'strength': 3}}``."""
    section, _, name = key.partition(".")
    return {section: {name: value}}


# --- one wedge ------------------------------------------------------------------------------


@dataclass
class Wedge:
    """One variation: its overrides, seed, cache and, once known, how its bake went.

    params : the resolved parameters, None when the overrides did not validate
    status : DONE, SKIPPED, FAILED or PENDING
    wall_time : seconds the bake took on its worker (None when not baked)
    """

    id: str
    overrides: dict
    seed: int
    path: Path
    params: BakeParams | None = None
    status: str = PENDING
    error: str | None = None
    traceback: str | None = None
    wall_time: float | None = None
    host: str | None = None
    worker: str | None = None
    numba_threads: int | None = None

    def record(self) -> dict:
        """The wedge's entry in wedges.json (``path`` relative to the wedges.json folder)."""
        out = {"id": self.id, "overrides": self.overrides, "seed": self.seed, "path": self.path.name,
               "status": self.status, "error": self.error, "wall_time": self.wall_time,
               "host": self.host, "worker": self.worker, "numba_threads": self.numba_threads}
        if self.traceback:
            out["traceback"] = self.traceback
        return out

    def label(self) -> str:
        """Contact sheet label: id and seed, then one override per line."""
        lines = [f"{self.id}  seed {self.seed}"]
        lines += [f"{key} = {json.dumps(value)}" for key, value in self.overrides.items()]
        if self.status == FAILED:
            lines.append("FAILED")
        return "\n".join(lines)


@dataclass(frozen=True)
class Setup:
    """What every wedge shares besides the preset: the character and the wound placement."""

    mesh: str | None = None
    scale: float = 1.0
    placement: Placement = Placement()

    def record(self) -> dict:
        return {"mesh": self.mesh, "scale": self.scale,
                "at": list(self.placement.at) if self.placement.at else None,
                "ray": list(self.placement.ray) if self.placement.ray else None}


def cache_name(preset: str, wedge: str) -> str:
    """``('cut', 'w0003')`` -> ``'cut_w0003.h5'``; a preset given as a file uses its stem."""
    return f"{Path(preset).stem if preset.endswith('.toml') or os.sep in preset else preset}_{wedge}.h5"


def plan_wedges(preset: str, overrides: list[dict], out_dir: str | os.PathLike, *,
                seeds=(0,), base_overrides=()) -> list[Wedge]:
    """Every wedge (overrides x seeds, seeds innermost) with its resolved parameters.

    base_overrides : ``--set`` expressions applied to every wedge before its own overrides
    A wedge whose overrides name an unknown key or a bad value is FAILED with the message;
    a bad preset or base override raises (nothing could bake).
    """
    out_dir = Path(out_dir).resolve()
    base = load_preset(preset, list(base_overrides))
    wedges = []
    for values, seed in itertools.product(overrides, seeds):
        index = len(wedges)
        w = Wedge(id=wedge_id(index), overrides=dict(values), seed=int(seed),
                  path=out_dir / cache_name(preset, wedge_id(index)))
        try:
            params = base
            for key, value in w.overrides.items():
                if "." not in key:
                    raise PresetError(f"wedge {w.id}", key, value, "expected section.key")
                params = apply_overlay(params, override_set(key, value), f"wedge {w.id}")
            w.params = params
        except InputError as exc:
            w.status, w.error = FAILED, str(exc)
        wedges.append(w)
    return wedges


def cache_attrs(wedge: Wedge, setup: Setup) -> dict:
    """Root attributes a wedge's cache carries besides the bake's own."""
    return {"wedge_id": wedge.id, "wedge_overrides": json.dumps(wedge.overrides, sort_keys=True),
            "wedge_setup": json.dumps(setup.record(), sort_keys=True)}


def cache_is_complete(wedge: Wedge, preset: str, setup: Setup) -> bool:
    """The wedge's cache exists, opens, is complete with every frame, and was baked from the
    same resolved parameters, overrides, seed, preset name, character and placement."""
    from .io.hdf5 import open_cache

    if wedge.params is None or not wedge.path.is_file():
        return False
    try:
        with open_cache(wedge.path) as cache:
            attrs, frames = cache.attrs, cache.frames
    except InputError:
        return False
    try:
        return (attrs.get("complete") is True
                and frames == list(range(1, wedge.params.solver.frames + 1))
                and attrs.get("seed") == wedge.seed and attrs.get("preset") == preset
                and attrs.get("preset_toml") == to_toml(wedge.params)
                and attrs.get("wedge_id") == wedge.id
                and json.loads(attrs.get("wedge_overrides", "null")) == wedge.overrides
                and json.loads(attrs.get("wedge_setup", "null")) == setup.record())
    except (TypeError, ValueError):
        return False


class WedgeCacheWriter(HDF5Writer):
    """The HDF5 cache writer, with the wedge's attributes added to the root."""

    def __init__(self, path: str | os.PathLike, attrs: dict):
        super().__init__(path)
        self.wedge_attrs = dict(attrs)

    def _write_header(self, info) -> None:
        super()._write_header(info)
        for key, value in self.wedge_attrs.items():
            self._file.attrs[key] = str(value)


@dataclass(frozen=True)
class WedgeTask:
    """Everything a worker needs to bake one wedge (pickled to it)."""

    id: str
    params: BakeParams
    seed: int
    preset: str
    path: str
    attrs: dict
    setup: Setup
    version: str = __version__


def _limit_numba_threads() -> None:
    """One numba thread per worker unless the worker was started with NUMBA_NUM_THREADS.
    The variable sizes numba's pool when set before numba's first import; set_num_threads
    holds for the calling thread only, so it is called for every wedge."""
    wanted = os.environ.setdefault("NUMBA_NUM_THREADS", "1")
    import numba

    numba.set_num_threads(max(1, min(int(wanted), numba.config.NUMBA_NUM_THREADS)))


def bake_wedge(task: WedgeTask) -> dict:
    """Bake one wedge (on a Dask worker). Never raises for a failed bake: returns
    ``{"id", "status", "error", "traceback", "wall_time", "host", "worker", "numba_threads"}``."""
    t0 = time.perf_counter()
    out = {"id": task.id, "status": DONE, "error": None, "traceback": None, "host": socket.gethostname(),
           "worker": _worker_address()}
    try:
        if task.version != __version__:
            raise InputError(f"this worker runs vfxbleed {__version__}, the wedge was planned with "
                             f"{task.version}: install the same version on every node")
        _limit_numba_threads()
        from .bake import bake
        from .scene import load_character

        character = load_character(task.setup.mesh, task.setup.scale, task.params.animation)
        out["numba_threads"] = _numba_threads()
        bake(task.params, character, [WedgeCacheWriter(task.path, task.attrs)],
             placement=task.setup.placement, seed=task.seed, preset_name=task.preset)
    except Exception as exc:  # any failure of one wedge is reported, the others go on
        out["status"], out["error"] = FAILED, describe_error(exc)
        if not isinstance(exc, InputError):
            out["traceback"] = traceback.format_exc()
    out["wall_time"] = round(time.perf_counter() - t0, 3)
    return out


def _worker_address() -> str | None:
    """The Dask worker running this task (None outside one)."""
    try:
        from distributed import get_worker

        return get_worker().address
    except (ImportError, ValueError):
        return None


def _numba_threads() -> int:
    import numba

    return numba.get_num_threads()


def describe_error(exc: BaseException) -> str:
    """Bad input: its message (it names key and value); anything else: type and message."""
    if isinstance(exc, InputError):
        return str(exc)
    return f"{type(exc).__name__}: {exc}"


# --- running them ---------------------------------------------------------------------------


@dataclass
class WedgeProgress:
    """Counts shown after every change: done (this run), skipped, running, queued, failed."""

    total: int
    done: int
    skipped: int
    running: int
    queued: int
    failed: int
    last: Wedge | None = None


@dataclass
class WedgeRun:
    wedges: list[Wedge]
    manifest: Path
    wall_time: float

    def count(self, status: str) -> int:
        return sum(w.status == status for w in self.wedges)


def default_workers() -> int:
    """The cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def local_cluster(workers: int):
    """A Dask LocalCluster of ``workers`` processes, one thread and one numba thread each."""
    from distributed import LocalCluster

    return LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                        env=dict(WORKER_ENV), dashboard_address=None)


def _ignore_interrupts_plugin():
    """A Dask worker plugin: the local cluster's worker processes ignore SIGINT. Ctrl-C in a
    terminal reaches the whole process group; the command then cancels the wedges and closes
    the cluster itself, instead of every worker printing its own KeyboardInterrupt."""
    from distributed.diagnostics.plugin import WorkerPlugin

    class IgnoreInterrupts(WorkerPlugin):
        name = "vfxbleed-ignore-sigint"

        def setup(self, worker):
            import signal
            import threading

            if threading.current_thread() is threading.main_thread():
                signal.signal(signal.SIGINT, signal.SIG_IGN)

    return IgnoreInterrupts()


def write_manifest(path: Path, header: dict, wedges: list[Wedge]) -> None:
    """wedges.json: ``header`` plus the wedge records, written to .partial and renamed."""
    doc = dict(header, counts={s: sum(w.status == s for w in wedges) for s in (DONE, SKIPPED, FAILED, PENDING)},
               wedges=[w.record() for w in wedges])
    partial = path.with_name(path.name + PARTIAL_SUFFIX)
    with open(partial, "w") as f:
        json.dump(doc, f, indent=2)
        f.write("\n")
        f.flush()
        os.fsync(f.fileno())
    os.replace(partial, path)


def _previous_records(path: Path) -> dict:
    """id -> record of an earlier wedges.json (to keep the wall time of skipped wedges)."""
    try:
        return {r["id"]: r for r in json.loads(path.read_text()).get("wedges", [])}
    except (OSError, ValueError, TypeError, KeyError, AttributeError):
        return {}


def run_wedges(preset: str, wedges: list[Wedge], out_dir: str | os.PathLike, *, setup: Setup = Setup(),
               scheduler: str | None = None, workers: int | None = None,
               progress: Callable[[WedgeProgress], None] | None = None) -> WedgeRun:
    """Bake every PENDING wedge whose cache is not already complete, on a local cluster of
    ``workers`` processes (default: one per core, at most one per wedge) or on the Dask
    scheduler at ``scheduler`` (``tcp://host:port``). wedges.json is rewritten after each
    wedge; a failed wedge is recorded and the others go on. Ctrl-C cancels what is left
    (recorded as PENDING) and raises KeyboardInterrupt after writing wedges.json."""
    out_dir = Path(out_dir).resolve()
    from .io.base import ensure_directory

    ensure_directory(out_dir, "wedge")
    t0 = time.perf_counter()
    manifest = out_dir / WEDGES_FILE
    previous = _previous_records(manifest)
    for w in wedges:
        if w.status == PENDING and cache_is_complete(w, preset, setup):
            w.status = SKIPPED
            old = previous.get(w.id, {})
            if old.get("overrides") == w.overrides and old.get("seed") == w.seed:
                w.wall_time, w.host = old.get("wall_time"), old.get("host")
    header = {"format": FORMAT, "version": VERSION, "vfxbleed_version": __version__, "preset": preset,
              "setup": setup.record(), "started": datetime.now(timezone.utc).isoformat(timespec="seconds")}

    def save():
        write_manifest(manifest, dict(header, wall_time=round(time.perf_counter() - t0, 3)), wedges)

    todo = [w for w in wedges if w.status == PENDING]
    save()
    if todo:
        _bake_on_dask(preset, todo, wedges, setup, scheduler, workers, progress, save)
    elif progress:
        progress(_progress(wedges, 0, None))
    save()
    return WedgeRun(wedges=wedges, manifest=manifest, wall_time=time.perf_counter() - t0)


def _progress(wedges: list[Wedge], slots: int, last: Wedge | None) -> WedgeProgress:
    pending = sum(w.status == PENDING for w in wedges)
    running = min(pending, slots)
    return WedgeProgress(total=len(wedges), done=sum(w.status == DONE for w in wedges),
                         skipped=sum(w.status == SKIPPED for w in wedges), running=running,
                         queued=pending - running, failed=sum(w.status == FAILED for w in wedges),
                         last=last)


def _bake_on_dask(preset, todo, wedges, setup, scheduler, workers, progress, save) -> None:
    from distributed import Client, as_completed

    cluster = None
    try:
        if scheduler:
            try:
                client = Client(scheduler, timeout="20s")
            except (OSError, TimeoutError) as exc:
                raise InputError(f"scheduler {scheduler}: cannot connect ({exc})") from None
        else:
            cluster = local_cluster(min(workers or default_workers(), len(todo)))
            client = Client(cluster)
            client.register_plugin(_ignore_interrupts_plugin())
    except BaseException:
        if cluster is not None:
            cluster.close()
        raise
    by_key = {}
    try:
        for w in todo:
            task = WedgeTask(id=w.id, params=w.params, seed=w.seed, preset=preset, path=str(w.path),
                             attrs=cache_attrs(w, setup), setup=setup)
            future = client.submit(bake_wedge, task, key=f"vfxbleed-wedge-{w.id}-{os.getpid()}-{time.time_ns()}",
                                   pure=False, retries=0)
            by_key[future.key] = (future, w)

        def slots() -> int:
            try:
                return sum(client.nthreads().values())
            except Exception:  # the scheduler went away; the futures will say so
                return 0

        if progress:
            progress(_progress(wedges, slots(), None))
        for future in as_completed([f for f, _ in by_key.values()]):
            w = by_key[future.key][1]
            try:
                result = future.result()
            except Exception as exc:  # the worker died (KilledWorker), or the task could not run
                result = {"status": FAILED, "error": describe_error(exc), "wall_time": None, "host": None}
            w.status, w.error = result["status"], result.get("error")
            w.traceback, w.wall_time, w.host = result.get("traceback"), result.get("wall_time"), result.get("host")
            w.worker, w.numba_threads = result.get("worker"), result.get("numba_threads")
            if w.status == DONE and not w.path.is_file():
                w.status = FAILED
                w.error = (f"{w.path}: the worker on {w.host} wrote it, but it is not here: the output "
                           f"folder must be on storage every node shares, at the same path")
            save()
            if progress:
                progress(_progress(wedges, slots(), w))
    except KeyboardInterrupt:
        client.cancel([f for f, _ in by_key.values()])
        raise
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


# --- looking at them ------------------------------------------------------------------------


def wedge_contact_sheet(wedges: list[Wedge], path: str | os.PathLike, frame: int | None = None,
                        columns: int | None = None, tile: tuple[int, int] = (480, 270)) -> Path:
    """One still per wedge at ``frame`` (default: each cache's last) in a labelled grid PNG,
    ``columns`` wide (default: ceil(sqrt(wedges)), a near-square grid). Failed wedges, and
    wedges without that frame, are empty labelled tiles."""
    from .io.preview import caches_sheet

    tiles = []
    for w in wedges:
        last = w.params.solver.frames if w.params is not None else 0
        f = last if frame is None else int(frame)
        if w.status in (DONE, SKIPPED) and 1 <= f <= last:
            tiles.append((w.path, f, f"{w.label()}\nframe {f}"))
        elif w.status in (DONE, SKIPPED):
            tiles.append((None, None, f"{w.label()}\nno frame {f}"))
        else:
            tiles.append((None, None, w.label()))
    columns = columns or max(1, math.ceil(math.sqrt(len(tiles))))
    caches_sheet(tiles, path, columns=columns, tile=tile)
    return Path(path)

