from __future__ import annotations

from pathlib import Path

import pytest
import torch

from ddl_core.checkpoint import FORMAT, load_checkpoint, read_checkpoint, save_checkpoint
from ddl_core.config import DDLConfig, load_config, preset
from ddl_core.errors import CheckpointError, ConfigError
from ddl_core.model import DDLNet

TINY = preset('fast').replace(num_planes=8)


def test_round_trip_is_bit_exact(tmp_path: Path) -> None:
    torch.manual_seed(0)
    net = DDLNet(TINY)
    net.train()
    net(torch.rand(1, 3, 32, 48), torch.rand(1, 3, 32, 48), torch.tensor([80.0]), torch.tensor([0.0]))
    path = save_checkpoint(tmp_path / 'model.pt', net, metadata={'steps': 3, 'note': 'test'})
    loaded, metadata = load_checkpoint(path)
    assert metadata == {'steps': 3, 'note': 'test'}
    assert loaded.config == TINY
    original, restored = net.state_dict(), loaded.state_dict()
    assert original.keys() == restored.keys()
    for key in original:
        assert torch.equal(original[key], restored[key]), key
    net.eval()
    x = (torch.rand(1, 3, 32, 48), torch.rand(1, 3, 32, 48), torch.tensor([80.0]), torch.tensor([0.0]))
    with torch.no_grad():
        # Same weights and (process-wide) the same conv kernels: the same depth.
        assert torch.equal(net(*x).depth, loaded(*x).depth)


def test_corrupt_file_gives_clear_error(tmp_path: Path) -> None:
    path = tmp_path / 'broken.pt'
    path.write_bytes(b'this is not a checkpoint')
    with pytest.raises(CheckpointError, match="not a readable checkpoint: expected a PyTorch zip file of tensors "
                                             r"\(ddl-train writes them\), found a text file of 24 bytes, "
                                             "not a torch checkpoint$"):
        load_checkpoint(path)
    # Issue 30: what the file looks like, in words, never a dump of its bytes.
    for content, words in ((b'\x08\x08\x12\x07pytorch\x1a\x052.13' + bytes(range(256)), 'an ONNX model of 273 bytes'),
                           (b'version https://git-lfs.github.com/spec/v1\noid sha256:ab\n', 'a Git LFS pointer'),
                           (b'<!DOCTYPE html><html>404</html>', 'an HTML or XML page of 31 bytes'),
                           (bytes([7, 0, 0, 0, 0, 0, 0, 0]) + b'{"a":1}' + b'\x00' * 8, 'a safetensors file'),
                           (bytes(range(1, 256)) * 3, '765 bytes of binary data that is not a torch checkpoint')):
        path.write_bytes(content)
        with pytest.raises(CheckpointError, match=words) as raised:
            load_checkpoint(path)
        assert "b'" not in str(raised.value) and '\\x' not in str(raised.value)
    path.write_bytes(b'')
    with pytest.raises(CheckpointError, match='found an empty file'):
        load_checkpoint(path)
    path.write_bytes(b'PK\x03\x04' + b'\x00' * 40)
    with pytest.raises(CheckpointError, match='found a zip archive of 44 bytes that torch cannot read'):
        load_checkpoint(path)
    with pytest.raises(CheckpointError, match='does not exist'):
        load_checkpoint(tmp_path / 'missing.pt')


def test_wrong_format_version_and_mismatched_weights(tmp_path: Path) -> None:
    net = DDLNet(TINY)
    path = save_checkpoint(tmp_path / 'model.pt', net)
    payload = read_checkpoint(path)
    torch.save({**payload, 'format_version': 99}, tmp_path / 'v99.pt')
    with pytest.raises(CheckpointError, match='version 99'):
        load_checkpoint(tmp_path / 'v99.pt')
    torch.save({'weights': torch.zeros(1)}, tmp_path / 'other.pt')
    with pytest.raises(CheckpointError, match=FORMAT):
        load_checkpoint(tmp_path / 'other.pt')
    wider = TINY.replace(aggregation_channels=12).to_dict()
    torch.save({**payload, 'config': wider}, tmp_path / 'mismatch.pt')
    with pytest.raises(CheckpointError, match='wrong shape'):
        load_checkpoint(tmp_path / 'mismatch.pt')
    torch.save({**payload, 'config': {**payload['config'], 'refinement': 'magic'}}, tmp_path / 'bad.pt')
    with pytest.raises(CheckpointError, match='refinement'):
        load_checkpoint(tmp_path / 'bad.pt')


def test_config_validation_and_yaml(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match='num_planes'):
        DDLConfig(num_planes=0)
    with pytest.raises(ConfigError, match='min_depth'):
        DDLConfig(min_depth=50.0, max_depth=10.0)
    with pytest.raises(ConfigError, match='unknown'):
        DDLConfig.from_dict({'preset': 'fast', 'planes': 3})
    with pytest.raises(ConfigError, match='unknown preset'):
        preset('huge')
    path = tmp_path / 'model.yaml'
    path.write_text('preset: fast\nnum_planes: 24\nmax_depth: 60\n')
    config = load_config(path)
    assert config.num_planes == 24 and config.max_depth == 60.0
    assert config.layer_channels == preset('fast').layer_channels
    assert DDLConfig.from_dict(config.to_dict()) == config
