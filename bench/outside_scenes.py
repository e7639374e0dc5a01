"""Road scenes from a renderer that is *not* the project's: photographs warped onto planes.

The project trains on ``ddl_core.data.synthetic`` (analytic ray casting of procedural or photo
textures). To see how the network does on images it was not shaped by, this module builds road
scenes a different way: real photographs (a folder the training never reads, by default Debian's
``mate-backgrounds`` nature photos) are mapped onto a road plane, building fronts, billboards and a
far backdrop with OpenCV perspective warps, composited far to near (painter's algorithm) under a
plain sky with no depth, rendered at twice the size and area-downsampled (anti-aliasing). Depth is
exact: per pixel, from the plane equation of the nearest surface covering it.

``--kind periodic``: building fronts of a fine repetitive grille; ``--kind indoor``: rooms (0.3-10 m)
seen by a compact camera whose principal points differ (``INDOOR_CAMERA``).

    python -m bench.outside_scenes --out out/outside --count 3    # writes PNGs to look at
"""
from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from ddl_core.data.synthetic import DRIVINGSTEREO_HALF
from ddl_core.geometry import StereoCamera

DEFAULT_PHOTOS = Path('/usr/share/backgrounds/mate/nature')
_CAMERA_HEIGHT = 1.6
_SUPERSAMPLE = 2


@dataclass(frozen=True)
class Quad:
    corners: np.ndarray     # (4, 3) world points, in texture order: top-left, top-right, bottom-right, bottom-left
    texture: np.ndarray     # (h, w, 3) float32 RGB in [0, 1]
    repeat: tuple[float, float] = (1.0, 1.0)   # texture tiles across (u, v)


def load_photos(folder: Path, *, max_side: int = 1024) -> list[np.ndarray]:
    paths = sorted(p for p in folder.rglob('*') if p.suffix.lower() in ('.jpg', '.jpeg', '.png'))
    photos = []
    for path in paths:
        image = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if image is None:
            continue
        scale = max_side / max(image.shape[:2])
        if scale < 1:
            image = cv2.resize(image, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
        photos.append(cv2.cvtColor(image, cv2.COLOR_BGR2RGB).astype(np.float32) / 255.0)
    if not photos:
        raise SystemExit(f'outside_scenes: no photos (.jpg/.png) under {folder}')
    return photos


def _intrinsics(camera: StereoCamera, cx: float, factor: int) -> np.ndarray:
    # Pixel-centre convention: a pixel of the 1x image spans `factor` pixels of the big one.
    return np.array([[camera.fx * factor, 0, (cx + 0.5) * factor - 0.5],
                     [0, camera.fy * factor, (camera.cy + 0.5) * factor - 0.5], [0, 0, 1]])


def _project(points: np.ndarray, intrinsics: np.ndarray, eye: np.ndarray) -> np.ndarray:
    relative = points - eye
    uvw = relative @ intrinsics.T
    return (uvw[:, :2] / uvw[:, 2:3]).astype(np.float32)


def _warp(quad: Quad, intrinsics: np.ndarray, eye: np.ndarray, size: tuple[int, int]
          ) -> tuple[np.ndarray, np.ndarray]:
    """(image, coverage) of one quad in one view; size = (width, height)."""
    h, w = quad.texture.shape[:2]
    repeat_u, repeat_v = quad.repeat
    source = np.float32([[0, 0], [w * repeat_u, 0], [w * repeat_u, h * repeat_v], [0, h * repeat_v]])
    target = _project(quad.corners, intrinsics, eye)
    homography = cv2.getPerspectiveTransform(source, target)
    image = cv2.warpPerspective(quad.texture, homography, size, flags=cv2.INTER_LINEAR,
                                borderMode=cv2.BORDER_WRAP)
    mask = np.zeros((size[1], size[0]), np.uint8)
    cv2.fillConvexPoly(mask, np.round(target * 16).astype(np.int32), 1, lineType=cv2.LINE_8, shift=4)
    return image, mask.astype(bool)


def _plane_depth(quad: Quad, intrinsics: np.ndarray, eye: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """Depth (optical z) of the quad's plane at every pixel centre of the view."""
    p0, p1, p3 = quad.corners[0] - eye, quad.corners[1] - eye, quad.corners[3] - eye
    normal = np.cross(p1 - p0, p3 - p0)
    offset = float(normal @ p0)
    cols, rows = np.meshgrid(np.arange(size[0]), np.arange(size[1]))
    rays_x = (cols - intrinsics[0, 2]) / intrinsics[0, 0]
    rays_y = (rows - intrinsics[1, 2]) / intrinsics[1, 1]
    with np.errstate(divide='ignore', invalid='ignore'):
        return (offset / (normal[0] * rays_x + normal[1] * rays_y + normal[2])).astype(np.float32)


def _sky(height: int, width: int, rng: np.random.Generator) -> np.ndarray:
    top, horizon = rng.uniform([0.2, 0.4, 0.8], [0.35, 0.55, 0.95]), rng.uniform([0.6, 0.7, 0.85], [0.8, 0.85, 0.95])
    t = np.linspace(0, 1, height, dtype=np.float32)[:, None, None]
    return np.broadcast_to(top * (1 - t) + horizon * t, (height, width, 3)).astype(np.float32)


def periodic_texture(rng: np.random.Generator, *, size: int = 512) -> np.ndarray:
    """A fine repetitive facade (float RGB): a grille of bars every 16-24 texels, slightly noisy.

    Stereo's hardest case: every candidate one period away matches almost as well. Mapped onto a
    building front 12 m per texture, a period is 0.4-0.6 m, 5-12 px at 50 m on the DrivingStereo
    half-size camera.
    """
    period = int(rng.integers(16, 25))
    columns = np.arange(size)
    bars = ((columns % period) < period * rng.uniform(0.3, 0.6)).astype(np.float32)
    rows = np.arange(size)
    ledges = ((rows % (period * 3)) < 3).astype(np.float32)
    pattern = np.maximum(bars[None, :], ledges[:, None])
    dark, light = rng.uniform(0.1, 0.35, 3), rng.uniform(0.55, 0.9, 3)
    image = dark + pattern[..., None] * (light - dark)
    image = image + rng.normal(0.0, 0.02, image.shape)
    return np.clip(image, 0.0, 1.0).astype(np.float32)


def road_scene(seed: int, photos: list[np.ndarray], *, periodic: bool = False) -> list[Quad]:
    """Quads of one random road scene (world: x right, y down, z forward; camera at the origin).

    ``periodic``: building fronts and half the billboards carry ``periodic_texture`` instead of photos.
    """
    rng = np.random.default_rng(seed)
    h = _CAMERA_HEIGHT
    pick = lambda: photos[int(rng.integers(len(photos)))]  # noqa: E731
    facade = (lambda: periodic_texture(rng)) if periodic else pick
    quads: list[Quad] = []
    # Ground: 160 m wide, to 300 m, the texture tiled every 4 m across and along.
    quads.append(Quad(np.array([[-80, h, 300], [80, h, 300], [80, h, 1.0], [-80, h, 1.0]], float),
                      cv2.GaussianBlur(pick(), (0, 0), 1.0), repeat=(40.0, 75.0)))
    # Far backdrop (a hill / building front) with sky above it.
    far = rng.uniform(85.0, 120.0)
    top = h - rng.uniform(8.0, 20.0)
    quads.append(Quad(np.array([[-60, top, far], [60, top, far], [60, h, far], [-60, h, far]], float),
                      pick(), repeat=(3.0, 1.0)))
    # Building fronts parallel to the road on both sides, in segments with gaps.
    for side in (-1.0, 1.0):
        z = rng.uniform(2.0, 8.0)
        while z < far - 5:
            length = rng.uniform(10.0, 30.0)
            x = side * rng.uniform(7.5, 12.0)
            tall = rng.uniform(5.0, 18.0)
            near_z, far_z = (z, z + length)
            corners = [[x, h - tall, near_z], [x, h - tall, far_z], [x, h, far_z], [x, h, near_z]]
            if side > 0:
                corners = [corners[1], corners[0], corners[3], corners[2]]
            quads.append(Quad(np.array(corners, float), facade(), repeat=(length / 12.0, 1.0)))
            z += length + (rng.uniform(3.0, 12.0) if rng.random() < 0.5 else 0.5)
    # Billboards across the road at many depths, sized so far ones still cover many pixels.
    boards = []
    for _ in range(int(rng.integers(6, 11))):
        z = rng.uniform(6.0, far - 5.0) if rng.random() < 0.5 else rng.uniform(40.0, far - 5.0)
        width = rng.uniform(0.08, 0.16) * z + 1.0
        tall = rng.uniform(0.5, 1.2) * width
        x = rng.uniform(-6.0, 6.0)
        bottom = h - rng.uniform(0.0, 2.5)
        yaw = rng.uniform(-0.35, 0.35)
        dx, dz = np.cos(yaw) * width / 2, np.sin(yaw) * width / 2
        boards.append(Quad(np.array([[x - dx, bottom - tall, z - dz], [x + dx, bottom - tall, z + dz],
                                     [x + dx, bottom, z + dz], [x - dx, bottom, z - dz]], float),
                           facade() if periodic and rng.random() < 0.5 else pick()))
    # Painter's order: far to near.
    boards.sort(key=lambda quad: -float(quad.corners[:, 2].mean()))
    return quads[:2] + sorted(quads[2:], key=lambda q: -float(q.corners[:, 2].max())) + boards


def room_scene(seed: int, photos: list[np.ndarray], *, eye_height: float = 1.1) -> list[Quad]:
    """Quads of one random room (an indoor range: 0.3-10 m): floor, ceiling, walls of photos, and
    boxes and boards from 0.4 m to the back wall, no sky."""
    rng = np.random.default_rng(seed)
    pick = lambda: photos[int(rng.integers(len(photos)))]  # noqa: E731
    back = rng.uniform(5.0, 9.0)
    half_width = rng.uniform(2.0, 3.5)
    floor, ceiling = eye_height, eye_height - rng.uniform(2.4, 3.0)
    near = 0.15
    quads = [
        Quad(np.array([[-half_width, ceiling, back], [half_width, ceiling, back], [half_width, ceiling, near],
                       [-half_width, ceiling, near]], float), pick(), repeat=(2.0, 3.0)),
        Quad(np.array([[-half_width, floor, back], [half_width, floor, back], [half_width, floor, near],
                       [-half_width, floor, near]], float), pick(), repeat=(2.0, 3.0)),
        Quad(np.array([[-half_width, ceiling, near], [-half_width, ceiling, back], [-half_width, floor, back],
                       [-half_width, floor, near]], float), pick(), repeat=(2.0, 1.0)),
        Quad(np.array([[half_width, ceiling, back], [half_width, ceiling, near], [half_width, floor, near],
                       [half_width, floor, back]], float), pick(), repeat=(2.0, 1.0)),
        Quad(np.array([[-half_width, ceiling, back], [half_width, ceiling, back], [half_width, floor, back],
                       [-half_width, floor, back]], float), pick()),
    ]
    things = []
    for _ in range(int(rng.integers(4, 9))):
        z = float(rng.uniform(0.4, back - 0.5))
        width = float(rng.uniform(0.08, 0.25) * z + 0.1)
        tall = float(rng.uniform(0.4, 1.5) * width)
        x = float(rng.uniform(-half_width + width / 2, half_width - width / 2))
        bottom = floor - float(rng.uniform(0.0, 1.2))
        yaw = float(rng.uniform(-0.5, 0.5))
        dx, dz = np.cos(yaw) * width / 2, np.sin(yaw) * width / 2
        things.append(Quad(np.array([[x - dx, bottom - tall, z - dz], [x + dx, bottom - tall, z + dz],
                                     [x + dx, bottom, z + dz], [x - dx, bottom, z - dz]], float), pick()))
    things.sort(key=lambda quad: -float(quad.corners[:, 2].mean()))
    return quads + things


def render(quads: list[Quad], camera: StereoCamera, seed: int, *,
           noise: float = 1.5) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(left RGB uint8, right RGB uint8, left depth float32 m, NaN = sky); sensor noise σ in grey levels."""
    rng = np.random.default_rng(seed)
    big = (camera.width * _SUPERSAMPLE, camera.height * _SUPERSAMPLE)
    sky = _sky(big[1], big[0], rng)
    views = []
    for eye, cx in ((np.zeros(3), camera.cx_left), (np.array([camera.baseline, 0, 0]), camera.cx_right)):
        intrinsics = _intrinsics(camera, cx, _SUPERSAMPLE)
        image = sky.copy()
        for quad in quads:
            warped, covered = _warp(quad, intrinsics, eye, big)
            image[covered] = warped[covered]
        small = cv2.resize(image, (camera.width, camera.height), interpolation=cv2.INTER_AREA)
        noisy = small + rng.normal(0, noise / 255, small.shape).astype(np.float32)
        views.append(np.clip(noisy * 255 + 0.5, 0, 255).astype(np.uint8))
    depth = np.full((camera.height, camera.width), np.nan, np.float32)
    intrinsics = _intrinsics(camera, camera.cx_left, 1)
    size = (camera.width, camera.height)
    for quad in quads:
        _, covered = _warp(quad, intrinsics, np.zeros(3), size)
        plane = _plane_depth(quad, intrinsics, np.zeros(3), size)
        depth[covered] = plane[covered]
    return views[0], views[1], depth


def outside_road_frames(count: int, *, photos: Path = DEFAULT_PHOTOS, first_seed: int = 7_000_000, noise: float = 1.5,
                        camera: StereoCamera = DRIVINGSTEREO_HALF, periodic: bool = False
                        ) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, StereoCamera]]:
    """``count`` road scenes from seed ``first_seed`` on (``periodic``: facades of ``periodic_texture``)."""
    textures = load_photos(photos)
    frames = []
    for seed in range(first_seed, first_seed + count):
        left, right, depth = render(road_scene(seed, textures, periodic=periodic), camera, seed, noise=noise)
        frames.append((left, right, depth, camera))
    return frames


#: A compact indoor stereo camera (640x400, f 420 px, B 12 cm) whose principal points differ by
#: 16 px (cx_left - cx_right, as a rig verged inwards or a crop gives): the indoor held-out camera.
INDOOR_CAMERA = StereoCamera(fx=420.0, fy=420.0, cx_left=327.5, cx_right=311.5, cy=201.0, baseline=0.12,
                             width=640, height=400)


def indoor_frames(count: int, *, photos: Path = DEFAULT_PHOTOS, first_seed: int = 7_500_000, noise: float = 1.5,
                  camera: StereoCamera = INDOOR_CAMERA) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, StereoCamera]]:
    """``count`` rooms (``room_scene``) seen by ``camera``."""
    textures = load_photos(photos)
    frames = []
    for seed in range(first_seed, first_seed + count):
        left, right, depth = render(room_scene(seed, textures), camera, seed, noise=noise)
        frames.append((left, right, depth, camera))
    return frames


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--out', type=Path, default=Path('out/outside'))
    parser.add_argument('--count', type=int, default=3)
    parser.add_argument('--photos', type=Path, default=DEFAULT_PHOTOS)
    parser.add_argument('--first-seed', type=int, default=7_000_000)
    parser.add_argument('--kind', choices=('road', 'periodic', 'indoor'), default='road')
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    frames = indoor_frames(args.count, photos=args.photos, first_seed=args.first_seed) if args.kind == 'indoor' else \
        outside_road_frames(args.count, photos=args.photos, first_seed=args.first_seed, periodic=args.kind == 'periodic')
    for index, (left, right, depth, _) in enumerate(frames):
        cv2.imwrite(str(args.out / f'{index}_left.png'), cv2.cvtColor(left, cv2.COLOR_RGB2BGR))
        cv2.imwrite(str(args.out / f'{index}_right.png'), cv2.cvtColor(right, cv2.COLOR_RGB2BGR))
        shown = np.where(np.isfinite(depth), 255 * np.clip(depth / 100, 0, 1), 0).astype(np.uint8)
        cv2.imwrite(str(args.out / f'{index}_depth.png'), cv2.applyColorMap(shown, cv2.COLORMAP_TURBO))
        finite = depth[np.isfinite(depth)]
        print(f'scene {index}: depth {finite.min():.1f}-{finite.max():.1f} m, '
              f'{(finite >= 40).mean():.0%} of depth pixels >= 40 m, sky {np.isnan(depth).mean():.0%}')


if __name__ == '__main__':
    main()
