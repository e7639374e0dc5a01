from __future__ import annotations

import numpy as np
import torch

from ddl_core.config import preset
from ddl_core.data.synthetic import DRIVINGSTEREO_HALF, render_random_pair
from ddl_core.inference import DepthEstimator
from ddl_core.model import DDLNet
from ddl_core.texture import horizontal_texture, textureless_mask


def test_flat_and_gradient_regions_are_textureless_and_detail_is_not() -> None:
    rng = np.random.default_rng(0)
    image = np.zeros((60, 120), np.uint8)
    image[:, :40] = 120                                                        # flat
    image[:, 40:80] = np.linspace(60, 200, 60, dtype=np.uint8)[:, None]        # vertical gradient: no row detail
    image[:, 80:] = rng.integers(0, 256, (60, 40), dtype=np.uint8)             # texture
    image[:, :80] = np.clip(image[:, :80] + rng.normal(0, 1.0, (60, 80)), 0, 255).astype(np.uint8)  # sensor noise
    mask = textureless_mask(image, min_texture=0.5)
    assert mask[:, :28].all() and mask[:, 52:68].all()
    assert not mask[:, 88:].any()
    assert horizontal_texture(image)[:, 90:].min() > 3


def test_estimator_publishes_nothing_on_a_blank_sky_and_keeps_textured_surfaces() -> None:
    camera = DRIVINGSTEREO_HALF.resized(220, 100)
    sample = render_random_pair(3, camera)
    left, right = sample.left.copy(), sample.right.copy()
    left[:25], right[:25] = (150, 180, 230), (150, 180, 230)                  # a plain sky band in both views
    torch.manual_seed(0)
    model = DDLNet(preset('fast').replace(num_planes=8))
    from ddl_core.postprocess import PostProcessing
    plain = DepthEstimator(model, post=PostProcessing.bare()).predict(left, right, camera)
    safe = DepthEstimator(model, post=PostProcessing.bare(), min_texture=0.5, texture_margin=3).predict(
        left, right, camera)
    assert np.isfinite(plain.depth[:12]).mean() > 0.5                        # the raw network guesses
    assert not np.isfinite(safe.depth[:12]).any() and np.isinf(safe.scale_uncertainty[:12]).all()
    # Clearly textured pixels (4x the threshold) keep their depth, except within the 3 px margin
    # around plain regions (where a network's foreground depth spills into the background).
    network_input = left.astype(np.float32) / 255.0          # what the estimator tests
    near_plain = textureless_mask(network_input, min_texture=0.5, margin=3)
    assert near_plain.sum() > textureless_mask(network_input, min_texture=0.5).sum()
    assert not np.isfinite(safe.depth[near_plain]).any()
    textured = np.isfinite(plain.depth) & (horizontal_texture(left) >= 2.0) & ~near_plain
    assert textured[40:].mean() > 0.3 and np.isfinite(safe.depth)[textured].all()


def test_a_plain_pixel_beside_an_edge_is_not_credited_with_its_texture() -> None:
    rng = np.random.default_rng(1)
    image = np.full((60, 120), 140, np.uint8)                                  # plain "sky"
    image[30:, 40:80] = rng.integers(0, 256, (30, 40), dtype=np.uint8)         # a textured board below it
    mask = textureless_mask(image, min_texture=0.5)
    # Sky 3-7 px above and beside the board (inside a full 15 px window of its texture; the blur and
    # the gradient reach 2 px) stays unknown ...
    assert mask[23:27, 40:80].all() and mask[30:, 33:37].all() and mask[30:, 83:87].all()
    # ... while the board keeps all but its outer rim.
    assert not mask[32:58, 42:78].any()


def test_margin_grows_the_mask_by_that_many_pixels() -> None:
    rng = np.random.default_rng(2)
    image = rng.integers(0, 256, (40, 60), dtype=np.uint8)
    image[8:32, 12:48] = 100                                                   # a plain 36x24 patch
    plain = textureless_mask(image, min_texture=0.5)
    grown = textureless_mask(image, min_texture=0.5, margin=3)
    rows, cols = np.nonzero(plain)
    grown_rows, grown_cols = np.nonzero(grown)
    assert plain.sum() > 300 and (grown | plain == grown).all()
    # The bounding box grows by exactly 3 px on every side (a disc of radius 3).
    assert (grown_rows.min(), grown_rows.max()) == (rows.min() - 3, rows.max() + 3)
    assert (grown_cols.min(), grown_cols.max()) == (cols.min() - 3, cols.max() + 3)


def test_noise_is_estimated_and_raises_the_threshold_for_a_noisier_camera() -> None:
    from ddl_core.texture import noise_sigma
    rng = np.random.default_rng(3)
    for sigma in (1.0, 3.0):
        noisy = np.clip(np.round(128 + rng.normal(0, sigma, (200, 300))), 0, 255).astype(np.uint8)
        assert abs(noise_sigma(noisy) - sigma) < 0.15 * sigma
    # Noise alone gives a plain sky ~0.13 sigma of texture (~0.38 at sigma 3): above a fixed 0.15;
    # a threshold of 0.2 x the estimated sigma (~0.6) finds it.
    sky = np.clip(np.round(150 + rng.normal(0, 3.0, (120, 200))), 0, 255).astype(np.uint8)
    assert textureless_mask(sky, min_texture=0.15).mean() < 0.05
    assert textureless_mask(sky, min_texture=0.15, noise_ratio=0.2).mean() > 0.95
    # Shading is not noise: a smooth ramp does not raise the estimate.
    ramp = np.broadcast_to(np.linspace(40, 200, 300), (200, 300)).astype(np.uint8)
    assert noise_sigma(ramp) < 0.3


def test_sgbm_values_plain_regions_need_a_share_and_grow_only_into_their_colour() -> None:
    rng = np.random.default_rng(4)
    image = np.clip(150 + rng.normal(0, 1.5, (60, 120, 3)), 0, 255)             # a plain sky ...
    image[30:] = rng.integers(0, 120, (30, 120, 3))                            # ... over a darker textured board
    image = image.astype(np.uint8)
    # Noise leaves a quarter of the sky just above a 0.15 threshold; where 0.4 of the 9x9 square
    # is plain, the pixel is too: more of the sky is plain, none of the board.
    per_pixel, shared = (textureless_mask(image, min_texture=0.15, min_share=share) for share in (0.0, 0.4))
    assert 0.6 < per_pixel[:24].mean() < shared[:24].mean() and not shared[34:].any()
    disc = textureless_mask(image, min_texture=0.5, margin=5)
    rule = textureless_mask(image, min_texture=0.5, margin=5, colour_tolerance=4.0, min_share=0.4)
    assert disc[:30].all() and rule[:26].all()                                 # the sky is plain either way
    # The disc eats the board's top rows beside the sky, the colour rule stays out of them.
    assert disc[30:33].mean() > 0.9 and rule[31:35].mean() < 0.05
    from ddl_core.texture import grow_by_colour
    seed = np.zeros((10, 10), bool)
    seed[:, :2] = True
    colours = np.full((10, 10, 3), 150, np.uint8)
    colours[:, 6:] = 60
    grown = grow_by_colour(seed, colours, steps=8, tolerance=4.0)
    assert grown[:, :6].all() and not grown[:, 6:].any()                      # grown up to the colour edge
    assert grow_by_colour(seed, colours, steps=2, tolerance=4.0)[:, :4].all()
    assert not grow_by_colour(seed, colours, steps=2, tolerance=4.0)[:, 4:].any()   # one ring per step


def test_enclosed_or_small_plain_patches_are_told_from_an_open_sky() -> None:
    from ddl_core.texture import enclosed_patches
    plain = np.zeros((80, 200), bool)
    plain[:15, :] = True                     # a sky band: open to the top edge, 200 px wide
    plain[40:70, 60:120] = True              # a white box on a shelf: larger than 40 px, but enclosed
    plain[0:10, 150:170] = False
    plain[70:80, 180:195] = True             # a small patch on the bottom edge
    kept = enclosed_patches(plain, max_size=40)
    assert not kept[:15].any()
    assert kept[40:70, 60:120].all() and kept[70:80, 180:195].all()
    assert kept.sum() == 30 * 60 + 10 * 15 and not (kept & ~plain).any()
    assert not enclosed_patches(plain, max_size=0).any()
    # Touching the edge and wider than the square: open.
    assert not enclosed_patches(plain, max_size=10)[70:80, 180:195].any()


def test_sgbm_values_stay_in_an_enclosed_plain_patch_not_in_an_open_sky() -> None:
    from ddl_core.geometry import StereoCamera
    from ddl_core.guidance import Hints
    from ddl_core.postprocess import PostProcessing
    rng = np.random.default_rng(2)
    image = rng.uniform(0.0, 1.0, (80, 200, 3)).astype(np.float32)      # texture everywhere ...
    image[:15] = 0.6                                                     # ... but a plain sky band
    image[40:70, 60:120] = 0.95                                          # and a plain white box
    camera = StereoCamera(fx=100, fy=100, cx_left=100, cx_right=100, cy=40, baseline=1.0, width=200, height=80)
    depth = np.full((80, 200), 5.0, np.float32)                          # 20 px of disparity
    hints = Hints(depth=depth.copy(), confidence=np.ones_like(depth), sigma=np.full_like(depth, 0.1),
                  classical=depth.copy())
    post = PostProcessing(guidance='topic', occlusion_fill=False)
    done = post.apply(depth, np.full_like(depth, 0.1), image, image, camera, min_depth=1.0, max_depth=80.0,
                      hints=hints, trust=np.ones_like(depth))
    assert not np.isfinite(done.depth[:15, 40:]).any()                   # the sky: no phantom
    assert np.isfinite(done.depth[40:70, 60:120]).all()                  # the box: SGBM's interpolation
    assert np.isfinite(done.depth[25:80, 40:]).mean() > 0.99
    before = post.replace(hint_plain_patch=0).apply(depth, np.full_like(depth, 0.1), image, image, camera,
                                                     min_depth=1.0, max_depth=80.0, hints=hints,
                                                     trust=np.ones_like(depth))
    assert not np.isfinite(before.depth[45:65, 65:115]).any()            # without the rule, emptied


def test_a_known_gradient_test_gives_the_same_masks() -> None:
    """The post-processing runs the gradient test once and grows both of its masks from it."""
    from ddl_core.texture import plain_pixels
    sample = render_random_pair(4, DRIVINGSTEREO_HALF.resized(220, 100))
    settings = dict(min_texture=0.15, noise_ratio=0.13)
    plain = plain_pixels(sample.left, **settings)
    assert 0.01 < plain.mean() < 0.99
    for options in (dict(margin=5), dict(margin=5, colour_tolerance=4.0, min_share=0.4)):
        np.testing.assert_array_equal(textureless_mask(sample.left, **settings, **options, plain=plain),
                                      textureless_mask(sample.left, **settings, **options))


def _grow_by_colour_whole_image(mask: np.ndarray, image: np.ndarray, *, steps: int, tolerance: float) -> np.ndarray:
    """The definition, on the whole image each step (3x3 box sums, OpenCV's default border)."""
    import cv2
    levels = image.astype(np.float32)
    grown = mask.astype(np.float32)
    for _ in range(steps):
        weight = cv2.boxFilter(grown, -1, (3, 3), normalize=False)
        close = np.ones(mask.shape, bool)
        for channel in range(levels.shape[2]):
            mean = cv2.boxFilter(levels[:, :, channel] * grown, -1, (3, 3), normalize=False) / np.maximum(weight, 1e-6)
            close &= np.abs(levels[:, :, channel] - mean) <= tolerance
        grown = np.maximum(grown, ((weight > 0) & (grown == 0) & close).astype(np.float32))
    return grown > 0


def test_grow_by_colour_is_the_whole_image_definition() -> None:
    """Only the ring is looked at; the result is the per-image definition's, borders included,
    for 8-bit levels given as uint8 or as floats /255 (the estimator's)."""
    from ddl_core.texture import grow_by_colour
    rng = np.random.default_rng(3)
    for trial in range(6):
        # Blocky colours with noise, so rings grow some way and stop at edges, also at the border.
        blocks = rng.integers(0, 4, (6, 8, 3)) * 60 + 30
        image = np.clip(np.kron(blocks, np.ones((8, 8, 1))) + rng.integers(-3, 4, (48, 64, 3)), 0, 255).astype(np.uint8)
        mask = rng.random((48, 64)) < (0.02 if trial % 2 else 0.2)
        expected = _grow_by_colour_whole_image(mask, image, steps=5, tolerance=4.0)
        assert expected.sum() > mask.sum() + 20                   # it grew: the test has teeth
        np.testing.assert_array_equal(grow_by_colour(mask, image, steps=5, tolerance=4.0), expected)
        as_float = image.astype(np.float32) / 255.0
        np.testing.assert_array_equal(grow_by_colour(mask, as_float, steps=5, tolerance=4.0), expected)
