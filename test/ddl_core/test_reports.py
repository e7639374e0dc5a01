"""Evaluation and its report: metrics by hand, the files written, what the figures show."""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from ddl_core.geometry import StereoCamera
from ddl_core.reports import evaluate_methods, frame_sheet, pmae_chart, write_report

CAMERA = StereoCamera(fx=100, fy=100, cx_left=1, cx_right=1, cy=1, baseline=0.5, width=2, height=2)


class TwoFrames:
    """Ground truth [[5, 15], [0, 50]] and [[8, 8], [8, nan]]."""

    depths = [np.array([[5.0, 15.0], [0.0, 50.0]], np.float32), np.array([[8.0, 8.0], [8.0, np.nan]], np.float32)]

    def __len__(self) -> int:
        return 2

    def read(self, index: int):
        image = np.zeros((2, 2, 3), np.uint8)
        return image, image, self.depths[index], CAMERA


def test_table_equals_a_hand_computation(tmp_path: Path) -> None:
    predictions = iter([np.array([[6.0, 13.0], [9.0, 55.0]], np.float32),
                        np.array([[9.0, 7.0], [np.nan, 1.0]], np.float32)])
    evaluation = evaluate_methods({'fixed': lambda left, right, camera: next(predictions)}, TwoFrames())
    m = evaluation.metrics['fixed']
    # Pixels with ground truth in [1, 80): 5, 15, 50 (frame 0) and 8, 8, 8 (frame 1); the third 8 has
    # no prediction. Errors: 1, 2, 5 and 1, 1.
    assert m.count == 5
    assert m.mae == pytest.approx((1 + 2 + 5 + 1 + 1) / 5)
    assert m.pmae[0] == pytest.approx((1 + 1 + 1) / 3)     # [1,10): 5, 8, 8
    assert m.pmae[1] == pytest.approx(2.0) and m.pmae[5] == pytest.approx(5.0)
    assert m.density == pytest.approx(5 / 6)
    assert [row['frame'] for row in evaluation.frame_rows] == [0, 1]
    paths = write_report(tmp_path, evaluation, title='test')
    assert all(p.is_file() for p in paths)
    assert '| fixed | 1.00 | 2.00 |' in (tmp_path / 'metrics.md').read_text()
    assert (tmp_path / 'metrics.csv').read_text().splitlines()[1].startswith('fixed,1.0,2.0,')



def test_figures_show_every_method_and_their_errors(tmp_path: Path) -> None:
    truth = np.array([[5.0, 15.0], [np.nan, 50.0]], np.float32)
    predictions = {'net': np.array([[6.0, 13.0], [9.0, 55.0]], np.float32),
                   'sgbm': np.array([[5.0, np.nan], [np.nan, 50.5]], np.float32)}
    sheet = frame_sheet(np.zeros((2, 2, 3), np.uint8), truth, predictions, min_depth=1.0, max_depth=80.0)
    titles = [axes.get_title() for axes in sheet.axes if axes.get_title()]
    # Left, ground truth, then depth and error per method; the error titles carry MAE and density.
    assert titles[:2] == ['left image', 'ground truth'] and len(titles) == 6
    assert 'net: |error|, MAE 2.67 m on 100% of the GT' in titles
    assert 'sgbm: |error|, MAE 0.25 m on 67% of the GT' in titles
    labels = {axes.get_ylabel() for axes in sheet.axes}
    assert {'depth (m)', '|error| (m)'} <= labels                       # colour bars in metres
    sheet.savefig(tmp_path / 'sheet.png')
    assert cv2.imread(str(tmp_path / 'sheet.png')) is not None
    evaluation = evaluate_methods({name: (lambda left, right, camera, d=depth: d) for name, depth in predictions.items()},
                                  TwoFrames(), limit=1)
    chart = pmae_chart(evaluation.metrics)
    bars = chart.axes[0].patches
    heights = [round(bar.get_height(), 3) for bar in bars]
    # One bar per method and bin; net's 15 m pixel: |13 - 15| = 2 alone in its bin; sgbm's 50 m one: 0.5.
    assert len(bars) == 2 * len(evaluation.metrics['net'].bins)
    assert 2.0 in heights and 0.5 in heights
