from __future__ import annotations

import numpy as np
import torch

from ddl_core.data.synthetic import DRIVINGSTEREO_HALF, SCENEFLOW, render_random_pair, render_sequence
from ddl_core.model.warping import candidate_columns, sample_columns


def warp_right_to_left(right: np.ndarray, disparity: np.ndarray) -> np.ndarray:
    """Left-view image read from the right view at x - disparity (the network's own warping)."""
    features = torch.from_numpy(right.astype(np.float32)).permute(2, 0, 1)[None]
    columns = candidate_columns(torch.from_numpy(disparity.astype(np.float32))[None, None], right.shape[1])
    return sample_columns(features, columns)[0, :, 0].permute(1, 2, 0).numpy()


def test_rendered_pair_is_photo_consistent_through_ground_truth_depth() -> None:
    sample = render_random_pair(11, noise_std=0.0)
    camera = sample.camera
    depth = sample.depth
    disparity = np.nan_to_num(camera.depth_to_disparity(depth), nan=0.0)
    warped = warp_right_to_left(sample.right, disparity)
    right_depth_seen = warp_right_to_left(np.repeat(np.nan_to_num(sample.right_depth)[..., None], 3, 2),
                                          disparity)[..., 0]
    columns = np.arange(camera.width)[None, :] - disparity
    # Non-occluded: the right view sees the same surface there (its depth agrees), away from edges.
    visible = (np.isfinite(depth) & (columns >= 1) & (columns <= camera.width - 2)
               & (np.abs(right_depth_seen - depth) < 0.01 * depth))
    assert visible.mean() > 0.6
    error = np.abs(warped - sample.left.astype(np.float32)).mean(-1)
    assert np.median(error[visible]) < 2.0
    assert error[visible].mean() < 4.0
    # Sanity: without the right disparity the images do not agree (the test can fail).
    unshifted = np.abs(sample.right.astype(np.float32) - sample.left.astype(np.float32)).mean(-1)
    assert unshifted[visible].mean() > 3 * error[visible].mean()


def test_scene_statistics_depth_range_and_sky() -> None:
    far, near, sky = [], [], []
    for seed in range(4):
        sample = render_random_pair(seed)
        valid = np.isfinite(sample.depth)
        values = sample.depth[valid]
        assert sample.left.shape == (400, 881, 3) and sample.left.dtype == np.uint8
        assert sample.depth.dtype == np.float32
        assert values.min() > 1.0
        far.append((values > 40).mean())
        near.append((values < 10).mean())
        sky.append(1 - valid.mean())
    assert np.mean(far) > 0.15          # a good share beyond 40 m
    assert np.mean(near) > 0.1          # and near structure too
    assert max(sky) > 0.0               # sky has no depth (NaN)


def test_rendering_is_deterministic_and_seed_dependent() -> None:
    camera = SCENEFLOW.resized(240, 135)
    a, b = render_random_pair(5, camera), render_random_pair(5, camera)
    c = render_random_pair(6, camera)
    np.testing.assert_array_equal(a.left, b.left)
    np.testing.assert_array_equal(a.depth, b.depth)
    assert not np.array_equal(a.left, c.left)
    assert a.camera.baseline == 0.27 and a.camera.width == 240


def test_sequence_moves_the_camera_forward() -> None:
    camera = DRIVINGSTEREO_HALF.resized(220, 100)
    first, second = render_sequence(2, seed=3, camera=camera, speed=10.0, frame_rate=10.0)
    # The camera advanced 1 m: fronto-parallel surfaces (backdrop, vehicle backs) come exactly 1 m
    # closer, while the road (a plane the camera moves along) keeps its depth at every pixel.
    change = first.depth - second.depth
    assert (np.abs(change - 1.0) < 1e-3).mean() > 0.05
    road_rows = change[-10:]
    assert np.nanmax(np.abs(road_rows)) < 1e-3
    assert not np.array_equal(first.left, second.left)


def test_a_drive_is_the_sequence_with_its_poses_and_a_crossing_vehicle_in_front() -> None:
    from ddl_core.data.synthetic import CrossingVehicle, render_drive
    camera = DRIVINGSTEREO_HALF.resized(220, 100)
    plain = list(render_drive(2, seed=3, camera=camera, speed=10.0))
    for frame, sample in zip(plain, render_sequence(2, seed=3, camera=camera, speed=10.0), strict=True):
        np.testing.assert_array_equal(frame.sample.left, sample.left)
        assert frame.moving is None
    np.testing.assert_allclose(plain[1].pose[:3, 3], [0, 0, 1.0])
    crossing = CrossingVehicle(distance=12.0, start=-2.0)
    with_vehicle = list(render_drive(2, seed=3, camera=camera, speed=10.0, crossing=crossing))
    first = with_vehicle[0]
    assert first.moving is not None and first.moving.mean() > 0.02
    # Its front face is 12 m ahead of the first camera; the rest of the street is unchanged.
    assert np.nanmin(first.sample.depth[first.moving]) == np.float32(12.0)
    unchanged = ~first.moving & np.isfinite(plain[0].sample.depth)
    assert (first.sample.depth[unchanged] == plain[0].sample.depth[unchanged]).mean() > 0.95
