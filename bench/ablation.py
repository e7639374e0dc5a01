"""The paper's Table 1 on our data over seeds: each row trained with the same budget per seed, its
mean and spread per depth bin, and the paper's claims marked against that spread.

    python -m bench.ablation                      # train what is missing, evaluate, print the table
    python -m bench.ablation --report             # only the table, from the runs there are
    python -m bench.ablation --rows ddlnet --seeds 1 --threads 1

Rows (``config/train/ablation_<row>.yaml``, the ``fast`` preset, 40 epochs x 50 steps x batch 2 on
the same 1200 rendered scenes): ``baseline`` (disparity planes and supervision, fixed-step
refinement), ``bl_dep`` (depth planes and supervision, fixed SU), ``ddlnet`` (+ guidance by scale
and feature uncertainty, GU), ``guided`` (DDL-Net with SGBM / LiDAR-like hints in its planes).
Seeds 0, 1 and 2 (``run.seed``: the weights' initialisation and the crops' and batches' order).

Each row and seed trains into ``RUNS/<row>/seed<N>`` and resumes there from its ``state.pt``
(written after every epoch): a run already finished is not trained again, one stopped part-way
goes on from its last epoch. A finished run's best checkpoint is evaluated once with ``ddl-eval``
on the held-out rendered frames (seeds 2000000-2000019; ``--depth-mode accurate``: the network at
full size, with the default post-processing) into ``RUNS/<row>/seed<N>/eval``.
The table: per bin, the mean over the seeds evaluated and the spread (min-max). A claim "holds"
only where the two rows' ranges over the seeds do not overlap.
"""
from __future__ import annotations

import argparse
import csv
import statistics
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

ROWS = ('baseline', 'bl_dep', 'ddlnet', 'guided')
LABELS = {'baseline': 'Baseline', 'bl_dep': 'BL+Dep', 'ddlnet': 'DDL-Net (BL+Dep+GU)', 'guided': 'DDL-Net, guided'}
EVAL_SEEDS = '2000000:20'
#: (the paper's claim, the row it improves on, the row, the bins (m) it is about)
CLAIMS = (('sampling and supervising in depth: > 30 % better beyond 20 m', 'baseline', 'bl_dep', 20.0),
          ('GU: a further > 19 %', 'bl_dep', 'ddlnet', 0.0))


@dataclass(frozen=True)
class Run:
    row: str
    seed: int
    folder: Path

    @property
    def config(self) -> Path:
        return Path('config/train') / f'ablation_{self.row}.yaml'

    @property
    def metrics(self) -> Path:
        return self.folder / 'eval' / 'metrics.csv'


def finished(run: Run) -> bool:
    """The trainer ran to the end of its schedule (no time limit is set: only the end stops it)."""
    return (run.folder / 'finished').exists()


def train(run: Run, threads: int, overrides: list[str]) -> None:
    command = [sys.executable, '-m', 'ddl_core.training.cli', '--config', str(run.config), '--out', str(run.folder),
               '--set', f'run.seed={run.seed}', f'run.threads={threads}', 'run.max_minutes=0', *overrides]
    state = run.folder / 'state.pt'
    if state.exists():
        command += ['--resume', str(state)]
    print(f'{run.row} seed {run.seed}: ' + ('resuming' if state.exists() else 'training'), flush=True)
    started = time.perf_counter()
    subprocess.run(command, check=True)
    (run.folder / 'finished').write_text(f'{run.row} seed {run.seed}\n')
    for resumable in ('state.pt', 'last.pt'):     # only best.pt is evaluated; the rest would sit in git
        (run.folder / resumable).unlink(missing_ok=True)
    print(f'{run.row} seed {run.seed}: {(time.perf_counter() - started) / 60:.1f} min this time', flush=True)


def evaluate(run: Run, threads: int, seeds: str) -> None:
    command = [sys.executable, '-m', 'ddl_core.eval_cli', '--checkpoint', str(run.folder / 'best.pt'),
               '--kind', 'synthetic', '--seeds', seeds, '--out', str(run.folder / 'eval'), '--sheets', '0',
               '--no-sgbm', '--threads', str(threads), '--depth-mode', 'accurate']
    subprocess.run(command, check=True)


def read_metrics(path: Path) -> dict[str, float]:
    with path.open(newline='') as stream:
        row = next(csv.DictReader(stream))
    return {name: float(value) for name, value in row.items() if name != 'method'}


def training_minutes(run: Run) -> float:
    """The run's training wall time (minutes): the last logged time of each resumed stretch, summed."""
    total, last = 0.0, 0.0
    with (run.folder / 'log.csv').open(newline='') as stream:
        for row in csv.DictReader(stream):
            seconds = float(row['seconds']) if row.get('seconds') else None
            if seconds is None:
                continue
            if seconds < last:      # a resumed stretch starts its clock again
                total += last
            last = seconds
    return (total + last) / 60.0


def spread(values: list[float]) -> str:
    if len(values) == 1:
        return f'{values[0]:.2f}'
    return f'{statistics.mean(values):.2f} ({min(values):.2f}-{max(values):.2f})'


def report(runs: list[Run]) -> str:
    """The Markdown table (mean and min-max over the seeds evaluated) and the claims marked."""
    results: dict[str, list[dict[str, float]]] = {}
    minutes: list[float] = []
    for run in runs:
        if run.metrics.exists():
            results.setdefault(run.row, []).append(read_metrics(run.metrics))
            minutes.append(training_minutes(run))
    if not results:
        return 'no run evaluated yet'
    bins = [name for name in next(iter(results.values()))[0] if name.startswith('[')]
    columns = [*bins, 'mae', 'abs_rel', 'delta1', 'density']
    lines = ['| Model | seeds | ' + ' | '.join(columns) + ' |', '|---|---|' + '---|' * len(columns)]
    for row in ROWS:
        if row not in results:
            continue
        cells = [spread([each[name] for each in results[row]]) for name in columns]
        lines.append(f'| {LABELS[row]} | {len(results[row])} | ' + ' | '.join(cells) + ' |')
    lines.append('')
    lines.append(f'Training time per run: {min(minutes):.0f}-{max(minutes):.0f} min ({len(minutes)} runs; wall time '
                 'of its stretches, pauses included).')
    for claim, before, after, from_depth in CLAIMS:
        if before not in results or after not in results:
            continue
        marks = []
        for name in bins:
            low = float(name.strip('[)').split(',')[0])
            if low < from_depth:
                continue
            old = [each[name] for each in results[before]]
            new = [each[name] for each in results[after]]
            gain = 1.0 - statistics.mean(new) / statistics.mean(old)
            if min(len(old), len(new)) < 2:
                verdict = 'one seed: no spread yet'
            elif max(new) < min(old):
                verdict = 'better beyond the spread'
            elif min(new) > max(old):
                verdict = 'worse beyond the spread'
            else:
                verdict = 'within the spread'
            marks.append(f'{name} {gain:+.0%} ({verdict})')
        lines.append(f'- {claim} ({LABELS[before]} -> {LABELS[after]}, mean gain per bin): ' + '; '.join(marks))
    return '\n'.join(lines)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--rows', nargs='+', choices=ROWS, default=list(ROWS))
    parser.add_argument('--seeds', nargs='+', type=int, default=[0, 1, 2])
    parser.add_argument('--threads', type=int, default=2, help='torch threads for training and evaluation')
    parser.add_argument('--runs', type=Path, default=Path('runs/ablation'), help='where each row and seed trains')
    parser.add_argument('--report', action='store_true', help='only print the table of the runs evaluated')
    parser.add_argument('--eval-seeds', default=EVAL_SEEDS, help='ddl-eval --seeds (FIRST:COUNT)')
    parser.add_argument('--set', nargs='+', default=[], metavar='SECTION.KEY=VALUE',
                        help='ddl-train --set overrides for every run (a smoke test: a tiny budget)')
    args = parser.parse_args()
    runs = [Run(row, seed, args.runs / row / f'seed{seed}') for seed in args.seeds for row in args.rows]
    if not args.report:
        for run in runs:
            if not finished(run):
                train(run, args.threads, args.set)
            if not run.metrics.exists():
                evaluate(run, args.threads, args.eval_seeds)
    print(report(runs))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
