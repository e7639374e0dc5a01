from __future__ import annotations

from pathlib import Path

import pytest
import torch

from ddl_core.checkpoint import DEFAULT_CHECKPOINT, save_checkpoint
from ddl_core.config import preset
from ddl_core.model import DDLNet


@pytest.fixture(scope='session')
def node_checkpoint(tmp_path_factory) -> Path:
    """The shipped checkpoint, or (before one is shipped) an untrained fast network."""
    if DEFAULT_CHECKPOINT.is_file():
        return DEFAULT_CHECKPOINT
    torch.manual_seed(0)
    return save_checkpoint(tmp_path_factory.mktemp('ckpt') / 'untrained.pt', DDLNet(preset('fast')))
