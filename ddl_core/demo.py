"""The demo: render a synthetic DrivingStereo-like pair, estimate depth, score it against ground truth.

    python -m ddl_core.demo --out out/demo

Writes sheet.png (left image, ground truth, DDL-Net and SGBM depth and error, colour bars in metres),
pmae.png (PMAE per depth bin, both methods), left.png, depth.png, depth_gt.png, error.png,
sgbm_depth.png and metrics.md under --out and prints the paper's PMAE table for both.
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

from ddl_core.baselines import sgbm_depth
from ddl_core.checkpoint import DEFAULT_CHECKPOINT
from ddl_core.cli import run_command
from ddl_core.data.synthetic import DRIVINGSTEREO_HALF, render_random_pair
from ddl_core.errors import DDLError
from ddl_core.inference import DepthEstimator
from ddl_core.metrics import depth_metrics, format_pmae_table
from ddl_core.reports import frame_sheet, pmae_chart
from ddl_core.search_window import search_window
from ddl_core.visualize import colorize_depth, colorize_error, write_png

__all__ = ['main']



def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog='ddl-demo', description=__doc__.splitlines()[0])
    parser.add_argument('--out', type=Path, default=Path('out/demo'), help='output folder')
    parser.add_argument('--checkpoint', type=Path, default=None,
                        help=f'DDL-Net checkpoint (default: the shipped {DEFAULT_CHECKPOINT.name})')
    parser.add_argument('--seed', type=int, default=1000, help='scene seed (held out from training)')
    parser.add_argument('--threads', type=int, default=None, help='torch CPU threads')
    return parser


def run(args: argparse.Namespace) -> int:
    checkpoint: Path = args.checkpoint or DEFAULT_CHECKPOINT
    if not checkpoint.is_file():
        raise DDLError(f'checkpoint {checkpoint} not found')
    estimator = DepthEstimator.from_checkpoint(checkpoint, num_threads=args.threads)
    model_name = f'DDL-Net ({checkpoint.name})'
    camera = DRIVINGSTEREO_HALF
    sample = render_random_pair(args.seed, camera)
    start = time.perf_counter()
    result = estimator.predict(sample.left, sample.right, camera)
    network_ms = (time.perf_counter() - start) * 1000
    sgbm_window = search_window(camera, min_depth=estimator.min_depth, max_depth=estimator.max_depth)
    start = time.perf_counter()
    sgbm = sgbm_depth(sample.left, sample.right, camera, min_depth=estimator.min_depth, max_depth=estimator.max_depth)
    sgbm_ms = (time.perf_counter() - start) * 1000

    fb = camera.focal_baseline
    sgbm_name = f'OpenCV SGBM ({sgbm_window.num_disparities} disp. from {sgbm_window.min_disparity})'
    rows = {model_name: depth_metrics(result.depth, sample.depth, focal_baseline=fb),
            sgbm_name: depth_metrics(sgbm, sample.depth, focal_baseline=fb)}
    table = format_pmae_table(rows)
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    span = dict(min_depth=estimator.min_depth, max_depth=estimator.max_depth)
    frame_sheet(sample.left, sample.depth, {model_name: result.depth, sgbm_name: sgbm},
                title=f'synthetic pair, seed {args.seed}', **span).savefig(out / 'sheet.png')
    pmae_chart(rows).savefig(out / 'pmae.png')
    written = [out / 'sheet.png', out / 'pmae.png',
        write_png(out / 'left.png', sample.left),
        write_png(out / 'depth.png', colorize_depth(result.depth, **span)),
        write_png(out / 'depth_gt.png', colorize_depth(sample.depth, **span)),
        write_png(out / 'error.png', colorize_error(result.depth, sample.depth)),
        write_png(out / 'sgbm_depth.png', colorize_depth(sgbm, **span)),
    ]
    header = (f'Synthetic DrivingStereo-like pair (seed {args.seed}, {camera.width}x{camera.height}, '
              f'fx {camera.fx:.1f} px, B {camera.baseline} m). Errors in metres.\n'
              f'DDL-Net {network_ms:.0f} ms, SGBM {sgbm_ms:.0f} ms on this machine.\n')
    metrics_path = out / 'metrics.md'
    metrics_path.write_text(header + '\n' + table + '\n')
    print(header)
    print(table)
    print()
    for path in [*written, metrics_path]:
        print(f'wrote {path}')
    return 0


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    return run_command('ddl-demo', lambda: run(args))


if __name__ == '__main__':
    raise SystemExit(main())
