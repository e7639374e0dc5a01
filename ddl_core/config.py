"""DDL-Net configuration: a frozen dataclass, validated once, loadable from YAML.

Architecture fields (widths, depths) are baked into the weights. ``min_depth``, ``max_depth`` and
``num_planes`` are only the defaults of the cost volume: the network takes its depth planes as an
input, so they may be changed at run time without retraining (accuracy is best near the trained
values).
"""
from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Literal, TypeVar

import yaml

from ddl_core.errors import ConfigError

__all__ = ['PRESETS', 'DDLConfig', 'load_config', 'load_yaml_config', 'preset']

T = TypeVar('T')

PlaneSamplingMode = Literal['depth', 'disparity']
RefinementMode = Literal['gu', 'fixed-su', 'none']
SupervisionMode = Literal['depth', 'disparity']


@dataclass(frozen=True)
class DDLConfig:
    """Everything that defines a DDL-Net; see the paper, Sec. 3, for the names."""

    # Feature extraction (PSMNet-style ResNet).
    first_conv_channels: int = 32
    first_conv_layers: int = 3
    first_conv_stride: int = 1             # 2: nothing runs at full resolution; f_c at 1/8
    layer_channels: tuple[int, int, int, int] = (32, 64, 128, 128)
    layer_blocks: tuple[int, int, int, int] = (3, 16, 3, 3)
    coarse_feature_channels: int = 32      # f_c, at 1/cost_volume_stride resolution
    fine_feature_channels: int = 32        # f_o, at 1/refinement_stride (C of the similarity volume)
    # Coarse depth estimation.
    aggregation_channels: int = 32
    aggregation_blocks: int = 1            # residual 3-D conv pairs before the hourglasses
    hourglasses: int = 3
    # Adaptive-grained depth refinement.
    uncertainty_channels: int = 32         # width of the SU and FU layers (3 2D convs each)
    refinement_stride: int = 1             # AGDR at full (1, the paper), 1/2 or 1/4 resolution
    fixed_scale_uncertainty: float = 5.0   # SU when not learned: metres (depth) or px (disparity)
    # Depth from 1/refinement_stride to full size: 'bilinear', or 'convex' (learned per-pixel
    # weights over 3x3 coarse neighbours, RAFT-style; sharp depth edges). No effect at stride 1.
    upsampling: Literal['bilinear', 'convex'] = 'bilinear'
    # Features before matching: 'l2' divides each pixel's feature vector by its norm (times sqrt(C)),
    # a parameter-free normalisation (AdaStereo, CVPR 2021) so the cost does not depend on the
    # contrast or colour statistics of one domain; 'none' as in the paper.
    feature_normalisation: Literal['none', 'l2'] = 'none'
    # Guided DDL-Net: 'hints' takes depth hints (SGBM on the same pair, a LiDAR) into the depth planes
    # and AGDR (ddl_core.model.guidance); the same weights run without hints. 'none': the paper.
    guidance: Literal['none', 'hints'] = 'none'
    # Cost volume defaults (runtime inputs, not weights).
    min_depth: float = 1.0
    max_depth: float = 80.0
    num_planes: int = 48
    # Ablation variants.
    plane_sampling: PlaneSamplingMode = 'depth'
    refinement: RefinementMode = 'gu'
    supervision: SupervisionMode = 'depth'
    name: str = field(default='custom', compare=False)

    def __post_init__(self) -> None:
        for item in fields(self):
            value = getattr(self, item.name)
            if item.name in ('layer_channels', 'layer_blocks'):
                if isinstance(value, list):
                    object.__setattr__(self, item.name, tuple(value))
                    value = tuple(value)
                if (not isinstance(value, tuple) or len(value) != 4
                        or not all(isinstance(v, int) and v > 0 for v in value)):
                    raise ConfigError(f'{item.name} must be 4 positive integers, got {value!r}')
            elif item.type == 'int':
                lowest = 0 if item.name in ('hourglasses', 'aggregation_blocks') else 1
                if not isinstance(value, int) or isinstance(value, bool) or value < lowest:
                    raise ConfigError(f'{item.name} must be an integer >= {lowest}, got {value!r}')
        choices = {'plane_sampling': ('depth', 'disparity'), 'refinement': ('gu', 'fixed-su', 'none'),
                   'supervision': ('depth', 'disparity'), 'feature_normalisation': ('none', 'l2'),
                   'upsampling': ('bilinear', 'convex'), 'guidance': ('none', 'hints')}
        for key, allowed in choices.items():
            if getattr(self, key) not in allowed:
                raise ConfigError(f'{key} must be one of {allowed}, got {getattr(self, key)!r}')
        if self.first_conv_stride not in (1, 2):
            raise ConfigError(f'first_conv_stride must be 1 or 2, got {self.first_conv_stride}')
        if self.refinement_stride not in (1, 2, 4) or self.refinement_stride < self.first_conv_stride:
            raise ConfigError(f'refinement_stride must be 1, 2 or 4 and >= first_conv_stride '
                              f'({self.first_conv_stride}), got {self.refinement_stride}')
        if self.first_conv_layers < 1:
            raise ConfigError('first_conv_layers must be >= 1')
        if not (0 < self.min_depth < self.max_depth):
            raise ConfigError(
                f'need 0 < min_depth < max_depth, got min_depth={self.min_depth}, max_depth={self.max_depth}')
        if self.num_planes < 2:
            raise ConfigError(f'num_planes must be >= 2, got {self.num_planes}')
        if not self.fixed_scale_uncertainty > 0:
            raise ConfigError(f'fixed_scale_uncertainty must be > 0, got {self.fixed_scale_uncertainty}')

    @property
    def cost_volume_stride(self) -> int:
        """Input pixels per f_c pixel (the cost volume's resolution): 4, or 8 with a strided first conv."""
        return 4 * self.first_conv_stride

    @property
    def size_multiple(self) -> int:
        """Network inputs must be a multiple of this (f_c stride times the hourglass's two 2x levels)."""
        return 4 * self.cost_volume_stride

    # --- (de)serialisation ----------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        data = dataclasses.asdict(self)
        data['layer_channels'] = list(self.layer_channels)
        data['layer_blocks'] = list(self.layer_blocks)
        return data

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> DDLConfig:
        """Build from a mapping; ``preset: NAME`` starts from a preset; unknown keys are an error."""
        if not isinstance(data, dict):
            raise ConfigError(f'a model config must be a mapping, got {type(data).__name__}')
        values = dict(data)
        base: dict[str, Any] = {}
        if 'preset' in values:
            base = preset(str(values.pop('preset'))).to_dict()
        known = {item.name for item in fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise ConfigError(f'unknown model config keys: {", ".join(unknown)}')
        base.update(values)
        for key in ('min_depth', 'max_depth', 'fixed_scale_uncertainty'):
            if key in base and isinstance(base[key], int) and not isinstance(base[key], bool):
                base[key] = float(base[key])
        try:
            return cls(**base)
        except TypeError as error:
            raise ConfigError(str(error)) from error

    def replace(self, **changes: Any) -> DDLConfig:
        return dataclasses.replace(self, **changes)


PRESETS: dict[str, DDLConfig] = {
    # The paper's widths (PSMNet backbone, 32-channel f_c / f_o, three hourglasses).
    'paper': DDLConfig(name='paper'),
    # Small enough for a 2-core CPU (~4x OpenCV SGBM-128 at 881x400): narrow widths, a strided
    # first conv (cost volume at 1/8), one hourglass and no residual pair, 24 planes, AGDR at 1/4.
    'fast': DDLConfig(
        name='fast', first_conv_channels=8, first_conv_layers=2, first_conv_stride=2,
        layer_channels=(16, 24, 32, 32), layer_blocks=(1, 2, 1, 1),
        coarse_feature_channels=8, fine_feature_channels=8, aggregation_channels=8,
        aggregation_blocks=0, hourglasses=1, uncertainty_channels=8, refinement_stride=4,
        num_planes=24),
}


def preset(name: str) -> DDLConfig:
    """A named preset (``paper`` or ``fast``)."""
    try:
        return PRESETS[name]
    except KeyError:
        raise ConfigError(f'unknown preset {name!r}; choose from {", ".join(PRESETS)}') from None


def load_yaml_config(path: str | Path, build: Callable[[Any], T], *, what: str) -> T:
    """``build`` the parsed YAML file; every failure is a ConfigError naming the file."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as error:
        raise ConfigError(f'cannot read {what} {path}: {error}') from error
    try:
        return build(data)
    except ConfigError as error:
        raise ConfigError(f'{path}: {error}') from error


def load_config(path: str | Path) -> DDLConfig:
    """Load a model config YAML file (a mapping of DDLConfig fields, optionally ``preset:``)."""
    return load_yaml_config(path, DDLConfig.from_dict, what='model config')
