"""Preset -> scene: load the character, build colliders, lay out the wound's emitters.

The wound's centre is the preset's landmark on the built-in character, or where the
artist puts it on any mesh: ``at`` (a world point, snapped to the closest surface point)
or ``ray`` (origin + direction, first hit). A cut runs through the centre along the
landmark's tangent (on other meshes: the world X axis projected onto the tangent plane)
and is resampled at ``emitter_spacing`` particle radii along the skin.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .colliders.box import box_walls
from .colliders.mesh import MeshCollider
from .colliders.plane import GroundPlane
from .emitters import (EmitterBinding, Surface, bind, closest_on_triangles, cut_points, ray_pick,
                       snap)
from .spawning import make_schedule
from .spawning.disk_offset import tangent_frame
from .errors import InputError, PresetError
from .params import BakeParams


@dataclass(frozen=True)
class Placement:
    """Where the artist put the wound: a world point or a ray (or neither)."""

    at: tuple[float, float, float] | None = None
    ray: tuple[float, float, float, float, float, float] | None = None


@dataclass(frozen=True)
class Character:
    """The mesh blood runs over: name, vertices (V,3) m, faces (F,3), landmarks by name,
    and named face groups ({name: (k,) face indices}: nodes, meshes, materials)."""

    name: str
    vertices: np.ndarray
    faces: np.ndarray
    landmarks: dict
    face_groups: dict = None
    animation: object = None  # an vfxbleed.animation.Animation, or None: static

    def trimesh(self):
        """The mesh as a new ``trimesh.Trimesh`` (unprocessed: the file's vertex order)."""
        import trimesh

        return trimesh.Trimesh(self.vertices, self.faces, process=False)

    def surface(self) -> Surface:
        """The mesh for set-up queries (closest points, ray picks) on warp's BVH."""
        return Surface(self.vertices, self.faces, name=self.name)


def is_sequence(mesh_path: str) -> bool:
    """A numbered mesh sequence pattern: arm.####.obj or arm.%04d.obj."""
    import re

    return "#" in mesh_path or re.search(r"%0?\d*d", mesh_path) is not None


def load_character(mesh_path: str | None, scale: float = 1.0, animation=None) -> Character:
    """The built-in character, or the mesh file at ``mesh_path`` scaled to metres, with its
    animation (AnimationParams ``animation``): a built-in animation by name, a glTF clip
    (the first when none is named), or a numbered mesh sequence. The character's vertices
    are the pose at the bake's first frame, so placements and landmarks refer to it."""
    from .params import AnimationParams

    anim = animation or AnimationParams()
    if mesh_path is None:
        from .character import builtin_character

        c = builtin_character()
        character = Character("builtin", np.asarray(c.vertices, float), np.asarray(c.faces),
                              dict(c.landmarks))
        if anim.clip:
            raise InputError(f"animation.clip = {anim.clip!r}: the built-in character has no "
                             "clips; its animations are chosen with --animate / animation.builtin")
        if not anim.builtin:
            return character
        from .animation.builtin import builtin_animation

        moving = builtin_animation(anim.builtin, c)
        return _posed(character, moving, anim.time_offset)
    if anim.builtin:
        raise InputError(f"animation.builtin = {anim.builtin!r} animates the built-in character; "
                         f"{mesh_path} brings its own animation (--clip)")
    from .io.mesh import load_mesh

    if is_sequence(str(mesh_path)):
        from .animation.sequence import load_sequence

        seq = load_sequence(str(mesh_path), fps=anim.fps, scale=scale)
        rest = seq.vertices(0.0)
        return _posed(Character(str(mesh_path), rest, np.asarray(seq.faces), {}), seq,
                      anim.time_offset)
    m = load_mesh(mesh_path, scale=scale)
    character = Character(str(mesh_path), np.asarray(m.vertices, float), np.asarray(m.faces), {},
                          dict(m.metadata.get("face_groups", {})))
    if str(mesh_path).lower().endswith((".glb", ".gltf")):
        from .animation.gltf import list_clips, load_gltf_animation

        if anim.clip or list_clips(mesh_path):
            clip = anim.clip if anim.clip else None
            if clip is not None and clip.lstrip("-").isdigit():
                clip = int(clip)
            moving = load_gltf_animation(mesh_path, clip=clip, scale=scale)
            return _posed(character, moving, anim.time_offset)
    elif anim.clip:
        from .errors import MeshError

        raise MeshError(f"{mesh_path}: animation.clip = {anim.clip!r}, but only glTF files "
                        "carry skinned clips")
    return character


def _posed(character: Character, animation, time_offset: float) -> Character:
    """``character`` moving with ``animation``, its vertices the pose at the first frame."""
    import dataclasses

    from .io.mesh import is_inside_out

    vertices = np.asarray(animation.vertices(time_offset), float)
    if is_inside_out(vertices, animation.faces):  # wind outward, as load_mesh does for static meshes
        animation.faces = np.asarray(animation.faces)[:, ::-1].copy()
    return dataclasses.replace(character, vertices=vertices, faces=np.asarray(animation.faces),
                               animation=animation)


def wound_centre(character: Character, mesh: Surface, params: BakeParams,
                 placement: Placement, landmark: str | None = None
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centre point (3,), normal (3,) and cut direction (3,) of the wound (at ``landmark``,
    default the preset's, unless the artist placed it)."""
    if placement.at is not None:
        centre, normal = snap(mesh, placement.at)
        tangent = None
    elif placement.ray is not None:
        r = np.asarray(placement.ray, float)
        centre, normal = snap(mesh, ray_pick(mesh, r[:3], r[3:]))
        tangent = None
    else:
        name = landmark or params.wound.landmark
        if name not in character.landmarks:
            if not character.landmarks:
                raise InputError(f"{character.name}: wound.landmark = {name!r} names a landmark of "
                                 "the built-in character; place the wound on this mesh with --at "
                                 "X,Y,Z or --ray OX,OY,OZ,DX,DY,DZ")
            key = "wound.landmark" if name == params.wound.landmark else "wound.landmarks"
            raise PresetError(params.source, key, name, "unknown landmark; landmarks are "
                              + ", ".join(sorted(character.landmarks)))
        lm = character.landmarks[name]
        centre, normal = snap(mesh, lm.point)
        tangent = np.asarray(lm.tangent, float)
    if tangent is None:
        tangent = np.array([1.0, 0.0, 0.0])
        if abs(normal @ tangent) > 0.9:
            tangent = np.array([0.0, 0.0, 1.0])
    tangent = tangent - (tangent @ normal) * normal
    tangent /= np.linalg.norm(tangent)
    return centre, normal, tangent


def wound_landmarks(params: BakeParams, placement: Placement) -> list[str | None]:
    """The landmarks the wound is repeated at ([None]: the artist's placement)."""
    if placement.at is not None or placement.ray is not None:
        return [None]
    return [params.wound.landmark, *params.wound.landmarks]


def emitter_points(character: Character, mesh: Surface, params: BakeParams,
                   placement: Placement) -> np.ndarray:
    """World points (E, 3) of the wound's emitters, on the surface, at every landmark."""
    return np.concatenate([_layout(character, mesh, params, placement, name)
                           for name in wound_landmarks(params, placement)])


def _layout(character: Character, mesh: Surface, params: BakeParams,
            placement: Placement, landmark: str | None) -> np.ndarray:
    """Emitter points of one copy of the wound."""
    w = params.wound
    spacing = w.emitter_spacing * params.solver.particle_radius
    if w.points and placement.at is None and placement.ray is None:
        pts = np.asarray(w.points, float)
        if pts.ndim != 2 or pts.shape[1] != 3:
            raise PresetError(params.source, "wound.points", list(w.points), "expected [[x, y, z], ...]")
        return cut_points(mesh, pts, spacing)
    centre, normal, tangent = wound_centre(character, mesh, params, placement, landmark)
    if w.kind == "point" or (w.kind == "cut" and w.length == 0.0):
        return centre[None, :]
    if w.kind == "ring":
        t1, t2 = tangent_frame(normal[None, :])
        angle = 2.0 * np.pi * np.arange(w.emitters) / w.emitters
        ring = centre + w.ring_radius * params.solver.particle_radius * (
            np.cos(angle)[:, None] * t1 + np.sin(angle)[:, None] * t2)
        return mesh.closest_point(ring)[0]
    half = 0.5 * w.length * tangent
    return cut_points(mesh, np.stack([centre - half, centre + half]), spacing)


def area_binding(character: Character, mesh: Surface, params: BakeParams,
                 placement: Placement, rng: np.random.Generator) -> EmitterBinding:
    """Emitters spread uniformly by area (Xu et al. 2013's per-triangle sampling) over a
    named face group of the mesh file or the surface inside a sphere around the wound
    centre (radius ``region_radius``, or the landmark's own radius). Sphere regions are
    sampled on the triangles that reach into a sphere, keeping only points inside one, so
    the sphere bounds the wound however coarse the triangles are."""
    w = params.wound
    spheres = []  # (centre (3,) m, radius m) of each copy of the wound; none for a group
    if w.group:
        groups = character.face_groups or {}
        if w.group not in groups:
            known = ", ".join(sorted(groups)) or "none"
            raise PresetError(params.source, "wound.group", w.group,
                              f"no such group in {character.name}; groups are {known}")
        faces = np.asarray(groups[w.group], dtype=np.int64)
    else:
        tri = mesh.triangles
        near = np.zeros(len(tri), dtype=bool)
        for name in wound_landmarks(params, placement):
            centre, _, _ = wound_centre(character, mesh, params, placement, name)
            radius = w.region_radius
            if radius == 0.0 and name is not None:
                radius = float(character.landmarks[name].radius)
            if radius == 0.0:
                raise PresetError(params.source, "wound.region_radius", radius,
                                  "an area wound placed with --at/--ray needs a region radius > 0")
            closest = closest_on_triangles(tri, np.broadcast_to(centre, (len(tri), 3)))[0]
            near |= np.linalg.norm(closest - centre, axis=1) <= radius
            spheres.append((centre, radius))
        faces = np.flatnonzero(near)  # never empty: the centre is on the surface
    area = mesh.area_faces[faces]
    picks, barys, kept, drawn = [], [], 0, 0
    for _ in range(100):
        # later batches sized by the acceptance so far (a group keeps every draw)
        count = w.emitters if not drawn else min(
            int(np.ceil((w.emitters - kept) * drawn / max(kept, 1))) + 16, 1_000_000)
        pick = faces[rng.choice(len(faces), size=count, p=area / area.sum())]
        # uniform point in a triangle: sqrt trick (Osada et al. 2002)
        u, v = rng.random(count), rng.random(count)
        su = np.sqrt(u)
        bary = np.stack([1.0 - su, su * (1.0 - v), su * v], axis=1)
        if spheres:
            point = np.einsum("ek,ekj->ej", bary, mesh.triangles[pick])
            keep = np.zeros(count, dtype=bool)
            for centre, radius in spheres:
                keep |= np.linalg.norm(point - centre, axis=1) <= radius
            pick, bary = pick[keep], bary[keep]
        picks.append(pick)
        barys.append(bary)
        kept, drawn = kept + len(pick), drawn + count
        if kept >= w.emitters:
            break
    else:
        raise PresetError(params.source, "wound.region_radius", w.region_radius,
                          f"the region holds too little of the surface to place {w.emitters} "
                          "emitters; enlarge it")
    pick = np.concatenate(picks)[:w.emitters]
    bary = np.concatenate(barys)[:w.emitters]
    order = np.lexsort((bary[:, 0], pick))  # stable emitter order, independent of draws
    return EmitterBinding(face=pick[order], bary=bary[order])


def build_scene(params: BakeParams, character: Character, placement: Placement = Placement(),
                seed: int = 0):
    """Colliders, emitter bindings and spawn schedule for a bake (seeded)."""
    from .solver import Scene

    mesh = character.surface()
    rng = np.random.default_rng([seed, 1])  # set-up stream; the solver draws from [seed, 0]
    if params.wound.kind == "area":
        binding = area_binding(character, mesh, params, placement, rng)
    else:
        binding = bind(mesh, emitter_points(character, mesh, params, placement))
    if len(binding) > params.wound.max_emitters:
        raise PresetError(params.source, "wound.max_emitters", params.wound.max_emitters,
                          f"the wound needs {len(binding)} emitters; raise wound.max_emitters or "
                          "shorten the wound")
    schedule = make_schedule(params.spawn, len(binding), params.wound.particles_per_emitter,
                             params.wound.lifetime, rng)
    colliders = make_colliders(params, character, mesh.collider)
    return Scene(params=params, colliders=colliders, vertices=character.vertices,
                 faces=character.faces, binding=binding, schedule=schedule,
                 adhesive=[len(colliders) - 1])


def make_colliders(params: BakeParams, character: Character | None,
                   collider: MeshCollider | None = None) -> list:
    """Ground plane and container box as the preset asks, plus the character mesh (a
    static one as ``collider``, when given: the set-up queries' own)."""
    c = params.collision
    out = []
    if c.ground:
        out.append(GroundPlane(height=c.ground_height))
    if c.box_min or c.box_max:
        if len(c.box_min) != 3 or len(c.box_max) != 3:
            raise PresetError(params.source, "collision.box_min/box_max", [c.box_min, c.box_max],
                              "both corners need 3 numbers")
        out.extend(box_walls(c.box_min, c.box_max))
    if character is not None and character.animation is not None:
        from .colliders.animated import AnimatedMeshCollider

        out.append(AnimatedMeshCollider(character.animation, params.solver.fps, name=character.name,
                                        time_offset=params.animation.time_offset))
    elif character is not None:
        out.append(collider or MeshCollider(character.vertices, character.faces,
                                            name=character.name))
    return out
