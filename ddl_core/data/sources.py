"""One factory for the folder-based data sources (training, evaluation and adaptation use it).

The synthetic renderer is not here: its pairs come from seeds through the cache (``ddl_core.data.cache``).
"""
from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from ddl_core.data.datasets import StereoFrames
from ddl_core.errors import ConfigError

__all__ = ['GROUND_TRUTH_FIELDS', 'SOURCE_FIELDS', 'missing_fields', 'open_frames']

#: What each kind of source needs: the keyword names of its folders and files.
SOURCE_FIELDS: dict[str, tuple[str, ...]] = {
    'drivingstereo': ('left_dir', 'right_dir', 'depth_dir', 'calibration'),
    'sceneflow': ('left_dir', 'right_dir', 'disparity_dir'),
    'folder': ('left_dir', 'right_dir', 'depth_dir', 'camera_file'),
}


#: Ground-truth fields: optional where none is needed (self-supervised adaptation).
GROUND_TRUTH_FIELDS = frozenset({'depth_dir', 'disparity_dir'})


def missing_fields(kind: str, values: Mapping[str, object], *, ground_truth: bool = True) -> list[str]:
    """The fields ``kind`` needs that ``values`` lacks (None or empty counts as missing)."""
    if kind not in SOURCE_FIELDS:
        raise ConfigError(f'unknown data source {kind!r}; choose from {", ".join(SOURCE_FIELDS)}')
    return [name for name in SOURCE_FIELDS[kind]
            if not values.get(name) and (ground_truth or name not in GROUND_TRUTH_FIELDS)]


def open_frames(kind: str, *, ground_truth: bool = True, **paths: str | Path | None) -> StereoFrames:
    """The frames of a folder-based source, e.g. ``open_frames('folder', left_dir=..., ...)``.

    ``ground_truth=False``: the depth folder may be left out (frames then read with depth None).
    """
    missing = missing_fields(kind, paths, ground_truth=ground_truth)
    if missing:
        raise ConfigError(f'data source {kind} needs {", ".join(missing)}')
    given = {name: Path(str(value)) for name, value in paths.items() if value}
    if kind == 'drivingstereo':
        from ddl_core.data.drivingstereo import DrivingStereoFrames
        return DrivingStereoFrames(left_dir=given['left_dir'], right_dir=given['right_dir'],
                                   depth_dir=given.get('depth_dir'), calibration=given['calibration'])
    if kind == 'sceneflow':
        from ddl_core.data.sceneflow import SceneFlowFrames
        if 'disparity_dir' not in given:
            raise ConfigError('data source sceneflow needs disparity_dir (its frames carry the camera in it)')
        return SceneFlowFrames(left_dir=given['left_dir'], right_dir=given['right_dir'],
                               disparity_dir=given['disparity_dir'])
    from ddl_core.data.folder import FolderFrames
    return FolderFrames(left_dir=given['left_dir'], right_dir=given['right_dir'], depth_dir=given.get('depth_dir'),
                        camera=given['camera_file'])
