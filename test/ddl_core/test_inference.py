from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from ddl_core.checkpoint import save_checkpoint
from ddl_core.config import preset
from ddl_core.data.synthetic import DRIVINGSTEREO_HALF, render_random_pair
from ddl_core.geometry import StereoCamera
from ddl_core.inference import DepthEstimator, PostProcessing, no_estimate_mask
from ddl_core.model import DDLNet

TINY = preset('fast').replace(num_planes=8)
CAMERA = DRIVINGSTEREO_HALF.resized(150, 67)   # odd sizes: padding and cropping are exercised


@pytest.fixture(scope='module')
def sample():
    return render_random_pair(2, CAMERA)


@pytest.fixture(scope='module')
def model() -> DDLNet:
    torch.manual_seed(0)
    return DDLNet(TINY)


def test_predict_shapes_types_and_range(model: DDLNet, sample) -> None:
    result = DepthEstimator(model).predict(sample.left, sample.right, CAMERA)
    for name in ('depth', 'scale_uncertainty', 'confidence', 'coarse_depth'):
        value = getattr(result, name)
        assert value.shape == (67, 150) and value.dtype == np.float32, name
    finite = np.isfinite(result.depth)
    assert finite.any()
    assert (result.depth[finite] > TINY.min_depth).all() and (result.depth[finite] < TINY.max_depth).all()
    assert result.camera == CAMERA


def test_no_estimate_mask_on_hand_made_depths() -> None:
    # fB = 100 px*m and a cx offset of 2 px: depth Z matches at x - (100 / Z + 2) in the right image.
    camera = StereoCamera(fx=100, fy=100, cx_left=5, cx_right=3, cy=1, baseline=1.0, width=6, height=2)
    depth = np.array([[50.0, 50.0, 50.0, 50.0, 50.0, 99.9999],
                      [np.nan, 50.0, 50.0, 50.0, 50.0, 1.0]], np.float32)
    scale = np.full((2, 6), 0.1, np.float32)
    mask = no_estimate_mask(depth, scale, camera, min_depth=1.0, max_depth=100.0)
    # 50 m matches at x - 4: columns 0-3 leave the right image; 99.9999 m and 1 m are saturated at
    # the ends of the range; NaN is no estimate.
    np.testing.assert_array_equal(mask, [[True, True, True, True, False, True],
                                         [True, True, True, True, False, True]])
    wide = StereoCamera(fx=100, fy=100, cx_left=5, cx_right=3, cy=1, baseline=1.0, width=20, height=2)
    depth_wide = np.full((2, 20), 10.0, np.float32)
    scale_wide = np.full((2, 20), 0.1, np.float32)
    scale_wide[1, 15] = 9.0
    textureless = np.zeros((2, 20), bool)
    textureless[0, 18] = True
    mask = no_estimate_mask(depth_wide, scale_wide, wide, min_depth=1.0, max_depth=100.0,
                            max_scale_uncertainty=1.0, unknown=textureless)
    expected = np.zeros((2, 20), bool)
    expected[:, :12] = True            # x - 12 < 0
    expected[1, 15] = True             # SU 9 m > 1 m
    expected[0, 18] = True             # no texture
    np.testing.assert_array_equal(mask, expected)


def test_post_processing_gives_occlusion_strips_the_background_hint() -> None:
    from ddl_core.guidance import depth_hints
    from ddl_core.postprocess import PostProcessing
    # fB = 100 px*m; background at 10 m left of a 5 m object: the 4 px strip between them has no
    # hint (the right camera cannot see it) and the network guessed 7 m there.
    camera = StereoCamera(fx=100, fy=100, cx_left=20, cx_right=20, cy=1, baseline=1.0, width=40, height=2)
    hint_row = np.r_[np.full(26, 10.0), np.full(4, np.nan), np.full(10, 5.0)]
    hints = depth_hints(np.tile(hint_row, (2, 1)), sigma=0.05)
    network = np.full((2, 40), 7.0, np.float32)
    scale = np.full((2, 40), 0.5, np.float32)
    images = np.zeros((2, 40, 3), np.float32)
    strip = np.zeros((2, 40), bool)
    strip[:, 26:30] = True
    for post, expected in ((PostProcessing(guidance='topic', min_texture=0.0, texture_noise_ratio=0.0), 10.0),
                           (PostProcessing(guidance='topic', min_texture=0.0, texture_noise_ratio=0.0,
                                           occlusion_fill=False), 7.0)):
        done = post.apply(network, scale, images, images, camera, min_depth=1.0, max_depth=80.0,
                          hints=hints, trust=np.ones((2, 40), np.float32))
        np.testing.assert_array_equal(done.depth[strip], expected)
        np.testing.assert_array_equal(done.depth[~strip & np.isfinite(done.depth)],
                                      hints.depth[~strip & np.isfinite(done.depth)])
        assert done.hinted is not None and not done.hinted[strip].any()
        assert np.all(done.scale_uncertainty[strip] >= (3.0 if expected == 10.0 else 0.5))
    assert not PostProcessing.bare().occlusion_fill
    # The uncertainty threshold holds for the strip's new values too (SU >= the 3 m change).
    strict = PostProcessing(guidance='topic', min_texture=0.0, texture_noise_ratio=0.0, max_scale_uncertainty=1.0)
    done = strict.apply(network, scale, images, images, camera, min_depth=1.0, max_depth=80.0,
                        hints=hints, trust=np.ones((2, 40), np.float32))
    assert np.isnan(done.depth[strip]).all()


def test_result_carries_the_range_and_planes_that_made_it(model: DDLNet, sample) -> None:
    estimator = DepthEstimator(model, min_depth=2.0, max_depth=30.0, num_planes=6)
    result = estimator.predict(sample.left, sample.right, CAMERA)
    assert (result.min_depth, result.max_depth, result.num_planes) == (2.0, 30.0, 6)
    finite = np.isfinite(result.depth)
    assert finite.any() and (result.depth[finite] > 2.0).all() and (result.depth[finite] < 30.0).all()


def test_mono_input_equals_grey_rgb(model: DDLNet, sample) -> None:
    estimator = DepthEstimator(model)
    grey_left = sample.left.mean(-1).astype(np.uint8)
    grey_right = sample.right.mean(-1).astype(np.uint8)
    mono = estimator.predict(grey_left, grey_right, CAMERA)
    rgb = estimator.predict(np.repeat(grey_left[..., None], 3, 2), np.repeat(grey_right[..., None], 3, 2), CAMERA)
    np.testing.assert_array_equal(mono.depth, rgb.depth)


def test_input_scaling_scales_the_camera(model: DDLNet, sample) -> None:
    net_res = DepthEstimator(model, input_scale=0.5, output_resolution='network')
    result = net_res.predict(sample.left, sample.right, CAMERA)
    assert result.depth.shape == (34, 75)
    assert result.camera == CAMERA.resized(75, 34)
    assert result.camera.focal_baseline == pytest.approx(CAMERA.focal_baseline * 75 / 150)
    net_res.settings = net_res.with_changes(output_resolution='input')   # same estimator: same kernels
    full = net_res.predict(sample.left, sample.right, CAMERA)
    assert full.depth.shape == (67, 150) and full.camera == CAMERA
    # Nearest-neighbour upsampling: each output depth is the network's depth of its nearest cell.
    nearest = cv2.resize(result.depth, (150, 67), interpolation=cv2.INTER_NEAREST)
    both = np.isfinite(nearest) & np.isfinite(full.depth)
    assert both.sum() > 0.75 * np.isfinite(nearest).sum()      # (the texture test now judges at full size)
    np.testing.assert_array_equal(full.depth[both], nearest[both])


def test_sgbm_and_topic_hints_together(sample) -> None:
    from ddl_core.guidance import depth_hints
    torch.manual_seed(0)
    guided = DDLNet(TINY.replace(guidance='hints')).eval()
    truth = np.where(np.isfinite(sample.depth), sample.depth, np.nan)
    sparse = depth_hints(np.where(np.arange(truth.shape[0])[:, None] % 8 == 0, truth, np.nan))   # scan lines
    # The merge itself (the completion, which then fuses the two, has its own tests: test_completion.py).
    both = DepthEstimator(guided, guidance='sgbm+topic', min_texture=0.0, hint_completion=False)
    own = both.make_hints(sample.left, sample.right, CAMERA)
    result = both.predict(sample.left, sample.right, CAMERA, hints=sparse)
    assert result.hint_density > max(own.density, sparse.density)
    # A fresh trust head keeps every hint: the given ones where they exist, SGBM's elsewhere.
    assert result.hinted is not None
    given = result.hinted & sparse.valid
    np.testing.assert_array_equal(result.depth[given], sparse.depth[given])
    from_sgbm = result.hinted & ~sparse.valid
    assert from_sgbm.any()
    np.testing.assert_array_equal(result.depth[from_sgbm], own.depth[from_sgbm])
    # Without given hints it is guidance sgbm.
    alone = both.predict(sample.left, sample.right, CAMERA)
    assert alone.hint_density == pytest.approx(own.density)


def test_the_estimators_hints_are_sgbm_hints_with_its_settings(model: DDLNet, sample) -> None:
    from ddl_core.guidance import sgbm_hints
    settings = dict(min_depth=model.config.min_depth, max_depth=model.config.max_depth)
    for phases in (1, 2):
        made = DepthEstimator(model, hint_phases=phases).make_hints(sample.left, sample.right, CAMERA)
        direct = sgbm_hints(sample.left, sample.right, CAMERA, phases=phases, **settings)
        np.testing.assert_array_equal(made.depth, direct.depth)
    plain = sgbm_hints(sample.left, sample.right, CAMERA, phases=1, **settings)
    both = made.valid & plain.valid
    assert both.mean() > 0.3 and not np.array_equal(made.depth[both], plain.depth[both])   # phases do something


def test_a_smaller_network_input_keeps_full_size_hints_exact(sample) -> None:
    from ddl_core.guidance import depth_hints
    torch.manual_seed(0)
    guided = DDLNet(TINY.replace(guidance='hints')).eval()
    truth = depth_hints(np.where(np.isfinite(sample.depth), sample.depth, np.nan))
    result = DepthEstimator(guided, guidance='topic', input_scale=0.5, min_texture=0.0).predict(
        sample.left, sample.right, CAMERA, hints=truth)
    assert result.depth.shape == (67, 150) and result.hinted is not None
    # Fused at the input's resolution: every hinted pixel has its own hint, not a neighbour's.
    assert result.hinted.sum() > 0.9 * (truth.valid & np.isfinite(result.depth)).sum()
    np.testing.assert_array_equal(result.depth[result.hinted], truth.depth[result.hinted])


def test_runtime_range_and_uncertainty_threshold(model: DDLNet, sample) -> None:
    result = DepthEstimator(model, min_depth=5.0, max_depth=30.0, num_planes=12).predict(
        sample.left, sample.right, CAMERA)
    finite = result.depth[np.isfinite(result.depth)]
    assert finite.min() > 5.0 and finite.max() < 30.0
    threshold = float(np.median(result.scale_uncertainty))
    masked = DepthEstimator(model, min_depth=5.0, max_depth=30.0, num_planes=12,
                            max_scale_uncertainty=threshold).predict(sample.left, sample.right, CAMERA)
    assert np.isnan(masked.depth[result.scale_uncertainty > threshold]).all()


def test_bad_inputs_are_rejected(model: DDLNet, sample) -> None:
    estimator = DepthEstimator(model)
    with pytest.raises(ValueError, match='differ in size'):
        estimator.predict(sample.left, sample.right[:-1], CAMERA)
    with pytest.raises(ValueError, match='does not match the camera'):
        estimator.predict(sample.left[:-1], sample.right[:-1], CAMERA)
    with pytest.raises(ValueError, match='min_depth'):
        DepthEstimator(model, min_depth=10.0, max_depth=5.0)


def test_depth_modes_set_their_options_and_explicit_ones_win(model: DDLNet, tmp_path: Path) -> None:
    from ddl_core.depth_modes import DEPTH_MODES
    path = save_checkpoint(tmp_path / 'tiny.pt', model)
    for mode, values in DEPTH_MODES.items():
        estimator = DepthEstimator.from_checkpoint(path, depth_mode=mode)
        assert (estimator.input_scale, estimator.post.hint_phases, estimator.post.hint_full_size_disparities) == \
            (values['input_scale'], values['hint_phases'], values['hint_full_size_disparities'])
    loaded = DepthEstimator.from_checkpoint(path)                        # the node's default: balanced
    assert loaded.input_scale == DEPTH_MODES['balanced']['input_scale']
    assert loaded.network_camera(CAMERA).width < CAMERA.width            # the network sees the smaller images
    explicit = DepthEstimator.from_checkpoint(path, depth_mode='fast', input_scale=1.0, hint_phases=3)
    assert (explicit.input_scale, explicit.post.hint_phases) == (1.0, 3)
    assert explicit.post.hint_full_size_disparities == DEPTH_MODES['fast']['hint_full_size_disparities']
    assert DepthEstimator(model).input_scale == 1.0 and DepthEstimator(model).post == PostProcessing()   # no mode
    kept = DepthEstimator.from_checkpoint(path, post=PostProcessing(hint_phases=3, hint_full_size_disparities=32))
    assert (kept.post.hint_phases, kept.post.hint_full_size_disparities) == (3, 32)      # an explicit post wins
    assert kept.input_scale == DEPTH_MODES['balanced']['input_scale']
    with pytest.raises(ValueError, match='depth_mode'):
        DepthEstimator(model, depth_mode='turbo')
    # input_scale is a setting like the others: swapped whole between frames.
    estimator = DepthEstimator(model)
    estimator.settings = estimator.with_changes(input_scale=0.5)
    assert estimator.network_camera(CAMERA).width == DepthEstimator(model, input_scale=0.5).network_camera(CAMERA).width


def test_from_checkpoint(model: DDLNet, sample, tmp_path: Path) -> None:
    path = save_checkpoint(tmp_path / 'tiny.pt', model)
    loaded = DepthEstimator.from_checkpoint(path, num_threads=torch.get_num_threads(), depth_mode=None)
    direct = DepthEstimator(model).predict(sample.left, sample.right, CAMERA)
    again = loaded.predict(sample.left, sample.right, CAMERA)
    # Separate instances may pick different (equal) conv kernels: equal to float tolerance.
    np.testing.assert_allclose(again.coarse_depth, direct.coarse_depth, rtol=1e-4)
    np.testing.assert_allclose(again.scale_uncertainty, direct.scale_uncertainty, rtol=1e-4, atol=1e-5)


def test_fill_holes_gives_a_dense_map_and_flags_the_filled_pixels(model: DDLNet, sample) -> None:
    sparse = DepthEstimator(model).predict(sample.left, sample.right, CAMERA)
    dense = DepthEstimator(model, fill_holes=True).predict(sample.left, sample.right, CAMERA)
    holes = ~np.isfinite(sparse.depth)
    assert holes.any() and sparse.filled is None
    assert np.isfinite(dense.depth).all()
    np.testing.assert_array_equal(dense.filled, holes)
    np.testing.assert_array_equal(dense.depth[~holes], sparse.depth[~holes])
    assert np.isinf(dense.scale_uncertainty[holes]).all()
    assert np.isfinite(dense.scale_uncertainty[~holes]).all()


def test_guidance_makes_hints_and_keeps_those_the_network_agrees_with(sample) -> None:
    from ddl_core.guidance import depth_hints
    torch.manual_seed(0)
    guided = DDLNet(TINY.replace(guidance='hints')).eval()
    estimator = DepthEstimator(guided, guidance='sgbm', hint_scale=1.0)    # a fresh trust head keeps hints
    result = estimator.predict(sample.left, sample.right, CAMERA)
    hints = estimator.make_hints(sample.left, sample.right, CAMERA)
    assert result.hint_density == pytest.approx(hints.density) and result.hint_density > 0.1
    assert result.hinted is not None and result.hinted.any()
    np.testing.assert_array_equal(result.depth[result.hinted], hints.depth[result.hinted])
    np.testing.assert_array_equal(result.scale_uncertainty[result.hinted], hints.sigma[result.hinted])
    # Given hints win over the estimator's own; 0 px agreement never keeps one.
    truth = depth_hints(np.where(np.isfinite(sample.depth), sample.depth, np.nan))
    given = DepthEstimator(guided, guidance='sgbm', hint_agreement=50.0).predict(
        sample.left, sample.right, CAMERA, hints=truth)
    assert given.hint_density == pytest.approx(truth.density)
    unguided = DDLNet(TINY).eval()
    never = DepthEstimator(unguided, guidance='topic', hint_agreement=0.0).predict(
        sample.left, sample.right, CAMERA, hints=truth)
    assert never.hinted is None


def test_predict_takes_a_depth_array_as_hints(sample) -> None:
    from ddl_core.guidance import depth_hints
    torch.manual_seed(0)
    guided = DDLNet(TINY.replace(guidance='hints')).eval()
    estimator = DepthEstimator(guided, guidance='topic', min_texture=0.0)
    truth = np.where(np.isfinite(sample.depth), sample.depth, np.nan).astype(np.float32)
    sparse = np.where(np.arange(truth.shape[0])[:, None] % 4 == 0, truth, np.nan)
    from_array = estimator.predict(sample.left, sample.right, CAMERA, hints=sparse)
    from_hints = estimator.predict(sample.left, sample.right, CAMERA, hints=depth_hints(sparse))
    assert from_array.hint_density == pytest.approx(from_hints.hint_density) and from_array.hint_density > 0.1
    np.testing.assert_array_equal(from_array.depth, from_hints.depth)
    with pytest.raises(TypeError, match='depth_hints'):
        estimator.predict(sample.left, sample.right, CAMERA, hints='lidar.png')  # type: ignore[arg-type]
    # Issue 40: a list that is no (H, W) image was a ValueError, though the docs promise a TypeError.
    with pytest.raises(TypeError, match=r'depth_hints.*shape \(3,\)'):
        estimator.predict(sample.left, sample.right, CAMERA, hints=[1, 2, 3])


def test_guidance_options_and_hint_sizes_are_checked(model: DDLNet, sample) -> None:
    from ddl_core.guidance import depth_hints
    with pytest.raises(ValueError, match='guidance'):
        DepthEstimator(model, guidance='lidar')
    with pytest.raises(ValueError, match='hint_scale'):
        DepthEstimator(model, hint_scale=1.5)
    for phases in (0, 5, 1.5, True):
        with pytest.raises(ValueError, match='hint_phases'):
            DepthEstimator(model, hint_phases=phases)
    assert DepthEstimator(model).post.occlusion_fill and not DepthEstimator(model, occlusion_fill=False).post.occlusion_fill
    with pytest.raises(ValueError, match='hints are 10x10'):
        DepthEstimator(model).predict(sample.left, sample.right, CAMERA, hints=depth_hints(np.ones((10, 10))))


def test_a_settings_swap_during_a_frame_never_mixes_old_and_new(model: DDLNet, sample) -> None:
    """The node changes settings from another thread; a frame in flight keeps the ones it started with."""
    import threading
    entered, release = threading.Event(), threading.Event()
    seen: list[torch.Tensor] = []

    class SlowNetwork:
        config = model.config

        def __call__(self, left, right, fb, cx, planes, *hints):  # type: ignore[no-untyped-def]
            seen.append(planes.clone())
            entered.set()
            release.wait(10)
            return model.eval()(left, right, fb, cx, planes, *hints)

    estimator = DepthEstimator(SlowNetwork())  # type: ignore[arg-type]
    results = []
    worker = threading.Thread(target=lambda: results.append(estimator.predict(sample.left, sample.right, CAMERA)))
    worker.start()
    assert entered.wait(10)
    estimator.settings = estimator.with_changes(min_depth=5.0, max_depth=30.0, num_planes=6, fill_holes=True)
    release.set()
    worker.join(10)
    result, planes = results[0], seen[0]
    assert (result.min_depth, result.max_depth, result.num_planes) == (planes[0, 0].item(), planes[0, -1].item(),
                                                                      planes.shape[1]) == (1.0, 80.0, 8)
    assert result.filled is None                        # the old post-processing too
    assert estimator.predict(sample.left, sample.right, CAMERA).min_depth == 5.0   # the next frame: the new


def test_with_no_options_the_estimator_is_the_node_and_bare_is_explicit(model: DDLNet) -> None:
    from ddl_core.postprocess import PostProcessing
    assert DepthEstimator(model).post == PostProcessing()
    assert DepthEstimator(model).post.min_texture == 0.15
    bare = DepthEstimator(model, post=PostProcessing.bare())
    assert bare.post.min_texture == 0 and bare.post.texture_noise_ratio == 0
    assert DepthEstimator(model, min_texture=None).post.min_texture == 0       # None: off, as before
    with pytest.raises(ValueError, match='min_texture'):
        PostProcessing(min_texture=-1.0)


def test_sgbm_values_are_measurements_and_the_classical_check_keeps_the_network_honest() -> None:
    from ddl_core.guidance import Hints
    from ddl_core.postprocess import PostProcessing, check_against_classical
    # fB = 100 px m: 1 px of disparity at 10 m is 1 m of depth.
    camera = StereoCamera(fx=100, fy=100, cx_left=20, cx_right=20, cy=1, baseline=1.0, width=40, height=2)
    network = np.full((2, 40), 10.0, np.float32)
    scale = np.full((2, 40), 0.5, np.float32)
    classical = np.full((2, 40), np.nan, np.float32)
    classical[:, 30] = 10.9                  # within SU + 1 px: the network's depth stays
    classical[:, 31] = 12.0                  # 2 m away, SU 0.5 m + 1 px (1.44 m): SGBM's answer
    depth, su, replaced = check_against_classical(network, scale, classical, camera, published=None, tolerance=1.0)
    assert depth[0, 30] == 10.0 and depth[0, 31] == 12.0 and replaced.sum() == 2
    assert su[0, 31] == pytest.approx(12.0 ** 2 / 100 * 1.0)
    assert not check_against_classical(network, scale, classical, camera, published=None, tolerance=5.0)[2].any()
    # A kept hint clamped to the range's far end is published there (the network's own depth at an
    # end is "saturated": no estimate); the classical check replaces the network's far guess.
    hint_depth = np.full((2, 40), np.nan, np.float32)
    hint_depth[:, 25] = 80.0
    hints = Hints(depth=hint_depth, confidence=np.where(np.isfinite(hint_depth), 1.0, 0.0).astype(np.float32),
                  sigma=np.where(np.isfinite(hint_depth), 0.5, np.inf).astype(np.float32), classical=classical)
    network[:, 35] = 80.0                    # the network saturated at the far end
    images = np.zeros((2, 40, 3), np.float32)
    post = PostProcessing(guidance='topic', min_texture=0.0, texture_noise_ratio=0.0, occlusion_fill=False)
    done = post.apply(network, scale, images, images, camera, min_depth=1.0, max_depth=80.0, hints=hints,
                      trust=np.ones((2, 40), np.float32))
    assert (done.depth[:, 25] == 80.0).all() and np.isnan(done.depth[:, 35]).all()
    assert (done.depth[:, 31] == 12.0).all() and done.classical is not None and done.classical[:, 31].all()
    off = post.replace(classical_check=False).apply(network, scale, images, images, camera, min_depth=1.0,
                                                    max_depth=80.0, hints=hints, trust=np.ones((2, 40), np.float32))
    assert (off.depth[:, 31] == 10.0).all() and off.classical is None


def test_the_networks_depth_that_sgbm_confirms_is_kept_left_of_the_right_image() -> None:
    from ddl_core.guidance import Hints
    from ddl_core.postprocess import PostProcessing
    # fB = 100 px m: 10 m is 10 px of disparity, so columns 0-9 match left of the right image.
    camera = StereoCamera(fx=100, fy=100, cx_left=20, cx_right=20, cy=1, baseline=1.0, width=40, height=2)
    network = np.full((2, 40), 10.0, np.float32)
    scale = np.full((2, 40), 0.5, np.float32)
    classical = np.full((2, 40), 10.2, np.float32)       # SGBM (padded) agrees with the network ...
    classical[:, 4] = 20.0                              # ... but here: its answer alone, left of the right image
    none = np.full((2, 40), np.nan, np.float32)
    hints = Hints(depth=none, confidence=np.zeros_like(none), sigma=np.full_like(none, np.inf), classical=classical)
    post = PostProcessing(guidance='topic', min_texture=0.0, texture_noise_ratio=0.0, occlusion_fill=False)
    done = post.apply(network, scale, np.zeros((2, 40, 3), np.float32), np.zeros((2, 40, 3), np.float32), camera,
                      min_depth=1.0, max_depth=80.0, hints=hints, trust=np.zeros((2, 40), np.float32))
    assert (done.depth[:, :4] == 10.0).all() and (done.depth[:, 5:] == 10.0).all()
    assert np.isnan(done.depth[:, 4]).all()
    alone = post.replace(classical_check=False).apply(network, scale, np.zeros((2, 40, 3), np.float32),
                                                      np.zeros((2, 40, 3), np.float32), camera, min_depth=1.0,
                                                      max_depth=80.0, hints=hints, trust=np.zeros((2, 40), np.float32))
    assert np.isnan(alone.depth[:, :10]).all() and (alone.depth[:, 10:] == 10.0).all()


def test_the_depth_modes_trade_accuracy_in_order_on_the_shipped_weights() -> None:
    """README's depth modes: accurate <= balanced <= fast in error, on three consecutive 881x400
    rendered pairs (measured mean MAE: fast 1.08, balanced 0.82, accurate 0.76 m; density 0.93-0.95
    in each)."""
    from ddl_core.checkpoint import DEFAULT_CHECKPOINT
    from ddl_core.metrics import depth_metrics
    samples = [render_random_pair(seed, DRIVINGSTEREO_HALF) for seed in (7, 8, 9)]
    errors = {}
    for mode in ('fast', 'balanced', 'accurate'):
        estimator = DepthEstimator.from_checkpoint(DEFAULT_CHECKPOINT, depth_mode=mode, num_threads=1,
                                                   min_depth=1.0, max_depth=80.0)
        scores = [depth_metrics(estimator.predict(s.left, s.right, s.camera).depth, s.depth,
                                focal_baseline=s.camera.focal_baseline) for s in samples]
        assert min(score.density for score in scores) > 0.9, mode
        errors[mode] = float(np.mean([score.mae for score in scores]))
    assert errors['accurate'] < errors['balanced'] < errors['fast']
    assert errors['fast'] < 1.3 and errors['balanced'] < 1.0 and errors['accurate'] < 0.9
