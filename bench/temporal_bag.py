"""Depth over time through the node: a bag with odometry replayed into stereo_depth_node twice.

    python -m bench.temporal_bag [--frames 20] [--speed 10] [--seed 9400000] [--rate 0.05] [--out out/temporal_bag]

``ddl-bag synth --crossing`` writes a drive with a vehicle crossing the street ahead and the
ground-truth motion on /odom; the node (the shipped checkpoint and parameter file, in its own
process on loopback) runs it once with ``temporal.mode none`` and once with ``odometry``, each
replay recorded; ``ddl-bag eval --also --bins 10`` scores both on the same frames, per 10 m bin and
on the moving vehicle, beside SGBM. The same by hand: ``ddl-bag synth``, ``ros2 run ddl_ros
stereo_depth_node --ros-args -p temporal.mode:=odometry``, ``ddl-bag replay``, ``ddl-bag record``,
``ddl-bag eval --recorded FUSED --gt BAG --also "single frame=SINGLE" --bins 10``. The replay runs
at ``--rate`` of real time so that the node processes every set (the history then spans 0.1 s a set).
"""
from __future__ import annotations

import argparse
import os
from pathlib import Path

from ddl_core.checkpoint import DEFAULT_CHECKPOINT
from ddl_ros.launching import loopback_environment


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--frames', type=int, default=20)
    parser.add_argument('--speed', type=float, default=10.0, help='m/s')
    parser.add_argument('--seed', type=int, default=9_400_000, help='the rendered street (not a training seed)')
    parser.add_argument('--width', type=int, default=881)
    parser.add_argument('--height', type=int, default=400)
    parser.add_argument('--rate', type=float, default=0.05, help='replay speed factor')
    parser.add_argument('--out', type=Path, default=Path('out/temporal_bag'))
    parser.add_argument('--threads', type=int, default=0, help="the node's num_threads (0: torch's default)")
    args = parser.parse_args()
    os.environ.update(loopback_environment(int(os.environ.get('ROS_DOMAIN_ID', '91'))))
    from ddl_ros.bag_eval import evaluate_bags
    from ddl_ros.bagtools import write_synthetic_bag
    from ddl_ros.launching import run_pipeline
    bag = args.out / f'drive_{args.seed}_{args.frames}f_{args.speed:g}mps'
    if not (bag / 'metadata.yaml').is_file():
        write_synthetic_bag(bag, frames=args.frames, width=args.width, height=args.height, seed=args.seed,
                            speed=args.speed, crossing=True, show_progress=True)
    recorded = {}
    for mode in ('none', 'odometry'):
        recorded[mode] = args.out / f'recorded_{mode}'
        if recorded[mode].exists():
            raise SystemExit(f'{recorded[mode]} exists: remove it or pick another --out')
        counts = run_pipeline(bag, recorded[mode], checkpoint=DEFAULT_CHECKPOINT, rate=args.rate,
                              node_log=args.out / f'node_{mode}.log',
                              extra_parameters=(f'temporal.mode:={mode}', f'num_threads:={args.threads}'))
        print(f'temporal.mode {mode}: {counts["depth_recorded"]} of {counts["frames"]} sets recorded')
    result = evaluate_bags(recorded['odometry'], bag, args.out / 'eval', also={'single frame': recorded['none']},
                           bin_width=10.0)
    counts = result.node_counts
    print(f'fused run: {counts.get("published", 0)} published of {counts.get("sets_in", 0)} sets, '
          f'{counts.get("temporal_restarts", 0)} restarted for want of odometry')
    print(result.table)
    print(f'\ndense MAE (m) per ground-truth bin, holes row-filled alike, all {result.received} frames:\n'
          f'{result.bin_table}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
