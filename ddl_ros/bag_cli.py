"""ddl-bag: rosbag2 tools for stereo depth.

    ddl-bag convert-drivingstereo ROOT --sequence SEQ --out BAG [--size half|full] [--storage sqlite3|mcap]
                                       [--limit N] [--skip-bad] [--calibration FILE] [--with-disparity]
    ddl-bag synth --frames N --out BAG [--seed S] [--width W --height H] [--speed M/S] [--crossing]
    ddl-bag replay BAG [--rate R] [--loop] [--topics T ...]
    ddl-bag record OUT --topics T ... [--duration S]
    ddl-bag eval --recorded BAG --gt BAG [--out DIR] [--min-depth M --max-depth M]   # beside SGBM
                 [--also NAME=BAG ...] [--bins M]
"""
from __future__ import annotations

import argparse
import signal
import threading
from pathlib import Path
from typing import TypeVar

from ddl_core.cli import run_command
from ddl_ros.errors import DDLRosError

__all__ = ['main']

T = TypeVar('T')


def convert_command(args: argparse.Namespace) -> int:
    from ddl_ros.drivingstereo_bag import convert_drivingstereo
    done = convert_drivingstereo(args.root, sequence=args.sequence, out=args.out, size=args.size, split=args.split,
                                 storage=args.storage, compressed=args.compressed, calibration=args.calibration,
                                 left_dir=args.left_dir, right_dir=args.right_dir, depth_dir=args.depth_dir,
                                 with_disparity=args.with_disparity, limit=args.limit, skip_bad=args.skip_bad,
                                 show_progress=True)
    print(f'wrote {done.written} frames to {args.out} (camera: fx {done.camera.fx:.3f} px, '
          f'B {done.camera.baseline:.4f} m, from {done.calibration})')
    if done.skipped:
        print(f'skipped {len(done.skipped)}:')
        for reason in done.skipped:
            print(f'  {reason}')
    return 0


def synth(args: argparse.Namespace) -> int:
    from ddl_ros.bagtools import write_synthetic_bag
    written = write_synthetic_bag(args.out, frames=args.frames, width=args.width, height=args.height, rate=args.rate,
                                  seed=args.seed, storage=args.storage, compressed=args.compressed, speed=args.speed,
                                  crossing=args.crossing, show_progress=True)
    print(f'wrote {written} synthetic frames ({args.width}x{args.height}, {args.rate:g} Hz, {args.speed:g} m/s'
          + (', a vehicle crossing' if args.crossing else '') + f', odometry on /odom) to {args.out}')
    return 0


def replay_command(args: argparse.Namespace) -> int:
    from ddl_ros.graph import replay
    stop = threading.Event()
    try:
        count = replay(args.bag, rate=args.rate, loop=args.loop, topics=args.topics, stop=stop, clock=args.clock)
    except KeyboardInterrupt:
        stop.set()
        return 0
    print(f'published {count} messages from {args.bag}')
    return 0


def record_command(args: argparse.Namespace) -> int:
    from ddl_ros.graph import Recorder
    # SIGTERM (timeout, systemd, docker stop) ends a recording as Ctrl-C does: the bag is finished.
    stop = threading.Event()
    previous = signal.signal(signal.SIGTERM, lambda *_: stop.set())
    try:
        recorder = Recorder(args.topics, out=args.out, storage=args.storage)
        try:
            recorder.spin(duration=args.duration, stop=stop)
        except KeyboardInterrupt:
            pass
        finally:
            recorder.close()
    finally:
        signal.signal(signal.SIGTERM, previous)
    print(f'recorded {recorder.received} messages to {args.out}')
    silent = recorder.silent_topics()
    if silent:
        print(f'no messages on: {", ".join(silent)}')
    return 0


def eval_command(args: argparse.Namespace) -> int:
    from ddl_ros.bag_eval import evaluate_bags
    also = {}
    for item in args.also:
        name, separator, path = item.partition('=')
        if not separator or not name or not path:
            raise DDLRosError(f'--also takes NAME=BAG, got {item!r}')
        also[name] = Path(path)
    result = evaluate_bags(args.recorded, args.gt, args.out, min_depth=args.min_depth, max_depth=args.max_depth,
                           also=also, bin_width=args.bins)
    print(f'frames: {result.frames} in ground truth, {result.received} with depth, {result.missing} without')
    if result.node_dropped:
        print('node dropped: ' + ', '.join(f'{k} {v}' for k, v in sorted(result.node_dropped.items())))
    print(result.table)
    if result.bin_table:
        print(f'\ndense MAE (m) per ground-truth bin, holes row-filled alike:\n{result.bin_table}')
    if result.ms_per_frame:
        print(result.speed_line())
    for path in result.paths:
        print(f'wrote {path}')
    return 0


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog='ddl-bag', description='rosbag2 tools for stereo depth.')
    verbs = parser.add_subparsers(dest='verb', required=True)
    convert = verbs.add_parser('convert-drivingstereo', help='DrivingStereo sequence -> rosbag2')
    convert.add_argument('root', type=Path)
    convert.add_argument('--sequence', required=True)
    convert.add_argument('--out', type=Path, required=True)
    convert.add_argument('--size', choices=('half', 'full'), default='half')
    convert.add_argument('--split', choices=('train', 'test'), default='train')
    convert.add_argument('--storage', choices=('sqlite3', 'mcap'), default='sqlite3')
    convert.add_argument('--compressed', choices=('png', 'jpeg'), default=None,
                         help='write the images as CompressedImage on <topic>/compressed')
    convert.add_argument('--limit', type=int, default=None)
    convert.add_argument('--skip-bad', action='store_true', help='skip (and count) bad frames instead of failing')
    convert.add_argument('--calibration', type=Path, default=None)
    convert.add_argument('--with-disparity', action='store_true',
                         help='also write /disparity_gt (32FC1 px) from <split>-disparity-map')
    for name in ('left-dir', 'right-dir', 'depth-dir'):
        convert.add_argument(f'--{name}', type=Path, default=None, help='explicit folder (other unpacking)')
    convert.set_defaults(run=convert_command)
    synthetic = verbs.add_parser('synth', help='rendered moving-camera sequence -> rosbag2')
    synthetic.add_argument('--frames', type=int, required=True)
    synthetic.add_argument('--out', type=Path, required=True)
    synthetic.add_argument('--seed', type=int, default=2024)
    synthetic.add_argument('--width', type=int, default=881)
    synthetic.add_argument('--height', type=int, default=400)
    synthetic.add_argument('--rate', type=float, default=10.0, help='frames per second')
    synthetic.add_argument('--speed', type=float, default=8.0, help='m/s forward (0: a static camera)')
    synthetic.add_argument('--crossing', action='store_true',
                           help='a vehicle drives across the street ahead (its pixels on /moving_gt)')
    synthetic.add_argument('--storage', choices=('sqlite3', 'mcap'), default='sqlite3')
    synthetic.add_argument('--compressed', choices=('png', 'jpeg'), default=None,
                           help='write the images as CompressedImage on <topic>/compressed')
    synthetic.set_defaults(run=synth)
    play = verbs.add_parser('replay', help='publish a bag on the live graph')
    play.add_argument('bag', type=Path)
    play.add_argument('--rate', type=float, default=1.0)
    play.add_argument('--loop', action='store_true')
    play.add_argument('--clock', type=float, nargs='?', const=100.0, default=0.0, metavar='HZ',
                      help='also publish /clock (bag time) at HZ (default 100) for use_sim_time nodes')
    play.add_argument('--topics', nargs='+', default=None)
    play.set_defaults(run=replay_command)
    record = verbs.add_parser('record', help='write live topics into a bag')
    record.add_argument('out', type=Path)
    record.add_argument('--topics', nargs='+', required=True)
    record.add_argument('--duration', type=float, default=None)
    record.add_argument('--storage', choices=('sqlite3', 'mcap'), default='sqlite3')
    record.set_defaults(run=record_command)
    evaluate = verbs.add_parser('eval', help='PMAE of recorded depth against ground truth, beside SGBM and '
                                'SGBM + fill on the same frames')
    evaluate.add_argument('--recorded', type=Path, required=True)
    evaluate.add_argument('--gt', type=Path, required=True)
    evaluate.add_argument('--out', type=Path, default=Path('out/bag_eval'))
    evaluate.add_argument('--min-depth', type=float, default=1.0, help="SGBM's range: the node's (default 1)")
    evaluate.add_argument('--max-depth', type=float, default=80.0, help="SGBM's range: the node's (default 80)")
    evaluate.add_argument('--also', nargs='+', default=[], metavar='NAME=BAG',
                          help='other recordings of the same bag, scored beside it on the frames all have')
    evaluate.add_argument('--bins', type=float, default=0.0, metavar='M',
                          help='also the dense error per ground-truth bin this wide (and on /moving_gt)')
    evaluate.set_defaults(run=eval_command)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    return run_command('ddl-bag', lambda: int(args.run(args)), expected=(DDLRosError,))


if __name__ == '__main__':
    raise SystemExit(main())
