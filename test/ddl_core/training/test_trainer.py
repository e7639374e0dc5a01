"""Resume continues exactly; two-process DDP (gloo, loopback) keeps ranks identical."""
from __future__ import annotations

import csv
import os
import socket
from pathlib import Path

import pytest
import torch
import torch.multiprocessing as mp

from ddl_core.training.config import TrainConfig
from ddl_core.training.trainer import Trainer, evaluate


def tiny_config(cache: Path, *, phases=(1, 1, 1), val_count: int = 0) -> TrainConfig:
    return TrainConfig.from_dict({
        'model': {'preset': 'fast', 'num_planes': 8},
        'data': {'cache_dir': str(cache), 'train_count': 4, 'val_count': val_count, 'crop': [48, 96],
                 'render_workers': 1},
        'schedule': {'phases': list(phases), 'steps_per_epoch': 2, 'batch_size': 1},
        'optimizer': {'name': 'sgd', 'lr': 0.01},
        'run': {'log_every_steps': 100, 'val_every_epochs': 1},
    })


@pytest.fixture(scope='module')
def cache(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp('cache')


def test_resume_equals_straight_training(cache: Path, tmp_path: Path) -> None:
    config = tiny_config(cache)
    straight = Trainer(config, tmp_path / 'straight')
    straight.run()
    first = Trainer(config, tmp_path / 'split')
    first.run(max_epochs=1)                       # phase 1 only, then stop
    resumed = Trainer(config, tmp_path / 'split', resume=tmp_path / 'split' / 'state.pt')
    assert resumed.progress.epoch == 1 and resumed.progress.step == 2
    resumed.run()                                 # phases 2 and 3
    assert resumed.progress.step == straight.progress.step == 6
    for (name, a), b in zip(straight.model.state_dict().items(), resumed.model.state_dict().values(), strict=True):
        torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-6, msg=name)
    assert (tmp_path / 'split' / 'last.pt').is_file()


def test_training_improves_and_writes_checkpoints(cache: Path, tmp_path: Path) -> None:
    """16 Adam steps on two pairs: the training loss falls to under 0.4x its start, and the held-out
    pair's MAE under 0.85x the untrained network's (measured: 26 -> 5.4 and 24.5 -> 17.4 m)."""
    config = TrainConfig.from_dict({
        'model': {'preset': 'fast', 'num_planes': 8},
        'data': {'cache_dir': str(cache), 'train_count': 2, 'val_count': 1, 'crop': [48, 96], 'render_workers': 1,
                 'augmentation': 'none'},
        'schedule': {'phases': [4, 0, 0], 'steps_per_epoch': 4, 'batch_size': 1},
        'optimizer': {'name': 'adam', 'lr': 0.001},
        'run': {'log_every_steps': 1, 'val_every_epochs': 4},
    })
    trainer = Trainer(config, tmp_path / 'run')
    untrained = evaluate(trainer.model, trainer.val_frames).mae
    metrics = trainer.run()
    assert metrics is not None and metrics.count > 0
    assert metrics.mae < 0.85 * untrained
    with (tmp_path / 'run' / 'log.csv').open(newline='') as stream:
        losses = [float(row['loss_final']) for row in csv.DictReader(stream) if row['loss_final']]
    assert len(losses) == 16
    assert sum(losses[-4:]) / 4 < 0.4 * sum(losses[:2]) / 2
    assert (tmp_path / 'run' / 'best.pt').is_file()


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(('127.0.0.1', 0))
        return sock.getsockname()[1]


def _rank(rank: int, world: int, port: int, cache: str, out: str) -> None:
    os.environ.update(RANK=str(rank), WORLD_SIZE=str(world), MASTER_ADDR='127.0.0.1',
                      MASTER_PORT=str(port), GLOO_SOCKET_IFNAME='lo')
    torch.set_num_threads(1)
    trainer = Trainer(tiny_config(Path(cache), phases=(1, 0, 1)), out)
    trainer.run()
    torch.save({k: v.detach() for k, v in trainer.model.named_parameters()}, Path(out) / f'rank{rank}.pt')
    torch.distributed.destroy_process_group()


def test_two_process_ddp_keeps_parameters_identical(cache: Path, tmp_path: Path) -> None:
    mp.start_processes(_rank, args=(2, _free_port(), str(cache), str(tmp_path)), nprocs=2,
                       start_method='spawn', join=True)
    zero = torch.load(tmp_path / 'rank0.pt', weights_only=True)
    one = torch.load(tmp_path / 'rank1.pt', weights_only=True)
    initial = dict(Trainer(tiny_config(cache, phases=(1, 0, 1)), tmp_path / 'init').model.named_parameters())
    changed = 0
    # Parameters (what DDP keeps in sync by averaging gradients); BatchNorm running statistics are
    # per-rank buffers between forwards, and rank 0's are the ones saved.
    assert zero.keys() == initial.keys()
    for name in zero:
        torch.testing.assert_close(zero[name], one[name], rtol=0, atol=1e-6, msg=name)
        changed += not torch.equal(zero[name], initial[name])
    assert changed > 0                              # it did train


def test_fine_tunes_from_a_checkpoint_on_randomised_scenes(cache: Path, tmp_path: Path) -> None:
    import cv2
    import numpy as np

    from ddl_core.checkpoint import save_checkpoint
    from ddl_core.config import preset
    from ddl_core.model import DDLNet

    photos = tmp_path / 'photos'
    photos.mkdir()
    rng = np.random.default_rng(1)
    cv2.imwrite(str(photos / 'a.png'), cv2.resize(rng.integers(0, 256, (8, 8, 3), dtype=np.uint8), (128, 128)))
    torch.manual_seed(3)
    start = save_checkpoint(tmp_path / 'start.pt', DDLNet(preset('fast').replace(num_planes=8)))
    config = TrainConfig.from_dict({
        'model': {'preset': 'fast', 'num_planes': 8},
        'data': {'cache_dir': str(cache), 'train_count': 0, 'photo_dir': str(photos), 'photo_street_count': 1,
                 'object_count': 2, 'val_count': 0, 'crop': [48, 96], 'render_workers': 1,
                 'augmentation': 'strong'},
        'schedule': {'phases': [0, 0, 1], 'steps_per_epoch': 2, 'batch_size': 2},
        'optimizer': {'name': 'adam', 'lr': 1e-4},
        'run': {'log_every_steps': 100, 'init_checkpoint': str(start)},
        'loss': {'uncertainty_weight': 0.1, 'unknown_weight': 0.1},
    })
    trainer = Trainer(config, tmp_path / 'run')
    initial = torch.load(start, weights_only=True)['state_dict']
    for key, value in trainer.model.state_dict().items():
        torch.testing.assert_close(value, initial[key])            # starts from the given weights
    assert len(trainer.dataset) == 3
    ranges = {tuple(trainer.dataset[i]['depth_range'].tolist()) for i in range(3)}
    assert (1.0, 80.0) in ranges and len(ranges) == 3               # the streets' range and two of their own
    trainer.run()
    assert trainer.progress.step == 2
    changed = any(not torch.equal(value, initial[key]) for key, value in trainer.model.state_dict().items()
                  if value.is_floating_point())
    assert changed
