from __future__ import annotations

import numpy as np
import pytest
import torch

from ddl_core.geometry import StereoCamera, backproject
from ddl_core.model.planes import make_depth_planes

# DrivingStereo half-size rectified left camera (calibration P_rect_101) with B = |T_103|.
FX, CX, CY, B = 1003.556, 455.689, 197.6634, 0.5446076


def make_camera(cx_right: float = CX) -> StereoCamera:
    p_left = [FX, 0, CX, 0, 0, FX, CY, 0, 0, 0, 1, 0]
    p_right = [FX, 0, cx_right, -FX * B, 0, FX, CY, 0, 0, 0, 1, 0]
    return StereoCamera.from_projection(p_left, p_right, width=881, height=400)


def test_from_projection_parses_intrinsics_and_baseline() -> None:
    cam = make_camera(cx_right=450.0)
    assert cam.fx == FX and cam.fy == FX and cam.cy == CY
    assert cam.cx_left == CX and cam.cx_right == 450.0
    assert cam.baseline == pytest.approx(B, rel=1e-12)
    assert cam.focal_baseline == pytest.approx(FX * B)  # 546.54 px*m
    assert cam.cx_offset == pytest.approx(5.689)
    np.testing.assert_allclose(cam.projection_right()[0, 3], -FX * B)


@pytest.mark.parametrize(('index', 'value', 'word'), [
    (3, 1.0, 'left Tx'),        # left camera must be the reference
    (0, -5.0, 'left fx'),
])
def test_bad_left_projection_names_the_value(index: int, value: float, word: str) -> None:
    p_left = [FX, 0, CX, 0, 0, FX, CY, 0, 0, 0, 1, 0]
    p_left[index] = value
    p_right = [FX, 0, CX, -FX * B, 0, FX, CY, 0, 0, 0, 1, 0]
    with pytest.raises(ValueError, match=word):
        StereoCamera.from_projection(p_left, p_right, width=881, height=400)


@pytest.mark.parametrize('tx', [0.0, +FX * B])  # zero baseline; left/right swapped
def test_non_positive_baseline_is_rejected(tx: float) -> None:
    p_left = [FX, 0, CX, 0, 0, FX, CY, 0, 0, 0, 1, 0]
    p_right = [FX, 0, CX, tx, 0, FX, CY, 0, 0, 0, 1, 0]
    with pytest.raises(ValueError, match='baseline'):
        StereoCamera.from_projection(p_left, p_right, width=881, height=400)


def test_bad_sizes_are_rejected() -> None:
    with pytest.raises(ValueError, match='width'):
        StereoCamera(fx=1, fy=1, cx_left=0, cx_right=0, cy=0, baseline=1, width=0, height=4)
    with pytest.raises(ValueError, match='fy'):
        StereoCamera(fx=1, fy=-1, cx_left=0, cx_right=0, cy=0, baseline=1, width=4, height=4)


def test_depth_disparity_with_cx_offset() -> None:
    cam = make_camera(cx_right=CX - 10.0)          # verged rig: every disparity + 10 px
    fb = FX * B
    np.testing.assert_allclose(cam.depth_to_disparity([fb / 20.0]), [30.0])   # 20 px + 10 px
    np.testing.assert_allclose(cam.disparity_to_depth([30.0]), [fb / 20.0])
    # A disparity at or below the offset is a point at/behind infinity: no depth.
    assert np.isnan(cam.disparity_to_depth([10.0, 4.0])).all()
    depth = np.array([1.0, 7.5, 80.0])
    np.testing.assert_allclose(cam.disparity_to_depth(cam.depth_to_disparity(depth)), depth)


def test_scaled_camera_keeps_depth_and_scales_disparity() -> None:
    cam = make_camera(cx_right=CX - 10.0)
    half = cam.scaled(0.5, 0.5)
    assert (half.width, half.height) == (440, 200)   # round(440.5) -> banker's rounding to 440
    assert half.fx == pytest.approx(FX / 2)
    assert half.cx_left == pytest.approx((CX + 0.5) * 0.5 - 0.5)
    assert half.cx_offset == pytest.approx(5.0)
    assert half.baseline == cam.baseline
    depth = 12.0
    assert half.depth_to_disparity(depth) == pytest.approx(cam.depth_to_disparity(depth) * 0.5)
    exact = cam.resized(512, 256)
    assert (exact.width, exact.height) == (512, 256)
    assert exact.fy == pytest.approx(FX * 256 / 400)


def test_backprojection_by_hand() -> None:
    depth = np.full((3, 4), np.nan)
    depth[2, 3] = 10.0
    points = backproject(depth, fx=100.0, fy=50.0, cx=1.0, cy=0.5)
    np.testing.assert_allclose(points[2, 3], [(3 - 1.0) * 10 / 100, (2 - 0.5) * 10 / 50, 10.0])
    assert np.isnan(points[0, 0]).all()
    cam = make_camera()
    pts = cam.backproject(np.full((400, 881), 5.0))
    np.testing.assert_allclose(pts[0, 0], [-CX * 5 / FX, -CY * 5 / FX, 5.0])


def test_plane_sampling() -> None:
    fb = torch.tensor([100.0])
    planes = make_depth_planes(1.0, 81.0, 5, sampling='depth', focal_baseline=fb)
    np.testing.assert_allclose(planes[0].numpy(), [1, 21, 41, 61, 81])                 # both ends sampled
    disparity = make_depth_planes(1.0, 4.0, 3, sampling='disparity', focal_baseline=fb)
    np.testing.assert_allclose(100.0 / disparity[0].numpy(), [100.0, 62.5, 25.0])      # uniform in disparity
    with pytest.raises(ValueError, match='min_depth'):
        make_depth_planes(5.0, 1.0, 8, sampling='depth', focal_baseline=fb)
    with pytest.raises(ValueError, match='num_planes'):
        make_depth_planes(1.0, 5.0, 1, sampling='depth', focal_baseline=fb)
    with pytest.raises(ValueError, match='sampling'):
        make_depth_planes(1.0, 5.0, 4, sampling='inverse', focal_baseline=fb)


def test_range_problem_names_implausible_calibration() -> None:
    from ddl_core.geometry import StereoCamera, range_problem
    good = StereoCamera(fx=1000, fy=1000, cx_left=400, cx_right=400, cy=200, baseline=0.5, width=800, height=400)
    assert range_problem(good, min_depth=1.0, max_depth=80.0) is None
    tiny = StereoCamera(fx=1000, fy=1000, cx_left=400, cx_right=400, cy=200, baseline=1e-9, width=800, height=400)
    assert 'less than one pixel' in range_problem(tiny, min_depth=1.0, max_depth=80.0)
    huge = StereoCamera(fx=1000, fy=1000, cx_left=400, cx_right=400, cy=200, baseline=1e6, width=800, height=400)
    assert 'beyond the image width' in range_problem(huge, min_depth=1.0, max_depth=80.0)
