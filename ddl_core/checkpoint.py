"""Checkpoints: ``{format, format_version, config, state_dict, metadata}`` loaded with weights_only=True.

No pickled modules: the network is rebuilt from its config and the weights are loaded strictly.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

import torch

from ddl_core.config import DDLConfig
from ddl_core.errors import CheckpointError, ConfigError
from ddl_core.model import DDLNet

__all__ = ['DEFAULT_CHECKPOINT', 'FORMAT', 'FORMAT_VERSION', 'load_checkpoint', 'read_checkpoint', 'save_checkpoint']

#: The shipped checkpoint (installed with the package): the default of the node and the demos.
DEFAULT_CHECKPOINT = Path(__file__).resolve().parent / 'weights' / 'ddlnet_fast.pt'

FORMAT = 'ddl_ros.ddlnet'
FORMAT_VERSION = 1


def save_checkpoint(path: str | Path, model: DDLNet, *,
                    metadata: dict[str, Any] | None = None) -> Path:
    """Write the model's config and weights (tensors on CPU). Metadata: plain JSON-like values."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = {
        'format': FORMAT,
        'format_version': FORMAT_VERSION,
        'config': model.config.to_dict(),
        'state_dict': {key: value.detach().cpu() for key, value in model.state_dict().items()},
        'metadata': dict(metadata or {}),
    }
    tmp = path.with_name(path.name + '.tmp')
    torch.save(payload, tmp)
    tmp.replace(path)   # never leave a half-written checkpoint under the real name
    return path


def read_checkpoint(path: str | Path) -> dict[str, Any]:
    """The raw checkpoint mapping, validated for format and version."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f'checkpoint {path} does not exist or is not a file')
    try:
        payload = torch.load(path, map_location='cpu', weights_only=True)
    except Exception as error:  # torch.load raises many types on garbage; all mean 'unreadable'
        raise CheckpointError(f'{path} is not a readable checkpoint: expected a PyTorch zip file of tensors '
                              f'(ddl-train writes them), found {_describe(path, error)}') from error
    if not isinstance(payload, dict) or payload.get('format') != FORMAT:
        raise CheckpointError(f'{path} is not a DDL-Net checkpoint (no format {FORMAT!r})')
    version = payload.get('format_version')
    if version != FORMAT_VERSION:
        raise CheckpointError(
            f'{path} has checkpoint format version {version!r}; this ddl_ros reads version {FORMAT_VERSION}')
    for key in ('config', 'state_dict'):
        if not isinstance(payload.get(key), dict):
            raise CheckpointError(f'{path} has no {key} mapping')
    return payload


def _describe(path: Path, error: Exception) -> str:
    """What a file that torch.load cannot read is, in words (never its bytes)."""
    with path.open('rb') as stream:
        head = stream.read(512)
    size = path.stat().st_size
    if not head:
        return 'an empty file'
    if head.startswith(b'PK'):
        reason = str(error).strip().splitlines()[0][:120] if str(error).strip() else type(error).__name__
        return f'a zip archive of {size} bytes that torch cannot read ({reason})'
    if head[:1] == b'\x80':
        return (f'a bare pickle of {size} bytes (an old torch.save or a pickled module; save a state_dict '
                'with ddl_core.checkpoint.save_checkpoint instead)')
    if head.startswith(b'version https://git-lfs'):
        return f'a Git LFS pointer of {size} bytes, not the file itself (run git lfs pull)'
    # ONNX: a protobuf ModelProto, ir_version (field 1) first, a producer name such as "pytorch".
    if head[:1] == b'\x08' and (b'pytorch' in head or b'onnx' in head.lower()):
        return f'an ONNX model of {size} bytes (give it as onnx_model, or DepthEstimator.from_onnx)'
    if len(head) > 8 and head[8:9] == b'{' and int.from_bytes(head[:8], 'little') < size:
        return f'a safetensors file of {size} bytes (this reader takes ddl_core checkpoints)'
    printable = sum(32 <= byte < 127 or byte in (9, 10, 13) or byte >= 128 for byte in head)
    if b'\x00' in head or printable < 0.95 * len(head):
        return f'{size} bytes of binary data that is not a torch checkpoint'
    if head.lstrip().startswith(b'<'):
        return f'an HTML or XML page of {size} bytes (a failed download?)'
    return f'a text file of {size} bytes, not a torch checkpoint'


def load_checkpoint(path: str | Path, *, device: str | torch.device = 'cpu') -> tuple[DDLNet, dict[str, Any]]:
    """Rebuild the network from the checkpoint's config and load its weights strictly.

    Returns the model (in eval mode, on ``device``) and the checkpoint's metadata.
    """
    payload = read_checkpoint(path)
    try:
        config = DDLConfig.from_dict(payload['config'])
    except ConfigError as error:
        raise CheckpointError(f'{path} has an invalid config: {error}') from error
    model = DDLNet(config)
    state = payload['state_dict']
    expected = model.state_dict()
    missing = sorted(set(expected) - set(state))
    unexpected = sorted(set(state) - set(expected))
    mismatched = sorted(key for key in set(expected) & set(state)
                        if tuple(expected[key].shape) != tuple(state[key].shape))
    if missing or unexpected or mismatched:
        def head(keys: list[str]) -> str:
            return ', '.join(keys[:5]) + (' ...' if len(keys) > 5 else '')
        problems = [f'{label}: {head(keys)}' for label, keys in
                    (('missing', missing), ('unexpected', unexpected), ('wrong shape', mismatched)) if keys]
        raise CheckpointError(f'{path}: weights do not match its config ({"; ".join(problems)})')
    model.load_state_dict(state, strict=True)
    metadata = payload.get('metadata') or {}
    return model.to(device).eval(), dict(metadata)
