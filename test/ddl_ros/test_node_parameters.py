"""Parameter validation of the node, in-process (no second process needed)."""
from __future__ import annotations

from pathlib import Path

import pytest
import rclpy
import torch
from rclpy.context import Context
from rclpy.parameter import Parameter
from std_msgs.msg import Header

from ddl_core.checkpoint import save_checkpoint
from ddl_core.config import preset
from ddl_core.model import DDLNet
from ddl_ros.stereo_depth_node import StereoDepthNode


@pytest.fixture(scope='module')
def checkpoint(tmp_path_factory) -> Path:
    torch.manual_seed(0)
    return save_checkpoint(tmp_path_factory.mktemp('ckpt') / 'tiny.pt', DDLNet(preset('fast').replace(num_planes=8)))


def make_node(context: Context, checkpoint: Path, **overrides) -> StereoDepthNode:
    parameters = [Parameter('checkpoint', value=str(checkpoint))]
    parameters += [Parameter(name, value=value) for name, value in overrides.items()]
    return StereoDepthNode(context=context, parameter_overrides=parameters)


def test_invalid_start_up_values_name_the_parameter(context: Context, checkpoint: Path) -> None:
    with pytest.raises(ValueError, match='depth_encoding'):
        make_node(context, checkpoint, depth_encoding='8UC1')
    with pytest.raises(ValueError, match='min_depth'):
        make_node(context, checkpoint, min_depth=50.0, max_depth=10.0)


def test_16uc1_is_refused_where_it_would_turn_far_depth_into_none(context: Context, checkpoint: Path) -> None:
    """Issue 30: millimetres above 65535 would be written as 0, which means "no estimate"."""
    with pytest.raises(ValueError, match=r'16UC1 .* up to 65.535 m, but max_depth is 80'):
        make_node(context, checkpoint, depth_encoding='16UC1')                # the default range: 1-80 m
    node = make_node(context, checkpoint, depth_encoding='16UC1', max_depth=60.0)
    try:
        refused = node.set_parameters([Parameter('max_depth', value=70.0)])[0]
        assert not refused.successful and '16UC1' in refused.reason
        assert node.set_parameters([Parameter('max_depth', value=65.535)])[0].successful
    finally:
        node.shutdown()
        node.destroy_node()


def test_depth_mode_sets_its_parameters_except_explicit_ones(context: Context, checkpoint: Path) -> None:
    """A mode is a named set of parameters; one given explicitly (here at start-up, then at run
    time) keeps its value through mode changes, and the parameters show what runs."""
    from ddl_core.depth_modes import DEPTH_MODES
    node = make_node(context, checkpoint, guidance_phases=3)
    try:
        def effective() -> tuple[object, ...]:
            return tuple(node.get_parameter(name).value for name in
                         ('depth_mode', 'input_scale', 'guidance_phases', 'guidance_full_size_disparities'))
        balanced, accurate = DEPTH_MODES['balanced'], DEPTH_MODES['accurate']
        assert effective() == ('balanced', balanced['input_scale'], 3, balanced['hint_full_size_disparities'])
        assert node.estimator.input_scale == balanced['input_scale'] and node.estimator.post.hint_phases == 3
        assert node.set_parameters([Parameter('depth_mode', value='accurate')])[0].successful
        assert effective() == ('accurate', accurate['input_scale'], 3, accurate['hint_full_size_disparities'])
        assert node.estimator.input_scale == accurate['input_scale']
        assert node.estimator.post.hint_full_size_disparities == accurate['hint_full_size_disparities']
        assert not node.set_parameters([Parameter('input_scale', value=3.0)])[0].successful  # refused: out of range
        assert not node.set_parameters([Parameter('guidance_full_size_disparities', value=40),
                                        Parameter('min_depth', value=1.5)])[0].successful    # refused: not x16
        assert node.set_parameters([Parameter('depth_mode', value='balanced')])[0].successful
        assert effective() == ('balanced', balanced['input_scale'], 3, balanced['hint_full_size_disparities'])
        assert node.set_parameters([Parameter('depth_mode', value='accurate')])[0].successful  # refusals pin nothing
        assert effective() == ('accurate', accurate['input_scale'], 3, accurate['hint_full_size_disparities'])
        assert node.set_parameters([Parameter('input_scale', value=0.75)])[0].successful     # explicit from now on
        assert node.set_parameters([Parameter('depth_mode', value='fast')])[0].successful
        assert effective() == ('fast', 0.75, 3, DEPTH_MODES['fast']['hint_full_size_disparities'])
        refused = node.set_parameters([Parameter('depth_mode', value='turbo')])[0]
        assert not refused.successful and 'depth_mode' in refused.reason
        assert node.get_parameter('depth_mode').value == 'fast'
    finally:
        node.shutdown()
        node.destroy_node()
    node = make_node(context, checkpoint, depth_mode='accurate')         # a start-up mode sets the defaults
    try:
        assert node.get_parameter('input_scale').value == 1.0 and node.estimator.post.hint_phases == 2
    finally:
        node.shutdown()
        node.destroy_node()


def test_a_parameter_dump_loaded_back_follows_the_mode_and_a_pin_is_said(context: Context, checkpoint: Path) -> None:
    """Issue 40: a dump lists every parameter, so loaded back with --params-file it pinned the mode's
    own values: depth_mode fast then ran balanced's settings, silently, with the diagnostics saying
    fast. A value equal to the start-up mode's is the mode's; a real pin is warned of and shown."""
    from ddl_core.depth_modes import DEPTH_MODES
    balanced, fast = DEPTH_MODES['balanced'], DEPTH_MODES['fast']
    dumped = {'depth_mode': 'balanced', 'input_scale': balanced['input_scale'], 'guidance_phases': balanced['hint_phases'],
              'guidance_full_size_disparities': balanced['hint_full_size_disparities']}
    node = make_node(context, checkpoint, **dumped)
    diagnostics: list = []
    node.diagnostics_pub.publish = diagnostics.append  # type: ignore[method-assign]
    warnings: list[str] = []
    node.get_logger().warning = lambda text, **_: warnings.append(text)  # type: ignore[method-assign]

    def pinned() -> str:
        node._publish_diagnostics()
        return {kv.key: kv.value for kv in diagnostics[-1].status[0].values}['depth_mode_pinned']
    try:
        assert pinned() == 'none'
        assert node.set_parameters([Parameter('depth_mode', value='fast')])[0].successful
        assert node.get_parameter('input_scale').value == fast['input_scale'] and not warnings
        assert node.estimator.input_scale == fast['input_scale'] and node.estimator.post.hint_phases == 1
        # A value of the user's own stays, and the mode change says so, naming it.
        assert node.set_parameters([Parameter('input_scale', value=0.7)])[0].successful
        assert pinned() == 'input_scale=0.7'
        assert node.set_parameters([Parameter('depth_mode', value='accurate')])[0].successful
        assert node.get_parameter('input_scale').value == 0.7
        assert len(warnings) == 1 and 'depth_mode accurate: input_scale stays 0.7 (mode: 1.0)' in warnings[0]
        # Set to the mode's value, it follows the mode again.
        assert node.set_parameters([Parameter('input_scale', value=1.0)])[0].successful
        assert pinned() == 'none'
        assert node.set_parameters([Parameter('depth_mode', value='balanced')])[0].successful
        assert node.get_parameter('input_scale').value == balanced['input_scale'] and len(warnings) == 1
    finally:
        node.shutdown()
        node.destroy_node()


def test_runtime_changes_are_validated_and_applied(context: Context, checkpoint: Path) -> None:
    node = make_node(context, checkpoint)
    try:
        assert node.estimator.num_planes == 8           # 0 = the checkpoint's plane count
        result = node.set_parameters([Parameter('min_depth', value=100.0)])[0]
        assert not result.successful and 'min_depth' in result.reason
        assert node.estimator.min_depth == 1.0
        ok = node.set_parameters([Parameter('max_depth', value=40.0), Parameter('num_planes', value=16),
                                  Parameter('uncertainty_threshold', value=2.5)])
        assert all(r.successful for r in ok)
        assert (node.estimator.max_depth, node.estimator.num_planes) == (40.0, 16)
        assert node.estimator.post.max_scale_uncertainty == 2.5
        read_only = node.set_parameters([Parameter('memory_format', value='contiguous')])[0]
        assert not read_only.successful                 # needs a restart
        assert node.set_parameters([Parameter('num_planes', value=0)])[0].successful
        assert node.estimator.num_planes == 8           # 0 restores the checkpoint's
        assert node.set_parameters([Parameter('fill_holes', value=True), Parameter('min_texture', value=1.5)])[0].successful
        assert node.estimator.post.fill_holes and node.estimator.post.min_texture == 1.5
        assert node.set_parameters([Parameter('texture_margin', value=5),
                                    Parameter('max_photometric_error', value=12.0)])[0].successful
        assert (node.estimator.post.texture_margin, node.estimator.post.max_photometric_error) == (5, 12.0)
        assert node.estimator.post.subpixel_radius == 0      # off by default
        assert node.set_parameters([Parameter('subpixel_radius', value=3)])[0].successful
        assert node.estimator.post.subpixel_radius == 3
        assert not node.set_parameters([Parameter('subpixel_radius', value=-1)])[0].successful
    finally:
        node.shutdown()
        node.destroy_node()


def test_the_shipped_yaml_applies_under_any_name_and_namespace(tmp_path: Path, checkpoint: Path) -> None:
    root = Path(__file__).resolve().parents[2]
    params = tmp_path / 'params.yaml'
    params.write_text((root / 'config' / 'stereo_depth.yaml').read_text().replace(
        'max_depth: 80.0', 'max_depth: 42.0').replace('checkpoint: ""', f'checkpoint: "{checkpoint}"'))
    ctx = Context()
    rclpy.init(context=ctx, args=['--ros-args', '--params-file', str(params), '-r', '__ns:=/cam1',
                                  '-r', '__node:=front_depth'])
    try:
        node = StereoDepthNode(context=ctx)
        try:
            assert node.get_fully_qualified_name() == '/cam1/front_depth'
            assert node.get_parameter('max_depth').value == 42.0 and node.estimator.max_depth == 42.0
        finally:
            node.shutdown()
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)


def test_the_worker_survives_any_exception_in_a_frame(context: Context, checkpoint: Path) -> None:
    import time

    node = make_node(context, checkpoint)
    try:
        def explode(_set) -> None:  # type: ignore[no-untyped-def]
            raise MemoryError('one 8K pair too many')
        node._process = explode  # type: ignore[method-assign]
        from ddl_ros.sync import StereoSet
        node._latest.put(StereoSet(stamp=1, left=None, right=None, left_info=None, right_info=None))
        deadline = time.monotonic() + 5
        while not node.errors and time.monotonic() < deadline:
            time.sleep(0.02)
        assert node.errors['MemoryError'] == 1 and node._worker.is_alive()
    finally:
        node.shutdown()
        node.destroy_node()


def test_oversized_sets_are_rejected_before_decoding(context: Context, checkpoint: Path) -> None:
    from sensor_msgs.msg import Image

    from ddl_ros.errors import DDLRosError
    from ddl_ros.sync import StereoSet
    node = make_node(context, checkpoint, max_input_pixels=1_000_000)
    try:
        huge = Image(width=7680, height=4320, encoding='rgb8', step=7680 * 3)   # no data: never decoded
        with pytest.raises(DDLRosError, match='max_input_pixels'):
            node._process(StereoSet(stamp=1, left=huge, right=huge, left_info=None, right_info=None))
        tiny = Image(width=8, height=4, encoding='rgb8', step=24, data=bytes(96))
        with pytest.raises(DDLRosError, match='too small'):
            node._process(StereoSet(stamp=2, left=tiny, right=tiny, left_info=None, right_info=None))
    finally:
        node.shutdown()
        node.destroy_node()


def test_unknown_parameter_names_are_reported(context: Context, checkpoint: Path) -> None:
    node = make_node(context, checkpoint, max_dpeth=50.0)
    try:
        assert node.unknown_parameters == ['max_dpeth']        # reported (a warning at start-up)
        assert node.estimator.max_depth == 80.0
    finally:
        node.shutdown()
        node.destroy_node()


def test_startup_errors_are_one_line_on_stderr(tmp_path: Path) -> None:
    import os
    import subprocess

    from ddl_ros.launching import node_command
    root = Path(__file__).resolve().parents[2]
    for args in (['-p', 'max_depth:=80'], ['-p', 'onnx_model:=/no/such.onnx'], ['-p', 'device:=cuda:7']):
        done = subprocess.run(node_command(extra=args),
                              capture_output=True, text=True, timeout=120, cwd=root, env=dict(os.environ))
        assert done.returncode == 1, done
        assert done.stdout == '' and len(done.stderr.strip().splitlines()) == 1, done.stderr
        assert done.stderr.startswith('stereo_depth_node: ')


def test_compressed_inputs_give_depth(context: Context, checkpoint: Path) -> None:
    from ddl_core.data.synthetic import DRIVINGSTEREO_HALF, render_random_pair
    from ddl_ros.bagtools import StereoFrame, _stereo_messages
    from ddl_ros.sync import StereoSet
    camera = DRIVINGSTEREO_HALF.resized(220, 100)
    sample = render_random_pair(5, camera)
    messages = dict(_stereo_messages(StereoFrame(stamp_ns=7, left=sample.left, right=sample.right, camera=camera),
                                     compressed='jpeg'))
    node = make_node(context, checkpoint, image_transport='compressed')
    try:
        topics = {name for name, _ in node.get_topic_names_and_types()}
        assert any(name.endswith('left/image_rect/compressed') for name in topics)
        node._process(StereoSet(stamp=7, left=messages['/left/image_rect/compressed'],
                                right=messages['/right/image_rect/compressed'],
                                left_info=messages['/left/camera_info'], right_info=messages['/right/camera_info']))
        assert node.stats.published == 1
    finally:
        node.shutdown()
        node.destroy_node()


def test_a_topic_that_never_arrives_is_named(context: Context, checkpoint: Path) -> None:
    import time

    node = make_node(context, checkpoint)
    try:
        now = time.monotonic()
        assert node.silent_topics(now) == []                       # no input at all: nothing to name
        node._last_arrival.update(left=now - 1, right=now - 1, left_info=now - 1)
        assert node.silent_topics(now) == ['/right/camera_info']
        node._last_arrival['right_info'] = now - 0.5
        assert node.silent_topics(now) == []
    finally:
        node.shutdown()
        node.destroy_node()


def test_input_qos_is_sensor_data_unless_overridden_per_topic(context: Context, checkpoint: Path) -> None:
    from rclpy.qos import ReliabilityPolicy
    overrides = {'qos_overrides./left/image_rect.subscription.reliability': 'reliable',
                 'qos_overrides./left/image_rect.subscription.depth': 50, 'checkpoint': str(checkpoint)}
    node = StereoDepthNode(context=context, cli_args=['--ros-args', '-r', '__node:=qos_test_node'],
                           parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()])
    try:
        def offered(topic: str):  # type: ignore[no-untyped-def]
            (info,) = [i for i in node.get_subscriptions_info_by_topic(topic) if i.node_name == node.get_name()]
            return info.qos_profile
        assert offered('/left/image_rect').reliability == ReliabilityPolicy.RELIABLE
        # History depth is not part of discovery: the declared override is what the subscription used.
        assert node.get_parameter('qos_overrides./left/image_rect.subscription.depth').value == 50
        assert offered('/right/image_rect').reliability == ReliabilityPolicy.BEST_EFFORT
        assert node.unknown_parameters == []
    finally:
        node.shutdown()
        node.destroy_node()


def test_lifecycle_node_loads_on_configure_subscribes_on_activate_and_releases_on_cleanup(
        context: Context, checkpoint: Path) -> None:
    from rclpy.lifecycle import TransitionCallbackReturn

    from ddl_ros.stereo_depth_node import StereoDepthLifecycleNode

    node = StereoDepthLifecycleNode(context=context, cli_args=['--ros-args', '-r', '__node:=managed_depth'],
                                    parameter_overrides=[Parameter('checkpoint', value=str(checkpoint))])

    def subscribed() -> set[str]:
        return {s.topic_name for s in node.subscriptions}
    try:
        assert node.estimator is None and '/left/image_rect' not in subscribed()
        # Unconfigured, a value configure would reject is rejected when it is set.
        refused = node.set_parameters([Parameter('min_depth', value=90.0)])[0]
        assert not refused.successful and 'min_depth' in refused.reason
        assert node.set_parameters([Parameter('min_depth', value=2.0)])[0].successful
        assert node.trigger_configure() == TransitionCallbackReturn.SUCCESS
        assert node.estimator.min_depth == 2.0
        assert node.estimator is not None and node.estimator.num_planes == 8
        assert '/left/image_rect' not in subscribed()                # configured, not yet active
        assert node.trigger_activate() == TransitionCallbackReturn.SUCCESS
        assert {'/left/image_rect', '/right/image_rect', '/left/camera_info', '/right/camera_info'} <= subscribed()
        assert node._worker is not None and node._worker.is_alive()
        assert node.trigger_deactivate() == TransitionCallbackReturn.SUCCESS
        assert '/left/image_rect' not in subscribed() and node._worker is None
        assert node.trigger_cleanup() == TransitionCallbackReturn.SUCCESS
        assert node.estimator is None
    finally:
        node.shutdown()
        node.destroy_node()
    # A bad configuration fails the transition and leaves the node unconfigured (no traceback).
    broken = StereoDepthLifecycleNode(context=context, cli_args=['--ros-args', '-r', '__node:=broken_depth'],
                                      parameter_overrides=[Parameter('checkpoint', value='/no/such.pt')])
    try:
        assert broken.trigger_configure() == TransitionCallbackReturn.FAILURE
        assert broken.estimator is None
    finally:
        broken.shutdown()
        broken.destroy_node()


def test_out_of_the_box_no_phantom_on_plain_sky_or_a_blank_wall(context: Context) -> None:
    import numpy as np

    from ddl_core.checkpoint import DEFAULT_CHECKPOINT
    from ddl_core.data.synthetic import DRIVINGSTEREO_HALF, render_random_pair
    from ddl_core.texture import horizontal_texture, textureless_mask
    node = StereoDepthNode(context=context, parameter_overrides=[Parameter('checkpoint', value=str(DEFAULT_CHECKPOINT))])
    try:
        camera = DRIVINGSTEREO_HALF.resized(440, 200)
        sample = render_random_pair(4, camera)
        left, right = sample.left.copy(), sample.right.copy()
        rng = np.random.default_rng(0)
        for image in (left, right):                           # sky: at infinity, the same in both views
            image[:40] = np.clip(np.round(np.array([150, 180, 230]) + rng.normal(0, 1.0, (40, 440, 3))), 0, 255)
        # A blank wall 10 m ahead, in the middle: shifted by its disparity in the right view.
        shift = int(round(camera.focal_baseline / 10.0))
        left[80:150, 180:280] = 120
        right[80:150, 180 - shift:280 - shift] = 120
        result = node.estimator.predict(left, right, camera)
        assert not np.isfinite(result.depth[:34]).any()                     # sky (but its bottom margin)
        # Inside the blank wall, enclosed by texture: nothing, or SGBM's interpolation of the wall's
        # own edges (hint_plain_patch), which is the wall's depth (10.06-10.17 m for 10.11 m), not a phantom.
        wall, truth = result.depth[95:135, 200:260], camera.focal_baseline / shift
        assert np.all(np.abs(wall[np.isfinite(wall)] - truth) < 0.03 * truth)
        # Textured surfaces stay dense: 95 % of the clearly textured pixels outside the margins.
        near_plain = textureless_mask(left.astype(np.float32) / 255, min_texture=0.15, margin=5, noise_ratio=0.13)
        textured = (horizontal_texture(left) >= 2.0) & ~near_plain & np.isfinite(sample.depth)
        textured[80:150, 180:280] = False
        assert textured.sum() > 10_000 and np.isfinite(result.depth[textured]).mean() > 0.95
    finally:
        node.shutdown()
        node.destroy_node()


def test_the_shipped_yaml_lists_every_parameter_with_its_default() -> None:
    import yaml

    from ddl_ros.parameters import MODE_PARAMETERS, PARAMETERS
    root = Path(__file__).resolve().parents[2]
    text = (root / 'config' / 'stereo_depth.yaml').read_text()
    listed = yaml.safe_load(text)['/**']['ros__parameters']
    # The parameters the depth mode sets are there commented out: listed, they would be explicit
    # and override every mode.
    assert sorted(listed) == sorted(set(PARAMETERS) - set(MODE_PARAMETERS))
    for name in MODE_PARAMETERS:
        assert f'    # {name}: {PARAMETERS[name].default}  ' in text or f'    # {name}: {PARAMETERS[name].default} ' in text
    wrong = {name: (listed[name], spec.default) for name, spec in PARAMETERS.items()
             if name in listed and (listed[name] != spec.default or type(listed[name]) is not type(spec.default))}
    assert wrong == {}


def test_guidance_switches_at_run_time_and_topic_hints_pair_by_stamp(context: Context, checkpoint: Path) -> None:
    import numpy as np
    from sensor_msgs.msg import PointCloud2, PointField
    from std_msgs.msg import Header

    from ddl_core.data.synthetic import DRIVINGSTEREO_HALF
    from ddl_ros.conversions import depth_to_image, stamp_msg
    node = make_node(context, checkpoint)
    try:
        assert node.estimator.post.guidance == 'auto' and node.estimator.guidance_mode() == 'none'   # unguided checkpoint
        assert not node.set_parameters([Parameter('guidance', value='lidar')])[0].successful
        assert node.set_parameters([Parameter('guidance', value='sgbm+topic')])[0].successful
        assert node.estimator.guidance_mode() == 'sgbm+topic'        # a LiDAR's hints and SGBM's together
        assert node.set_parameters([Parameter('guidance_smoothing', value=1.5),
                                    Parameter('guidance_full_size_disparities', value=64)])[0].successful
        assert (node.estimator.post.hint_smoothing, node.estimator.post.hint_full_size_disparities) == (1.5, 64)
        assert not node.set_parameters([Parameter('guidance_full_size_disparities', value=40)])[0].successful
        assert node.estimator.post.hint_full_size_disparities == 64             # refused: a multiple of 16
        assert node.estimator.post.hint_phases == 2                              # balanced's: bias cancelled
        assert node.set_parameters([Parameter('guidance_phases', value=1)])[0].successful
        assert node.estimator.post.hint_phases == 1
        assert not node.set_parameters([Parameter('guidance_phases', value=5)])[0].successful
        assert node.estimator.post.hint_phases == 1
        assert node.estimator.post.occlusion_fill
        assert node.set_parameters([Parameter('occlusion_fill', value=False)])[0].successful
        assert not node.estimator.post.occlusion_fill
        assert node.set_parameters([Parameter('guidance', value='topic'), Parameter('guidance_scale', value=1.0),
                                    Parameter('hint_agreement', value=2.0)])[0].successful
        post = node.estimator.post
        assert (post.guidance, post.hint_scale, post.hint_agreement) == ('topic', 1.0, 2.0)
        camera = DRIVINGSTEREO_HALF.resized(64, 32)
        depth = np.full((32, 64), 9.0, np.float32)
        node._hints['depth'].add(5_000, depth_to_image(depth, Header(stamp=stamp_msg(5_000), frame_id='cam')))
        hints = node._topic_hints(5_000, 'cam', camera)
        assert hints is not None and hints.density == 1.0 and float(hints.depth[0, 0]) == 9.0
        assert node._topic_hints(6_000, 'cam', camera) is not None        # 1 us off: within hint_max_age_sec
        assert node._topic_hints(200_000_000, 'cam', camera) is None       # 0.2 s off: stale, not used
        assert (node.hints_stale, node.hints_missing) == (1, 0)
        assert node.set_parameters([Parameter('hint_max_age_sec', value=0.5)])[0].successful
        assert node._topic_hints(200_000_000, 'cam', camera) is not None   # now within the tolerance
        assert node.set_parameters([Parameter('hint_max_age_sec', value=0.0)])[0].successful
        assert node._topic_hints(6_000, 'cam', camera) is None and node.hints_stale == 2   # exact stamps only
        node._hints['depth'] = type(node._hints['depth'])()
        assert node._topic_hints(6_000, 'cam', camera) is None and node.hints_missing == 1  # none came at all
        # Points in another frame: a named error, and no hints rather than a guess.
        cloud = PointCloud2(header=Header(stamp=stamp_msg(7_000), frame_id='lidar'), height=1, width=1,
                            fields=[PointField(name=n, offset=4 * i, datatype=PointField.FLOAT32, count=1)
                                    for i, n in enumerate('xyz')], point_step=12, row_step=12,
                            data=np.array([0.0, 0.0, 5.0], np.float32).tobytes())
        node._hints['points'].add(7_000, cloud)
        assert node._topic_hints(7_000, 'cam', camera) is None
        assert node.errors['hints_ConversionError'] == 1
        cloud.header.frame_id = 'cam'
        from_points = node._topic_hints(7_000, 'cam', camera)
        assert from_points is not None and from_points.valid.sum() == 1
        assert float(np.nanmax(from_points.depth)) == 5.0
    finally:
        node.shutdown()
        node.destroy_node()


def test_a_stale_set_is_logged_once_per_kind(context: Context, checkpoint: Path) -> None:
    from sensor_msgs.msg import CameraInfo

    from ddl_ros.conversions import stamp_msg
    node = make_node(context, checkpoint)
    warnings: list[str] = []
    try:
        node.get_logger().warning = lambda text, **_: warnings.append(text)  # type: ignore[method-assign]
        receive = node._receiver('left_info')
        node.sync._last_emitted = 5_000_000_000      # a set at 5 s was processed
        for stamp in (4_500_000_000, 4_600_000_000):
            receive(CameraInfo(header=Header(stamp=stamp_msg(stamp))))
        assert node.sync.dropped['stale'] == 2
        stale = [w for w in warnings if 'stale' in w]
        assert len(stale) == 1 and 'left_info stamp 4.500 s' in stale[0]
    finally:
        node.shutdown()
        node.destroy_node()


def test_a_looping_player_warns_once_then_informs(context: Context, checkpoint: Path) -> None:
    from sensor_msgs.msg import CameraInfo

    from ddl_ros.conversions import stamp_msg
    node = make_node(context, checkpoint)
    said: list[tuple[str, str]] = []
    try:
        logger = node.get_logger()
        logger.warning = lambda text, **_: said.append(('warn', text))  # type: ignore[method-assign]
        logger.info = lambda text, **_: said.append(('info', text))  # type: ignore[method-assign]
        receive = node._receiver('left_info')
        for _pass in range(3):
            node.sync._last_emitted = 50_000_000_000             # the end of a pass at 50 s
            receive(CameraInfo(header=Header(stamp=stamp_msg(10_000_000_000))))     # back to 10 s
        jumps = [(level, text) for level, text in said if 'time went back' in text]
        assert [level for level, _ in jumps] == ['warn', 'info', 'info']
        assert 'jump 3' in jumps[-1][1]
    finally:
        node.shutdown()
        node.destroy_node()


def test_a_short_looped_bag_is_published_on_every_pass_and_a_stall_says_why(context: Context, checkpoint: Path,
                                                                            monkeypatch: pytest.MonkeyPatch) -> None:
    """Issue 43: a 10-frame bag looped at 10 Hz goes back 0.9 s, under the 1 s jump tolerance: only
    the first pass was used, the rest dropped as stale, and /diagnostics said "ok" at 0 Hz."""
    import time

    from diagnostic_msgs.msg import DiagnosticStatus

    from ddl_core.data.synthetic import DRIVINGSTEREO_HALF, render_sequence
    from ddl_ros import stereo_depth_node
    from ddl_ros.bagtools import StereoFrame, _stereo_messages
    camera = DRIVINGSTEREO_HALF.resized(110, 50)
    samples = list(render_sequence(10, seed=5, camera=camera, speed=8.0))
    node = make_node(context, checkpoint, num_threads=1)
    diagnostics: list = []
    node.diagnostics_pub.publish = diagnostics.append  # type: ignore[method-assign]
    slots = {'/left/image_rect': 'left', '/right/image_rect': 'right', '/left/camera_info': 'left_info',
             '/right/camera_info': 'right_info'}

    def send(index: int, stamp: int) -> None:
        frame = StereoFrame(stamp_ns=stamp, left=samples[index].left, right=samples[index].right, camera=camera)
        for topic, message in _stereo_messages(frame):
            node._receiver(slots[topic])(message)

    def status() -> tuple[int, str]:
        node._publish_diagnostics()
        return diagnostics[-1].status[0].level, diagnostics[-1].status[0].message

    def settle(count: int) -> None:
        deadline = time.monotonic() + 30.0
        while node.stats.published < count and time.monotonic() < deadline:
            time.sleep(0.02)

    try:
        published = []
        for loop in range(3):
            for index in range(10):
                send(index, 1_000_000_000 + index * 100_000_000)
                if loop == 0 or index > 0:         # a later pass's first set pairs with its second
                    settle(node.stats.published + 1)      # one set at a time: none superseded
            published.append(node.stats.published)
        assert node.sync.time_jumps == 2 and node.sync.dropped['stale'] == 0
        # Every pass published (each later pass's first set superseded by its second, which
        # completes with it).
        assert published[0] == 10 and published[1] - published[0] == 9 and published[2] - published[1] == 9
        assert status()[1] == 'ok'
        # A driver re-sending one old set: every set dropped as stale. After 5 s of it, WARN and why.
        for _ in range(3):
            send(0, 1_500_000_000)
        assert status()[1] == 'ok'                # not yet 5 s
        real = time.monotonic
        monkeypatch.setattr(stereo_depth_node.time, 'monotonic', lambda: real() + 6.0)
        for _ in range(2):
            send(0, 1_500_000_000)
        level, message = status()
        assert level == DiagnosticStatus.WARN and message.startswith('every set for 6 s dropped as stale')
        assert 'time went back' in message
        assert '0.40 s behind' in message
    finally:
        monkeypatch.undo()
        node.shutdown()
        node.destroy_node()


def test_every_log_line_gives_a_stamp_in_seconds(context: Context, checkpoint: Path) -> None:
    """Issue 40: a skipped set was logged as 'frame 1700000100000000000', stale ones as '1700000000.100 s'."""
    import time

    from ddl_ros.sync import StereoSet
    node = make_node(context, checkpoint)
    said: list[str] = []
    node._error_throttled = lambda text, *, key: said.append(text)  # type: ignore[method-assign]
    try:
        node._latest.put(StereoSet(stamp=1_700_000_100_000_000_000, left=None, right=None, left_info=None,
                                   right_info=None))
        deadline = time.monotonic() + 10.0
        while not said and time.monotonic() < deadline:
            time.sleep(0.02)
        assert said and said[0].startswith('the set at 1700000100.000 s skipped: AttributeError')
    finally:
        node.shutdown()
        node.destroy_node()


def test_diagnostics_run_on_steady_time_under_sim_time(context: Context, checkpoint: Path) -> None:
    import time

    from rclpy.clock import ClockType
    node = make_node(context, checkpoint, use_sim_time=True)
    published: list[object] = []
    try:
        assert node._own_timer.clock.clock_type == ClockType.STEADY_TIME
        node.diagnostics_pub.publish = published.append  # type: ignore[method-assign]
        from rclpy.executors import SingleThreadedExecutor
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        deadline = time.monotonic() + 3.0
        while not published and time.monotonic() < deadline:     # no /clock at all: still reported
            executor.spin_once(timeout_sec=0.1)
        assert published
        executor.shutdown()
    finally:
        node.shutdown()
        node.destroy_node()


def test_docs_list_every_parameter_with_its_default() -> None:
    from ddl_ros.parameter_docs import parameter_table
    text = (Path(__file__).resolve().parents[2] / 'docs' / 'node.md').read_text()
    assert parameter_table() in text, 'docs/node.md: paste the output of python -m ddl_ros.parameter_docs'


def test_accepted_changes_are_logged_old_to_new(context: Context, checkpoint: Path) -> None:
    """Issue 30: one INFO line per accepted run-time change, none for a rejected or unchanged one."""
    node = make_node(context, checkpoint)
    lines: list[str] = []

    class Logger:
        def info(self, text: str) -> None:
            lines.append(text)

        def __getattr__(self, name: str):  # type: ignore[no-untyped-def]
            return lambda *args, **kwargs: None
    try:
        node.get_logger = lambda: Logger()  # type: ignore[method-assign]
        assert node.set_parameters([Parameter('max_depth', value=40.0)])[0].successful
        assert not node.set_parameters([Parameter('min_depth', value=100.0)])[0].successful
        assert node.set_parameters([Parameter('max_depth', value=40.0)])[0].successful     # unchanged
        assert all(r.successful for r in node.set_parameters([Parameter('num_planes', value=16),
                                                              Parameter('guidance', value='none')]))
        assert lines == ['parameter max_depth: 80.0 -> 40.0', 'parameter num_planes: 0 -> 16',
                         "parameter guidance: 'auto' -> 'none'"]
    finally:
        node.shutdown()
        node.destroy_node()


def test_a_dump_of_the_node_loads_back_without_warnings(context: Context, checkpoint: Path, tmp_path: Path) -> None:
    """Issue 30: every Jazzy node has start_type_description_service and use_sim_time, and every
    `ros2 param dump` writes them; a dump fed back with --params-file is not 'unknown'."""
    from ddl_ros.ros_cli import dump_parameters
    node = make_node(context, checkpoint, max_depth=42.0)
    try:
        path = tmp_path / 'p.yaml'
        path.write_text(dump_parameters(node.get_fully_qualified_name(),
                                        {name: node.get_parameter(name).value for name in node._parameters}))
    finally:
        node.shutdown()
        node.destroy_node()
    text = path.read_text()
    assert 'start_type_description_service: true' in text and 'use_sim_time: false' in text
    again = StereoDepthNode(context=context, cli_args=['--ros-args', '--params-file', str(path)])
    try:
        assert again.unknown_parameters == []
        assert again.get_parameter('max_depth').value == 42.0 and again.estimator.max_depth == 42.0
    finally:
        again.shutdown()
        again.destroy_node()


def test_the_parameter_table_is_read_without_a_node() -> None:
    """Issue 27: the docs' table and the node read one declarative table (ddl_ros.parameters),
    which neither imports the node module nor creates a node."""
    import subprocess
    import sys
    code = ('import sys, ddl_ros.parameter_docs as d; d.parameter_table(); '
            "print('ddl_ros.stereo_depth_node' in sys.modules, 'rclpy.node' in sys.modules)")
    done = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, check=True)
    assert done.stdout.split() == ['False', 'False']
    from ddl_ros.parameters import PARAMETERS, check_parameters
    values = {name: spec.default for name, spec in PARAMETERS.items()}
    assert check_parameters(values) is None
    assert 'min_depth' in (check_parameters({**values, 'min_depth': 90.0}) or '')
    assert PARAMETERS['num_planes'].range is not None and PARAMETERS['num_planes'].range.high == 512


def test_an_onnx_model_refuses_what_it_cannot_run(context: Context, tmp_path: Path) -> None:
    """An exported graph has one input size and no trust head: a change it could not run is refused
    at set time, not failed on every set."""
    from ddl_core.data.synthetic import DRIVINGSTEREO_HALF
    from ddl_core.onnx_backend import export_onnx
    torch.manual_seed(0)
    path = export_onnx(DDLNet(preset('fast').replace(num_planes=8, guidance='hints')), tmp_path / 'guided.onnx',
                       height=64, width=128)
    node = StereoDepthNode(context=context, parameter_overrides=[Parameter('onnx_model', value=str(path))])
    try:
        refused = node.set_parameters([Parameter('hint_trust', value=0.5)])[0]
        assert not refused.successful and 'trust head' in refused.reason
        node._last_camera = DRIVINGSTEREO_HALF.resized(256, 128)      # balanced: 128x64, the export's size
        refused = node.set_parameters([Parameter('input_scale', value=1.0)])[0]
        assert not refused.successful and 'larger than the onnx_model' in refused.reason
        assert not node.set_parameters([Parameter('depth_mode', value='accurate')])[0].successful   # its 1.0 too
        assert node.set_parameters([Parameter('depth_mode', value='fast')])[0].successful           # 0.4: smaller
    finally:
        node.shutdown()
        node.destroy_node()
    with pytest.raises(ValueError, match='trust head'):
        StereoDepthNode(context=context, parameter_overrides=[Parameter('onnx_model', value=str(path)),
                                                             Parameter('hint_trust', value=0.5)])
