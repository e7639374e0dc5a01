"""Training samples with hints: SGBM on the crop as the estimator makes it, LiDAR-like, or none."""
from __future__ import annotations

import numpy as np
import pytest

from ddl_core.data.datasets import CroppedPairs, HintSampling
from ddl_core.data.synthetic import DRIVINGSTEREO_HALF, random_street_scene, render_pair
from ddl_core.errors import ConfigError
from ddl_core.geometry import StereoCamera
from ddl_core.guidance import sgbm_hints
from ddl_core.training.config import TrainConfig


class OneFrame:
    def __init__(self) -> None:
        self.camera = DRIVINGSTEREO_HALF.resized(440, 200)
        self.sample = render_pair(random_street_scene(3), self.camera, noise_std=1.0, seed=3)

    def __len__(self) -> int:
        return 1

    def read(self, index: int) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, StereoCamera]:
        return self.sample.left, self.sample.right, self.sample.depth, self.camera


@pytest.fixture(scope='module')
def frames() -> OneFrame:
    return OneFrame()


def test_sgbm_hints_are_those_of_the_crop(frames: OneFrame) -> None:
    dataset = CroppedPairs(frames, crop=(128, 256), augmentation='none',
                           hints=HintSampling(sgbm=1.0, sgbm_full_resolution=1.0))
    item = dataset[0]
    assert item['hint_depth'].shape == (1, 128, 256) and item['hint_confidence'].shape == (1, 128, 256)
    left = (item['left'].permute(1, 2, 0).numpy() * 255 + 0.5).astype(np.uint8)
    right = (item['right'].permute(1, 2, 0).numpy() * 255 + 0.5).astype(np.uint8)
    crop_camera = StereoCamera(**{**frames.camera.__dict__, 'width': 256, 'height': 128})
    expected = sgbm_hints(left, right, crop_camera, min_depth=1.0, max_depth=80.0, scale=1.0, max_disparities=256)
    np.testing.assert_array_equal(np.isfinite(item['hint_depth'][0].numpy()), expected.valid)
    assert expected.density > 0.3


def test_lidar_and_no_hints(frames: OneFrame) -> None:
    lidar = CroppedPairs(frames, crop=(128, 256), augmentation='none', hints=HintSampling(lidar=1.0))[0]
    valid = np.isfinite(lidar['hint_depth'][0].numpy())
    assert 0.003 < valid.mean() < 0.12
    truth = lidar['depth'].numpy()[valid]
    assert np.median(np.abs(lidar['hint_depth'][0].numpy()[valid] - truth)) < 0.06
    none = CroppedPairs(frames, crop=(128, 256), hints=HintSampling(sgbm=0.0, lidar=0.0))[0]
    assert 'hint_depth' not in none


def test_hint_sampling_is_validated() -> None:
    with pytest.raises(ConfigError, match='sgbm \\+ lidar'):
        HintSampling(sgbm=0.8, lidar=0.3)
    with pytest.raises(ConfigError, match='lidar_density'):
        HintSampling(lidar=0.5, lidar_density=(0.2, 0.1))
    with pytest.raises(ConfigError, match='model.guidance'):
        TrainConfig.from_dict({'model': {'preset': 'fast'}, 'hints': {'sgbm': 0.5}})
    config = TrainConfig.from_dict({'model': {'preset': 'fast', 'guidance': 'hints'}, 'hints': {'sgbm': 0.5}})
    assert TrainConfig.from_dict(config.to_dict()) == config
