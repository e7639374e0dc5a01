"""The node's parameters as one declarative table, with no ROS node in it.

``PARAMETERS`` is what the node declares (default, description, read-only, range), what
``ddl_ros.parameter_docs`` prints for docs/node.md, and what ``check_parameters`` and
``settings_from_parameters`` read: a pure module (no rclpy), testable without a ROS graph.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from ddl_core.depth_modes import DEFAULT_DEPTH_MODE, DEPTH_MODES
from ddl_core.guidance import GUIDANCE_MODES
from ddl_core.inference import NODE_DEFAULTS, DepthSettings
from ddl_core.memory_format import MEMORY_FORMATS
from ddl_core.postprocess import PostProcessing
from ddl_ros.conversions import MAX_16UC1_DEPTH
from ddl_ros.odometry import OPTICAL_IN_BASE, TEMPORAL_MODES

__all__ = ['CHOICES', 'MODE_PARAMETERS', 'PARAMETERS', 'ParameterSpec', 'ValueRange', 'check_parameters',
           'mode_values', 'settings_from_parameters']


@dataclass(frozen=True)
class ValueRange:
    """The closed range a numeric parameter may take (``step`` 0: any value; integers: a step)."""

    low: float
    high: float
    step: float = 0


@dataclass(frozen=True)
class ParameterSpec:
    default: Any
    description: str
    read_only: bool
    range: ValueRange | None = None


def _float_range(low: float, high: float) -> ValueRange:
    return ValueRange(low, high)


def _int_range(low: int, high: int, step: int = 1) -> ValueRange:
    return ValueRange(low, high, step)


#: The node's parameters a depth mode sets, and the estimator option each one is.
MODE_PARAMETERS = {'input_scale': 'input_scale', 'guidance_phases': 'hint_phases',
                   'guidance_full_size_disparities': 'hint_full_size_disparities'}


def mode_values(mode: str) -> dict[str, Any]:
    """The values ``mode`` gives the node's parameters in ``MODE_PARAMETERS``."""
    preset = DEPTH_MODES[mode]
    return {name: preset[option] for name, option in MODE_PARAMETERS.items()}


_DEFAULT_MODE = mode_values(DEFAULT_DEPTH_MODE)
_BY_MODE = ' (set by depth_mode unless given)'

# name -> (default, description, read_only, range or None): ParameterSpec fields
_TABLE: dict[str, tuple[Any, str, bool, ValueRange | None]] = {
    'checkpoint': ('', "DDL-Net checkpoint; '' = the shipped one", True, None),
    'onnx_model': ('', "exported ONNX model (ddl-export) run with onnxruntime instead of checkpoint; '' = off",
                   True, None),
    'device': ('cpu', "torch device, e.g. 'cpu' or 'cuda'", True, None),
    'num_threads': (0, 'CPU threads of torch and OpenCV (0 = measured: the fastest from the cores available down '
                       'to 1, measured again when frame times jump; ddl_core.threads)', True, _int_range(0, 256)),
    'memory_format': ('auto', "the network's memory format: 'channels_last', 'contiguous' (NCHW) or 'auto' "
                      '(the first 6 sets alternate, then the faster on this CPU stays; ddl_core.memory_format)',
                      True, None),
    'depth_mode': (DEFAULT_DEPTH_MODE, "'fast', 'balanced' or 'accurate': sets input_scale, guidance_phases and "
                   'guidance_full_size_disparities, except those given explicitly (ddl_core.depth_modes; '
                   'docs/benchmarks.md, "Depth modes", has each one\'s time and error)', False, None),
    'input_scale': (float(_DEFAULT_MODE['input_scale']), 'resize factor of both images before the network (aspect '
                    'ratio kept, camera scaled exactly)' + _BY_MODE, False, _float_range(0.1, 2.0)),
    'min_depth': (1.0, 'nearest depth of the cost volume (m)', False, _float_range(0.05, 1000.0)),
    'max_depth': (80.0, 'farthest depth of the cost volume (m)', False, _float_range(0.1, 5000.0)),
    'num_planes': (0, "depth planes of the cost volume (0 = the checkpoint's)", False, _int_range(0, 512)),
    'output_resolution': ('input', "'input' (the camera's; post-processing and hints at that size too) or "
                          "'network' (after input_scale)", False, None),
    'depth_encoding': ('32FC1', "'32FC1' metres (NaN = none) or '16UC1' millimetres "
                       "(0 = none; max_depth <= 65.535 m)", False, None),
    'uncertainty_threshold': (0.0, 'mask depth whose scale uncertainty (m) exceeds this; 0 = off', False,
                              _float_range(0.0, 1000.0)),
    'min_texture': (NODE_DEFAULTS['min_texture'],
                    'no depth where the left image has less horizontal detail than this (RMS gradient, '
                    'grey levels; plain sky, blank walls); 0 = off', False,
                    _float_range(0.0, 50.0)),
    'texture_margin': (int(NODE_DEFAULTS['texture_margin']),
                       'pixels around a plain region that get no depth either (a network spreads a '
                       "foreground's depth into the plain background beside it)", False,
                       _int_range(0, 32)),
    'texture_noise_ratio': (NODE_DEFAULTS['texture_noise_ratio'],
                            'raise min_texture to this multiple of the image noise sigma (estimated per frame) '
                            'where that is higher; 0 = off', False, _float_range(0.0, 10.0)),
    'max_photometric_error': (0.0, 'no depth where the right image warped by the depth differs from the left by '
                              'more than this (mean grey levels over 5x5; bad matches, occlusions); 0 = off',
                              False, _float_range(0.0, 255.0)),
    'subpixel_radius': (0, 'refine depth by matching at full resolution within this many pixels of the '
                        "network's disparity (3: more accurate, most at range, for about one SGBM's time more; "
                        'ddl_core.subpixel); 0 = off', False,
                        _int_range(0, 16)),
    'guidance': (PostProcessing().guidance,
                 "depth hints for the network: 'auto' (sgbm for a guided checkpoint, else none); 'none'; "
                 "'sgbm' (OpenCV SGBM on the same pair, each set); "
                 "'topic' (hints/depth 32FC1 metres registered to the left image, or hints/points in the left "
                 "optical frame, paired by stamp like the images); 'sgbm+topic' (the topic's hints, SGBM's "
                 'where it has none: a LiDAR and the cameras together)', False, None),
    'guidance_scale': (PostProcessing().hint_scale,
                       "size at which 'sgbm' hints are matched (1 = full size: more precise, slower)", False,
                       _float_range(0.1, 1.0)),
    'guidance_smoothing': (PostProcessing().hint_smoothing,
                           "robust smoothing of 'sgbm' hints (Gaussian sigma in px; edges kept; "
                           'ddl_core.baselines.smooth_disparity); 0 = off', False,
                           _float_range(0.0, 20.0)),
    'guidance_full_size_disparities': (int(_DEFAULT_MODE['guidance_full_size_disparities']),
                                       "'sgbm' hints at full size, when the range's window is wider than twice this and "
                                       "than 256: "
                                       'SGBM matches this many disparities at full size and the nearer part of the '
                                       'range at half size (faster; a multiple of 16); 0 = the whole range at full size'
                                       + _BY_MODE,
                                       False,
                                       _int_range(0, 1024, 16)),
    'guidance_phases': (int(_DEFAULT_MODE['guidance_phases']),
                        "'sgbm' hints: SGBM also matches the pair with the right image shifted by 1/n px, n-1 "
                        "times, and takes the mean, which cancels most of its sub-pixel bias (on the outside road "
                        "scenes 16 % less error on SGBM's pixels; one more SGBM per phase; "
                        'ddl_core.baselines.sgbm_disparity); 1 = off' + _BY_MODE,
                        False, _int_range(1, 4)),
    'hint_agreement': (PostProcessing().hint_agreement,
                       "an unguided checkpoint keeps a hint's own value where its disparity is within this many px "
                       '(its uncertainty is then the hint\'s precision); 0 = never', False,
                       _float_range(0.0, 64.0)),
    'hint_trust': (PostProcessing().hint_trust, "a guided checkpoint publishes a hint's own value where its trust "
                   'head trusts it more than this (0 = every hint, 1 = none)', False,
                   _float_range(0.0, 1.0)),
    'classical_check': (PostProcessing().classical_check,
                        "'sgbm' hints: where SGBM answered but its further tests (phases, band) kept no hint, the "
                        "network's depth stays only within its uncertainty (+1 px) of SGBM's answer, else SGBM's "
                        'answer is published (ddl_core.postprocess.check_against_classical)', False, None),
    'max_input_pixels': (4_000_000, 'reject sets larger than this many pixels, before decoding them (memory): '
                         'the image (SGBM hints and the post-processing at output_resolution input work on it), '
                         'else the network input (width x height x input_scale^2)', False,
                         _int_range(1024, 100_000_000)),
    'occlusion_fill': (PostProcessing().occlusion_fill,
                       "with hints: a run of the network's depth between two published hints, farther on the left "
                       'and as wide as the disparity jump between them (the strip the nearer object hides from the '
                       "right camera), takes the farther hint's depth (ddl_core.fill.occlusion_fill)", False, None),
    'hint_completion': (PostProcessing().hint_completion,
                        "hints from the topic (a LiDAR's): carried along surfaces to the pixels between them, "
                        "a depth edge between two hints placed where the left image's colour changes, never past "
                        'the last hint into stereo\'s unknown (sky), '
                        'and fused with the depth by uncertainty; hints confident stereo contradicts are dropped '
                        'and counted (ddl_core.completion)', False, None),
    'hint_max_age_sec': (0.05, 'a hint message is paired with the set of the nearest stamp within this many '
                         'seconds; one farther off is stale: not used, counted in the diagnostics', False,
                         _float_range(0.0, 10.0)),
    'hint_wait_sec': (0.1, "how long a set waits for its hint when none near its stamp has come yet (a LiDAR's "
                      'sweep ends after the images); then it runs without (hints_late counts the waits that '
                      'found one)', False, _float_range(0.0, 1.0)),
    'temporal.mode': ('none', "depth over time: 'none'; 'static' (a camera that does not move); 'odometry' "
                      '(nav_msgs/Odometry on odom, the camera at temporal.camera_pose in its child frame): each '
                      'set is fused with the last ones, moved by the motion, by uncertainty; where they disagree '
                      '(a moving object) the new set wins; a hole is never filled from history (ddl_core.temporal)',
                      False, None),
    'temporal.max_frames': (10, 'history strength: the most sets of history that count (1 = the set alone; '
                            "ZED's depth_stabilization as a frame count)", False, _int_range(1, 100)),
    'temporal.camera_pose': (list(OPTICAL_IN_BASE), 'x y z qx qy qz qw of the left camera optical frame in the '
                             "odometry's child frame (base_link; REP 103); the default: at its origin, looking "
                             'along its x axis', False, None),
    'temporal.camera_pose_from_tf': (True, "where tf2_ros is importable (a system ROS), the camera's pose in the "
                                     "odometry's child frame comes from TF (the left image's frame_id in the "
                                     "odometry's child_frame_id), and temporal.camera_pose only when TF has none",
                                     False, None),
    'temporal.odom_max_age_sec': (0.1, 'odometry farther than this from a set\'s stamp is not used: the history '
                                  'restarts (a throttled warning); messages around the stamp are interpolated',
                                  False, _float_range(0.0, 10.0)),
    'temporal.max_speed': (60.0, 'm/s; a faster motion between two sets is an odometry jump: the history restarts',
                           False, _float_range(0.1, 1000.0)),
    'temporal.motion_stereo': (False, 'depth from motion: with a moving camera, the current left image is matched '
                               'against the last frames\' left images along the motion\'s epipolar lines (each '
                               'motion refined against the images first) and fused with stereo beyond 20 m where '
                               'the two agree (ddl_core.motion_stereo); a still camera or a turn in place is '
                               'stereo alone', False, None),
    'temporal.time_offset_sec': (0.0, "the odometry's clock minus the camera's (s): each set's pose is looked up "
                                 'at its stamp plus this', False, _float_range(-1.0, 1.0)),
    'fill_holes': (False, 'dense depth: fill pixels without an estimate from their row (KITTI background fill); '
                   'their uncertainty is +inf', False, None),
    'adaptation.enabled': (False, 'adapt the network to this camera while running (SGBM proxy labels); '
                           'not with onnx_model', True, None),
    'adaptation.every_n_sets': (10, 'offer every n-th set to the adaptation thread', True,
                                _int_range(1, 10000)),
    'adaptation.learning_rate': (1e-4, 'Adam learning rate of live adaptation', True,
                                 _float_range(1e-7, 1e-2)),
    'adaptation.crop_height': (192, 'crop of each adaptation step (px)', True, _int_range(32, 4096)),
    'adaptation.crop_width': (384, 'crop of each adaptation step (px)', True, _int_range(32, 8192)),
    'adaptation.save_path': ('', "where adapted weights are saved (periodically and on shutdown); '' = not saved",
                             True, None),
    'adaptation.save_period_sec': (60.0, 'seconds between saves of the adapted weights', True,
                                   _float_range(1.0, 86400.0)),
    'adaptation.validate_every': (20, 'steps between validations on held-out proxy labels; inference takes '
                                  'adapted weights only when they score better', True,
                                  _int_range(1, 10000)),
    'image_transport': ('raw', "'raw' (sensor_msgs/Image on left|right/image_rect) or 'compressed' "
                        "(CompressedImage JPEG/PNG on left|right/image_rect/compressed)", True, None),
    'approximate_sync': (False, 'pair topics by nearest stamp within sync_tolerance_sec (else exact stamps)', True, None),
    'sync_tolerance_sec': (0.01, 'largest stamp difference paired by approximate_sync (s)', True,
                           _float_range(0.0, 1.0)),
    'queue_size': (5, 'messages kept per input topic while waiting for a match', True, _int_range(1, 100)),
    'point_cloud.use_color': (True, 'add packed rgb from the left image to the point cloud', False, None),
    'point_cloud.stride': (1, 'keep every stride-th row and column of the point cloud', False,
                           _int_range(1, 64)),
    'point_cloud.max_depth': (0.0, 'drop points farther than this (m); 0 = max_depth', False,
                              _float_range(0.0, 5000.0)),
}
CHOICES = {'depth_mode': tuple(DEPTH_MODES), 'memory_format': MEMORY_FORMATS, 'output_resolution': ('input', 'network'),
           'depth_encoding': ('32FC1', '16UC1'), 'image_transport': ('raw', 'compressed'), 'guidance': GUIDANCE_MODES,
           'temporal.mode': TEMPORAL_MODES}
PARAMETERS: dict[str, ParameterSpec] = {name: ParameterSpec(*entry) for name, entry in _TABLE.items()}


def settings_from_parameters(p: dict[str, Any], *, default_planes: int) -> DepthSettings:
    """The estimator's settings from the node's parameters (the one place the two are mapped)."""
    post = PostProcessing(
        guidance=p['guidance'], hint_scale=float(p['guidance_scale']),
        hint_smoothing=float(p['guidance_smoothing']),
        hint_full_size_disparities=int(p['guidance_full_size_disparities']), hint_phases=int(p['guidance_phases']),
        hint_agreement=float(p['hint_agreement']),
        hint_trust=float(p['hint_trust']), classical_check=bool(p['classical_check']),
        subpixel_radius=int(p['subpixel_radius']), min_texture=float(p['min_texture']),
        texture_margin=int(p['texture_margin']), texture_noise_ratio=float(p['texture_noise_ratio']),
        max_photometric_error=float(p['max_photometric_error']),
        max_scale_uncertainty=float(p['uncertainty_threshold']), occlusion_fill=bool(p['occlusion_fill']),
        hint_completion=bool(p['hint_completion']), fill_holes=bool(p['fill_holes']))
    # num_planes 0 = the checkpoint's.
    return DepthSettings(min_depth=float(p['min_depth']), max_depth=float(p['max_depth']),
                         num_planes=int(p['num_planes']) or default_planes,
                         output_resolution=p['output_resolution'], post=post, input_scale=float(p['input_scale']))


def check_parameters(p: dict[str, Any]) -> str | None:
    """The first problem of a full set of parameter values (choices, and between parameters), or None."""
    for name, allowed in CHOICES.items():
        if p[name] not in allowed:
            return f'{name} must be one of {allowed}, got {p[name]!r}'
    if not p['min_depth'] < p['max_depth']:
        return f'min_depth ({p["min_depth"]}) must be < max_depth ({p["max_depth"]})'
    if p['num_planes'] == 1:
        return 'num_planes must be 0 (checkpoint default) or >= 2'
    if p['depth_encoding'] == '16UC1' and p['max_depth'] > MAX_16UC1_DEPTH:
        # Refused, not clipped: 0 means "no estimate" in 16UC1, so far depth would vanish.
        return (f'depth_encoding 16UC1 (uint16 millimetres) holds depth up to {MAX_16UC1_DEPTH} m, '
                f'but max_depth is {p["max_depth"]:g}: set max_depth <= {MAX_16UC1_DEPTH} or use 32FC1')
    pose = list(p['temporal.camera_pose'])
    if len(pose) != 7 or not all(math.isfinite(value) for value in pose):
        return f'temporal.camera_pose must be 7 finite numbers (x y z qx qy qz qw), got {pose}'
    if math.sqrt(sum(value * value for value in pose[3:])) < 1e-6:
        return f'temporal.camera_pose has a zero quaternion {pose[3:]}: the identity is 0 0 0 1'
    return None
