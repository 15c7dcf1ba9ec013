"""HDF5 particle cache: one file per bake, one group per frame.

The layout is documented in ``docs/cache-format.md`` (and tested against it):
root attributes with the bake's metadata, the collider mesh in ``mesh/``, and
``frames/NNNN`` groups whose datasets are named like Houdini point attributes
(``P``, ``v``, ``id``, ``age``, ``life``, ``emitter``).

Writing goes to ``<target>.partial`` beside the target; every finished frame is
flushed, and only ``finish`` renames the partial file onto the target, so a
target never holds half a bake.
"""
from __future__ import annotations

import functools
import os
import re
from pathlib import Path

import h5py
import numpy as np

import vfxbleed
from vfxbleed.errors import CacheError
from vfxbleed.io.base import FRAME_LAYOUT, BakeInfo, FrameData, ensure_directory, frame_arrays, frame_name, publish

FORMAT = "vfxbleed.particles"
"""Value of the root attribute ``format`` that marks a vfxbleed particle cache."""

VERSION = 1
"""Layout version written by this module; readers accept exactly these versions."""
SUPPORTED_VERSIONS = (1,)

PARTIAL_SUFFIX = ".partial"
COMPRESSION = "lzf"
"""Fast, built into h5py (no plugin needed to read the cache elsewhere)."""

LIBVER = ("earliest", "v110")
"""HDF5 file-format bounds: keep caches readable by HDF5 1.10 and later (DCC tools lag behind)."""

FRAME_DATASETS = ("P", "v", "id", "age", "life", "emitter")
"""Per-frame datasets every frame group holds, in the order they are written."""

# (dtype, trailing shape) of each per-particle dataset; leading dimension is n


def partial_path_for(path: str | os.PathLike) -> Path:
    """The temporary file a bake writes before ``finish``: ``bake.h5`` -> ``bake.h5.partial``."""
    path = Path(path)
    return path.with_name(path.name + PARTIAL_SUFFIX)


def _write_array(group: h5py.Group, name: str, data: np.ndarray) -> None:
    """Write one dataset, chunked + lzf when it has elements, plain when empty (n = 0)."""
    if data.size:
        group.create_dataset(name, data=data, chunks=True, compression=COMPRESSION)
    else:
        group.create_dataset(name, shape=data.shape, dtype=data.dtype)


def _points(name: str, data: np.ndarray) -> np.ndarray:
    """(V, 3) float32 copy of a vertex array, or ValueError naming the array."""
    data = np.asarray(data, dtype=np.float32)
    if data.ndim != 2 or data.shape[1] != 3:
        raise ValueError(f"{name} must have shape (V, 3), got {data.shape}")
    return data


class HDF5Writer:
    """Writer (see ``vfxbleed.io.base.Writer``) for the HDF5 particle cache.

    path : the target file, e.g. ``out/bake.h5``. It is written only by ``finish``;
        until then frames go to ``partial_path`` (``out/bake.h5.partial``).
    """

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        self.partial_path = partial_path_for(self.path)
        self._file: h5py.File | None = None
        self._last_frame: int | None = None
        self._frames_written = 0
        self.finish_without: tuple[str, ...] = ()  # groups only the partial file holds

    def begin(self, info: BakeInfo) -> None:
        """Create ``partial_path`` (and its directory) and write the bake's metadata.

        An existing ``.partial`` file from an earlier, aborted bake is overwritten.
        Raises CacheError naming the path when the directory or file cannot be created.
        """
        if self._file is not None:
            raise RuntimeError(f"{self.path}: begin() called twice")
        parent = self.partial_path.parent
        ensure_directory(parent, "cache")
        try:
            self._file = h5py.File(self.partial_path, "w", libver=LIBVER)
        except OSError as exc:
            raise CacheError(f"{self.partial_path}: cannot create cache file ({exc})") from exc

        try:
            self._write_header(info)
            self._file.flush()
        except BaseException:
            self.abort()
            raise

    def _write_header(self, info: BakeInfo) -> None:
        attrs = self._file.attrs
        attrs["format"] = FORMAT
        attrs["version"] = np.int64(VERSION)
        attrs["fps"] = np.float64(info.fps)
        attrs["frame_start"] = np.int64(info.frame_start)
        attrs["frame_end"] = np.int64(info.frame_end)
        attrs["units"] = "m"
        attrs["up_axis"] = "Y"
        attrs["seed"] = np.int64(info.seed)
        attrs["preset"] = str(info.preset_name)
        attrs["preset_toml"] = str(info.preset_toml)
        attrs["vfxbleed_version"] = str(getattr(vfxbleed, "__version__", "0.1.0"))
        attrs["particle_radius"] = np.float64(info.particle_radius)
        attrs["particle_mass"] = np.float64(info.particle_mass)
        attrs["frames_written"] = np.int64(0)
        attrs["complete"] = False

        if info.mesh_points is not None:
            mesh = self._file.create_group("mesh")
            _write_array(mesh, "points", _points("mesh_points", info.mesh_points))
            if info.mesh_faces is not None:
                faces = np.asarray(info.mesh_faces, dtype=np.int32)
                if faces.ndim != 2 or faces.shape[1] != 3:
                    raise ValueError(f"mesh_faces must have shape (F, 3), got {faces.shape}")
                _write_array(mesh, "faces", faces)
        self._file.create_group("frames")

    def write_frame(self, frame: FrameData) -> None:
        """Write ``frames/NNNN`` and flush, so the frame survives a crash of the bake."""
        if self._file is None:
            raise RuntimeError(f"{self.path}: write_frame() before begin() or after finish()/abort()")
        arrays = frame_arrays(frame)

        frames = self._file["frames"]
        key = frame_name(frame.frame)
        if key in frames:
            raise ValueError(f"{self.path}: frame {frame.frame} written twice")
        group = frames.create_group(key)
        try:
            for name in FRAME_DATASETS:
                _write_array(group, name, arrays[name])
            if frame.mesh_P is not None:
                _write_array(group, "mesh_P", _points(f"frame {frame.frame}: mesh_P", frame.mesh_P))
            group.attrs["time"] = np.float64(frame.time)
            group.attrs["count"] = np.int64(len(arrays["id"]))
        except BaseException:  # no half-written frame group stays in the partial file
            del frames[key]
            raise

        self._frames_written += 1
        self._last_frame = int(frame.frame)
        self._file.attrs["frames_written"] = np.int64(self._frames_written)
        self._file.flush()

    @property
    def file(self) -> h5py.File | None:
        """The open partial file between ``begin`` (or ``resume``) and ``finish``/``abort``;
        the bake writes its solver checkpoint here (``vfxbleed.checkpoint``)."""
        return self._file

    def resume(self) -> h5py.File:
        """Reopen ``partial_path`` of an interrupted bake to append frames (instead of ``begin``).

        Returns the open file. Raises CacheError naming the path when it cannot be opened
        (missing, not a vfxbleed cache, or locked by a bake still running)."""
        if self._file is not None:
            raise RuntimeError(f"{self.path}: resume() after begin()")
        try:
            file = h5py.File(self.partial_path, "r+")
        except OSError as exc:
            raise CacheError(f"{self.partial_path}: cannot reopen the partial cache to resume "
                             f"(corrupt, or locked by a bake still running: {exc})") from exc
        if file.attrs.get("format") != FORMAT or "frames" not in file:
            file.close()
            raise CacheError(f"{self.partial_path}: not a vfxbleed partial cache; cannot resume")
        self._file = file
        self.keep_frames(None)
        return file

    def keep_frames(self, last: int | None) -> None:
        """Delete the frame groups after frame ``last`` (None: keep all) and recount
        ``frames_written``: a resumed bake continues after its checkpoint's frame."""
        frames = self._file["frames"]
        numbers = sorted(int(k) for k in frames.keys() if k.isdigit())
        if last is not None:
            for n in numbers:
                if n > last:
                    del frames[frame_name(n)]
            numbers = [n for n in numbers if n <= last]
        self._frames_written = len(numbers)
        self._last_frame = numbers[-1] if numbers else None
        self._file.attrs["frames_written"] = np.int64(self._frames_written)
        self._file.flush()

    def finish(self) -> None:
        """Mark the cache complete, close it and rename it onto the target (atomic).

        When ``finish_without`` names groups (the bake's solver checkpoint), the finished
        cache is a copy of the partial file without them, so it holds no dead space."""
        if self._file is None:
            raise RuntimeError(f"{self.path}: finish() before begin() or after finish()/abort()")
        if self.finish_without:
            self._finish_copy()
            return
        if self._last_frame is not None:
            self._file.attrs["frame_end"] = np.int64(self._last_frame)
        self._file.attrs["complete"] = True
        self._file.close()
        self._file = None
        publish(self.partial_path, self.path, "finished cache ")

    def _finish_copy(self) -> None:
        """finish(): copy everything but ``finish_without`` into ``<target>.compact.partial``
        (raw chunks, not recompressed), mark it complete, rename it onto the target and delete
        the partial file. Until the rename the partial file is untouched (still resumable)."""
        src = self._file
        tmp = self.path.with_name(self.path.name + ".compact" + PARTIAL_SUFFIX)
        try:
            with h5py.File(tmp, "w", libver=LIBVER) as out:
                for key in src.attrs:
                    attr = src.attrs.get_id(key)
                    out.attrs.create(key, src.attrs[key], dtype=attr.dtype)
                for name in src:
                    if name not in self.finish_without:
                        src.copy(src[name], out, name=name)
                if self._last_frame is not None:
                    out.attrs["frame_end"] = np.int64(self._last_frame)
                out.attrs["complete"] = True
            os.replace(tmp, self.path)
        except BaseException as exc:
            tmp.unlink(missing_ok=True)
            if isinstance(exc, OSError):
                raise CacheError(f"{self.path}: cannot write the finished cache ({exc.strerror or exc})") from exc
            raise
        self._file = None
        src.close()
        self.partial_path.unlink(missing_ok=True)

    def abort(self) -> None:
        """Close the file and keep ``partial_path`` with every frame written so far. Safe to repeat."""
        if self._file is None:
            return
        file, self._file = self._file, None
        try:
            file.close()
        except Exception:  # the bake is already failing; keep whatever reached the disk
            pass


def _plain(value):
    """HDF5 attribute value as a plain Python value (numpy scalar -> int/float/bool;
    fixed-length byte strings, as C and Fortran tools write them, -> str)."""
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, bytes):
        return value.decode("utf-8", "replace")
    if isinstance(value, np.ndarray):
        return value.tolist()
    return value


def _dtype_name(dtype: np.dtype) -> str:
    """A dtype in words: float32, int64, a string, an object (variable length, reference)..."""
    if dtype.fields is not None:
        return f"compound {dtype}"
    if dtype.kind == "O":
        return "object (variable-length or reference data)"
    if dtype.kind == "V":
        return "opaque bytes" if dtype.subdtype is None else f"array {dtype}"
    if dtype.kind in "SU":
        return f"string ({dtype})"
    return str(dtype)


def _check_finite(path: Path, where: str, data: np.ndarray) -> None:
    bad = ~np.isfinite(data)
    if bad.any():
        raise CacheError(f"{path}: {where} holds {int(bad.sum())} NaN or infinite values "
                         "(a bake that blew up, or a corrupt file)")


def _frame_range(frames: list[int]) -> str:
    if not frames:
        return "the cache has no frames"
    if frames == list(range(frames[0], frames[-1] + 1)):
        return f"frames {frames[0]}-{frames[-1]}"
    return f"{len(frames)} frames between {frames[0]} and {frames[-1]}"


MAX_DATASET_BYTES = 1 << 32
"""Largest dataset the reader loads (4 GiB: 350 million particle positions). A corrupt
header may declare any shape, and reading it would try to allocate all of it."""

# Root attributes the readers use: name -> (check, what it must be)
_ROOT_CHECKS = {
    "fps": (lambda v: _is_number(v) and v > 0, "a positive number"),
    "frame_start": (lambda v: _is_integer(v), "an integer"),
    "frame_end": (lambda v: _is_integer(v), "an integer"),
    "seed": (lambda v: _is_integer(v), "an integer"),
    "particle_radius": (lambda v: _is_number(v) and v > 0, "a positive number"),
    "particle_mass": (lambda v: _is_number(v) and v > 0, "a positive number"),
}

# Dtype kinds a reader accepts, per dataset: real floats or integers, never strings,
# objects, references, opaque or compound data (nothing to decode, nothing to unpickle).
_FLOAT, _INTEGER = "f", "iu"
_FRAME_KINDS = {"P": _FLOAT, "v": _FLOAT, "id": _INTEGER, "age": _FLOAT, "life": _FLOAT,
                "emitter": _INTEGER}
_FRAME_TAILS = {"P": (3,), "v": (3,), "id": (), "age": (), "life": (), "emitter": ()}


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and bool(np.isfinite(v))


def _is_integer(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _read_attrs(node) -> dict:
    """Attributes as plain values; one HDF5 cannot read (corrupt, exotic type) -> the
    ``_UNREADABLE`` marker, so only the attributes a reader needs make it fail."""
    out = {}
    for key in node.attrs.keys():
        try:
            out[key] = _plain(node.attrs[key])
        except Exception:  # h5py raises OSError, TypeError, ValueError for odd attributes
            out[key] = _UNREADABLE
    return out


def _guarded(method):
    """A reader method whose h5py failures on a damaged file (OSError, RuntimeError "bad
    heap free list", KeyError, ValueError, TypeError from HDF5's internals) become a
    CacheError naming the file: what is corrupt in a file is bad input, not a bug."""
    @functools.wraps(method)
    def wrapper(self, *args, **kwargs):
        try:
            return method(self, *args, **kwargs)
        except CacheError:
            raise
        except (OSError, RuntimeError, KeyError, ValueError, TypeError) as exc:
            raise CacheError(f"{self.path}: corrupt cache, HDF5 cannot read it "
                             f"({type(exc).__name__}: {exc})") from None
    return wrapper


class _Unreadable:
    def __repr__(self) -> str:
        return "<unreadable>"


_UNREADABLE = _Unreadable()


class ParticleCache:
    """A vfxbleed HDF5 particle cache open for reading. Use ``open_cache`` to make one.

    Frames are read one at a time (``read_frame``); nothing is loaded up front
    except the root attributes and the list of frame numbers. Every dataset is checked
    (dtype kind, shape, size, finite values) before or as it is read; a problem is a
    CacheError naming the file and the dataset.
    """

    def __init__(self, path: Path, file: h5py.File):
        self.path = path
        self._file = file
        self._attrs = _read_attrs(file)
        for name, (ok, what) in _ROOT_CHECKS.items():
            if name not in self._attrs:
                raise CacheError(f"{path}: root attribute {name} is missing")
            if not ok(self._attrs[name]):
                raise CacheError(f"{path}: root attribute {name} = {self._attrs[name]!r}: expected {what}")
        for name in ("frames", "mesh"):
            node = self._node(name)
            if node is not None and not isinstance(node, h5py.Group):
                raise CacheError(f"{path}: /{name} is a {type(node).__name__.lower()}, expected a group")
        self._groups: dict[int, str] = {}
        frames = self._node("frames")
        if frames is not None:
            for key in frames.keys():
                try:
                    self._groups[int(key)] = key
                except ValueError:
                    continue

    def __enter__(self) -> ParticleCache:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        self._file.close()

    @property
    def attrs(self) -> dict:
        """Root attributes as plain Python values (a copy)."""
        return dict(self._attrs)

    @property
    def fps(self) -> float:
        return float(self._attrs["fps"])

    @property
    def frame_start(self) -> int:
        return int(self._attrs["frame_start"])

    @property
    def frame_end(self) -> int:
        return int(self._attrs["frame_end"])

    @property
    def frames(self) -> list[int]:
        """Sorted frame numbers present in the file."""
        return sorted(self._groups)

    @property
    @_guarded
    def mesh_points(self) -> np.ndarray | None:
        """(V, 3) float32 collider vertices at the first frame, metres, or None."""
        if self._node("mesh/points") is None:
            if self._node("mesh/faces") is not None:
                raise CacheError(f"{self.path}: mesh/faces is there but mesh/points is missing")
            return None
        return self._points(self._node("mesh"), "points", self._mesh_vertex_count())

    @property
    @_guarded
    def mesh_faces(self) -> np.ndarray | None:
        """(F, 3) int32 collider triangles, or None."""
        mesh = self._node("mesh")
        if mesh is None or self._node("mesh/faces") is None:
            return None
        faces = self._read(self._dataset(mesh, "faces", _INTEGER, (3,)))
        count = self._mesh_vertex_count()
        if count is None:
            raise CacheError(f"{self.path}: mesh/faces is there but mesh/points is missing")
        bad = (faces < 0) | (faces >= count)
        if bad.any():
            raise CacheError(f"{self.path}: mesh/faces: {int(bad.any(axis=1).sum())} triangles index "
                             f"vertices outside 0..{count - 1} (first: {faces[bad.any(axis=1)][0].tolist()})")
        return faces.astype(np.int32, copy=False)

    def _mesh_vertex_count(self) -> int | None:
        mesh = self._node("mesh")
        if mesh is None or self._node("mesh/points") is None:
            return None
        return int(self._dataset(mesh, "points", _FLOAT, (3,)).shape[0])

    def _node(self, name: str):
        """The group or dataset at ``name``, or None when absent or a dangling link;
        CacheError for external links (a cache never points into other files)."""
        parent, _, leaf = name.rpartition("/")
        try:
            node = self._node(parent) if parent else self._file
            if not isinstance(node, h5py.Group):
                return None
            link = node.get(leaf, getlink=True)
            if link is None:
                return None
            if isinstance(link, h5py.ExternalLink):
                raise CacheError(f"{self.path}: /{name} is an external link to {link.filename}; "
                                 "a vfxbleed cache holds all its data itself")
            return node.get(leaf)
        except CacheError:
            raise
        except (KeyError, OSError, ValueError, RuntimeError) as exc:
            raise CacheError(f"{self.path}: /{name} cannot be opened, the file is corrupt ({exc})") from None

    def _dataset(self, group: h5py.Group, name: str, kinds: str, tail: tuple) -> h5py.Dataset:
        """``group[name]`` checked to be a dataset of a dtype of ``kinds`` and shape
        ``(n, *tail)``, not larger than MAX_DATASET_BYTES; CacheError otherwise."""
        where = f"{group.name.strip('/')}/{name}"
        obj = self._node(where)
        if obj is None:
            raise CacheError(f"{self.path}: {where} is missing")
        if not isinstance(obj, h5py.Dataset):
            raise CacheError(f"{self.path}: {where} is a {type(obj).__name__.lower()}, expected a dataset")
        try:
            dtype, shape = obj.dtype, obj.shape
        except Exception as exc:  # an unknown HDF5 type class
            raise CacheError(f"{self.path}: {where} has a data type vfxbleed cannot read ({exc})") from None
        if dtype.kind not in kinds or dtype.fields is not None or dtype.subdtype is not None:
            want = "float" if kinds == _FLOAT else "integer"
            raise CacheError(f"{self.path}: {where} has dtype {_dtype_name(dtype)}, expected {want} numbers")
        letter = "n" if group.name.startswith("/frames") else "V" if name != "faces" else "F"
        if shape is None or len(shape) != 1 + len(tail) or tuple(shape[1:]) != tail:
            want = "(" + ", ".join([letter, *map(str, tail)]) + (",)" if not tail else ")")
            raise CacheError(f"{self.path}: {where} has shape {shape}, expected {want}")
        if obj.size * dtype.itemsize > MAX_DATASET_BYTES:
            raise CacheError(f"{self.path}: {where} declares shape {shape} ({obj.size * dtype.itemsize / 2**30:.0f} "
                             f"GiB), more than the {MAX_DATASET_BYTES / 2**30:.0f} GiB a reader loads: corrupt")
        return obj

    def _read(self, dataset: h5py.Dataset) -> np.ndarray:
        try:
            return dataset[()]
        except Exception as exc:  # corrupt chunks: OSError; unknown filters: OSError/ValueError
            raise CacheError(f"{self.path}: {dataset.name.strip('/')} cannot be read, the file is "
                             f"corrupt or truncated ({exc})") from None

    def _points(self, group: h5py.Group, name: str, count: int | None) -> np.ndarray:
        """(V, 3) float32 vertices, finite, V == ``count`` when given."""
        data = self._read(self._dataset(group, name, _FLOAT, (3,)))
        where = f"{group.name.strip('/')}/{name}"
        if count is not None and len(data) != count:
            raise CacheError(f"{self.path}: {where} has {len(data)} vertices, mesh/points has {count}")
        _check_finite(self.path, where, data)
        return data.astype(np.float32, copy=False)

    def _group(self, frame: int) -> h5py.Group:
        key = self._groups.get(int(frame))
        if key is None:
            raise CacheError(f"{self.path}: frame {frame} is not in the cache ({_frame_range(self.frames)})")
        group = self._node(f"frames/{key}")
        if not isinstance(group, h5py.Group):
            raise CacheError(f"{self.path}: frames/{key} is {'missing' if group is None else 'a dataset'}, "
                             "expected a frame group")
        return group

    @_guarded
    def read_frame(self, frame: int) -> FrameData:
        """The particles of one frame; reads only that frame's group. CacheError naming the
        dataset when one is missing, of the wrong dtype or shape, non-finite, or the
        datasets disagree on the particle count."""
        group = self._group(frame)
        datasets, time = self._frame_layout(group)
        arrays = {}
        for name, dataset in datasets.items():
            data = self._read(dataset)
            if _FRAME_KINDS[name] == _FLOAT:
                _check_finite(self.path, f"{group.name.strip('/')}/{name}", data)
            arrays[name] = data
        mesh_P = None
        if self._node(f"{group.name.strip('/')}/mesh_P") is not None:
            mesh_P = self._points(group, "mesh_P", self._mesh_vertex_count())
        return FrameData(frame=int(frame), time=float(time), mesh_P=mesh_P,
                         **{k: a.astype(FRAME_LAYOUT[k][0], copy=False) for k, a in arrays.items()})

    def _frame_layout(self, group: h5py.Group) -> tuple[dict[str, h5py.Dataset], float]:
        """The frame's datasets, checked without reading them (dtype, shape, one particle
        count), and its ``time`` attribute."""
        datasets = {name: self._dataset(group, name, _FRAME_KINDS[name], _FRAME_TAILS[name])
                    for name in FRAME_DATASETS}
        counts = {name: d.shape[0] for name, d in datasets.items()}
        where = group.name.strip("/")
        if len(set(counts.values())) > 1:
            raise CacheError(f"{self.path}: {where}: datasets disagree on the particle count "
                             f"({', '.join(f'{k} {n}' for k, n in counts.items())})")
        time = _read_attrs(group).get("time")
        if not _is_number(time):
            raise CacheError(f"{self.path}: {where} attribute time = {time!r}: expected a number of seconds")
        return datasets, float(time)

    @_guarded
    def mesh_at(self, frame: int) -> np.ndarray | None:
        """(V, 3) float32 collider vertices at ``frame``: its ``mesh_P`` if stored, else
        ``mesh/points``; None when the cache holds no mesh."""
        group = self._group(frame)
        if self._node(f"{group.name.strip('/')}/mesh_P") is not None:
            return self._points(group, "mesh_P", self._mesh_vertex_count())
        return self.mesh_points

    @_guarded
    def summary(self) -> dict:
        """What ``vfxbleed info`` prints.

        Returns a dict: ``path``, ``frames`` (sorted ints), ``counts`` {frame: n},
        ``bounds`` {"min": [x, y, z], "max": [x, y, z]} in metres over all frames
        (None when no frame has particles), ``attributes`` {frame: [dataset names]},
        ``mesh`` {"points": V, "faces": F} or None, ``root`` (root attributes).
        Reads each frame's ``P`` once, one frame at a time, and checks the layout (dtype,
        shape, count, time) of every frame's datasets without reading them.
        """
        counts, attributes = {}, {}
        low = np.full(3, np.inf)
        high = np.full(3, -np.inf)
        for frame in self.frames:
            group = self._group(frame)
            attributes[frame] = sorted(group.keys())
            P = self._read(self._frame_layout(group)[0]["P"])
            if self._node(f"{group.name.strip('/')}/mesh_P") is not None:
                shape = self._dataset(group, "mesh_P", _FLOAT, (3,)).shape
                if shape[0] != self._mesh_vertex_count():
                    raise CacheError(f"{self.path}: {group.name.strip('/')}/mesh_P has {shape[0]} "
                                     f"vertices, mesh/points has {self._mesh_vertex_count()}")
            _check_finite(self.path, f"{group.name.strip('/')}/P", P)
            counts[frame] = int(P.shape[0])
            if P.shape[0]:
                low = np.minimum(low, P.min(axis=0))
                high = np.maximum(high, P.max(axis=0))
        bounds = None
        if np.isfinite(low).all():
            bounds = {"min": low.tolist(), "max": high.tolist()}
        mesh = None
        points = self.mesh_points
        if points is not None:
            faces = self.mesh_faces
            mesh = {"points": int(points.shape[0]), "faces": 0 if faces is None else int(faces.shape[0])}
        return {
            "path": str(self.path),
            "frames": self.frames,
            "counts": counts,
            "bounds": bounds,
            "attributes": attributes,
            "mesh": mesh,
            "root": self.attrs,
        }


def open_cache(path: str | os.PathLike) -> ParticleCache:
    """Open a vfxbleed HDF5 particle cache for reading (use as a context manager).

    Raises CacheError naming the path when the file is missing, not HDF5, truncated or
    corrupt, lacks ``format = "vfxbleed.particles"``, has an unsupported ``version``, or
    lacks the root attributes readers use; datasets are checked as they are read
    (docs/cache-format.md, "Reading one frame with h5py").
    A ``.partial`` file of an aborted bake opens too (its ``complete`` attribute is False).
    """
    path = Path(path)
    if not path.exists():
        raise CacheError(f"{path}: no such file")
    if not path.is_file():
        raise CacheError(f"{path}: not a file")
    try:
        file = h5py.File(path, "r")
    except (OSError, ValueError, RuntimeError) as exc:
        if not h5py.is_hdf5(path):
            raise CacheError(f"{path}: not an HDF5 file") from exc
        stored = re.search(r"truncated file: eof = (\d+).*stored_eof = (\d+)", str(exc))
        if stored:
            raise CacheError(f"{path}: truncated: the file has {stored[1]} bytes, its header says "
                             f"{stored[2]} (an interrupted copy or a full disk?)") from exc
        raise CacheError(f"{path}: cannot open HDF5 file, corrupt or locked by a running bake ({exc})") from exc
    try:
        fmt = _plain(file.attrs.get("format"))
        if fmt != FORMAT:
            raise CacheError(f"{path}: attribute format = {fmt!r}, expected {FORMAT!r}: not a vfxbleed particle cache")
        version = _plain(file.attrs.get("version"))
        if not _is_integer(version) or version not in SUPPORTED_VERSIONS:
            newer = _is_integer(version) and version > max(SUPPORTED_VERSIONS)
            raise CacheError(
                f"{path}: attribute version = {version!r} is not supported "
                f"(this vfxbleed reads version {', '.join(map(str, SUPPORTED_VERSIONS))}"
                f"{'; the cache was written by a newer vfxbleed: upgrade to read it' if newer else ''})"
            )
        return ParticleCache(path, file)
    except CacheError:
        file.close()
        raise
    except Exception as exc:
        file.close()
        raise CacheError(f"{path}: corrupt cache ({exc})") from exc
