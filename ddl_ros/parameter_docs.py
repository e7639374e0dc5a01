"""The node's parameter table for docs/node.md, made from its declarations.

    python -m ddl_ros.parameter_docs      # prints the Markdown table (paste it into docs/node.md)
"""
from __future__ import annotations

from ddl_ros.stereo_depth_node import _PARAMETERS

__all__ = ['parameter_table']

_TYPES = {'str': 'string', 'float': 'double', 'int': 'integer', 'bool': 'bool'}


def _shown(value: object) -> str:
    return repr(value) if isinstance(value, str) else str(value).lower() if isinstance(value, bool) else str(value)


def parameter_table() -> str:
    """| parameter | type | default | range | changes at run time | what it does |, one row per parameter."""
    rows = ['| parameter | type | default | range | changes at run time | what it does |', '|---|---|---|---|---|---|']
    for name, (default, description, read_only, extra) in _PARAMETERS.items():
        span = ''
        if 'floating_point_range' in extra:
            bounds = extra['floating_point_range'][0]
            span = f'{bounds.from_value:g} – {bounds.to_value:g}'
        elif 'integer_range' in extra:
            bounds = extra['integer_range'][0]
            span = f'{bounds.from_value} – {bounds.to_value}'
        rows.append(f'| `{name}` | {_TYPES[type(default).__name__]} | `{_shown(default)}` | {span} | '
                    f'{"no" if read_only else "yes"} | {description.replace("|", "/")} |')
    return '\n'.join(rows)


if __name__ == '__main__':
    print(parameter_table())
