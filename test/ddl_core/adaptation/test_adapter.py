"""Adaptation lowers the error on a domain the network was not trained on; divergence rolls back."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from ddl_core.adaptation import AdaptConfig, Adapter, sgbm_proxy
from ddl_core.adaptation.offline import adapt_on_frames, score_frames, split_held_out
from ddl_core.checkpoint import DEFAULT_CHECKPOINT, load_checkpoint
from ddl_core.data.objects import random_object_scene
from ddl_core.data.synthetic import render_pair
from ddl_core.errors import ConfigError, DDLError
from ddl_core.inference import DepthEstimator
from ddl_core.postprocess import PostProcessing


class Frames:
    """A tiny domain-shift fixture: other cameras (f*B, cx offset) and close ranges, procedural textures."""

    def __init__(self, seeds: list[int]):
        self.items = []
        for seed in seeds:
            made = random_object_scene(seed, width=320, height=192)
            sample = render_pair(made.scene, made.camera, noise_std=1.0, seed=seed)
            self.items.append((sample.left, sample.right, sample.depth, sample.camera, made.depth_range))

    def __len__(self) -> int:
        return len(self.items)

    def read(self, index: int):  # type: ignore[no-untyped-def]
        return self.items[index][:4]


UNGUIDED = DEFAULT_CHECKPOINT.with_name('ddlnet_fast_unguided.pt')


#: Four consecutive object scenes, each with what 12 steps do to the ground-truth error
#: (measured with the shipped unguided checkpoint: 0.83x, 0.85x, 0.84x, and 1.01x on 27, where the
#: proxy labels teach SGBM's mistakes too: its agreement with them still improves by 43 %).
ADAPTED = [(24, 'falls'), (25, 'falls'), (26, 'falls'), (27, 'does not fall')]


@pytest.mark.parametrize(('seed', 'ground_truth'), ADAPTED)
def test_proxy_adaptation_lowers_the_error_within_a_few_steps(seed: int, ground_truth: str) -> None:
    torch.manual_seed(0)
    frames = Frames([seed])
    low, high = frames.items[0][4]
    model, _ = load_checkpoint(UNGUIDED)
    config = AdaptConfig(lr=5e-4, crop=(192, 320), min_depth=low, max_depth=high)
    report = adapt_on_frames(model, frames, config, steps=12, held_out=0)
    assert report.steps == 12
    assert report.after.proxy_agreement < 0.85 * report.before.proxy_agreement     # measured 0.49-0.79x
    if ground_truth == 'falls':
        assert report.after.gt_valid < 0.92 * report.before.gt_valid
    else:
        assert report.after.gt_valid > 0.98 * report.before.gt_valid
    assert 'ground truth, dense MAE' in report.table()


@pytest.mark.parametrize(('seed', 'ground_truth'), [(23, 'falls'), (28, 'stays')])
def test_a_guided_network_adapts_with_its_hints(seed: int, ground_truth: str) -> None:
    # The shipped guided network adapts as it runs (with its SGBM hints, half of them withheld
    # each step) and is scored so too (its own depth, no hint kept); it starts closer to the
    # proxies, and still gains. The steps alone: whether a validation keeps them is tested below.
    torch.manual_seed(0)
    frames = Frames([seed])
    left, right, _, camera, (low, high) = frames.items[0]
    model, _ = load_checkpoint(DEFAULT_CHECKPOINT)
    assert model.guided
    config = AdaptConfig(lr=5e-4, crop=(192, 320), min_depth=low, max_depth=high)
    before = score_frames(model, frames, [0], config)
    adapter = Adapter(model, config)
    proxy = sgbm_proxy(left, right, camera, min_depth=low, max_depth=high)
    for _ in range(12):
        adapter.step(left, right, camera, proxy)
    after = score_frames(model, frames, [0], config)
    assert after.proxy_agreement < 0.9 * before.proxy_agreement      # measured: -60 % / -17 %
    # Measured: 23 0.133 -> 0.086 m; 28, in 12 steps, stays (0.201 -> 0.203 m).
    if ground_truth == 'falls':
        assert after.gt_valid < 0.8 * before.gt_valid
    else:
        assert abs(after.gt_valid / before.gt_valid - 1.0) < 0.03


def test_a_diverging_step_rolls_back_to_the_last_good_weights() -> None:
    frames = Frames([22])
    left, right, depth, camera, (low, high) = frames.items[0]
    model, _ = load_checkpoint(DEFAULT_CHECKPOINT)
    adapter = Adapter(model, AdaptConfig(lr=1e-4, crop=(96, 160), min_depth=low, max_depth=high))
    proxy = (np.where(np.isfinite(depth), depth, np.nan).astype(np.float32), np.ones_like(depth))
    for _ in range(10):
        assert not adapter.step(left, right, camera, proxy).rolled_back
    good = {k: v.clone() for k, v in adapter._good_state.items()}
    wild = (np.full_like(depth, high * 50), np.ones_like(depth))     # labels far beyond anything seen
    result = adapter.step(left, right, camera, wild)
    assert result.rolled_back and adapter.rollbacks == 1
    for key, value in model.state_dict().items():
        torch.testing.assert_close(value, good[key])


def test_config_and_split_validation() -> None:
    with pytest.raises(ConfigError):
        AdaptConfig(proxy_weight=0.0)
    with pytest.raises(ConfigError, match='unknown'):
        AdaptConfig.from_dict({'proxy_wieght': 1.0})
    with pytest.raises(DDLError):
        split_held_out(0, 2)
    train, held = split_held_out(10, 2)
    assert held == [4, 9] and sorted(train + held) == list(range(10))
    assert split_held_out(1, 2) == ([0], [0])        # one pair: test-time adaptation on itself


def test_weights_that_do_worse_on_held_out_labels_are_not_kept() -> None:
    from ddl_core.adaptation.holdout import held_out_tiles
    frames = Frames([23])
    low, high = frames.items[0][4]
    model, _ = load_checkpoint(UNGUIDED)
    start = {key: value.clone() for key, value in model.state_dict().items()}
    # A learning rate far too high (and no rollback): every step makes the network worse.
    config = AdaptConfig(lr=5e-2, crop=(192, 320), min_depth=low, max_depth=high, divergence_factor=1e9)
    report = adapt_on_frames(model, frames, config, steps=6, held_out=0, validate_every=3)
    assert report.held_out == 'tiles' and not report.kept
    assert report.held_out_after == report.held_out_before        # nothing beat the start
    assert 'the starting weights are kept' in report.verdict()
    for key, value in model.state_dict().items():                 # the model is back at its start
        torch.testing.assert_close(value, start[key])
    tiles = held_out_tiles(192, 320)
    assert 0.1 < tiles.mean() < 0.15 and tiles[:, :48].any() and tiles[:, -48:].any()   # 1 in 8, everywhere
    with pytest.raises(DDLError, match='validate_every'):
        adapt_on_frames(model, frames, config, steps=1, validate_every=0)


def test_the_anchor_keeps_the_depth_where_no_label_can_check_it() -> None:
    """Where SGBM gives no label (here: the right half), adaptation has nothing to learn from; the
    anchor term holds the network's depth there to the starting network's (issue 26: without it,
    a cropped real pair's unlabelled border drifted and the default's dense error rose 14 %)."""
    frames = Frames([23])
    left, right, depth, camera, (low, high) = frames.items[0]
    labels = np.where(np.isfinite(depth), depth * 1.1, np.nan).astype(np.float32)   # a biased proxy
    confidence = np.ones_like(depth)
    confidence[:, depth.shape[1] // 2:] = 0.0
    drift = {}
    for anchor in (0.0, 1.0):
        torch.manual_seed(0)
        model, _ = load_checkpoint(UNGUIDED)
        estimator_before = DepthEstimator(model, min_depth=low, max_depth=high, post=PostProcessing.bare())
        before = estimator_before.predict(left, right, camera).depth
        adapter = Adapter(model, AdaptConfig(lr=5e-4, crop=(192, 320), min_depth=low, max_depth=high,
                                             anchor_weight=anchor))
        for _ in range(8):
            adapter.step(left, right, camera, (labels, confidence))
        after = DepthEstimator(model, min_depth=low, max_depth=high, post=PostProcessing.bare()).predict(
            left, right, camera).depth
        both = np.isfinite(before) & np.isfinite(after)
        both[:, : depth.shape[1] // 2 + 16] = False          # the unlabelled half, off the boundary
        drift[anchor] = float(np.abs(after - before)[both].mean())
    assert drift[1.0] < 0.5 * drift[0.0], drift


def test_hints_are_withheld_in_squares_on_the_configured_share() -> None:
    model, _ = load_checkpoint(DEFAULT_CHECKPOINT)
    adapter = Adapter(model, AdaptConfig(hint_dropout=0.5), seed=3)
    withheld = adapter._withheld(256, 512)
    assert withheld.shape == (256, 512) and 0.35 < withheld.mean() < 0.65
    squares = withheld.reshape(8, 32, 16, 32)                      # whole 32-px squares, each all or none
    assert np.all(squares.all(axis=(1, 3)) | ~squares.any(axis=(1, 3)))
    assert not Adapter(model, AdaptConfig(hint_dropout=0.0))._withheld(64, 64).any()
    with pytest.raises(ConfigError, match='hint_dropout'):
        AdaptConfig(hint_dropout=1.5)
