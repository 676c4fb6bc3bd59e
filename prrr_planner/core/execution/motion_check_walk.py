"""Compiled walk of the motion check (numba, ``nogil``): which samples, in which order, and their verdict.

The reference (:func:`~prrr_planner.core.execution.motion_check.check_motion`) checks the samples chunk by
chunk and reports, per chunk, the first check that fails anywhere in it; then it bisects the intervals
whose dexterity bound is not proven (:mod:`.motion_bound`). :func:`_check_kernel` is that loop one sample
at a time. :func:`check_in_halves` gives the same Refusal for a motion of one chunk (the usual case) with
the chunk's samples in two halves at once (:func:`~prrr_planner.core.execution.side_thread.both`): every sample is
checked on its own (Newton from its segment's waypoint poses), so the halves share nothing but the first
sample's det A sign, which is taken first.
"""

from __future__ import annotations

import numpy as np

from ..jit import jit
from ..kinematics.geometry import as_geometry
from . import side_thread
from .motion_bound import DEPTH
from .motion_bound_compiled import HI, LO, SEG, first_intervals, halves, lower_bound
from .motion_check_compiled import _BOUND, _DEXTERITY, _NONE, _TYPE_TWO, Refusal, _check_sample, _sample

HALVES_FROM = 48              # waypoints from which a one-chunk motion is checked in two halves at once


@jit(inline=True)
def _where(idx, first, inner, n, T):
    """(segment, fraction) of sample idx of the chunk from segment ``first`` (the last: the final waypoint)."""
    if idx < inner:
        return first + idx // n, (idx % n) / n
    return max(T - 2, 0), 1.0


@jit
def _chunk_size(T, first, rules):
    """(inner, count): the samples of the chunk from segment ``first`` inside segments, and in all."""
    inner = (min(first + rules.per_chunk, T - 1) - first) * rules.substeps
    return inner, inner + (1 if first + rules.per_chunk >= T - 1 else 0)


@jit(nogil=True)
def chunk_samples(times, positions, velocities, accelerations, degree, wp, first, lo, hi, geometry, rules, ref,
                  ref_known, dex):
    """Check samples ``lo`` .. ``hi`` - 1 of the chunk from segment ``first`` (see :func:`_check_chunk`).

    Returns (code, sample of the refusal, its value, joint, lowest dexterity, det A sign reference, whether
    it is known). Two parts of a chunk combine into the whole chunk's result: the lower code wins, the
    earlier part on a tie (given the first sample's reference, the later part checks as it would in order).
    """
    geo = as_geometry(geometry)
    T, n = times.shape[0], rules.substeps
    inner = _chunk_size(T, first, rules)[0]
    q = np.empty(6)
    best, at, best_value, best_joint, lowest = _NONE, -1, np.nan, -1, np.inf
    for idx in range(lo, hi):
        sg, s = _where(idx, first, inner, n, T)
        nx = min(sg + 1, T - 1)
        _sample(times, positions, velocities, accelerations, degree, times[sg] + s * (times[nx] - times[sg]), q)
        take_ref = not ref_known and idx == 0
        code, value, joint, f, sign = _check_sample(q, wp, sg, nx, s, geo, rules, ref, ref_known, take_ref)
        if take_ref and (code == 0 or code >= _TYPE_TWO):
            ref, ref_known = sign, True
        if code == 0 or code >= _DEXTERITY:
            lowest = min(lowest, f)
        if code == 0:
            dex[first * n + idx] = f
        if code != 0 and code < best:
            best, at, best_value, best_joint = code, idx, value, joint
    return best, at, best_value, best_joint, lowest, ref, ref_known


@jit
def _check_chunk(times, positions, velocities, accelerations, degree, wp, first, geometry, rules, ref, ref_known, dex):
    """Check the samples of segments first .. first + per_chunk (and the final waypoint if they are the last).

    The dexterity of every safe sample goes into ``dex``, indexed as the whole motion's samples.

    Returns (code, sample of the refusal, its dexterity or joint value, joint, lowest dexterity, samples,
    det A sign reference, whether it is known): the lowest refusal code any sample has, at the first
    sample with it, as the reference reports the first check that fails anywhere in the chunk.
    """
    count = _chunk_size(times.shape[0], first, rules)[1]
    best, at, best_value, best_joint, lowest, ref, ref_known = chunk_samples(
        times, positions, velocities, accelerations, degree, wp, first, 0, count, geometry, rules, ref, ref_known, dex)
    return best, at, best_value, best_joint, lowest, count, ref, ref_known


@jit
def chunk_refusal(times, first, code, at, value, joint, ref, ref_known, rules, samples):
    """The Refusal of a chunk whose samples gave ``code`` at sample ``at`` (code _NONE: none)."""
    T = times.shape[0]
    if code > _TYPE_TWO and ref_known and ref == 0.0:
        # Reference: "flip.any() or ref == 0" at argmax(flip), i.e. sample 0 when nothing flips.
        return Refusal(_TYPE_TWO, times[first], first, 0.0, np.nan, -1, np.nan, samples)
    if code != _NONE:
        inner = _chunk_size(T, first, rules)[0]
        sg, s = _where(at, first, inner, rules.substeps, T)
        t = times[sg] + s * (times[min(sg + 1, T - 1)] - times[sg])
        return Refusal(code, t, sg, s, value, joint, np.nan, samples)
    return Refusal(_NONE, np.nan, -1, np.nan, np.nan, -1, np.nan, samples)


@jit(nogil=True)
def _check_chunks(times, positions, velocities, accelerations, degree, wp, geometry, rules, dex):
    """Every chunk in order, as the reference walks them.

    Returns (the first chunk's Refusal, or code _NONE with the lowest dexterity and the samples of all;
    the det A sign reference).
    """
    T = times.shape[0]
    lowest, samples, first, ref, ref_known = np.inf, 0, 0, np.nan, False
    while first < T - 1:
        code, at, value, joint, chunk_min, count, ref, ref_known = _check_chunk(
            times, positions, velocities, accelerations, degree, wp, first, geometry, rules, ref, ref_known, dex)
        samples += count
        out = chunk_refusal(times, first, code, at, value, joint, ref, ref_known, rules, samples)
        if out.code != _NONE:
            return out, ref
        lowest = min(lowest, chunk_min)
        first += rules.per_chunk
    return Refusal(_NONE, np.nan, -1, np.nan, np.nan, -1, lowest, samples), ref


@jit
def first_reference(times, positions, velocities, accelerations, degree, wp, geometry, rules):
    """The det A sign of the motion's first sample and whether it is known (as the first chunk takes it)."""
    geo = as_geometry(geometry)
    q = np.empty(6)
    _sample(times, positions, velocities, accelerations, degree, times[0], q)
    code, _, _, _, sign = _check_sample(q, wp, 0, min(1, times.shape[0] - 1), 0.0, geo, rules, np.nan, False, True)
    return (sign, True) if code == 0 or code >= _TYPE_TWO else (np.nan, False)


@jit
def bisect_rest(times, positions, velocities, accelerations, degree, wp, geometry, rules, dex, ref, lowest, samples):
    """After every chunk passed (``lowest``, ``samples`` theirs): the bisection of the unproven intervals."""
    geo = as_geometry(geometry)
    out = _bisect(times, positions, velocities, accelerations, degree, wp, geo, rules, dex, ref)
    return Refusal(out.code, out.t, out.seg, out.s, out.value, out.joint, min(lowest, out.lowest),
                   samples + out.samples)


@jit(nogil=True)
def _check_kernel(times, positions, velocities, accelerations, degree, wp, geometry, rules):
    """:func:`check_motion`'s loop over chunks and :func:`_check_segments`, one sample at a time: a Refusal."""
    T = times.shape[0]
    dex = np.empty((T - 1) * rules.substeps + 1)
    out, ref = _check_chunks(times, positions, velocities, accelerations, degree, wp, geometry, rules, dex)
    if out.code != _NONE:
        return out
    return bisect_rest(times, positions, velocities, accelerations, degree, wp, geometry, rules, dex, ref, out.lowest,
                       out.samples)


@jit
def _bisect(times, positions, velocities, accelerations, degree, wp, geo, rules, dex, ref):
    """The reference's ``_bisect``: check the midpoints of the unproven intervals round by round (a Refusal)."""
    rows = np.empty((dex.shape[0] - 1, 6))
    count = first_intervals(times, dex, rules.substeps, rules.min_dexterity, rows)
    lowest, samples, chunk = np.inf, 0, rules.chunk_samples
    q = np.empty(6)
    for depth in range(1, DEPTH + 1):
        if count == 0:
            break
        mid, f_mid = np.empty(count), np.empty(count)
        best, at, best_value, best_joint = _NONE, -1, np.nan, -1
        for i in range(count):
            sg = int(rows[i, SEG])
            mid[i] = 0.5 * (rows[i, LO] + rows[i, HI])
            _sample(times, positions, velocities, accelerations, degree,
                    times[sg] + mid[i] * (times[sg + 1] - times[sg]), q)
            code, value, joint, f, _ = _check_sample(q, wp, sg, sg + 1, mid[i], geo, rules, ref, True, False)
            f_mid[i] = f
            if code == 0:
                lowest = min(lowest, f)
            elif code < best:
                best, at, best_value, best_joint = code, i, value, joint
            if (i + 1) % chunk == 0 or i + 1 == count:          # the end of one of the reference's chunks
                samples += i % chunk + 1
                if best != _NONE:
                    sg = int(rows[at, SEG])
                    return Refusal(best, times[sg] + mid[at] * (times[sg + 1] - times[sg]), sg, mid[at],
                                   best_value, best_joint, np.nan, samples)
        out = np.empty((2 * count, 6))
        kept = halves(times, rows, count, mid, f_mid, rules.min_dexterity, out)
        if depth == DEPTH and kept > 0:
            sg, s = int(out[0, SEG]), out[0, LO]
            return Refusal(_BOUND, times[sg] + s * (times[sg + 1] - times[sg]), sg, s, lower_bound(times, out[0]),
                           -1, np.nan, samples)
        rows, count = out, kept
    return Refusal(0, np.nan, -1, np.nan, np.nan, -1, lowest, samples)


def check_in_halves(times, positions, velocities, accelerations, degree, wp, geo, rules) -> Refusal:
    """:func:`_check_kernel`'s Refusal, a motion of one chunk checked in two halves at once where that pays.

    The halves combine as one chunk: the lower refusal code wins, the earlier half on a tie (each half
    reports its first sample with its lowest code); the bisection runs after both, on all samples.
    """
    T, n = times.shape[0], rules.substeps
    if T < HALVES_FROM or T - 1 > rules.per_chunk:
        return _check_kernel(times, positions, velocities, accelerations, degree, wp, geo, rules)
    ref, known = first_reference(times, positions, velocities, accelerations, degree, wp, geo, rules)
    if not known:                     # the first sample is refused: the chunk is, as it comes
        return _check_kernel(times, positions, velocities, accelerations, degree, wp, geo, rules)
    count = (T - 1) * n + 1
    mid = count // 2
    dex = np.empty(count)
    head, tail = side_thread.both(
        lambda: chunk_samples(times, positions, velocities, accelerations, degree, wp, 0, 0, mid, geo, rules,
                              np.nan, False, dex),
        lambda: chunk_samples(times, positions, velocities, accelerations, degree, wp, 0, mid, count, geo, rules,
                              ref, True, dex))
    code, at, value, joint = head[:4] if head[0] <= tail[0] else tail[:4]
    out = chunk_refusal(times, 0, code, at, value, joint, ref, True, rules, count)
    if out.code != _NONE:
        return out
    return bisect_rest(times, positions, velocities, accelerations, degree, wp, geo, rules, dex, ref,
                       min(head[4], tail[4]), count)
