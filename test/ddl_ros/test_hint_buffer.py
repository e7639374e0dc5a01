from __future__ import annotations

from ddl_ros.hint_buffer import HintBuffer


def test_exact_and_approximate_pairing_and_age() -> None:
    exact = HintBuffer(capacity=3)
    exact.add(100, 'a', now=1.0)
    exact.add(200, 'b', now=2.0)
    assert exact.find(100) == 'a' and exact.find(150) is None
    assert exact.age(now=2.5) == 0.5 and HintBuffer().age() is None
    near = HintBuffer(capacity=3, tolerance_ns=30)
    for stamp, name in ((100, 'a'), (140, 'b'), (200, 'c'), (260, 'd')):    # 'a' falls out (capacity 3)
        near.add(stamp, name)
    assert near.find(125) == 'b'            # 15 ns away; 'a' is gone
    assert near.find(230) == 'd'            # a tie (30 ns each way): the newer
    assert near.find(300) is None
