"""DrivingStereo sequence -> rosbag2 (the node's input topics, CameraInfo from the calibration, /depth_gt)."""
from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

from tqdm import tqdm

from ddl_core.data.drivingstereo import DrivingStereoFrames, read_disparity_png, sequence_folders
from ddl_core.errors import DDLError
from ddl_core.geometry import StereoCamera
from ddl_ros.bagtools import StereoFrame, write_stereo_bag
from ddl_ros.errors import DDLRosError

__all__ = ['Conversion', 'convert_drivingstereo', 'find_calibration']


@dataclass
class Conversion:
    written: int
    camera: StereoCamera
    calibration: Path
    skipped: list[str] = field(default_factory=list)    # one reason per skipped frame


def find_calibration(root: Path, sequence: str, size: str) -> Path:
    """The sequence's calibration file under ``root`` (preferring the ``size`` folder)."""
    candidates = sorted(root.rglob(f'{sequence}.txt'))
    preferred = [c for c in candidates if size in str(c.parent)]
    if preferred or candidates:
        return (preferred or candidates)[0]
    raise DDLRosError(f'no calibration file {sequence}.txt under {root}; pass --calibration')


def convert_drivingstereo(root: str | Path, *, sequence: str, out: str | Path, size: str = 'half',
                          split: str = 'train', storage: str = 'sqlite3', compressed: str | None = None,
                          calibration: str | Path | None = None, left_dir: str | Path | None = None,
                          right_dir: str | Path | None = None, depth_dir: str | Path | None = None,
                          with_disparity: bool = False, limit: int | None = None, skip_bad: bool = False,
                          show_progress: bool = False) -> Conversion:
    """Write one sequence to a new bag. A bad frame is an error naming its file, or with ``skip_bad``
    a reason in ``Conversion.skipped``; folders default to DrivingStereo's layout under ``root``."""
    root = Path(root)
    folders = sequence_folders(root, sequence, split=split)
    for key, given in (('left', left_dir), ('right', right_dir), ('depth', depth_dir)):
        if given:
            folders[key] = Path(given)
    if with_disparity and not folders['disparity'].is_dir():
        raise DDLRosError(f'--with-disparity: no disparity folder {folders["disparity"]}')
    calibration_file = Path(calibration) if calibration else find_calibration(root, sequence, size)
    frames = DrivingStereoFrames(left_dir=folders['left'], right_dir=folders['right'], calibration=calibration_file,
                                 depth_dir=folders['depth'] if folders['depth'].is_dir() else None,
                                 skip_bad=skip_bad)
    indices = range(len(frames) if limit is None else min(limit, len(frames)))
    skipped: list[str] = list(frames.skipped)

    def stream() -> Iterator[StereoFrame]:
        for index in tqdm(indices, desc='converting', unit='frame', disable=not show_progress):
            frame = frames.frames[index]
            try:
                left, right, depth, camera = frames.read(index)
                disparity = None
                if with_disparity:
                    disparity = read_disparity_png(folders['disparity'] / f'{frame.name}.png', size=size)
                    if disparity.shape != left.shape[:2]:
                        raise DDLRosError(f'{folders["disparity"] / frame.name}.png is not the size of the images')
            except (DDLError, DDLRosError) as error:
                if not skip_bad:
                    raise
                skipped.append(str(error))
                continue
            yield StereoFrame(stamp_ns=frame.stamp_ns, left=left, right=right, camera=camera, depth=depth,
                              disparity=disparity)

    written = write_stereo_bag(out, stream(), storage=storage, compressed=compressed)
    return Conversion(written=written, camera=frames.camera, calibration=calibration_file, skipped=skipped)
