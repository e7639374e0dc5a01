"""One adaptation step on one unlabeled rectified pair; shared by ``ddl-adapt`` and the node."""
from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt
import torch

from ddl_core.adaptation.losses import edge_aware_smoothness, photometric_loss, proxy_label_loss
from ddl_core.adaptation.proxy import sgbm_proxy
from ddl_core.errors import ConfigError
from ddl_core.geometry import StereoCamera
from ddl_core.guidance import Hints, sgbm_hints
from ddl_core.model import DDLNet
from ddl_core.model.planes import make_depth_planes

__all__ = ['HINT_DROPOUT_TILE', 'AdaptConfig', 'Adapter', 'StepLosses']

#: px: the side of the squares in which a step withholds a guided network's hints.
HINT_DROPOUT_TILE = 32


@dataclass(frozen=True)
class AdaptConfig:
    """Weights of the losses (0 switches one off), optimiser and crop."""

    proxy_weight: float = 1.0          # SGBM's confident pixels, L1 in depth on both stages
    photometric_weight: float = 0.0    # SSIM + L1 of the right image warped by the depth
    smoothness_weight: float = 0.0     # edge-aware smoothness of inverse depth
    lr: float = 2e-4                   # Adam
    crop: tuple[int, int] = (256, 512)  # (height, width); whole image when smaller
    min_depth: float = 1.0             # the cost volume's range during adaptation (the user's)
    max_depth: float = 80.0
    num_planes: int = 0                # 0: the checkpoint's
    divergence_factor: float = 5.0     # a step whose loss exceeds this x the running mean is rolled back
    #: A guided network's hints withheld on this share of each crop (in HINT_DROPOUT_TILE squares):
    #: the proxy labels there teach it to match where it has no hint, instead of only to copy its
    #: hints, which are SGBM's like the labels (``ddl_core.adaptation.holdout``).
    hint_dropout: float = 0.5
    #: L1 (as the proxy term's) to the starting network's own depth where the proxy has no label:
    #: there nothing tells adaptation what is right, so the depth should stay as it was. Without
    #: it, the pixels no SGBM answer reaches (a border whose matches lie outside the right image,
    #: plain walls) drifted as the rest adapted: a crop of Motorcycle, 0.112 -> 0.123 m dense error
    #: of the node's default output in 3 steps.
    anchor_weight: float = 1.0

    def __post_init__(self) -> None:
        object.__setattr__(self, 'crop', tuple(self.crop))
        weights = (self.proxy_weight, self.photometric_weight, self.smoothness_weight)
        if min(weights) < 0 or sum(weights) == 0:
            raise ConfigError('adaptation loss weights must be >= 0 and not all 0')
        if self.anchor_weight < 0:
            raise ConfigError(f'anchor_weight must be >= 0, got {self.anchor_weight}')
        if not self.lr > 0:
            raise ConfigError(f'lr must be > 0, got {self.lr}')
        if len(self.crop) != 2 or min(self.crop) <= 0:
            raise ConfigError(f'crop must be [height, width] > 0, got {self.crop}')
        if not 0 < self.min_depth < self.max_depth:
            raise ConfigError(f'need 0 < min_depth < max_depth, got {self.min_depth}, {self.max_depth}')
        if self.divergence_factor <= 1:
            raise ConfigError('divergence_factor must be > 1')
        if not 0 <= self.hint_dropout <= 1:
            raise ConfigError(f'hint_dropout must be in [0, 1], got {self.hint_dropout}')

    def to_dict(self) -> dict[str, Any]:
        """Plain values (lists, not tuples) for checkpoint metadata."""
        return {key: list(value) if isinstance(value, tuple) else value for key, value in self.__dict__.items()}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> AdaptConfig:
        if not isinstance(data, dict):
            raise ConfigError('an adaptation config must be a mapping')
        known = set(cls.__dataclass_fields__)
        unknown = sorted(set(data) - known)
        if unknown:
            raise ConfigError(f'unknown adaptation config keys: {", ".join(unknown)}')
        try:
            return cls(**data)
        except TypeError as error:
            raise ConfigError(str(error)) from error


@dataclass
class StepLosses:
    total: float
    proxy: float = 0.0
    photometric: float = 0.0
    smoothness: float = 0.0
    anchor: float = 0.0
    rolled_back: bool = False


@dataclass
class Adapter:
    """Fine-tunes ``model`` in place, one pair per ``step``. BatchNorm statistics stay frozen
    (batches of one pair would corrupt them); every weight trains."""

    model: DDLNet
    config: AdaptConfig = field(default_factory=AdaptConfig)
    seed: int = 0
    steps: int = 0
    rollbacks: int = 0

    def __post_init__(self) -> None:
        self.optimiser = torch.optim.Adam(self.model.parameters(), lr=self.config.lr)
        self.rng = np.random.default_rng(self.seed)
        self._running: float | None = None
        self._good_state = copy.deepcopy(self.model.state_dict())
        self._reference: DDLNet | None = None        # the starting weights, frozen (anchor term)
        if self.config.anchor_weight > 0:
            self._reference = copy.deepcopy(self.model).eval()
            self._reference.requires_grad_(False)

    def _crop(self, height: int, width: int, first_column: int = 0) -> tuple[slice, slice]:
        crop_h, crop_w = min(self.config.crop[0], height), min(self.config.crop[1], width)
        multiple = self.model.config.size_multiple
        crop_h, crop_w = max(multiple, crop_h // multiple * multiple), max(multiple, crop_w // multiple * multiple)
        top = int(self.rng.integers(0, max(height - crop_h, 0) + 1))
        # Crops reach at least half into the columns that have proxy labels (the left border
        # has none: its matches lie outside the right image); the losses mask the rest.
        lowest = min(max(first_column - crop_w // 2, 0), max(width - crop_w, 0))
        left = int(self.rng.integers(lowest, max(width - crop_w, 0) + 1))
        return slice(top, top + crop_h), slice(left, left + crop_w)

    def _withheld(self, height: int, width: int) -> npt.NDArray[np.bool_]:
        """(H, W) True on a random ``hint_dropout`` share of HINT_DROPOUT_TILE squares."""
        tiles = self.rng.random((-(-height // HINT_DROPOUT_TILE), -(-width // HINT_DROPOUT_TILE)))
        squares = np.kron(tiles < self.config.hint_dropout, np.ones((HINT_DROPOUT_TILE, HINT_DROPOUT_TILE), bool))
        return squares[:height, :width]

    def step(self, left: npt.NDArray[np.uint8], right: npt.NDArray[np.uint8], camera: StereoCamera,
             proxy: tuple[npt.NDArray[np.float32], npt.NDArray[np.float32]] | None = None,
             hints: Hints | None = None) -> StepLosses:
        """One gradient step on a random crop of the pair (uint8 RGB, the camera's size); ``hints``:
        a guided network's SGBM hints for the pair (made here when None; a caller adapting on the
        same pair again passes them, they do not change)."""
        cfg = self.config
        if proxy is None and cfg.proxy_weight > 0:
            proxy = sgbm_proxy(left, right, camera, min_depth=cfg.min_depth, max_depth=cfg.max_depth)
        first_column = 0
        if proxy is not None and cfg.proxy_weight > 0:
            labelled = (proxy[1] > 0).any(axis=0)
            first_column = int(np.argmax(labelled)) if labelled.any() else 0
        rows, cols = self._crop(camera.height, camera.width, first_column)

        def tensor(image: npt.NDArray[Any]) -> torch.Tensor:
            # Contiguous NCHW: PyTorch 2.13's oneDNN backward can crash on channels-last input.
            return (torch.from_numpy(np.ascontiguousarray(image[rows, cols])).permute(2, 0, 1)[None].float()
                    / 255.0).contiguous()
        left_t, right_t = tensor(left), tensor(right)
        hint_inputs: tuple[torch.Tensor, ...] = ()
        reference_hints: tuple[torch.Tensor, ...] = ()
        if self.model.guided:
            # A guided network adapts as it runs: with the SGBM hints the estimator would give it.
            if hints is None:
                hints = sgbm_hints(left, right, camera, min_depth=cfg.min_depth, max_depth=cfg.max_depth)
            def maps(depth: npt.NDArray[Any], confidence: npt.NDArray[Any]) -> tuple[torch.Tensor, ...]:
                return tuple(torch.from_numpy(np.ascontiguousarray(m, dtype=np.float32))[None, None]
                             for m in (depth, confidence))
            hint_depth, hint_confidence = hints.depth[rows, cols], hints.confidence[rows, cols]
            reference_hints = maps(hint_depth, hint_confidence)     # the starting network sees them all
            hint_inputs = reference_hints
            if cfg.hint_dropout > 0:
                withheld = self._withheld(*hint_depth.shape)
                hint_inputs = maps(np.where(withheld, np.nan, hint_depth), np.where(withheld, 0.0, hint_confidence))
        fb = torch.tensor([camera.focal_baseline], dtype=torch.float32)
        offset = torch.tensor([camera.cx_offset], dtype=torch.float32)
        planes = make_depth_planes(cfg.min_depth, cfg.max_depth, cfg.num_planes or self.model.config.num_planes,
                                   sampling=self.model.config.plane_sampling, focal_baseline=fb)
        self.model.eval()                      # frozen BatchNorm statistics
        out = self.model(left_t, right_t, fb, offset, planes, *hint_inputs)
        total = torch.zeros(())
        losses = StepLosses(total=0.0)
        if proxy is not None and cfg.proxy_weight > 0:
            proxy_depth = torch.from_numpy(np.ascontiguousarray(proxy[0][rows, cols]))[None]
            confidence = torch.from_numpy(np.ascontiguousarray(proxy[1][rows, cols]))[None]
            term = proxy_label_loss(out.depth, proxy_depth, confidence) + \
                proxy_label_loss(out.coarse_depth, proxy_depth, confidence)
            # Metres over the range: the same weight whatever range the user's scene spans.
            term = term / (cfg.max_depth - cfg.min_depth) * 100.0
            losses.proxy = float(term.detach())
            total = total + cfg.proxy_weight * term
        if self._reference is not None and proxy is not None:
            with torch.no_grad():     # the starting network as it runs: with all its hints
                reference = self._reference(left_t, right_t, fb, offset, planes, *reference_hints).depth
            unlabelled = ~(torch.from_numpy(np.ascontiguousarray(proxy[1][rows, cols]))[None] > 0)
            term = proxy_label_loss(out.depth, reference, unlabelled.float())
            term = term / (cfg.max_depth - cfg.min_depth) * 100.0
            losses.anchor = float(term.detach())
            total = total + cfg.anchor_weight * term
        if cfg.photometric_weight > 0:
            term, _ = photometric_loss(left_t, right_t, out.depth, fb, offset)
            losses.photometric = float(term.detach())
            total = total + cfg.photometric_weight * term
        if cfg.smoothness_weight > 0:
            term = edge_aware_smoothness(out.depth, left_t)
            losses.smoothness = float(term.detach())
            total = total + cfg.smoothness_weight * term
        losses.total = float(total.detach())
        if not math.isfinite(losses.total) or (
                self._running is not None and self.steps >= 5 and losses.total > cfg.divergence_factor * self._running):
            self.model.load_state_dict(self._good_state)      # diverging: back to the last good weights
            self.optimiser = torch.optim.Adam(self.model.parameters(), lr=cfg.lr)
            self.rollbacks += 1
            losses.rolled_back = True
            return losses
        self.optimiser.zero_grad(set_to_none=True)
        total.backward()
        self.optimiser.step()
        self.steps += 1
        self._running = losses.total if self._running is None else 0.9 * self._running + 0.1 * losses.total
        if self.steps % 10 == 0:
            self._good_state = copy.deepcopy(self.model.state_dict())
        return losses
