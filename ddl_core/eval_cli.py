"""ddl-eval: the paper's PMAE table for a checkpoint on a dataset, with OpenCV SGBM on the same frames.

    ddl-eval --checkpoint ddl_core/weights/ddlnet_fast.pt --kind synthetic --seeds 2000000:20 --out out/eval

Writes metrics.md (Markdown table), metrics.csv, pmae.png (bar chart), frames.csv (per-frame timings
and MAE) and sheet_NNN.png (left image, ground truth, each method's depth and error) under --out.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from ddl_core.baselines import sgbm_depth
from ddl_core.cli import run_command
from ddl_core.data.datasets import StereoFrames
from ddl_core.data.sources import SOURCE_FIELDS, missing_fields, open_frames
from ddl_core.depth_modes import DEFAULT_DEPTH_MODE, DEPTH_MODES
from ddl_core.geometry import StereoCamera
from ddl_core.inference import DepthEstimator
from ddl_core.metrics import format_pmae_table
from ddl_core.reports import Predictor, evaluate_methods, frame_sheet, write_report

__all__ = ['main']


def _depth_of(estimator: DepthEstimator) -> Predictor:
    def predict(left: np.ndarray, right: np.ndarray, camera: StereoCamera) -> np.ndarray:
        return estimator.predict(left, right, camera).depth
    return predict


def _frames(args: argparse.Namespace) -> StereoFrames:
    if args.kind == 'synthetic':
        from ddl_core.data.cache import cache_path, render_cache
        from ddl_core.data.datasets import CachedFrames
        from ddl_core.data.synthetic import DRIVINGSTEREO_HALF
        first, _, count = args.seeds.partition(':')
        seeds = range(int(first), int(first) + int(count or 1))
        render_cache(args.cache_dir, seeds, camera=DRIVINGSTEREO_HALF, workers=2)
        return CachedFrames([cache_path(args.cache_dir, s) for s in seeds])
    return open_frames(args.kind, **{name: getattr(args, name) for name in SOURCE_FIELDS[args.kind]})


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog='ddl-eval', description='PMAE table of a checkpoint (and SGBM).')
    parser.add_argument('--checkpoint', type=Path, nargs='+', required=True,
                        help='one or more checkpoints: one row each (e.g. the ablation rows)')
    parser.add_argument('--kind', choices=('synthetic', *SOURCE_FIELDS), default='synthetic')
    parser.add_argument('--seeds', default='2000000:20', help='synthetic: FIRST:COUNT (held out from training)')
    parser.add_argument('--cache-dir', type=Path, default=Path('out/cache/eval_synthetic'))
    for name in sorted({name for fields in SOURCE_FIELDS.values() for name in fields}):
        parser.add_argument(f'--{name.replace("_", "-")}', type=Path)
    parser.add_argument('--limit', type=int, default=None, help='first N frames only')
    parser.add_argument('--sheets', type=int, default=3, help='figure sheets for the first N frames (0: none)')
    parser.add_argument('--no-sgbm', action='store_true', help='skip the OpenCV SGBM reference row')
    parser.add_argument('--threads', type=int, default=None)
    parser.add_argument('--depth-mode', choices=tuple(DEPTH_MODES), default=DEFAULT_DEPTH_MODE,
                        help="the estimator's depth mode (default: the node's); accurate: the network at full size")
    parser.add_argument('--out', type=Path, default=Path('out/eval'))
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    if args.kind != 'synthetic':
        missing = missing_fields(args.kind, vars(args))
        if missing:
            flags = ' '.join(f'--{name.replace("_", "-")}' for name in missing)
            parser.error(f'--kind {args.kind} needs {flags}')     # one line, exit 2

    def body() -> None:
        estimators = [DepthEstimator.from_checkpoint(path, num_threads=args.threads, depth_mode=args.depth_mode)
                      for path in args.checkpoint]
        estimator = estimators[0]
        frames = _frames(args)
        methods: dict[str, Predictor] = {}
        for path, each in zip(args.checkpoint, estimators, strict=True):
            methods[f'{path.parent.name}/{path.name}'] = _depth_of(each)
        if not args.no_sgbm:
            def sgbm(left: np.ndarray, right: np.ndarray, camera: StereoCamera) -> np.ndarray:
                return sgbm_depth(left, right, camera, min_depth=estimator.min_depth, max_depth=estimator.max_depth)
            methods["OpenCV SGBM (the range's window)"] = sgbm
        sheets: list[Path] = []

        def sheet(index: int, left: np.ndarray, truth: np.ndarray, predictions: dict[str, np.ndarray]) -> None:
            if index < args.sheets:
                args.out.mkdir(parents=True, exist_ok=True)
                sheets.append(args.out / f'sheet_{index:03d}.png')
                frame_sheet(left, truth, predictions, min_depth=estimator.min_depth, max_depth=estimator.max_depth,
                            title=f'{args.kind} frame {index}').savefig(sheets[-1])
        evaluation = evaluate_methods(methods, frames, limit=args.limit, on_frame=sheet)
        count = len(frames) if args.limit is None else min(args.limit, len(frames))
        title = f'{args.kind}: {count} frames; errors in metres (PMAE bins from the paper).'
        paths = write_report(args.out, evaluation, title=title) + sheets
        print(title)
        print(format_pmae_table(evaluation.metrics))
        for name in methods:
            times = [float(str(row['ms'])) for row in evaluation.frame_rows if row['method'] == name]
            print(f'{name}: median {np.median(times):.0f} ms/frame')
        for path in paths:
            print(f'wrote {path}')
    return run_command('ddl-eval', body)


if __name__ == '__main__':
    raise SystemExit(main())
