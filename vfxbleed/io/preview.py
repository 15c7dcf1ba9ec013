"""Preview images of a bake: the character shaded like skin, the blood as glossy red spheres.

Offscreen rendering with pyvista/VTK (OSMesa back end, no display or GPU needed):

- ``render_still``: one PNG of a character mesh and its blood, with a camera that frames the
  wound by itself (``wound_camera``), and returns that camera.
- ``project``: world points to PNG pixel coordinates through a returned ``Camera``.
- ``contact_sheet``: a grid of frames of an HDF5 cache, one camera for all tiles.
- ``caches_sheet``: a grid of one frame each of several caches, each tile labelled (wedges).
- ``preview_from_cache``: one frame of an HDF5 cache as a still.
- ``PreviewWriter``: a ``vfxbleed.io.base.Writer`` that writes ``preview.NNNN.png`` every K frames.

pyvista is imported on first use, so importing this module stays cheap; before that import
``VTK_DEFAULT_OPENGL_WINDOW`` is set to the OSMesa window unless the caller set it already.
Every PNG is written to ``<name>.partial`` and renamed onto ``<name>``, so a PNG on disk is
never half written.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vfxbleed.errors import CacheError
from vfxbleed.io.base import BakeInfo, FrameData, ensure_directory, frame_name, publish

OPENGL_WINDOW_VARIABLE = "VTK_DEFAULT_OPENGL_WINDOW"
OFFSCREEN_WINDOW = "vtkOSOpenGLRenderWindow"
"""VTK's OSMesa render window: offscreen, CPU only (needs Debian's libosmesa6)."""

PARTIAL_SUFFIX = ".partial"

# --- look -----------------------------------------------------------------------------------
# Colours are linear RGB in 0..1. Material terms are VTK Phong coefficients (ambient, diffuse,
# specular weights and the specular exponent). Phong rather than PBR: VTK's PBR (no environment
# map) washed SKIN_COLOR out to a grey beige (RGB 124, 107, 96 where Phong gives a warm tone),
# while Phong renders the colours as given, which also lets tests check them.
SKIN_COLOR = (0.86, 0.64, 0.52)
"""A warm, medium skin tone."""
SKIN_MATERIAL = dict(ambient=0.18, diffuse=0.85, specular=0.12, specular_power=10.0)
"""Soft, broad sheen of skin."""
SKIN_SPECULAR_COLOR = (1.0, 0.92, 0.85)
BLOOD_COLOR = (0.45, 0.02, 0.03)
"""Dark red of whole blood."""
BLOOD_MATERIAL = dict(ambient=0.15, diffuse=0.8, specular=0.6, specular_power=40.0)
"""Wet and glossy: strong, small highlights."""
BLOOD_SPECULAR_COLOR = (1.0, 1.0, 1.0)
"""White highlights. (pyvista's ``color`` sets VTK's ambient, diffuse and specular colours
alike, which would make highlights red; the specular colour is set again after add_mesh.)"""
GROUND_COLOR = (0.5, 0.5, 0.5)
GROUND_MATERIAL = dict(ambient=0.25, diffuse=0.7, specular=0.0, specular_power=1.0)
GROUND_OVERHANG = 1.3
"""The ground plane's side, in multiples of the scene's larger horizontal extent."""
GROUND_MIN_SIZE = 1.0
"""Metres; the ground of a tiny scene still reads as a floor."""
BACKGROUND_BOTTOM = (0.10, 0.11, 0.13)
BACKGROUND_TOP = (0.30, 0.32, 0.36)
LABEL_COLOR = (1.0, 1.0, 1.0)
LABEL_FONT_FRACTION = 1.0 / 36.0
"""Label font size (VTK points, about pixels) as a fraction of the image height."""
LABEL_MIN_FONT = 10
LABEL_BACKING = (0.0, 0.0, 0.0)
LABEL_BACKING_OPACITY = 0.45
"""A translucent dark box behind the label keeps it readable over skin."""
LABEL_PAD_FRACTION = 0.02
"""Gap between the label and the image's top-left corner, fraction of the height."""

# Three-point lighting as VTK camera lights, so it follows the automatic camera. Positions are
# in the camera's frame (camera at (0, 0, 1) looking at the origin, +Y up); each light is
# directional, shining from its position towards the origin. (position, colour, intensity)
LIGHTS = (
    ((-0.6, 0.8, 1.0), (1.0, 0.96, 0.90), 0.85),  # key: upper left, in front, warm
    ((0.9, -0.1, 0.8), (0.85, 0.90, 1.0), 0.35),  # fill: right, low, cool
    ((0.2, 0.9, -1.0), (1.0, 1.0, 1.0), 0.50),  # rim: above and behind
)

ANTI_ALIASING = "ssaa"
"""pyvista anti-aliasing: "ssaa" or None. On the OSMesa back end pyvista's "fxaa" falls back to
SSAA with a warning and "msaa" changes nothing (measured: same edge pixels as None)."""
SSAA_SCALE = math.sqrt(5.0)
"""vtkSSAAPass renders sqrt(5) times the window's size in each direction and scales down, so a
point sprite comes out that much smaller than its ``point_size`` (measured with VTK 9.7: a 200 px
sprite shows 89.5 px wide). Sprite sizes are multiplied by it when SSAA is on."""

# --- blood geometry -------------------------------------------------------------------------
GLYPH_LIMIT = 20_000
"""Up to this many particles are drawn as real sphere meshes; more as shaded point sprites."""
GLYPH_RESOLUTION_FINE = 16
GLYPH_RESOLUTION_COARSE = 10
GLYPH_FINE_LIMIT = 2_000
"""Sphere tessellation (theta = phi resolution): fine up to this many particles, else coarse."""

# --- camera ---------------------------------------------------------------------------------
VIEW_ANGLE = 30.0
"""Degrees, vertical: a normal lens (about 45 mm on full frame)."""
FRAME_MARGIN = 1.2
"""The framed sphere is the blood's bounding sphere times this."""
MIN_CONTEXT = 0.25
"""Metres: the short side of the view spans at least this much around the focus."""
TILT = 15.0
"""Degrees the camera is raised above the blood's outward direction (looking slightly down)."""
MAX_ELEVATION = 80.0
"""Degrees; keeps the view direction off +Y so +Y stays a valid view up."""
MIN_NORMAL_AGREEMENT = 0.25
"""Length the mean of the unit surface normals under the blood must reach to count as a
direction (blood wrapped all round a limb averages to nearly zero; then the centroid direction
is used)."""
CONTACT_RADII = 3.0
"""A particle within this many radii of the skin or the ground lies on it (others are in flight
and do not vote on the view direction)."""
CAMERA_MIN_HEIGHT = 0.05
"""Metres above the ground (y = 0) the camera stays when the focus is above it."""
FRONT = (0.0, 0.0, 1.0)
"""Fallback view direction: characters face +Z (Y up)."""
UP = (0.0, 1.0, 0.0)


@dataclass(frozen=True)
class Camera:
    """A pinhole camera as VTK uses it.

    position, focal_point : (3,) metres
    view_up : (3,) unit vector, the image's up direction (orthogonal to the view direction)
    view_angle : vertical field of view, degrees
    window_size : (width, height) pixels of the image it was made for
    """

    position: tuple[float, float, float]
    focal_point: tuple[float, float, float]
    view_up: tuple[float, float, float]
    view_angle: float
    window_size: tuple[int, int]

    @property
    def distance(self) -> float:
        """Metres from the position to the focal point."""
        return float(np.linalg.norm(np.subtract(self.focal_point, self.position)))


# --- pure geometry --------------------------------------------------------------------------


def _points3(name: str, data, allow_none: bool = False) -> np.ndarray | None:
    """(n, 3) float64 copy of a point array, or ValueError naming it."""
    if data is None:
        if allow_none:
            return None
        raise ValueError(f"{name} is required")
    data = np.asarray(data, dtype=np.float64)
    if data.ndim == 1 and data.size == 0:
        data = data.reshape(0, 3)
    if data.ndim != 2 or data.shape[1] != 3:
        raise ValueError(f"{name} must have shape (n, 3), got {data.shape}")
    if not np.isfinite(data).all():
        raise ValueError(f"{name} holds NaN or infinite coordinates")
    return data


def _faces3(faces, n_points: int) -> np.ndarray | None:
    """(F, 3) int64 triangle array, or None; ValueError when malformed."""
    if faces is None:
        return None
    faces = np.asarray(faces, dtype=np.int64)
    if faces.ndim != 2 or faces.shape[1] != 3:
        raise ValueError(f"mesh_faces must have shape (F, 3), got {faces.shape}")
    if faces.size and (faces.min() < 0 or faces.max() >= n_points):
        raise ValueError(f"mesh_faces index vertices outside 0..{n_points - 1}")
    return faces


def vertex_normals(points: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted unit vertex normals, oriented outward for a closed mesh.

    points : (V, 3) float, metres
    faces : (F, 3) int
    Returns (V, 3) float64; zero rows for vertices no face uses. When the mesh's signed volume
    (divergence theorem, sum of v0 . (v1 x v2) / 6) is negative the faces wind inward and the
    normals are flipped.
    """
    points = np.asarray(points, dtype=np.float64)
    tri = points[faces]
    face_normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])  # length = 2 x area
    normals = np.zeros_like(points)
    for corner in range(3):
        for axis in range(3):
            normals[:, axis] += np.bincount(faces[:, corner], weights=face_normals[:, axis], minlength=len(points))
    if np.einsum("ij,ij->", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])) < 0:
        normals = -normals
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    return np.divide(normals, length, out=np.zeros_like(normals), where=length > 0)


def _unit(vector) -> np.ndarray | None:
    vector = np.asarray(vector, dtype=np.float64)
    length = float(np.linalg.norm(vector))
    return vector / length if length > 1e-9 else None


def _outward_direction(mesh_points, mesh_faces, P, radius, focus, centre) -> np.ndarray:
    """Unit direction the blood faces, seen from the surfaces it lies on.

    Each particle in contact (within CONTACT_RADII radii, plus one mesh edge for the
    nearest-vertex approximation) takes the outward normal of the closer surface: the skin
    (normal of its nearest mesh vertex) or the ground (+Y). Their mean is the direction when it
    is long enough (MIN_NORMAL_AGREEMENT); else the direction from the mesh centre through the
    focus; else FRONT.
    """
    if len(P):
        ground_distance = np.abs(P[:, 1])
        normals = np.tile(np.array(UP), (len(P), 1))
        mesh_distance = np.full(len(P), np.inf)
        band = CONTACT_RADII * radius
        if mesh_points is not None and mesh_faces is not None and len(mesh_faces):
            from scipy.spatial import cKDTree

            mesh_distance, nearest = cKDTree(mesh_points).query(P)
            normals = np.where((mesh_distance <= ground_distance)[:, None],
                               vertex_normals(mesh_points, mesh_faces)[nearest], normals)
            edge = np.median(np.linalg.norm(mesh_points[mesh_faces[:, 1]] - mesh_points[mesh_faces[:, 0]], axis=1))
            mesh_distance = mesh_distance - edge
        touching = np.minimum(mesh_distance, ground_distance) <= band
        if touching.any():
            mean = normals[touching].mean(axis=0)
            if np.linalg.norm(mean) >= MIN_NORMAL_AGREEMENT:
                return _unit(mean)
    direction = _unit(np.subtract(focus, centre))
    return direction if direction is not None else np.array(FRONT)


def _view_direction(outward: np.ndarray, focus, centre) -> np.ndarray:
    """``outward`` raised by TILT degrees towards +Y, capped at MAX_ELEVATION.

    Blood facing straight up or down (a puddle on the floor) is seen from the side of the
    character it lies on (horizontal part of centre -> focus), else from FRONT.
    """
    up = np.array(UP)
    heading = _unit(outward - np.dot(outward, up) * up)
    elevation = math.degrees(math.asin(float(np.clip(np.dot(outward, up), -1.0, 1.0))))
    if heading is None:
        away = np.subtract(focus, centre)
        heading = _unit(away - np.dot(away, up) * up)
        if heading is None:
            heading = np.array(FRONT)
    elevation = math.radians(min(elevation + TILT, MAX_ELEVATION))
    return math.cos(elevation) * heading + math.sin(elevation) * up


def _above_ground(direction: np.ndarray, focus: np.ndarray, distance: float) -> np.ndarray:
    """``direction`` raised (same heading) so the camera is CAMERA_MIN_HEIGHT above y = 0 when
    the focus is above the ground: a camera under the floor would see only the floor."""
    height = focus[1] + distance * direction[1]
    if focus[1] < 0 or height >= CAMERA_MIN_HEIGHT:
        return direction
    up = np.array(UP)
    heading = _unit(direction - np.dot(direction, up) * up)
    sine = float(np.clip((CAMERA_MIN_HEIGHT - focus[1]) / distance, -1.0, math.sin(math.radians(MAX_ELEVATION))))
    return math.sqrt(1.0 - sine * sine) * heading + sine * up


def wound_camera(
    mesh_points,
    mesh_faces,
    P,
    radius: float,
    size: tuple[int, int] = (1280, 720),
    focus=None,
) -> Camera:
    """The camera ``render_still`` uses: it frames the blood by itself.

    mesh_points : (V, 3) float, metres, or None; mesh_faces : (F, 3) int, or None
    P : (n, 3) float, particle positions, metres (n may be 0)
    radius : particle radius, metres
    size : (width, height) pixels
    focus : (3,) metres, the point to look at; default the blood's centroid, or the mesh's
        bounding-box centre when there is no blood

    It looks at the focus from the blood's outward direction (the mean normal of the skin or
    ground under the particles, or else the direction from the mesh centre through the focus,
    or else +Z), raised TILT degrees and kept above the ground, from a distance at which a
    sphere around the focus holding all the blood (times FRAME_MARGIN, at least MIN_CONTEXT
    across) just fits the shorter image side.
    """
    mesh_points = _points3("mesh_points", mesh_points, allow_none=True)
    mesh_faces = _faces3(mesh_faces, 0 if mesh_points is None else len(mesh_points))
    P = _points3("P", P)
    width, height = (int(s) for s in size)
    if mesh_points is not None and len(mesh_points):
        centre = 0.5 * (mesh_points.min(axis=0) + mesh_points.max(axis=0))
    elif len(P):
        centre = P.mean(axis=0)
    else:
        centre = np.zeros(3)
    if focus is not None:
        focus = _points3("focus", np.reshape(focus, (1, 3)))[0]
    elif len(P):
        focus = P.mean(axis=0)
    else:
        focus = centre

    if len(P):
        framed = np.linalg.norm(P - focus, axis=1).max() + radius
    elif mesh_points is not None and len(mesh_points):
        framed = np.linalg.norm(mesh_points - focus, axis=1).max()
    else:
        framed = 0.0
    framed = max(framed * FRAME_MARGIN, 0.5 * MIN_CONTEXT)

    half_vertical = math.radians(VIEW_ANGLE) / 2
    half_horizontal = math.atan(math.tan(half_vertical) * width / height)
    distance = framed / math.sin(min(half_vertical, half_horizontal))
    outward = _outward_direction(mesh_points, mesh_faces, P, radius, focus, centre)
    direction = _above_ground(_view_direction(outward, focus, centre), focus, distance)
    position = focus + distance * direction
    up = np.array(UP)
    view_up = _unit(up - np.dot(up, direction) * direction)  # direction is never along +Y
    return Camera(
        position=tuple(float(x) for x in position),
        focal_point=tuple(float(x) for x in focus),
        view_up=tuple(float(x) for x in view_up),
        view_angle=VIEW_ANGLE,
        window_size=(width, height),
    )


def project(points, camera: Camera, size: tuple[int, int] | None = None) -> np.ndarray:
    """Pixel coordinates of world points in an image rendered through ``camera``.

    points : (n, 3) float, metres
    size : (width, height) pixels; default ``camera.window_size``
    Returns (n, 2) float64 (x = column, y = row), origin at the image's top-left corner as in
    the PNG; pixel (i, j) covers [i, i + 1) x [j, j + 1), so ``np.floor`` gives array indices.
    Points behind the camera are NaN. Pinhole model with VTK's conventions (vertical view angle,
    the focal point at the image centre).
    """
    points = _points3("points", points)
    width, height = camera.window_size if size is None else size
    eye = np.asarray(camera.position, dtype=np.float64)
    forward = _unit(np.subtract(camera.focal_point, eye))
    right = _unit(np.cross(forward, camera.view_up))
    up = np.cross(right, forward)
    rel = points - eye
    depth = rel @ forward
    tan_half = math.tan(math.radians(camera.view_angle) / 2)
    with np.errstate(divide="ignore", invalid="ignore"):
        ndc_y = (rel @ up) / (depth * tan_half)
        ndc_x = (rel @ right) / (depth * tan_half * width / height)
    pixels = np.column_stack([(ndc_x + 1.0) * 0.5 * width, (1.0 - ndc_y) * 0.5 * height])
    pixels[depth <= 0] = np.nan
    return pixels


def projected_radius(radius: float, distance: float, camera: Camera) -> float:
    """Pixels a sphere of ``radius`` metres spans (radius) at ``distance`` metres from the camera."""
    tan_half = math.tan(math.radians(camera.view_angle) / 2)
    return radius * camera.window_size[1] / (2.0 * distance * tan_half)


# --- PNG files ------------------------------------------------------------------------------


def _pyvista():
    """pyvista, imported with VTK's offscreen (OSMesa) window unless the caller chose another."""
    os.environ.setdefault(OPENGL_WINDOW_VARIABLE, OFFSCREEN_WINDOW)
    import pyvista

    return pyvista


def write_png(path: str | os.PathLike, image: np.ndarray) -> Path:
    """Write an RGB image to ``path`` atomically (``<path>.partial`` renamed onto it).

    image : (H, W, 3) or (H, W, 4) uint8, top row first
    Creates the parent directory; raises CacheError naming the path when it cannot write.
    """
    _pyvista()
    from vtkmodules.util.numpy_support import numpy_to_vtk
    from vtkmodules.vtkCommonDataModel import vtkImageData
    from vtkmodules.vtkIOImage import vtkPNGWriter

    path = Path(path)
    image = np.ascontiguousarray(image, dtype=np.uint8)
    if image.ndim != 3 or image.shape[2] not in (3, 4):
        raise ValueError(f"image must have shape (H, W, 3 or 4), got {image.shape}")
    height, width, channels = image.shape
    ensure_directory(path.parent, "preview")
    partial = path.with_name(path.name + PARTIAL_SUFFIX)
    data = vtkImageData()
    data.SetDimensions(width, height, 1)
    scalars = numpy_to_vtk(np.flipud(image).reshape(-1, channels), deep=True)  # VTK rows go bottom-up
    data.GetPointData().SetScalars(scalars)
    try:
        writer = vtkPNGWriter()
        writer.SetFileName(str(partial))
        writer.SetInputData(data)
        writer.Write()
        if writer.GetErrorCode() or not partial.is_file():
            raise CacheError(f"{path}: cannot write PNG (VTK error code {writer.GetErrorCode()})")
        publish(partial, path, "")
    except BaseException:  # an error or Ctrl-C mid-write: neither half a PNG nor its .partial stays
        partial.unlink(missing_ok=True)
        raise
    return path


def read_png(path: str | os.PathLike) -> np.ndarray:
    """(H, W, C) uint8 pixels of a PNG, top row first (C = 3 for RGB, 4 with alpha)."""
    _pyvista()
    from vtkmodules.util.numpy_support import vtk_to_numpy
    from vtkmodules.vtkIOImage import vtkPNGReader

    path = Path(path)
    if not path.is_file():
        raise CacheError(f"{path}: no such PNG file")
    reader = vtkPNGReader()
    if not reader.CanReadFile(str(path)):
        raise CacheError(f"{path}: not a PNG file")
    reader.SetFileName(str(path))
    reader.Update()
    data = reader.GetOutput()
    width, height, _ = data.GetDimensions()
    pixels = vtk_to_numpy(data.GetPointData().GetScalars())
    return np.flipud(pixels.reshape(height, width, -1)).copy()


# --- the renderer ---------------------------------------------------------------------------


def _sphere_glyphs(pv, P: np.ndarray, radius: float):
    """PolyData of one sphere mesh of ``radius`` per particle, with point normals."""
    resolution = GLYPH_RESOLUTION_FINE if len(P) <= GLYPH_FINE_LIMIT else GLYPH_RESOLUTION_COARSE
    sphere = pv.Sphere(radius=radius, theta_resolution=resolution, phi_resolution=resolution)
    return pv.PolyData(P).glyph(geom=sphere, scale=False, orient=False)


def _ground(pv, points: list[np.ndarray]):
    """A square plane at y = 0 under the scene, GROUND_OVERHANG times its horizontal extent."""
    everything = np.concatenate([p for p in points if p is not None and len(p)] or [np.zeros((1, 3))])
    low, high = everything.min(axis=0), everything.max(axis=0)
    side = max(GROUND_OVERHANG * max(high[0] - low[0], high[2] - low[2]), GROUND_MIN_SIZE)
    centre = (0.5 * (low[0] + high[0]), 0.0, 0.5 * (low[2] + high[2]))
    return pv.Plane(center=centre, direction=UP, i_size=side, j_size=side)


class _Stage:
    """One offscreen plotter with background and lights, reused for several images."""

    def __init__(self, size: tuple[int, int]):
        pv = self._pv = _pyvista()
        self.size = (int(size[0]), int(size[1]))
        if min(self.size) < 1:
            raise ValueError(f"size must be positive (width, height), got {size}")
        self.plotter = pv.Plotter(off_screen=True, window_size=list(self.size), lighting="none")
        self.plotter.set_background(BACKGROUND_BOTTOM, top=BACKGROUND_TOP)
        for position, color, intensity in LIGHTS:
            self.plotter.add_light(
                pv.Light(position=position, focal_point=(0, 0, 0), color=color, intensity=intensity,
                         light_type="camera light")
            )
        if ANTI_ALIASING:
            self.plotter.enable_anti_aliasing(ANTI_ALIASING)

    def render(self, mesh_points, mesh_faces, P, radius, camera: Camera, label=None,
               glyph_limit: int = GLYPH_LIMIT) -> np.ndarray:
        """(H, W, 3) uint8 image of the scene through ``camera``."""
        pv, plotter = self._pv, self.plotter
        if tuple(camera.window_size) != self.size:
            raise ValueError(f"camera is for {camera.window_size} pixels, the stage renders {self.size}")
        plotter.remove_actor(["character", "blood", "label"], render=False)
        if mesh_points is not None and mesh_faces is not None and len(mesh_faces):
            cells = np.column_stack([np.full(len(mesh_faces), 3), mesh_faces]).ravel()
            character = pv.PolyData(mesh_points, cells)
            actor = plotter.add_mesh(character, color=SKIN_COLOR, smooth_shading=True, name="character",
                                     reset_camera=False, render=False, **SKIN_MATERIAL)
            actor.prop.specular_color = SKIN_SPECULAR_COLOR
        plotter.add_mesh(_ground(pv, [mesh_points, P]), color=GROUND_COLOR, name="ground",
                         reset_camera=False, render=False, **GROUND_MATERIAL)
        if len(P):
            if len(P) <= glyph_limit:
                actor = plotter.add_mesh(_sphere_glyphs(pv, P, radius), color=BLOOD_COLOR, smooth_shading=True,
                                         name="blood", reset_camera=False, render=False, **BLOOD_MATERIAL)
            else:
                # A sprite's size is fixed in pixels: use the sphere's size at the focal distance.
                diameter = 2.0 * projected_radius(radius, camera.distance, camera)
                if ANTI_ALIASING == "ssaa":
                    diameter *= SSAA_SCALE
                actor = plotter.add_mesh(pv.PolyData(P), color=BLOOD_COLOR, style="points",
                                         render_points_as_spheres=True, point_size=max(diameter, 1.0),
                                         name="blood", reset_camera=False, render=False, **BLOOD_MATERIAL)
            actor.prop.specular_color = BLOOD_SPECULAR_COLOR
        if label:
            width, height = self.size
            font_size = max(LABEL_MIN_FONT, round(height * LABEL_FONT_FRACTION))
            pad = max(2, round(LABEL_PAD_FRACTION * height))
            text = plotter.add_text(str(label), position=(pad, height - pad), font_size=font_size,
                                    color=LABEL_COLOR, shadow=True, name="label", render=False)
            style = text.GetTextProperty()
            style.SetVerticalJustificationToTop()  # position is the text's top-left
            style.SetBold(True)
            style.SetBackgroundColor(LABEL_BACKING)
            style.SetBackgroundOpacity(LABEL_BACKING_OPACITY)

        # Through pyvista, which then marks the camera as set and does not reset it on render.
        plotter.camera.view_angle = camera.view_angle
        plotter.camera_position = pv.CameraPosition(camera.position, camera.focal_point, camera.view_up)
        plotter.renderer.reset_camera_clipping_range()
        plotter.render()
        image = plotter.screenshot(return_img=True)
        return np.ascontiguousarray(image[:, :, :3], dtype=np.uint8)

    def close(self) -> None:
        self.plotter.close()


# --- public entry points --------------------------------------------------------------------


def render_still(
    mesh_points,
    mesh_faces,
    P,
    radius: float,
    path: str | os.PathLike,
    size: tuple[int, int] = (1280, 720),
    focus=None,
    *,
    label: str | None = None,
    glyph_limit: int = GLYPH_LIMIT,
) -> Camera:
    """Render the character and its blood to a PNG; return the camera used.

    mesh_points : (V, 3) float, metres, or None (no character)
    mesh_faces : (F, 3) int, or None
    P : (n, 3) float, particle positions, metres (n may be 0)
    radius : particle radius, metres; the blood spheres have this radius
    path : PNG file to write (atomically; its directory is created)
    size : (width, height) pixels
    focus : (3,) metres, what to look at (default: see ``wound_camera``)
    label : text drawn in the upper-left corner, e.g. "frame 12"
    glyph_limit : up to this many particles are sphere meshes, more are point sprites

    Raises CacheError naming ``path`` when the PNG cannot be written.
    """
    mesh_points = _points3("mesh_points", mesh_points, allow_none=True)
    mesh_faces = _faces3(mesh_faces, 0 if mesh_points is None else len(mesh_points))
    P = _points3("P", P)
    camera = wound_camera(mesh_points, mesh_faces, P, radius, size, focus)
    stage = _Stage(size)
    try:
        image = stage.render(mesh_points, mesh_faces, P, radius, camera, label, glyph_limit)
    finally:
        stage.close()
    write_png(path, image)
    return camera


def preview_from_cache(
    cache_path: str | os.PathLike,
    frame: int,
    path: str | os.PathLike,
    size: tuple[int, int] = (1280, 720),
) -> Camera:
    """``render_still`` of one frame of an HDF5 cache (the collider as it was at that frame),
    labelled with the frame number. Raises CacheError for a bad cache or missing frame."""
    from vfxbleed.io.hdf5 import open_cache

    with open_cache(cache_path) as cache:
        data = cache.read_frame(frame)
        mesh_points, mesh_faces = cache.mesh_at(frame), cache.mesh_faces
        radius = float(cache.attrs["particle_radius"])
    return render_still(mesh_points, mesh_faces, data.P, radius, path, size, label=f"frame {frame}")


def contact_sheet(
    cache_path: str | os.PathLike,
    frames,
    path: str | os.PathLike,
    columns: int = 4,
    tile: tuple[int, int] = (480, 270),
) -> Camera:
    """A grid of frames of an HDF5 cache in one PNG, each tile labelled with its frame number.

    frames : frame numbers, drawn left to right, top to bottom
    columns : tiles per row; the sheet is min(columns, len(frames)) tiles wide and
        ceil(len(frames) / columns) tiles high, unused tiles filled with the background colour
    tile : (width, height) pixels of one tile
    Every tile uses one camera (returned), framing the blood of all the listed frames together
    from the collider as it is at the first of them, so tiles compare directly.
    """
    from vfxbleed.io.hdf5 import open_cache

    frames = [int(f) for f in frames]
    if not frames:
        raise ValueError("contact_sheet needs at least one frame")
    if columns < 1:
        raise ValueError(f"columns must be at least 1, got {columns}")
    tile = (int(tile[0]), int(tile[1]))
    with open_cache(cache_path) as cache:
        radius = float(cache.attrs["particle_radius"])
        faces = cache.mesh_faces
        scenes = [(f, cache.mesh_at(f), np.asarray(cache.read_frame(f).P, dtype=np.float64)) for f in frames]
    union = np.concatenate([P for _, _, P in scenes])
    camera = wound_camera(scenes[0][1], faces, union, radius, tile)

    across = min(columns, len(frames))
    down = -(-len(frames) // columns)
    background = np.round(np.asarray(BACKGROUND_BOTTOM) * 255).astype(np.uint8)
    sheet = np.empty((down * tile[1], across * tile[0], 3), dtype=np.uint8)
    sheet[:] = background
    stage = _Stage(tile)
    try:
        for index, (frame, mesh_points, P) in enumerate(scenes):
            row, column = divmod(index, columns)
            image = stage.render(mesh_points, faces, P, radius, camera, label=f"frame {frame}")
            sheet[row * tile[1]:(row + 1) * tile[1], column * tile[0]:(column + 1) * tile[0]] = image
    finally:
        stage.close()
    write_png(path, sheet)
    return camera


def caches_sheet(
    tiles,
    path: str | os.PathLike,
    columns: int = 4,
    tile: tuple[int, int] = (480, 270),
) -> Camera:
    """A grid of one frame each of several HDF5 caches in one PNG, each tile with its own label
    (the contact sheet of a wedge: one tile per variation of a bake).

    tiles : (cache_path, frame, label) per tile, drawn left to right, top to bottom; a
        cache_path of None leaves the tile empty but labelled (a bake that failed)
    columns, tile : as in ``contact_sheet``
    Every tile uses one camera (returned), framing the blood of all the tiles together from the
    first cache's collider at its frame, so the variations compare directly.
    """
    from vfxbleed.io.hdf5 import open_cache

    tiles = list(tiles)
    if not tiles:
        raise ValueError("caches_sheet needs at least one tile")
    if columns < 1:
        raise ValueError(f"columns must be at least 1, got {columns}")
    tile = (int(tile[0]), int(tile[1]))
    scenes = []  # (mesh points, faces, P, radius, label)
    for cache_path, frame, label in tiles:
        if cache_path is None:
            scenes.append((None, None, np.zeros((0, 3)), 0.0, label))
            continue
        with open_cache(cache_path) as cache:
            scenes.append((cache.mesh_at(frame), cache.mesh_faces,
                           np.asarray(cache.read_frame(frame).P, dtype=np.float64),
                           float(cache.attrs["particle_radius"]), label))
    filled = [s for s, (cache_path, _, _) in zip(scenes, tiles) if cache_path is not None] or scenes
    union = np.concatenate([s[2] for s in scenes])
    camera = wound_camera(filled[0][0], filled[0][1], union, filled[0][3], tile)

    across = min(columns, len(scenes))
    down = -(-len(scenes) // columns)
    sheet = np.empty((down * tile[1], across * tile[0], 3), dtype=np.uint8)
    sheet[:] = np.round(np.asarray(BACKGROUND_BOTTOM) * 255).astype(np.uint8)
    stage = _Stage(tile)
    try:
        for index, (mesh_points, faces, P, radius, label) in enumerate(scenes):
            row, column = divmod(index, columns)
            image = stage.render(mesh_points, faces, P, radius, camera, label=label)
            sheet[row * tile[1]:(row + 1) * tile[1], column * tile[0]:(column + 1) * tile[0]] = image
    finally:
        stage.close()
    write_png(path, sheet)
    return camera


class PreviewWriter:
    """Writer (see ``vfxbleed.io.base.Writer``) of preview stills during a bake.

    directory : where ``preview.NNNN.png`` go (frame number padded by ``frame_name``)
    every : a frame is rendered when ``frame % every == 0``; ``finish`` also renders the last
        frame when it was not one of those
    size : (width, height) pixels

    Each still frames its own frame's blood (``wound_camera``). One offscreen plotter is kept
    from the first render until ``finish`` or ``abort``. ``written`` lists the PNGs written.
    """

    def __init__(self, directory: str | os.PathLike, every: int = 10, size: tuple[int, int] = (1280, 720)):
        if int(every) < 1:
            raise ValueError(f"every must be at least 1, got {every}")
        self.directory = Path(directory)
        self.every = int(every)
        self.size = (int(size[0]), int(size[1]))
        self.written: list[Path] = []
        self._info: BakeInfo | None = None
        self._stage: _Stage | None = None
        self._last: tuple[int, np.ndarray | None, np.ndarray] | None = None
        self._last_written: int | None = None

    def path_for(self, frame: int) -> Path:
        """``directory/preview.NNNN.png``."""
        return self.directory / f"preview.{frame_name(frame)}.png"

    def begin(self, info: BakeInfo) -> None:
        """Create the directory (CacheError naming it when that fails) and keep the collider."""
        if self._info is not None:
            raise RuntimeError(f"{self.directory}: begin() called twice")
        ensure_directory(self.directory, "preview")
        self._info = info
        self._last, self._last_written = None, None
        self._faces = _faces3(info.mesh_faces, 0 if info.mesh_points is None else len(info.mesh_points))
        self._radius = float(info.particle_radius)

    def write_frame(self, frame: FrameData) -> None:
        """Render ``frame`` when ``frame.frame % every == 0``; remember it for ``finish``."""
        if self._info is None:
            raise RuntimeError(f"{self.directory}: write_frame() before begin() or after finish()/abort()")
        mesh = frame.mesh_P if frame.mesh_P is not None else self._info.mesh_points
        mesh = _points3("mesh_P", mesh, allow_none=True)
        self._last = (int(frame.frame), mesh, _points3(f"frame {frame.frame}: P", frame.P))
        if frame.frame % self.every == 0:
            self._render(*self._last)

    def _render(self, number: int, mesh: np.ndarray | None, P: np.ndarray) -> None:
        if self._stage is None:
            self._stage = _Stage(self.size)
        faces = self._faces if mesh is not None else None
        camera = wound_camera(mesh, faces, P, self._radius, self.size)
        image = self._stage.render(mesh, faces, P, self._radius, camera, label=f"frame {number}")
        self.written.append(write_png(self.path_for(number), image))
        self._last_written = number

    def finish(self) -> None:
        """Render the last frame if it was not rendered yet, then release the plotter."""
        if self._info is None:
            raise RuntimeError(f"{self.directory}: finish() before begin() or after finish()/abort()")
        try:
            if self._last is not None and self._last[0] != self._last_written:
                self._render(*self._last)
        finally:
            self.abort()

    def abort(self) -> None:
        """Release the plotter; previews already written stay. Safe to repeat."""
        self._info, self._last = None, None
        stage, self._stage = self._stage, None
        if stage is not None:
            stage.close()
