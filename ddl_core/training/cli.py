"""ddl-train --config config/train/NAME.yaml [--out DIR] [--max-minutes M] [--resume DIR/state.pt]

Multi-process / multi-GPU: torchrun --nproc_per_node N -m ddl_core.training.cli --config ...
"""
from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from ddl_core.cli import run_command
from ddl_core.training.config import load_train_config


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='ddl-train', description='Train DDL-Net (three phases).')
    parser.add_argument('--config', type=Path, required=True, help='training YAML')
    parser.add_argument('--out', type=Path, default=None, help='run folder (default out/train/<config name>)')
    parser.add_argument('--max-minutes', type=float, default=None, help='override run.max_minutes')
    parser.add_argument('--resume', type=Path, default=None, help='state.pt of an earlier run to continue')
    parser.add_argument('--steps-per-epoch', type=int, default=None, help='override schedule.steps_per_epoch')
    args = parser.parse_args(argv)

    def body() -> None:
        config = load_train_config(args.config)
        if args.max_minutes is not None:
            config = dataclasses.replace(config, run=dataclasses.replace(config.run, max_minutes=args.max_minutes))
        if args.steps_per_epoch is not None:
            config = dataclasses.replace(config, schedule=dataclasses.replace(
                config.schedule, steps_per_epoch=args.steps_per_epoch))
        from ddl_core.training.trainer import Trainer
        out = args.out or Path('out/train') / args.config.stem
        Trainer(config, out, resume=args.resume).run()
        print(f'checkpoints: {out / "best.pt"}, {out / "last.pt"}; log: {out / "log.csv"}')
    return run_command('ddl-train', body)


if __name__ == '__main__':
    raise SystemExit(main())
