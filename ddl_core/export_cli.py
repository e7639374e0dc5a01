"""ddl-export: a checkpoint to ONNX (at a fixed input size), optionally checked against PyTorch.

    ddl-export --checkpoint ddl_core/weights/ddlnet_fast.pt --out out/ddlnet_fast.onnx --check
"""
from __future__ import annotations

import argparse
from pathlib import Path

from ddl_core.checkpoint import load_checkpoint
from ddl_core.cli import run_command
from ddl_core.errors import DDLError
from ddl_core.onnx_backend import compare, export_onnx

__all__ = ['main']


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='ddl-export', description='Export a DDL-Net checkpoint to ONNX.')
    parser.add_argument('--checkpoint', type=Path, required=True)
    parser.add_argument('--out', type=Path, required=True)
    parser.add_argument('--width', type=int, default=881,
                        help='image width; rounded up to the model\'s size multiple (16 or 32)')
    parser.add_argument('--height', type=int, default=400, help='image height; rounded up likewise')
    parser.add_argument('--opset', type=int, default=17)
    parser.add_argument('--check', action='store_true', help='compare onnxruntime with PyTorch')
    args = parser.parse_args(argv)

    def body() -> int:
        if args.width < 1 or args.height < 1:
            raise DDLError('--width and --height must be positive')
        model, _ = load_checkpoint(args.checkpoint)
        multiple = model.config.size_multiple
        height, width = -(-args.height // multiple) * multiple, -(-args.width // multiple) * multiple
        export_onnx(model, args.out, height=height, width=width, opset=args.opset)
        print(f'wrote {args.out} ({width}x{height} input)')
        if args.check:
            report = compare(model, args.out, height=height, width=width)
            print('max |onnxruntime - pytorch|: ' + ', '.join(f'{k} {v:.2e}' for k, v in report.items()))
        return 0
    return run_command('ddl-export', body)


if __name__ == '__main__':
    raise SystemExit(main())
