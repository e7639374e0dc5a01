"""bench.ablation: one tiny row and seed trained, evaluated and tabled; a finished run is not trained
again; the claims are marked against the spread over seeds."""
from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

from bench.ablation import Run, report, training_minutes

TINY = ['data.train_count=4', 'data.val_count=1', 'schedule.phases=[1,0,1]', 'schedule.steps_per_epoch=2',
        'data.crop=[128,256]']


def _metrics(folder: Path, values: dict[str, float]) -> None:
    folder.mkdir(parents=True)
    bins = ['[1,10)', '[10,20)', '[20,30)', '[30,40)']
    with (folder / 'metrics.csv').open('w', newline='') as stream:
        writer = csv.writer(stream)
        writer.writerow(['method', *bins, 'mae', 'abs_rel', 'rmse', 'delta1', 'epe', 'bad2', 'bad3', 'density',
                         'pixels'])
        writer.writerow(['x/best.pt', *(values[name] for name in bins), 1.0, 0.1, 1.0, 0.9, 1.0, 0.1, 0.1, 0.9, 100])


def test_a_tiny_row_trains_once_and_is_tabled(tmp_path: Path) -> None:
    command = [sys.executable, '-m', 'bench.ablation', '--rows', 'ddlnet', '--seeds', '1', '--threads', '1',
               '--runs', str(tmp_path / 'runs'), '--eval-seeds', '2000000:1',
               '--set', f'data.cache_dir={tmp_path / "cache"}', *TINY]
    first = subprocess.run(command, capture_output=True, text=True, timeout=600,
                           cwd=Path(__file__).resolve().parents[2])
    assert first.returncode == 0, first.stderr[-2000:]
    folder = tmp_path / 'runs' / 'ddlnet' / 'seed1'
    assert (folder / 'finished').exists() and (folder / 'best.pt').exists()
    assert not (folder / 'state.pt').exists()          # only what is evaluated stays
    assert 'ddlnet seed 1: training' in first.stdout
    assert '| DDL-Net (BL+Dep+GU) | 1 |' in first.stdout
    again = subprocess.run(command, capture_output=True, text=True, timeout=600,
                           cwd=Path(__file__).resolve().parents[2])
    assert again.returncode == 0 and 'training' not in again.stdout and '| DDL-Net (BL+Dep+GU) | 1 |' in again.stdout


def test_claims_hold_only_beyond_the_spread(tmp_path: Path) -> None:
    runs = []
    # Baseline 10 m at [20, 30) on every seed, BL+Dep 6-7 m: better beyond the spread; at [30, 40)
    # the ranges overlap: within the spread.
    for seed, (far_base, far_dep) in enumerate(((10.0, 6.0), (11.0, 7.0), (10.5, 6.5))):
        for row, values in (('baseline', (far_base, 4.0)), ('bl_dep', (far_dep, 4.5 - seed))):
            run = Run(row, seed, tmp_path / row / f'seed{seed}')
            _metrics(run.folder / 'eval', {'[1,10)': 1.0, '[10,20)': 1.0, '[20,30)': values[0], '[30,40)': values[1]})
            (run.folder / 'log.csv').write_text('epoch,step,phase,lr,loss_final,loss_coarse,val_mae,seconds\n'
                                                '5,10,1,,,,3.0,600\n40,80,3,,,,2.0,1200\n')
            runs.append(run)
    table = report(runs)
    assert '| Baseline | 3 | 1.00 (1.00-1.00) | 1.00 (1.00-1.00) | 10.50 (10.00-11.00) | 4.00 (4.00-4.00) |' in table
    assert '| BL+Dep | 3 | 1.00 (1.00-1.00) | 1.00 (1.00-1.00) | 6.50 (6.00-7.00) | 3.50 (2.50-4.50) |' in table
    assert '[20,30) +38% (better beyond the spread); [30,40) +12% (within the spread)' in table
    assert 'Training time per run: 20-20 min (6 runs;' in table
    # One seed has no spread to judge by.
    assert 'one seed: no spread yet' in report([run for run in runs if run.seed == 0])


def test_a_resumed_run_adds_its_stretches(tmp_path: Path) -> None:
    run = Run('ddlnet', 0, tmp_path)
    # Stopped after 700 s, resumed (its clock starts again), finished 500 s later.
    (tmp_path / 'log.csv').write_text('epoch,step,phase,lr,loss_final,loss_coarse,val_mae,seconds\n'
                                      '5,10,1,,,,3.0,700\n10,20,1,,,,2.5,200\n15,30,1,,,,2.4,500\n')
    assert abs(training_minutes(run) - 1200 / 60) < 1e-9
