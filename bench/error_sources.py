"""Where a guided checkpoint's dense error comes from, next to the strongest classical configuration.

The node's default publishes SGBM's own (smoothed) value wherever a hint survives its tests, so the
network's own depth is what the user gets only in SGBM's holes. This splits every ground-truth pixel
of the road scenes (``bench/outside_scenes.py``) or of the real Motorcycle pair into four classes and scores, on each, the guided
default after the background fill against SGBM's in-range, smoothed matches + the same fill (the
guided default's hints on their own; "classical"):

* ``hint kept``: SGBM answers and the default publishes its value;
* ``hint replaced``: SGBM answers but the network's own depth is published (the trust head, or an
  unguided checkpoint's agreement test, rejected the hint);
* ``hint removed``: SGBM answers but the default publishes nothing (the texture test; the fill guesses);
* ``network``: SGBM has a hole and the network's own depth is published;
* ``neither``: both leave a hole (the fill guesses for both).

``contribution`` is each class's share of the dense MAE (metres per ground-truth pixel): the
network earns its place where its column is below classical's.

    python -m bench.error_sources --road 8 --road-seed 7100000
    python -m bench.error_sources --set motorcycle
    python -m bench.error_sources --set motorcycle --no-occlusion-fill
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from bench.accuracy import motorcycle_frames
from bench.outside_scenes import DEFAULT_PHOTOS, outside_road_frames
from ddl_core.fill import background_fill
from ddl_core.inference import DepthEstimator

CLASSES = ('hint kept', 'hint replaced', 'hint removed', 'network', 'neither')


def error_sources(estimator: DepthEstimator, frames: list, *, min_depth: float, max_depth: float
                  ) -> dict[str, dict[str, float]]:
    """Per class: share of the ground-truth pixels, and the default's and classical's mean error there
    and contribution to the dense MAE."""
    sums = {name: np.zeros(3) for name in CLASSES}      # pixels, default error, classical error
    total = 0
    for left, right, gt, camera in frames:
        hints = estimator.make_hints(left, right, camera)
        result = estimator.predict(left, right, camera, hints=hints)
        published = result.depth
        with np.errstate(invalid='ignore'):
            has_gt = np.isfinite(gt) & (gt >= min_depth) & (gt < max_depth)
        answered, shown = hints.valid, np.isfinite(published)
        kept = shown & (result.hinted if result.hinted is not None else np.zeros_like(shown))
        default_error = np.abs(np.nan_to_num(background_fill(published)[0]) - np.nan_to_num(gt))
        classical_error = np.abs(np.nan_to_num(background_fill(hints.depth)[0]) - np.nan_to_num(gt))
        masks = {'hint kept': answered & kept, 'hint replaced': answered & shown & ~kept,
                 'hint removed': answered & ~shown, 'network': ~answered & shown, 'neither': ~answered & ~shown}
        for name, mask in masks.items():
            mask = mask & has_gt
            sums[name] += (mask.sum(), default_error[mask].sum(), classical_error[mask].sum())
        total += int(has_gt.sum())
    return {name: {'share': s[0] / max(total, 1), 'default': s[1] / max(s[0], 1), 'classical': s[2] / max(s[0], 1),
                   'default_part': s[1] / max(total, 1), 'classical_part': s[2] / max(total, 1)}
            for name, s in sums.items()}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--checkpoint', type=Path, nargs='+', default=[Path('ddl_core/weights/ddlnet_fast.pt')])
    parser.add_argument('--set', choices=('road', 'motorcycle'), default='road',
                        help='the road scenes (1-80 m) or the real Motorcycle pair (2-6 m; scikit-image)')
    parser.add_argument('--road', type=int, default=8)
    parser.add_argument('--road-seed', type=int, default=7_100_000)
    parser.add_argument('--photos', type=Path, default=DEFAULT_PHOTOS)
    parser.add_argument('--threads', type=int, default=None)
    parser.add_argument('--no-occlusion-fill', action='store_true', help="the default without its occlusion fill")
    args = parser.parse_args()
    if args.set == 'road':
        frames, (low, high) = outside_road_frames(args.road, photos=args.photos, first_seed=args.road_seed), (1.0, 80.0)
        title = f'{args.road} road scenes (seeds {args.road_seed}+)'
    else:
        frames, (low, high), title = motorcycle_frames(), (2.0, 6.0), 'Middlebury 2014 Motorcycle'
    for path in args.checkpoint:
        estimator = DepthEstimator.from_checkpoint(path, num_threads=args.threads, min_depth=low, max_depth=high,
                                                   depth_mode='accurate', guidance='sgbm',
                                                   occlusion_fill=not args.no_occlusion_fill)
        rows = error_sources(estimator, frames, min_depth=low, max_depth=high)
        print(f"{path}: {title}, {low:g}-{high:g} m, the node's defaults; metres\n")
        print('| pixels | share | default | classical | contribution: default | classical |')
        print('|---|---|---|---|---|---|')
        for name, r in rows.items():
            print(f'| {name} | {r["share"]:.3f} | {r["default"]:.3f} | {r["classical"]:.3f} | '
                  f'{r["default_part"]:.4f} | {r["classical_part"]:.4f} |')
        print(f'| all (dense MAE) | 1.000 | | | {sum(r["default_part"] for r in rows.values()):.4f} | '
              f'{sum(r["classical_part"] for r in rows.values()):.4f} |\n')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
