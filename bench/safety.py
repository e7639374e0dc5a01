"""Trading density for safety: phantom sky depth, density and error under the "no estimate" tests.

The network runs once per frame; each row then applies one combination of the tests to its output:

* ``texture``/``margin``: ``min_texture`` (grey levels, ``ddl_core.texture``): no depth without
  horizontal detail, nor within ``texture_margin`` pixels of such regions;
* ``SU/Z``: no depth where the scale uncertainty exceeds this fraction of the depth;
* ``photo``: ``max_photometric_error`` (grey levels, ``ddl_core.consistency``): no depth where the
  right image warped by the depth does not match the left.

Columns: ``sky < 40 m``, the share of sky pixels published nearer than half the 1-80 m range
(phantom obstacles); ``density``, the share of ground-truth pixels with depth; ``own MAE`` (m) over
them; ``dense MAE`` after the KITTI background fill; ``err > 2 SU``, calibration of what is left;
and on the Motorcycle pair its density and own MAE (no sky there: what the tests cost on a real pair).

    python -m bench.safety --checkpoint ddl_core/weights/ddlnet_fast.pt --road 6 --road-seed 7100000

The selection set is seeds 7100000+; the reported one 7000000+ (as bench/accuracy.py).
"""
from __future__ import annotations

import argparse
import itertools
from pathlib import Path

import numpy as np

from bench.accuracy import Scores, motorcycle_frames
from bench.outside_scenes import DEFAULT_PHOTOS, outside_road_frames
from ddl_core.consistency import photometric_error
from ddl_core.inference import DepthEstimator
from ddl_core.postprocess import PostProcessing
from ddl_core.texture import textureless_mask


def network_maps(estimator: DepthEstimator, frames: list) -> list[dict[str, np.ndarray]]:
    maps = []
    for left, right, gt, camera in frames:
        result = estimator.predict(left, right, camera)
        maps.append({'gt': gt, 'left': left, 'depth': result.depth, 'su': result.scale_uncertainty,
                     'photo': photometric_error(left, right, result.depth, camera)})
    return maps


def score(maps: list[dict[str, np.ndarray]], *, texture: float, margin: int, relative_su: float,
          photo: float, noise_ratio: float = 0.0) -> dict[str, float]:
    """One combination of the tests on every frame's network output, scored by bench.accuracy."""
    scores = Scores()
    for m in maps:
        depth = m['depth']
        keep = np.isfinite(depth)
        if texture:
            keep &= ~textureless_mask(m['left'], min_texture=texture, margin=margin, noise_ratio=noise_ratio)
        if relative_su:
            with np.errstate(invalid='ignore'):
                keep &= m['su'] <= relative_su * depth
        if photo:
            keep &= m['photo'] <= photo
        scores.add_frame(np.where(keep, depth, np.nan), m['gt'], uncertainty=m['su'])
    own = scores.own.result()
    return {'sky_near': scores.share('sky_near'), 'density': own.density, 'own': own.mae,
            'dense': scores.dense.result().mae, 'beyond': scores.share('beyond_2su')}


def reliability(maps: list[dict[str, np.ndarray]], *, bins: int = 10) -> list[tuple[float, float, float, float]]:
    """Per SU decile of the published pixels with ground truth: (SU from, SU to, mean SU, mean |error|)."""
    su, error = [], []
    for m in maps:
        valid = np.isfinite(m['depth']) & np.isfinite(m['gt']) & np.isfinite(m['su'])
        su.append(m['su'][valid])
        error.append(np.abs(m['depth'] - m['gt'])[valid])
    su_all, error_all = np.concatenate(su), np.concatenate(error)
    edges = np.quantile(su_all, np.linspace(0, 1, bins + 1))
    rows = []
    for low, high in zip(edges[:-1], edges[1:], strict=True):
        members = (su_all >= low) & (su_all <= high)
        rows.append((float(low), float(high), float(su_all[members].mean()), float(error_all[members].mean())))
    return rows


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--checkpoint', type=Path, default=Path('ddl_core/weights/ddlnet_fast.pt'))
    parser.add_argument('--road', type=int, default=6)
    parser.add_argument('--road-seed', type=int, default=7_100_000)
    parser.add_argument('--photos', type=Path, default=DEFAULT_PHOTOS)
    parser.add_argument('--no-motorcycle', action='store_true', help='road scenes only (no scikit-image needed)')
    parser.add_argument('--noise', type=float, default=1.5, help='sensor noise of the road scenes (grey levels)')
    parser.add_argument('--texture', type=float, nargs='+', default=[0.0, 0.15, 0.2, 0.3])
    parser.add_argument('--margin', type=int, nargs='+', default=[0, 3])
    parser.add_argument('--noise-ratio', type=float, nargs='+', default=[0.0])
    parser.add_argument('--relative-su', type=float, nargs='+', default=[0.0, 0.3])
    parser.add_argument('--photo', type=float, nargs='+', default=[0.0, 20.0, 10.0])
    parser.add_argument('--threads', type=int, default=None)
    args = parser.parse_args()
    road = network_maps(DepthEstimator.from_checkpoint(args.checkpoint, num_threads=args.threads, min_depth=1.0,
                                                       post=PostProcessing.bare(), depth_mode='accurate',
                                                       max_depth=80.0),
                        outside_road_frames(args.road, photos=args.photos, first_seed=args.road_seed,
                                            noise=args.noise))
    moto = [] if args.no_motorcycle else network_maps(
        DepthEstimator.from_checkpoint(args.checkpoint, num_threads=args.threads, min_depth=1.5, depth_mode='accurate',
                                       post=PostProcessing.bare(), max_depth=6.0), motorcycle_frames())
    print(f'{args.checkpoint}: {args.road} road scenes (seeds {args.road_seed}+, noise {args.noise:g} grey levels), '
          'range 1-80 m; Motorcycle 1.5-6 m\n')
    print('| texture | noise ratio | margin | SU/Z | photo | sky < 40 m | density | own MAE | dense MAE | err > 2 SU | '
          'Motorcycle density | Motorcycle own MAE |')
    print('|---|---|---|---|---|---|---|---|---|---|---|---|')
    for texture, noise_ratio, margin, relative_su, photo in itertools.product(
            args.texture, args.noise_ratio, args.margin, args.relative_su, args.photo):
        if (margin or noise_ratio) and not texture:
            continue
        tests = dict(texture=texture, margin=margin, relative_su=relative_su, photo=photo, noise_ratio=noise_ratio)
        r = score(road, **tests)
        # The Motorcycle pair's ground truth has no sky: its NaNs are unknown, not sky.
        m = score(moto, **tests) if moto else {'density': float('nan'), 'own': float('nan')}
        print(f'| {texture:g} | {noise_ratio:g} | {margin} | {relative_su:g} | {photo:g} | {r["sky_near"]:.1%} | '
              f'{r["density"]:.3f} | '
              f'{r["own"]:.2f} | {r["dense"]:.2f} | {r["beyond"]:.1%} | {m["density"]:.3f} | {m["own"]:.3f} |')
    for name, maps in (('road', road), ('Motorcycle', moto)):
        if not maps:
            continue
        print(f'\nReliability on {name} (no tests): mean |error| per SU decile; calibrated means error ~ SU')
        print('| SU decile (m) | mean SU | mean abs error |')
        print('|---|---|---|')
        for low, high, mean_su, mean_error in reliability(maps):
            print(f'| {low:.2f}-{high:.2f} | {mean_su:.2f} | {mean_error:.2f} |')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
