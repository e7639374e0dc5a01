"""Procedural, photo-consistent rectified stereo pairs with exact depth, by analytic ray casting.

Every surface is a textured rectangle (boxes are six of them). Each view is rendered by casting its
own rays, so occlusion is exact in both views, and textures are functions of a surface's own
coordinates (metres), so both views see the same surface colour. Texture frequencies are band-limited
per pixel (by the footprint of the pixel on the surface) so distant surfaces do not alias differently
in the two views. Shading is view independent (Lambertian), hence photo-consistent.

Scenes are driving-like: a road with lane markings, building blocks on both sides, vehicles, poles,
an end-of-street backdrop, random fronto-parallel and slanted textured rectangles; sky has no depth
(NaN). Depth is metres along the optical axis of each view's camera.
"""
from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from ddl_core.data.photos import PhotoLibrary
from ddl_core.geometry import StereoCamera

Array = npt.NDArray[Any]

__all__ = [
    'CAMERAS',
    'DRIVINGSTEREO_HALF',
    'CrossingVehicle',
    'DriveFrame',
    'SCENEFLOW',
    'Scene',
    'StereoSample',
    'random_street_scene',
    'render_pair',
    'drive_pose',
    'render_drive',
    'render_random_pair',
    'render_sequence',
]

#: DrivingStereo half-size rectified camera (calibration P_rect_101, B = |T_103|: the half-size
#: P_rect_103 carries the full-size fx*B, ddl_core.data.drivingstereo).
DRIVINGSTEREO_HALF = StereoCamera(
    fx=1003.556, fy=1003.556, cx_left=455.689, cx_right=455.689, cy=197.6634,
    baseline=0.5446, width=881, height=400)
#: SceneFlow (FlyingThings / Monkaa) camera: 960x540, f = 1050 px, B = 0.27 m (the paper's value).
SCENEFLOW = StereoCamera(
    fx=1050.0, fy=1050.0, cx_left=479.5, cx_right=479.5, cy=269.5, baseline=0.27,
    width=960, height=540)
#: The renderer's cameras by name (training configs' ``data.camera``).
CAMERAS = {'drivingstereo_half': DRIVINGSTEREO_HALF, 'sceneflow': SCENEFLOW}

# Material kinds. PHOTO: a photograph from a PhotoLibrary (the rectangle's ``photo`` index), ``scale``
# metres per texel, tinted by ``colour``.
# PLAIN: a uniform colour (no texture at all: stereo cannot match inside it).
NOISE, ROAD, FACADE, VEHICLE, PATCHES, PHOTO, PLAIN = range(7)

_NEAR = 0.05  # metres: nothing closer than this to a camera is rendered
_LIGHT = np.array([-0.35, -0.8, -0.45]) / np.linalg.norm([-0.35, -0.8, -0.45])
_CAMERA_HEIGHT = 1.6


@dataclass(frozen=True)
class SkyStyle:
    """How the sky (no depth) looks: a colour from ``horizon`` to ``top`` with elevation, value-noise
    clouds of ``clouds`` amplitude, and a glare (sun, lens flare) of ``glare`` strength around the
    direction ``sun`` (x, y per unit z), which saturates the sensor. The default is the original sky.
    """

    horizon: tuple[float, float, float] = (0.55, 0.7, 0.95)
    top: tuple[float, float, float] = (0.25, 0.45, 0.85)
    clouds: float = 0.12
    cloud_seed: int = 4242
    glare: float = 0.0
    sun: tuple[float, float] = (0.0, -0.3)


def _rgb(values: npt.ArrayLike) -> tuple[float, float, float]:
    red, green, blue = (float(value) for value in np.asarray(values, dtype=np.float64))
    return red, green, blue


def random_sky(rng: np.random.Generator) -> SkyStyle:
    """A random sky: clear, uniform, hazy/overcast, cloudy, over-exposed with glare, or night."""
    style = rng.choice(['clear', 'uniform', 'overcast', 'cloudy', 'glare', 'night'])
    sun = (float(rng.uniform(-0.5, 0.5)), float(rng.uniform(-0.4, 0.0)))
    seed = int(rng.integers(1 << 30))
    if style == 'night':
        level = rng.uniform(0.0, 0.08)
        base = _rgb(level * rng.uniform(0.6, 1.2, 3))
        return SkyStyle(horizon=base, top=base, clouds=float(rng.uniform(0.0, 0.02)), cloud_seed=seed)
    if style in ('uniform', 'overcast'):
        grey = rng.uniform(0.55, 1.0) if style == 'overcast' else rng.uniform(0.3, 0.9)
        tint = rng.uniform(0.9, 1.1, 3) if style == 'overcast' else rng.uniform(0.5, 1.2, 3)
        base = _rgb(np.minimum(grey * tint, 1.1))
        top = base if style == 'uniform' else _rgb([c * rng.uniform(0.85, 1.0) for c in base])
        return SkyStyle(horizon=base, top=top, clouds=float(rng.uniform(0.0, 0.03)), cloud_seed=seed)
    horizon = _rgb(rng.uniform([0.45, 0.6, 0.8], [0.85, 0.9, 1.05]))
    top = _rgb(rng.uniform([0.1, 0.25, 0.5], [0.5, 0.65, 0.95]))
    clouds = float(rng.uniform(0.1, 0.3)) if style == 'cloudy' else float(rng.uniform(0.0, 0.06))
    glare = float(rng.uniform(0.8, 3.0)) if style == 'glare' else 0.0
    return SkyStyle(horizon=horizon, top=top, clouds=clouds, cloud_seed=seed, glare=glare, sun=sun)


@dataclass
class Scene:
    """Struct-of-arrays of textured rectangles ``p0 + a u + b v``, a in [u0, u1], b in [v0, v1]."""

    origins: list[Array] = field(default_factory=list)
    u_axes: list[Array] = field(default_factory=list)
    v_axes: list[Array] = field(default_factory=list)
    extents: list[tuple[float, float, float, float]] = field(default_factory=list)
    two_sided: list[bool] = field(default_factory=list)
    kinds: list[int] = field(default_factory=list)
    colours: list[Array] = field(default_factory=list)
    scales: list[float] = field(default_factory=list)
    seeds: list[int] = field(default_factory=list)
    photos: list[int] = field(default_factory=list)
    sky: SkyStyle = field(default_factory=lambda: SkyStyle())

    def __len__(self) -> int:
        return len(self.origins)

    def add_rect(
        self, origin: npt.ArrayLike, u_axis: npt.ArrayLike, v_axis: npt.ArrayLike,
        extent: tuple[float, float, float, float], *, kind: int, colour: npt.ArrayLike,
        scale: float, seed: int, two_sided: bool = True, photo: int = -1,
    ) -> None:
        u = np.asarray(u_axis, dtype=np.float64)
        v = np.asarray(v_axis, dtype=np.float64)
        self.origins.append(np.asarray(origin, dtype=np.float64))
        self.u_axes.append(u / np.linalg.norm(u))
        self.v_axes.append(v / np.linalg.norm(v))
        self.extents.append(extent)
        self.two_sided.append(two_sided)
        self.kinds.append(kind)
        self.colours.append(np.asarray(colour, dtype=np.float64))
        self.scales.append(float(scale))
        self.seeds.append(int(seed))
        self.photos.append(int(photo))

    def add_box(
        self, lower: npt.ArrayLike, upper: npt.ArrayLike, *, kind: int, colour: npt.ArrayLike,
        scale: float, seed: int, photo: int = -1,
    ) -> None:
        """An axis-aligned box as six one-sided faces with outward normals (u x v)."""
        (x0, y0, z0), (x1, y1, z1) = np.asarray(lower, float), np.asarray(upper, float)
        ex, ey, ez = (1.0, 0, 0), (0, 1.0, 0), (0, 0, 1.0)
        faces = [  # origin, u, v, extent; u x v points out of the box
            ((x0, y0, z0), ez, ey, (0, z1 - z0, 0, y1 - y0)),          # -x
            ((x1, y0, z0), ey, ez, (0, y1 - y0, 0, z1 - z0)),          # +x
            ((x0, y0, z0), ex, ez, (0, x1 - x0, 0, z1 - z0)),          # -y (top, y is down)
            ((x0, y1, z0), ez, ex, (0, z1 - z0, 0, x1 - x0)),          # +y (bottom)
            ((x0, y0, z0), ey, ex, (0, y1 - y0, 0, x1 - x0)),          # -z
            ((x0, y0, z1), ex, ey, (0, x1 - x0, 0, y1 - y0)),          # +z
        ]
        for index, (origin, u, v, extent) in enumerate(faces):
            self.add_rect(origin, u, v, extent, kind=kind, colour=colour, scale=scale,
                          seed=seed * 8 + index, two_sided=False, photo=photo)


@dataclass(frozen=True)
class StereoSample:
    """One rendered rectified pair. Depth maps are float32 metres with NaN where there is none."""

    left: Array          # (H, W, 3) RGB
    right: Array         # (H, W, 3) RGB
    depth: Array       # (H, W) left-view depth
    right_depth: Array  # (H, W) right-view depth
    camera: StereoCamera


# --- procedural textures ---------------------------------------------------------------------

def _hash(ix: Array, iy: Array, seed: int) -> Array:
    """Deterministic lattice hash -> [0, 1)."""
    h = (ix.astype(np.uint32) * np.uint32(73856093)) ^ (iy.astype(np.uint32) * np.uint32(19349663))
    h ^= np.uint32((seed * 83492791) & 0xFFFFFFFF)
    h ^= h >> np.uint32(13)
    h *= np.uint32(0x5BD1E995)
    h ^= h >> np.uint32(15)
    return (h >> np.uint32(8)).astype(np.float32) * np.float32(1.0 / (1 << 24))


def _value_noise(x: Array, y: Array, seed: int) -> Array:
    xf, yf = np.floor(x), np.floor(y)
    tx, ty = x - xf, y - yf
    tx = tx * tx * (3 - 2 * tx)
    ty = ty * ty * (3 - 2 * ty)
    ix, iy = xf.astype(np.int64), yf.astype(np.int64)
    top = _hash(ix, iy, seed) * (1 - tx) + _hash(ix + 1, iy, seed) * tx
    bottom = _hash(ix, iy + 1, seed) * (1 - tx) + _hash(ix + 1, iy + 1, seed) * tx
    return top * (1 - ty) + bottom * ty


def _band_limited_noise(
    a: Array, b: Array, footprint: Array,
    *, scale: float, seed: int, octaves: int = 7,
) -> Array:
    """Fractal value noise in [0, 1]; octaves finer than ~3 pixels fade out (no aliasing)."""
    total = np.full(a.shape, 0.5, dtype=np.float32)
    wavelength, amplitude = scale, 0.5
    for octave in range(octaves):
        wavelength_px = wavelength / footprint
        weight = np.clip(wavelength_px / 2.0 - 1.0, 0.0, 1.0)
        if not weight.any():
            break
        noise = _value_noise(a / wavelength, b / wavelength, seed + 7919 * octave)
        total += amplitude * weight * (noise - 0.5) * 2.0
        wavelength *= 0.5
        amplitude *= 0.55
    return np.clip(total, 0.0, 1.0)


def _soft_band(distance: Array, half_width: float,
               footprint: Array) -> Array:
    """1 inside |distance| < half_width, 0 outside, with an edge one footprint wide (antialiased)."""
    return np.clip((half_width - np.abs(distance)) / footprint + 0.5, 0.0, 1.0)


def _material(kind: int, a: Array, b: Array,
              footprint: Array, colour: Array, scale: float,
              seed: int) -> Array:
    """(N, 3) RGB in [0, 1] for surface coordinates (a, b) in metres."""
    noise = _band_limited_noise(a, b, footprint, scale=scale, seed=seed)
    base = colour.astype(np.float32)[None, :]
    if kind == ROAD:
        # a = x across the road (0 = centre), b = z along it. Dashed centre line + solid edges.
        grain = 0.55 + 0.9 * (noise[:, None] - 0.5)
        rgb = base * grain
        dash = _soft_band(np.mod(b, 6.0) - 1.5, 1.5, footprint)
        centre = _soft_band(a, 0.08, footprint) * dash
        edges = _soft_band(np.abs(a) - 3.4, 0.08, footprint)
        paint = np.clip(centre + edges, 0, 1)[:, None]
        kerb = (np.abs(a) > 5.5)[:, None]
        rgb = np.where(kerb, rgb * 1.35 + 0.05, rgb)
        return rgb * (1 - paint) + paint * (0.85 + 0.1 * noise[:, None])
    if kind == FACADE:
        # Windows on a 3.2 m x 3.0 m grid; a = along the facade, b = height.
        cell_a, cell_b = np.mod(a, 3.2) - 1.6, np.mod(b, 3.0) - 1.7
        window = (_soft_band(cell_a, 0.7, footprint) * _soft_band(cell_b, 0.65, footprint))[:, None]
        wall = base * (0.6 + 0.8 * (noise[:, None] - 0.5))
        glass = np.array([[0.15, 0.2, 0.28]], np.float32) + 0.35 * noise[:, None]
        return wall * (1 - window) + glass * window
    if kind == VEHICLE:
        return base * (0.75 + 0.6 * (noise[:, None] - 0.5))
    if kind == PLAIN:
        return np.broadcast_to(base, (a.shape[0], 3)).astype(np.float32)
    if kind == PATCHES:
        coarse = _value_noise(a / scale, b / scale, seed + 1)
        steps = np.floor(coarse * 4.0) / 4.0
        return base * (0.35 + 0.7 * steps[:, None]) + 0.3 * (noise[:, None] - 0.5)
    return base * (0.25 + 1.2 * (noise[:, None] - 0.5) + 0.6)


def _sky(dir_x: Array, dir_y: Array, style: SkyStyle = SkyStyle()) -> Array:
    """Sky colour as a function of ray direction only (points at infinity: same in both views)."""
    elevation = np.clip(-dir_y, -0.2, 1.0)[..., None]
    horizon, top = np.asarray(style.horizon), np.asarray(style.top)
    colour = horizon + (top - horizon) * elevation       # elevation 0: horizon, 1: top
    if style.clouds:
        clouds = _value_noise(dir_x * 6.0, dir_y * 14.0, style.cloud_seed)
        colour = colour + style.clouds * (clouds[..., None] - 0.5)
    if style.glare:
        distance2 = (dir_x - style.sun[0]) ** 2 + (dir_y - style.sun[1]) ** 2
        colour = colour + style.glare * (np.exp(-distance2 / 0.004) + 0.25 * np.exp(-distance2 / 0.05))[..., None]
    return colour


# --- ray casting -----------------------------------------------------------------------------

def _clip_polygon_near(points: Array, near_z: float) -> Array:
    """Clip a convex polygon (N, 3) to z >= near_z (Sutherland-Hodgman with one plane)."""
    out: list[Array] = []
    count = len(points)
    for index in range(count):
        current, following = points[index], points[(index + 1) % count]
        current_in, following_in = current[2] >= near_z, following[2] >= near_z
        if current_in:
            out.append(current)
        if current_in != following_in:
            t = (near_z - current[2]) / (following[2] - current[2])
            out.append(current + t * (following - current))
    return np.array(out) if out else np.zeros((0, 3))


def _render_view(scene: Scene, camera: StereoCamera, eye: Array, cx: float,
                 noise_std: float, rng: np.random.Generator,
                 photos: PhotoLibrary | None = None, rotation: Array | None = None) -> tuple[Array, Array]:
    """Render one view: camera at ``eye`` (world), principal point cx, axes the world's turned by
    ``rotation`` (world from camera; None: aligned)."""
    turn = np.eye(3) if rotation is None else np.asarray(rotation, np.float64)
    width, height = camera.width, camera.height
    dir_x = ((np.arange(width) - cx) / camera.fx).astype(np.float32)
    dir_y = ((np.arange(height) - camera.cy) / camera.fy).astype(np.float32)
    depth = np.full((height, width), np.inf, dtype=np.float32)
    owner = np.full((height, width), -1, dtype=np.int32)
    coord_a = np.zeros((height, width), dtype=np.float32)
    coord_b = np.zeros((height, width), dtype=np.float32)

    for index in range(len(scene)):
        # Everything in the camera's frame (x_camera = turn^T (x_world - eye)).
        p0 = turn.T @ (scene.origins[index] - eye)
        u_axis, v_axis = turn.T @ scene.u_axes[index], turn.T @ scene.v_axes[index]
        normal = np.cross(u_axis, v_axis)
        plane_offset = float(normal @ p0)           # n . (p0 - eye); ray hits at t = offset / (n . d)
        if not scene.two_sided[index] and plane_offset >= 0:
            continue                                # back face: the eye is behind it
        u0, u1, v0, v1 = scene.extents[index]
        corners = np.array([p0 + a * u_axis + b * v_axis for a, b in ((u0, v0), (u1, v0), (u1, v1), (u0, v1))])
        corners = _clip_polygon_near(corners, _NEAR)
        if len(corners) == 0:
            continue
        cols = camera.fx * corners[:, 0] / corners[:, 2] + cx
        rows = camera.fy * corners[:, 1] / corners[:, 2] + camera.cy
        c0, c1 = max(int(np.floor(cols.min())), 0), min(int(np.ceil(cols.max())) + 1, width)
        r0, r1 = max(int(np.floor(rows.min())), 0), min(int(np.ceil(rows.max())) + 1, height)
        if c0 >= c1 or r0 >= r1:
            continue
        dx, dy = dir_x[None, c0:c1], dir_y[r0:r1, None]
        denom = normal[0] * dx + normal[1] * dy + np.float32(normal[2])
        with np.errstate(divide='ignore', invalid='ignore'):
            t = np.float32(plane_offset) / denom
        # Local coordinates of the hit: (eye + t d - p0) . axis = t (d . axis) - p0 . axis
        a = t * (u_axis[0] * dx + u_axis[1] * dy + np.float32(u_axis[2])) - np.float32(p0 @ u_axis)
        b = t * (v_axis[0] * dx + v_axis[1] * dy + np.float32(v_axis[2])) - np.float32(p0 @ v_axis)
        window = depth[r0:r1, c0:c1]
        hit = (t > _NEAR) & (t < window) & (a >= u0) & (a <= u1) & (b >= v0) & (b <= v1)
        if not hit.any():
            continue
        window[hit] = t[hit]
        owner[r0:r1, c0:c1][hit] = index
        coord_a[r0:r1, c0:c1][hit] = a[hit]
        coord_b[r0:r1, c0:c1][hit] = b[hit]

    if rotation is None:
        image = _sky(dir_x[None, :], dir_y[:, None], scene.sky).astype(np.float32)
    else:   # the sky is at infinity: its colour follows the world direction of each ray
        world = np.einsum('ij,hwj->hwi', turn, np.stack(np.broadcast_arrays(
            dir_x[None, :], dir_y[:, None], np.float32(1.0)), axis=-1))
        forward = np.maximum(world[..., 2], 1e-3)
        image = _sky((world[..., 0] / forward).astype(np.float32), (world[..., 1] / forward).astype(np.float32),
                     scene.sky).astype(np.float32)
    hit_any = owner >= 0
    flat_owner = owner[hit_any]
    flat_depth = depth[hit_any]
    flat_a, flat_b = coord_a[hit_any], coord_b[hit_any]
    rows_idx, cols_idx = np.nonzero(hit_any)
    ray_dx, ray_dy = dir_x[cols_idx], dir_y[rows_idx]
    ray_norm = np.sqrt(ray_dx * ray_dx + ray_dy * ray_dy + 1.0)
    colours = np.zeros((flat_owner.size, 3), dtype=np.float32)
    order = np.argsort(flat_owner, kind='stable')
    bounds = np.searchsorted(flat_owner[order], np.arange(len(scene) + 1))
    for index in range(len(scene)):
        members = order[bounds[index]:bounds[index + 1]]
        if members.size == 0:
            continue
        normal = turn.T @ np.cross(scene.u_axes[index], scene.v_axes[index])
        cos_view = np.abs(normal[0] * ray_dx[members] + normal[1] * ray_dy[members] + normal[2])
        cos_view = np.maximum(cos_view / ray_norm[members], 0.05)
        # Pixel footprint on the surface (m): distance / focal, stretched by the viewing angle.
        footprint = (flat_depth[members] * ray_norm[members] / camera.fx / cos_view).astype(np.float32)
        if scene.kinds[index] == PHOTO:
            if photos is None:
                raise ValueError('the scene has photo textures: render it with a PhotoLibrary')
            rgb = photos.sample(scene.photos[index], flat_a[members], flat_b[members], footprint,
                                texel=scene.scales[index]) * scene.colours[index].astype(np.float32)
        else:
            rgb = _material(scene.kinds[index], flat_a[members], flat_b[members], footprint,
                            scene.colours[index], scene.scales[index], scene.seeds[index])
        light = float((turn @ normal) @ _LIGHT)
        light = abs(light) if scene.two_sided[index] else max(light, 0.0)
        colours[members] = rgb * (0.45 + 0.55 * light)
    image[hit_any] = colours
    if noise_std > 0:
        image = image + rng.normal(0.0, noise_std / 255.0, image.shape).astype(np.float32)
    rgb8 = np.clip(image * 255.0 + 0.5, 0, 255).astype(np.uint8)
    depth_out = np.where(hit_any, depth, np.float32(np.nan)).astype(np.float32)
    return rgb8, depth_out


def render_pair(scene: Scene, camera: StereoCamera, *, position: npt.ArrayLike = (0.0, 0.0, 0.0),
                noise_std: float = 0.0, seed: int = 0, photos: PhotoLibrary | None = None,
                rotation: npt.ArrayLike | None = None) -> StereoSample:
    """Render the left and right views with the left camera at ``position`` (world, metres), turned
    by ``rotation`` (3x3 world from camera; None: the world's axes)."""
    eye = np.asarray(position, dtype=np.float64)
    turn = None if rotation is None else np.asarray(rotation, np.float64)
    rng = np.random.default_rng(seed)
    left, depth = _render_view(scene, camera, eye, camera.cx_left, noise_std, rng, photos, turn)
    right_eye = eye + (np.eye(3) if turn is None else turn) @ np.array([camera.baseline, 0.0, 0.0])
    right, right_depth = _render_view(scene, camera, right_eye, camera.cx_right, noise_std, rng, photos, turn)
    return StereoSample(left=left, right=right, depth=depth, right_depth=right_depth, camera=camera)


# --- scene generation ------------------------------------------------------------------------

def random_street_scene(seed: int, *, length: float = 160.0, photo_count: int = 0,
                        photo_share: float = 0.5, hazards: bool = False) -> Scene:
    """A random driving-like street in world coordinates (camera 0 at the origin, road at y = 1.6).

    With ``photo_count`` > 0, each building, vehicle, board and the backdrop is textured with one of
    that many photos (render with the PhotoLibrary) with probability ``photo_share``; the procedural
    scene of a seed is the same either way (the photo choices draw from their own generator).
    """
    rng = np.random.default_rng(seed)
    photo_rng = np.random.default_rng([seed, 7177])
    scene = _PhotoScene(photo_rng, photo_count, photo_share)
    h = _CAMERA_HEIGHT
    next_seed = iter(range(seed * 1000 + 1, seed * 1000 + 100000))

    def colour(low: float = 0.25, high: float = 0.9) -> Array:
        return rng.uniform(low, high, 3)

    # Road: u = x across (centre at road_shift), v = z along; normal (0, -1, 0) points up.
    road_shift = rng.uniform(-1.5, 1.5)
    road_colour, road_scale = np.array([0.38, 0.38, 0.4]) * rng.uniform(0.7, 1.2), rng.uniform(0.3, 0.8)
    hazard_rng = np.random.default_rng([seed, 4711]) if hazards else None
    if hazard_rng is not None and photo_count and hazard_rng.random() < 0.6:
        # A photo road repeating every 1.5-8 m (photos are <= 1024 px): periodic texture, aliasing.
        scene.add_rect((road_shift, h, 0.0), (1, 0, 0), (0, 0, 1), (-80, 80, -20, length + 400),
                       kind=PHOTO, colour=hazard_rng.uniform(0.6, 1.1, 3),
                       scale=hazard_rng.uniform(1.5, 8.0) / 1024.0, seed=next(next_seed),
                       photo=int(hazard_rng.integers(photo_count)))
    else:
        scene.add_rect((road_shift, h, 0.0), (1, 0, 0), (0, 0, 1), (-80, 80, -20, length + 400),
                       kind=ROAD, colour=road_colour, scale=road_scale, seed=next(next_seed))
    # Buildings: blocks with gaps along both sides.
    for side in (-1.0, 1.0):
        z = rng.uniform(-10.0, 5.0)
        while z < length:
            block = rng.uniform(8.0, 30.0)
            setback = rng.uniform(6.5, 13.0)
            tall = rng.uniform(4.0, 22.0)
            inner = road_shift + side * setback
            outer = inner + side * rng.uniform(6.0, 15.0)
            scene.add_box((min(inner, outer), h - tall, z), (max(inner, outer), h, z + block),
                          kind=FACADE, colour=colour(0.3, 0.85), scale=rng.uniform(0.5, 2.0),
                          seed=next(next_seed))
            z += block + (rng.uniform(2.0, 15.0) if rng.random() < 0.4 else 0.0)
    # End of the street: a backdrop far away (many pixels beyond 40 m).
    far = rng.uniform(45.0, 95.0)
    scene.add_box((road_shift - 60.0, h - rng.uniform(3.0, 12.0), far),
                  (road_shift + 60.0, h, far + 10.0), kind=rng.choice([FACADE, PATCHES]),
                  colour=colour(), scale=rng.uniform(1.0, 3.0), seed=next(next_seed))
    # Vehicles in lanes.
    for _ in range(rng.integers(4, 14)):
        lane = road_shift + rng.choice([-4.9, -1.7, 1.7, 4.9]) + rng.uniform(-0.3, 0.3)
        z = rng.uniform(3.0, far - 5.0)
        width, tall, long = rng.uniform(1.6, 2.5), rng.uniform(1.3, 3.2), rng.uniform(3.8, 12.0)
        scene.add_box((lane - width / 2, h - tall, z), (lane + width / 2, h, z + long),
                      kind=VEHICLE, colour=colour(0.1, 0.95), scale=rng.uniform(0.3, 1.0),
                      seed=next(next_seed))
    # Poles along the kerbs.
    for _ in range(rng.integers(3, 12)):
        x = road_shift + rng.choice([-1.0, 1.0]) * rng.uniform(5.6, 6.3)
        z = rng.uniform(2.0, far)
        radius, tall = rng.uniform(0.08, 0.2), rng.uniform(3.0, 9.0)
        scene.add_box((x - radius, h - tall, z - radius), (x + radius, h, z + radius),
                      kind=NOISE, colour=colour(0.3, 0.7), scale=0.3, seed=next(next_seed))
    # Random textured rectangles, fronto-parallel and slanted, near and far.
    for _ in range(rng.integers(4, 12)):
        z = rng.uniform(1.5, 75.0) if rng.random() < 0.7 else rng.uniform(1.5, 12.0)
        x = rng.uniform(-0.55, 0.55) * z
        y = rng.uniform(-0.3, 0.15) * z
        size_u, size_v = rng.uniform(0.2, 0.06 * z + 0.6, 2)
        if rng.random() < 0.5:
            u_axis, v_axis = np.array([1.0, 0, 0]), np.array([0, 1.0, 0])
        else:
            yaw, pitch = rng.uniform(-1.1, 1.1), rng.uniform(-0.7, 0.7)
            u_axis = np.array([np.cos(yaw), 0.0, np.sin(yaw)])
            v_axis = np.array([-np.sin(yaw) * np.sin(pitch), np.cos(pitch), np.cos(yaw) * np.sin(pitch)])
        scene.add_rect((x, y, z), u_axis, v_axis, (-size_u / 2, size_u / 2, -size_v / 2, size_v / 2),
                       kind=rng.choice([NOISE, PATCHES]), colour=colour(0.15, 1.0),
                       scale=rng.uniform(0.15, 0.6) * max(size_u, size_v), seed=next(next_seed))
    if hazard_rng is not None:
        _add_hazards(scene, hazard_rng)
    return scene.plain()


def _add_hazards(scene: Scene, rng: np.random.Generator) -> None:
    """A random sky and 1-5 textureless or over-exposed (saturating) boards, 2-60 m ahead."""
    scene.sky = random_sky(rng)
    for _ in range(rng.integers(1, 6)):
        z = rng.uniform(2.0, 60.0)
        x, y = rng.uniform(-0.5, 0.5) * z, rng.uniform(-0.3, 0.1) * z
        size_u, size_v = rng.uniform(0.3, 0.06 * z + 0.8, 2)
        saturated = rng.random() < 0.3
        colour = rng.uniform(1.6, 3.0, 3) if saturated else rng.uniform(0.05, 0.95) * rng.uniform(0.7, 1.0, 3)
        scene.add_rect((x, y, z), (1, 0, 0), (0, 1, 0), (-size_u / 2, size_u / 2, -size_v / 2, size_v / 2),
                       kind=PLAIN, colour=colour, scale=1.0, seed=0)


class _PhotoScene(Scene):
    """A Scene that swaps a procedural material for a random photo, now and then."""

    def __init__(self, rng: np.random.Generator, photo_count: int, share: float):
        super().__init__()
        self._rng, self._count, self._share = rng, photo_count, share

    def add_rect(self, origin: npt.ArrayLike, u_axis: npt.ArrayLike, v_axis: npt.ArrayLike,
                 extent: tuple[float, float, float, float], *, kind: int, colour: npt.ArrayLike,
                 scale: float, seed: int, two_sided: bool = True, photo: int = -1) -> None:
        if photo < 0 and self._count and kind not in (ROAD, PLAIN) and self._rng.random() < self._share:
            kind, photo = PHOTO, int(self._rng.integers(self._count))
            colour = self._rng.uniform(0.75, 1.15, 3)
            scale = float(self._rng.uniform(0.004, 0.03))   # metres per texel: a 1024-px photo spans 4-30 m
        super().add_rect(origin, u_axis, v_axis, extent, kind=kind, colour=colour, scale=scale, seed=seed,
                         two_sided=two_sided, photo=photo)

    def add_box(self, lower: npt.ArrayLike, upper: npt.ArrayLike, *, kind: int, colour: npt.ArrayLike,
                scale: float, seed: int, photo: int = -1) -> None:
        # One decision per box, so its faces share the texture.
        if photo < 0 and self._count and self._rng.random() < self._share:
            photo = int(self._rng.integers(self._count))
        count, self._count = self._count, 0     # the faces follow the box's decision
        try:
            if photo >= 0:
                kind, colour = PHOTO, self._rng.uniform(0.75, 1.15, 3)
                scale = float(self._rng.uniform(0.004, 0.03))
            super().add_box(lower, upper, kind=kind, colour=colour, scale=scale, seed=seed, photo=photo)
        finally:
            self._count = count

    def plain(self) -> Scene:
        """The same rectangles as a plain Scene (picklable, no generator attached)."""
        return Scene(self.origins, self.u_axes, self.v_axes, self.extents, self.two_sided, self.kinds,
                     self.colours, self.scales, self.seeds, self.photos, self.sky)


def render_random_pair(seed: int, camera: StereoCamera = DRIVINGSTEREO_HALF, *,
                       noise_std: float = 1.0) -> StereoSample:
    """One random street scene rendered as a rectified pair (deterministic in ``seed``)."""
    return render_pair(random_street_scene(seed), camera, noise_std=noise_std, seed=seed)


def render_sequence(num_frames: int, *, seed: int = 0, camera: StereoCamera = DRIVINGSTEREO_HALF,
                    speed: float = 8.0, frame_rate: float = 10.0,
                    noise_std: float = 1.0) -> Iterator[StereoSample]:
    """A camera driving forward at ``speed`` m/s down one random street, ``frame_rate`` Hz."""
    step = speed / frame_rate
    scene = random_street_scene(seed, length=160.0 + step * num_frames)
    for frame in range(num_frames):
        yield render_pair(scene, camera, position=(0.0, 0.0, frame * step), noise_std=noise_std,
                          seed=seed * 100003 + frame)


@dataclass(frozen=True)
class CrossingVehicle:
    """A vehicle crossing the street ahead of the camera (across the image: where ghosting shows).

    ``distance``: m ahead of the camera's first position (its near side); ``speed``: m/s along x
    (positive: left to right in the image); ``start``: its centre's x at the first frame (m, from
    the camera); ``size``: length along x, height, width along z (m)."""

    distance: float = 25.0
    speed: float = 8.0
    start: float = -6.0
    size: tuple[float, float, float] = (4.6, 1.6, 1.9)
    colour: tuple[float, float, float] = (0.75, 0.2, 0.15)
    seed: int = 424_242


@dataclass(frozen=True)
class DriveFrame:
    """One frame of ``render_drive``: the pair, the left camera's pose (4x4 world from its optical
    frame; world = the first frame's camera) and where the crossing vehicle is seen (bool (H, W),
    None without one)."""

    sample: StereoSample
    pose: Array
    moving: Array | None = None


def render_drive(num_frames: int, *, seed: int = 0, camera: StereoCamera = DRIVINGSTEREO_HALF, speed: float = 8.0,
                 frame_rate: float = 10.0, noise_std: float = 1.0,
                 crossing: CrossingVehicle | None = None, yaw_rate: float = 0.0,
                 clear_path: bool = False) -> Iterator[DriveFrame]:
    """``render_sequence`` with the camera's pose per frame (``speed`` 0: a static camera, each
    frame's noise its own) and, with ``crossing``, a vehicle driving across the street, whose
    visible pixels are ``DriveFrame.moving``. ``yaw_rate`` (degrees per second, positive: turning
    right) drives a curve. ``clear_path``: no parked vehicle or board stands where the camera drives
    (the street's own scenes may put one in its lane, which a drive would then pass through)."""
    poses = [drive_pose(frame / frame_rate, speed=speed, yaw_rate=yaw_rate) for frame in range(num_frames)]
    street = random_street_scene(seed, length=160.0 + speed / frame_rate * num_frames)
    base = street.plain() if isinstance(street, _PhotoScene) else street
    if clear_path:
        base = _without_path(base, [pose[:3, 3] for pose in poses])
    for frame, pose in enumerate(poses):
        position, rotation = pose[:3, 3], (pose[:3, :3] if yaw_rate else None)
        scene, moving = base, None
        if crossing is not None:
            length, tall, width = crossing.size
            centre = crossing.start + crossing.speed * frame / frame_rate
            lower = (centre - length / 2, _CAMERA_HEIGHT - tall, crossing.distance)
            upper = (centre + length / 2, _CAMERA_HEIGHT, crossing.distance + width)
            vehicle = Scene()
            vehicle.add_box(lower, upper, kind=VEHICLE, colour=crossing.colour, scale=0.6, seed=crossing.seed)
            scene = Scene(sky=base.sky)
            for part in (base, vehicle):
                for name in _SCENE_LISTS:
                    getattr(scene, name).extend(getattr(part, name))
            alone = render_pair(vehicle, camera, position=position, rotation=rotation).depth
        sample = render_pair(scene, camera, position=position, noise_std=noise_std, seed=seed * 100003 + frame,
                             rotation=rotation)
        if crossing is not None:
            with np.errstate(invalid='ignore'):
                moving = np.isfinite(alone) & (np.abs(alone - sample.depth) < 1e-3)
        yield DriveFrame(sample=sample, pose=pose, moving=moving)


def drive_pose(time: float, *, speed: float, yaw_rate: float = 0.0) -> Array:
    """The camera's pose (4x4 world from its optical frame) ``time`` seconds into a drive at ``speed``
    (m/s) turning at ``yaw_rate`` (degrees per second about the camera's y axis, positive: right)."""
    omega = np.radians(yaw_rate)
    heading = omega * time
    pose = np.eye(4)
    pose[:3, :3] = [[np.cos(heading), 0.0, np.sin(heading)], [0.0, 1.0, 0.0], [-np.sin(heading), 0.0, np.cos(heading)]]
    if abs(omega) < 1e-12:
        pose[2, 3] = speed * time
    else:    # along the arc: the forward axis (sin, 0, cos) of the heading, integrated
        pose[0, 3], pose[2, 3] = speed / omega * (1.0 - np.cos(heading)), speed / omega * np.sin(heading)
    return pose


def _without_path(scene: Scene, positions: list[Array], *, half_width: float = 1.3) -> Scene:
    """The scene less every rectangle that reaches into the corridor the camera drives through
    (within ``half_width`` m of its positions across, 2 m behind to 4 m ahead, above the road)."""
    kept = Scene(sky=scene.sky)
    for index in range(len(scene)):
        u0, u1, v0, v1 = scene.extents[index]
        origin, u_axis, v_axis = scene.origins[index], scene.u_axes[index], scene.v_axes[index]
        corners = np.array([origin + a * u_axis + b * v_axis for a, b in ((u0, v0), (u1, v0), (u1, v1), (u0, v1))])
        low, high = corners.min(axis=0), corners.max(axis=0)
        blocking = high[1] > -2.0 and low[1] < _CAMERA_HEIGHT - 0.05 and any(
            low[0] < position[0] + half_width and high[0] > position[0] - half_width
            and low[2] < position[2] + 4.0 and high[2] > position[2] - 2.0 for position in positions)
        if not blocking:
            for name in _SCENE_LISTS:
                getattr(kept, name).append(getattr(scene, name)[index])
    return kept


_SCENE_LISTS = ('origins', 'u_axes', 'v_axes', 'extents', 'two_sided', 'kinds', 'colours', 'scales', 'seeds', 'photos')
