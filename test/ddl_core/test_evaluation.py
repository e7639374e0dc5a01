from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ddl_core.evaluation import evaluate_methods, write_report
from ddl_core.geometry import StereoCamera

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


def test_a_kind_without_its_folders_is_a_usage_error(capsys) -> None:
    import pytest

    from ddl_core.evaluation import main
    with pytest.raises(SystemExit) as stop:
        main(['--checkpoint', 'x.pt', '--kind', 'drivingstereo', '--left-dir', 'L'])
    assert stop.value.code == 2
    assert '--right-dir --depth-dir --calibration' in capsys.readouterr().err
