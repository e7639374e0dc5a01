"""The loops of ``ddl_core.completion``: one pass of the completion along lines, and the fusion."""
from __future__ import annotations

import numba
import numpy as np

__all__ = ['carry_lines', 'carry_past', 'fuse', 'stereo_gate']


@numba.njit(cache=True, nogil=True, error_model='numpy')
def stereo_gate(stereo_sigma, stereo_q, focal_baseline, gate_sigmas, gate_px):  # type: ignore[no-untyped-def]
    """(stereo's disparity sigma in px, how far in 1/Z a value may be from ``stereo_q`` to agree):
    ``gate_sigmas`` of that sigma, at least ``gate_px`` px (NaN stereo: NaN, which agrees with nothing)."""
    pixels = stereo_sigma * focal_baseline * stereo_q * stereo_q
    return pixels, max(gate_sigmas * pixels, gate_px) / focal_baseline


@numba.njit(cache=True, nogil=True, error_model='numpy')
def carry_lines(inverse, sigma, stereo_inverse, stereo_sigma, colour, use_colour, focal_baseline,  # type: ignore[no-untyped-def]
                 gate_sigmas, gate_px, confident_px, spacing, gap_factor, surface_tolerance, distance_sigma,
                 edge_sigma, unknown_gap_factor, past_last, stereo_veto, stereo_vote):
    """One pass of the completion along the rows of (H, W) ``inverse`` (1/Z, NaN: none) and ``sigma``
    (metres), in place (a view's rows: a transpose's are the columns); ``stereo_inverse`` (NaN: no
    estimate) and ``stereo_sigma`` are stereo's, ``colour`` (H, W, C) the image's (``use_colour``).

    Per line, the hints are the values there at the start. Two neighbouring hints are on one surface
    where their inverse depths agree within ``surface_tolerance`` (relative), or where the line
    through one of them and the next hint beyond it reaches the other (a slanted surface: a road seen
    across its scan lines); the pixels between take the interpolation, unless (``stereo_veto``)
    confident stereo sees something else there. Across an edge, with ``use_colour``, the gap is split
    once (the least colour cost, ``stereo_vote`` per pixel for stereo's side), else each pixel takes
    the side stereo is nearer to where it agrees. Stereo agrees with a value within ``gate_sigmas`` of
    its disparity sigma, at least ``gate_px``; it is confident below ``confident_px`` of disparity
    sigma.
    """
    lines, width = inverse.shape
    channels = colour.shape[2]
    at = np.empty(width, np.int64)          # the line's hints: columns and values
    value = np.empty(width, np.float32)
    limit = gap_factor * spacing - 1        # the widest gap bridged
    unknown_span = unknown_gap_factor * spacing
    reach = int(past_last * spacing)
    for line in range(lines):
        count = 0
        for x in range(width):
            q = inverse[line, x]
            if np.isfinite(q):
                at[count] = x
                value[count] = q
                count += 1
        if count == 0:
            continue
        for k in range(count - 1):
            left, right = at[k], at[k + 1]
            gap = right - left - 1
            if gap < 1 or gap > limit:
                continue
            q_left, q_right = value[k], value[k + 1]
            span = np.float32(right - left)
            tolerance = surface_tolerance * max(q_left, q_right)
            same = abs(q_left - q_right) <= tolerance
            if not same and k >= 1:       # slanted: the line through the hint before the left one
                slope = (q_left - value[k - 1]) / np.float32(left - at[k - 1])
                same = abs(q_left + slope * span - q_right) <= tolerance
            if not same and k + 2 < count:
                slope = (value[k + 2] - q_right) / np.float32(at[k + 2] - right)
                same = abs(q_right - slope * span - q_left) <= tolerance
            if same:
                for x in range(left + 1, right):
                    to_left, to_right = x - left, right - x
                    linear = q_left + (np.float32(to_left) / span) * (q_right - q_left)
                    s_q = stereo_inverse[line, x]
                    if s_q == s_q:
                        if stereo_veto:
                            # Confident stereo that sees something else between: an object no hint hit.
                            pixels, gate = stereo_gate(stereo_sigma[line, x], s_q, focal_baseline, gate_sigmas, gate_px)
                            if pixels < confident_px and not abs(linear - s_q) <= gate:
                                continue
                    elif span > unknown_span:
                        continue              # no estimate and a hint lost between: no surface (sky)
                    # The sigma grows from the nearer hint's.
                    base, distance = (sigma[line, right], to_right) if to_right < to_left else (sigma[line, left], to_left)
                    inverse[line, x] = linear
                    sigma[line, x] = base + distance_sigma * distance / linear
                continue
            # A depth edge: the sigma grows with the depth change (where the edge lies is known
            # only to about a pixel).
            jump = abs(1.0 / q_left - 1.0 / q_right)
            split = 0                         # with the image: pixels up to left + split take the left side
            if use_colour:
                # One split, where the colours change: the least sum of each pixel's colour distance
                # to its side's hint pixel, plus stereo_vote for each pixel stereo places on the
                # other side. Splitting at 0 (all right) costs 0; each pixel moved left adds its cost.
                total = 0.0
                lowest = 0.0
                for x in range(left + 1, right):
                    cost = 0.0
                    for channel in range(channels):
                        here = colour[line, x, channel]
                        cost += abs(here - colour[line, left, channel]) - abs(here - colour[line, right, channel])
                    cost /= channels                  # the mean channel difference: grey and colour alike
                    if not np.isfinite(cost):
                        cost = 0.0                    # no colour there: no evidence
                    s_q = stereo_inverse[line, x]
                    if s_q == s_q:
                        cost += -stereo_vote if abs(q_left - s_q) <= abs(q_right - s_q) else stereo_vote
                    total += cost
                    if total < lowest:
                        lowest = total
                        split = x - left
            for x in range(left + 1, right):
                s_q = stereo_inverse[line, x]
                if not s_q == s_q:
                    continue                  # never into stereo's unknown
                to_left = x - left
                if use_colour:
                    take_left = to_left <= split
                else:
                    # Without the image: the side stereo is nearer to, if it agrees with it.
                    gate = stereo_gate(stereo_sigma[line, x], s_q, focal_baseline, gate_sigmas, gate_px)[1]
                    gap_left, gap_right = abs(q_left - s_q), abs(q_right - s_q)
                    if gap_left <= gap_right and gap_left <= gate:
                        take_left = True
                    elif gap_right < gap_left and gap_right <= gate:
                        take_left = False
                    else:
                        continue
                if take_left:
                    inverse[line, x] = q_left
                    sigma[line, x] = sigma[line, left] + distance_sigma * to_left / q_left + edge_sigma * jump
                else:
                    inverse[line, x] = q_right
                    sigma[line, x] = sigma[line, right] + distance_sigma * (right - x) / q_right + edge_sigma * jump
        # Past the last hint of a line (an object's top, an image border) or of a gap not bridged: the
        # nearest hint's value up to past_last of a spacing away, where stereo agrees with it; never
        # into stereo's unknown (sky). Stereo spreads an object into the sky beside it, so further out
        # its agreement made sky phantoms. Before a hint first: reached from both sides, a pixel takes
        # the hint after it.
        for k in range(count):
            source = at[k]
            if k == 0:
                room = source
            else:
                room = source - at[k - 1] - 1
                if room <= limit:
                    continue                  # bridged (or no gap)
            carry_past(inverse, sigma, stereo_inverse, stereo_sigma, line, source, value[k], -1, min(room, reach),
                        focal_baseline, gate_sigmas, gate_px, distance_sigma)
        for k in range(count):
            source = at[k]
            if k == count - 1:
                room = width - 1 - source
            else:
                room = at[k + 1] - source - 1
                if room <= limit:
                    continue
            carry_past(inverse, sigma, stereo_inverse, stereo_sigma, line, source, value[k], 1, min(room, reach),
                        focal_baseline, gate_sigmas, gate_px, distance_sigma)


@numba.njit(cache=True, nogil=True, error_model='numpy')
def carry_past(inverse, sigma, stereo_inverse, stereo_sigma, line, source, q_source, step, steps,  # type: ignore[no-untyped-def]
                focal_baseline, gate_sigmas, gate_px, distance_sigma):
    """``steps`` pixels from the hint at ``source`` in the direction ``step``: its value where the
    pixel has none yet and stereo agrees with it."""
    for distance in range(1, steps + 1):
        x = source + step * distance
        if inverse[line, x] == inverse[line, x]:
            continue
        s_q = stereo_inverse[line, x]
        gate = stereo_gate(stereo_sigma[line, x], s_q, focal_baseline, gate_sigmas, gate_px)[1]
        if abs(q_source - s_q) <= gate:       # False where stereo has no estimate (NaN)
            inverse[line, x] = q_source
            sigma[line, x] = sigma[line, source] + distance_sigma * distance / q_source


@numba.njit(cache=True, nogil=True, error_model='numpy')
def fuse(stereo_depth, stereo_sigma, other_depth, other_sigma, sigmas, depth, sigma, from_hints):  # type: ignore[no-untyped-def]
    """``ddl_core.completion.fuse_depths``' loop on flat arrays, into ``depth``, ``sigma`` and ``from_hints``."""
    for i in range(depth.size):
        z_stereo, s_stereo, z_other, s_other = stereo_depth[i], stereo_sigma[i], other_depth[i], other_sigma[i]
        stereo_ok = np.isfinite(z_stereo) and np.isfinite(s_stereo)
        other_ok = np.isfinite(z_other) and np.isfinite(s_other)
        if stereo_ok and other_ok:
            v_stereo, v_other = s_stereo * s_stereo, s_other * s_other
            total = v_stereo + v_other
            if abs(z_stereo - z_other) <= sigmas * np.sqrt(total):
                # (z1 / s1^2 + z2 / s2^2) / (1 / s1^2 + 1 / s2^2), written without the reciprocals;
                # two exact estimates (both sigmas 0) give their mean.
                if total == 0:
                    depth[i], sigma[i] = 0.5 * (z_stereo + z_other), 0.0
                else:
                    depth[i] = (z_stereo * v_other + z_other * v_stereo) / total
                    sigma[i] = np.sqrt(v_stereo * v_other / total)
                from_hints[i] = True
                continue
        if other_ok and (not stereo_ok or s_other < s_stereo):
            depth[i], sigma[i], from_hints[i] = z_other, s_other, True
        else:
            depth[i], sigma[i], from_hints[i] = z_stereo, s_stereo, False
