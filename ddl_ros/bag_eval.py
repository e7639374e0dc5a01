"""Score recorded depth against a bag's ground truth, matched by header stamp, beside classical stereo.

On the same frames the strongest plain OpenCV SGBM (``ddl_core.baselines.sgbm_depth``: 3-way,
colour, padded, over the range's window) is run from the bag's own images, with and without the
row fill, and the recorded depth is scored with the fill too: the question a user of
stereo_image_proc asks ("is it better than SGBM?") is answered densely and as published.
With ``depth_modes`` each named mode of the checkpoint (``ddl_core.depth_modes``) is also run here,
in this process, on the same frames and timed beside SGBM: the recorded depth is the node's mode,
the others are what the node would publish in theirs. ``also`` scores other recordings of the same
bag beside it (the node with ``temporal.mode`` off and on, say), and ``bin_width`` adds each
method's dense error per ground-truth depth bin and, where the bag has ``/moving_gt``, on the
moving object's pixels.
"""
from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from itertools import pairwise
from pathlib import Path
from typing import Any

import numpy as np

from ddl_core.baselines import sgbm_depth
from ddl_core.fill import background_fill
from ddl_core.metrics import DepthErrorAccumulator, depth_metrics, format_pmae_table
from ddl_core.reports import Evaluation, frame_sheet, write_report
from ddl_core.visualize import colorize_depth, colorize_error, write_ply, write_png
from ddl_ros.bagtools import BagMessage, decode, decode_image, header_stamp, read_messages
from ddl_ros.conversions import (
    camera_from_infos,
    depth_image_to_array,
    stamp_ns,
    to_rgb8,
)
from ddl_ros.errors import DDLRosError

__all__ = ['BagEvaluation', 'evaluate_bags']


def _stamp(msg: Any) -> int:
    return stamp_ns(msg.header.stamp)


@dataclass
class BagEvaluation:
    frames: int
    received: int
    table: str
    paths: list[Path] = field(default_factory=list)
    node_dropped: dict[str, int] = field(default_factory=dict)
    #: Every integer value of the node's last recorded /diagnostics (sets_in, published, dropped_*).
    node_counts: dict[str, int] = field(default_factory=dict)
    #: ms per frame: the node's inference p50 (its diagnostics), SGBM's here on the same frames.
    ms_per_frame: dict[str, float] = field(default_factory=dict)
    #: Markdown: each method's dense MAE per ground-truth bin (and on /moving_gt); '' without bins.
    bin_table: str = ''

    @property
    def missing(self) -> int:
        return self.frames - self.received

    def speed_line(self) -> str:
        """One line of ms per frame, or '' without timings."""
        if not self.ms_per_frame:
            return ''
        return ('ms per frame: ' + ', '.join(f'{name} {ms:.0f}' for name, ms in self.ms_per_frame.items())
                + ' (the node: its inference p50; SGBM and the modes run here: medians, on the same frames)')


_LEFT_TOPICS = ('/left/image_rect', '/left/image_rect/compressed')
_RIGHT_TOPICS = ('/right/image_rect', '/right/image_rect/compressed')
#: The rows of the table, beside the recorded depth.
RECORDED, RECORDED_FILLED = 'DDL-Net (recorded)', 'DDL-Net (recorded) + fill'
SGBM, SGBM_FILLED = 'OpenCV SGBM (strongest)', 'OpenCV SGBM + fill'


def _filled_name(name: str) -> str:
    return f'{name} + fill'


class _BinErrors:
    """Per method: absolute error sums and pixel counts per ground-truth bin and on the moving object."""

    def __init__(self, edges: Sequence[float]):
        self.edges = list(edges)
        self.sums: dict[str, np.ndarray] = {}
        self.counts: dict[str, np.ndarray] = {}

    def update(self, name: str, depth: np.ndarray, truth: np.ndarray, moving: np.ndarray | None) -> None:
        error = np.abs(np.nan_to_num(depth, nan=0.0, posinf=0.0) - truth)
        with np.errstate(invalid='ignore'):
            scopes = [np.isfinite(truth) & (truth >= low) & (truth < high)
                      for low, high in pairwise(self.edges)]
        scopes.append(np.isfinite(truth) & (moving if moving is not None else np.zeros(truth.shape, bool)))
        sums = np.array([float(error[scope].sum()) for scope in scopes])
        counts = np.array([int(scope.sum()) for scope in scopes])
        self.sums[name] = self.sums.get(name, 0.0) + sums
        self.counts[name] = self.counts.get(name, 0) + counts

    def table(self) -> str:
        moving = any(counts[-1] for counts in self.counts.values())
        heads = [f'[{low:g}, {high:g}) m' for low, high in pairwise(self.edges)] + \
            (['moving object'] if moving else [])
        lines = ['| method | ' + ' | '.join(heads) + ' |', '|---|' + '---|' * len(heads)]
        for name, sums in self.sums.items():
            counts = self.counts[name]
            cells = [f'{total / count:.3f}' if count else '' for total, count in zip(sums, counts, strict=True)]
            lines.append(f'| {name} | ' + ' | '.join(cells[:len(heads)]) + ' |')
        return '\n'.join(lines)


def mode_name(mode: str) -> str:
    """The row of a depth mode run in-process."""
    return f'DDL-Net {mode} (here)'


def evaluate_bags(recorded: str | Path, ground_truth: str | Path, out: str | Path, *,
                  depth_topic: str = '/depth/image', gt_topic: str = '/depth_gt', baselines: bool = True,
                  min_depth: float = 1.0, max_depth: float = 80.0, depth_modes: Sequence[str] = (),
                  checkpoint: str | Path | None = None, also: Mapping[str, str | Path] | None = None,
                  bin_width: float = 0.0) -> BagEvaluation:
    """``baselines``: also SGBM and SGBM + fill on the same frames, over ``min_depth``-``max_depth``
    (the node's range). ``depth_modes``: also each of these modes of ``checkpoint`` (default: the
    shipped one) on the same frames, in this process, timed. ``also``: name -> another recording's
    bag, scored on the frames all recordings have. ``bin_width`` > 0: the dense (row-filled) error
    per ground-truth bin of that width from ``min_depth`` to ``max_depth`` ([1, 10), [10, 20), ...
    for 1-80 m and 10), and on ``/moving_gt`` where present."""
    out = Path(out)
    others: dict[str, dict[int, np.ndarray]] = {}
    for name, path in (also or {}).items():
        others[name] = {_stamp(msg): depth_image_to_array(msg) for msg in
                        (decode(message) for message in read_messages(path, topics=[depth_topic]))}
    estimators: dict[str, Any] = {}
    if depth_modes:
        from ddl_core.checkpoint import DEFAULT_CHECKPOINT
        from ddl_core.inference import DepthEstimator
        estimators = {mode_name(mode): DepthEstimator.from_checkpoint(checkpoint or DEFAULT_CHECKPOINT, depth_mode=mode,
                                                                      min_depth=min_depth, max_depth=max_depth)
                      for mode in depth_modes}
    predictions: dict[int, np.ndarray] = {}
    cloud = None
    diagnostics = None
    for message in read_messages(recorded):
        if message.topic == depth_topic:
            msg = decode(message)
            predictions[_stamp(msg)] = depth_image_to_array(msg)
        elif message.topic == '/points' and cloud is None:
            cloud = decode(message)
        elif message.topic == '/diagnostics':
            diagnostics = decode(message)
    # The frame shown in the figures: the middle recorded one. Its left image is kept from the one
    # pass over the ground-truth bag (the others are never decoded).
    sample = sorted(predictions)[len(predictions) // 2] if predictions else None
    sample_left: BagMessage | None = None
    pairs: dict[int, dict[str, BagMessage]] = {}        # the recorded frames' images, for the baselines
    gt: dict[int, np.ndarray] = {}
    infos: dict[str, object] = {}
    moving: dict[int, np.ndarray] = {}
    for message in read_messages(ground_truth):
        if message.topic == gt_topic:
            msg = decode(message)
            gt[_stamp(msg)] = depth_image_to_array(msg)
        elif message.topic == '/moving_gt' and bin_width > 0:
            msg = decode(message)
            moving[_stamp(msg)] = decode_image(message) > 0
        elif message.topic in ('/left/camera_info', '/right/camera_info') and message.topic not in infos:
            infos[message.topic] = decode(message)
        elif message.topic in _LEFT_TOPICS + _RIGHT_TOPICS:
            stamp = header_stamp(message)
            if message.topic in _LEFT_TOPICS and sample_left is None and stamp == sample:
                sample_left = message
            if (baselines or estimators) and stamp in predictions:
                pairs.setdefault(stamp, {})['left' if message.topic in _LEFT_TOPICS else 'right'] = message
    if not gt:
        raise DDLRosError(f'{ground_truth} has no {gt_topic} messages')
    camera = None
    if len(infos) == 2:
        camera = camera_from_infos(infos['/left/camera_info'], infos['/right/camera_info'])
    fb = camera.focal_baseline if camera is not None else None
    with_baselines = baselines and camera is not None
    names = [RECORDED, RECORDED_FILLED, *(label for name in others for label in (name, _filled_name(name))),
             *((SGBM, SGBM_FILLED) if with_baselines else ()), *(estimators if camera is not None else ())]
    accumulators = {name: DepthErrorAccumulator() for name in names}
    rows: list[dict[str, object]] = []
    seconds: dict[str, list[float]] = {name: [] for name in (SGBM, *estimators)}
    shown_maps_at: dict[str, dict[int, np.ndarray]] = {name: {} for name in (SGBM, *estimators)}
    matched = sorted(set(gt) & set(predictions).intersection(*(set(depths) for depths in others.values())))
    # Bins from the range's near end, then at multiples of bin_width: [1, 10), [10, 20), ...
    edges = [min_depth, *np.arange((min_depth // bin_width + 1) * bin_width, max_depth, bin_width), max_depth] \
        if bin_width > 0 else []
    bins = _BinErrors([float(edge) for edge in edges])
    for stamp in matched:
        prediction, truth = predictions[stamp], gt[stamp]
        if prediction.shape != truth.shape:
            raise DDLRosError(f'recorded depth {prediction.shape} and ground truth {truth.shape} differ in size '
                              '(record at output_resolution: input)')
        maps = {RECORDED: prediction, RECORDED_FILLED: background_fill(prediction)[0]}
        for name, depths in others.items():
            maps.update({name: depths[stamp], _filled_name(name): background_fill(depths[stamp])[0]})
        pair = pairs.get(stamp, {})
        if camera is not None and len(pair) == 2:
            left_rgb, right_rgb = (to_rgb8(decode_image(pair[side])) for side in ('left', 'right'))
            if with_baselines:
                started = time.perf_counter()
                classical = sgbm_depth(left_rgb, right_rgb, camera, min_depth=min_depth, max_depth=max_depth)
                seconds[SGBM].append(time.perf_counter() - started)
                maps.update({SGBM: classical, SGBM_FILLED: background_fill(classical)[0]})
                shown_maps_at[SGBM][stamp] = classical
            for name, estimator in estimators.items():
                started = time.perf_counter()
                maps[name] = estimator.predict(left_rgb, right_rgb, camera).depth
                seconds[name].append(time.perf_counter() - started)
                shown_maps_at[name][stamp] = maps[name]
        if bin_width > 0:          # dense: every method's holes row-filled alike
            filled = {RECORDED_FILLED: maps[RECORDED_FILLED],
                      **{_filled_name(other): maps[_filled_name(other)] for other in others},
                      **({SGBM_FILLED: maps[SGBM_FILLED]} if SGBM_FILLED in maps else {}),
                      **{_filled_name(name): background_fill(maps[name])[0] for name in estimators if name in maps}}
            for name, depth in filled.items():
                bins.update(name, depth, truth, moving.get(stamp))
        for name, depth in maps.items():
            accumulators[name].update(depth, truth, focal_baseline=fb)
            single = depth_metrics(depth, truth, focal_baseline=fb)
            rows.append({'frame': stamp, 'method': name, 'ms': '', 'mae': round(single.mae, 4),
                         'density': round(single.density, 4)})
    node_counts: dict[str, int] = {}
    if diagnostics is not None and diagnostics.status:
        node_counts = {kv.key: int(kv.value) for kv in diagnostics.status[0].values if kv.value.isdigit()}
    node_dropped = {key[len('dropped_'):]: value for key, value in node_counts.items() if key.startswith('dropped_')}
    if not matched:
        return BagEvaluation(frames=len(gt), received=0, table='(no depth frame matched the ground truth)',
                             node_dropped=node_dropped, node_counts=node_counts)
    recordings = {RECORDED, RECORDED_FILLED, *(label for name in others for label in (name, _filled_name(name)))}
    shown = [name for name in accumulators if name in recordings or seconds.get(name)
             or (name == SGBM_FILLED and seconds[SGBM])]
    evaluation = Evaluation({name: accumulators[name].result() for name in shown}, rows)
    ms_per_frame: dict[str, float] = {}
    if diagnostics is not None and diagnostics.status:
        latency = {kv.key: kv.value for kv in diagnostics.status[0].values}.get('inference_ms_p50', 'nan')
        ms_per_frame[RECORDED] = float(latency)
    for name, values in seconds.items():
        if values:
            ms_per_frame[name] = float(np.median(values) * 1000)
    title = (f'{len(matched)} of {len(gt)} ground-truth frames received a depth image; errors in metres.')
    paths = write_report(out, evaluation, title=title)
    if sample not in gt:           # the middle recorded frame has no ground truth: the middle matched one
        sample, sample_left = matched[len(matched) // 2], None
    left = to_rgb8(decode_image(sample_left)) if sample_left is not None else None
    if left is not None:
        paths.append(out / 'sheet.png')
        shown_maps = {RECORDED: predictions[sample]}
        shown_maps.update({name: maps_at[sample] for name, maps_at in shown_maps_at.items() if sample in maps_at})
        frame_sheet(left, gt[sample], shown_maps, min_depth=1.0, max_depth=80.0,
                    title=f'frame at {sample * 1e-9:.3f} s').savefig(paths[-1])
    paths.append(write_png(out / 'depth.png', colorize_depth(predictions[sample], min_depth=1.0, max_depth=80.0)))
    paths.append(write_png(out / 'error.png', colorize_error(predictions[sample], gt[sample])))
    if cloud is not None:
        points = np.frombuffer(bytes(cloud.data), np.float32).reshape(-1, cloud.point_step // 4)
        colours = None
        if cloud.point_step == 16:
            colours = points[:, 3].copy().view(np.uint8).reshape(-1, 4)[:, [2, 1, 0]]
        paths.append(write_ply(out / 'points.ply', points[:, :3], colours))
    elif camera is not None:
        paths.append(write_ply(out / 'points.ply', camera.backproject(predictions[sample]).reshape(-1, 3)))
    return BagEvaluation(frames=len(gt), received=len(matched), table=format_pmae_table(evaluation.metrics),
                         paths=paths, node_dropped=node_dropped, node_counts=node_counts, ms_per_frame=ms_per_frame,
                         bin_table=bins.table() if bin_width > 0 else '')
