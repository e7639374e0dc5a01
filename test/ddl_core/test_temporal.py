from __future__ import annotations

import numpy as np
import pytest

from ddl_core.geometry import StereoCamera
from ddl_core.temporal import Motion, TemporalFusion, fuse_inverse_depth, warp_depth

CAMERA = StereoCamera(fx=300.0, fy=300.0, cx_left=160.0, cx_right=160.0, cy=60.0, baseline=0.5, width=320, height=120)


def ground_plane(camera: StereoCamera, height: float = 1.5) -> np.ndarray:
    """Depth of a flat road ``height`` m below the camera (NaN above the horizon)."""
    rows = np.arange(camera.height, dtype=np.float64)[:, None] - camera.cy
    with np.errstate(divide='ignore'):
        depth = np.where(rows > 0, camera.fy * height / rows, np.nan)
    return np.broadcast_to(depth, (camera.height, camera.width)).astype(np.float32)


def test_a_plane_lands_where_the_geometry_says() -> None:
    # A wall 20 m ahead, the camera 1 m forward: 19 m, and 20/19 times as wide (the middle stays).
    wall = np.full((CAMERA.height, CAMERA.width), 20.0, np.float32)
    sigma = np.full(wall.shape, 0.5, np.float32)
    forward = Motion(translation=np.array([0.0, 0.0, -1.0]))
    depth, moved_sigma = warp_depth(wall, sigma, CAMERA, forward)
    landed = np.isfinite(depth)
    assert np.allclose(depth[landed], 19.0) and np.allclose(moved_sigma[landed], 0.5)
    columns = np.flatnonzero(landed[60])
    assert abs(columns.min() - (160 - 160 * 20 / 19)) <= 1 or columns.min() == 0
    # The road: after moving 2 m forward (and 0.5 m left, a turn of 3 degrees) it is the same plane.
    angle = np.radians(3.0)
    rotation = np.array([[np.cos(angle), 0.0, np.sin(angle)], [0.0, 1.0, 0.0], [-np.sin(angle), 0.0, np.cos(angle)]])
    turn = Motion(rotation=rotation, translation=rotation @ np.array([0.5, 0.0, -2.0]))
    road = ground_plane(CAMERA)
    depth, _ = warp_depth(road, np.full(road.shape, 0.1, np.float32), CAMERA, turn)
    landed = np.isfinite(depth) & np.isfinite(road)
    assert landed.mean() > 0.3
    relative = np.abs(depth[landed] - road[landed]) / road[landed]
    assert np.median(relative) < 0.01 and np.percentile(relative, 95) < 0.05      # one pixel's rounding
    # Nothing lands behind the camera or outside the image; the nearest of two candidates wins.
    assert np.isnan(warp_depth(wall, sigma, CAMERA, Motion(translation=np.array([0.0, 0.0, -25.0])))[0]).all()
    near = wall.copy()
    near[:, 150:170] = 5.0                  # a post in front of the wall, moved right: it hides the wall
    depth, _ = warp_depth(near, sigma, CAMERA, Motion(translation=np.array([0.2, 0.0, 0.0])))
    assert np.allclose(depth[:, 162:178][np.isfinite(depth[:, 162:178])], 5.0)
    # Moved back, the wall's points crowd: of equal depths landing on one pixel the last one stays.
    marked = np.broadcast_to(np.arange(CAMERA.width, dtype=np.float32) / 100 + 0.1, wall.shape)
    depth, moved_sigma = warp_depth(wall, marked, CAMERA, Motion(translation=np.array([0.0, 0.0, 40.0])))
    landed = np.isfinite(depth)
    assert np.allclose(depth[landed], 60.0)
    # Column c lands on round((c - 160) / 3 + 160): pixel 160 + k gets columns 160 + 3k - 1, 3k, 3k + 1.
    k = np.arange(-52, 53)
    np.testing.assert_allclose(moved_sigma[60, 160 + k], marked[0, 160 + 3 * k + 1])


def test_motion_between_world_poses() -> None:
    previous, new = np.eye(4), np.eye(4)
    new[2, 3] = 1.5                          # 1.5 m forward along z
    motion = Motion.between(previous, new)
    np.testing.assert_allclose(motion.translation, [0.0, 0.0, -1.5])
    assert motion.distance == pytest.approx(1.5)
    with pytest.raises(ValueError, match='orthonormal'):
        Motion(rotation=2 * np.eye(3))


def test_two_gaussians_fuse_by_inverse_variance_in_inverse_depth() -> None:
    depth_a, depth_b = np.array([[10.0]], np.float32), np.array([[10.5]], np.float32)
    sigma_a, sigma_b = np.array([[0.4]], np.float32), np.array([[0.6]], np.float32)
    depth, sigma, fused = fuse_inverse_depth(depth_a, sigma_a, depth_b, sigma_b, gate=3.0)
    q = np.array([1 / 10.0, 1 / 10.5])
    s = np.array([0.4 / 100.0, 0.6 / 10.5 ** 2])
    w = 1 / s ** 2
    expected_q = (q * w).sum() / w.sum()
    assert fused[0, 0] and depth[0, 0] == pytest.approx(1 / expected_q, rel=1e-5)
    assert sigma[0, 0] == pytest.approx((1 / np.sqrt(w.sum())) / expected_q ** 2, rel=1e-4)
    assert sigma[0, 0] < 0.4                                       # better than either alone
    # Beyond the gate: a's value, not fused.
    far, _, fused_far = fuse_inverse_depth(depth_a, sigma_a, np.array([[20.0]], np.float32), sigma_b, gate=3.0)
    assert not fused_far[0, 0] and far[0, 0] == 10.0
    # One sigma for a whole map broadcasts, as a whole-array expression would.
    wide_a, wide_b = np.full((3, 4), 10.0, np.float32), np.full((3, 4), 10.5, np.float32)
    one = fuse_inverse_depth(wide_a, np.float32(0.4), wide_b, np.float32(0.6), gate=3.0)
    assert one[2].all() and np.allclose(one[0], depth[0, 0]) and np.allclose(one[1], sigma[0, 0])


def test_noise_averages_out_over_frames_of_a_static_camera() -> None:
    rng = np.random.default_rng(0)
    truth = np.full((CAMERA.height, CAMERA.width), 50.0, np.float32)
    sigma = np.full(truth.shape, 2.0, np.float32)
    fusion = TemporalFusion(max_frames=10)
    for frame in range(10):
        noisy = (truth + rng.normal(0.0, 2.0, truth.shape)).astype(np.float32)
        result = fusion.update(noisy, sigma, CAMERA, Motion() if frame else None)
    single = np.sqrt(np.mean((noisy - truth) ** 2))
    fused = np.sqrt(np.mean((result.depth - truth) ** 2))
    assert result.fused.mean() > 0.99
    assert fused < 0.45 * single                         # about 1/sqrt(10) x, with the 3-sigma gate
    assert np.median(result.sigma) < 0.8                 # the fused sigma says so too
    # max_frames 1: the new set alone.
    alone = TemporalFusion(max_frames=1)
    alone.update(truth, sigma, CAMERA, None)
    again = alone.update(truth + 1.0, sigma, CAMERA, Motion())
    assert np.allclose(again.depth, truth + 1.0) and not again.fused.any()
    assert not again.reset.any()                         # they agree: nothing disagreed, nothing was reset


def test_a_moving_object_resets_instead_of_smearing_and_unknown_stays_unknown() -> None:
    background = np.full((CAMERA.height, CAMERA.width), 30.0, np.float32)
    sigma = np.full(background.shape, 0.3, np.float32)
    with_car = background.copy()
    with_car[40:80, 100:160] = 10.0
    fusion = TemporalFusion()
    fusion.update(with_car, sigma, CAMERA, None)
    moved = background.copy()
    moved[40:80, 160:220] = 10.0                         # the car drove 60 px right; the camera stood
    moved[:20] = np.nan                                  # and the sky: no depth this set
    result = fusion.update(moved, sigma, CAMERA, Motion())
    np.testing.assert_array_equal(result.depth[40:80, 100:160], 30.0)     # the road where it was
    np.testing.assert_array_equal(result.depth[40:80, 160:220], 10.0)     # the car where it is
    assert result.reset[40:80, 100:220].all() and not result.fused[40:80, 100:220].any()
    assert np.isnan(result.depth[:20]).all()             # history never fills a hole
    assert result.fused[20:40].all()
    # Another camera (or no motion) restarts the history.
    other = StereoCamera(fx=200.0, fy=200.0, cx_left=160.0, cx_right=160.0, cy=60.0, baseline=0.5, width=320,
                         height=120)
    assert not fusion.update(background, sigma, other, Motion()).fused.any()


def test_history_weighs_at_most_max_frames_minus_one_in_inverse_depth_and_a_vague_new_value_stands_alone() -> None:
    still = Motion()
    shape = (CAMERA.height, CAMERA.width)

    def fused_with(new_sigma: float) -> float:
        fusion = TemporalFusion(max_frames=10, odometry_sigma=0.0)
        fusion.update(np.full(shape, 8.0, np.float32), np.full(shape, 0.05, np.float32), CAMERA, None)
        result = fusion.update(np.full(shape, 6.0, np.float32), np.full(shape, new_sigma, np.float32), CAMERA, still)
        return float(result.depth[60, 160])

    # A confident history at 8 m, a vaguer new value at 6 m (inside the gate): in inverse depth the
    # history's weight is capped at 9 x the new value's, so 1 / Z = (1/6 + 9/8) / 10, not ~8 m.
    assert fused_with(0.55) == pytest.approx(1.0 / ((1.0 / 6.0 + 9.0 / 8.0) / 10.0), rel=1e-5)
    # A new value whose sigma is 13 % of its depth cannot check history (anything passes its gate):
    # it stands alone.
    assert fused_with(0.8) == pytest.approx(6.0)


def test_history_the_motion_takes_out_of_the_depth_range_is_not_used() -> None:
    shape = (CAMERA.height, CAMERA.width)
    fusion = TemporalFusion(odometry_sigma=0.0)
    fusion.update(np.full(shape, 79.5, np.float32), np.full(shape, 0.5, np.float32), CAMERA, None)
    back = Motion(translation=np.array([0.0, 0.0, 1.0]))            # the camera backs away 1 m: 80.5 m
    result = fusion.update(np.full(shape, 79.9, np.float32), np.full(shape, 0.5, np.float32), CAMERA, back,
                           depth_range=(1.0, 80.0))
    assert not result.fused.any() and np.nanmax(result.depth) <= 80.0
