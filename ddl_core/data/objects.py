"""FlyingThings-style scenes with a random camera and depth range: regimes beyond one street camera.

Users' rigs differ: f*B from ~50 to ~1000 px*m, principal points offset by tens of pixels, depth
ranges from 0.5-5 m indoors to 1-80 m on roads. The network takes f*B, the cx offset and its depth
planes as inputs, so each sample here draws its own camera and range, and the scene fills that range:
random boxes and slanted/thin rectangles (photo or procedural textures) in front of a back wall, or
in front of open sky (no depth) now and then. (Mayer et al., CVPR 2016, for the idea.)
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ddl_core.data.synthetic import NOISE, PATCHES, PHOTO, Scene
from ddl_core.geometry import StereoCamera

__all__ = ['ObjectScene', 'random_camera', 'random_object_scene']


@dataclass(frozen=True)
class ObjectScene:
    scene: Scene
    camera: StereoCamera
    depth_range: tuple[float, float]     # the cost volume's range for this sample (metres)


def random_camera(rng: np.random.Generator, *, width: int, height: int) -> StereoCamera:
    """A rectified camera: fx 0.6-1.6x the width, baseline 5-60 cm, cx offset 0 (half) or +-8% width."""
    fx = float(rng.uniform(0.6, 1.6) * width)
    baseline = float(np.exp(rng.uniform(np.log(0.05), np.log(0.6))))
    cx = (width - 1) / 2 + float(rng.uniform(-0.05, 0.05) * width)
    offset = 0.0 if rng.random() < 0.5 else float(rng.uniform(-0.08, 0.03) * width)
    return StereoCamera(fx=fx, fy=fx, cx_left=cx, cx_right=cx - offset, cy=(height - 1) / 2, baseline=baseline,
                        width=width, height=height)


def random_object_scene(seed: int, *, width: int = 640, height: int = 384, photo_count: int = 0,
                        photo_share: float = 0.7) -> ObjectScene:
    """A random camera, a depth range it can resolve, and objects spread over that range."""
    rng = np.random.default_rng([seed, 31337])
    camera = random_camera(rng, width=width, height=height)
    fb = camera.focal_baseline
    # Nearest depth: a largest disparity of 30-45 % of the width (beyond it little can match);
    # farthest: 3-60x that, but no smaller than 1 px of disparity.
    min_depth = fb / (rng.uniform(0.3, 0.45) * width)
    max_depth = min(min_depth * float(np.exp(rng.uniform(np.log(3.0), np.log(60.0)))), fb / 1.0)
    max_depth = max(max_depth, min_depth * 2.0)
    scene = Scene()
    next_seed = iter(range(seed * 1000 + 1, seed * 1000 + 100000))

    def material() -> dict[str, object]:
        if photo_count and rng.random() < photo_share:
            return {'kind': PHOTO, 'photo': int(rng.integers(photo_count)),
                    'colour': rng.uniform(0.7, 1.2, 3), 'scale': 0.0}
        return {'kind': int(rng.choice([NOISE, PATCHES])), 'colour': rng.uniform(0.15, 1.0, 3), 'scale': 0.0}

    half_fov_x, half_fov_y = 0.5 * width / camera.fx, 0.5 * height / camera.fy

    def depth_sample() -> float:
        # Half uniform in inverse depth (as disparity sees it), half uniform in depth.
        if rng.random() < 0.5:
            return float(1.0 / rng.uniform(1.0 / max_depth, 1.0 / min_depth))
        return float(rng.uniform(min_depth, max_depth))

    # Back wall at the far end of the range, or open sky (no depth) behind the objects.
    if rng.random() < 0.75:
        wall = float(rng.uniform(0.6, 1.0) * max_depth)
        span_x, span_y = 3.0 * wall * half_fov_x, 3.0 * wall * half_fov_y
        m = material()
        scale = _texel(m, wall, camera.fx, rng)
        scene.add_rect((0.0, 0.0, wall), (1, 0, 0), (0, 1, 0), (-span_x, span_x, -span_y, span_y),
                       kind=m['kind'], colour=m['colour'], scale=scale, seed=next(next_seed),  # type: ignore[arg-type]
                       photo=m.get('photo', -1))  # type: ignore[arg-type]
    for _ in range(int(rng.integers(8, 26))):
        z = depth_sample()
        x = float(rng.uniform(-1.2, 1.2) * half_fov_x * z)
        y = float(rng.uniform(-1.2, 1.2) * half_fov_y * z)
        size = float(rng.uniform(0.05, 0.45) * z * min(half_fov_x, half_fov_y) * 2)
        m = material()
        scale = _texel(m, z, camera.fx, rng)
        if rng.random() < 0.4:
            extent = np.array([size, size * rng.uniform(0.3, 1.5), size * rng.uniform(0.3, 1.5)]) / 2
            centre = np.array([x, y, z + extent[2]])
            scene.add_box(centre - extent, centre + extent, kind=m['kind'], colour=m['colour'],  # type: ignore[arg-type]
                          scale=scale, seed=next(next_seed), photo=m.get('photo', -1))  # type: ignore[arg-type]
            continue
        yaw, pitch = rng.uniform(-1.2, 1.2), rng.uniform(-0.9, 0.9)
        u_axis = np.array([np.cos(yaw), 0.0, np.sin(yaw)])
        v_axis = np.array([-np.sin(yaw) * np.sin(pitch), np.cos(pitch), np.cos(yaw) * np.sin(pitch)])
        aspect = rng.uniform(0.3, 1.0) if rng.random() < 0.8 else rng.uniform(0.02, 0.08)   # thin: poles, wires
        size_u, size_v = (size, size * aspect) if rng.random() < 0.5 else (size * aspect, size)
        scene.add_rect((x, y, z), u_axis, v_axis, (-size_u / 2, size_u / 2, -size_v / 2, size_v / 2),
                       kind=m['kind'], colour=m['colour'], scale=scale, seed=next(next_seed),  # type: ignore[arg-type]
                       photo=m.get('photo', -1))  # type: ignore[arg-type]
    return ObjectScene(scene=scene, camera=camera, depth_range=(float(min_depth), float(max_depth)))


def _texel(material: dict[str, object], depth: float, fx: float, rng: np.random.Generator) -> float:
    """Texture scale: photos at 0.3-3 texels per pixel at that depth; procedural noise likewise."""
    pixel = depth / fx
    if material['kind'] == PHOTO:
        return float(pixel * np.exp(rng.uniform(np.log(0.3), np.log(3.0))))
    return float(pixel * rng.uniform(20.0, 120.0))    # noise wavelength in metres (20-120 px)
