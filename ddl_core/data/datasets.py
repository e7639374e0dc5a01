"""Training samples: random crops of rectified pairs with their own camera, plus photometric jitter."""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Protocol

import cv2
import numpy as np
import torch
from torch.utils.data import Dataset

from ddl_core.data.cache import load_cached, load_cached_range
from ddl_core.errors import ConfigError
from ddl_core.geometry import StereoCamera
from ddl_core.guidance import Hints, lidar_like_hints, sgbm_hints

__all__ = ['AUGMENTATIONS', 'CachedFrames', 'CroppedPairs', 'HintSampling', 'StereoFrames', 'network_batch',
           'per_view_photometric', 'sample_hints', 'to_sample']

#: ``basic``: brightness/contrast shared, small per-view gain (the first recipe). ``strong``: per-view
#: colour, gamma, brightness, contrast, blur, sensor noise and JPEG (plus grey pairs now and then),
#: so the features cannot key on one renderer's or one camera's colours.
AUGMENTATIONS = ('none', 'basic', 'strong')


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

    def depth_range_of(self, index: int) -> tuple[float, float] | None:
        return load_cached_range(self.paths[index])


@dataclass(frozen=True)
class HintSampling:
    """Which hints a guided network trains with, per sample (the rest of the time: none, so the
    same weights run without hints). SGBM hints are made on the augmented crop exactly as the
    estimator makes them, so the network sees SGBM's real failures (occlusion edges, repetitive
    texture, the left border, confident sky)."""

    sgbm: float = 0.0                           # probability of SGBM hints
    lidar: float = 0.0                          # probability of LiDAR-like hints from the ground truth
    sgbm_full_resolution: float = 0.3           # share of SGBM hints matched at full size (else half)
    lidar_density: tuple[float, float] = (0.01, 0.10)
    lidar_noise: tuple[float, float] = (0.02, 0.05)   # metres, 1 sigma

    def __post_init__(self) -> None:
        for name in ('lidar_density', 'lidar_noise'):
            object.__setattr__(self, name, tuple(getattr(self, name)))
        if min(self.sgbm, self.lidar) < 0 or self.sgbm + self.lidar > 1 or not 0 <= self.sgbm_full_resolution <= 1:
            raise ConfigError('hints: sgbm, lidar >= 0 with sgbm + lidar <= 1, and sgbm_full_resolution in [0, 1]')
        low, high = self.lidar_density
        if not 0 < low <= high <= 1 or min(self.lidar_noise) < 0:
            raise ConfigError('hints: lidar_density within (0, 1], ascending, and lidar_noise >= 0')

    @property
    def active(self) -> bool:
        return self.sgbm + self.lidar > 0


def sample_hints(left: np.ndarray, right: np.ndarray, depth: np.ndarray, camera: StereoCamera,
                 depth_range: tuple[float, float], sampling: HintSampling, rng: np.random.Generator) -> Hints | None:
    """One training sample's hints (or None, no hints), drawn as ``sampling`` says. ``camera`` may
    be the uncropped frame's (a crop keeps fx, B and the cx offset)."""
    camera = replace(camera, width=depth.shape[1], height=depth.shape[0])
    draw = rng.random()
    if draw < sampling.sgbm:
        scale = 1.0 if rng.random() < sampling.sgbm_full_resolution else 0.5
        # Capped: a random object scene's near end can need thousands of disparities.
        return sgbm_hints(left, right, camera, min_depth=depth_range[0], max_depth=depth_range[1], scale=scale,
                          max_disparities=256)
    if draw < sampling.sgbm + sampling.lidar:
        return lidar_like_hints(depth, rng, density=float(rng.uniform(*sampling.lidar_density)),
                                noise=float(rng.uniform(*sampling.lidar_noise)))
    return None


def per_view_photometric(left: np.ndarray, right: np.ndarray,
                         rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """uint8 RGB pair -> the pair as two slightly different real cameras might have taken it."""
    grey = rng.random() < 0.1
    views = []
    for image in (left, right):
        x = image.astype(np.float32) / 255.0
        if grey:
            x = np.repeat(x.mean(axis=2, keepdims=True), 3, axis=2)
        x = np.power(x, rng.uniform(0.7, 1.4)) if rng.random() < 0.5 else x
        x = x * rng.uniform(0.85, 1.15, 3).astype(np.float32)
        mean = x.mean()
        x = (x - mean) * rng.uniform(0.7, 1.3) + mean + rng.uniform(-0.1, 0.1)
        if rng.random() < 0.3:
            x = cv2.GaussianBlur(x, (0, 0), rng.uniform(0.3, 1.0))
        x = x + rng.normal(0.0, rng.uniform(0.0, 4.0 / 255.0), x.shape).astype(np.float32)
        out = np.clip(x * 255.0 + 0.5, 0, 255).astype(np.uint8)
        if rng.random() < 0.3:
            ok, encoded = cv2.imencode('.jpg', out, [cv2.IMWRITE_JPEG_QUALITY, int(rng.integers(40, 96))])
            if ok:
                out = cv2.imdecode(encoded, cv2.IMREAD_UNCHANGED)
        views.append(out)
    return views[0], views[1]


def network_batch(batch: dict[str, torch.Tensor], device: torch.device | str = 'cpu') -> dict[str, torch.Tensor]:
    """A batch on ``device`` as the network must get it for training: every tensor contiguous (NCHW).

    PyTorch 2.13's CPU backward (oneDNN) through Conv-BN-ReLU with a residual can free memory twice
    or segfault on a channels-last batch, e.g. one stacked from permuted HWC arrays; contiguous
    tensors train the same and never crash (test/ddl_core/training/test_channels_last.py).
    """
    return {key: value.to(device).contiguous() for key, value in batch.items()}


def to_sample(left: np.ndarray, right: np.ndarray, depth: np.ndarray,
              camera: StereoCamera) -> dict[str, torch.Tensor]:
    """Tensors of one pair: images (3, H, W) in [0, 1], depth (H, W) m (NaN = none), fB, cx offset."""
    def image(array: np.ndarray) -> torch.Tensor:
        if array.ndim == 2:
            array = np.repeat(array[:, :, None], 3, 2)
        # Contiguous NCHW: PyTorch 2.13's oneDNN backward can crash on channels-last batches.
        return (torch.from_numpy(np.ascontiguousarray(array)).permute(2, 0, 1).float() / 255.0).contiguous()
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
                 jitter: bool = True, seed: int = 0, augmentation: str | None = None,
                 depth_range: tuple[float, float] = (1.0, 80.0), hints: HintSampling | None = None):
        self.frames = frames
        self.hints = hints
        self.crop = crop
        self.augmentation = augmentation if augmentation is not None else ('basic' if jitter else 'none')
        if self.augmentation not in AUGMENTATIONS:
            raise ValueError(f'augmentation must be one of {AUGMENTATIONS}, got {self.augmentation!r}')
        self.depth_range = depth_range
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
        if self.augmentation == 'strong' and left.dtype == np.uint8 and left.ndim == 3:
            left, right = per_view_photometric(left, right, rng)
        sample = to_sample(left, right, depth, camera)
        ranged = getattr(self.frames, 'depth_range_of', None)
        depth_range = (ranged(index) if ranged is not None else None) or self.depth_range
        sample['depth_range'] = torch.tensor(depth_range, dtype=torch.float32)
        if self.hints is not None and self.hints.active:
            # Always both keys (a batch stacks them); no hints = NaN depth, zero confidence.
            hints = sample_hints(left, right, depth, camera, depth_range, self.hints, rng)
            shape = depth.shape
            sample['hint_depth'] = torch.from_numpy(
                hints.depth if hints is not None else np.full(shape, np.nan, np.float32)).unsqueeze(0)
            sample['hint_confidence'] = torch.from_numpy(
                hints.confidence if hints is not None else np.zeros(shape, np.float32)).unsqueeze(0)
        if self.augmentation == 'basic':
            brightness, contrast = rng.uniform(-0.1, 0.1), rng.uniform(0.8, 1.2)
            for key in ('left', 'right'):
                gain = rng.uniform(0.95, 1.05, 3).astype(np.float32)
                image = sample[key]
                mean = image.mean()
                image = (image - mean) * contrast + mean + brightness
                sample[key] = (image * torch.from_numpy(gain).view(3, 1, 1)).clamp(0.0, 1.0)
        return sample
