from __future__ import annotations

import pytest

from ddl_ros.sync import SLOTS, StereoSynchronizer

MS = 1_000_000


def feed(sync: StereoSynchronizer, stamp: int, slots=SLOTS, offsets=None):
    result = None
    for slot in slots:
        stamp_here = stamp + (offsets or {}).get(slot, 0)
        got = sync.add(slot, stamp_here, f'{slot}@{stamp_here}')
        result = got or result
    return result


def test_exact_pairs_all_four_topics() -> None:
    sync = StereoSynchronizer()
    assert sync.add('left', 100, 'L') is None
    assert sync.add('right', 100, 'R') is None
    assert sync.add('left_info', 100, 'LI') is None
    out = sync.add('right_info', 100, 'RI')
    assert out is not None and (out.stamp, out.left, out.right, out.left_info, out.right_info) == (100, 'L', 'R', 'LI', 'RI')
    assert sync.emitted == 1 and sum(sync.dropped.values()) == 0
    assert sync.pending() == dict.fromkeys(SLOTS, 0)


def test_exact_does_not_pair_different_stamps() -> None:
    sync = StereoSynchronizer()
    assert feed(sync, 100, offsets={'right': 1}) is None
    assert sync.emitted == 0


def test_out_of_order_arrival_and_older_sets_dropped() -> None:
    sync = StereoSynchronizer(queue_size=5)
    feed(sync, 100, slots=('left', 'right', 'left_info'))       # incomplete set at 100
    out = feed(sync, 200)                                       # complete set at 200
    assert out is not None and out.stamp == 200
    assert sync.dropped['unmatched'] == 3                       # the three at 100
    assert sync.add('right_info', 100, 'late') is None          # arrives after 200 was emitted
    assert sync.dropped['stale'] == 1
    # A newer set whose messages arrive in any order.
    for slot in reversed(SLOTS):
        out = sync.add(slot, 300, slot)
    assert out is not None and out.stamp == 300


def test_duplicate_stamps_keep_the_newest() -> None:
    sync = StereoSynchronizer()
    sync.add('left', 100, 'first')
    sync.add('left', 100, 'second')
    assert sync.dropped['duplicate_stamp'] == 1
    out = feed(sync, 100, slots=SLOTS[1:])
    assert out is not None and out.left == 'second'


def test_queue_overflow_evicts_the_oldest() -> None:
    sync = StereoSynchronizer(queue_size=2)
    for stamp in (1, 2, 3):
        sync.add('left', stamp, stamp)
    assert sync.dropped['queue_overflow'] == 1
    assert feed(sync, 1, slots=SLOTS[1:]) is None               # stamp 1 was evicted
    out = feed(sync, 3, slots=SLOTS[1:])
    assert out is not None and out.stamp == 3


def test_approximate_within_tolerance_and_edges() -> None:
    sync = StereoSynchronizer(approximate=True, tolerance_sec=0.005)
    out = feed(sync, 1000 * MS, offsets={'right': 5 * MS, 'left_info': -5 * MS, 'right_info': 2 * MS})
    assert out is not None and out.stamp == 1000 * MS       # exactly at the tolerance: paired
    assert out.right == f'right@{1005 * MS}'
    assert feed(sync, 2000 * MS, offsets={'right': 5 * MS + 1}) is None   # 1 ns beyond: not paired
    exact = StereoSynchronizer()
    assert feed(exact, 1000 * MS, offsets={'right': 1}) is None


def test_approximate_picks_the_nearest_candidate() -> None:
    sync = StereoSynchronizer(approximate=True, tolerance_sec=0.02)
    sync.add('right', 990 * MS, 'far')
    sync.add('right', 1003 * MS, 'near')
    out = feed(sync, 1000 * MS, slots=('left', 'left_info', 'right_info'))
    assert out is not None and out.right == 'near'


def test_bad_arguments() -> None:
    with pytest.raises(ValueError, match='queue_size'):
        StereoSynchronizer(queue_size=0)
    with pytest.raises(ValueError, match='slot'):
        StereoSynchronizer().add('centre', 1, None)


def test_time_going_back_restarts_pairing_instead_of_dropping_forever() -> None:
    sync = StereoSynchronizer(jump_tolerance_sec=1.0)
    for stamp in (10_000 * MS, 10_100 * MS):
        assert feed(sync, stamp) is not None
    # Small reordering: stale, as before.
    assert feed(sync, 10_050 * MS) is None and sync.dropped['stale'] == 4 and sync.time_jumps == 0
    # The bag starts again (9.9 s back): a new timeline, every set pairs again.
    sync.add('left', 200 * MS, 'x')                      # a partial set queued before the jump arrives
    assert feed(sync, 100 * MS) is not None
    assert sync.time_jumps == 1
    assert feed(sync, 200 * MS) is not None
    assert sync.emitted == 4
    with pytest.raises(ValueError):
        StereoSynchronizer(jump_tolerance_sec=0.0)


def test_a_looped_replay_never_pairs_across_the_loop() -> None:
    """Issue 30: the next pass's first left image arrives before the last pass's right image and
    CameraInfos; those late ones must not pair with the next pass's messages of the same stamp."""
    sync = StereoSynchronizer(queue_size=5, jump_tolerance_sec=1.0)
    stamps = [i * 100 * MS for i in range(30)]            # 0.0 .. 2.9 s at 10 Hz
    emitted = []

    def add(slot: str, stamp: int, loop: int) -> None:
        got = sync.add(slot, stamp, (loop, slot))
        if got is not None:
            emitted.append((loop, got))

    for stamp in stamps[:-1]:
        for slot in SLOTS:
            add(slot, stamp, 1)
    add('left', stamps[-1], 1)                            # pass 1's last set, left only, then
    add('left', stamps[0], 2)                             # the loop restarts
    for slot in SLOTS[1:]:
        add(slot, stamps[-1], 1)                          # pass 1's late right and infos
    for slot in SLOTS[1:]:
        add(slot, stamps[0], 2)
    for stamp in stamps[1:]:
        for slot in SLOTS:
            add(slot, stamp, 2)
    second = [got for loop, got in emitted if loop == 2]
    assert [got.stamp for got in second] == stamps        # every set of the second pass, its own
    for got in second:
        assert {got.left[0], got.right[0], got.left_info[0], got.right_info[0]} == {2}
    assert sync.time_jumps == 1 and sync.dropped['before_time_jump'] == 3
    assert sync.dropped['stale'] == 0


def test_after_a_jump_the_new_timeline_may_reach_the_old_stamps() -> None:
    """A loop longer than the jump tolerance: once the new pass has caught up, its own stamps near
    where the old pass ended pair normally."""
    sync = StereoSynchronizer(jump_tolerance_sec=1.0)
    assert feed(sync, 5_000 * MS) is not None
    assert feed(sync, 0) is not None and sync.time_jumps == 1
    for stamp in range(100, 5_100, 100):
        assert feed(sync, stamp * MS) is not None, stamp
    assert sync.dropped['before_time_jump'] == 0


def test_a_loop_shorter_than_the_jump_tolerance_restarts_time() -> None:
    """Issue 43: a 10-frame bag looped at 10 Hz goes back only 0.9 s. Every topic going back, and
    going on from there, is a restart of time: each pass pairs again (its first set superseded by
    its second, which completes at the same moment), nothing of it is stale."""
    sync = StereoSynchronizer(jump_tolerance_sec=1.0)
    stamps = [1_000 * MS + i * 100 * MS for i in range(10)]
    emitted = []
    for _ in range(3):
        for stamp in stamps:
            got = feed(sync, stamp)
            if got is not None:
                emitted.append(got.stamp)
    assert sync.time_jumps == 2 and sync.dropped['stale'] == 0
    assert emitted == stamps + stamps[1:] + stamps[1:]
    assert sync.dropped['unmatched'] == 2 * 4          # each later pass's first set, superseded by its second


def test_a_late_set_or_a_second_publisher_stays_stale() -> None:
    """A whole set arriving late (every topic once behind, then on with newer stamps) and a second
    publisher on one topic replaying old stamps are not restarts of time."""
    sync = StereoSynchronizer(jump_tolerance_sec=1.0)
    for stamp in (1_000 * MS, 1_100 * MS, 1_200 * MS):
        assert feed(sync, stamp) is not None
    assert feed(sync, 1_150 * MS) is None                 # a late whole set
    assert feed(sync, 1_300 * MS) is not None and sync.time_jumps == 0 and sync.dropped['stale'] == 4
    for stamp in range(1_400, 2_000, 100):                # the right image has a second, older publisher
        sync.add('right', (stamp - 500) * MS, 'old')
        assert feed(sync, stamp * MS) is not None
    assert sync.time_jumps == 0 and sync.dropped['stale'] == 4 + 6
