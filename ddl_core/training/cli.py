"""ddl-train --config config/train/NAME.yaml [--out DIR] [--max-minutes M] [--resume DIR/state.pt]

Multi-process / multi-GPU: torchrun --nproc_per_node N -m ddl_core.training.cli --config ...
"""
from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import yaml

from ddl_core.cli import run_command
from ddl_core.errors import ConfigError
from ddl_core.training.config import TrainConfig, load_train_config


def with_overrides(config: TrainConfig, assignments: list[str]) -> TrainConfig:
    """``config`` with ``section.key=value`` assignments applied (values parsed as YAML), validated again."""
    data = config.to_dict()
    for assignment in assignments:
        target, separator, value = assignment.partition('=')
        section, dot, key = target.partition('.')
        if not separator or not dot or section not in data or key not in data[section]:
            raise ConfigError(f'--set {assignment!r}: expected SECTION.KEY=VALUE with a known key '
                              f'(sections: {", ".join(data)})')
        data[section][key] = yaml.safe_load(value)
    return TrainConfig.from_dict(data)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='ddl-train', description='Train DDL-Net (three phases).')
    parser.add_argument('--config', type=Path, required=True, help='training YAML')
    parser.add_argument('--out', type=Path, default=None, help='run folder (default out/train/<config name>)')
    parser.add_argument('--max-minutes', type=float, default=None, help='override run.max_minutes')
    parser.add_argument('--resume', type=Path, default=None, help='state.pt of an earlier run to continue')
    parser.add_argument('--steps-per-epoch', type=int, default=None, help='override schedule.steps_per_epoch')
    parser.add_argument('--device', default=None, help="override run.device (e.g. 'cpu' to try a GPU config here)")
    parser.add_argument('--set', nargs='+', default=[], metavar='SECTION.KEY=VALUE',
                        help='override config values, e.g. data.train_count=4 (VALUE is read as YAML)')
    args = parser.parse_args(argv)

    def body() -> None:
        config = load_train_config(args.config)
        if args.set:
            config = with_overrides(config, args.set)
        if args.max_minutes is not None:
            config = dataclasses.replace(config, run=dataclasses.replace(config.run, max_minutes=args.max_minutes))
        if args.device is not None:
            config = dataclasses.replace(config, run=dataclasses.replace(config.run, device=args.device))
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
