"""The photometric consistency check on hand-made cases and a rendered pair."""
from __future__ import annotations

import numpy as np

from ddl_core.consistency import photometric_error
from ddl_core.data.synthetic import DRIVINGSTEREO_HALF, render_random_pair
from ddl_core.geometry import StereoCamera


def test_right_depth_is_consistent_a_wrong_one_and_out_of_view_are_not() -> None:
    rng = np.random.default_rng(0)
    camera = StereoCamera(fx=100, fy=100, cx_left=20, cx_right=20, cy=5, baseline=0.1, width=40, height=10)
    right = rng.integers(0, 256, (10, 40), dtype=np.uint8)
    left = np.zeros_like(right)
    left[:, 5:] = right[:, :-5]                       # every pixel 5 px to the right: d = 5, Z = 10 / 5 = 2 m
    error = photometric_error(left, right, np.full((10, 40), 2.0, np.float32), camera, window=3)
    assert np.isinf(error[:, :5]).all()               # x - 5 < 0: out of the right image
    assert np.abs(error[:, 6:]).max() < 1e-3
    wrong = photometric_error(left, right, np.full((10, 40), 1.0, np.float32), camera, window=3)   # d = 10
    assert np.median(wrong[:, 12:]) > 40
    nan_depth = np.full((10, 40), np.nan, np.float32)
    assert np.isinf(photometric_error(left, right, nan_depth, camera)).all()


def test_ground_truth_depth_of_a_rendered_pair_is_mostly_consistent() -> None:
    camera = DRIVINGSTEREO_HALF.resized(440, 200)
    sample = render_random_pair(3, camera)
    error = photometric_error(sample.left, sample.right, sample.depth, camera)
    finite = np.isfinite(error)
    assert finite.mean() > 0.8 and np.median(error[finite]) < 3.0
    shifted = photometric_error(sample.left, sample.right, sample.depth * 1.5, camera)
    assert np.median(shifted[np.isfinite(shifted)]) > 2 * np.median(error[finite])


def test_estimator_drops_photometrically_inconsistent_depth() -> None:
    import torch

    from ddl_core.config import preset
    from ddl_core.inference import DepthEstimator
    from ddl_core.model import DDLNet
    camera = DRIVINGSTEREO_HALF.resized(220, 100)
    sample = render_random_pair(3, camera)
    torch.manual_seed(0)
    model = DDLNet(preset('fast').replace(num_planes=8))          # untrained: many wrong matches
    from ddl_core.postprocess import PostProcessing
    bare = PostProcessing.bare()
    plain = DepthEstimator(model, post=bare).predict(sample.left, sample.right, camera)
    checked = DepthEstimator(model, post=bare, max_photometric_error=15.0).predict(sample.left, sample.right, camera)
    error = photometric_error(sample.left.astype(np.float32) / 255, sample.right.astype(np.float32) / 255,
                              plain.depth, camera)
    bad = np.isfinite(plain.depth) & (error > 15.0)
    assert bad.mean() > 0.05
    assert np.isnan(checked.depth[bad]).all() and np.isinf(checked.scale_uncertainty[bad]).all()
    kept = np.isfinite(plain.depth) & (error <= 15.0)
    np.testing.assert_array_equal(checked.depth[kept], plain.depth[kept])
