"""bench.motion_sweep's joint sweep finds a textured wall's depth from stereo and a past view."""
from __future__ import annotations

import cv2
import numpy as np

from bench.motion_sweep import sweep


def test_the_sweep_finds_a_fronto_parallel_wall() -> None:
    rng = np.random.default_rng(3)
    width, height, focal, baseline, depth, travel = 192, 112, 220.0, 0.5, 40.0, 6.0
    k = np.array([[focal, 0.0, width / 2], [0.0, focal, height / 2], [0.0, 0.0, 1.0]])
    texture = cv2.resize(rng.integers(0, 256, (28, 48, 3), dtype=np.uint8), (width, height),
                         interpolation=cv2.INTER_CUBIC)
    normal = np.array([0.0, 0.0, 1.0])

    def seen_from(rotation: np.ndarray, translation: np.ndarray) -> np.ndarray:
        # The wall as a camera at x_view = R x + t sees it: the current image at the homography's
        # pixel (each view pixel v shows the current pixel H^-1 v).
        homography = k @ (rotation + np.outer(translation, normal) / depth) @ np.linalg.inv(k)
        return cv2.warpPerspective(texture, homography, (width, height), flags=cv2.INTER_LINEAR,
                                   borderMode=cv2.BORDER_REFLECT)
    right = (seen_from(np.eye(3), np.array([-baseline, 0.0, 0.0])), k, np.eye(3), np.array([-baseline, 0.0, 0.0]))
    past = (seen_from(np.eye(3), np.array([0.0, 0.0, travel])), k, np.eye(3), np.array([0.0, 0.0, travel]))
    found, ratio = sweep(texture, [right, past], k)
    inner = np.s_[16:-16, 16:-16]
    assert abs(float(np.median(found[inner])) / depth - 1.0) < 0.03
    assert np.mean(np.abs(found[inner] / depth - 1.0) < 0.05) > 0.9
    assert float(np.median(ratio[inner])) < 0.9               # unique: other planes cost clearly more
