from __future__ import annotations

from pathlib import Path

import pytest

from ddl_core.checkpoint import DEFAULT_CHECKPOINT


@pytest.fixture(scope='session')
def node_checkpoint() -> Path:
    """The shipped checkpoint (the node's default)."""
    assert DEFAULT_CHECKPOINT.is_file(), f'{DEFAULT_CHECKPOINT} is missing from the checkout'
    return DEFAULT_CHECKPOINT
