"""Depth modes: named sets of the estimator's speed-for-accuracy settings.

ZED's ``depth_mode`` and RealSense's presets are the convention: one word picks a rate, and a
setting named explicitly still wins over its mode's value. Every mode names the same settings (as
``DepthEstimator`` keyword options), so a change of mode changes all of them and nothing else.
The values were chosen on the selection sets and are reported on the held-out ones
(docs/benchmarks.md, "Depth modes", with the command).

* ``accurate``: the network on the full-size images; SGBM's hints matched at full size over 128
  disparities with two phases (what the node ran before the modes).
* ``balanced`` (the default): the network on half-size images, the post-processing and the hints
  still at full size (the published depth is mostly the hints' where SGBM answers, so the network's
  size costs little there: docs/benchmarks.md); two SGBM phases over 64 disparities at full size,
  the rest of the range at half size.
* ``fast``: the network on images of 0.4 the size; one SGBM phase over 48 disparities at full size.

Tried on the selection sets and not taken: hints matched at half size (twice SGBM's error on its
pixels), SGBM on grey levels (a fifth faster, but less accurate than SGBM on the Motorcycle pair's
pixels and densely on the road), and full-size bands of 32 disparities (the Motorcycle pair's
window then falls to the half-size pass).
"""
from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType
from typing import Any

__all__ = ['DEFAULT_DEPTH_MODE', 'DEPTH_MODES', 'mode_settings']

#: Per mode, the estimator's keyword options it sets (every mode the same ones).
DEPTH_MODES: Mapping[str, Mapping[str, Any]] = MappingProxyType({
    'fast': MappingProxyType({'input_scale': 0.4, 'hint_phases': 1, 'hint_full_size_disparities': 48}),
    'balanced': MappingProxyType({'input_scale': 0.5, 'hint_phases': 2, 'hint_full_size_disparities': 64}),
    'accurate': MappingProxyType({'input_scale': 1.0, 'hint_phases': 2, 'hint_full_size_disparities': 128}),
})
DEFAULT_DEPTH_MODE = 'balanced'


def mode_settings(mode: str) -> dict[str, Any]:
    """The keyword options of ``mode`` (a fresh dict)."""
    if mode not in DEPTH_MODES:
        raise ValueError(f'depth_mode must be one of {", ".join(DEPTH_MODES)}, got {mode!r}')
    return dict(DEPTH_MODES[mode])
