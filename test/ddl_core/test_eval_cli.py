"""ddl-eval's command line."""
from __future__ import annotations

import pytest

from ddl_core.eval_cli import main


def test_a_kind_without_its_folders_is_a_usage_error(capsys) -> None:
    with pytest.raises(SystemExit) as stop:
        main(['--checkpoint', 'x.pt', '--kind', 'drivingstereo', '--left-dir', 'L'])
    assert stop.value.code == 2
    assert '--right-dir --depth-dir --calibration' in capsys.readouterr().err


def test_a_missing_checkpoint_is_one_line_and_exit_1(tmp_path, capsys) -> None:
    assert main(['--checkpoint', str(tmp_path / 'none.pt'), '--out', str(tmp_path)]) == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith('ddl-eval: ') and '\n' not in err
