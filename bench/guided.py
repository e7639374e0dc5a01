"""Guided DDL-Net against the strongest classical configuration, on data the project did not render.

Scene sets as in ``bench/accuracy.py`` (the real Middlebury Motorcycle pair; road scenes from
``bench/outside_scenes.py``). Methods, side by side on the same frames:

* ``SGBM``: OpenCV SGBM 3-way on the colour images (``ddl_core.baselines``) reaching the network's
  near end; its ``dense`` column is SGBM + the KITTI background fill. ``SGBM (scene range)``
  reaches only the nearest ground truth of each frame: fewer left-border columns lost, the
  strongest SGBM + fill we found. ``SGBM in range, smoothed``: the guided default's hints on
  their own: SGBM's matches within the depth range only (the rest are holes for the fill), its
  sub-pixel bias cancelled over the default's ``hint_phases`` (``--phases 1 2``: a row each, and
  one for each guided default), through ``smooth_disparity``; the strongest classical
  configuration we have.
* each checkpoint with the node's defaults (texture test), for each ``--guidance`` mode; ``sgbm``
  with hints matched at half size (the default) and, with ``--full-size-hints``, at full size.
* ``--lidar D``: the first guided checkpoint with LiDAR-like hints (``lidar_like_hints``, density D,
  3 cm noise) from the ground truth, alone and with SGBM's (``guidance: sgbm+topic``), on the road
  scenes.

Scored with accuracy.py's ``score_frames``; besides accuracy.py's columns it prints, per 10 m bin
beyond 40 m and overall, the method's error on the pixels where it and SGBM both answer next to
SGBM's error on the same pixels.

    python -m bench.guided --checkpoint ddl_core/weights/ddlnet_fast.pt out/train/guided/best.pt --road 3
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from bench.accuracy import FAR_BINS, RANGE, Frame, Predictor, Scores, motorcycle_frames, score_frames, table, write_report
from bench.outside_scenes import DEFAULT_PHOTOS, outside_road_frames
from ddl_core.baselines import sgbm_depth
from ddl_core.checkpoint import load_checkpoint
from ddl_core.geometry import StereoCamera
from ddl_core.guidance import lidar_like_hints, sgbm_hints
from ddl_core.inference import NODE_DEFAULTS, DepthEstimator
from ddl_core.postprocess import PostProcessing


def versus_table(scores: dict[str, Scores], *, reference: str) -> str:
    """Where the method and SGBM both answer: method / SGBM error, and the share of SGBM's pixels kept."""
    labels = ['all'] + [f'[{low:g}, {high:g})' for low, high in FAR_BINS]
    head = '| method | ' + ' | '.join(f'{label} method / SGBM' for label in labels) + ' | share of SGBM px |'
    lines = [head, '|---|' + '---|' * (len(labels) + 1)]
    for name, s in scores.items():
        if name == reference:
            continue
        cells = [f'{s.both.result().mae:.3f} / {s.reference_both.result().mae:.3f}'] + [
            f'{s.far_bin(s.both, index):.3f} / {s.far_bin(s.reference_both, index):.3f}' for index in range(len(FAR_BINS))]
        lines.append(f'| {name} | ' + ' | '.join(cells) + f' | {s.share("reference_pixels"):.2f} |')
    return '\n'.join(lines)


def dense_bins_table(scores: dict[str, Scores]) -> str:
    head = '| method | ' + ' | '.join(f'[{low:g}, {high:g}) dense' for low, high in FAR_BINS) + ' |'
    lines = [head, '|---|' + '---|' * len(FAR_BINS)]
    for name, s in scores.items():
        lines.append(f'| {name} | ' + ' | '.join(f'{s.far_bin(s.dense, index):.2f}' for index in range(len(FAR_BINS))) + ' |')
    return '\n'.join(lines)


def methods_for(checkpoints: list[Path], frames: list[Frame], *, min_depth: float, max_depth: float,
                guidance: list[str], full_size_hints: bool, lidar: float, threads: int | None,
                agreement: float, trusts: list[float] | None = None,
                smoothings: list[float] | None = None, phases: list[int] | None = None) -> dict[str, Predictor]:
    trusts = trusts or [0.5]
    smoothings = smoothings or [PostProcessing().hint_smoothing]
    phases = phases or [PostProcessing().hint_phases]
    def sgbm(left: np.ndarray, right: np.ndarray, camera: StereoCamera, index: int) -> np.ndarray:
        return sgbm_depth(left, right, camera, min_depth=min_depth, max_depth=max_depth)

    def sgbm_scene(left: np.ndarray, right: np.ndarray, camera: StereoCamera, index: int) -> np.ndarray:
        nearest = float(np.nanmin(np.where(frames[index][2] >= RANGE[0], frames[index][2], np.nan)))
        return sgbm_depth(left, right, camera, min_depth=max(nearest, min_depth), max_depth=max_depth)

    def sgbm_as_hints(count: int) -> Predictor:
        def predict(left: np.ndarray, right: np.ndarray, camera: StereoCamera, index: int) -> np.ndarray:
            return sgbm_hints(left, right, camera, min_depth=min_depth, max_depth=max_depth,
                              smoothing=PostProcessing().hint_smoothing, phases=count).depth
        return predict

    def phase_label(count: int) -> str:
        return f', {count} phase{"s" * (count > 1)}' if len(phases) > 1 else ''

    methods: dict[str, Predictor] = {'SGBM': sgbm, 'SGBM (scene range)': sgbm_scene}
    for count in phases:
        methods[f'SGBM in range, smoothed{phase_label(count)}'] = sgbm_as_hints(count)
    options = dict(NODE_DEFAULTS, num_threads=threads, min_depth=min_depth, max_depth=max_depth,
                   hint_agreement=agreement, hint_trust=trusts[0])

    def network(estimator: DepthEstimator, lidar_density: float = 0.0) -> Predictor:
        def predict(left: np.ndarray, right: np.ndarray, camera: StereoCamera, index: int) -> tuple[np.ndarray, np.ndarray]:
            hints = None
            if lidar_density:
                hints = lidar_like_hints(frames[index][2], np.random.default_rng(index), density=lidar_density,
                                         noise=0.03)
            result = estimator.predict(left, right, camera, hints=hints)
            return result.depth, result.scale_uncertainty
        return predict

    first_guided: Path | None = None
    for path in checkpoints:
        label = path.stem if path.parent.name == 'weights' else f'{path.parent.name}/{path.stem}'
        guided = load_checkpoint(path)[0].guided
        if guided and first_guided is None:
            first_guided = path
        for mode in guidance:
            variants = [('', 0.5)] + ([(' full-size hints', 1.0)] if full_size_hints and mode == 'sgbm' else [])
            for suffix, scale in variants:
                for trust in (trusts if guided and mode == 'sgbm' else trusts[:1]):
                    for smoothing in (smoothings if mode == 'sgbm' else smoothings[:1]):
                        for count in (phases if mode == 'sgbm' else phases[:1]):
                            named = f' trust {trust:g}' if guided and mode == 'sgbm' and len(trusts) > 1 else ''
                            named += f' smoothing {smoothing:g}' if mode == 'sgbm' and len(smoothings) > 1 else ''
                            named += phase_label(count) if mode == 'sgbm' else ''
                            estimator = DepthEstimator.from_checkpoint(path, depth_mode='accurate', **{
                                **options, 'guidance': mode, 'hint_scale': scale, 'hint_trust': trust,
                                'hint_smoothing': smoothing, 'hint_phases': count})  # type: ignore[arg-type]
                            methods[f'{label} guidance {mode}{suffix}{named}'] = network(estimator)
    if lidar and first_guided is not None:
        for mode, named in (('topic', ''), ('sgbm+topic', ' + SGBM')):
            estimator = DepthEstimator.from_checkpoint(first_guided, depth_mode='accurate',
                                                       **{**options, 'guidance': mode})  # type: ignore[arg-type]
            methods[f'{first_guided.parent.name}/{first_guided.stem} LiDAR {lidar:.0%}{named}'] = network(estimator, lidar)
    return methods


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--checkpoint', type=Path, nargs='+', default=[Path('ddl_core/weights/ddlnet_fast.pt')])
    parser.add_argument('--guidance', nargs='+', default=['none', 'sgbm'], choices=['none', 'sgbm'])
    parser.add_argument('--full-size-hints', action='store_true', help='also SGBM hints matched at full size')
    parser.add_argument('--agreement', type=float, default=1.0, help="estimator's hint_agreement (px)")
    parser.add_argument('--smoothing', type=float, nargs='+', default=None,
                        help="estimator's hint_smoothing for sgbm hints (several: one row each; default: the node's)")
    parser.add_argument('--phases', type=int, nargs='+', default=None,
                        help="estimator's hint_phases for sgbm hints (several: one row each; default: the node's)")
    parser.add_argument('--trust', type=float, nargs='+', default=[0.5],
                        help="estimator's hint_trust for guided checkpoints (several: one row each)")
    parser.add_argument('--lidar', type=float, default=0.0, help='also LiDAR-like hints of this density (road)')
    parser.add_argument('--road', type=int, default=3)
    parser.add_argument('--road-seed', type=int, default=7_000_000)
    parser.add_argument('--photos', type=Path, default=DEFAULT_PHOTOS)
    parser.add_argument('--no-motorcycle', action='store_true')
    parser.add_argument('--motorcycle-range', type=float, nargs=2, default=(2.0, 6.0),
                        help='depth range for the motorcycle pair (its GT spans 2.1-5.0 m)')
    parser.add_argument('--threads', type=int, default=None)
    parser.add_argument('--out', type=Path, default=None, help='also write the tables to this Markdown file')
    args = parser.parse_args()
    reports = []
    sets: list[tuple[str, list[Frame], tuple[float, float], bool]] = []
    if not args.no_motorcycle:
        sets.append(('Middlebury 2014 Motorcycle (scikit-image, 1/4 size)', motorcycle_frames(),
                     tuple(args.motorcycle_range), False))
    if args.road:
        sets.append((f'{args.road} outside road scenes (seeds {args.road_seed}+)',
                     outside_road_frames(args.road, photos=args.photos, first_seed=args.road_seed), (1.0, 80.0), True))
    for title, frames, (low, high), far in sets:
        methods = methods_for(args.checkpoint, frames, min_depth=low, max_depth=high, guidance=args.guidance,
                              full_size_hints=args.full_size_hints, lidar=args.lidar if far else 0.0,
                              threads=args.threads, agreement=args.agreement, trusts=args.trust,
                              smoothings=args.smoothing, phases=args.phases)
        scores, seconds = score_frames(frames, methods, reference='SGBM')
        reports.append(table(f'{title}, range {low:g}-{high:g} m; MAE in metres; "dense" = after the background '
                             f'fill (SGBM dense = SGBM + fill)', scores, seconds, len(frames), far=far))
        reports.append('Where the method and SGBM both answer (metres):\n\n' + versus_table(scores, reference='SGBM'))
        if far:
            reports.append('Dense MAE per bin beyond 40 m (metres):\n\n' + dense_bins_table(scores))
    write_report(reports, args.out)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
