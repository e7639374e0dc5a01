"""The node's process entry: signals recorded from the first line, ignored once the node has stopped."""
from __future__ import annotations

import signal
from collections.abc import Iterator

import pytest

from ddl_ros import node_main, stereo_depth_node


@pytest.fixture()
def restored_handlers() -> Iterator[None]:
    saved = {signum: signal.getsignal(signum) for signum in (signal.SIGINT, signal.SIGTERM)}
    yield
    for signum, handler in saved.items():
        signal.signal(signum, handler)


def test_signals_are_ignored_after_the_node_stops(monkeypatch: pytest.MonkeyPatch, restored_handlers: None) -> None:
    seen = {}

    def fake_main(argv: list[str], *, lifecycle: bool, stop) -> int:  # type: ignore[no-untyped-def]
        seen['handler'] = signal.getsignal(signal.SIGINT)
        signal.raise_signal(signal.SIGINT)          # recorded, not a KeyboardInterrupt
        seen['stopped'] = stop.is_set()
        return 0

    monkeypatch.setattr(stereo_depth_node, 'main', fake_main)
    assert node_main.main() == 0
    assert callable(seen['handler']) and seen['stopped']
    # Python's finalisation restores the default action of Python handlers; an ignored signal stays
    # ignored, so a second Ctrl-C while the process exits cannot kill it.
    assert signal.getsignal(signal.SIGINT) == signal.SIG_IGN
    assert signal.getsignal(signal.SIGTERM) == signal.SIG_IGN
