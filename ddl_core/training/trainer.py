"""The paper's training recipe: three phases, L1 on both stages, cosine-annealed momentum SGD.

Phase 1 trains everything but the SU and FU layers, with SU fixed (5 m) and FU = 1; phase 2 adds the
SU layer; phase 3 trains the whole network (paper Sec. 4.2).
"""
from __future__ import annotations

import csv
import math
import os
import pickle
import platform
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.distributed as dist
from torch.nn.parallel import DistributedDataParallel
from torch.utils.data import DataLoader, DistributedSampler

from ddl_core.checkpoint import load_checkpoint, save_checkpoint
from ddl_core.data.cache import render_cache
from ddl_core.data.datasets import CachedFrames, CroppedPairs, StereoFrames, network_batch
from ddl_core.data.sources import SOURCE_FIELDS, open_frames
from ddl_core.data.synthetic import CAMERAS
from ddl_core.errors import CheckpointError, ConfigError
from ddl_core.geometry import StereoCamera
from ddl_core.inference import DepthEstimator
from ddl_core.losses import hint_trust_losses, hole_loss, stage_losses, uncertainty_loss
from ddl_core.metrics import DepthErrorAccumulator, DepthMetrics
from ddl_core.model import DDLNet
from ddl_core.model.planes import make_depth_planes
from ddl_core.training.config import DataConfig, TrainConfig

__all__ = ['PHASES', 'Trainer', 'build_frames', 'evaluate', 'set_phase']

PHASES = ('fixed SU/FU', '+ SU layer', 'all')


def set_phase(model: DDLNet, phase: int) -> None:
    """Freeze/unfreeze for training phase 1, 2 or 3 and switch SU/FU between fixed and learned."""
    if phase not in (1, 2, 3):
        raise ValueError(f'phase must be 1, 2 or 3, got {phase}')
    for parameter in model.parameters():
        parameter.requires_grad_(True)
    refinement = model.refinement
    if refinement is None or refinement.scale_layer is None or refinement.feature_layer is None:
        return
    refinement.learn_scale_uncertainty = phase >= 2
    refinement.learn_feature_uncertainty = phase >= 3
    for parameter in refinement.scale_layer.parameters():
        parameter.requires_grad_(phase >= 2)
    for parameter in refinement.feature_layer.parameters():
        parameter.requires_grad_(phase >= 3)


def evaluate(model: DDLNet, frames: StereoFrames) -> DepthMetrics:
    """PMAE etc. of ``model`` on whole frames, through the DepthEstimator users run. A guided
    network gets its full-size SGBM hints but keeps none of their values (``hint_trust`` 1): the
    score is the network's own depth, not SGBM's."""
    estimator = DepthEstimator(model, guidance='sgbm' if model.guided else 'none', hint_scale=1.0, hint_trust=1.0)
    accumulator = DepthErrorAccumulator()
    for index in range(len(frames)):
        left, right, depth, camera = frames.read(index)
        if depth is None:
            raise ValueError(f'validation frame {index} has no depth ground truth')
        result = estimator.predict(left, right, camera)
        accumulator.update(result.depth, depth, focal_baseline=camera.focal_baseline)
    return accumulator.result()


def _tensorboard(folder: Path) -> Any:
    """A TensorBoard writer when tensorboard is installed (optional), else None."""
    try:
        from torch.utils.tensorboard import SummaryWriter
    except ImportError:
        return None
    return SummaryWriter(str(folder / 'tensorboard'))


class _Slice:
    """Frames [start, stop) of another source."""

    def __init__(self, frames: StereoFrames, start: int, stop: int):
        self.frames, self.start, self.stop = frames, start, stop

    def __len__(self) -> int:
        return max(0, self.stop - self.start)

    def read(self, index: int) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, StereoCamera]:
        return self.frames.read(self.start + index)


def build_frames(data: DataConfig) -> tuple[StereoFrames, StereoFrames]:
    """(training frames, validation frames) for the configured data source."""
    if data.kind == 'synthetic':
        cache = Path(data.cache_dir)
        train_seeds = range(data.train_first_seed, data.train_first_seed + data.train_count)
        val_seeds = range(data.val_first_seed, data.val_first_seed + data.val_count)
        started = time.perf_counter()
        camera, workers, photos = CAMERAS[data.camera], data.render_workers, data.photo_dir or None
        paths = render_cache(cache, [*train_seeds, *val_seeds], camera=camera, workers=workers)
        train_paths, val_paths = paths[:len(train_seeds)], paths[len(train_seeds):]
        first = data.train_first_seed
        if data.photo_street_count:
            train_paths += render_cache(cache, range(first, first + data.photo_street_count), camera=camera,
                                        workers=workers, kind='street_photo', photo_dir=photos)
        if data.hazard_street_count:
            train_paths += render_cache(cache, range(first, first + data.hazard_street_count), camera=camera,
                                        workers=workers, kind='street_hazard', photo_dir=photos)
        if data.object_count:
            train_paths += render_cache(cache, range(first, first + data.object_count), workers=workers,
                                        kind='objects', photo_dir=photos)
        print(f'render cache ready in {time.perf_counter() - started:.0f} s: {cache} '
              f'({len(train_paths)} training pairs)', flush=True)
        return CachedFrames(train_paths), CachedFrames(val_paths)
    source = open_frames(data.kind, **{name: getattr(data, name) for name in SOURCE_FIELDS[data.kind]})
    held_out = min(data.val_count, len(source) - 1)
    return _Slice(source, 0, len(source) - held_out), _Slice(source, len(source) - held_out, len(source))


def load_initial_weights(model: DDLNet, state_dict: dict[str, torch.Tensor]) -> None:
    """Load a checkpoint's weights to fine-tune from. Only parts the checkpoint's network did not
    have may be missing from it, and each starts where it changes nothing: a learned upsampler
    (its bilinear-equivalent init) and a guided network's hint layers (zero weights; ``hint_gain``
    at its init). An input layer that gained hint channels keeps the checkpoint's weights for its
    first input channels, zeros for the new ones."""
    own = model.state_dict()
    state = dict(state_dict)
    widened = []
    for key, value in state_dict.items():
        target = own.get(key)
        if (target is not None and target.ndim == value.ndim >= 2 and target.shape[0] == value.shape[0]
                and target.shape[2:] == value.shape[2:] and target.shape[1] > value.shape[1]
                and model.config.guidance == 'hints'):
            padded = torch.zeros_like(target)
            padded[:, :value.shape[1]] = value
            state[key] = padded
            widened.append(key)
    missing, unexpected = model.load_state_dict(state, strict=False)
    new_parts = ('upsampler.', 'coarse.aggregation.hint_conv.', 'coarse.hint_gain', 'refinement.hint_gain', 'trust.')
    foreign = [key for key in missing if not key.startswith(new_parts)] + list(unexpected)
    if foreign:
        raise RuntimeError(f'keys that do not match: {", ".join(foreign[:6])}')


@dataclass
class _Progress:
    epoch: int = 0          # epochs completed
    step: int = 0
    best_mae: float = math.inf


class Trainer:
    """Runs the schedule; DDP when started by torchrun (gloo on CPU, nccl on GPU), rank 0 writes.

    ``state.pt`` (weights, optimiser, scheduler, progress) is written after every epoch;
    ``resume=`` continues from it exactly (epoch granularity: crops, shuffles and jitter are
    functions of (seed, epoch, index), not of hidden state).
    """

    def __init__(self, config: TrainConfig, out_dir: str | Path, *, resume: str | Path | None = None):
        self.config = config
        self.out_dir = Path(out_dir)
        run = config.run
        self.world_size = int(os.environ.get('WORLD_SIZE', '1'))
        self.rank = int(os.environ.get('RANK', '0'))
        if self.world_size > 1 and config.model.guidance == 'hints':
            # The trust head runs outside DDP's forward, so its gradients would not be reduced.
            raise ConfigError('a guided network (model.guidance: hints) trains in one process, not under torchrun')
        if self.world_size > 1 and not dist.is_initialized():
            dist.init_process_group('nccl' if run.device.startswith('cuda') else 'gloo')
        self.is_main = self.rank == 0
        if self.is_main:
            self.out_dir.mkdir(parents=True, exist_ok=True)
        torch.manual_seed(run.seed)
        if run.threads:
            torch.set_num_threads(run.threads)
        device = run.device
        if device.startswith('cuda') and self.world_size > 1:
            device = f'cuda:{int(os.environ.get("LOCAL_RANK", "0"))}'
        self.device = torch.device(device)
        self.model = DDLNet(config.model).to(self.device)
        if run.init_checkpoint:
            initial, _ = load_checkpoint(run.init_checkpoint)
            try:
                load_initial_weights(self.model, initial.state_dict())
            except RuntimeError as error:
                raise CheckpointError(f'run.init_checkpoint {run.init_checkpoint} does not fit the model: '
                                      f'{str(error).splitlines()[0]}') from error
        if self.world_size > 1 and self.is_main:
            build_frames(config.data)          # rank 0 renders the cache, the others wait
        if self.world_size > 1:
            dist.barrier()
        train_frames, self.val_frames = build_frames(config.data)
        self.dataset = CroppedPairs(train_frames, crop=config.data.crop, seed=run.seed,
                                    augmentation=config.data.augmentation,
                                    depth_range=(config.model.min_depth, config.model.max_depth),
                                    hints=config.hints)
        opt = config.optimizer
        if opt.name == 'sgd':
            self.optimiser: torch.optim.Optimizer = torch.optim.SGD(
                self.model.parameters(), lr=opt.lr, momentum=opt.momentum, weight_decay=opt.weight_decay)
        else:
            self.optimiser = torch.optim.Adam(self.model.parameters(), lr=opt.lr,
                                              weight_decay=opt.weight_decay)
        self.scheduler = torch.optim.lr_scheduler.CosineAnnealingLR(
            self.optimiser, T_max=opt.cosine_t_max, eta_min=opt.eta_min)
        schedule = config.schedule
        per_rank = math.ceil(len(self.dataset) / self.world_size)
        self.steps_per_epoch = schedule.steps_per_epoch or max(1, per_rank // schedule.batch_size)
        self.progress = _Progress()
        if resume is not None:
            self._load_state(Path(resume))

    # --- state ---------------------------------------------------------------------------------
    def _state(self) -> dict[str, Any]:
        return {'model': self.model.state_dict(), 'optimiser': self.optimiser.state_dict(),
                'scheduler': self.scheduler.state_dict(), 'epoch': self.progress.epoch,
                'step': self.progress.step, 'best_mae': self.progress.best_mae,
                'config': self.config.to_dict()}

    def _load_state(self, path: Path) -> None:
        try:
            state = torch.load(path, map_location=self.device, weights_only=True)
            self.model.load_state_dict(state['model'])
            self.optimiser.load_state_dict(state['optimiser'])
            self.scheduler.load_state_dict(state['scheduler'])
        except (OSError, RuntimeError, KeyError, pickle.UnpicklingError) as error:
            raise CheckpointError(f'cannot resume from {path}: {error}') from error
        if state.get('config', {}).get('model') != self.config.model.to_dict():
            raise CheckpointError(f'{path} was trained with another model config')
        self.progress = _Progress(epoch=int(state['epoch']), step=int(state['step']),
                                  best_mae=float(state['best_mae']))

    def _save(self, name: str, metrics: DepthMetrics | None, wall: float) -> Path:
        metadata: dict[str, Any] = {
            'epoch': self.progress.epoch, 'step': self.progress.step,
            'phase': self.phase_of(max(self.progress.epoch - 1, 0)), 'wall_seconds': round(wall, 1),
            'hardware': f'{platform.processor() or platform.machine()}, {torch.get_num_threads()} threads, '
                        f'{self.device} x {self.world_size}', 'train_config': self.config.to_dict()}
        if metrics is not None:
            metadata['val_mae'] = metrics.mae
            metadata['val_pmae'] = list(metrics.pmae)
        return save_checkpoint(self.out_dir / name, self.model, metadata=metadata)

    # --- schedule ------------------------------------------------------------------------------
    def phase_of(self, epoch: int) -> int:
        first, second, _ = self.config.schedule.phases
        return 1 if epoch < first else 2 if epoch < first + second else 3

    def _batches(self, epoch: int) -> Iterator[dict[str, torch.Tensor]]:
        seed = self.config.run.seed * 1000 + epoch
        self.dataset.set_epoch(epoch)
        batch_size = self.config.schedule.batch_size
        while True:
            if self.world_size > 1:
                sampler: DistributedSampler[dict[str, torch.Tensor]] = DistributedSampler(
                    self.dataset, num_replicas=self.world_size, rank=self.rank, shuffle=True, seed=seed,
                    drop_last=True)
                loader = DataLoader(self.dataset, batch_size=batch_size, sampler=sampler, drop_last=True)
            else:
                generator = torch.Generator().manual_seed(seed)
                loader = DataLoader(self.dataset, batch_size=batch_size, shuffle=True, generator=generator,
                                    drop_last=True)
            yield from loader
            seed += 7919     # another pass within the same epoch: another order

    def run(self, *, max_epochs: int | None = None) -> DepthMetrics | None:
        """Train to the end of the schedule (or only the next ``max_epochs`` epochs)."""
        config = self.config
        total_epochs = sum(config.schedule.phases)
        deadline = time.perf_counter() + config.run.max_minutes * 60 if config.run.max_minutes else math.inf
        started = time.perf_counter()
        metrics: DepthMetrics | None = None
        log_file = None
        if self.is_main:
            log_path = self.out_dir / 'log.csv'
            fresh = self.progress.epoch == 0 or not log_path.exists()
            log_file = log_path.open('w' if fresh else 'a', newline='')
        log = csv.writer(log_file) if log_file is not None else None
        self._tensorboard = _tensorboard(self.out_dir) if self.is_main else None
        if log is not None and self.progress.epoch == 0:
            log.writerow(['epoch', 'step', 'phase', 'lr', 'loss_final', 'loss_coarse', 'val_mae', 'seconds'])
        try:
            end = total_epochs if max_epochs is None else min(total_epochs, self.progress.epoch + max_epochs)
            for epoch in range(self.progress.epoch, end):
                phase = self.phase_of(epoch)
                set_phase(self.model, phase)
                self.model.train()
                # DDP is (re)built per epoch: which parameters train changes between phases.
                network: torch.nn.Module = self.model
                if self.world_size > 1:
                    network = DistributedDataParallel(self.model)
                stop = self._train_epoch(network, epoch, phase, total_epochs, started, deadline, log, log_file)
                self.scheduler.step()
                self.progress.epoch = epoch + 1
                last = stop or epoch + 1 == total_epochs
                if self.is_main:
                    if len(self.val_frames) and ((epoch + 1) % config.run.val_every_epochs == 0 or last):
                        metrics = evaluate(self.model, self.val_frames)
                        elapsed = time.perf_counter() - started
                        print(f'validation after epoch {epoch + 1}: MAE {metrics.mae:.3f} m, PMAE '
                              + ' '.join(f'{v:.2f}' for v in metrics.pmae), flush=True)
                        assert log is not None and log_file is not None
                        log.writerow([epoch + 1, self.progress.step, phase, '', '', '', metrics.mae, round(elapsed, 1)])
                        log_file.flush()
                        if self._tensorboard is not None:
                            self._tensorboard.add_scalar('val/mae', metrics.mae, self.progress.step)
                        if metrics.mae < self.progress.best_mae:
                            self.progress.best_mae = metrics.mae
                            self._save('best.pt', metrics, elapsed)
                    self._save('last.pt', metrics, time.perf_counter() - started)
                    tmp = self.out_dir / 'state.pt.tmp'
                    torch.save(self._state(), tmp)
                    tmp.replace(self.out_dir / 'state.pt')
                if self.world_size > 1:
                    dist.barrier()
                if stop:
                    if self.is_main:
                        print(f'time budget of {config.run.max_minutes} min reached after epoch {epoch + 1}',
                              flush=True)
                    break
        finally:
            if log_file is not None:
                log_file.close()
            if self._tensorboard is not None:
                self._tensorboard.close()
        return metrics

    def _train_epoch(self, network: torch.nn.Module, epoch: int, phase: int, total_epochs: int,
                     started: float, deadline: float, log: Any, log_file: Any) -> bool:
        """One epoch of steps; True when the time budget ran out (all ranks agree)."""
        config = self.config
        running = [0.0, 0.0, 0]
        batches = self._batches(epoch)
        for _ in range(self.steps_per_epoch):
            batch = network_batch(next(batches), self.device)
            low, high = batch['depth_range'][:, 0], batch['depth_range'][:, 1]
            planes = make_depth_planes(low, high, config.model.num_planes, sampling=config.model.plane_sampling,
                                       focal_baseline=batch['focal_baseline'])
            out = network(batch['left'], batch['right'], batch['focal_baseline'], batch['cx_offset'], planes,
                          batch.get('hint_depth'), batch.get('hint_confidence'))
            # L1 in metres: a 0.5-5 m sample would weigh ~1/20 of a 1-80 m one, so each sample's
            # errors are weighed by the config's span over its own (1 for the config's range).
            weight = None
            if config.model.supervision == 'depth':
                weight = ((config.model.max_depth - config.model.min_depth) / (high - low)).clamp(max=50.0)
            final, coarse = stage_losses(out, batch['depth'], supervision=config.model.supervision,
                                         focal_baseline=batch['focal_baseline'], min_depth=low, max_depth=high,
                                         sample_weight=weight)
            total = final + coarse
            if self.model.guided and 'hint_depth' in batch:
                trust = self.model.hint_trust(batch['left'], out, batch['hint_depth'], batch['hint_confidence'],
                                              batch['focal_baseline'])
                mixed, trust_bce = hint_trust_losses(out.depth, trust, batch['hint_depth'], batch['depth'],
                                                     min_depth=low, max_depth=high,
                                                     focal_baseline=batch['focal_baseline'], sample_weight=weight)
                total = total + mixed + config.loss.trust_weight * trust_bce
                if config.loss.hole_weight:
                    total = total + config.loss.hole_weight * hole_loss(
                        out.depth, batch['hint_depth'], batch['hint_confidence'], batch['depth'],
                        min_depth=low, max_depth=high, sample_weight=weight)
            terms = config.loss
            if (terms.uncertainty_weight or terms.unknown_weight) and phase >= 2:   # SU is learned from phase 2
                likelihood, unknown = uncertainty_loss(out, batch['depth'], min_depth=low, max_depth=high)
                total = total + terms.uncertainty_weight * likelihood + terms.unknown_weight * unknown
            self.optimiser.zero_grad(set_to_none=True)
            total.backward()
            self.optimiser.step()
            self.progress.step += 1
            running[0] += final.item()
            running[1] += coarse.item()
            running[2] += 1
            if self.is_main and self.progress.step % config.run.log_every_steps == 0:
                elapsed = time.perf_counter() - started
                lr = self.scheduler.get_last_lr()[0]
                print(f'epoch {epoch + 1}/{total_epochs} phase {phase} step {self.progress.step} '
                      f'loss {running[0] / running[2]:.3f} (coarse {running[1] / running[2]:.3f}) '
                      f'lr {lr:.2e} {elapsed / 60:.1f} min', flush=True)
                log.writerow([epoch + 1, self.progress.step, phase, lr, running[0] / running[2],
                              running[1] / running[2], '', round(elapsed, 1)])
                if self._tensorboard is not None:
                    self._tensorboard.add_scalar('train/loss_final', running[0] / running[2], self.progress.step)
                    self._tensorboard.add_scalar('train/lr', lr, self.progress.step)
                log_file.flush()
                running = [0.0, 0.0, 0]
            out_of_time = torch.tensor([float(time.perf_counter() > deadline)])
            if self.world_size > 1:
                dist.all_reduce(out_of_time, op=dist.ReduceOp.MAX)
            if out_of_time.item():
                return True
        return False
