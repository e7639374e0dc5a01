"""The disparities a classical matcher searches for a depth range: one function decides them.

In-image disparity is ``x_l - x_r = fB / Z + (cx_l - cx_r)``, so the range [min_depth, max_depth]
is the window [fB / max_depth + offset, fB / min_depth + offset]. Searching "from infinity" (from
the offset alone) instead searches candidates no point in the range can have; when ``cx_r > cx_l``
(a verged or shifted rig, a Middlebury crop) they are *negative* and fall outside the right image
near its right border, where OpenCV then leaves pixels unmatched (a real pair with a 135 px offset:
32 % of its right third matched from -135 px, 84 % from -16). Every SGBM call in the project takes
its window from ``search_window``: the hints, the adaptation proxies, the benchmarks' baselines,
the demos.

OpenCV's StereoSGBM searches ``minDisparity .. minDisparity + numDisparities - 1`` (a multiple of
16) and fails to allocate (a size_t underflow) when that end or the count exceeds the image width;
a pixel x can only match a disparity <= x, so no disparity beyond ``width - 1`` can match anywhere.
The window is clamped there, and ``SearchWindow.unseen`` says what part of the range that loses.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from ddl_core.geometry import StereoCamera

__all__ = ['FAR_MARGIN', 'NEAR_MARGIN', 'SearchWindow', 'multiple_of_16', 'search_window']

#: px searched beyond the far end of the range: SGBM fits no sub-pixel parabola at a window's
#: first disparity, the sub-pixel phases shift matches by up to 1 px, and the hints clamp a match
#: within ``ddl_core.guidance.RANGE_TOLERANCE`` beyond an end to it.
FAR_MARGIN = 2
#: px searched beyond the near end, for the same reasons (rounding to 16 usually adds more).
NEAR_MARGIN = 1


@dataclass(frozen=True)
class SearchWindow:
    """Disparities ``min_disparity .. min_disparity + num_disparities - 1`` (px, x_l - x_r), for an
    image ``width`` px wide; ``unseen``: the part of the depth range the image cannot match (a
    sentence), or None."""

    min_disparity: int
    num_disparities: int
    width: int
    unseen: str | None = None

    def __post_init__(self) -> None:
        if self.num_disparities <= 0 or self.num_disparities % 16:
            raise ValueError(f'num_disparities must be a positive multiple of 16, got {self.num_disparities}')
        if self.width < 16:
            raise ValueError(f'the image must be at least 16 px wide, got {self.width}')
        if self.min_disparity <= -self.width:
            raise ValueError(f'min_disparity {self.min_disparity} px leaves every match outside a {self.width}-px image')

    @property
    def max_disparity(self) -> int:
        return self.min_disparity + self.num_disparities - 1

    def pad_columns(self, *, pad: bool = True) -> int:
        """Columns replicated on the left of both images so that OpenCV matches the first columns
        too (it leaves x < min_disparity + num_disparities unmatched); 0 without ``pad``."""
        return max(0, self.min_disparity + self.num_disparities) if pad else 0

    def right_pad_columns(self, *, pad: bool = True) -> int:
        """Columns replicated on the right: with a negative ``min_disparity`` OpenCV leaves the last
        -min_disparity columns unmatched (x >= width + min_disparity); 0 without ``pad``."""
        return max(0, -self.min_disparity) if pad else 0

    def fits(self, *, pad: bool) -> bool:
        """Whether OpenCV can run this window on the (padded) image without failing: it needs
        num_disparities and min_disparity + num_disparities below the width (OpenCV 5.1, measured)."""
        width = self.width + self.pad_columns(pad=pad) + self.right_pad_columns(pad=pad)
        return self.num_disparities < width and self.min_disparity + self.num_disparities < width

    def band(self, count: int) -> SearchWindow:
        """The first ``count`` disparities of this window (from its far end)."""
        return SearchWindow(self.min_disparity, min(count, self.num_disparities), self.width)


def multiple_of_16(count: int) -> int:
    """The smallest multiple of 16 (OpenCV's unit of numDisparities), at least 16, that holds ``count``."""
    return max(16, int(math.ceil(count / 16.0)) * 16)


def search_window(camera: StereoCamera, *, min_depth: float, max_depth: float, pad: bool = True,
                  far_margin: int = FAR_MARGIN) -> SearchWindow:
    """The window for [min_depth, max_depth] on ``camera``'s images: from floor(disparity(max_depth))
    - ``far_margin`` to ceil(disparity(min_depth)) + 1, rounded up to a multiple of 16 on the near
    side, for any principal-point offset (sign and size).

    Clamped to what the image can hold: no disparity beyond ``width - 1`` (and, unpadded, none whose
    window end passes the width: OpenCV's limit); what that loses of the range is ``unseen``.
    Raises ValueError when not even the far end can be matched (``ddl_core.geometry.range_problem``
    says why in the node).
    """
    if not 0 < min_depth < max_depth:
        raise ValueError(f'need 0 < min_depth < max_depth, got {min_depth}, {max_depth}')
    width = camera.width
    far = float(camera.depth_to_disparity(max_depth))
    near = float(camera.depth_to_disparity(min_depth))
    if far >= width:        # as ddl_core.geometry.range_problem: no pixel can match the far end
        raise ValueError(f'{max_depth:g} m is {far:.4g} px of disparity, beyond a {width}-px image')
    low = min(max(math.floor(far) - far_margin, -(width - 16)), width - 17)
    high = min(math.ceil(near) + NEAR_MARGIN, width - 1)
    count = multiple_of_16(high - low + 1)
    if not pad:       # OpenCV needs num_disparities < width and min_disparity + num_disparities < width
        count = min(count, max(16, (min(width, width - low) - 1) // 16 * 16))
        if low + count >= width:
            low = width - count - 1
    reach = min(low + count - 1, width - 1)          # no pixel matches a disparity beyond the width
    unseen = None
    if reach < near:
        nearest = camera.focal_baseline / (reach - camera.cx_offset) if reach > camera.cx_offset else math.inf
        unseen = (f'min_depth {min_depth:g} m is {near:.4g} px of disparity, more than a {width}-px image can match '
                  f'({"padded" if pad else "unpadded"}, up to {reach} px): depths nearer than {nearest:.3g} m '
                  'are not matched')
    return SearchWindow(low, count, width, unseen)
