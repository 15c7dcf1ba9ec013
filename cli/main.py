"""The ``vfxbleed`` command: a thin click front end over the vfxbleed library.

Exit codes: 0 success, 2 bad input or usage (the message names what is wrong),
1 internal error, 3 the simulation became unstable (``bake``; frames before it kept in
the partial cache), 130 interrupted by Ctrl-C and 143 by SIGTERM (finished frames kept in
the partial cache; ``bake --resume`` continues).
"""
from __future__ import annotations

import os
import shlex
import sys
import traceback

import click

from vfxbleed.errors import InputError


def _floats(text: str, count: int, option: str) -> tuple:
    try:
        values = tuple(float(x) for x in text.split(","))
    except ValueError:
        values = ()
    if len(values) != count or not all(map(_finite, values)):
        raise click.BadParameter(f"{text!r}: expected {count} comma-separated numbers", param_hint=option)
    return values


def _finite(x: float) -> bool:
    return x == x and abs(x) != float("inf")


def _option_overrides(frames=None, fps=None, clip=None, animate=None, mesh_fps=None
                      ) -> list[str]:
    """The ``--set`` lines the shorthand options of ``bake`` and ``wedge`` stand for."""
    out = []
    if frames is not None:
        out.append(f"solver.frames={frames}")
    if fps is not None:
        out.append(f"solver.fps={fps}")
    if clip is not None:
        out.append(f'animation.clip="{clip}"')
    if animate is not None:
        out.append(f'animation.builtin="{animate}"')
    if mesh_fps is not None:
        out.append(f"animation.fps={mesh_fps}")
    return out


def _writer_options(f):
    """--vdb, --usd and --voxel-size, shared by ``bake`` and ``export``."""
    f = click.option("--voxel-size", type=float, help="VDB voxel size in metres "
                     "(default: the particle radius).")(f)
    f = click.option("--usd", "usd_path", type=click.Path(dir_okay=False),
                     help="Write a USD point cache (.usdc) here.")(f)
    f = click.option("--vdb", "vdb_dir", type=click.Path(file_okay=False),
                     help="Write OpenVDB volumes (blood.NNNN.vdb) to this folder.")(f)
    return f


def _extra_writers(vdb_dir, usd_path, voxel_size) -> list:
    out = []
    if voxel_size is not None and not (voxel_size > 0 and _finite(voxel_size)):
        raise click.BadParameter(f"{voxel_size}: must be a positive number of metres",
                                 param_hint="--voxel-size")
    if vdb_dir:
        from vfxbleed.io.vdb import VDBWriter

        out.append(VDBWriter(vdb_dir, voxel_size=voxel_size))
    if usd_path:
        from vfxbleed.io.usd import USDWriter

        if not str(usd_path).endswith((".usdc", ".usd")):
            raise click.BadParameter(f"{usd_path}: expected a .usdc or .usd file", param_hint="--usd")
        out.append(USDWriter(usd_path))
    return out


class _Progress:
    """Frame, live particles, simulated vs wall time: a bar on a terminal, a line per
    frame in logs (render farms)."""

    def __init__(self, frames: int):
        self.frames = frames
        self.tty = sys.stderr.isatty()

    def __call__(self, p) -> None:
        text = (f"frame {p.frame:04d}/{p.frames:04d}  live {p.live:7d}  sim {p.sim_time:7.3f} s  "
                f"wall {p.wall_time:7.1f} s")
        if self.tty:
            done = int(30 * p.frame / p.frames)
            click.echo(f"\r[{'#' * done}{'.' * (30 - done)}] {text}", err=True, nl=False)
        else:
            click.echo(text, err=True)

    def close(self) -> None:
        if self.tty:
            click.echo("", err=True)


class Main(click.Group):
    """Maps library errors onto exit codes."""

    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except InputError as exc:
            click.echo(f"vfxbleed: error: {exc}", err=True)
            ctx.exit(2)
        except (click.exceptions.Exit, click.exceptions.Abort, click.ClickException):
            raise
        except Exception:  # internal error: show the traceback, exit 1
            traceback.print_exc()
            ctx.exit(1)


@click.group(cls=Main, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="vfxbleed")
def main():
    """Bake SPH blood on characters into HDF5 particle caches."""


@main.command()
@click.argument("preset")
@click.option("--mesh", "mesh_path", type=click.Path(dir_okay=False), help="Character mesh "
              "(OBJ, PLY, STL, glTF/GLB); default: the built-in character.")
@click.option("--scale", type=float, default=1.0, show_default=True, help="Mesh units to metres.")
@click.option("--at", "at", metavar="X,Y,Z", help="Wound centre: world point snapped to the surface.")
@click.option("--ray", "ray", metavar="OX,OY,OZ,DX,DY,DZ", help="Wound centre: first hit of a ray.")
@click.option("--frames", type=int, help="Frames to bake (solver.frames).")
@click.option("--fps", type=float, help="Frames per second (solver.fps).")
@click.option("--seed", type=int, default=0, show_default=True, help="Random seed.")
@click.option("--out", "out", type=click.Path(dir_okay=False), default="out/bake.h5",
              show_default=True, help="HDF5 cache to write.")
@click.option("--set", "overrides", multiple=True, metavar="SECTION.KEY=VALUE",
              help="Override a preset value (repeatable).")
@click.option("--quiet", is_flag=True, help="No progress bar.")
@click.option("--clip", help="glTF clip by name or index (default: the first clip).")
@click.option("--animate", metavar="NAME", help="Animate the built-in character (arm_swing, "
              "elbow_bend).")
@click.option("--mesh-fps", type=float, help="Frame rate of a numbered mesh sequence.")
@_writer_options
@click.option("--preview", "preview_dir", type=click.Path(file_okay=False),
              help="Write preview stills (preview.NNNN.png) to this folder while baking.")
@click.option("--preview-every", type=click.IntRange(min=1), default=10, show_default=True,
              help="Render a preview every K frames (and the last frame).")
@click.option("--resume", is_flag=True, help="Continue an interrupted bake from the last finished "
              "frame of OUT.partial (same preset, seed, mesh and settings); without one, bake from "
              "frame 1.")
@click.option("--on-instability", type=click.Choice(["stop", "drop"]), default="stop",
              show_default=True, help="When the simulation blows up (non-finite values, particles "
              "far outside the scene, density over 3x rest): stop (exit 3, finished frames kept) "
              "or drop the unstable particles with a warning.")
def bake(preset, mesh_path, scale, at, ray, frames, fps, seed, out, overrides, quiet, clip, animate,
         mesh_fps, vdb_dir, usd_path, voxel_size, preview_dir, preview_every, resume, on_instability):
    """Bake PRESET (a name from presets/ or a TOML file) into an HDF5 cache."""
    from vfxbleed.bake import BakeInterrupted, BakeUnstable, bake as run_bake
    from vfxbleed.io.hdf5 import HDF5Writer
    from vfxbleed.presets import load_preset
    from vfxbleed.scene import Placement, load_character

    if at and ray:
        raise click.UsageError("give --at or --ray, not both")
    placement = Placement(at=_floats(at, 3, "--at") if at else None,
                          ray=_floats(ray, 6, "--ray") if ray else None)
    extra = list(overrides) + _option_overrides(frames=frames, fps=fps, clip=clip,
                                                animate=animate, mesh_fps=mesh_fps)
    params = load_preset(preset, extra)
    if not (scale > 0 and _finite(scale)):
        raise click.BadParameter(f"{scale}: must be a positive number", param_hint="--scale")
    character = load_character(mesh_path, scale, params.animation)
    writers = [HDF5Writer(out), *_extra_writers(vdb_dir, usd_path, voxel_size)]
    if preview_dir:
        from vfxbleed.io.preview import PreviewWriter

        writers.append(PreviewWriter(preview_dir, every=preview_every))
    show = None if quiet else _Progress(params.solver.frames)
    try:
        result = run_bake(params, character, writers, placement=placement, seed=seed,
                          preset_name=preset, progress=show, resume=resume,
                          on_instability=on_instability,
                          warn=lambda m: click.echo(f"\nvfxbleed: warning: {m}", err=True))
    except BakeInterrupted as exc:
        click.echo(f"\nvfxbleed: {exc}", err=True)
        if exc.partial:
            again = [a for a in sys.argv[1:] if a != "--resume"]
            click.echo(f"vfxbleed: resume with: vfxbleed {' '.join(map(shlex.quote, again))} --resume",
                       err=True)
        sys.exit(143 if exc.signal_name == "SIGTERM" else 130)
    except BakeUnstable as exc:
        click.echo(f"\nvfxbleed: error: {exc}", err=True)
        sys.exit(BakeUnstable.exit_code)
    finally:
        if show is not None:
            show.close()
    click.echo(f"baked {result.frames} frames, {result.emitters} emitters, {result.live} live "
               f"particles, {result.sim_time:.2f} s simulated in {result.wall_time:.1f} s "
               f"({result.substeps} substeps) -> {os.fspath(out)}")


@main.group(invoke_without_command=True)
@click.pass_context
def presets(ctx):
    """List presets with a one-line description."""
    if ctx.invoked_subcommand is None:
        from vfxbleed.presets import describe, preset_names

        for name in preset_names():
            click.echo(f"{name:20s} {describe(name)}")


@presets.command("show")
@click.argument("name")
@click.option("--set", "overrides", multiple=True, metavar="SECTION.KEY=VALUE")
def presets_show(name, overrides):
    """Print the resolved parameters of preset NAME as TOML."""
    from vfxbleed.presets import load_preset, to_toml

    click.echo(to_toml(load_preset(name, list(overrides))), nl=False)


@main.command()
@click.argument("cache", type=click.Path(dir_okay=False))
def info(cache):
    """Frames, particle counts, bounds and attributes of a CACHE; for a mesh file (OBJ,
    PLY, STL, glTF), its size and animation clips."""
    from vfxbleed.io.hdf5 import open_cache

    if cache.lower().endswith((".glb", ".gltf", ".obj", ".ply", ".stl")):
        _mesh_info(cache)
        return
    with open_cache(cache) as c:
        s = c.summary()
    root = s["root"]
    click.echo(f"{cache}: {root.get('format')} v{root.get('version')}, preset {root.get('preset')!r}, "
               f"seed {root.get('seed')}, {root.get('fps')} fps")
    frames = s["frames"]
    if frames:
        click.echo(f"frames {frames[0]}-{frames[-1]} ({len(frames)})")
    else:
        click.echo("frames: none")
    if s["mesh"]:
        click.echo(f"mesh: {s['mesh']['points']} points, {s['mesh']['faces']} faces")
    if s["bounds"]:
        lo, hi = s["bounds"]["min"], s["bounds"]["max"]
        click.echo("bounds: min (" + ", ".join(f"{x:.4f}" for x in lo) + ")  max ("
                   + ", ".join(f"{x:.4f}" for x in hi) + ")")
    if frames:
        click.echo("attributes: " + ", ".join(s["attributes"][frames[0]]))
        click.echo("particles per frame:")
        for f in frames:
            click.echo(f"  {f:04d} {s['counts'][f]}")


@main.command()
@click.argument("cache", type=click.Path(dir_okay=False))
@_writer_options
@click.option("--frames", "frame_range", metavar="A-B", help="Only these frames (default: all).")
def export(cache, vdb_dir, usd_path, voxel_size, frame_range):
    """Re-export an HDF5 CACHE as OpenVDB volumes and/or a USD point cache."""
    from vfxbleed.export import export_cache, parse_frame_range

    if not vdb_dir and not usd_path:
        raise click.UsageError("nothing to export: give --vdb DIR and/or --usd FILE")
    rng = None
    if frame_range:
        try:
            rng = parse_frame_range(frame_range)
        except ValueError as exc:
            raise click.BadParameter(str(exc), param_hint="--frames") from None
    writers = _extra_writers(vdb_dir, usd_path, voxel_size)
    frames = export_cache(cache, writers, rng)
    where = ", ".join(str(p) for p in (vdb_dir, usd_path) if p)
    click.echo(f"exported frames {frames[0]}-{frames[-1]} ({len(frames)}) of {cache} -> {where}")


@main.command()
@click.argument("cache", type=click.Path(dir_okay=False))
@click.option("--frame", type=int, help="Frame to render (default: the last).")
@click.option("-o", "--out", "out", type=click.Path(dir_okay=False), required=True,
              help="PNG to write.")
@click.option("--contact-sheet", is_flag=True, help="A grid of frames instead of one still.")
@click.option("--frames", "frame_range", metavar="A-B", help="Contact sheet frames (default: all).")
@click.option("--count", type=click.IntRange(min=1), default=12, show_default=True,
              help="Tiles of a contact sheet, evenly spaced over the frames.")
@click.option("--columns", type=click.IntRange(min=1), default=4, show_default=True)
@click.option("--size", default="1280x720", show_default=True, metavar="WxH",
              help="Still size in pixels.")
def preview(cache, frame, out, contact_sheet, frame_range, count, columns, size):
    """Render a preview still (or a contact sheet) of an HDF5 CACHE."""
    from vfxbleed.export import parse_frame_range
    from vfxbleed.io.hdf5 import open_cache
    from vfxbleed.io.preview import contact_sheet as sheet, preview_from_cache

    try:
        w, h = (int(x) for x in size.lower().split("x"))
        assert w > 0 and h > 0
    except (ValueError, AssertionError):
        raise click.BadParameter(f"{size!r}: expected WIDTHxHEIGHT", param_hint="--size") from None
    with open_cache(cache) as c:
        frames = c.frames
    if not frames:
        raise InputError(f"{cache}: the cache holds no frames")
    if contact_sheet:
        if frame_range:
            try:
                lo, hi = parse_frame_range(frame_range)
            except ValueError as exc:
                raise click.BadParameter(str(exc), param_hint="--frames") from None
            frames = [f for f in frames if lo <= f <= hi]
            if not frames:
                raise InputError(f"{cache}: no frames in {frame_range}")
        pick = sorted({frames[round(i * (len(frames) - 1) / max(count - 1, 1))]
                       for i in range(min(count, len(frames)))})
        sheet(cache, pick, out, columns=columns, tile=(w // columns if w >= 4 * columns else 480,
                                                       h // columns if h >= 4 * columns else 270))
        click.echo(f"contact sheet of frames {', '.join(map(str, pick))} -> {out}")
    else:
        frame = frames[-1] if frame is None else frame
        preview_from_cache(cache, frame, out, size=(w, h))
        click.echo(f"frame {frame} -> {out}")


def _mesh_info(path: str) -> None:
    from vfxbleed.io.mesh import load_mesh

    m = load_mesh(path)
    lo, hi = m.bounds
    click.echo(f"{path}: {len(m.vertices)} vertices, {len(m.faces)} triangles, "
               f"{'closed' if m.is_watertight else 'open'}")
    if m.metadata.get("flipped_normals"):
        click.echo("normals: the file's faces are wound inside out; vfxbleed flips them on load")
    click.echo("bounds (file units): min (" + ", ".join(f"{x:.4g}" for x in lo) + ")  max ("
               + ", ".join(f"{x:.4g}" for x in hi) + ")")
    groups = m.metadata.get("face_groups", {})
    if groups:
        click.echo("groups: " + ", ".join(f"{k} ({len(v)})" for k, v in sorted(groups.items())))
    if path.lower().endswith((".glb", ".gltf")):
        from vfxbleed.animation.gltf import list_clips

        clips = list_clips(path)
        click.echo(f"clips: {len(clips)}" if clips else "clips: none (static)")
        for c in clips:
            name = c["name"] or "(unnamed)"
            click.echo(f"  {c['index']}: {name}  {c['duration']:.3f} s")


from cli.wedge import wedge  # noqa: E402  (a command of its own module; imports only click)

main.add_command(wedge)

from cli.bench import bench  # noqa: E402

main.add_command(bench)


if __name__ == "__main__":
    main()
