"""The main job, end to end on the live (loopback) graph:

render a synthetic sequence bag (reused when present) -> start stereo_depth_node with the shipped
checkpoint and config/stereo_depth.yaml -> replay the bag into it while recording its outputs ->
evaluate the recorded depth against the bag's ground truth -> print the PMAE table and the paths.

    python -m ddl_ros.demo --out out/demo
"""
from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

from ddl_core.checkpoint import DEFAULT_CHECKPOINT
from ddl_core.cli import run_command
from ddl_core.depth_modes import DEFAULT_DEPTH_MODE, DEPTH_MODES
from ddl_core.errors import DDLError
from ddl_ros.errors import DDLRosError
from ddl_ros.launching import loopback_environment

__all__ = ['main']


def _configured_depth_mode() -> str:
    """The depth mode of the node's shipped parameter file (the one run_pipeline starts it with)."""
    import yaml

    from ddl_ros.launching import config_file
    parameters = yaml.safe_load(config_file().read_text())['/**']['ros__parameters']
    return str(parameters.get('depth_mode', DEFAULT_DEPTH_MODE))

def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='ddl-demo-bag', description=__doc__.splitlines()[0])
    parser.add_argument('--out', type=Path, default=Path('out/demo'))
    parser.add_argument('--frames', type=int, default=12)
    parser.add_argument('--width', type=int, default=881)
    parser.add_argument('--height', type=int, default=400)
    parser.add_argument('--rate', type=float, default=0.05,
                        help='replay speed factor (the bag is 10 Hz; 0.05 = one frame every 2 s, which the '
                             'fast preset keeps up with on 2 cores)')
    parser.add_argument('--checkpoint', type=Path, default=DEFAULT_CHECKPOINT)
    parser.add_argument('--bag', type=Path, default=None,
                        help='an existing bag with /depth_gt (e.g. from ddl-bag convert-drivingstereo) '
                             'instead of the synthetic one')
    args = parser.parse_args(argv)
    for key, value in loopback_environment(int(os.environ.get('ROS_DOMAIN_ID', '87'))).items():
        os.environ.setdefault(key, value)
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'

    def body() -> None:
        from ddl_ros.bag_eval import evaluate_bags
        from ddl_ros.bagtools import write_synthetic_bag
        from ddl_ros.launching import run_pipeline
        if not args.checkpoint.is_file():
            raise DDLError(f'checkpoint {args.checkpoint} not found')
        bag = args.bag or args.out / f'synthetic_{args.frames}f_{args.width}x{args.height}'
        if args.bag is not None and not (bag / 'metadata.yaml').is_file():
            raise DDLError(f'{bag} is not a rosbag2 folder')
        if not (bag / 'metadata.yaml').is_file():
            if bag.exists():
                raise DDLError(f'{bag} exists but is not a bag; remove it')
            written = write_synthetic_bag(bag, frames=args.frames, width=args.width, height=args.height,
                                          show_progress=True)
            print(f'wrote {written} synthetic frames ({args.width}x{args.height}) to {bag}')
        else:
            print(f'reusing {bag}')
        stamp = time.strftime('%Y%m%d-%H%M%S')
        recorded = args.out / f'recorded_{stamp}'
        print(f'running stereo_depth_node on {bag} (replay x{args.rate:g}) ...', flush=True)
        run_pipeline(bag, recorded, checkpoint=args.checkpoint, rate=args.rate, node_log=args.out / 'node.log')
        # The node ran config/stereo_depth.yaml's depth mode; the others run here on the same frames.
        node_mode = _configured_depth_mode()
        others = [mode for mode in DEPTH_MODES if mode != node_mode]
        print(f'scoring the recorded depth (depth_mode {node_mode}), SGBM and the modes {", ".join(others)} '
              'on the same frames ...', flush=True)
        result = evaluate_bags(recorded, bag, args.out / 'eval', depth_modes=others, checkpoint=args.checkpoint)
        reasons = ', '.join(f'{k} {v}' for k, v in sorted(result.node_dropped.items()) if v)
        print(f'frames: {result.frames} replayed, {result.received} got a depth image, {result.missing} '
              f'dropped' + (f' (node: {reasons})' if reasons else ''))
        print(result.table)
        if result.ms_per_frame:
            print(result.speed_line())
        print(f'recorded outputs: {recorded}; node log: {args.out / "node.log"}')
        for path in result.paths:
            print(f'wrote {path}')
    return run_command('ddl-demo-bag', body, expected=(DDLRosError,))


if __name__ == '__main__':
    raise SystemExit(main())
