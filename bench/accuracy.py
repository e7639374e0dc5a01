"""Accuracy on data the project did not render: the network against SGBM and SGBM + hole fill.

Scene sets (ground truth for every one; none comes from ``ddl_core.data.synthetic``):

* ``motorcycle``: the real Middlebury 2014 Motorcycle pair at 1/4 size that scikit-image ships
  (``skimage.data.stereo_motorcycle()``; a benchmark extra: ``pip install scikit-image``).
  Calibration from Middlebury's calib.txt (full size: f 3979.911 px, B 193.001 mm, doffs 124.343 px,
  cx 1244.772, cy 1019.507), divided by 4; Z = f B / (d + doffs).
* ``road``: road scenes from ``bench/outside_scenes.py`` (photographs warped onto planes with
  OpenCV, DrivingStereo half-size camera), photos from a folder the training never reads.
* ``--synthetic N``: for reference, N held-out pairs of the project's own renderer (seeds 2000000+,
  never trained on) scored the same way.

Methods: each checkpoint as published (NaN where it has no estimate) and densified with the KITTI
background fill (``ddl_core.fill``), OpenCV SGBM (3-way, block 5, reaching the range's near end) and
SGBM + the same fill. Columns (metres):

* ``dense``: MAE over every ground-truth pixel in [1, 80) m after the fill (a hole costs what the
  fill guesses there); the number a user of a dense map sees.
* ``own valid`` (``density``): MAE over the method's own estimates, and their share of the GT.
* ``both answer``: MAE over the pixels where this method *and* SGBM give an estimate.
* road only: the same over ground truth >= 40 m (pixel-weighted over the bins [40, 80)), and
  ``sky < 40 m``: the share of sky pixels (no ground truth at all there) published as depth nearer
  than half the range: phantom obstacles.
* ``error > 2 SU``: the share of the network's estimates whose error exceeds twice its scale
  uncertainty (calibration; a Laplace or Gaussian error would give ~14 % / 5 %).

    python -m bench.accuracy --checkpoint ddl_core/weights/ddlnet_fast.pt [more.pt ...] --road 3
"""
from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from bench.outside_scenes import DEFAULT_PHOTOS, outside_road_frames
from ddl_core.baselines import sgbm_depth
from ddl_core.fill import background_fill
from ddl_core.geometry import StereoCamera
from ddl_core.inference import DepthEstimator
from ddl_core.metrics import DepthErrorAccumulator
from ddl_core.postprocess import PostProcessing

Frame = tuple[np.ndarray, np.ndarray, np.ndarray, StereoCamera]
#: depth, or (depth, scale uncertainty) for the network
Predictor = Callable[[np.ndarray, np.ndarray, StereoCamera, int], Any]     # (left, right, camera, frame index)
RANGE = (1.0, 80.0)
FAR_BINS = ((40.0, 50.0), (50.0, 60.0), (60.0, 70.0), (70.0, 80.0))
_UNFILLED = 1e-6     # a pixel the fill leaves empty scores as a depth of ~0


def motorcycle_frames() -> list[Frame]:
    try:
        from skimage.data import stereo_motorcycle
    except ImportError:
        raise SystemExit('bench/accuracy.py: the motorcycle set needs scikit-image (pip install scikit-image)') from None
    left, right, disparity = stereo_motorcycle()
    f, cx, cy, doffs, baseline = 3979.911 / 4, 1244.772 / 4, 1019.507 / 4, 124.343 / 4, 0.193001
    camera = StereoCamera(fx=f, fy=f, cx_left=cx, cx_right=cx + doffs, cy=cy, baseline=baseline,
                          width=left.shape[1], height=left.shape[0])
    with np.errstate(invalid='ignore', divide='ignore'):
        depth = np.where(np.isfinite(disparity), f * baseline / (disparity + doffs), np.nan).astype(np.float32)
    return [(left, right, depth, camera)]


class Scores:
    """One method's pixel-weighted errors over frames, kept in ``ddl_core.metrics`` accumulators.

    Bins: [near end, 40 m) and the 10 m bins beyond (``FAR_BINS``), so the far numbers are the
    accumulators' own per-bin means. ``dense`` scores the method after the background fill (a
    pixel the fill leaves empty counts as a depth of ~0: its whole ground truth as error).
    """

    def __init__(self, gt_range: tuple[float, float] = RANGE) -> None:
        low, high = gt_range
        far_start = FAR_BINS[0][0]
        # The bins tile gt_range exactly: [low, 40), then FAR_BINS cut at high, then [80, high) if any.
        far = [(a, min(b, high)) for a, b in FAR_BINS if a < high]
        if high > FAR_BINS[-1][1]:
            far.append((FAR_BINS[-1][1], high))
        if not low < min(far_start, high):
            raise ValueError(f'gt_range must start below {far_start:g} m and end above its start, got {gt_range}')
        bins = ((low, min(far_start, high)), *far)
        self.dense, self.own, self.both, self.reference_both = (DepthErrorAccumulator(bins) for _ in range(4))
        self.far_own = DepthErrorAccumulator(((far_start, high),)) if high > far_start else None  # density >= 40 m
        self.counts: dict[str, list[int]] = {}
        self.gt_range = gt_range

    def add_frame(self, depth: np.ndarray, gt: np.ndarray, *, uncertainty: np.ndarray | None = None,
                  reference: np.ndarray | None = None) -> None:
        """Score one frame's depth (NaN = no estimate); ``reference``: the reference method's depth
        on the same frame (for "both answer"); ``uncertainty``: the method's SU (calibration)."""
        low, high = self.gt_range
        with np.errstate(invalid='ignore'):
            has_gt = np.isfinite(gt) & (gt >= low) & (gt < high)
            valid = np.isfinite(depth) & (depth > 0)
        sky = ~np.isfinite(gt)
        filled, _ = background_fill(depth)
        self.dense.update(np.where(np.isfinite(filled), filled, _UNFILLED), gt)
        self.own.update(depth, gt)
        if self.far_own is not None:
            self.far_own.update(depth, gt)
        if reference is not None:
            with np.errstate(invalid='ignore'):
                reference_valid = np.isfinite(reference) & (reference > 0)
            self.both.update(np.where(reference_valid, depth, np.nan), gt)
            self.reference_both.update(np.where(valid, reference, np.nan), gt)
            self.count('reference_pixels', has_gt & valid & reference_valid, has_gt & reference_valid)
        self.count('sky_near', sky & valid & (depth < high / 2), sky)
        if uncertainty is not None:
            # Calibration: how often the error exceeds twice the scale uncertainty.
            error = np.abs(np.where(valid, depth, 0) - np.nan_to_num(gt))
            self.count('beyond_2su', has_gt & valid & (error > 2 * uncertainty), has_gt & valid)

    def count(self, key: str, hits: np.ndarray, total: np.ndarray) -> None:
        """Add a share's numerator and denominator (boolean maps)."""
        tally = self.counts.setdefault(key, [0, 0])
        tally[0] += int(hits.sum())
        tally[1] += int(total.sum())

    def share(self, key: str) -> float:
        hits, total = self.counts.get(key, (0, 0))
        return hits / total if total else float('nan')

    def far_mae(self, accumulator: DepthErrorAccumulator) -> float:
        """Pixel-weighted MAE over the bins beyond 40 m."""
        metrics = accumulator.result()
        counts = np.asarray(metrics.bin_counts[1:], dtype=np.float64)
        errors = np.nan_to_num(np.asarray(metrics.pmae[1:], dtype=np.float64))
        return float((errors * counts).sum() / counts.sum()) if counts.sum() else float('nan')

    def far_bin(self, accumulator: DepthErrorAccumulator, index: int) -> float:
        """PMAE of ``FAR_BINS[index]`` (NaN where gt_range ends before it)."""
        pmae = accumulator.result().pmae
        return pmae[1 + index] if 1 + index < len(pmae) else float('nan')

    def far_share(self, index: int) -> float:
        """The share of ``FAR_BINS[index]``'s ground truth the method answers."""
        own, dense = self.own.result().bin_counts, self.dense.result().bin_counts
        return own[1 + index] / max(dense[1 + index], 1) if 1 + index < len(own) else float('nan')

    def far_density(self) -> float:
        return self.far_own.result().density if self.far_own is not None else float('nan')


def score_frames(frames: list[Frame], methods: dict[str, Predictor],
                 *, reference: str, gt_range: tuple[float, float] = RANGE) -> tuple[dict[str, Scores], dict[str, float]]:
    """Every method's errors on ``frames`` (each method called as ``predict(left, right, camera,
    frame_index)``), with the ``reference``'s error on the pixels where each method and the
    reference both answer (overall and per bin beyond 40 m)."""
    scores = {name: Scores(gt_range) for name in methods}
    seconds = dict.fromkeys(methods, 0.0)
    for index, (left, right, gt, camera) in enumerate(frames):
        outputs: dict[str, np.ndarray] = {}
        uncertainties: dict[str, np.ndarray | None] = {}
        for name, predict in methods.items():
            started = time.perf_counter()
            output = predict(left, right, camera, index)
            # A network returns (depth, scale uncertainty); SGBM depth alone.
            outputs[name], uncertainties[name] = output if isinstance(output, tuple) else (output, None)
            seconds[name] += time.perf_counter() - started
        for name, depth in outputs.items():
            scores[name].add_frame(depth, gt, uncertainty=uncertainties[name], reference=outputs[reference])
    return scores, seconds


def write_report(reports: list[str], out: Path | None) -> None:
    """Print the tables, and write them to ``out`` (Markdown) when given."""
    text = '\n\n'.join(reports)
    print(text)
    if out is not None:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(text + '\n')


def table(title: str, scores: dict[str, Scores], seconds: dict[str, float], count: int, *, far: bool) -> str:
    head = '| method | dense | own valid (density) | both answer |'
    rule = '|---|---|---|---|'
    if far:
        head += ' >= 40 m dense | >= 40 m own valid (density) | sky < 40 m |'
        rule += '---|---|---|'
    lines = [f'{title}', '', head + ' error > 2 SU | ms/frame |', rule + '---|---|']
    for name, s in scores.items():
        own = s.own.result()
        row = f'| {name} | {s.dense.result().mae:.3f} | {own.mae:.3f} ({own.density:.2f}) | {s.both.result().mae:.3f} |'
        if far:
            row += (f' {s.far_mae(s.dense):.2f} | {s.far_mae(s.own):.2f} ({s.far_density():.2f}) |'
                    f' {s.share("sky_near"):.0%} |')
        row += f' {s.share("beyond_2su"):.0%} |' if 'beyond_2su' in s.counts else ' |'
        lines.append(row + f' {1000 * seconds[name] / count:.0f} |')
    return '\n'.join(lines)


def far_bins_table(scores: dict[str, Scores]) -> str:
    """PMAE per 10 m bin beyond 40 m, dense and on each method's own pixels (with their share)."""
    head = '| method | ' + ' | '.join(f'[{low:g}, {high:g}) dense / own (density)' for low, high in FAR_BINS) + ' |'
    lines = [head, '|---|' + '---|' * len(FAR_BINS)]
    for name, s in scores.items():
        cells = [f'{s.far_bin(s.dense, index):.2f} / {s.far_bin(s.own, index):.2f} ({s.far_share(index):.2f})'
                 for index in range(len(FAR_BINS))]
        lines.append(f'| {name} | ' + ' | '.join(cells) + ' |')
    return '\n'.join(lines)


def methods_for(checkpoints: list[Path], *, min_depth: float, max_depth: float, threads: int | None,
                min_texture: float = 0.0, texture_margin: int = 3, texture_noise_ratio: float = 0.0,
                max_photometric_error: float = 0.0, subpixel_radius: int = 0) -> dict[str, Predictor]:
    """SGBM, then per checkpoint: as published; with the safety tests (if any); and with those plus
    the sub-pixel refinement (if ``subpixel_radius``)."""
    methods: dict[str, Predictor] = {}

    def sgbm(left: np.ndarray, right: np.ndarray, camera: StereoCamera, index: int) -> np.ndarray:
        return sgbm_depth(left, right, camera, min_depth=min_depth, max_depth=max_depth)
    methods['SGBM'] = sgbm
    safety = dict(min_texture=min_texture or None, texture_margin=texture_margin,
                  texture_noise_ratio=texture_noise_ratio, max_photometric_error=max_photometric_error or None)
    noise = f', {texture_noise_ratio:g} sigma' if texture_noise_ratio else ''
    tests = ([f'texture {min_texture:g}{noise} (margin {texture_margin})'] if min_texture else []) + \
        ([f'photometric {max_photometric_error:g}'] if max_photometric_error else [])
    variants: list[tuple[str, dict[str, Any]]] = [('', {})]
    if tests:
        variants.append((' + ' + ' + '.join(tests), safety))
    if subpixel_radius:
        variants.append((' + ' + ' + '.join([*tests, f'subpixel {subpixel_radius} px']),
                         {**safety, 'subpixel_radius': subpixel_radius}))
    for path in checkpoints:
        label = path.stem if path.parent.name == 'weights' else f'{path.parent.name}/{path.stem}'
        for suffix, options in variants:
            estimator = DepthEstimator.from_checkpoint(path, num_threads=threads, min_depth=min_depth,
                                                       post=PostProcessing.bare(), depth_mode='accurate',
                                                       max_depth=max_depth, **options)

            def predict(left: np.ndarray, right: np.ndarray, camera: StereoCamera, index: int,
                        estimator: DepthEstimator = estimator) -> tuple[np.ndarray, np.ndarray]:
                result = estimator.predict(left, right, camera)
                return result.depth, result.scale_uncertainty
            methods[label + suffix] = predict
    return methods


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--checkpoint', type=Path, nargs='+', default=[Path('ddl_core/weights/ddlnet_fast.pt')])
    parser.add_argument('--road', type=int, default=3, help='number of outside road scenes (0: none)')
    parser.add_argument('--photos', type=Path, default=DEFAULT_PHOTOS, help='photos for the road scenes')
    parser.add_argument('--road-seed', type=int, default=7_000_000,
                        help='first road scene seed (7000000: the reported set; 7100000: the selection set)')
    parser.add_argument('--no-motorcycle', action='store_true')
    parser.add_argument('--motorcycle-range', type=float, nargs=2, default=(1.5, 6.0),
                        help='network depth range for the motorcycle pair (its GT spans 2.1-5.0 m)')
    parser.add_argument('--road-max-depth', type=float, default=80.0,
                        help="the network's far plane on the road scenes (scored over 1-80 m regardless)")
    parser.add_argument('--synthetic', type=int, default=0, help='also N held-out rendered pairs (our renderer)')
    parser.add_argument('--threads', type=int, default=None)
    parser.add_argument('--min-texture', type=float, default=0.0,
                        help='also score each checkpoint with this texture test (grey levels)')
    parser.add_argument('--texture-margin', type=int, default=3, help='pixels grown around textureless regions')
    parser.add_argument('--texture-noise-ratio', type=float, default=0.0, help='threshold at least this x noise sigma')
    parser.add_argument('--max-photometric-error', type=float, default=0.0,
                        help='and with this photometric consistency test (grey levels)')
    parser.add_argument('--subpixel-radius', type=int, default=0,
                        help='and with those tests plus the sub-pixel refinement within this many px')
    parser.add_argument('--out', type=Path, default=None, help='also write the tables to this Markdown file')
    args = parser.parse_args()
    safety = dict(min_texture=args.min_texture, texture_margin=args.texture_margin,
                  texture_noise_ratio=args.texture_noise_ratio,
                  max_photometric_error=args.max_photometric_error, subpixel_radius=args.subpixel_radius)
    reports = []
    if not args.no_motorcycle:
        low, high = args.motorcycle_range
        frames = motorcycle_frames()
        scores, seconds = score_frames(frames, methods_for(args.checkpoint, min_depth=low, max_depth=high,
                                                           threads=args.threads, **safety),
                                       reference='SGBM')
        reports.append(table(f'Middlebury 2014 Motorcycle (scikit-image, 1/4 size), network range '
                             f'{low:g}-{high:g} m; MAE in metres; "dense" = after the background fill '
                             f'(SGBM dense = SGBM + fill)', scores, seconds, len(frames), far=False))
    if args.road:
        frames = outside_road_frames(args.road, photos=args.photos, first_seed=args.road_seed)
        scores, seconds = score_frames(frames, methods_for(args.checkpoint, min_depth=1.0,
                                                           max_depth=args.road_max_depth, threads=args.threads,
                                                           **safety),
                                       reference='SGBM')
        reports.append(table(f'{args.road} outside road scenes (bench/outside_scenes.py, seeds {args.road_seed}+, '
                             f'photos from {args.photos}), network range 1-{args.road_max_depth:g} m; MAE in metres',
                             scores, seconds,
                             len(frames), far=True))
        reports.append('The same road scenes per depth bin beyond 40 m (metres):\n\n' + far_bins_table(scores))
    if args.synthetic:
        from ddl_core.data.synthetic import render_random_pair
        rendered = [render_random_pair(seed) for seed in range(2_000_000, 2_000_000 + args.synthetic)]
        frames = [(s.left, s.right, s.depth, s.camera) for s in rendered]
        scores, seconds = score_frames(frames, methods_for(args.checkpoint, min_depth=1.0, max_depth=80.0,
                                                           threads=args.threads, **safety),
                                       reference='SGBM')
        reports.append(table(f'{args.synthetic} held-out pairs of our own renderer (seeds 2000000+), range 1-80 m; '
                             'MAE in metres', scores, seconds, len(frames), far=True))
    write_report(reports, args.out)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
