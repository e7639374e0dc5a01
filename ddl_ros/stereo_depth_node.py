"""stereo_depth_node: synchronised rectified stereo + CameraInfo in; depth, points, uncertainty out.

    ros2 run ddl_ros stereo_depth_node --ros-args --params-file <share>/ddl_ros/config/stereo_depth.yaml

The node is wiring only: conversions (ddl_ros.conversions), synchronisation (ddl_ros.sync) and the
network (ddl_core.inference) are pure modules. Inference runs in one worker thread; the newest
synchronised set wins, so there is never a backlog.
"""
from __future__ import annotations

import math
import signal
import sys
import threading
import time
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.qos_overriding_options import QoSOverridingOptions
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import CameraInfo, CompressedImage, Image, PointCloud2
from stereo_msgs.msg import DisparityImage

from ddl_core.adaptation import AdaptConfig
from ddl_core.checkpoint import DEFAULT_CHECKPOINT, load_checkpoint
from ddl_core.completion import warm_up as completion_warm_up
from ddl_core.geometry import StereoCamera, range_problem
from ddl_core.guidance import Hints, depth_hints, points_to_hints
from ddl_core.inference import DepthEstimator
from ddl_core.search_window import search_window
from ddl_ros.conversions import (
    camera_from_infos,
    camera_info_from_camera,
    cloud_colours,
    compressed_to_array,
    depth_image_to_array,
    depth_to_disparity_image,
    depth_to_image,
    depth_to_pointcloud,
    image_to_array,
    pointcloud_to_xyz,
    stamp_ns,
    to_rgb8,
)
from ddl_ros.errors import CalibrationError, ConversionError, DDLRosError
from ddl_ros.hint_buffer import HintBuffer
from ddl_ros.live_adaptation import LiveAdaptation
from ddl_ros.node_stats import NodeStats
from ddl_ros.odometry import pose_matrix
from ddl_ros.parameters import (
    CHOICES,
    MODE_PARAMETERS,
    PARAMETERS,
    ParameterSpec,
    check_parameters,
    mode_values,
    settings_from_parameters,
)
from ddl_ros.sync import StereoSet, StereoSynchronizer
from ddl_ros.temporal_input import TemporalInput

__all__ = ['StereoDepthNode', 'main']

_FRAME_TIME_WARN_SEC = 30.0     # the status says a jump in frame time this long
_THROTTLE_SEC = 5.0
_STALL_SEC = 5.0      # s of arriving messages without a published set before the status says so
_HINT_ALIVE_SEC = 1.0        # a hint topic silent for longer is not waited for
#: s a failed adaptation step keeps the diagnostics at WARN (a later good step does not clear it sooner).
_ADAPTATION_WARN_SEC = 60.0
_MIN_SIDE = 16        # px: below this there is nothing to match


def _hint_tolerance_ns(p: dict[str, Any]) -> int:
    """How far (ns) a hint's stamp may be from its set's: hint_max_age_sec, or the images' own sync
    tolerance where that is wider."""
    sync = p['sync_tolerance_sec'] if p['approximate_sync'] else 0.0
    return int(round(max(p['hint_max_age_sec'], sync) * 1e9))


def _completes_hints(p: dict[str, Any]) -> bool:
    """Whether a topic's hints (a LiDAR's) are completed along surfaces with these parameters."""
    return bool(p['hint_completion']) and p['guidance'] in ('topic', 'sgbm+topic')


def _same(a: Any, b: Any) -> bool:
    """Parameter values equal (an array.array from the parameter service equals the list it holds)."""
    if hasattr(a, '__len__') and hasattr(b, '__len__') and not isinstance(a, str) and not isinstance(b, str):
        return list(a) == list(b)
    return bool(a == b)


def _descriptor(spec: ParameterSpec) -> ParameterDescriptor:
    """The ROS descriptor of a table entry (its range as rcl_interfaces wants it)."""
    extra: dict[str, Any] = {}
    if spec.range is not None and isinstance(spec.default, float):
        extra['floating_point_range'] = [FloatingPointRange(from_value=float(spec.range.low),
                                                            to_value=float(spec.range.high), step=0.0)]
    elif spec.range is not None:
        extra['integer_range'] = [IntegerRange(from_value=int(spec.range.low), to_value=int(spec.range.high),
                                               step=int(spec.range.step))]
    return ParameterDescriptor(description=spec.description, read_only=spec.read_only, **extra)


class _Latest:
    """A one-slot mailbox: a newer set replaces an unprocessed older one (counted)."""

    def __init__(self) -> None:
        self._item: StereoSet | None = None
        self._condition = threading.Condition()
        self.superseded = 0

    def put(self, item: StereoSet) -> None:
        with self._condition:
            if self._item is not None:
                self.superseded += 1
            self._item = item
            self._condition.notify()

    def take(self, timeout: float) -> StereoSet | None:
        with self._condition:
            if self._item is None:
                self._condition.wait(timeout)
            item, self._item = self._item, None
            return item


class _StereoDepth:
    """The node's behaviour in lifecycle phases, shared by the plain and the lifecycle node:
    declare (parameters) -> configure (model, publishers) -> activate (subscriptions, worker) and back."""

    # Provided by rclpy's Node (the classes below mix this in front of it).
    declare_parameter: Any
    get_parameter: Any
    get_logger: Any
    create_subscription: Any
    create_publisher: Any
    create_timer: Any
    destroy_subscription: Any
    destroy_publisher: Any
    destroy_timer: Any
    add_on_set_parameters_callback: Any
    add_post_set_parameters_callback: Any
    add_pre_set_parameters_callback: Any
    has_parameter: Any
    resolve_topic_name: Any
    get_clock: Any
    get_fully_qualified_name: Any
    _parameter_overrides: Any
    estimator: DepthEstimator          # None while unconfigured (lifecycle)

    def _declare(self) -> None:
        # depth_mode first: the parameters it sets take its values as their defaults, unless a
        # params file or the command line gives them (explicit: they stay through mode changes).
        mode = self.declare_parameter('depth_mode', PARAMETERS['depth_mode'].default,
                                      _descriptor(PARAMETERS['depth_mode'])).value
        by_mode = mode_values(mode if mode in CHOICES['depth_mode'] else PARAMETERS['depth_mode'].default)
        for name, spec in PARAMETERS.items():
            if name != 'depth_mode':
                self.declare_parameter(name, by_mode.get(name, spec.default), _descriptor(spec))
        overrides = getattr(self, '_parameter_overrides', {})
        # Given with the mode's own value (a parameter dump loaded back lists every one): that is
        # the mode's, not a pin; only a value of the user's own stays through mode changes.
        self._explicit = {name for name in MODE_PARAMETERS
                          if name in overrides and not _same(overrides[name].value, by_mode[name])}
        self._mode_added: set[str] = set()
        self.add_pre_set_parameters_callback(self._expand_depth_mode)
        self.estimator = None      # type: ignore[assignment]
        # Depth over time: one odometry buffer for the node's life; the source and the history are
        # built on activate and rebuilt (the history restarts) when a temporal.* parameter changes.
        self.temporal = TemporalInput(self, warn=lambda text, key: self._warn_throttled(text, key=key))
        self.adaptation: LiveAdaptation | None = None
        self._own_subscriptions: list[Any] = []
        self._own_publishers: list[Any] = []
        self._own_timer: Any = None
        self._stop = threading.Event()
        self._worker: threading.Thread | None = None
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)

    def _publisher(self, kind: type, topic: str, qos: QoSProfile | int) -> Any:
        publisher = self.create_publisher(kind, topic, qos)
        self._own_publishers.append(publisher)
        return publisher

    def _configure(self) -> None:
        p = {name: self.get_parameter(name).value for name in PARAMETERS}
        # A typo in a params file (max_dpeth) would otherwise be ignored without a word. What
        # rclpy declares on every node (use_sim_time, start_type_description_service: in every
        # `ros2 param dump`) and the QoS overrides are not typos.
        self.unknown_parameters = sorted(
            name for name in getattr(self, '_parameter_overrides', {})
            if name not in PARAMETERS and not self.has_parameter(name) and not name.startswith('qos_overrides.'))
        if self.unknown_parameters:
            self.get_logger().warning(f'unknown parameters ignored: {", ".join(self.unknown_parameters)} '
                                      f'(known: see config/stereo_depth.yaml)')
        problem = check_parameters(p)
        if problem:
            raise ValueError(f'invalid parameter: {problem}')
        checkpoint = Path(p['checkpoint']) if p['checkpoint'] else DEFAULT_CHECKPOINT
        # The mode's settings come in through the parameters (settings_from_parameters below).
        if p['onnx_model']:
            checkpoint = Path(p['onnx_model'])
            self.estimator = DepthEstimator.from_onnx(checkpoint, num_threads=p['num_threads'] or None,
                                                      depth_mode=None)
        else:
            self.estimator = DepthEstimator.from_checkpoint(
                checkpoint, device=p['device'], num_threads=p['num_threads'] or None,
                memory_format=p['memory_format'], depth_mode=None)
        self._params = p
        self._checkpoint = checkpoint
        self._default_planes = self.estimator.model.config.num_planes
        self._last_camera: StereoCamera | None = None
        problem = self._backend_problem(p)
        if problem:
            raise ValueError(f'invalid parameter: {problem}')
        self.estimator.settings = settings_from_parameters(p, default_planes=self._default_planes)
        if p['adaptation.enabled']:
            if p['onnx_model']:
                raise ValueError('adaptation.enabled needs a PyTorch checkpoint, not onnx_model')
            trainable, metadata = load_checkpoint(checkpoint, device=p['device'])
            config = AdaptConfig(lr=p['adaptation.learning_rate'], min_depth=p['min_depth'], max_depth=p['max_depth'],
                                 crop=(p['adaptation.crop_height'], p['adaptation.crop_width']))
            self.adaptation = LiveAdaptation(
                trainable, config, on_weights=self.estimator.load_weights,
                save_path=p['adaptation.save_path'] or None, save_period_sec=p['adaptation.save_period_sec'],
                metadata={'adapted_from': str(checkpoint), 'base_metadata': metadata, 'source': 'live'},
                on_error=lambda error: self._error_throttled(f'adaptation step failed: {error}', key='adaptation'),
                on_verdict=self._adaptation_verdict, validate_every=p['adaptation.validate_every'])

        self.sync = StereoSynchronizer(queue_size=p['queue_size'], approximate=p['approximate_sync'],
                                       tolerance_sec=p['sync_tolerance_sec'])
        suffix = '/compressed' if p['image_transport'] == 'compressed' else ''
        qos_out = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5, reliability=ReliabilityPolicy.RELIABLE)
        # image_transport's CameraPublisher pairing: depth/image with its sibling depth/camera_info.
        self.depth_pub = self._publisher(Image, 'depth/image', qos_out)
        self.depth_info_pub = self._publisher(CameraInfo, 'depth/camera_info', qos_out)
        self.points_pub = self._publisher(PointCloud2, 'points', qos_out)
        self.uncertainty_pub = self._publisher(Image, 'uncertainty', qos_out)
        self.disparity_pub = self._publisher(DisparityImage, 'disparity', qos_out)
        self.diagnostics_pub = self._publisher(DiagnosticArray, '/diagnostics', 10)

        self.errors: Counter[str] = Counter()
        self._last_logged: dict[str, float] = {}
        self._unseen_said: set[tuple[StereoCamera, float, float]] = set()
        self.stats = NodeStats(now=time.monotonic())
        self._latest = _Latest()
        self._worker_restarts = 0
        self._last_arrival: dict[str, float] = {}
        self._progress: tuple[int, int, float] | None = None    # (published, stale drops, since when) for _stalled
        self._topics = {'left': f'left/image_rect{suffix}', 'right': f'right/image_rect{suffix}',
                        'left_info': 'left/camera_info', 'right_info': 'right/camera_info'}
        self._hints = {name: HintBuffer(capacity=p['queue_size'] * 2, tolerance_ns=_hint_tolerance_ns(p))
                       for name in ('depth', 'points')}
        self.hints_missing = 0
        self.hints_stale = 0
        self.hints_late = 0                # sets whose hint came after them, within hint_wait_sec
        self.hints_moved = 0               # clouds moved to their images' stamp by odometry
        self.frame_time_jumps = 0          # re-measurements of the thread count started by slower frames
        self._frame_time_jump: tuple[float, str] | None = None
        self._threads_logged: int | None = None
        self.last_hint_density = 0.0
        self.last_hint_completed = 0.0        # the share of pixels whose depth came from, or was fused with, the topic's hints
        self.last_hint_outliers = 0

    def _activate(self) -> None:
        """Subscribe and start the inference worker and the diagnostics timer."""
        assert self.estimator is not None, 'configure before activating'
        p = self._params
        # Before the inputs are subscribed: a pause ends the history (the first set after it starts a
        # new one), and the compiled loops of depth over time and of a LiDAR's completion load (or,
        # without a cache, compile for some seconds) now rather than on the first set.
        self.temporal.rebuild(p)
        if _completes_hints(p):
            completion_warm_up()
        # Sensor-data QoS by default; each input's QoS can be overridden the image_pipeline way:
        # qos_overrides./left/image_rect.subscription.reliability: reliable (depth, history likewise).
        overridable = QoSOverridingOptions.with_default_policies()
        image_kind: type = CompressedImage if p['image_transport'] == 'compressed' else Image
        for slot, topic in self._topics.items():
            kind = image_kind if slot in ('left', 'right') else CameraInfo
            # A fresh profile each: rclpy applies a topic's overrides to the profile object in place.
            qos_in = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5, reliability=ReliabilityPolicy.BEST_EFFORT)
            self._own_subscriptions.append(self.create_subscription(
                kind, topic, self._receiver(slot), qos_in, qos_overriding_options=overridable))
        for name, kind in (('depth', Image), ('points', PointCloud2)):
            qos_in = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5, reliability=ReliabilityPolicy.BEST_EFFORT)
            buffer = self._hints[name]
            self._own_subscriptions.append(self.create_subscription(
                kind, f'hints/{name}', lambda msg, buffer=buffer: buffer.add(stamp_ns(msg.header.stamp), msg),
                qos_in, qos_overriding_options=overridable))
        qos_odometry = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=50, reliability=ReliabilityPolicy.BEST_EFFORT)
        self._own_subscriptions.append(self.create_subscription(
            Odometry, 'odom', self._odometry_received, qos_odometry, qos_overriding_options=overridable))
        self.temporal.update_tf_listener(p)
        self._stop.clear()
        self._worker = threading.Thread(target=self._work, name='ddl_inference', daemon=True)
        self._worker.start()
        self.stats.restart_rates(time.monotonic())
        self._progress = None
        # Steady time: with use_sim_time a ROS-time timer stalls until /clock starts, then fires on
        # the jump to bag time; the watchdog and the rates are about wall time.
        self._own_timer = self.create_timer(1.0, self._publish_diagnostics, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(
            f'ready: {self._checkpoint.name}, depth {self.estimator.min_depth:g}-{self.estimator.max_depth:g} m, '
            f'{self.estimator.num_planes} planes, depth_mode {p["depth_mode"]} (input_scale {p["input_scale"]:g}, '
            f'{p["guidance_phases"]} SGBM phase(s), {p["guidance_full_size_disparities"]} disparities at full size), '
            f'{"approximate" if p["approximate_sync"] else "exact"} sync')

    def _deactivate(self) -> None:
        """Unsubscribe and stop the worker (the frame in flight finishes)."""
        self.temporal.update_tf_listener(None)
        for subscription in self._own_subscriptions:
            self.destroy_subscription(subscription)
        self._own_subscriptions.clear()
        if self._own_timer is not None:
            self.destroy_timer(self._own_timer)
            self._own_timer = None
        self._stop.set()
        if self._worker is not None:
            self._worker.join(timeout=5.0)
            self._worker = None

    def _release(self) -> None:
        """Drop the model and the publishers (back to unconfigured); saves adapted weights."""
        if self.adaptation is not None:
            self.adaptation.stop()
            self.adaptation = None
        for publisher in self._own_publishers:
            self.destroy_publisher(publisher)
        self._own_publishers.clear()
        self.estimator = None      # type: ignore[assignment]

    # --- parameters ------------------------------------------------------------------------------

    def _expand_depth_mode(self, changes: list[Parameter]) -> list[Parameter]:
        """Pre-set: a new depth_mode brings its values for the parameters it sets that were never
        given explicitly, in the same atomic change (so ``ros2 param get`` shows what runs)."""
        names = {change.name for change in changes}
        mode = next((change.value for change in changes if change.name == 'depth_mode'), None)
        if mode not in CHOICES['depth_mode']:
            return changes          # no mode change, or an invalid one: validation says why
        values = mode_values(mode)
        added = [Parameter(name, value=value) for name, value in values.items()
                 if name not in self._explicit and name not in names]
        # Not explicit: set by the mode (marked in _apply_parameters, which sees only accepted changes).
        self._mode_added = {parameter.name for parameter in added}
        pinned = {name: self.get_parameter(name).value for name in sorted(self._explicit)
                  if name not in names and not _same(self.get_parameter(name).value, values[name])}
        if pinned:
            self.get_logger().warning(
                f'depth_mode {mode}: ' + ', '.join(f'{name} stays {value!r} (mode: {values[name]!r})'
                                                   for name, value in pinned.items())
                + ', given explicitly; set them to the mode\'s values to follow it again')
        return [*changes, *added]

    def _validate_parameters(self, changes: list[Parameter]) -> SetParametersResult:
        """On-set: accept or reject the whole change set; nothing is applied here. Also while a
        lifecycle node is unconfigured: a value configure would reject is rejected now."""
        current = self._params if self.estimator is not None else \
            {name: self.get_parameter(name).value for name in PARAMETERS}
        proposed = {**current, **{change.name: change.value for change in changes}}
        problem = check_parameters(proposed) or self._backend_problem(proposed)
        return SetParametersResult(successful=problem is None, reason=problem or '')

    def _backend_problem(self, p: dict[str, Any]) -> str | None:
        """What an exported graph (onnx_model) cannot run of these values: a trust head it does not
        have, or a network input larger than its one size for the last images seen."""
        estimator = self.estimator
        if estimator is None or estimator.fixed_input_size is None:
            return None
        if getattr(estimator.model, 'guided', False) and p['hint_trust'] > 0:
            return 'hint_trust > 0 needs the trust head, which an onnx_model does not have: use hint_trust 0'
        camera = getattr(self, '_last_camera', None)
        if camera is not None:
            height, width = estimator.network_input_size(
                camera, estimator.with_changes(input_scale=float(p['input_scale'])))
            fixed_height, fixed_width = estimator.fixed_input_size
            if height > fixed_height or width > fixed_width:
                return (f'input_scale {p["input_scale"]:g} gives a {width}x{height} network input for '
                        f'the {camera.width}x{camera.height} images, larger than the onnx_model\'s '
                        f'{fixed_width}x{fixed_height}: export it at that size or keep a smaller input_scale')
        return None

    def _apply_parameters(self, changes: list[Parameter]) -> None:
        """Post-set: the accepted values take effect from the next set on, all at once (one
        assignment: the worker reads the estimator's settings once per frame)."""
        # One line per change, for whoever reads the log after a field test.
        before = getattr(self, '_params', None) if self.estimator is not None else None
        for change in changes:
            if change.name not in PARAMETERS:       # rclpy's own, and the QoS overrides declared later
                continue
            if before is not None and change.name in before:
                if _same(before[change.name], change.value):
                    continue
                text = f'{before[change.name]!r} -> {change.value!r}'
            else:
                text = repr(change.value)
            self.get_logger().info(f'parameter {change.name}: {text}')
        # A governed parameter the user set (not the mode's expansion) keeps its value from now on.
        self._explicit |= {change.name for change in changes if change.name in MODE_PARAMETERS} - self._mode_added
        self._mode_added = set()
        # Set to its mode's value: it follows the mode again (the way out of a pin).
        mode = next((change.value for change in changes if change.name == 'depth_mode'),
                    self._params['depth_mode'] if getattr(self, '_params', None) else None)
        if mode in CHOICES['depth_mode']:
            values = mode_values(mode)
            self._explicit -= {change.name for change in changes
                               if change.name in values and _same(change.value, values[change.name])}
        estimator = self.estimator
        if estimator is None:
            return
        proposed = {**self._params, **{change.name: change.value for change in changes}}
        estimator.settings = settings_from_parameters(proposed, default_planes=self._default_planes)
        for buffer in self._hints.values():
            buffer.tolerance_ns = _hint_tolerance_ns(proposed)
        if _completes_hints(proposed) and not _completes_hints(self._params):
            completion_warm_up()
        if any(not _same(proposed[name], self._params[name]) for name in proposed if name.startswith('temporal.')):
            self.temporal.rebuild(proposed)               # one assignment: the worker's next set
            if self._own_timer is not None:               # active: TF only while it is wanted
                self.temporal.update_tf_listener(proposed)
        self._params = proposed

    # --- input -----------------------------------------------------------------------------------
    def _receiver(self, slot: str) -> Callable[[Image | CameraInfo], None]:
        def receive(msg: Image | CameraInfo) -> None:
            self._last_arrival[slot] = time.monotonic()
            stamp = stamp_ns(msg.header.stamp)
            jumps, stale = self.sync.time_jumps, self.sync.dropped['stale']
            stereo_set = self.sync.add(slot, stamp, msg)
            if self.sync.dropped['stale'] > stale:
                self._warn_throttled(f'{slot} stamp {stamp * 1e-9:.3f} s is older than the last processed set: '
                                     'dropped as stale (a late message, or a second publisher)', key=f'stale:{slot}')
            if self.sync.time_jumps != jumps:
                self.temporal.time_jumped(stamp)        # odometry restarts with the images
                text = (f'{slot} stamp {stamp * 1e-9:.3f} s: time went back (more than 1 s before the last set, or '
                        'on every topic; a bag replayed or looped, a camera restarted, a clock reset); pairing restarts')
                if self.sync.time_jumps == 1:
                    self.get_logger().warning(text)
                else:      # a looping player: once per pass, not a warning every time
                    self.get_logger().info(f'time went back again (jump {self.sync.time_jumps}): {text}')
            if stereo_set is not None:
                self.stats.count_set_in()
                self._latest.put(stereo_set)
        return receive

    def _odometry_received(self, msg: Odometry) -> None:
        try:
            self.temporal.odometry_received(stamp_ns(msg.header.stamp), msg.child_frame_id, _pose_matrix(msg.pose.pose))
        except ValueError as error:           # a zero quaternion: no pose, said, not a crash
            self.errors['odometry_ValueError'] += 1
            self._error_throttled(f'odometry at {stamp_ns(msg.header.stamp)} not used: {error}', key='odometry')

    # --- inference -------------------------------------------------------------------------------
    def _work(self) -> None:
        while not self._stop.is_set():
            stereo_set = self._latest.take(timeout=0.2)
            if stereo_set is None:
                continue
            try:
                self._process(stereo_set)
            except Exception as error:
                self.errors[type(error).__name__] += 1
                self._error_throttled(f'the set at {stereo_set.stamp * 1e-9:.3f} s skipped: '
                                      f'{type(error).__name__}: {error}', key=f'{type(error).__name__}:{str(error)[:32]}')

    def _process(self, stereo_set: StereoSet) -> None:
        started = time.perf_counter()
        left_msg, right_msg = stereo_set.left, stereo_set.right
        if isinstance(left_msg, CompressedImage):
            left, right = compressed_to_array(left_msg), compressed_to_array(right_msg)
            size = (left.shape[1], left.shape[0])      # known only once decoded
        else:
            size = (int(left_msg.width), int(left_msg.height))
        if min(size) < _MIN_SIDE:
            raise DDLRosError(f'image {size[0]}x{size[1]} is too small for stereo depth (at least {_MIN_SIDE} px a side)')
        # SGBM's hints and the post-processing at the input's resolution work on the whole image.
        full_size = self.estimator.guidance_mode() in ('sgbm', 'sgbm+topic') or \
            self._params['output_resolution'] == 'input'
        scale = 1.0 if full_size else self._params['input_scale']
        pixels = size[0] * size[1] * scale ** 2
        if pixels > self._params['max_input_pixels']:
            raise DDLRosError(f'image {size[0]}x{size[1]} is {pixels / 1e6:.1f} Mpx'
                              + ('' if full_size else f' at input_scale {scale:g}')
                              + f', over max_input_pixels ({self._params["max_input_pixels"] / 1e6:.1f} Mpx)'
                              + (': SGBM hints and the post-processing run at full size' if full_size
                                 else ': lower input_scale'))
        if not isinstance(left_msg, CompressedImage):
            left, right = image_to_array(left_msg), image_to_array(right_msg)
        if left.shape != right.shape or left.dtype != right.dtype:
            raise DDLRosError(f'left image {left.shape[1]}x{left.shape[0]} {left.dtype} and right '
                              f'{right.shape[1]}x{right.shape[0]} {right.dtype} differ')
        camera = camera_from_infos(stereo_set.left_info, stereo_set.right_info,
                                   image_size=(left.shape[1], left.shape[0]))
        problem = range_problem(camera, min_depth=self.estimator.min_depth, max_depth=self.estimator.max_depth)
        if problem:
            raise CalibrationError(problem)
        self._say_unseen(camera)
        self._last_camera = camera
        fixed = self.estimator.fixed_input_size
        if fixed is not None:
            # An exported graph has one input size; a much smaller network input is padded up to it,
            # costing the full size's time for the smaller image's depth.
            height, width = self.estimator.network_input_size(camera)
            if height < fixed[0] or width < fixed[1]:        # padded up by a whole size multiple or more
                self._warn_throttled(f'onnx_model takes {fixed[1]}x{fixed[0]}, the network input at input_scale '
                                     f'{self.estimator.input_scale:g} is {width}x{height} (padded): export it at '
                                     f'that size (ddl-export --width {width} --height {height}) or set input_scale '
                                     'to match', key='onnx_size')
        hints = self._topic_hints(stereo_set.stamp, left_msg.header.frame_id, camera) \
            if self.estimator.guidance_mode() in ('topic', 'sgbm+topic') else None
        settled = self.estimator.formats.chosen
        threads = self.estimator.threads
        threads_before, measurements_before = threads.chosen, threads.measurements
        predict_started = time.perf_counter()
        result = self.estimator.predict(left, right, camera, hints=hints)
        predict_seconds = time.perf_counter() - predict_started
        depth, uncertainty = self.temporal.step(result, left, stereo_set.stamp, left_msg.header.frame_id)
        if settled is None and self.estimator.formats.chosen is not None:      # once, when auto decides
            self.get_logger().info(f'memory format: {self.estimator.formats.chosen} (network ms on this CPU: '
                                   + ', '.join(f'{name} {seconds * 1000:.0f}' for name, seconds
                                               in self.estimator.formats.medians().items()) + ')')
        self._say_threads(threads_before, measurements_before)
        self.last_hint_density = result.hint_density
        self.last_hint_completed = 0.0 if result.completed is None else float(result.completed.mean())
        self.last_hint_outliers = result.hint_outliers
        if self.adaptation is not None and self.stats.published % self._params['adaptation.every_n_sets'] == 0:
            self.adaptation.offer(to_rgb8(left), to_rgb8(right), camera)
        header = left_msg.header
        p = self._params
        self.depth_pub.publish(depth_to_image(depth, header, encoding=p['depth_encoding']))
        self.depth_info_pub.publish(camera_info_from_camera(result.camera, header))
        if self.uncertainty_pub.get_subscription_count():
            self.uncertainty_pub.publish(depth_to_image(uncertainty, header))
        if self.points_pub.get_subscription_count():
            colour = cloud_colours(left, result.camera) if p['point_cloud.use_color'] else None
            self.points_pub.publish(depth_to_pointcloud(
                depth, result.camera, header, rgb=colour, stride=p['point_cloud.stride'],
                max_depth=p['point_cloud.max_depth'] or result.max_depth))
        if self.disparity_pub.get_subscription_count():
            self.disparity_pub.publish(depth_to_disparity_image(
                depth, result.camera, header, min_depth=result.min_depth, max_depth=result.max_depth))
        self.stats.count_published(time.perf_counter() - started, predict_seconds=predict_seconds)

    def _adaptation_verdict(self, kept: bool, current: float, candidate: float) -> None:
        """Log each validation of live adaptation: new weights taken, or kept out and why."""
        if kept:
            self.get_logger().info(f'adapted weights in use: held-out proxy error {current:.4f} -> {candidate:.4f} m')
        else:
            self.get_logger().info(f'adapted weights not used: held-out proxy error {candidate:.4f} m, not below '
                                   f'the running weights\' {current:.4f} m; inference keeps its weights')

    def _say_unseen(self, camera: StereoCamera) -> None:
        """Say once per camera and range what part of the range SGBM's window cannot match."""
        if self.estimator.guidance_mode() not in ('sgbm', 'sgbm+topic'):
            return
        key = (camera, self.estimator.min_depth, self.estimator.max_depth)
        if key in self._unseen_said:
            return
        self._unseen_said.add(key)
        unseen = search_window(camera, min_depth=self.estimator.min_depth, max_depth=self.estimator.max_depth).unseen
        if unseen:
            self.get_logger().warning(f'SGBM hints: {unseen}; raise min_depth to the nearest depth that can be matched')

    def _topic_hints(self, stamp: int, frame_id: str, camera: StereoCamera) -> Hints | None:
        """The hints published for this set (hints/depth first, then hints/points), or None.

        A hint that does not fit (size, frame, encoding) is a throttled error and the set runs
        without hints: never a guess at a transform.
        """
        def look() -> tuple[dict[str, tuple[int, Any] | None], dict[str, Any]]:
            """Each topic's nearest hint, and those within their tolerance."""
            nearest = {name: buffer.nearest(stamp) for name, buffer in self._hints.items()}
            return nearest, {name: hit[1] for name, hit in nearest.items()
                             if hit is not None and hit[0] <= self._hints[name].tolerance_ns}

        nearest, fresh = look()
        waiting = [buffer for buffer in self._hints.values()
                   if (newest := buffer.newest_stamp()) is not None and newest < stamp - buffer.tolerance_ns
                   and (buffer.age() or 0.0) < _HINT_ALIVE_SEC]
        if not fresh and waiting and self._params['hint_wait_sec'] > 0:
            # Hints come (a topic that sent within the last second), all older than this set: its
            # own may still be on its way (a LiDAR's sweep ends after the images). Wait for it a
            # bounded time, looking at every such topic in turn.
            deadline = time.monotonic() + self._params['hint_wait_sec']
            arrived = False
            while not arrived and time.monotonic() < deadline:
                arrived = any(buffer.wait_for(stamp, min(0.005, max(deadline - time.monotonic(), 0.0)))
                              for buffer in waiting)
            if arrived:
                self.hints_late += 1
                nearest, fresh = look()
        depth_msg = fresh.get('depth')
        points_msg = None if depth_msg is not None else fresh.get('points')
        gaps = [found[0] for found in nearest.values() if found is not None]
        if not fresh and gaps:       # hints come, but none near enough this set: stale, not a guess
            self.hints_stale += 1
            topics = ', '.join(self.resolve_topic_name(f'hints/{name}') for name, found in nearest.items()
                               if found is not None)
            self._warn_throttled(f'hints for {stamp * 1e-9:.3f} s not used: the nearest on {topics} is '
                                 f'{min(gaps) * 1e-9:.3f} s off, beyond hint_max_age_sec '
                                 f'{self._params["hint_max_age_sec"]:g} ({self.hints_stale} sets so far; hint_wait_sec '
                                 f'{self._params["hint_wait_sec"]:g})', key='hints:stale')
            return None
        try:
            if depth_msg is not None:
                depth = depth_image_to_array(depth_msg)
                if depth.shape != (camera.height, camera.width):
                    raise ConversionError(f'hints/depth is {depth.shape[1]}x{depth.shape[0]}, the images '
                                          f'{camera.width}x{camera.height}: register it to the left image')
                return depth_hints(depth)
            if points_msg is not None:
                if points_msg.header.frame_id != frame_id:
                    raise ConversionError(f'hints/points is in frame {points_msg.header.frame_id!r}, not the left '
                                          f"camera's optical frame {frame_id!r}: transform it first")
                points = pointcloud_to_xyz(points_msg)
                moved = self.temporal.to_stamp(points, stamp_ns(points_msg.header.stamp), stamp)
                if moved is None:
                    return points_to_hints(points, camera)
                self.hints_moved += 1
                return points_to_hints(moved, camera)
        except ConversionError as error:
            self.errors['hints_' + type(error).__name__] += 1
            self._error_throttled(f'hints for {stamp * 1e-9:.3f} s not used: {error}', key=f'hints:{str(error)[:32]}')
            return None
        self.hints_missing += 1
        return None

    def _error_throttled(self, text: str, *, key: str) -> None:
        """Log an error at most once per _THROTTLE_SEC *per kind*, so one bad stream cannot hide another."""
        if self._due(key):
            self.get_logger().error(text)

    def _warn_throttled(self, text: str, *, key: str) -> None:
        """A warning, throttled like ``_error_throttled``."""
        if self._due(key):
            self.get_logger().warning(text)

    def _say_threads(self, chosen_before: int | None, measurements_before: int) -> None:
        """Log the measured thread count when it is chosen, and a jump in frame time that starts a
        new measurement (another process on the cores)."""
        threads = self.estimator.threads
        if threads.measurements != measurements_before and threads.reason.startswith('frame time'):
            self.frame_time_jumps += 1
            self._frame_time_jump = (time.monotonic(), threads.reason.replace('frame time x', 'frame time rose ') + 'x')
            self._warn_throttled(f'{threads.reason.replace("frame time x", "frame time rose ")}x (another process '
                                 f'on the cores?): measuring the thread count again', key='frame_time_jump')
        if threads.chosen is not None and (threads.chosen != chosen_before or threads.measurements != measurements_before):
            if threads.chosen != self._threads_logged:
                self._threads_logged = threads.chosen
                self.get_logger().info(f'threads: {threads.chosen} of {threads.candidates[0]} cores (ms a set: '
                                       + ', '.join(f'{count} threads {seconds * 1000:.0f}' for count, seconds
                                                   in threads.medians().items() if seconds == seconds)
                                       + f'; measured because: {threads.reason})')

    def _due(self, key: str) -> bool:
        now = time.monotonic()
        if now - self._last_logged.get(key, -math.inf) < _THROTTLE_SEC:
            return False
        self._last_logged[key] = now
        return True

    # --- diagnostics -----------------------------------------------------------------------------
    def _publish_diagnostics(self) -> None:
        now = time.monotonic()
        dropped = Counter(self.sync.dropped)
        dropped['superseded'] = self._latest.superseded
        dropped.update({f'error_{k}': v for k, v in self.errors.items()})
        values = [KeyValue(key=key, value=value) for key, value in self.stats.report(now, dropped=dropped)]
        values.append(KeyValue(key='time_jumps', value=str(self.sync.time_jumps)))
        ages = [age for age in (buffer.age(now) for buffer in self._hints.values()) if age is not None]
        values += [KeyValue(key='depth_mode', value=str(self._params['depth_mode'])),
                   *(KeyValue(key=name, value=str(self._params[name])) for name in MODE_PARAMETERS),
                   KeyValue(key='depth_mode_pinned', value=', '.join(
                       f'{name}={self._params[name]}' for name in sorted(self._explicit)) or 'none'),
                   KeyValue(key='guidance', value=self.estimator.guidance_mode()),
                   KeyValue(key='memory_format', value=self.estimator.memory_format_in_use),
                   KeyValue(key='threads', value=self.estimator.threads_in_use),
                   KeyValue(key='frame_time_jumps', value=str(self.frame_time_jumps)),
                   KeyValue(key='hint_density', value=f'{self.last_hint_density:.3f}'),
                   KeyValue(key='hint_age_sec', value=f'{min(ages):.2f}' if ages else 'none'),
                   KeyValue(key='hints_missing', value=str(self.hints_missing)),
                   KeyValue(key='hints_stale', value=str(self.hints_stale)),
                   KeyValue(key='hints_late', value=str(self.hints_late)),
                   KeyValue(key='hints_moved', value=str(self.hints_moved)),
                   KeyValue(key='hint_completed_share', value=f'{self.last_hint_completed:.3f}'),
                   KeyValue(key='hint_outliers', value=str(self.last_hint_outliers)),
                   *(KeyValue(key=key, value=value)
                     for key, value in self.temporal.diagnostics(str(self._params['temporal.mode'])))]
        if self.adaptation is not None:
            values += [KeyValue(key='adaptation_steps', value=str(self.adaptation.steps)),
                       KeyValue(key='adaptation_loss', value=f'{self.adaptation.last_loss:.4f}'),
                       KeyValue(key='adaptation_rollbacks', value=str(self.adaptation.rollbacks)),
                       KeyValue(key='adaptation_saves', value=str(self.adaptation.saves)),
                       KeyValue(key='adaptation_kept', value=str(self.adaptation.kept)),
                       KeyValue(key='adaptation_rejected', value=str(self.adaptation.rejected)),
                       KeyValue(key='adaptation_held_out_error', value=f'{self.adaptation.held_out_error:.4f}'),
                       KeyValue(key='adaptation_errors', value=str(self.adaptation.errors))]
        level, message = (DiagnosticStatus.WARN, 'frames skipped on bad input') if self.errors else \
            (DiagnosticStatus.OK, 'ok')
        if self.adaptation is not None and now - self.adaptation.last_error_at < _ADAPTATION_WARN_SEC:
            # A failing adaptation step is not "ok": say why (the last failure, for a minute).
            level = DiagnosticStatus.WARN
            message = (f'adaptation step failed ({self.adaptation.errors} so far): {self.adaptation.last_error}'
                       + (f'; {message}' if message != 'ok' else ''))
        # Input on some topics but none for 5 s on others (a CameraInfo that never arrives): no set
        # can complete, so say which topic is missing.
        if self._frame_time_jump is not None and now - self._frame_time_jump[0] < _FRAME_TIME_WARN_SEC \
                and level == DiagnosticStatus.OK:
            level = DiagnosticStatus.WARN
            message = (f'{self._frame_time_jump[1]} {now - self._frame_time_jump[0]:.0f} s ago (another process on '
                       f'the cores?); threads now {self.estimator.threads_in_use}')
        stalled = self._stalled(now)
        if stalled and level == DiagnosticStatus.OK:          # a more specific WARN stays
            level, message = DiagnosticStatus.WARN, stalled
            self._warn_throttled(message, key='stalled')
        silent = self.silent_topics(now)
        if silent:
            level, message = DiagnosticStatus.WARN, f'no messages for 5 s on {", ".join(silent)}: no stereo set can complete'
            self._error_throttled(message, key='silent_topics')
        if self._worker is not None and not self._worker.is_alive() and not self._stop.is_set():
            # Cannot happen through a frame (every exception is caught per frame); if it does, say
            # so and start a new worker rather than run on without publishing.
            level, message = DiagnosticStatus.ERROR, 'inference worker had stopped: restarted'
            self.get_logger().error(message)
            self._worker_restarts += 1
            self._worker = threading.Thread(target=self._work, name='ddl_inference', daemon=True)
            self._worker.start()
        values.append(KeyValue(key='worker_restarts', value=str(self._worker_restarts)))
        status = DiagnosticStatus(level=level, name=f'{self.get_fully_qualified_name()}: stereo depth',
                                  message=message,
                                  hardware_id='ddl_ros', values=values)
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self.diagnostics_pub.publish(array)

    def _stalled(self, now: float, *, after_sec: float = _STALL_SEC) -> str:
        """Why messages keep arriving but no set was published for ``after_sec`` ('' when not so)."""
        published, stale = self.stats.published, self.sync.dropped['stale']
        arriving = bool(self._last_arrival) and now - max(self._last_arrival.values()) < 1.0
        if self._progress is None or published != self._progress[0] or not arriving:
            self._progress = (published, stale, now)      # a pause in the input is no stall
            return ''
        _, stale_then, since = self._progress
        if now - since < after_sec:
            return ''
        if stale - stale_then >= len(self._topics):      # at least a whole set's messages
            return (f'every set for {now - since:.0f} s dropped as stale ({stale - stale_then} messages older than the '
                    f'last set published, the last {self.sync.last_stale_gap_ns * 1e-9:.2f} s behind): time went '
                    'back? (a replayed or looped bag, a restarted camera, a second publisher)')
        return (f'messages arrive but no set was published for {now - since:.0f} s '
                f'({self.stats.sets_in} sets in; see the dropped_* counts)')

    def silent_topics(self, now: float, *, after_sec: float = 5.0) -> list[str]:
        """Input topics without a message for ``after_sec`` while others have one (resolved names)."""
        if not self._last_arrival or now - max(self._last_arrival.values()) >= after_sec:
            return []        # nothing arrives at all: no stream, nothing to name
        return [self.resolve_topic_name(topic) for slot, topic in self._topics.items()
                if now - self._last_arrival.get(slot, -math.inf) >= after_sec]

    def shutdown(self) -> None:
        self._deactivate()
        if self.adaptation is not None:
            self.adaptation.stop()
            self.adaptation = None


def _pose_matrix(pose: Any) -> Any:
    """4x4 of a geometry_msgs/Pose."""
    return pose_matrix((pose.position.x, pose.position.y, pose.position.z),
                       (pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w))


class StereoDepthNode(_StereoDepth, Node):
    """The plain node: configured and active from construction."""

    def __init__(self, **kwargs: Any) -> None:
        Node.__init__(self, 'stereo_depth_node', **kwargs)
        self._declare()
        self._configure()
        self._activate()


class StereoDepthLifecycleNode(_StereoDepth, LifecycleNode):
    """The managed variant, named ``stereo_depth_lifecycle_node``: the model loads on configure,
    subscriptions and the worker start on activate, and the model is released on cleanup. Each
    transition is one INFO line; after shutdown (``finalized``) ``main`` returns 0."""

    def __init__(self, **kwargs: Any) -> None:
        LifecycleNode.__init__(self, 'stereo_depth_lifecycle_node', **kwargs)
        self.finalized = False
        self._declare()
        self.get_logger().info('unconfigured: configure loads the model, activate subscribes '
                               f'(ddl-ros lifecycle set {self.get_name()} configure, or ros2 lifecycle set)')

    def _publisher(self, kind: type, topic: str, qos: QoSProfile | int) -> Any:
        publisher = self.create_lifecycle_publisher(kind, topic, qos)
        self._own_publishers.append(publisher)
        return publisher

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        try:
            self._configure()
        except Exception as error:
            self.get_logger().error(f'configure failed: {type(error).__name__}: {error}')
            self._release()
            return TransitionCallbackReturn.FAILURE
        assert self.estimator is not None
        self.get_logger().info(f'configured (inactive): {self._checkpoint.name} loaded, depth '
                               f'{self.estimator.min_depth:g}-{self.estimator.max_depth:g} m; activate to subscribe')
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._activate()           # logs its "ready" line
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._deactivate()
        self.get_logger().info(f'deactivated (inactive): unsubscribed, {self.stats.published} sets published so far')
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._release()
        self.get_logger().info('cleaned up (unconfigured): the model is released')
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._deactivate()
        self._release()
        self.finalized = True
        self.get_logger().info(f'shut down (finalized) from {state.label}: the process exits')
        return TransitionCallbackReturn.SUCCESS


def main(args: list[str] | None = None, *, lifecycle: bool = False, stop: threading.Event | None = None) -> int:
    """Run the node until SIGINT or SIGTERM (any number of them, at any moment): exit 0, no traceback.

    rclpy's own handlers are off: they invalidate the context while the worker may still publish
    (an ERROR line) and turn a second SIGINT (a terminal Ctrl-C under ``ros2 launch``) into a
    KeyboardInterrupt wherever the main thread is. Here a signal only sets a flag; the spin loop
    sees it, the worker finishes its frame and stops, adapted weights are saved, then the context
    shuts down. ``stop``: an event the caller's own handlers already set (``ddl_ros.node_main``
    installs them before this module's imports, so even a signal during start-up is clean).
    """
    stop = stop or threading.Event()
    previous = {signum: signal.signal(signum, lambda *_: stop.set()) for signum in (signal.SIGINT, signal.SIGTERM)}
    node: StereoDepthNode | StereoDepthLifecycleNode | None = None
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        node = StereoDepthLifecycleNode() if lifecycle else StereoDepthNode()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        # A lifecycle node shut down (finalized) is done: exit 0, as a launch file expects.
        while not stop.is_set() and rclpy.ok() and not getattr(node, 'finalized', False):
            executor.spin_once(timeout_sec=0.1)
    except ExternalShutdownException:
        pass
    except Exception as error:
        reason = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
        print(f'stereo_depth_node: {type(error).__name__}: {reason}', file=sys.stderr, flush=True)
        return 1
    finally:
        if node is not None:
            node.shutdown()
            node.destroy_node()
        rclpy.try_shutdown()
        for signum, handler in previous.items():
            signal.signal(signum, handler)
    return 0


def main_lifecycle(args: list[str] | None = None, *, stop: threading.Event | None = None) -> int:
    """``stereo_depth_lifecycle_node``: starts unconfigured; drive it with lifecycle transitions."""
    return main(args, lifecycle=True, stop=stop)


if __name__ == '__main__':
    raise SystemExit(main())
