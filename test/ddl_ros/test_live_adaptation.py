"""Live adaptation: steps in the background, hands weights to inference, saves; and in the node."""
from __future__ import annotations

import os
import re
import shlex
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch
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
    # The unguided network: its held-out score improves within a few steps here. A guided one is
    # scored with its hints withheld on the held-out tiles (ddl_core.adaptation.holdout), which
    # on this one synthetic pair takes 30-120 s of steps to beat: the mechanics are the same.
    sample = render_random_pair(9, CAMERA)
    model, _ = load_checkpoint(DEFAULT_CHECKPOINT.with_name('ddlnet_fast_unguided.pt'))
    with torch.no_grad():              # a network that has something to learn on this camera
        for parameter in model.refinement.parameters():
            parameter.mul_(0.5)
    estimator = DepthEstimator(model)
    before = estimator.predict(sample.left, sample.right, CAMERA).depth
    swapped: list[int] = []

    def on_weights(adapted) -> None:  # type: ignore[no-untyped-def]
        estimator.load_weights(adapted)
        swapped.append(1)
    live = LiveAdaptation(model, AdaptConfig(lr=5e-4, crop=(128, 256)), on_weights=on_weights,
                          save_path=tmp_path / 'live.pt', save_period_sec=3600, metadata={'source': 'test'},
                          validate_every=3)
    try:
        # Offering never waits on a step: with a step held inside (an event, not a stopwatch), an
        # offer still returns (issue 42: each offer within 0.05 s failed on a loaded machine).
        import threading
        entered, release = threading.Event(), threading.Event()
        real_step = live._step

        def held_step(*pair) -> None:  # type: ignore[no-untyped-def]
            entered.set()
            release.wait(60)
            real_step(*pair)
        live._step = held_step  # type: ignore[method-assign]
        live.offer(sample.left, sample.right, CAMERA)
        assert entered.wait(60)
        offered = threading.Thread(target=live.offer, args=(sample.left, sample.right, CAMERA))
        offered.start()
        offered.join(timeout=30)            # would hang while the step holds its lock, were it to wait
        assert not offered.is_alive() and not release.is_set()
        live._step = real_step  # type: ignore[method-assign]
        release.set()
        deadline = time.monotonic() + 90
        while not swapped and time.monotonic() < deadline:
            live.offer(sample.left, sample.right, CAMERA)
            time.sleep(0.05)
        assert live.steps >= 3 and swapped and live.kept == len(swapped) and live.errors == 0
        assert np.isfinite(live.held_out_error)
    finally:
        live.stop()
    after = estimator.predict(sample.left, sample.right, CAMERA).depth
    assert not np.allclose(np.nan_to_num(after), np.nan_to_num(before))   # inference runs the new weights
    _, metadata = load_checkpoint(tmp_path / 'live.pt')
    assert metadata['adaptation_steps'] == live.steps and metadata['source'] == 'test'
    assert metadata['validations_kept'] == live.kept
    # Nothing adapted, nothing written: a save never records unchanged weights as adapted.
    idle = LiveAdaptation(model, AdaptConfig(), on_weights=on_weights, save_path=tmp_path / 'idle.pt',
                          save_period_sec=3600.0)
    assert idle.save() is None                 # the periodic save calls this: nothing adapted, nothing written
    idle.stop()                                # and stopping saves too
    assert idle.saves == 0 and not (tmp_path / 'idle.pt').exists()


def test_weights_that_do_worse_on_the_held_out_labels_never_reach_inference(tmp_path: Path) -> None:
    sample = render_random_pair(9, CAMERA)
    model, _ = load_checkpoint(DEFAULT_CHECKPOINT)
    swapped: list[int] = []
    verdicts: list[tuple[bool, float, float]] = []
    # A learning rate far too high: every step makes the network worse.
    live = LiveAdaptation(model, AdaptConfig(lr=5e-2, crop=(128, 256), divergence_factor=1e9),
                          on_weights=lambda adapted: swapped.append(1), save_path=tmp_path / 'worse.pt',
                          validate_every=2, on_verdict=lambda *verdict: verdicts.append(verdict))
    try:
        for _ in range(12):                # the thread idles (nothing offered): step here, in order
            live.step(sample.left, sample.right, CAMERA)
            if live.rejected >= 2:
                break
    finally:
        live.stop()
    assert live.rejected == 2 and live.kept == 0 and not swapped
    assert all(not kept and candidate > current for kept, current, candidate in verdicts)
    assert live.held_out_error == pytest.approx(verdicts[-1][1])           # the running weights' error
    assert not (tmp_path / 'worse.pt').exists()                            # nothing better to save
    published = dict(live.published.state_dict())
    original, _ = load_checkpoint(DEFAULT_CHECKPOINT)
    assert all(torch.equal(value, original.state_dict()[key]) for key, value in published.items())


def start_node(command: list[str], *, cwd: Path, log: Path) -> tuple[subprocess.Popen, Driver]:  # type: ignore[type-arg]
    """The node as its own process (output to ``log``) and a driver once the node listens."""
    with log.open('w') as sink:
        process = subprocess.Popen(command, stdout=sink, stderr=subprocess.STDOUT, cwd=cwd,
                                   env=dict(os.environ, PYTHONUNBUFFERED='1'))
    driver = Driver()
    if not driver.wait_for(lambda: all(p.get_subscription_count() for p in driver.pubs.values()), timeout=60):
        driver.close()
        process.terminate()
        raise AssertionError(log.read_text())
    return process, driver


def diagnostic(driver: Driver, key: str) -> int:
    """The newest value of an integer diagnostics key (0 before the node published it)."""
    for array in reversed(driver.diagnostics):
        values = {kv.key: kv.value for kv in array.status[0].values}
        if key in values:
            return int(values[key])
    return 0


def test_node_with_adaptation_keeps_publishing_reports_steps_and_writes_weights(tmp_path: Path) -> None:
    weights = tmp_path / 'adapted.pt'
    command = node_command(['num_threads:=1', 'adaptation.enabled:=true', 'adaptation.every_n_sets:=1',
                            'adaptation.crop_height:=128', 'adaptation.crop_width:=256', 'adaptation.validate_every:=2',
                            f'adaptation.save_path:={weights}', 'adaptation.save_period_sec:=2.0'])
    log = tmp_path / 'node.log'
    process, driver = start_node(command, cwd=ROOT, log=log)
    try:
        stamp = 5_000_000_000_000
        answered = 0
        deadline = time.monotonic() + 120

        def validations() -> int:
            return diagnostic(driver, 'adaptation_kept') + diagnostic(driver, 'adaptation_rejected')
        while time.monotonic() < deadline and (answered < 6 or diagnostic(driver, 'adaptation_steps') < 2
                                               or validations() < 1):
            driver.publish(*good_set(stamp))
            if driver.wait_for(lambda stamp=stamp: stamp in driver.received['depth/image'], timeout=5.0):
                answered += 1
            stamp += 100_000_000
        assert answered >= 6, log.read_text()
        assert diagnostic(driver, 'adaptation_steps') >= 2 and validations() >= 1, log.read_text()
        assert 'adapted weights' in log.read_text()          # each validation's verdict is logged
        # Whichever the validations said: kept weights are saved (with their provenance); weights
        # that were only ever rejected are not (nothing better than the shipped ones to save).
        if diagnostic(driver, 'adaptation_kept'):
            assert driver.wait_for(weights.is_file, timeout=10.0)
            _, metadata = load_checkpoint(weights)
            assert metadata['source'] == 'live' and metadata['adaptation_steps'] >= 1
        else:
            assert diagnostic(driver, 'adaptation_rejected') >= 1
            time.sleep(3.0)                      # longer than adaptation.save_period_sec
            assert not weights.exists() or diagnostic(driver, 'adaptation_kept') >= 1
    finally:
        driver.close()
        process.terminate()
        process.wait(timeout=30)


def test_the_documented_live_adaptation_command_runs(tmp_path: Path) -> None:
    """docs/node.md's live-adaptation command, as written (from a folder of its own: out/live.pt)."""
    text = re.sub(r'\\\n\s*', ' ', (ROOT / 'docs' / 'node.md').read_text())
    found = [m.group(0) for m in re.finditer(r'\.venv/bin/python -m ddl_ros\.node_main [^\n`]*', text)
             if 'adaptation.enabled:=true' in m.group(0)]
    assert len(found) == 1, found
    argv = shlex.split(found[0])
    assert argv[0] == '.venv/bin/python'
    shutil.copytree(ROOT / 'config', tmp_path / 'config')
    log = tmp_path / 'node.log'
    process, driver = start_node([sys.executable, *argv[1:]], cwd=tmp_path, log=log)
    try:
        stamp = 7_000_000_000_000
        answered = 0
        # Sets answered while it adapts (each waited for in turn; the caps only end a hung node:
        # a loaded machine answers slower, not fewer).
        deadline = time.monotonic() + 240
        while time.monotonic() < deadline and answered < 6:
            driver.publish(*good_set(stamp))
            if driver.wait_for(lambda stamp=stamp: stamp in driver.received['depth/image'], timeout=20.0):
                answered += 1
            stamp += 100_000_000
        assert answered >= 6, log.read_text()
        assert driver.wait_for(lambda: diagnostic(driver, 'adaptation_steps') >= 1, timeout=30.0), log.read_text()
    finally:
        driver.close()
        process.send_signal(signal.SIGINT)
        code = process.wait(timeout=60)
    assert code == 0, log.read_text()
