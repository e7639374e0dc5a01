"""ddl-ros: parameters, lifecycle and diagnostics of a running node over rclpy services (no ros2cli)."""
from __future__ import annotations

import threading
from collections.abc import Iterator
from pathlib import Path

import pytest
import rclpy
import torch
import yaml
from rclpy.context import Context
from rclpy.executors import MultiThreadedExecutor
from rclpy.parameter import Parameter

from ddl_core.checkpoint import save_checkpoint
from ddl_core.config import preset
from ddl_core.model import DDLNet
from ddl_ros.ros_cli import dump_parameters, main, parse_value
from ddl_ros.stereo_depth_node import StereoDepthLifecycleNode, StereoDepthNode

pytestmark = pytest.mark.integration


@pytest.fixture(scope='module')
def checkpoint(tmp_path_factory) -> Path:
    torch.manual_seed(0)
    return save_checkpoint(tmp_path_factory.mktemp('ckpt') / 'tiny.pt', DDLNet(preset('fast').replace(num_planes=8)))


class Running:
    """Nodes spun by an executor in a thread of their own context (the CLI has its own)."""

    def __init__(self) -> None:
        self.context = Context()
        rclpy.init(context=self.context)
        self.executor = MultiThreadedExecutor(num_threads=2, context=self.context)
        self.nodes: list = []
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def add(self, node):  # type: ignore[no-untyped-def]
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def close(self) -> None:
        self.executor.shutdown()
        for node in self.nodes:
            node.shutdown()
            node.destroy_node()
        rclpy.try_shutdown(context=self.context)
        self.thread.join(timeout=10)


@pytest.fixture()
def running() -> Iterator[Running]:
    graph = Running()
    try:
        yield graph
    finally:
        graph.close()


def cli(capsys, *argv: str, timeout: float = 20) -> tuple[int, str, str]:  # type: ignore[no-untyped-def]
    code = main(['--timeout', str(timeout), *argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_param_get_set_and_a_dump_that_loads_back(running: Running, checkpoint: Path, capsys, tmp_path: Path) -> None:
    node = running.add(StereoDepthNode(context=running.context, cli_args=['--ros-args', '-r', '__node:=cli_depth'],
                                       parameter_overrides=[Parameter('checkpoint', value=str(checkpoint))]))
    assert cli(capsys, 'param', 'get', 'cli_depth', 'max_depth')[1].strip() == 'max_depth: 80.0'
    code, out, _ = cli(capsys, 'param', 'set', 'cli_depth', 'max_depth', '40')     # an int for a double
    assert code == 0 and node.estimator.max_depth == 40.0
    code, _, err = cli(capsys, 'param', 'set', '/cli_depth', 'min_depth', '100')
    assert code == 1 and 'min_depth' in err and len(err.strip().splitlines()) == 1
    assert node.estimator.min_depth == 1.0
    code, out, _ = cli(capsys, 'param', 'list', 'cli_depth')
    assert code == 0 and {'max_depth', 'start_type_description_service', 'use_sim_time'} <= set(out.split())
    dump = tmp_path / 'p.yaml'
    assert cli(capsys, 'param', 'dump', 'cli_depth', '--output', str(dump))[0] == 0
    loaded = yaml.safe_load(dump.read_text())['/cli_depth']['ros__parameters']
    assert loaded['max_depth'] == 40.0 and loaded['start_type_description_service'] is True
    again = running.add(StereoDepthNode(context=running.context,
                                        cli_args=['--ros-args', '-r', '__node:=cli_depth', '--params-file', str(dump)]))
    assert again.unknown_parameters == [] and again.estimator.max_depth == 40.0
    code, _, err = cli(capsys, 'param', 'get', 'no_such_node', 'max_depth', timeout=2)
    assert code == 1 and 'no node no_such_node' in err


def test_lifecycle_transitions_and_diagnostics(running: Running, checkpoint: Path, capsys) -> None:
    node = running.add(StereoDepthLifecycleNode(context=running.context,
                                                cli_args=['--ros-args', '-r', '__node:=cli_managed'],
                                                parameter_overrides=[Parameter('checkpoint', value=str(checkpoint))]))
    assert cli(capsys, 'lifecycle', 'get', 'cli_managed')[1].startswith('unconfigured')
    assert cli(capsys, 'lifecycle', 'set', 'cli_managed', 'configure')[1].strip() == 'configure: now inactive'
    assert node.estimator is not None
    assert cli(capsys, 'lifecycle', 'set', 'cli_managed', 'activate')[1].strip() == 'activate: now active'
    code, out, _ = cli(capsys, 'diagnostics', '--node', 'cli_managed')
    assert code == 0 and out.startswith('/cli_managed: ') and '  published: 0' in out
    code, _, err = cli(capsys, 'lifecycle', 'set', 'cli_managed', 'configure')     # not from active
    assert code == 1 and 'configure is not a transition from active (from there: deactivate, shutdown)' in err
    assert cli(capsys, 'lifecycle', 'set', 'cli_managed', 'shutdown')[1].strip() == 'shutdown: now finalized'


def test_dump_nests_dotted_names_and_values_take_the_parameter_type() -> None:
    text = dump_parameters('depth', {'adaptation.enabled': False, 'max_depth': 80.0,
                                     'qos_overrides./left/image_rect.subscription.depth': 5})
    assert yaml.safe_load(text) == {'/depth': {'ros__parameters': {
        'adaptation': {'enabled': False}, 'max_depth': 80.0,
        'qos_overrides': {'/left/image_rect': {'subscription': {'depth': 5}}}}}}
    assert parse_value('40', 80.0) == 40.0 and isinstance(parse_value('40', 80.0), float)
    assert parse_value('0.5', 'a string') == '0.5'
    assert parse_value('true', False) is True and parse_value('[1, 2.5]', [0.5]) == [1.0, 2.5]
