"""The thread count is chosen by measurement, and measured again when load arrives or goes."""
from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from ddl_core.checkpoint import DEFAULT_CHECKPOINT
from ddl_core.data.synthetic import DRIVINGSTEREO_HALF, render_random_pair
from ddl_core.inference import DepthEstimator
from ddl_core.threads import ThreadChooser, available_cores, candidate_threads


def _run(chooser: ThreadChooser, seconds: Callable[[int], float], frames: int) -> list[int]:
    counts = []
    for _ in range(frames):
        count = chooser.next()
        chooser.record(count, seconds(count))
        counts.append(count)
    return counts


def test_idle_keeps_all_the_cores_and_load_drops_to_one() -> None:
    chooser = ThreadChooser(None, candidates=(2, 1), trials=2, recheck=100)
    idle = {2: 0.30, 1: 0.38}.__getitem__
    # Each count's first frame is a warm-up; then two trials each, alternating, one thread first.
    assert _run(chooser, idle, 6) == [1, 1, 2, 2, 1, 2]
    assert chooser.chosen == 2 and chooser.in_use == 'auto: 2'
    assert chooser.medians() == {2: 0.30, 1: 0.38}
    # A process at a higher priority takes a core: two threads collapse (measured: 2.8 s against
    # 0.35 s with one). Three slow frames (the window) start a measurement, in which the first
    # frame with one thread ends the two-thread trials.
    loaded = {2: 2.8, 1: 0.35}.__getitem__
    counts = _run(chooser, loaded, 6)
    assert counts == [2, 2, 2, 1, 1, 1]
    assert chooser.chosen == 1 and chooser.reason == 'frame time x9.3' and chooser.measurements == 2
    # The load goes: one thread is no slower than before, so only the periodic check finds two
    # again, 100 frames after the choice (one of them above), with two frames of two threads.
    assert _run(chooser, idle, 99) == [1] * 99
    assert chooser.reason == 'periodic' and chooser.chosen is None
    assert _run(chooser, idle, 2) == [2, 2] and chooser.chosen == 2


def test_a_check_under_a_lasting_load_costs_one_slow_frame_and_backs_off() -> None:
    chooser = ThreadChooser(None, candidates=(2, 1), recheck=10, max_recheck=40)
    loaded = {2: 2.8, 1: 0.35}.__getitem__
    # From the start: one thread's warm-up and trial, then two threads' warm-up, slow enough that
    # it is out without a trial: one slow frame.
    assert _run(chooser, loaded, 4) == [1, 1, 2, 1]
    assert chooser.chosen == 1
    slow_frames = []
    for _ in range(4):
        counts = _run(chooser, loaded, chooser.recheck + 1)
        slow_frames.append(counts.count(2))
        assert chooser.chosen == 1 and chooser.reason == 'periodic'
    assert slow_frames == [1, 1, 1, 1]
    assert chooser.recheck == 40                  # 10 -> 20 -> 40 (its cap): each check kept one thread


def test_a_fixed_count_and_bad_values() -> None:
    fixed = ThreadChooser(3)
    assert _run(fixed, lambda count: 9.0, 5) == [3] * 5 and fixed.in_use == '3'
    fixed.reset()
    assert fixed.next() == 3
    with pytest.raises(ValueError, match='threads'):
        ThreadChooser(0)
    with pytest.raises(ValueError, match='jump'):
        ThreadChooser(None, candidates=(2, 1), jump=1.0)
    assert candidate_threads(16) == (16, 8, 4, 2, 1) and candidate_threads(3) == (3, 1)
    assert candidate_threads(1) == (1,)


def test_available_cores_follow_affinity_and_the_cgroup_quota(tmp_path: Path) -> None:
    affinity = len(os.sched_getaffinity(0))
    (tmp_path / 'cpu.max').write_text('max 100000\n')
    assert available_cores(cgroup_root=tmp_path) == affinity
    (tmp_path / 'cpu.max').write_text('50000 100000\n')       # docker --cpus 0.5
    assert available_cores(cgroup_root=tmp_path) == 1
    (tmp_path / 'cpu.max').unlink()
    (tmp_path / 'cpu').mkdir()
    (tmp_path / 'cpu' / 'cpu.cfs_quota_us').write_text('150000\n')     # cgroup v1, 1.5 CPUs
    (tmp_path / 'cpu' / 'cpu.cfs_period_us').write_text('100000\n')
    assert available_cores(cgroup_root=tmp_path) == min(affinity, 2)
    assert available_cores(cgroup_root=tmp_path / 'none') == affinity


def test_the_estimator_sets_the_count_it_measures() -> None:
    camera = DRIVINGSTEREO_HALF.resized(320, 160)
    sample = render_random_pair(3, camera)
    torch_before, cv_before = torch.get_num_threads(), cv2.getNumThreads()
    try:
        fixed = DepthEstimator.from_checkpoint(DEFAULT_CHECKPOINT, num_threads=1, memory_format='contiguous')
        torch.set_num_threads(2)
        one = fixed.predict(sample.left, sample.right, camera).depth
        assert torch.get_num_threads() == 1 and cv2.getNumThreads() == 1 and fixed.threads_in_use == '1'
        auto = DepthEstimator.from_checkpoint(DEFAULT_CHECKPOINT, memory_format='contiguous')
        auto.threads = ThreadChooser(None, candidates=(2, 1))
        seen = set()
        for _ in range(6):
            expected = auto.threads.next()
            depth = auto.predict(sample.left, sample.right, camera).depth
            seen.add(expected)
            # Each frame runs at the count the chooser asked for, in torch and OpenCV alike.
            assert torch.get_num_threads() == expected and cv2.getNumThreads() == expected
            # The same depth whatever the count.
            np.testing.assert_allclose(depth, one, atol=1e-3, equal_nan=True)
        assert seen == {2, 1} and auto.threads.chosen in (2, 1)
        assert auto.threads_in_use == f'auto: {auto.threads.chosen}'
        # The last trial may have been the other count; the frame after the choice runs the chosen one.
        auto.predict(sample.left, sample.right, camera)
        assert torch.get_num_threads() == auto.threads.chosen == cv2.getNumThreads()
        # Another mode, another amount of work a frame: measured again.
        auto.settings = auto.with_changes(input_scale=0.25)
        auto.predict(sample.left, sample.right, camera)
        assert auto.threads.reason == 'settings changed' and auto.threads.chosen is None
    finally:
        torch.set_num_threads(torch_before)
        cv2.setNumThreads(cv_before)


def test_the_threads_are_measured_before_the_memory_format() -> None:
    # A thread starved by another process costs a frame many times over, a memory format at most a
    # few tens of percent: the format is held, untimed, until the count is chosen, then measured
    # with the threads staying put.
    camera = DRIVINGSTEREO_HALF.resized(320, 160)
    sample = render_random_pair(3, camera)
    torch_before, cv_before = torch.get_num_threads(), cv2.getNumThreads()
    try:
        auto = DepthEstimator.from_checkpoint(DEFAULT_CHECKPOINT, memory_format='auto')
        auto.threads = ThreadChooser(None, candidates=(2, 1))
        for _ in range(12):
            if auto.threads.chosen is not None:
                break
            auto.predict(sample.left, sample.right, camera)
            assert auto.formats.chosen is None and not any(auto.formats.durations.values())
        chosen = auto.threads.chosen
        assert chosen in (2, 1)
        for _ in range(6):
            auto.predict(sample.left, sample.right, camera)
            assert torch.get_num_threads() == chosen
        assert auto.formats.chosen in ('channels_last', 'contiguous')
        assert auto.threads.measurements == 1 and auto.threads.chosen == chosen
    finally:
        torch.set_num_threads(torch_before)
        cv2.setNumThreads(cv_before)
