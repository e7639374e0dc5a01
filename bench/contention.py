"""Each depth mode's time a frame when another process takes a core, beside OpenCV SGBM-128 under the
same load.

    python -m bench.contention [--modes fast balanced accurate] [--frames 12]

Conditions: idle; another process busy on one core at the same priority; the same process at a
higher priority than ours (ours at nice 10: a driver, a planner or a build beside the node). Each
condition runs in a fresh process (``nice`` only goes up), which times, per mode, the library's
``DepthEstimator.from_checkpoint(depth_mode=...)`` on a rendered 881x400 pair (1-80 m), each frame
followed by SGBM-128 (3-way, grey, 128 disparities, unpadded, OpenCV's default threads: one per
core) on the same pair:

- ``auto``: the default (``num_threads`` None: measured, ``ddl_core.threads``); its median over
  the last 8 frames, after it has chosen, and the frames it took to choose;
- ``all cores``: ``num_threads`` = the cores available (what torch does by default, and the node's
  ``num_threads: 0`` did before), median of its frames after the first.

Each row's ratio to its own idle time, and SGBM-128's own slowdown under the same load. Run it on
an otherwise idle machine: the busy process is the only load it means.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time

CONDITIONS = (('idle', None, 0), ('busy core, same priority', 0, 0), ('busy core, higher priority', 0, 10))


def _child(modes: list[str], frames: int, nice: int) -> None:
    os.nice(nice)
    import cv2

    from ddl_core.baselines import sgbm_disparity
    from ddl_core.checkpoint import DEFAULT_CHECKPOINT
    from ddl_core.data.synthetic import DRIVINGSTEREO_HALF, render_random_pair
    from ddl_core.inference import DepthEstimator
    from ddl_core.search_window import SearchWindow
    from ddl_core.threads import available_cores

    sample = render_random_pair(11, DRIVINGSTEREO_HALF)
    grey = [cv2.cvtColor(image, cv2.COLOR_RGB2GRAY) for image in (sample.left, sample.right)]
    window = SearchWindow(0, 128, DRIVINGSTEREO_HALF.width)
    cores = available_cores()
    results: dict[str, dict[str, float | str]] = {}
    sgbm_times: list[float] = []
    for mode in modes:
        for label, threads, count in (('auto', None, frames), ('all cores', cores, max(4, frames // 3))):
            estimator = DepthEstimator.from_checkpoint(DEFAULT_CHECKPOINT, depth_mode=mode, num_threads=threads,
                                                       min_depth=1.0, max_depth=80.0)
            times, chosen_at = [], None
            for index in range(count):
                started = time.perf_counter()
                estimator.predict(sample.left, sample.right, sample.camera)
                times.append(time.perf_counter() - started)
                if chosen_at is None and estimator.threads.chosen is not None:
                    chosen_at = index + 1
                cv2.setNumThreads(cores)        # SGBM at OpenCV's default, whatever the estimator chose
                started = time.perf_counter()
                sgbm_disparity(grey[0], grey[1], window, pad=False)
                sgbm_times.append(time.perf_counter() - started)
            kept = times[-8:] if label == 'auto' else times[1:]
            results[f'{mode}, {label}'] = {'ms': 1000 * statistics.median(kept), 'threads': estimator.threads_in_use,
                                           'chosen_after': chosen_at or 0, 'first_ms': 1000 * sum(times[:6])}
    results['SGBM-128'] = {'ms': 1000 * statistics.median(sgbm_times), 'threads': str(cores)}
    print(json.dumps(results))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--modes', nargs='+', default=['fast', 'balanced', 'accurate'])
    parser.add_argument('--frames', type=int, default=16, help='frames per mode with auto (at least 12)')
    parser.add_argument('--child', type=int, default=None, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child is not None:
        _child(args.modes, max(12, args.frames), args.child)
        return 0
    tables: dict[str, dict[str, dict[str, float | str]]] = {}
    for name, busy_nice, our_nice in CONDITIONS:
        busy = None
        if busy_nice is not None:
            busy = subprocess.Popen([sys.executable, '-c', f'import os; os.nice({busy_nice})\nwhile True: pass'])
        try:
            done = subprocess.run([sys.executable, '-m', 'bench.contention', '--child', str(our_nice), '--frames',
                                   str(args.frames), '--modes', *args.modes], check=True, capture_output=True,
                                  text=True)
        finally:
            if busy is not None:
                busy.kill()
                busy.wait()
        tables[name] = json.loads(done.stdout.strip().splitlines()[-1])
        print(f'{name}: done', flush=True)
    rows = list(tables['idle'])
    print(f'\n{os.cpu_count()} CPUs; ms a frame (median), and x its own idle time:\n')
    print('| | ' + ' | '.join(name for name, _, _ in CONDITIONS) + ' | threads (idle / same / higher) |')
    print('|---|' + '---|' * (len(CONDITIONS) + 1))
    for row in rows:
        idle = float(tables['idle'][row]['ms'])
        cells = [f'{float(tables[name][row]["ms"]):.0f} ms ({float(tables[name][row]["ms"]) / idle:.2f}x)'
                 for name, _, _ in CONDITIONS]
        threads = ' / '.join(str(tables[name][row]['threads']) for name, _, _ in CONDITIONS)
        print(f'| {row} | ' + ' | '.join(cells) + f' | {threads} |')
    sgbm = {name: float(tables[name]['SGBM-128']['ms']) for name, _, _ in CONDITIONS}
    print('\nEach mode against SGBM-128 under the same load (x SGBM-128), and its slowdown over SGBM-128\'s:\n')
    for row in rows:
        if row == 'SGBM-128':
            continue
        idle = float(tables['idle'][row]['ms'])
        parts = []
        for name, _, _ in CONDITIONS:
            ms = float(tables[name][row]['ms'])
            parts.append(f'{name} {ms / sgbm[name]:.1f}x SGBM (slowdown {ms / idle / (sgbm[name] / sgbm["idle"]):.2f}x '
                         "SGBM's)")
        first = ', '.join(f'{name} {tables[name][row]["chosen_after"]}' for name, _, _ in CONDITIONS)
        print(f'- {row}: ' + '; '.join(parts) + (f'; frames to choose: {first}' if 'auto' in row else ''))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
