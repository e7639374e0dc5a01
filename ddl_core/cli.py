"""What every command shares: an expected failure ends as one line on stderr and exit status 1.

Usage errors stay argparse's (its usage line, exit status 2); anything unexpected keeps its
traceback, since that is a bug to report rather than a bad input.
"""
from __future__ import annotations

import sys
from collections.abc import Callable

from ddl_core.errors import DDLError

__all__ = ['EXPECTED_ERRORS', 'run_command']

#: Failures that bad input or a missing file or package causes.
EXPECTED_ERRORS: tuple[type[Exception], ...] = (DDLError, OSError, ValueError, ImportError)


def run_command(prog: str, body: Callable[[], int | None], *,
                expected: tuple[type[Exception], ...] = ()) -> int:
    """Run a command's body: its exit status (None = 0), or 1 after ``prog: reason`` on stderr."""
    try:
        return int(body() or 0)
    except (*EXPECTED_ERRORS, *expected) as error:
        print(f'{prog}: {error}', file=sys.stderr, flush=True)
        return 1
