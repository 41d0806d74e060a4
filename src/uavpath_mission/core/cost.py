"""The one shared objective (paper Eqs. 15-21), used by every planner.

``path_terms`` measures one path; ``path_cost`` folds the terms into the fitness
``F = length + w1 * (solid length + solid collisions + terrain length) + w2 * OP excess``
and ``batch_cost`` scores P paths in parallel. Planners call these directly; no function is
ever passed in, so the compiled code is cached on disk once.
"""

import math

import numpy as np
from numba import prange
from numba.cpython.unsafe.numbers import trailing_zeros

from ._jit import kernel
from .broadphase import axis_walk, solid_interval, walk_step
from .cellscan import CHUNK, candidate_mask, sort_unique
from .geometry import (
    box_interval,
    cylinder_interval,
    segment_ground_length,
    sphere_interval,
    sphere_interval_along,
)


@kernel
def _is_ground_leg(path, j):
    """True for a vertical take-off (first leg, going up) or landing (last leg, going down).

    Those legs start or end on the pad, so they are exempt from the clearance above ground
    (never from solids or bounds): the vehicle climbs or descends straight over its own pad.
    """
    last = path.shape[0] - 2
    if j != 0 and j != last:
        return False
    a = path[j]
    b = path[j + 1]
    if a[0] != b[0] or a[1] != b[1]:
        return False
    if j == 0 and b[2] > a[2]:
        return True
    return j == last and a[2] > b[2]


@kernel
def hit_buffer(world):
    """Scratch space for the broad phase's hit list (none without a grid): one entry per solid,
    plus one chunk of a cell's solids, appended before the list is next made unique."""
    n_solids = world.spheres.shape[0] + world.cylinders.shape[0] + world.boxes.shape[0]
    return np.empty(n_solids + CHUNK if world.grid_n[0] > 0 else 0, dtype=np.int64)


# The integers the callers hand to _rows_terms are wrapped in np.int64: a bare constant is typed
# as a literal, and each distinct literal made Numba compile _rows_terms again (three times for
# `plan`, about 3 s of an empty cache's start-up). Wrapped, every caller shares one signature.
GROUND_NONE = 0  # no ground test
GROUND_ALL = 1  # every leg
GROUND_FLIGHT = 2  # every leg but a vertical take-off or landing (``_is_ground_leg``)


@kernel
def _rows_terms(paths, first, last, world, op_range_m, ground_mode, out, offset):
    """The five cost terms of paths ``first .. last - 1`` of ``paths`` (P, K, 3) into
    ``out[p - offset]`` (see ``arrays.TERM_*``).

    The whole loop over paths, legs and solids sits in this one kernel on purpose: a kernel
    that is not inlined takes and releases every array it is handed (the world has 14), two
    atomic updates apiece, which per leg cost more than a dozen sphere tests. Here that
    happens once per call.

    A leg tests every solid, kind by kind (the order of the ids), unless the world has a
    broad-phase grid and both ends lie on it. Then it walks its cells
    (``broadphase.axis_walk``/``walk_step``) and tests every solid listed in a visited cell,
    a chunk at a time: a vectorised discriminant pass (``cellscan.candidate_mask``), then the
    exact test on the few it flags. The ids it enters are appended with their chords, made
    ascending and unique when the leg is done (``cellscan.sort_unique``) and the chords summed
    in id order, and the ground is tested only when a visited cell is flagged: the sums of
    testing everything, to the last bit. A leg shorter than 1e-12 m, whose exact test does
    not look at the discriminant, tests every solid.

    A solid listed in several visited cells is tested again in each: cheaper than a per-leg
    "already tested" mark, whose scattered read and store cost more than the repeats.
    """
    s = world.spheres
    c = world.cylinders
    b = world.boxes
    ns = s.shape[0]
    n = world.grid_n
    soa = world.grid_sphere_soa
    # A grid whose sphere rows do not match its lists (built by hand) is ignored, not misread.
    gridded = n[0] > 0 and soa.shape[1] == world.grid_solids.shape[0]
    n_solids = s.shape[0] + c.shape[0] + b.shape[0]
    grid_lo = world.grid_lo
    cell_m = world.grid_cell_m
    start = world.grid_start
    solids = world.grid_solids
    per_m_x = 1.0 / cell_m[0]
    per_m_y = 1.0 / cell_m[1]
    per_m_z = 1.0 / cell_m[2]
    flags = world.grid_ground
    # The leg's ends are copied into two small arrays of this call: row views of the path would
    # be reference-counted leg by leg.
    p0 = np.empty(3)
    p1 = np.empty(3)
    hits = hit_buffer(world)
    # The chord of each hit, kept beside its id: summed in id order once the walk is done.
    chords_m = np.empty(hits.shape[0])
    band_lo = world.agl_lo_m + world.terrain_pad_m
    band_hi = world.agl_hi_m - world.terrain_pad_m
    for p in range(first, last):
        path = paths[p]
        length = 0.0
        solid_len = 0.0
        solid_count = 0.0
        terrain_len = 0.0
        for j in range(path.shape[0] - 1):
            for axis in range(3):
                p0[axis] = path[j, axis]
                p1[axis] = path[j + 1, axis]
            dx = p1[0] - p0[0]
            dy = p1[1] - p0[1]
            dz = p1[2] - p0[2]
            seg_len = math.sqrt(dx * dx + dy * dy + dz * dz)
            length += seg_len
            inside = 0.0
            count = 0
            flagged = True
            walked = False
            a = dx * dx + dy * dy + dz * dz
            if gridded and a >= 1e-24:
                x0 = p0[0]
                y0 = p0[1]
                z0 = p0[2]
                # DDA state per axis: cell, last cell, t of the next crossing, t between crossings.
                # Only scalars cross kernel boundaries here (arrays would be reference-counted).
                i, i1, ti, di = axis_walk(p0[0], p1[0], grid_lo[0], cell_m[0], per_m_x, n[0])
                j_, j1, tj, dj = axis_walk(p0[1], p1[1], grid_lo[1], cell_m[1], per_m_y, n[1])
                k, k1, tk, dk = axis_walk(p0[2], p1[2], grid_lo[2], cell_m[2], per_m_z, n[2])
                if min(i, i1, j_, j1, k, k1) >= 0:  # both ends on the grid
                    walked = True
                    flagged = False
                    steps = abs(i1 - i) + abs(j1 - j_) + abs(k1 - k)
                    for q in range(steps + 1):
                        cell = i + n[0] * (j_ + n[1] * k)
                        flagged = flagged or flags[cell] != 0
                        # The next cell is found before this one's tests, which do not need it, so
                        # the walk's chain of dependent steps runs alongside them.
                        if q < steps:
                            i, j_, k, ti, tj, tk = walk_step(i, j_, k, i1, j1, k1, ti, tj, tk, di, dj, dk)
                        m1 = start[cell + 1]
                        for first_m in range(start[cell], m1, CHUNK):
                            mask = candidate_mask(soa, first_m, min(CHUNK, m1 - first_m), x0, y0, z0, dx, dy, dz, a)
                            while mask != np.uint64(0):
                                m = first_m + np.int64(trailing_zeros(mask))
                                mask &= mask - np.uint64(1)
                                sid = solids[m]
                                if sid < ns:
                                    t_in, t_out = sphere_interval_along(x0, y0, z0, dx, dy, dz, soa[0, m], soa[1, m],
                                                                        soa[2, m], soa[3, m])
                                else:
                                    t_in, t_out = solid_interval(p0, p1, s, c, b, sid)
                                # Written every time, kept by moving the end: no branch on the outcome.
                                hits[count] = sid
                                chords_m[count] = (t_out - t_in) * seg_len
                                count += 1 if t_out > t_in else 0
                            if count > n_solids:  # room for one more chunk
                                count = sort_unique(hits, chords_m, count)
                    if count > 1:
                        count = sort_unique(hits, chords_m, count)
                    for m in range(count):
                        inside += chords_m[m]
            if not walked:
                for i in range(s.shape[0]):
                    t_in, t_out = sphere_interval(p0, p1, s[i, 0], s[i, 1], s[i, 2], s[i, 3])
                    if t_out > t_in:
                        inside += (t_out - t_in) * seg_len
                        count += 1
                for i in range(c.shape[0]):
                    t_in, t_out = cylinder_interval(p0, p1, c[i, 0], c[i, 1], c[i, 2], c[i, 3], c[i, 4])
                    if t_out > t_in:
                        inside += (t_out - t_in) * seg_len
                        count += 1
                for i in range(b.shape[0]):
                    t_in, t_out = box_interval(p0, p1, b[i, 0], b[i, 1], b[i, 2], b[i, 3], b[i, 4], b[i, 5])
                    if t_out > t_in:
                        inside += (t_out - t_in) * seg_len
                        count += 1
            solid_len += inside
            solid_count += count
            if (world.terrain_on > 0.0 and flagged and ground_mode != GROUND_NONE
                    and (ground_mode == GROUND_ALL or not _is_ground_leg(path, j))):
                terrain_len += segment_ground_length(p0, p1, world.peaks, band_lo, band_hi, world.terrain_pad_m,
                                                     world.terrain_max_step_m)
        row = out[p - offset]
        row[0] = length
        row[1] = solid_len
        row[2] = solid_count
        row[3] = terrain_len
        row[4] = max(0.0, length - op_range_m)


@kernel
def segment_collision(p0, p1, world, check_ground):
    """(length inside inflated solids, solids entered, length out of the ground band) of a segment."""
    leg = np.empty((1, 2, 3))
    for axis in range(3):
        leg[0, 0, axis] = p0[axis]
        leg[0, 1, axis] = p1[axis]
    terms = np.empty((1, 5))
    mode = np.int64(GROUND_ALL if check_ground else GROUND_NONE)
    _rows_terms(leg, np.int64(0), np.int64(1), world, math.inf, mode, terms, np.int64(0))
    return terms[0, 1], int(terms[0, 2]), terms[0, 3]


@kernel
def segment_solid_terms(p0, p1, world):
    """(length inside inflated solids, number of solids entered) for one segment."""
    inside, count, _ = segment_collision(p0, p1, world, False)
    return inside, count


@kernel
def path_terms_into(path, world, op_range_m, out):
    """Write the five cost terms of one (K, 3) path into ``out`` (see ``arrays.TERM_*``)."""
    terms = np.empty((1, 5))
    _rows_terms(np.ascontiguousarray(path).reshape((1, path.shape[0], 3)), np.int64(0), np.int64(1), world, op_range_m,
                np.int64(GROUND_FLIGHT), terms, np.int64(0))
    for t in range(5):
        out[t] = terms[0, t]


@kernel
def _fitness(length, solid_len, solid_count, terrain_len, op_excess, params):
    return length + params.w1 * (solid_len + solid_count + terrain_len) + params.w2 * op_excess


@kernel
def fitness(terms, params):
    """Paper Eq. 21 with Eq. 19's "+1 per collision": the scalar every planner minimises."""
    return _fitness(terms[0], terms[1], terms[2], terms[3], terms[4], params)


@kernel
def path_cost(path, world, params):
    """Fitness of one (K, 3) path."""
    terms = np.empty(5)
    path_terms_into(path, world, params.op_range_m, terms)
    return fitness(terms, params)


# A parallel batch is cut into at most this many blocks of rows, one ``_rows_terms`` call each:
# enough to share among the threads, few enough that the per-call cost stays negligible.
# (The thread count itself cannot be read inside a kernel cached on disk.)
MAX_BLOCKS = 16


@kernel
def _chunks(n_rows):
    return min(n_rows, MAX_BLOCKS)


@kernel(parallel=True)
def batch_cost(paths, world, params, out):
    """Fitness of P paths, ``paths`` (P, K, 3), into ``out`` (P,), in blocks of rows per thread."""
    n_paths = paths.shape[0]
    blocks = _chunks(n_paths)
    for blk in prange(blocks):
        first = blk * n_paths // blocks
        last = (blk + 1) * n_paths // blocks
        terms = np.empty((last - first, 5))
        _rows_terms(paths, first, last, world, params.op_range_m, np.int64(GROUND_FLIGHT), terms, first)
        for p in range(first, last):
            out[p] = fitness(terms[p - first], params)


@kernel(parallel=True)
def batch_terms(paths, world, params, out):
    """Cost terms of P paths into ``out`` (P, N_TERMS)."""
    n_paths = paths.shape[0]
    blocks = _chunks(n_paths)
    for blk in prange(blocks):
        first = blk * n_paths // blocks
        last = (blk + 1) * n_paths // blocks
        _rows_terms(paths, first, last, world, params.op_range_m, np.int64(GROUND_FLIGHT), out, np.int64(0))
