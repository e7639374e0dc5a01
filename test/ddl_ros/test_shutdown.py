"""Ctrl-C and SIGTERM at any moment: exit 0, no traceback, no ERROR line (a real node process).

One SIGINT, two SIGINTs 30 ms apart (a terminal's Ctrl-C under ``ros2 launch``) and a SIGTERM, at
random moments from start-up (torch still importing) to frames flowing. ``DDL_SHUTDOWN_TRIES``
sets how many moments (default 4; the release check runs 20).
"""
from __future__ import annotations

import os
import random
import signal
import subprocess
import time
from pathlib import Path

import pytest
from graph_driver import ROOT, Driver, good_set

from ddl_ros.launching import node_command

#: These start processes or a ROS graph: ``pytest -m "not integration"`` skips them.
pytestmark = pytest.mark.integration

TRIES = int(os.environ.get('DDL_SHUTDOWN_TRIES', '4'))


@pytest.fixture(scope='module')
def driver(graph_driver: Driver) -> Driver:
    return graph_driver


def stop_at(driver: Driver, log: Path, delay: float, signals: list[int]) -> tuple[int, str]:
    """Start the node, feed it sets, send ``signals`` after ``delay`` s; (exit code, log)."""
    env = dict(os.environ, PYTHONUNBUFFERED='1')
    with log.open('w') as sink:
        process = subprocess.Popen(node_command(['num_threads:=1']), stdout=sink, stderr=subprocess.STDOUT,
                                   env=env, cwd=ROOT)
        try:
            deadline, stamp = time.monotonic() + delay, 1_000_000_000_000
            while time.monotonic() < deadline:
                driver.publish(*good_set(stamp))
                stamp += 100_000_000
                driver.wait_for(lambda: False, timeout=0.1)
            for index, signum in enumerate(signals):
                if index:
                    time.sleep(0.03)
                process.send_signal(signum)
            code = process.wait(timeout=30)
        finally:
            if process.poll() is None:
                process.kill()
                process.wait()
    return code, log.read_text()


@pytest.mark.parametrize('try_index', range(TRIES))
def test_signals_at_a_random_moment_end_cleanly(driver: Driver, tmp_path: Path, try_index: int) -> None:
    rng = random.Random(try_index)
    kinds = ([signal.SIGINT], [signal.SIGINT, signal.SIGINT], [signal.SIGTERM])
    signals = kinds[try_index % len(kinds)]
    delay = rng.uniform(0.2, 8.0) if try_index else 6.0        # the first try surely sees frames
    answered = len(driver.received['depth/image'])
    code, log = stop_at(driver, tmp_path / 'node.log', delay, signals)
    if try_index == 0:
        assert len(driver.received['depth/image']) > answered, f'no frame flowed before the signal:\n{log}'
    context = f'after {delay:.1f} s, signals {signals}; log:\n{log[-3000:]}'
    assert code == 0, context
    assert 'Traceback' not in log and '[ERROR]' not in log and 'terminate called' not in log, context
