"""Score recorded depth against a bag's ground truth, matched by header stamp."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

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

    @property
    def missing(self) -> int:
        return self.frames - self.received


_LEFT_TOPICS = ('/left/image_rect', '/left/image_rect/compressed')


def evaluate_bags(recorded: str | Path, ground_truth: str | Path, out: str | Path, *,
                  depth_topic: str = '/depth/image', gt_topic: str = '/depth_gt') -> BagEvaluation:
    out = Path(out)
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
    gt: dict[int, np.ndarray] = {}
    infos: dict[str, object] = {}
    for message in read_messages(ground_truth):
        if message.topic == gt_topic:
            msg = decode(message)
            gt[_stamp(msg)] = depth_image_to_array(msg)
        elif message.topic in ('/left/camera_info', '/right/camera_info') and message.topic not in infos:
            infos[message.topic] = decode(message)
        elif (message.topic in _LEFT_TOPICS and sample_left is None and sample is not None
              and header_stamp(message) == sample):
            sample_left = message
    if not gt:
        raise DDLRosError(f'{ground_truth} has no {gt_topic} messages')
    camera = None
    if len(infos) == 2:
        camera = camera_from_infos(infos['/left/camera_info'], infos['/right/camera_info'])
    fb = camera.focal_baseline if camera is not None else None
    accumulator = DepthErrorAccumulator()
    rows: list[dict[str, object]] = []
    matched = sorted(set(gt) & set(predictions))
    for stamp in matched:
        prediction, truth = predictions[stamp], gt[stamp]
        if prediction.shape != truth.shape:
            raise DDLRosError(f'recorded depth {prediction.shape} and ground truth {truth.shape} differ in size '
                              '(record at output_resolution: input)')
        accumulator.update(prediction, truth, focal_baseline=fb)
        single = depth_metrics(prediction, truth, focal_baseline=fb)
        rows.append({'frame': stamp, 'method': 'recorded', 'ms': '', 'mae': round(single.mae, 4),
                     'density': round(single.density, 4)})
    node_counts: dict[str, int] = {}
    if diagnostics is not None and diagnostics.status:
        node_counts = {kv.key: int(kv.value) for kv in diagnostics.status[0].values if kv.value.isdigit()}
    node_dropped = {key[len('dropped_'):]: value for key, value in node_counts.items() if key.startswith('dropped_')}
    if not matched:
        return BagEvaluation(frames=len(gt), received=0, table='(no depth frame matched the ground truth)',
                             node_dropped=node_dropped, node_counts=node_counts)
    evaluation = Evaluation({'DDL-Net (recorded)': accumulator.result()}, rows)
    title = (f'{len(matched)} of {len(gt)} ground-truth frames received a depth image; errors in metres.')
    paths = write_report(out, evaluation, title=title)
    if sample not in gt:           # the middle recorded frame has no ground truth: the middle matched one
        sample, sample_left = matched[len(matched) // 2], None
    left = to_rgb8(decode_image(sample_left)) if sample_left is not None else None
    if left is not None:
        paths.append(out / 'sheet.png')
        frame_sheet(left, gt[sample], {'DDL-Net (recorded)': predictions[sample]}, min_depth=1.0, max_depth=80.0,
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
                         paths=paths, node_dropped=node_dropped, node_counts=node_counts)
