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


#: How long the first try waits for a depth image before it gives up (a slow CI machine's first
#: frame, model load included, has taken more than 6 s).
FIRST_FRAME_TIMEOUT = 90.0


def stop_at(driver: Driver, log: Path, delay: float, signals: list[int], *,
            after_frame: bool = False) -> tuple[int, str]:
    """Start the node, feed it sets, send ``signals`` after ``delay`` s; (exit code, log).

    With ``after_frame``, the signals go once a depth image has come back (or after
    ``FIRST_FRAME_TIMEOUT`` s), so that the moment is surely one with frames flowing.
    """
    env = dict(os.environ, PYTHONUNBUFFERED='1')
    answered = len(driver.received['depth/image'])
    with log.open('w') as sink:
        process = subprocess.Popen(node_command(['num_threads:=1']), stdout=sink, stderr=subprocess.STDOUT,
                                   env=env, cwd=ROOT)
        try:
            deadline = time.monotonic() + (FIRST_FRAME_TIMEOUT if after_frame else delay)
            stamp = 1_000_000_000_000
            while time.monotonic() < deadline:
                if after_frame and len(driver.received['depth/image']) > answered:
                    break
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
    delay = rng.uniform(0.2, 8.0)
    answered = len(driver.received['depth/image'])
    # The first try signals once frames flow, whatever the machine's speed.
    code, log = stop_at(driver, tmp_path / 'node.log', delay, signals, after_frame=try_index == 0)
    if try_index == 0:
        assert len(driver.received['depth/image']) > answered, f'no frame flowed before the signal:\n{log}'
    moment = 'after the first frame' if try_index == 0 else f'after {delay:.1f} s'
    context = f'{moment}, signals {signals}; log:\n{log[-3000:]}'
    assert code == 0, context
    assert 'Traceback' not in log and '[ERROR]' not in log and 'terminate called' not in log, context
