"""Photo textures: band-limited, tiled, the same colour in both views; object scenes fill their range."""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from test_synthetic import warp_right_to_left

from ddl_core.data.cache import load_cached_range, render_cache
from ddl_core.data.datasets import CachedFrames, CroppedPairs, per_view_photometric
from ddl_core.data.objects import random_object_scene
from ddl_core.data.photos import PhotoLibrary
from ddl_core.data.synthetic import (
    DRIVINGSTEREO_HALF,
    PHOTO,
    PLAIN,
    Scene,
    SkyStyle,
    _sky,
    random_sky,
    random_street_scene,
    render_pair,
)
from ddl_core.errors import DDLError


@pytest.fixture(scope='module')
def photo_dir(tmp_path_factory) -> Path:
    """Generated 'photos': smooth random colour fields with edges (no binaries committed)."""
    folder = tmp_path_factory.mktemp('photos')
    rng = np.random.default_rng(0)
    for index in range(3):
        image = cv2.resize(rng.integers(0, 256, (12, 16, 3), dtype=np.uint8), (256, 192),
                           interpolation=cv2.INTER_CUBIC)
        cv2.circle(image, (100, 90), 40, (255, 255, 255), 3)
        cv2.imwrite(str(folder / f'photo{index}.jpg'), image)
    # A wallpaper shipped in several sizes counts once (the largest); a tiny icon not at all.
    sizes = folder / 'Wallpaper' / 'contents' / 'images'
    sizes.mkdir(parents=True)
    for width, height in ((320, 240), (640, 480)):
        cv2.imwrite(str(sizes / f'{width}x{height}.png'), np.full((height, width, 3), 128, np.uint8))
    cv2.imwrite(str(folder / 'icon.png'), np.zeros((16, 16, 3), np.uint8))
    return folder


def test_library_finds_distinct_photos_and_samples_them(photo_dir: Path) -> None:
    library = PhotoLibrary(photo_dir)
    assert len(library) == 4
    pyramid = library.pyramids[0]
    image = pyramid[0]
    # At one texel per pixel a texel centre reads its own value; far away the mean colour.
    a = np.array([10.5, 50.5]) * 0.01
    b = np.array([20.5, 70.5]) * 0.01
    near = library.sample(0, a - 0.005, b - 0.005, np.full(2, 0.01), texel=0.01)
    np.testing.assert_allclose(near, image[[20, 70], [10, 50]], atol=1e-5)
    far = library.sample(0, a, b, np.full(2, 1000.0), texel=0.01)
    np.testing.assert_allclose(far, np.broadcast_to(pyramid[-1].mean((0, 1)), far.shape), atol=0.08)
    # Tiled: one photo width further along reads the same colour.
    width_m = image.shape[1] * 0.01
    np.testing.assert_allclose(library.sample(0, a + width_m, b, np.full(2, 0.01), texel=0.01),
                               library.sample(0, a, b, np.full(2, 0.01), texel=0.01), atol=1e-5)


def test_empty_folder_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(DDLError, match='no usable photos'):
        PhotoLibrary(tmp_path)


def test_photo_street_is_photo_consistent(photo_dir: Path) -> None:
    library = PhotoLibrary(photo_dir)
    scene = random_street_scene(4, photo_count=len(library), photo_share=1.0)
    assert scene.kinds.count(PHOTO) > 10
    # The procedural geometry of the seed does not change with photos.
    assert len(scene) == len(random_street_scene(4))
    camera = DRIVINGSTEREO_HALF.resized(440, 200)
    sample = render_pair(scene, camera, photos=library)
    disparity = np.nan_to_num(camera.depth_to_disparity(sample.depth), nan=0.0)
    warped = warp_right_to_left(sample.right, disparity)
    seen = warp_right_to_left(np.repeat(np.nan_to_num(sample.right_depth)[..., None], 3, 2), disparity)[..., 0]
    columns = np.arange(camera.width)[None, :] - disparity
    visible = (np.isfinite(sample.depth) & (columns >= 1) & (np.abs(seen - sample.depth) < 0.01 * sample.depth))
    error = np.abs(warped - sample.left.astype(np.float32)).mean(-1)
    assert visible.mean() > 0.5
    assert np.median(error[visible]) < 3.0
    with pytest.raises(ValueError, match='PhotoLibrary'):
        render_pair(scene, camera)


def test_object_scenes_have_their_own_camera_and_fill_their_range(photo_dir: Path) -> None:
    library = PhotoLibrary(photo_dir)
    cameras, inside = set(), []
    for seed in range(4):
        made = random_object_scene(seed, width=320, height=192, photo_count=len(library))
        low, high = made.depth_range
        assert 0 < low < high and made.camera.focal_baseline / high >= 0.99
        cameras.add(round(made.camera.focal_baseline, 3))
        sample = render_pair(made.scene, made.camera, photos=library)
        depth = sample.depth[np.isfinite(sample.depth)]
        inside.append(((depth >= low * 0.999) & (depth <= high * 1.001)).mean())
    assert len(cameras) == 4
    assert np.mean(inside) > 0.9


def test_cache_keeps_object_ranges_and_dataset_uses_them(photo_dir: Path, tmp_path: Path) -> None:
    paths = render_cache(tmp_path, [0, 1], kind='objects', photo_dir=str(photo_dir))
    ranges = [load_cached_range(p) for p in paths]
    assert all(r is not None for r in ranges) and ranges[0] != ranges[1]
    dataset = CroppedPairs(CachedFrames(paths), crop=(128, 256), augmentation='strong')
    sample = dataset[1]
    assert tuple(sample['depth_range'].tolist()) == pytest.approx(ranges[1])
    street = render_cache(tmp_path, [3], camera=DRIVINGSTEREO_HALF.resized(300, 150))
    assert load_cached_range(street[0]) is None
    assert tuple(CroppedPairs(CachedFrames(street), crop=None)[0]['depth_range'].tolist()) == (1.0, 80.0)


def test_per_view_photometric_changes_the_views_independently() -> None:
    rng = np.random.default_rng(0)
    image = rng.integers(0, 256, (64, 96, 3), dtype=np.uint8)
    differences = []
    for seed in range(8):
        left, right = per_view_photometric(image, image.copy(), np.random.default_rng(seed))
        assert left.shape == image.shape and left.dtype == np.uint8
        differences.append(np.abs(left.astype(int) - right.astype(int)).mean())
    assert np.mean(differences) > 2.0       # two cameras, not one


def test_hazard_streets_keep_the_procedural_scene_and_add_hard_cases(photo_dir: Path) -> None:
    library = PhotoLibrary(photo_dir)
    seeds = range(12)
    plain = [random_street_scene(seed, photo_count=len(library)) for seed in seeds]
    hazard = [random_street_scene(seed, photo_count=len(library), hazards=True) for seed in seeds]
    for before, after in zip(plain, hazard, strict=True):
        # Same buildings, vehicles and boards (the hazards draw from their own generator) ...
        count = len(before)
        assert np.allclose(np.array(before.origins[1:]), np.array(after.origins[1:count]))
        # ... then 1-5 textureless/over-exposed boards and a sky of its own.
        assert 1 <= len(after) - count <= 5 and set(after.kinds[count:]) == {PLAIN}
        assert after.sky != SkyStyle() and before.sky == SkyStyle()
    # Most hazard streets get a repeating photo road (1.5-8 m per repeat of a <= 1024 px photo).
    roads = [scene.scales[0] * 1024 for scene in hazard if scene.kinds[0] == PHOTO]
    assert len(roads) >= 4 and all(1.5 <= period <= 8.0 for period in roads)


def test_hazard_sky_is_at_infinity_and_plain_boards_have_no_texture(photo_dir: Path) -> None:
    library = PhotoLibrary(photo_dir)
    camera = DRIVINGSTEREO_HALF
    for seed in range(4):
        scene = random_street_scene(seed, photo_count=len(library), hazards=True)
        sample = render_pair(scene, camera, noise_std=0.0, seed=seed, photos=library)
        both_sky = np.isnan(sample.depth) & np.isnan(sample.right_depth)
        if both_sky.sum() > 50:   # no parallax at infinity: the same colour in both views
            assert np.abs(sample.left[both_sky].astype(int) - sample.right[both_sky]).max() <= 1
    # A lone PLAIN board in front of the sky renders one colour (lighting is constant on a plane).
    board = Scene()
    board.add_rect((0.0, 0.0, 5.0), (1, 0, 0), (0, 1, 0), (-1, 1, -1, 1), kind=PLAIN,
                   colour=np.array([0.4, 0.5, 0.6]), scale=1.0, seed=0)
    sample = render_pair(board, camera, noise_std=0.0)
    inside = np.isfinite(sample.depth)
    assert inside.mean() > 0.05 and np.ptp(sample.left[inside], axis=0).max() == 0


def test_random_skies_vary_and_saturate_only_with_glare() -> None:
    rng = np.random.default_rng(3)
    skies = [random_sky(rng) for _ in range(60)]
    assert len({sky.horizon for sky in skies}) == 60
    assert any(max(sky.horizon) < 0.1 for sky in skies)            # night
    assert any(sky.horizon == sky.top for sky in skies)             # uniform
    assert any(sky.glare > 0 for sky in skies)
    # The default sky is the original one: linear in elevation from (0.55, 0.7, 0.95) at the horizon.
    colour = _sky(np.zeros(1, np.float32), np.array([-0.5], np.float32), SkyStyle(clouds=0.0))
    assert np.allclose(colour[0], [0.55 - 0.15, 0.7 - 0.125, 0.95 - 0.05])
