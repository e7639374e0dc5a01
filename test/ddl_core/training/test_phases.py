from __future__ import annotations

from pathlib import Path

import pytest
import torch

from ddl_core.config import preset
from ddl_core.errors import ConfigError
from ddl_core.model import DDLNet
from ddl_core.training.config import TrainConfig, load_train_config
from ddl_core.training.trainer import set_phase

TINY = preset('fast').replace(num_planes=8, fixed_scale_uncertainty=4.0)


def trainable(net: DDLNet, prefix: str) -> set[bool]:
    return {p.requires_grad for name, p in net.named_parameters() if name.startswith(prefix)}


def test_phases_freeze_exactly_the_uncertainty_layers() -> None:
    net = DDLNet(TINY)
    set_phase(net, 1)
    assert trainable(net, 'refinement.scale_layer') == {False}
    assert trainable(net, 'refinement.feature_layer') == {False}
    assert trainable(net, 'features') == trainable(net, 'coarse') == trainable(net, 'refinement.similarity') == {True}
    set_phase(net, 2)
    assert trainable(net, 'refinement.scale_layer') == {True}
    assert trainable(net, 'refinement.feature_layer') == {False}
    set_phase(net, 3)
    assert {p.requires_grad for p in net.parameters()} == {True}


def test_phase_one_uses_the_fixed_su_and_fu() -> None:
    torch.manual_seed(0)
    net = DDLNet(TINY).eval()
    x = (torch.rand(1, 3, 32, 64), torch.rand(1, 3, 32, 64), torch.tensor([60.0]), torch.tensor([0.0]))
    with torch.no_grad():
        # Make the learned layers clearly different from the fixed values.
        net.refinement.scale_layer.layers[-1].bias.fill_(3.0)
        net.refinement.feature_layer.layers[-1].bias.fill_(3.0)
        set_phase(net, 1)
        phase1 = net(*x)
        set_phase(net, 3)
        phase3 = net(*x)
    torch.testing.assert_close(phase1.scale_uncertainty, torch.full_like(phase1.scale_uncertainty, 4.0))
    assert (phase3.scale_uncertainty > 4.0 * 2).all()       # 4 * softplus(3) / ln 2 ~ 17.6
    assert not torch.equal(phase1.depth, phase3.depth)


def test_training_config_validation(tmp_path: Path) -> None:
    path = tmp_path / 'train.yaml'
    path.write_text('model: {preset: fast}\nschedule: {phases: [2, 1, 1], batch_size: 1}\n'
                    'optimizer: {name: adam}\n')
    config = load_train_config(path)
    assert config.schedule.phases == (2, 1, 1) and config.model.name == 'fast'
    assert TrainConfig.from_dict(config.to_dict()) == config
    with pytest.raises(ConfigError, match='unknown keys in optimizer'):
        TrainConfig.from_dict({'optimizer': {'nam': 'sgd'}})
    with pytest.raises(ConfigError, match='overlap'):
        TrainConfig.from_dict({'data': {'train_count': 10, 'val_first_seed': 5}})


def test_randomised_data_options_are_validated() -> None:
    with pytest.raises(ConfigError, match='photo_dir'):
        TrainConfig.from_dict({'data': {'photo_street_count': 10}})
    with pytest.raises(ConfigError, match='augmentation'):
        TrainConfig.from_dict({'data': {'augmentation': 'heavy'}})
    with pytest.raises(ConfigError, match='no training pairs'):
        TrainConfig.from_dict({'data': {'train_count': 0}})
    config = TrainConfig.from_dict({'data': {'train_count': 0, 'object_count': 5}, 'run': {'init_checkpoint': 'x.pt'}})
    assert config.data.object_count == 5 and config.run.init_checkpoint == 'x.pt'


def test_hazard_streets_need_photos() -> None:
    with pytest.raises(ConfigError, match='hazard_street_count needs data.photo_dir'):
        TrainConfig.from_dict({'data': {'hazard_street_count': 10}})
    config = TrainConfig.from_dict({'data': {'train_count': 0, 'hazard_street_count': 3, 'photo_dir': '/photos'}})
    assert config.data.hazard_street_count == 3


@pytest.mark.parametrize('path', sorted((Path(__file__).resolve().parents[3] / 'config' / 'train').glob('*.yaml')),
                         ids=lambda path: path.name)
def test_every_shipped_training_config_loads(path: Path) -> None:
    # A config the docs tell a user to run (or resume) must at least parse and validate.
    config = load_train_config(path)
    assert sum(config.schedule.phases) > 0 and TrainConfig.from_dict(config.to_dict()) == config
