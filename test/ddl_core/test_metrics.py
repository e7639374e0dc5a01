from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from ddl_core.losses import masked_l1, stage_losses, valid_depth_mask
from ddl_core.metrics import PAPER_BINS, DepthErrorAccumulator, depth_metrics, format_pmae_table
from ddl_core.model import DDLOutput


def test_paper_bins() -> None:
    assert PAPER_BINS[0] == (1.0, 10.0) and PAPER_BINS[-1] == (70.0, 80.0) and len(PAPER_BINS) == 8


def test_metrics_by_hand() -> None:
    gt = np.array([[5.0, 15.0, 0.0, np.nan], [50.0, np.inf, 8.0, 100.0]])
    pred = np.array([[6.0, 13.0, 3.0, 4.0], [45.0, 9.0, np.nan, 90.0]])
    m = depth_metrics(pred, gt, focal_baseline=100.0)
    # Counted: (5 vs 6), (15 vs 13), (50 vs 45). 0/NaN/inf ground truth and >= 80 m never count;
    # gt 8 has no prediction (NaN): it lowers density only.
    assert m.count == 3
    assert m.mae == pytest.approx((1 + 2 + 5) / 3)
    assert m.pmae[0] == pytest.approx(1.0) and m.pmae[1] == pytest.approx(2.0)
    assert m.pmae[5] == pytest.approx(5.0) and math.isnan(m.pmae[2])   # 50 m is in [50, 60)
    assert m.bin_counts == (1, 1, 0, 0, 0, 1, 0, 0)
    assert m.abs_rel == pytest.approx((1 / 5 + 2 / 15 + 5 / 50) / 3)
    assert m.rmse == pytest.approx(math.sqrt((1 + 4 + 25) / 3))
    assert m.delta1 == pytest.approx(1.0)   # 6/5 = 1.2, 15/13, 50/45 all < 1.25
    epe = [abs(100 / 6 - 100 / 5), abs(100 / 13 - 100 / 15), abs(100 / 45 - 100 / 50)]
    assert m.epe == pytest.approx(np.mean(epe))
    assert m.bad2 == pytest.approx(1 / 3) and m.bad3 == pytest.approx(1 / 3)   # 3.33 px only
    assert m.density == pytest.approx(3 / 4)


def test_accumulation_is_pixel_weighted() -> None:
    accumulator = DepthErrorAccumulator()
    accumulator.update(np.array([2.0]), np.array([3.0]))                   # error 1, one pixel
    accumulator.update(np.array([4.0, 4.0, 4.0]), np.array([7.0, 7.0, 7.0]))  # error 3, three pixels
    assert accumulator.result().mae == pytest.approx((1 + 9) / 4)


def test_table_lists_bins_and_mae() -> None:
    m = depth_metrics(np.array([6.0]), np.array([5.0]))
    table = format_pmae_table({'ours': m})
    assert table.splitlines()[0].startswith('| Model | [1,10) | [10,20)')
    assert '| ours | 1.00 | nan |' in table


def test_masked_l1_and_stage_losses() -> None:
    gt = torch.tensor([[[2.0, 0.0, float('nan'), 10.0]]])
    mask = valid_depth_mask(gt)
    assert mask.tolist() == [[[True, False, False, True]]]
    pred = torch.tensor([[[3.0, 5.0, 5.0, 14.0]]], requires_grad=True)
    loss = masked_l1(pred, gt, mask)
    assert loss.item() == pytest.approx(2.5)
    loss.backward()
    assert torch.isfinite(pred.grad).all()
    out = DDLOutput(depth=pred, coarse_depth=pred.detach() * 0 + 2.0,
                    scale_uncertainty=pred * 0, confidence=pred * 0)
    final, coarse = stage_losses(out, gt, supervision='depth', focal_baseline=torch.tensor([20.0]))
    assert final.item() == pytest.approx(2.5) and coarse.item() == pytest.approx(4.0)
    final_d, _ = stage_losses(out, gt, supervision='disparity', focal_baseline=torch.tensor([20.0]))
    # Disparities: gt 10 px and 2 px; predicted 20/3 px and 20/14 px.
    assert final_d.item() == pytest.approx((abs(20 / 3 - 10) + abs(20 / 14 - 2)) / 2)
