"""Where the default's error on SGBM's pixels comes from, per scene and 10 m bin beyond 40 m.

For each bin of a road set (``bench.heldout``'s sets), SGBM's pixels are split by what the default
publishes there: a kept hint (``hinted``), SGBM's answer put back by the classical check
(``replaced``), the network's depth that SGBM's raw answer confirmed (``confirmed``), the network's
own depth where the hints' SGBM gave no answer (``network``), or nothing (``hole``, which costs its
true depth). Each part's error is given as a share of SGBM's error in the bin, beside SGBM's own
share on the same pixels: a part whose first number exceeds its second is where the bin is lost.

    python -m bench.far_bins road-7200000 --scenes 1 5 6 7      # selection sets only, when choosing
"""
from __future__ import annotations

import argparse

import numpy as np

from bench.heldout import FAR_BINS, load_set
from bench.outside_scenes import DEFAULT_PHOTOS
from ddl_core.baselines import sgbm_depth
from ddl_core.checkpoint import DEFAULT_CHECKPOINT
from ddl_core.inference import DepthEstimator


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('set', help='a road set of bench.heldout, e.g. road-7100000')
    parser.add_argument('--scenes', type=int, nargs='+', default=None, help='scene indices (default: all)')
    parser.add_argument('--photos', default=DEFAULT_PHOTOS)
    parser.add_argument('--threads', type=int, default=2)
    args = parser.parse_args()
    scene_set = load_set(args.set, aloe=None, photos=args.photos)
    low, high = scene_set.depth_range
    estimator = DepthEstimator.from_checkpoint(DEFAULT_CHECKPOINT, num_threads=args.threads, depth_mode='accurate',
                                               min_depth=low, max_depth=high)
    print('| scene | bin | default / SGBM | ' + ' | '.join(
        f'{part} (px, default, SGBM)' for part in ('hinted', 'replaced', 'confirmed', 'network', 'hole')) + ' |')
    print('|---|---|---|' + '---|' * 5)
    for index in args.scenes if args.scenes is not None else range(len(scene_set.frames)):
        left, right, truth, camera = scene_set.frames[index]
        sgbm = sgbm_depth(left, right, camera, min_depth=low, max_depth=high)
        result = estimator.predict(left, right, camera)
        hints = estimator.make_hints(left, right, camera)
        depth = result.depth
        hinted = result.hinted if result.hinted is not None else np.zeros(depth.shape, bool)
        replaced = result.classical if result.classical is not None else np.zeros(depth.shape, bool)
        classical = hints.classical if hints.classical is not None else np.full(depth.shape, np.nan)
        published = np.isfinite(depth)
        confirmed = published & np.isfinite(classical) & ~hinted & ~replaced
        parts = {'hinted': hinted, 'replaced': replaced, 'confirmed': confirmed,
                 'network': published & ~hinted & ~replaced & ~confirmed, 'hole': ~published}
        with np.errstate(invalid='ignore'):
            sgbm_error = np.abs(sgbm - truth)
            # A hole costs its true depth (a miss), as in bench.heldout.
            default_error = np.where(published, np.abs(depth - truth), truth)
        for near, far in FAR_BINS:
            with np.errstate(invalid='ignore'):
                scope = np.isfinite(truth) & (truth >= near) & (truth < far) & np.isfinite(sgbm)
            total = float(sgbm_error[scope].sum())
            if not total:
                continue
            cells = []
            for mask in parts.values():
                part = scope & mask
                cells.append(f'{int(part.sum())}, {default_error[part].sum() / total:.2f}, '
                             f'{sgbm_error[part].sum() / total:.2f}')
            print(f'| {index} | {near:g}-{far:g} m | {default_error[scope].sum() / total:.2f} | '
                  + ' | '.join(cells) + ' |')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
