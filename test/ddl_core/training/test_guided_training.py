"""A guided network trains with SGBM hints: every hint layer and the trust head move."""
from __future__ import annotations

from pathlib import Path

import torch

from ddl_core.checkpoint import load_checkpoint
from ddl_core.training.config import TrainConfig
from ddl_core.training.trainer import Trainer


def test_guided_training_moves_the_hint_layers_and_the_trust_head(tmp_path: Path) -> None:
    config = TrainConfig.from_dict({
        'model': {'preset': 'fast', 'num_planes': 8, 'guidance': 'hints'},
        'data': {'cache_dir': str(tmp_path / 'cache'), 'train_count': 2, 'val_count': 0, 'crop': [64, 128],
                 'render_workers': 1, 'augmentation': 'none'},
        'hints': {'sgbm': 1.0, 'sgbm_full_resolution': 1.0},
        'schedule': {'phases': [0, 0, 1], 'steps_per_epoch': 3, 'batch_size': 1},
        'optimizer': {'name': 'adam', 'lr': 0.01},
        'run': {'log_every_steps': 100, 'val_every_epochs': 1, 'seed': 1},
    })
    torch.manual_seed(0)
    trainer = Trainer(config, tmp_path / 'run')
    before = {name: value.clone() for name, value in trainer.model.state_dict().items()}
    trainer.run()
    after, _ = load_checkpoint(tmp_path / 'run' / 'last.pt')
    state = after.state_dict()
    for prefix in ('coarse.aggregation.hint_conv.', 'coarse.hint_gain', 'refinement.hint_gain', 'trust.'):
        moved = [name for name in state if name.startswith(prefix) and not torch.equal(state[name], before[name])]
        assert moved, prefix


def test_config_overrides_from_the_command_line() -> None:
    import pytest

    from ddl_core.errors import ConfigError
    from ddl_core.training.cli import with_overrides
    from ddl_core.training.config import load_train_config
    config = load_train_config(Path(__file__).resolve().parents[3] / 'config' / 'train' / 'guided_gpu.yaml')
    changed = with_overrides(config, ['data.train_count=4', 'schedule.batch_size=2', 'run.device=cpu'])
    assert (changed.data.train_count, changed.schedule.batch_size, changed.run.device) == (4, 2, 'cpu')
    assert changed.model == config.model and changed.hints == config.hints
    with pytest.raises(ConfigError, match='SECTION.KEY=VALUE'):
        with_overrides(config, ['data.no_such_key=1'])
    with pytest.raises(ConfigError):
        with_overrides(config, ['schedule.batch_size=-1'])     # validated again
