"""Errors raised by ddl_ros."""
from __future__ import annotations

__all__ = ['CalibrationError', 'ConversionError', 'DDLRosError']


class DDLRosError(Exception):
    """Base class of every ddl_ros error."""


class ConversionError(DDLRosError, ValueError):
    """A message cannot be turned into arrays (encoding, sizes, truncated data)."""


class CalibrationError(DDLRosError, ValueError):
    """The CameraInfo pair does not describe a usable rectified stereo camera."""
