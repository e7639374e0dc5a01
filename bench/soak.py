"""Long soak of the node: bench_node.py for --minutes at 10 Hz, one table row per 10 minutes.

    python -m bench.soak --minutes 120 [--rate 10] [--param NAME:=VALUE ...] [bench_node options]

Prints per-window output count, latency p50/p95/max and node RSS, the RSS slope after warm-up
(MiB/hour: flat means no leak) and the per-set accounting of every set the node completed.
"""
from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--minutes', type=float, default=120.0)
    parser.add_argument('--rate', type=float, default=10.0)
    parser.add_argument('--window-minutes', type=float, default=10.0)
    parser.add_argument('--param', action='append', default=[])
    args, node_options = parser.parse_known_args()       # the rest (e.g. --width 224) go to bench_node
    command = [sys.executable, '-m', 'bench.bench_node', '--seconds', str(args.minutes * 60),
               '--rate', str(args.rate), '--window', str(args.window_minutes * 60),
               *[a for p in args.param for a in ('--param', p)], *node_options]
    # From the repository root, where the bench package is (as `python -m bench.soak` runs).
    return subprocess.call(command, cwd=Path(__file__).resolve().parents[1])


if __name__ == '__main__':
    raise SystemExit(main())
