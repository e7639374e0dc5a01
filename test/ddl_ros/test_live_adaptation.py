"""Live adaptation: steps in the background, hands weights to inference, saves; and in the node."""
from __future__ import annotations

import os
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from test_node_graph import ROOT, Driver, good_set

from ddl_core.adaptation import AdaptConfig
from ddl_core.checkpoint import DEFAULT_CHECKPOINT, load_checkpoint
from ddl_core.data.synthetic import DRIVINGSTEREO_HALF, render_random_pair
from ddl_core.inference import DepthEstimator
from ddl_ros.launching import node_command
from ddl_ros.live_adaptation import LiveAdaptation

#: These start processes or a ROS graph: ``pytest -m "not integration"`` skips them.
pytestmark = pytest.mark.integration

CAMERA = DRIVINGSTEREO_HALF.resized(320, 160)


def test_steps_in_the_background_swap_weights_and_save(tmp_path: Path) -> None:
    sample = render_random_pair(9, CAMERA)
    model, _ = load_checkpoint(DEFAULT_CHECKPOINT)
    estimator = DepthEstimator(model)
    before = estimator.predict(sample.left, sample.right, CAMERA).depth
    swapped: list[int] = []

    def on_weights(adapted) -> None:  # type: ignore[no-untyped-def]
        estimator.load_weights(adapted)
        swapped.append(1)
    live = LiveAdaptation(model, AdaptConfig(lr=5e-4, crop=(128, 256)), on_weights=on_weights,
                          save_path=tmp_path / 'live.pt', save_period_sec=3600, metadata={'source': 'test'})
    try:
        deadline = time.monotonic() + 60
        while len(swapped) < 3 and time.monotonic() < deadline:
            started = time.perf_counter()
            live.offer(sample.left, sample.right, CAMERA)
            assert time.perf_counter() - started < 0.05        # offering never waits on a step
            time.sleep(0.05)
        assert live.steps >= 3 and len(swapped) >= 3 and live.errors == 0
    finally:
        live.stop()
    after = estimator.predict(sample.left, sample.right, CAMERA).depth
    assert not np.allclose(np.nan_to_num(after), np.nan_to_num(before))   # inference runs the new weights
    _, metadata = load_checkpoint(tmp_path / 'live.pt')
    assert metadata['adaptation_steps'] == live.steps and metadata['source'] == 'test'
    # Nothing adapted, nothing written: a save never records unchanged weights as adapted.
    idle = LiveAdaptation(model, AdaptConfig(), on_weights=on_weights, save_path=tmp_path / 'idle.pt',
                          save_period_sec=3600.0)
    assert idle.save() is None                 # the periodic save calls this: nothing adapted, nothing written
    idle.stop()                                # and stopping saves too
    assert idle.saves == 0 and not (tmp_path / 'idle.pt').exists()


def test_node_with_adaptation_keeps_publishing_reports_steps_and_writes_weights(tmp_path: Path) -> None:
    weights = tmp_path / 'adapted.pt'
    command = node_command(['num_threads:=1', 'adaptation.enabled:=true', 'adaptation.every_n_sets:=1',
                            'adaptation.crop_height:=128', 'adaptation.crop_width:=256',
                            f'adaptation.save_path:={weights}', 'adaptation.save_period_sec:=2.0'])
    log = tmp_path / 'node.log'
    with log.open('w') as sink:
        process = subprocess.Popen(command, stdout=sink, stderr=subprocess.STDOUT, cwd=ROOT,
                                   env=dict(os.environ, PYTHONUNBUFFERED='1'))
    driver = Driver()
    try:
        assert driver.wait_for(lambda: all(p.get_subscription_count() for p in driver.pubs.values()), timeout=60), \
            log.read_text()
        stamp = 5_000_000_000_000
        answered = 0
        deadline = time.monotonic() + 120

        def steps() -> int:
            for array in reversed(driver.diagnostics):
                values = {kv.key: kv.value for kv in array.status[0].values}
                if 'adaptation_steps' in values:
                    return int(values['adaptation_steps'])
            return 0
        while time.monotonic() < deadline and (answered < 6 or steps() < 2 or not weights.is_file()):
            driver.publish(*good_set(stamp))
            if driver.wait_for(lambda stamp=stamp: stamp in driver.received['depth/image'], timeout=5.0):
                answered += 1
            stamp += 100_000_000
        assert answered >= 6, log.read_text()
        assert steps() >= 2, log.read_text()
        assert weights.is_file()
        _, metadata = load_checkpoint(weights)
        assert metadata['source'] == 'live' and metadata['adaptation_steps'] >= 1
    finally:
        driver.close()
        process.terminate()
        process.wait(timeout=30)
