"""The layering: commands on top of libraries, ddl_core free of ROS."""
from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: Modules that are commands (a main for a console script or ros2 run); nothing may import them.
COMMANDS = {'ddl_core.demo', 'ddl_core.eval_cli', 'ddl_core.export_cli', 'ddl_core.training.cli',
            'ddl_ros.bag_cli', 'ddl_ros.adapt_cli', 'ddl_ros.demo', 'ddl_ros.node_main'}


def imports() -> dict[str, set[str]]:
    graph: dict[str, set[str]] = {}
    for package in ('ddl_core', 'ddl_ros'):
        for path in (ROOT / package).rglob('*.py'):
            parts = path.relative_to(ROOT).with_suffix('').parts
            name = '.'.join(parts[:-1] if parts[-1] == '__init__' else parts)
            found: set[str] = set()
            for node in ast.walk(ast.parse(path.read_text())):
                if isinstance(node, ast.Import):
                    found.update(alias.name for alias in node.names)
                elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                    found.add(node.module)
            graph[name] = found
    return graph


def test_no_module_imports_a_command_and_ddl_core_has_no_ros() -> None:
    graph = imports()
    assert COMMANDS <= set(graph)
    for module, imported in graph.items():
        assert not imported & COMMANDS, f'{module} imports the command(s) {imported & COMMANDS}'
        if module.startswith('ddl_core'):
            ros = {name for name in imported if name.split('.')[0] in ('ddl_ros', 'rclpy', 'sensor_msgs', 'rosbags')}
            assert not ros, f'{module} imports {ros}'
