"""The adaptation losses on hand-made and rendered cases."""
from __future__ import annotations

import numpy as np
import torch

from ddl_core.adaptation import (
    edge_aware_smoothness,
    occlusion_mask,
    photometric_loss,
    proxy_label_loss,
    warp_right_to_left,
)
from ddl_core.data.synthetic import DRIVINGSTEREO_HALF, render_random_pair

CAMERA = DRIVINGSTEREO_HALF.resized(440, 200)


def tensors(sample):  # type: ignore[no-untyped-def]
    def image(array: np.ndarray) -> torch.Tensor:
        return torch.from_numpy(array).permute(2, 0, 1)[None].float() / 255.0
    depth = torch.from_numpy(np.nan_to_num(sample.depth, nan=1000.0))[None]
    return (image(sample.left), image(sample.right), depth,
            torch.tensor([CAMERA.focal_baseline]), torch.tensor([CAMERA.cx_offset]))


def test_true_depth_reconstructs_the_left_view_and_a_wrong_one_does_not() -> None:
    left, right, depth, fb, offset = tensors(render_random_pair(5, CAMERA, noise_std=0.0))
    correct, mask = photometric_loss(left, right, depth, fb, offset)
    wrong, _ = photometric_loss(left, right, depth * 1.3, fb, offset)
    assert mask.float().mean() > 0.6
    assert correct < 0.05
    assert wrong > 2.5 * correct


def test_pixels_whose_match_leaves_the_right_image_are_masked() -> None:
    left = torch.rand(1, 3, 4, 10)
    depth = torch.full((1, 4, 10), 2.0)          # disparity 3 px with fB = 6
    warped, in_view = warp_right_to_left(left, depth, torch.tensor([6.0]), torch.tensor([0.0]))
    assert not in_view[..., :3].any() and in_view[..., 3:].all()
    torch.testing.assert_close(warped[..., 3:], left[..., :7])
    _, mask = photometric_loss(left, left, depth, torch.tensor([6.0]), torch.tensor([0.0]))
    assert not mask[..., :3].any()


def test_occluded_pixels_are_masked() -> None:
    # Background at disparity 1, a near box at columns 5-7 with disparity 4: the box lands on
    # right columns 1-3, hiding the background pixels that would land there (left columns 2-4).
    disparity = torch.ones(1, 1, 12)
    disparity[..., 5:8] = 4.0
    depth = 12.0 / disparity
    visible = occlusion_mask(depth, torch.tensor([12.0]), torch.tensor([0.0]))[0, 0]
    assert not visible[2:5].any()
    assert visible[5:8].all() and visible[8:].all() and visible[:2].all()


def test_proxy_loss_counts_only_confident_pixels() -> None:
    depth = torch.tensor([[[1.0, 2.0, 3.0]]], requires_grad=True)
    proxy = torch.tensor([[[1.5, float('nan'), 13.0]]])
    confidence = torch.tensor([[[1.0, 1.0, 0.0]]])
    loss = proxy_label_loss(depth, proxy, confidence)
    assert loss.item() == 0.5
    loss.backward()
    assert depth.grad is not None and depth.grad[0, 0, 1] == 0 and depth.grad[0, 0, 2] == 0


def test_smoothness_is_zero_for_flat_depth_and_weaker_across_image_edges() -> None:
    image = torch.zeros(1, 3, 8, 8)
    assert edge_aware_smoothness(torch.full((1, 8, 8), 3.0), image) == 0
    step = torch.full((1, 8, 8), 3.0)
    step[..., 4:] = 6.0
    plain = edge_aware_smoothness(step, image)
    edged = image.clone()
    edged[..., 4:] = 1.0                       # the depth edge sits on an image edge
    assert edge_aware_smoothness(step, edged) < 0.1 * plain
