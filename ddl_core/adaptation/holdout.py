"""Adaptation never makes it worse: a held-out part of the proxy labels decides whether new weights stay.

Proxy labels teach SGBM's mistakes too (docs/adaptation.md): ten minutes of adaptation on a real
pair with a principal-point offset once raised its dense error from 0.029 to 0.038 m. So part of
the proxy labels is never trained on. With several pairs, whole pairs are held out
(``ddl_core.adaptation.offline.split_held_out``); with one (or in the node, where every pair is
new), fixed tiles of every pair are (``held_out_tiles``): their labels are masked out of the
proxy loss and score the weights instead. New weights are kept only where their error on the
held-out labels is lower than the weights they would replace.

A guided network is scored with its hints withheld on the held-out tiles. With them, its depth
there is the hint, and the hint is SGBM's, like the label: the score rewards copying. Adapting
with the hints present taught exactly that: on three real pairs the held-out error with hints
fell 3-7x while the node's default output got worse where SGBM has no answer (docs/adaptation.md,
the first version's table). Withheld, the score is what the network brings to the pixels with
no hint.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from ddl_core.adaptation.adapter import AdaptConfig
from ddl_core.geometry import StereoCamera
from ddl_core.guidance import Hints
from ddl_core.inference import DepthEstimator
from ddl_core.model import DDLNet
from ddl_core.postprocess import PostProcessing

__all__ = ['HELD_OUT_EVERY', 'HELD_OUT_TILE', 'HeldOutPair', 'Proxy', 'held_out_pair', 'held_out_proxy_error',
           'held_out_tiles', 'split_proxy', 'withhold_hints']

#: px: the side of a held-out tile; one tile in ``HELD_OUT_EVERY`` is held out, spread over the
#: image. One in four cost most of the gain on a small object scene (test seed 23: ground-truth
#: error 0.225 -> 0.217 m in 12 steps, against 0.095 with nothing held out); one in eight keeps
#: most of it (0.103 m).
HELD_OUT_TILE = 48
HELD_OUT_EVERY = 8

Proxy = tuple[npt.NDArray[np.float32], npt.NDArray[np.float32]]


def held_out_tiles(height: int, width: int, *, tile: int = HELD_OUT_TILE,
                   every: int = HELD_OUT_EVERY) -> npt.NDArray[np.bool_]:
    """(H, W) True on the held-out tiles: one ``tile``-square in ``every``, staggered row to row
    (by 3) so every part of the image (left border, centre, right border; near, far) has some."""
    rows, cols = np.arange(height)[:, None] // tile, np.arange(width)[None, :] // tile
    return np.asarray((cols + 3 * rows) % every == 1)


def split_proxy(proxy: Proxy, held_out: npt.NDArray[np.bool_]) -> tuple[Proxy, Proxy]:
    """(training, held-out) proxies: the same labels with the confidence zeroed off their part."""
    depth, confidence = proxy
    return ((depth, np.where(held_out, 0.0, confidence).astype(np.float32)),
            (depth, np.where(held_out, confidence, 0.0).astype(np.float32)))


def withhold_hints(hints: Hints, withheld: npt.NDArray[np.bool_]) -> Hints:
    """``hints`` with none left where ``withheld`` is True (SGBM's own answers there too)."""
    def without(values: npt.NDArray[np.float32], none: float) -> npt.NDArray[np.float32]:
        return np.where(withheld, none, values).astype(np.float32)
    return Hints(depth=without(hints.depth, np.nan), confidence=without(hints.confidence, 0.0),
                 sigma=without(hints.sigma, np.inf),
                 classical=None if hints.classical is None else without(hints.classical, np.nan))


@dataclass(frozen=True)
class HeldOutPair:
    """A pair and the proxy labels that score weights on it (their confidence 0 where not held out)."""

    left: npt.NDArray[np.uint8]
    right: npt.NDArray[np.uint8]
    camera: StereoCamera
    proxy: Proxy
    #: A guided network's SGBM hints for the pair, withheld on the held-out tiles (``held_out_pair``
    #: makes them once; every validation scores with them). None: made when scored.
    hints: Hints | None = None


def held_out_pair(left: npt.NDArray[np.uint8], right: npt.NDArray[np.uint8], camera: StereoCamera, proxy: Proxy, *,
                  hints: Hints | None) -> HeldOutPair:
    """A pair to score with, ``hints`` (the pair's SGBM hints, for a guided network) withheld on its
    held-out tiles."""
    withheld = None if hints is None else withhold_hints(hints, held_out_tiles(camera.height, camera.width))
    return HeldOutPair(left, right, camera, proxy, withheld)


def held_out_proxy_error(model: DDLNet, pairs: list[HeldOutPair], config: AdaptConfig) -> float:
    """The network's own depth against the held-out proxy labels on the held-out tiles, with a
    guided network's hints withheld there: their confidence-weighted mean absolute error in metres
    (NaN where no pair has a held-out label). The network publishes none of its hints (hint_trust
    1): the score is the network's."""
    estimator = DepthEstimator(model, min_depth=config.min_depth, max_depth=config.max_depth,
                               num_planes=config.num_planes or None,
                               post=PostProcessing.bare().replace(guidance='auto', hint_trust=1.0))
    total = weight = 0.0
    for pair in pairs:
        tiles = held_out_tiles(pair.camera.height, pair.camera.width)
        hints = None
        if estimator.guidance_mode() != 'none':
            hints = pair.hints if pair.hints is not None else \
                withhold_hints(estimator.make_hints(pair.left, pair.right, pair.camera), tiles)
        depth = estimator.predict(pair.left, pair.right, pair.camera, hints=hints).depth
        labels, confidence = pair.proxy
        scored = tiles & (confidence > 0) & np.isfinite(labels)
        # A label the network leaves without an estimate costs the label itself (a miss).
        error = np.where(np.isfinite(depth), np.abs(depth - labels), labels)
        total += float((error * confidence)[scored].sum())
        weight += float(confidence[scored].sum())
    return total / weight if weight else float('nan')
