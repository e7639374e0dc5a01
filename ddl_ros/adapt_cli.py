"""ddl-adapt: fine-tune a checkpoint on a user's own unlabeled stereo (a bag or a folder of pairs).

    ddl-adapt --bag my_bag --out out/adapted.pt --minutes 10 --min-depth 0.5 --max-depth 20
    ddl-adapt --left-dir L --right-dir R --camera-file cam.yaml --out out/adapted.pt --steps 300

Losses (weights in --config YAML, keys of ddl_core.adaptation.AdaptConfig, or flags): SGBM proxy
labels on confident pixels (default), photometric reconstruction, edge-aware smoothness. Every k-th
pair is held out and scored before and after (with one pair, one tile in eight of it); the adapted
weights are kept only if they lower the error against the held-out proxy labels, else the starting
weights are written. The output checkpoint loads in the node
(``checkpoint:``) and records where it came from.
"""
from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import torch
import yaml
from tqdm import tqdm

from ddl_core.adaptation import AdaptConfig
from ddl_core.adaptation.offline import adapt_on_frames
from ddl_core.checkpoint import DEFAULT_CHECKPOINT, load_checkpoint, save_checkpoint
from ddl_core.cli import run_command
from ddl_core.data.datasets import StereoFrames
from ddl_core.data.sources import open_frames
from ddl_core.errors import DDLError
from ddl_core.search_window import search_window
from ddl_ros.errors import DDLRosError

__all__ = ['main']


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog='ddl-adapt', description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--checkpoint', type=Path, default=DEFAULT_CHECKPOINT, help='checkpoint to start from')
    parser.add_argument('--out', type=Path, required=True, help='adapted checkpoint to write')
    source = parser.add_argument_group('source (a bag, or folders of pairs with a camera YAML)')
    source.add_argument('--bag', type=Path, help='rosbag2 with the node\'s input topics')
    source.add_argument('--left-dir', type=Path)
    source.add_argument('--right-dir', type=Path)
    source.add_argument('--camera-file', type=Path, help='fx, fy, cx_left, cx_right, cy, baseline, width, height')
    source.add_argument('--depth-dir', type=Path, help='optional ground truth, only for the report')
    source.add_argument('--every', type=int, default=1, help='use every n-th pair of the bag')
    source.add_argument('--limit', type=int, default=None, help='at most this many pairs')
    parser.add_argument('--config', type=Path, help='YAML of AdaptConfig keys (loss weights, lr, crop, range)')
    parser.add_argument('--minutes', type=float, default=0.0, help='wall-time budget')
    parser.add_argument('--steps', type=int, default=0, help='step budget')
    parser.add_argument('--held-out', type=int, default=2, help='pairs held out for the report')
    parser.add_argument('--min-depth', type=float)
    parser.add_argument('--max-depth', type=float)
    parser.add_argument('--crop', type=int, nargs=2, metavar=('HEIGHT', 'WIDTH'))
    parser.add_argument('--threads', type=int, default=None)
    parser.add_argument('--seed', type=int, default=0)
    return parser


def _frames(args: argparse.Namespace) -> StereoFrames:
    if args.bag is not None:
        from ddl_ros.bag_frames import BagFrames
        return BagFrames(args.bag, every=args.every, limit=args.limit)
    if not (args.left_dir and args.right_dir and args.camera_file):
        raise DDLError('give --bag, or --left-dir, --right-dir and --camera-file')
    return open_frames('folder', ground_truth=False, left_dir=args.left_dir, right_dir=args.right_dir,
                       camera_file=args.camera_file, depth_dir=args.depth_dir)


def _config(args: argparse.Namespace) -> AdaptConfig:
    values: dict[str, Any] = {}
    if args.config is not None:
        try:
            values = yaml.safe_load(args.config.read_text()) or {}
        except (OSError, yaml.YAMLError) as error:
            raise DDLError(f'cannot read {args.config}: {error}') from error
    for key, flag in (('min_depth', args.min_depth), ('max_depth', args.max_depth), ('crop', args.crop)):
        if flag is not None:
            values[key] = flag
    return AdaptConfig.from_dict(values)


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)

    def body() -> None:
        if args.minutes <= 0 and args.steps <= 0:
            raise DDLError('give --minutes and/or --steps')
        if args.threads:
            torch.set_num_threads(args.threads)
        config = _config(args)
        frames = _frames(args)
        model, metadata = load_checkpoint(args.checkpoint)
        unseen = search_window(frames.read(0)[3], min_depth=config.min_depth, max_depth=config.max_depth).unseen
        if unseen:
            print(f'note: {unseen}')
        label = f'adapting ({args.minutes:g} min budget)' if args.minutes > 0 else 'adapting'
        with tqdm(total=args.steps or None, desc=label, unit='step') as bar:
            def show(step: int, loss: float) -> None:
                bar.update(step - bar.n)
                bar.set_postfix(loss=f'{loss:.4f}')
            report = adapt_on_frames(model, frames, config, minutes=args.minutes, steps=args.steps,
                                     held_out=args.held_out, seed=args.seed, on_step=show)
        source = str(args.bag) if args.bag is not None else f'{args.left_dir} + {args.right_dir}'
        provenance = {'adapted_from': str(args.checkpoint), 'base_metadata': metadata, 'source': source,
                      'pairs': len(frames), 'steps': report.steps, 'seconds': round(report.seconds, 1),
                      'rollbacks': report.rollbacks, 'adaptation': config.to_dict(),
                      'held_out': report.held_out, 'held_out_proxy_error': [report.held_out_before, report.held_out_after],
                      'adapted_weights_kept': report.kept}
        save_checkpoint(args.out, model, metadata=provenance)
        print(f'{report.steps} steps in {report.seconds / 60:.1f} min on {len(frames)} pairs '
              f'({report.rollbacks} rolled back)')
        print(report.table())
        print(report.verdict())
        print(f'wrote {args.out}' + ('' if report.kept else ' (the starting weights)'))
    return run_command('ddl-adapt', body, expected=(DDLRosError,))


if __name__ == '__main__':
    raise SystemExit(main())
