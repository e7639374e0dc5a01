"""ddl-demo (one rendered pair, no ROS) and ddl-train's command line."""
from __future__ import annotations

from pathlib import Path

import cv2
import yaml

from ddl_core.demo import main as demo_main
from ddl_core.training.cli import main as train_main


def test_demo_scores_the_shipped_network_beside_sgbm(tmp_path: Path, capsys) -> None:
    assert demo_main(['--out', str(tmp_path), '--threads', '1']) == 0
    table = (tmp_path / 'metrics.md').read_text()
    header = next(line for line in table.splitlines() if line.startswith('| Model'))
    columns = [cell.strip() for cell in header.strip('|').split('|')]
    rows = {line.split('|')[1].strip(): [cell.strip() for cell in line.strip('|').split('|')]
            for line in table.splitlines() if line.startswith(('| DDL-Net', '| OpenCV SGBM'))}
    assert len(rows) == 2
    network = rows[next(name for name in rows if name.startswith('DDL-Net'))]
    sgbm = rows[next(name for name in rows if name.startswith('OpenCV SGBM'))]
    # The shipped weights on the demo's held-out rendered pair (measured: MAE 0.48 m, density 0.938;
    # SGBM 0.57 m; untrained: ~20 m), with the node's defaults (the texture test leaves the plain
    # parts of the rendered street empty): a margin of 25 %, and no worse than SGBM densely.
    mae, density = float(network[columns.index('MAE')]), float(network[columns.index('density')])
    assert mae < 0.6 and density > 0.9
    assert mae <= float(sgbm[columns.index('MAE')])
    for name in ('sheet.png', 'pmae.png', 'depth.png', 'error.png'):
        assert cv2.imread(str(tmp_path / name)) is not None, name
    assert 'wrote' in capsys.readouterr().out


def test_demo_without_weights_is_one_line_and_exit_1(tmp_path: Path, capsys) -> None:
    assert demo_main(['--out', str(tmp_path), '--checkpoint', str(tmp_path / 'none.pt')]) == 1
    assert capsys.readouterr().err.strip() == f'ddl-demo: checkpoint {tmp_path / "none.pt"} not found'


def test_train_command_runs_a_tiny_config_and_reports_bad_ones(tmp_path: Path, capsys) -> None:
    config = tmp_path / 'tiny.yaml'
    config.write_text(yaml.safe_dump({
        'model': {'preset': 'fast', 'num_planes': 8},
        'data': {'cache_dir': str(tmp_path / 'cache'), 'train_count': 2, 'val_count': 0, 'crop': [48, 96],
                 'render_workers': 1},
        'schedule': {'phases': [1, 0, 0], 'steps_per_epoch': 50, 'batch_size': 1},
        'run': {'log_every_steps': 1}}))
    assert train_main(['--config', str(config), '--out', str(tmp_path / 'run'), '--steps-per-epoch', '1']) == 0
    assert (tmp_path / 'run' / 'last.pt').is_file()
    log = (tmp_path / 'run' / 'log.csv').read_text().splitlines()
    assert log[0].startswith('epoch,step') and log[1].startswith('1,1,')     # --steps-per-epoch 1 took effect
    config.write_text('schedule: {phases: [1, 0]}\n')
    assert train_main(['--config', str(config)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith('ddl-train: ') and 'phases' in err[0]
