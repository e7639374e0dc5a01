"""Errors raised by ddl_core."""
from __future__ import annotations

__all__ = ['CheckpointError', 'ConfigError', 'DDLError']


class DDLError(Exception):
    """Base class of every ddl_core error."""


class ConfigError(DDLError, ValueError):
    """A configuration value is missing, of the wrong type or out of range."""


class CheckpointError(DDLError):
    """A checkpoint file is unreadable, of another format version, or does not match its config."""
