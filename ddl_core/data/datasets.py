"""Training samples: random crops of rectified pairs with their own camera, plus photometric jitter."""
from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Protocol

import numpy as np
import torch
from torch.utils.data import Dataset

from ddl_core.data.cache import load_cached
from ddl_core.geometry import StereoCamera

__all__ = ['CachedFrames', 'CroppedPairs', 'StereoFrames', 'to_sample']


class StereoFrames(Protocol):
    """A source of rectified pairs: ``read(i)`` -> (left RGB, right RGB, depth m or None, camera)."""

    def __len__(self) -> int: ...

    def read(self, index: int) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, StereoCamera]: ...


class CachedFrames:
    """Frames of the synthetic render cache (ddl_core.data.cache)."""

    def __init__(self, paths: Sequence[str | Path]):
        self.paths = [Path(p) for p in paths]

    def __len__(self) -> int:
        return len(self.paths)

    def read(self, index: int) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, StereoCamera]:
        return load_cached(self.paths[index])


def to_sample(left: np.ndarray, right: np.ndarray, depth: np.ndarray,
              camera: StereoCamera) -> dict[str, torch.Tensor]:
    """Tensors of one pair: images (3, H, W) in [0, 1], depth (H, W) m (NaN = none), fB, cx offset."""
    def image(array: np.ndarray) -> torch.Tensor:
        if array.ndim == 2:
            array = np.repeat(array[:, :, None], 3, 2)
        return torch.from_numpy(np.ascontiguousarray(array)).permute(2, 0, 1).float() / 255.0
    return {'left': image(left), 'right': image(right),
            'depth': torch.from_numpy(np.ascontiguousarray(depth, dtype=np.float32)),
            'focal_baseline': torch.tensor(camera.focal_baseline, dtype=torch.float32),
            'cx_offset': torch.tensor(camera.cx_offset, dtype=torch.float32)}


class CroppedPairs(Dataset[dict[str, torch.Tensor]]):
    """Training samples from any StereoFrames, randomly cropped (the paper: 256x512) and colour-jittered.

    A crop keeps fx, B and the cx offset (both principal points move by the same amount), so each
    sample carries its own f*B and offset unchanged. Jitter (brightness, contrast, per-view gain) is
    applied independently to the two views, as real cameras differ slightly.
    """

    def __init__(self, frames: StereoFrames, *, crop: tuple[int, int] | None = (256, 512),
                 jitter: bool = True, seed: int = 0):
        self.frames = frames
        self.crop = crop
        self.jitter = jitter
        self.seed = seed
        self.epoch = 0

    def __len__(self) -> int:
        return len(self.frames)

    def set_epoch(self, epoch: int) -> None:
        """Different crops and jitter each epoch, reproducibly."""
        self.epoch = epoch

    def __getitem__(self, index: int) -> dict[str, torch.Tensor]:
        left, right, depth, camera = self.frames.read(index)
        if depth is None:
            raise ValueError(f'frame {index} has no depth ground truth: it cannot be used for training')
        rng = np.random.default_rng([self.seed, self.epoch, index])
        if self.crop is not None:
            crop_h, crop_w = self.crop
            height, width = depth.shape
            if crop_h > height or crop_w > width:
                raise ValueError(f'crop {crop_w}x{crop_h} is larger than frame {index} ({width}x{height})')
            top = int(rng.integers(0, height - crop_h + 1))
            left_edge = int(rng.integers(0, width - crop_w + 1))
            window = (slice(top, top + crop_h), slice(left_edge, left_edge + crop_w))
            left, right, depth = left[window], right[window], depth[window]
        sample = to_sample(left, right, depth, camera)
        if self.jitter:
            brightness, contrast = rng.uniform(-0.1, 0.1), rng.uniform(0.8, 1.2)
            for key in ('left', 'right'):
                gain = rng.uniform(0.95, 1.05, 3).astype(np.float32)
                image = sample[key]
                mean = image.mean()
                image = (image - mean) * contrast + mean + brightness
                sample[key] = (image * torch.from_numpy(gain).view(3, 1, 1)).clamp(0.0, 1.0)
        return sample
