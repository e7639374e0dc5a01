"""The node's parameter table for docs/node.md, made from ``ddl_ros.parameters`` (what it declares).

    python -m ddl_ros.parameter_docs      # prints the Markdown table (paste it into docs/node.md)
"""
from __future__ import annotations

from ddl_ros.parameters import PARAMETERS

__all__ = ['parameter_table']

_TYPES = {'str': 'string', 'float': 'double', 'int': 'integer', 'bool': 'bool', 'list': 'double array'}


def _shown(value: object) -> str:
    return repr(value) if isinstance(value, str) else str(value).lower() if isinstance(value, bool) else str(value)


def parameter_table() -> str:
    """| parameter | type | default | range | changes at run time | what it does |, one row per parameter."""
    rows = ['| parameter | type | default | range | changes at run time | what it does |', '|---|---|---|---|---|---|']
    for name, spec in PARAMETERS.items():
        span = ''
        if spec.range is not None:
            span = (f'{spec.range.low:g} – {spec.range.high:g}' if isinstance(spec.default, float)
                    else f'{int(spec.range.low)} – {int(spec.range.high)}')
        rows.append(f'| `{name}` | {_TYPES[type(spec.default).__name__]} | `{_shown(spec.default)}` | {span} | '
                    f'{"no" if spec.read_only else "yes"} | {spec.description.replace("|", "/")} |')
    return '\n'.join(rows)


if __name__ == '__main__':
    print(parameter_table())
