"""Parameter validation of the node, in-process (no second process needed)."""
from __future__ import annotations

from pathlib import Path

import pytest
import rclpy
import torch
from rclpy.context import Context
from rclpy.parameter import Parameter

from ddl_core.checkpoint import save_checkpoint
from ddl_core.config import preset
from ddl_core.model import DDLNet
from ddl_ros.stereo_depth_node import StereoDepthNode


@pytest.fixture()
def context():
    ctx = Context()
    rclpy.init(context=ctx)
    yield ctx
    rclpy.try_shutdown(context=ctx)


@pytest.fixture(scope='module')
def checkpoint(tmp_path_factory) -> Path:
    torch.manual_seed(0)
    return save_checkpoint(tmp_path_factory.mktemp('ckpt') / 'tiny.pt', DDLNet(preset('fast').replace(num_planes=8)))


def make_node(context: Context, checkpoint: Path, **overrides) -> StereoDepthNode:
    parameters = [Parameter('checkpoint', value=str(checkpoint))]
    parameters += [Parameter(name, value=value) for name, value in overrides.items()]
    return StereoDepthNode(context=context, parameter_overrides=parameters)


def test_invalid_start_up_values_name_the_parameter(context: Context, checkpoint: Path) -> None:
    with pytest.raises(ValueError, match='depth_encoding'):
        make_node(context, checkpoint, depth_encoding='8UC1')
    with pytest.raises(ValueError, match='min_depth'):
        make_node(context, checkpoint, min_depth=50.0, max_depth=10.0)


def test_runtime_changes_are_validated_and_applied(context: Context, checkpoint: Path) -> None:
    node = make_node(context, checkpoint)
    try:
        assert node.estimator.num_planes == 8           # 0 = the checkpoint's plane count
        result = node.set_parameters([Parameter('min_depth', value=100.0)])[0]
        assert not result.successful and 'min_depth' in result.reason
        assert node.estimator.min_depth == 1.0
        ok = node.set_parameters([Parameter('max_depth', value=40.0), Parameter('num_planes', value=16),
                                  Parameter('uncertainty_threshold', value=2.5)])
        assert all(r.successful for r in ok)
        assert (node.estimator.max_depth, node.estimator.num_planes) == (40.0, 16)
        assert node.estimator.max_scale_uncertainty == 2.5
        read_only = node.set_parameters([Parameter('input_scale', value=0.5)])[0]
        assert not read_only.successful                 # needs a restart
    finally:
        node.shutdown()
        node.destroy_node()
