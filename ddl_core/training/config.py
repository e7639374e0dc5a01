"""Training configuration: frozen dataclasses loaded from one YAML file, validated once."""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

from ddl_core.config import DDLConfig, load_yaml_config
from ddl_core.data.datasets import HintSampling
from ddl_core.data.sources import SOURCE_FIELDS, missing_fields
from ddl_core.data.synthetic import CAMERAS
from ddl_core.errors import ConfigError

__all__ = ['DataConfig', 'LossConfig', 'OptimizerConfig', 'RunConfig', 'ScheduleConfig', 'TrainConfig',
           'load_train_config']

T = TypeVar('T')


@dataclass(frozen=True)
class DataConfig:
    kind: str = 'synthetic'                  # synthetic | drivingstereo | sceneflow | folder
    # synthetic: pairs rendered (once) into cache_dir, by seed
    cache_dir: str = 'out/cache/synthetic_drivingstereo_half'
    camera: str = 'drivingstereo_half'       # drivingstereo_half | sceneflow
    train_first_seed: int = 0
    train_count: int = 800
    val_first_seed: int = 1_000_000          # never overlaps training seeds
    val_count: int = 16                      # real data: the last val_count frames are held out
    # synthetic, domain randomisation: photo textures from photo_dir (a folder of JPEG/PNG/WebP,
    # e.g. /usr/share/wallpapers from Debian's plasma-workspace-wallpapers), on photo_street_count
    # streets (seeds from train_first_seed) and object_count FlyingThings-style scenes, each with
    # its own random camera and depth range (ddl_core.data.objects).
    photo_dir: str = ''
    photo_street_count: int = 0
    hazard_street_count: int = 0             # street_hazard pairs (skies, repeating road, textureless)
    object_count: int = 0
    augmentation: str = 'basic'              # none | basic | strong (per-view photometric)
    # drivingstereo / sceneflow / folder: explicit folders
    left_dir: str = ''
    right_dir: str = ''
    depth_dir: str = ''                      # drivingstereo, folder
    disparity_dir: str = ''                  # sceneflow (PFM)
    calibration: str = ''                    # drivingstereo: the sequence's calibration file
    camera_file: str = ''                    # folder: camera YAML
    crop: tuple[int, int] = (256, 512)       # (height, width), the paper's
    render_workers: int = 2

    def __post_init__(self) -> None:
        if self.kind != 'synthetic' and self.kind not in SOURCE_FIELDS:
            raise ConfigError(f'data.kind must be one of synthetic, {", ".join(SOURCE_FIELDS)}, got {self.kind!r}')
        missing = [] if self.kind == 'synthetic' else missing_fields(self.kind, vars(self))
        if missing:
            raise ConfigError(f'data.kind {self.kind} needs data.{", data.".join(missing)}')
        if self.camera not in CAMERAS:
            raise ConfigError(f'data.camera must be one of {", ".join(CAMERAS)}, got {self.camera!r}')
        object.__setattr__(self, 'crop', tuple(self.crop))
        if len(self.crop) != 2 or min(self.crop) <= 0:
            raise ConfigError(f'data.crop must be [height, width] > 0, got {self.crop}')
        counts = (self.train_count, self.val_count, self.photo_street_count, self.hazard_street_count,
                  self.object_count)
        if min(counts) < 0:
            raise ConfigError('data.train_count, photo_street_count, hazard_street_count, object_count and '
                              'val_count must be >= 0')
        if self.kind == 'synthetic' and sum(counts) - self.val_count == 0:
            raise ConfigError('data: no training pairs (train_count + photo_street_count + hazard_street_count '
                              '+ object_count = 0)')
        for name in ('photo_street_count', 'hazard_street_count'):
            if getattr(self, name) and not self.photo_dir:
                raise ConfigError(f'data.{name} needs data.photo_dir (a folder of photos)')
        if self.augmentation not in ('none', 'basic', 'strong'):
            raise ConfigError(f'data.augmentation must be none, basic or strong, got {self.augmentation!r}')
        if self.val_first_seed < self.train_first_seed + self.train_count and \
                self.val_first_seed + self.val_count > self.train_first_seed:
            raise ConfigError('data: validation seeds overlap training seeds')


@dataclass(frozen=True)
class ScheduleConfig:
    phases: tuple[int, int, int] = (20, 5, 15)   # epochs: fixed SU/FU; + SU; all (paper, DrivingStereo)
    steps_per_epoch: int = 0                     # 0: one pass over the training set
    batch_size: int = 2

    def __post_init__(self) -> None:
        object.__setattr__(self, 'phases', tuple(self.phases))
        if len(self.phases) != 3 or min(self.phases) < 0 or sum(self.phases) == 0:
            raise ConfigError(f'schedule.phases must be 3 epoch counts >= 0, got {self.phases}')
        if self.steps_per_epoch < 0 or self.batch_size <= 0:
            raise ConfigError('schedule.steps_per_epoch must be >= 0 and batch_size > 0')


@dataclass(frozen=True)
class OptimizerConfig:
    name: str = 'sgd'              # sgd (paper: momentum 0.8) | adam
    lr: float = 1e-3
    momentum: float = 0.8
    weight_decay: float = 0.0
    cosine_t_max: int = 5          # epochs (paper)
    eta_min: float = 4e-8          # paper

    def __post_init__(self) -> None:
        if self.name not in ('sgd', 'adam'):
            raise ConfigError(f"optimizer.name must be 'sgd' or 'adam', got {self.name!r}")
        if not self.lr > 0 or self.cosine_t_max <= 0:
            raise ConfigError('optimizer.lr and optimizer.cosine_t_max must be > 0')


@dataclass(frozen=True)
class LossConfig:
    """Terms beside the paper's L1 on both stages (0 = off, the paper)."""

    uncertainty_weight: float = 0.0   # Laplace NLL of the error under SU (SU learns to be calibrated)
    unknown_weight: float = 0.0       # pushes SU up to the range's span where no depth exists (sky)
    trust_weight: float = 0.5         # guided networks: BCE of the hint trust (is the hint nearer the truth?)
    hole_weight: float = 0.0          # guided networks: extra L1 where no hint is (what the network alone completes)

    def __post_init__(self) -> None:
        if min(self.uncertainty_weight, self.unknown_weight, self.trust_weight, self.hole_weight) < 0:
            raise ConfigError('loss weights must be >= 0')


@dataclass(frozen=True)
class RunConfig:
    seed: int = 0
    device: str = 'cpu'
    threads: int = 0               # 0: torch's default
    max_minutes: float = 0.0       # 0: no limit; else stop (and save) after this wall time
    val_every_epochs: int = 5
    log_every_steps: int = 20
    init_checkpoint: str = ''      # start from these weights (fine-tuning); the architecture must match

    def __post_init__(self) -> None:
        if self.max_minutes < 0 or self.val_every_epochs <= 0 or self.log_every_steps <= 0:
            raise ConfigError('run.max_minutes >= 0, run.val_every_epochs > 0, run.log_every_steps > 0')


@dataclass(frozen=True)
class TrainConfig:
    model: DDLConfig = field(default_factory=DDLConfig)
    data: DataConfig = field(default_factory=DataConfig)
    schedule: ScheduleConfig = field(default_factory=ScheduleConfig)
    optimizer: OptimizerConfig = field(default_factory=OptimizerConfig)
    run: RunConfig = field(default_factory=RunConfig)
    loss: LossConfig = field(default_factory=LossConfig)
    hints: HintSampling = field(default_factory=HintSampling)

    def __post_init__(self) -> None:
        if self.hints.active and self.model.guidance != 'hints':
            raise ConfigError("hints: training with hints needs model.guidance: hints")

    def to_dict(self) -> dict[str, Any]:
        sections = ('data', 'schedule', 'optimizer', 'run', 'loss', 'hints')
        out = {name: dataclasses.asdict(getattr(self, name)) for name in sections}
        for section in out.values():
            for key, value in section.items():
                if isinstance(value, tuple):
                    section[key] = list(value)
        return {'model': self.model.to_dict(), **out}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TrainConfig:
        if not isinstance(data, dict):
            raise ConfigError('a training config must be a mapping')
        unknown = sorted(set(data) - {'model', 'data', 'schedule', 'optimizer', 'run', 'loss', 'hints'})
        if unknown:
            raise ConfigError(f'unknown training config sections: {", ".join(unknown)}')
        return cls(model=DDLConfig.from_dict(data.get('model') or {}),
                   data=_section(DataConfig, data, 'data'),
                   schedule=_section(ScheduleConfig, data, 'schedule'),
                   optimizer=_section(OptimizerConfig, data, 'optimizer'),
                   run=_section(RunConfig, data, 'run'),
                   loss=_section(LossConfig, data, 'loss'),
                   hints=_section(HintSampling, data, 'hints'))


def _section(kind: type[T], data: dict[str, Any], name: str) -> T:
    values = data.get(name) or {}
    if not isinstance(values, dict):
        raise ConfigError(f'{name} must be a mapping')
    known = {f.name for f in dataclasses.fields(kind)}  # type: ignore[arg-type]
    unknown = sorted(set(values) - known)
    if unknown:
        raise ConfigError(f'unknown keys in {name}: {", ".join(unknown)}')
    try:
        return kind(**values)
    except TypeError as error:
        raise ConfigError(f'{name}: {error}') from error


def load_train_config(path: str | Path) -> TrainConfig:
    return load_yaml_config(path, TrainConfig.from_dict, what='training config')
