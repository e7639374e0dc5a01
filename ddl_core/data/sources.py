"""One factory for the folder-based data sources (training, evaluation and adaptation use it).

The synthetic renderer is not here: its pairs come from seeds through the cache (``ddl_core.data.cache``).
"""
from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from ddl_core.data.datasets import StereoFrames
from ddl_core.errors import ConfigError

__all__ = ['SOURCE_FIELDS', 'missing_fields', 'open_frames']

#: What each kind of source needs: the keyword names of its folders and files.
SOURCE_FIELDS: dict[str, tuple[str, ...]] = {
    'drivingstereo': ('left_dir', 'right_dir', 'depth_dir', 'calibration'),
    'sceneflow': ('left_dir', 'right_dir', 'disparity_dir'),
    'folder': ('left_dir', 'right_dir', 'depth_dir', 'camera_file'),
}


def missing_fields(kind: str, values: Mapping[str, object]) -> list[str]:
    """The fields ``kind`` needs that ``values`` lacks (None or empty counts as missing)."""
    if kind not in SOURCE_FIELDS:
        raise ConfigError(f'unknown data source {kind!r}; choose from {", ".join(SOURCE_FIELDS)}')
    return [name for name in SOURCE_FIELDS[kind] if not values.get(name)]


def open_frames(kind: str, **paths: str | Path | None) -> StereoFrames:
    """The frames of a folder-based source, e.g. ``open_frames('folder', left_dir=..., ...)``."""
    missing = missing_fields(kind, paths)
    if missing:
        raise ConfigError(f'data source {kind} needs {", ".join(missing)}')
    given = {name: Path(str(paths[name])) for name in SOURCE_FIELDS[kind]}
    if kind == 'drivingstereo':
        from ddl_core.data.drivingstereo import DrivingStereoFrames
        return DrivingStereoFrames(left_dir=given['left_dir'], right_dir=given['right_dir'],
                                   depth_dir=given['depth_dir'], calibration=given['calibration'])
    if kind == 'sceneflow':
        from ddl_core.data.sceneflow import SceneFlowFrames
        return SceneFlowFrames(left_dir=given['left_dir'], right_dir=given['right_dir'],
                               disparity_dir=given['disparity_dir'])
    from ddl_core.data.folder import FolderFrames
    return FolderFrames(left_dir=given['left_dir'], right_dir=given['right_dir'], depth_dir=given['depth_dir'],
                        camera=given['camera_file'])
