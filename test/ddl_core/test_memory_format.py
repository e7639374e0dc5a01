"""The memory format is chosen by measurement: alternate, drop the warm-ups, keep the faster."""
from __future__ import annotations

import numpy as np
import pytest

from ddl_core.checkpoint import DEFAULT_CHECKPOINT
from ddl_core.data.synthetic import DRIVINGSTEREO_HALF, render_random_pair
from ddl_core.inference import DepthEstimator
from ddl_core.memory_format import FormatChooser


def test_auto_alternates_then_keeps_the_faster() -> None:
    chooser = FormatChooser('auto', trials=2)
    seen = []
    # channels-last slow only in its warm-up, NCHW always 0.5 s: channels-last wins.
    durations = {'channels_last': iter([9.0, 0.4, 0.45]), 'contiguous': iter([0.5, 0.5, 0.5])}
    while chooser.chosen is None:
        name = chooser.next()
        seen.append(name)
        chooser.record(name, next(durations[name]))
    assert seen == ['channels_last', 'contiguous'] * 3
    assert chooser.chosen == 'channels_last' and chooser.next() == 'channels_last'
    chooser.record('contiguous', 0.01)            # settled: later runs change nothing
    assert chooser.in_use == 'channels_last'
    other = FormatChooser('auto', trials=1)
    for name, seconds in (('channels_last', 1.0), ('contiguous', 1.0), ('channels_last', 0.6), ('contiguous', 0.5)):
        assert other.next() == name and other.in_use == 'auto (measuring)'
        other.record(name, seconds)
    assert other.chosen == 'contiguous'
    assert FormatChooser('contiguous').next() == 'contiguous'
    with pytest.raises(ValueError, match='memory_format'):
        FormatChooser('nhwc')


def test_the_estimator_gives_the_same_depth_in_either_format() -> None:
    camera = DRIVINGSTEREO_HALF.resized(320, 160)
    sample = render_random_pair(3, camera)
    depths = {}
    for memory_format in ('channels_last', 'contiguous'):
        estimator = DepthEstimator.from_checkpoint(DEFAULT_CHECKPOINT, memory_format=memory_format)
        depths[memory_format] = estimator.predict(sample.left, sample.right, camera).depth
        assert estimator.memory_format_in_use == memory_format
    both = np.isfinite(depths['channels_last']) & np.isfinite(depths['contiguous'])
    assert both.mean() > 0.5
    assert np.abs(depths['channels_last'] - depths['contiguous'])[both].max() < 1e-2
    assert np.median(np.abs(depths['channels_last'] - depths['contiguous'])[both]) < 1e-4
    # The threads fixed: the format is measured from the first frame (auto threads come first).
    auto = DepthEstimator.from_checkpoint(DEFAULT_CHECKPOINT, memory_format='auto', num_threads=1)
    for _ in range(6):
        auto.predict(sample.left, sample.right, camera)
    assert auto.memory_format_in_use in ('channels_last', 'contiguous')
