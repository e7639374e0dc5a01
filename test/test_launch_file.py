"""The launch file parses, declares its arguments and sets no DDS profile unless asked (``launch``
itself is not on pip, so this reads the file rather than running it)."""
from __future__ import annotations

import ast
from pathlib import Path

LAUNCH = Path(__file__).resolve().parents[1] / 'launch' / 'stereo_depth.launch.py'


def test_launch_file_declares_its_arguments_and_the_profile_is_opt_in() -> None:
    tree = ast.parse(LAUNCH.read_text())
    declared = {call.args[0].value for call in ast.walk(tree) if isinstance(call, ast.Call)
                and getattr(call.func, 'id', '') == 'DeclareLaunchArgument' and call.args
                and isinstance(call.args[0], ast.Constant)}
    remaps = next(node.value for node in ast.walk(tree) if isinstance(node, ast.Assign)
                  and getattr(node.targets[0], 'id', '') == 'REMAPS')
    remap_names = {pair.elts[0].value for pair in remaps.elts}           # type: ignore[attr-defined]
    assert {'params_file', 'checkpoint', 'namespace', 'dds_profile'} <= declared
    assert {'left_image', 'right_image', 'left_info', 'right_info'} <= remap_names
    profile_settings = [call for call in ast.walk(tree) if isinstance(call, ast.Call)
                        and getattr(call.func, 'id', '') == 'SetEnvironmentVariable']
    assert len(profile_settings) == 1
    assert any(keyword.arg == 'condition' for keyword in profile_settings[0].keywords)   # only when asked
