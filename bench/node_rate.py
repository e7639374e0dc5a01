"""The node's output rate against the library's predict time, and its first depth, per depth mode,
idle and with another process taking a core.

    python -m bench.node_rate [--modes fast balanced accurate] [--seconds 30] [--conditions idle same higher]

Conditions as ``bench.contention``'s: idle; a busy process on one core at the same priority; the same
process at a higher priority than ours (the node, and the library timed for it, at nice 10). Per mode
and condition:

- ``predict``: the library's ``DepthEstimator.from_checkpoint(depth_mode=...)`` (the node's defaults:
  auto threads, 1-80 m) on the stream's rendered 881x400 pairs, in a process of its own under the
  same load; the median of the last 8 of 16 frames (``--size`` sets the pairs' size);
- the node (``stereo_depth_node`` with ``depth_mode``) under a steady 10 Hz stream of the same pairs
  for ``--seconds`` (``bench.bench_node``): its output rate after the first 10 s, and that rate times
  the predict time (1.0: the node publishes as fast as the library predicts; the target is at least 0.9);
  the first depth's delay after the first pair was sent (the node subscribed: the model is loaded,
  the first frame's compiled loops and thread trials are in it; the target is at most 3 s); the node's
  own time a set (``inference_ms_p50``: decode, predict, depth over time, publish) and its predict's
  within it (``predict_ms_p50``), and the output rate times that in-node predict time (the same
  load: what the node adds to the predict is what it loses).

Run it on an otherwise idle machine: the busy process is the only load it means.
"""
from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

from bench.bench_node import last_diagnostics, stream
from bench.contention import CONDITIONS

FRAMES, RATE, WARM_UP = 10, 10.0, 10.0


def _predict_child(mode: str, nice: int, width: int, height: int) -> None:
    os.nice(nice)
    from ddl_core.checkpoint import DEFAULT_CHECKPOINT
    from ddl_core.data.synthetic import DRIVINGSTEREO_HALF, render_drive
    from ddl_core.inference import DepthEstimator

    camera = DRIVINGSTEREO_HALF.resized(width, height)
    samples = [frame.sample for frame in render_drive(FRAMES, seed=77, camera=camera)]   # bench_node's pairs
    estimator = DepthEstimator.from_checkpoint(DEFAULT_CHECKPOINT, depth_mode=mode, min_depth=1.0, max_depth=80.0)
    times = []
    for index in range(16):
        sample = samples[index % len(samples)]
        started = time.perf_counter()
        estimator.predict(sample.left, sample.right, camera)
        times.append(time.perf_counter() - started)
    print(f'{statistics.median(times[-8:]):.6f} {estimator.threads_in_use}')


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--modes', nargs='+', default=['fast', 'balanced', 'accurate'])
    parser.add_argument('--seconds', type=float, default=30.0)
    parser.add_argument('--conditions', nargs='+', default=['idle', 'same', 'higher'],
                        choices=['idle', 'same', 'higher'], help='which of the three loads')
    parser.add_argument('--logs', type=Path, default=None, help="a folder for the node's log of each run")
    parser.add_argument('--size', default='881x400', help='the stream\'s image size, WxH')
    parser.add_argument('--predict-child', nargs=2, metavar=('MODE', 'NICE'), help=argparse.SUPPRESS)
    args = parser.parse_args()
    try:
        width, height = (int(value) for value in args.size.lower().split('x'))
    except ValueError:
        raise SystemExit(f'bench.node_rate: --size takes WxH (881x400), got {args.size!r}') from None
    if args.predict_child is not None:
        _predict_child(args.predict_child[0], int(args.predict_child[1]), width, height)
        return 0
    if args.seconds <= WARM_UP + 5:
        raise SystemExit(f'bench.node_rate: --seconds must be over {WARM_UP + 5:g} (the first {WARM_UP:g} s are warm-up)')
    if args.logs is not None:
        args.logs.mkdir(parents=True, exist_ok=True)
    rows = []
    for (name, busy_nice, our_nice), key in zip(CONDITIONS, ('idle', 'same', 'higher'), strict=True):
        if key not in args.conditions:
            continue
        busy = None
        if busy_nice is not None:
            busy = subprocess.Popen([sys.executable, '-c', f'import os; os.nice({busy_nice})\nwhile True: pass'])
        try:
            for mode in args.modes:
                done = subprocess.run([sys.executable, '-m', 'bench.node_rate', '--predict-child', mode, str(our_nice),
                                       '--size', args.size],
                                      check=True, capture_output=True, text=True)
                seconds_text, threads = done.stdout.strip().splitlines()[-1].split(' ', 1)
                predict = float(seconds_text)
                prefix = ['nice', '-n', str(our_nice)] if our_nice else []
                run = stream(seconds=args.seconds, rate=RATE, width=width, height=height, frames=FRAMES,
                             parameters=[f'depth_mode:={mode}'], window=args.seconds, prefix=prefix,
                             log=None if args.logs is None else args.logs / f'{key}-{mode}.log')
                if run is None:
                    print(f'{name}, {mode}: the node did not start', file=sys.stderr)
                    return 1
                steady = [t for t, _ in run.received if t >= run.first_sent + WARM_UP]
                rate = len(steady) / (run.end - run.first_sent - WARM_UP)
                first = run.received[0][0] - run.first_sent if run.received else float('nan')
                values = last_diagnostics(run)
                rows.append((name, mode, predict, threads, rate, first, float(values.get('inference_ms_p50', 'nan')),
                             float(values.get('predict_ms_p50', 'nan')), values.get('threads', '?')))
                print(f'{name}, {mode}: done', flush=True)
        finally:
            if busy is not None:
                busy.kill()
                busy.wait()
    print(f'\n{os.cpu_count()} CPUs, {width}x{height} at {RATE:g} Hz in, {args.seconds:g} s a run (rate after the '
          f'first {WARM_UP:g} s):\n')
    print('| condition | mode | library predict ms (threads) | node out Hz | x library predict | first depth s '
          '| node ms a set / its predict (threads) | out Hz x in-node predict |')
    print('|---|---|---|---|---|---|---|---|')
    for name, mode, predict, threads, rate, first, node_ms, node_predict_ms, node_threads in rows:
        print(f'| {name} | {mode} | {predict * 1000:.0f} ({threads}) | {rate:.2f} | {rate * predict:.2f} | {first:.1f} '
              f'| {node_ms:.0f} / {node_predict_ms:.0f} ({node_threads}) | {rate * node_predict_ms / 1000:.2f} |')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
