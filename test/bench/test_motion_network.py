"""bench.motion_network's plane grids sample a past view where a plane's point lies, and a view with
no weight leaves the coarse stage as it was."""
from __future__ import annotations

import numpy as np
import torch

from bench.motion_network import ViewedCoarse, plane_grids
from ddl_core.checkpoint import DEFAULT_CHECKPOINT, load_checkpoint


def test_a_planes_grid_points_at_where_the_past_camera_saw_the_point() -> None:
    width, height, focal, travel = 64, 40, 50.0, 6.0
    k = np.array([[focal, 0.0, 31.5], [0.0, focal, 19.5], [0.0, 0.0, 1.0]])
    depths = np.array([10.0, 30.0])
    grids, seen = plane_grids(k, np.eye(3), np.array([0.0, 0.0, travel]), depths, height, width)
    # Driving forward: a point at depth d, r px from the focus of expansion, was r d / (d + T) px from it.
    x, y = 55, 30
    for plane, depth in enumerate(depths):
        column = (grids[plane, y, x, 0].item() + 1) / 2 * width - 0.5
        row = (grids[plane, y, x, 1].item() + 1) / 2 * height - 0.5
        scale = depth / (depth + travel)
        assert abs(column - (31.5 + (x - 31.5) * scale)) < 1e-3 and abs(row - (19.5 + (y - 19.5) * scale)) < 1e-3
    # The focus of expansion maps onto itself at every plane; every pixel of a forward motion is
    # seen by the camera behind (it sees more), but not by one ahead whose view the pixel leaves.
    assert seen.all()
    _, ahead = plane_grids(k, np.eye(3), np.array([0.0, 0.0, -travel]), depths, height, width)
    assert ahead[19, 31] and not ahead[0, 0]


def test_a_view_with_no_weight_changes_nothing() -> None:
    model, _ = load_checkpoint(DEFAULT_CHECKPOINT)
    torch.manual_seed(0)
    left, right = torch.rand(1, 8, 10, 16), torch.rand(1, 8, 10, 16)
    disparity = torch.linspace(0.5, 6.0, 12)[None]
    values = torch.linspace(2.0, 40.0, 12)[None]
    base = model.coarse(left, right, disparity, values, (20, 32))
    viewed = ViewedCoarse(model.coarse)
    grids, seen = plane_grids(np.array([[10.0, 0, 7.5], [0, 10.0, 4.5], [0, 0, 1]]), np.eye(3),
                              np.array([0.0, 0.0, 2.0]), np.linspace(2.0, 40.0, 12), 10, 16)
    viewed.views = [(torch.rand(1, 8, 10, 16), grids, seen)]
    with torch.inference_mode():
        torch.testing.assert_close(viewed(left, right, disparity, values, (20, 32)).value, base.value.detach())
        viewed.weight = 1.0
        moved = viewed(left, right, disparity, values, (20, 32)).value
    # With a weight the view's scores move the depth where the view sees the pixel.
    assert (moved - base.value.detach()).abs().amax() > 1e-3
