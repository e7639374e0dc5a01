"""rosbag2 tools: DrivingStereo conversion, replay/record round trip, and the end-to-end job."""
from __future__ import annotations

import csv
import threading
from pathlib import Path

import numpy as np
import pytest
import rclpy
from drivingstereo_fixture import SEQ
from rclpy.context import Context

from ddl_core.metrics import depth_metrics
from ddl_ros.bag_cli import main as bag_main
from ddl_ros.bag_eval import evaluate_bags
from ddl_ros.bagtools import decode, decode_image, header_stamp, read_messages
from ddl_ros.conversions import camera_from_infos, depth_image_to_array, to_rgb8
from ddl_ros.graph import Recorder, replay
from ddl_ros.launching import run_pipeline

#: These start processes or a ROS graph: ``pytest -m "not integration"`` skips them.
pytestmark = pytest.mark.integration


def convert(tmp_path: Path, *extra: str) -> tuple[int, Path]:
    out = tmp_path / 'bag'
    code = bag_main(['convert-drivingstereo', str(tmp_path), '--sequence', SEQ, '--out', str(out),
                     '--calibration', str(tmp_path / 'calib.txt'), *extra])
    return code, out


def test_convert_drivingstereo(drivingstereo, tmp_path: Path) -> None:
    code, out = convert(tmp_path)
    assert code == 0
    messages = list(read_messages(out))
    by_topic: dict[str, list] = {}
    for message in messages:
        by_topic.setdefault(message.topic, []).append(decode(message))
    assert {k: len(v) for k, v in by_topic.items()} == {
        '/left/image_rect': 3, '/right/image_rect': 3, '/left/camera_info': 3, '/right/camera_info': 3,
        '/depth_gt': 3}
    right_info = by_topic['/right/camera_info'][0]
    assert -right_info.p[3] / right_info.p[0] == pytest.approx(0.5446, abs=1e-3)   # not twice it
    assert by_topic['/left/camera_info'][0].p[3] == 0.0
    depth = np.frombuffer(bytes(by_topic['/depth_gt'][1].data), np.float32).reshape(32, 64)
    assert depth[5, 7] == 12.5 and np.isnan(depth[0, 0])
    stamps = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in by_topic['/left/image_rect']]
    assert stamps == sorted(stamps) and len(set(stamps)) == 3
    assert by_topic['/left/image_rect'][0].encoding == 'rgb8'
    with_disparity = tmp_path / 'bag_disp'
    code, _ = convert(tmp_path, '--with-disparity', '--out', str(with_disparity))   # the last --out wins
    assert code == 0
    disparity = [decode(m) for m in read_messages(with_disparity, topics=['/disparity_gt'])]
    assert len(disparity) == 3
    values = np.frombuffer(bytes(disparity[0].data), np.float32).reshape(32, 64)
    assert values[5, 7] == 43.75 and np.isnan(values[0, 0])


def test_convert_bad_fixtures(drivingstereo, tmp_path: Path, capsys) -> None:
    folders = drivingstereo.folders
    missing = sorted(folders['right'].glob('*.jpg'))[1]
    missing.unlink()
    code, out = convert(tmp_path)
    assert code == 1 and missing.name in capsys.readouterr().err
    code, out = convert(tmp_path, '--skip-bad')
    assert code == 0 and 'skipped 1' in capsys.readouterr().out
    assert sum(1 for m in read_messages(out, topics=['/left/image_rect'])) == 2
    sorted(folders['depth'].glob('*.png'))[0].write_bytes(b'corrupt')
    code = bag_main(['convert-drivingstereo', str(tmp_path), '--sequence', SEQ, '--out', str(tmp_path / 'bag2'),
                     '--calibration', str(tmp_path / 'calib.txt'), '--skip-bad'])
    output = capsys.readouterr().out
    assert code == 0 and 'skipped 2' in output and 'corrupt PNG' in output


@pytest.fixture(scope='module')
def synthetic_bag(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp('synth') / 'bag'
    assert bag_main(['synth', '--frames', '4', '--out', str(out), '--width', '220', '--height', '100']) == 0
    return out


def test_replay_then_record_is_byte_identical(synthetic_bag: Path, tmp_path: Path) -> None:
    context = Context()
    rclpy.init(context=context)
    try:
        topics = ['/left/image_rect', '/right/camera_info', '/depth_gt']
        types = {m.topic: m.msgtype for m in read_messages(synthetic_bag, topics=topics)}
        recorder = Recorder(topics, context=context, types=types)
        done = threading.Event()
        thread = threading.Thread(target=lambda: (replay(synthetic_bag, rate=2.0, topics=topics, context=context),
                                                  done.set()))
        thread.start()
        recorder.spin(stop=done)
        recorder.spin(duration=1.0)
        thread.join()
        recorder.save(tmp_path / 'copy')
        recorder.close()
    finally:
        rclpy.try_shutdown(context=context)
    original = [(m.topic, m.rawdata) for m in read_messages(synthetic_bag, topics=topics)]
    copied = [(m.topic, m.rawdata) for m in read_messages(tmp_path / 'copy')]
    assert sorted(copied) == sorted(original)
    for topic in topics:   # and in order within each topic
        assert [d for t, d in copied if t == topic] == [d for t, d in original if t == topic]


def test_end_to_end_synth_node_replay_record_eval(synthetic_bag: Path, node_checkpoint: Path, tmp_path: Path) -> None:
    counts = run_pipeline(synthetic_bag, tmp_path / 'recorded', checkpoint=node_checkpoint, rate=0.5,
                          node_log=tmp_path / 'node.log', extra_parameters=('num_threads:=1',))
    result = evaluate_bags(tmp_path / 'recorded', synthetic_bag, tmp_path / 'eval')
    assert result.frames == counts['frames'] == 4
    assert result.received >= 1
    # Set by set, by the node's own count: every replayed frame became a set, and every set was
    # published (and recorded) or superseded by a newer one or failed with a counted error.
    node = result.node_counts
    assert node['sets_in'] == result.frames, node
    failed = sum(value for key, value in node.items() if key.startswith('dropped_error_'))
    assert node['published'] + node['dropped_superseded'] + failed == node['sets_in'], node
    assert result.received == node['published'], node
    # Headers match the left images.
    left = {(m.header.stamp.sec, m.header.stamp.nanosec, m.header.frame_id)
            for m in map(decode, read_messages(synthetic_bag, topics=['/left/image_rect']))}
    depth = [decode(m) for m in read_messages(tmp_path / 'recorded', topics=['/depth/image'])]
    assert {(m.header.stamp.sec, m.header.stamp.nanosec, m.header.frame_id) for m in depth} <= left
    assert '| DDL-Net (recorded) |' in result.table
    # Beside it, on the same frames: the strongest plain SGBM and both with the row fill (dense).
    rows = {line.split('|')[1].strip(): line.split('|')[2:-1] for line in result.table.splitlines()[2:]}
    assert set(rows) == {'DDL-Net (recorded)', 'DDL-Net (recorded) + fill', 'OpenCV SGBM (strongest)',
                         'OpenCV SGBM + fill'}
    assert float(rows['OpenCV SGBM + fill'][-1]) > 0.99 and float(rows['DDL-Net (recorded) + fill'][-1]) > 0.99
    assert float(rows['OpenCV SGBM (strongest)'][-1]) < float(rows['OpenCV SGBM + fill'][-1])
    assert result.ms_per_frame['OpenCV SGBM (strongest)'] > 0 and 'DDL-Net (recorded)' in result.ms_per_frame
    assert (tmp_path / 'eval' / 'metrics.csv').is_file() and (tmp_path / 'eval' / 'points.ply').is_file()
    assert (tmp_path / 'eval' / 'sheet.png').is_file()
    # The demo's question for each depth mode: the mode run here on the same frames, timed, and
    # the same depth as the estimator gives for that frame.
    from ddl_core.inference import DepthEstimator
    from ddl_ros.bag_eval import mode_name
    moded = evaluate_bags(tmp_path / 'recorded', synthetic_bag, tmp_path / 'eval_modes', depth_modes=('fast',),
                          checkpoint=node_checkpoint)
    rows = {line.split('|')[1].strip(): line.split('|')[2:-1] for line in moded.table.splitlines()[2:]}
    assert mode_name('fast') in rows and moded.ms_per_frame[mode_name('fast')] > 0
    frames = list(csv.DictReader((tmp_path / 'eval_modes' / 'frames.csv').open()))
    first = min(int(row['frame']) for row in frames if row['method'] == mode_name('fast'))
    messages = {m.topic: m for m in read_messages(synthetic_bag, topics=['/left/image_rect', '/right/image_rect',
                                                                           '/left/camera_info', '/right/camera_info',
                                                                           '/depth_gt'])
                if m.topic.endswith('info') or header_stamp(m) == first}
    camera = camera_from_infos(decode(messages['/left/camera_info']), decode(messages['/right/camera_info']))
    left, right = (to_rgb8(decode_image(messages[f'/{side}/image_rect'])) for side in ('left', 'right'))
    depth = DepthEstimator.from_checkpoint(node_checkpoint, depth_mode='fast').predict(left, right, camera).depth
    truth = depth_image_to_array(decode(messages['/depth_gt']))
    scored = next(float(row['mae']) for row in frames if row['method'] == mode_name('fast') and int(row['frame']) == first)
    assert scored == pytest.approx(depth_metrics(depth, truth, focal_baseline=camera.focal_baseline).mae, abs=1e-3)


def test_a_bag_with_odometry_replays_through_the_node_fused_and_is_scored_beside_single_frame(
        node_checkpoint: Path, tmp_path: Path, capsys) -> None:
    bag = tmp_path / 'crossing'
    assert bag_main(['synth', '--frames', '4', '--out', str(bag), '--width', '220', '--height', '100', '--speed', '10',
                     '--crossing']) == 0
    for mode in ('none', 'odometry'):
        # 2 Hz: every set processed, even on a busy CPU (each set fused with the one before).
        run_pipeline(bag, tmp_path / mode, checkpoint=node_checkpoint, rate=0.2, node_log=tmp_path / f'{mode}.log',
                     extra_parameters=('num_threads:=1', f'temporal.mode:={mode}'))
    result = evaluate_bags(tmp_path / 'odometry', bag, tmp_path / 'eval', also={'single frame': tmp_path / 'none'},
                           bin_width=10.0)
    node = result.node_counts
    # Every set published, none of them single-frame for want of odometry (the bag's /odom arrived).
    assert node['published'] == node['sets_in'] == result.received == 4 and node['temporal_restarts'] == 0, node
    fused = {header_stamp(m): depth_image_to_array(decode(m)) for m in read_messages(tmp_path / 'odometry',
                                                                                     topics=['/depth/image'])}
    single = {header_stamp(m): depth_image_to_array(decode(m)) for m in read_messages(tmp_path / 'none',
                                                                                      topics=['/depth/image'])}
    last = max(fused)
    assert not np.allclose(fused[last], single[last], equal_nan=True)        # history changed the last set's depth
    # The bin table: each recording's dense error per 10 m bin and on the moving vehicle, as computed here.
    lines = result.bin_table.splitlines()
    assert lines[0].split('|')[1:-1][-1].strip() == 'moving object'
    rows = {line.split('|')[1].strip(): line.split('|')[2:-1] for line in lines[2:]}
    assert set(rows) >= {'DDL-Net (recorded) + fill', 'single frame + fill', 'OpenCV SGBM + fill'}
    from ddl_core.fill import background_fill
    moving = {header_stamp(m): decode_image(m) > 0 for m in read_messages(bag, topics=['/moving_gt'])}
    truth = {header_stamp(m): depth_image_to_array(decode(m)) for m in read_messages(bag, topics=['/depth_gt'])}
    errors = [np.abs(np.nan_to_num(background_fill(single[stamp])[0]) - truth[stamp])[moving[stamp] & np.isfinite(truth[stamp])]
              for stamp in sorted(set(single) & set(fused))]
    assert float(rows['single frame + fill'][-1]) == pytest.approx(np.concatenate(errors).mean(), abs=1e-3)
    # Fused over time is no worse than the single frame: overall and on the crossing vehicle. (On a
    # bag this small, 1.2 % better overall, the bound cannot tell a reversed or doubled motion or a
    # missing gate, 0.992x, 0.993x and 0.980x measured: the node's motion is guarded by
    # test_node_temporal and test_odometry, the gate by test_temporal, each failing under those mutants.)
    def mae(recording: dict[int, np.ndarray], where: str) -> float:
        parts = []
        for stamp in sorted(set(single) & set(fused)):
            known = np.isfinite(truth[stamp]) & (moving[stamp] if where == 'moving' else True)
            parts.append(np.abs(np.nan_to_num(background_fill(recording[stamp])[0]) - truth[stamp])[known])
        return float(np.concatenate(parts).mean())
    assert mae(fused, 'all') <= 1.01 * mae(single, 'all')
    assert mae(fused, 'moving') <= 1.01 * mae(single, 'moving')
    assert bag_main(['eval', '--recorded', str(tmp_path / 'odometry'), '--gt', str(bag), '--out', str(tmp_path / 'cli'),
                     '--also', f'single frame={tmp_path / "none"}', '--bins', '10']) == 0
    assert 'per ground-truth bin' in capsys.readouterr().out
    assert bag_main(['eval', '--recorded', str(tmp_path / 'odometry'), '--gt', str(bag), '--also', 'nobag']) == 1


def test_record_matches_best_effort_publishers_and_names_silent_topics() -> None:
    import time

    from rclpy.qos import qos_profile_sensor_data
    from std_msgs.msg import String
    context = Context()
    rclpy.init(context=context)
    try:
        camera = rclpy.create_node('best_effort_camera', context=context)
        publisher = camera.create_publisher(String, '/cam/status', qos_profile_sensor_data)   # a driver's QoS
        recorder = Recorder(['/cam/status', '/never/published'], context=context)
        deadline = time.monotonic() + 20
        while not recorder.matched('/cam/status') and time.monotonic() < deadline:
            recorder.spin(duration=0.1)
        for index in range(20):
            publisher.publish(String(data=str(index)))
            recorder.spin(duration=0.05)
        recorder.spin(duration=0.5)
        assert recorder.matched('/cam/status') == 1
        assert any(m.topic == '/cam/status' for m in recorder.messages)
        assert recorder.silent_topics() == ['/never/published']
        recorder.close()
        camera.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)


def test_replay_publishes_a_steady_bag_clock(synthetic_bag: Path) -> None:
    context = Context()
    rclpy.init(context=context)
    try:
        recorder = Recorder(['/clock'], context=context, types={'/clock': 'rosgraph_msgs/msg/Clock'})
        done = threading.Event()
        thread = threading.Thread(target=lambda: (replay(synthetic_bag, rate=0.2, topics=['/left/camera_info'],
                                                         context=context, clock=100.0, wait_for_subscribers=2.0),
                                                  done.set()))
        thread.start()
        recorder.spin(stop=done)
        thread.join()
        stamps = [m.timestamp for m in read_messages(synthetic_bag, topics=['/left/camera_info'])]
        ticks = [decode(m) for m in recorder.messages]
        recorder.close()
    finally:
        rclpy.try_shutdown(context=context)
    times = [t.clock.sec * 1_000_000_000 + t.clock.nanosec for t in ticks]
    # 0.3 s of bag at a fifth of its speed: ~150 ticks at 100 Hz (20 leave room for a loaded
    # machine), bag time never going back, and most of them between message times (a steady clock,
    # not one tick per message).
    assert len(times) >= 20
    assert times == sorted(times)
    assert stamps[0] <= times[0] and times[-1] <= stamps[-1] + 100_000_000
    assert sum(t not in stamps for t in times) > len(times) // 2


def test_bags_keep_the_offered_qos_and_the_distro_and_replay_offers_it(tmp_path: Path) -> None:
    import time

    import yaml
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String

    from ddl_ros.bagtools import topic_qos
    context = Context()
    rclpy.init(context=context)
    try:
        talker = rclpy.create_node('latched_talker', context=context)
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        publisher = talker.create_publisher(String, '/static_info', latched)
        publisher.publish(String(data='published before anyone listened'))
        unheard = talker.create_publisher(String, '/unheard', 10)
        recorder = Recorder(['/static_info', '/unheard'], context=context)
        deadline = time.monotonic() + 20
        while not (recorder.messages and recorder.matched('/unheard')) and time.monotonic() < deadline:
            recorder.spin(duration=0.1)
        unheard.publish(String(data='nobody will replay-listen'))
        recorder.spin(duration=0.5)
        assert sorted(decode(m).data for m in recorder.messages) == ['nobody will replay-listen',
                                                                     'published before anyone listened']
        recorder.save(tmp_path / 'latched')
        recorder.close()
        talker.destroy_node()
        metadata = yaml.safe_load((tmp_path / 'latched' / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
        assert metadata['ros_distro'] == 'jazzy'
        assert topic_qos(tmp_path / 'latched')['/static_info'].durability == DurabilityPolicy.TRANSIENT_LOCAL
        # Replay offers the recorded QoS, and does not wait 10 s for a topic nobody listens to.
        listener = rclpy.create_node('qos_probe', context=context)
        listener.create_subscription(String, '/static_info', lambda _: None, latched)
        started = time.monotonic()
        thread = threading.Thread(target=replay, args=(tmp_path / 'latched',),
                                  kwargs={'context': context, 'wait_for_subscribers': 10.0})
        thread.start()
        offered = []
        while thread.is_alive() and not offered:
            offered = listener.get_publishers_info_by_topic('/static_info')
            time.sleep(0.02)
        thread.join()
        assert time.monotonic() - started < 8.0
        assert offered and offered[0].qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
        listener.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)


@pytest.mark.parametrize('storage', ['sqlite3', 'mcap'])
def test_record_survives_sigterm_with_every_message_before_it(tmp_path: Path, storage: str) -> None:
    """Issue 30: `timeout`, systemd and `docker stop` send SIGTERM; the recording must survive it,
    holding every message written up to a second before the signal."""
    import signal
    import subprocess
    import sys
    import time

    from std_msgs.msg import String
    out = tmp_path / 'rec'
    process = subprocess.Popen([sys.executable, '-m', 'ddl_ros.bag_cli', 'record', str(out), '--topics', '/chatter',
                                '--storage', storage], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    context = Context()
    rclpy.init(context=context)
    try:
        talker = rclpy.create_node('talker', context=context)
        publisher = talker.create_publisher(String, '/chatter', 10)
        deadline = time.monotonic() + 60
        while publisher.get_subscription_count() == 0 and time.monotonic() < deadline:
            time.sleep(0.05)
        assert publisher.get_subscription_count() == 1, 'the recorder never subscribed'
        sent: list[tuple[float, int]] = []
        for index in range(60):                    # 3 s at 20 Hz
            publisher.publish(String(data=str(index)))
            sent.append((time.monotonic(), index))
            time.sleep(0.05)
        time.sleep(2.0)          # every message on its way before the stop (a loaded machine delivers later)
        signalled = time.monotonic()
        process.send_signal(signal.SIGTERM)
        stdout, stderr = process.communicate(timeout=30)
        talker.destroy_node()
    finally:
        if process.poll() is None:
            process.kill()
        rclpy.try_shutdown(context=context)
    assert process.returncode == 0, stderr
    recorded = sorted(int(decode(m).data) for m in read_messages(out))
    before = [index for at, index in sent if at <= signalled - 2.0]
    assert len(before) == 60 and set(before) <= set(recorded)
    assert f'recorded {len(recorded)} messages' in stdout
