"""package.xml declares every ROS package the code imports (rosdep installs from it)."""
from __future__ import annotations

import ast
import importlib.metadata
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_every_imported_ros_package_is_an_exec_depend() -> None:
    imported: set[str] = set()
    for folder in ('ddl_core', 'ddl_ros', 'launch'):
        for path in (ROOT / folder).rglob('*.py'):
            for node in ast.walk(ast.parse(path.read_text())):
                if isinstance(node, ast.Import):
                    imported.update(alias.name.split('.')[0] for alias in node.names)
                elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                    imported.add(node.module.split('.')[0])
    distributions = importlib.metadata.packages_distributions()
    ros = {name for name in imported if any(d.lower().startswith('ros-') for d in distributions.get(name, ()))}
    ros |= {name for name in imported if name in ('launch', 'launch_ros')}     # not on pip
    assert {'rclpy', 'sensor_msgs', 'rcl_interfaces'} <= ros                      # the check sees them
    declared = set(re.findall(r'<(?:exec_)?depend>([^<]+)</', (ROOT / 'package.xml').read_text()))
    assert sorted(ros - declared) == []
