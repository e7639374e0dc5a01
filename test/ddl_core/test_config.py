"""DDLConfig: validation names the field; strides derive the resolutions the network really has."""
from __future__ import annotations

import pytest
import torch

from ddl_core.config import DDLConfig, preset
from ddl_core.errors import ConfigError
from ddl_core.model.features import FeatureExtraction


@pytest.mark.parametrize(('changes', 'field'), [
    ({'first_conv_stride': 3}, 'first_conv_stride'),
    ({'refinement_stride': 8}, 'refinement_stride'),
    ({'first_conv_stride': 2, 'refinement_stride': 1}, 'refinement_stride'),
    ({'aggregation_blocks': -1}, 'aggregation_blocks'),
    ({'num_planes': 1}, 'num_planes'),
    ({'min_depth': 5.0, 'max_depth': 2.0}, 'min_depth'),
])
def test_invalid_values_name_the_field(changes: dict[str, object], field: str) -> None:
    with pytest.raises(ConfigError, match=field):
        DDLConfig(**changes)  # type: ignore[arg-type]


def test_unknown_yaml_keys_are_refused() -> None:
    with pytest.raises(ConfigError, match='planes_count'):
        DDLConfig.from_dict({'preset': 'fast', 'planes_count': 3})


def test_dict_round_trip_keeps_every_field() -> None:
    config = preset('fast').replace(num_planes=40)
    assert DDLConfig.from_dict(config.to_dict()) == config


@pytest.mark.parametrize(('name', 'cost_volume_stride', 'fine_stride', 'multiple'),
                         [('paper', 4, 1, 16), ('fast', 8, 4, 32)])
def test_feature_resolutions_follow_the_strides(name: str, cost_volume_stride: int, fine_stride: int,
                                                multiple: int) -> None:
    config = preset(name).replace(layer_blocks=(1, 1, 1, 1))   # resolutions do not depend on depth
    assert config.cost_volume_stride == cost_volume_stride and config.size_multiple == multiple
    height, width = 2 * multiple, 3 * multiple
    with torch.no_grad():
        coarse, fine = FeatureExtraction(config).eval()(torch.zeros(1, 3, height, width))
    assert coarse.shape[-2:] == (height // cost_volume_stride, width // cost_volume_stride)
    assert fine.shape[-2:] == (height // fine_stride, width // fine_stride)
