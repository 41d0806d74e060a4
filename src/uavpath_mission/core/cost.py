"""The one shared objective (paper Eqs. 15-21), used by every planner.

``path_terms`` measures one path; ``path_cost`` folds the terms into the fitness
``F = length + w1 * (solid length + solid collisions + terrain length) + w2 * OP excess``
and ``batch_cost`` scores P paths in parallel. Planners call these directly; no function is
ever passed in, so the compiled code is cached on disk once.
"""

import math

import numpy as np
from numba import prange

from ._jit import kernel
from .arrays import N_TERMS
from .broadphase import segment_candidates
from .geometry import (
    box_interval,
    cylinder_interval,
    segment_ground_length,
    sphere_interval,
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
def _solid_chord(p0, p1, world, s):
    """Parameter interval of the segment inside solid id ``s`` (spheres, cylinders, boxes)."""
    ns = world.spheres.shape[0]
    nc = world.cylinders.shape[0]
    if s < ns:
        q = world.spheres[s]
        return sphere_interval(p0, p1, q[0], q[1], q[2], q[3])
    if s < ns + nc:
        c = world.cylinders[s - ns]
        return cylinder_interval(p0, p1, c[0], c[1], c[2], c[3], c[4])
    b = world.boxes[s - ns - nc]
    return box_interval(p0, p1, b[0], b[1], b[2], b[3], b[4], b[5])


@kernel
def candidate_buffer(world):
    """Scratch space for the broad phase's candidate list (empty without a grid)."""
    return np.empty(16 if world.grid_n[0] > 0 else 0, dtype=np.int64)


@kernel
def segment_collision(p0, p1, world, check_ground):
    """(length inside inflated solids, solids entered, length out of the ground band) of a segment."""
    inside, count, ground, _ = segment_collision_buf(p0, p1, world, check_ground, candidate_buffer(world))
    return inside, count, ground


@kernel
def segment_collision_buf(p0, p1, world, check_ground, buf):
    """``segment_collision`` with the caller's candidate buffer; returns it (maybe grown) last.

    With a broad-phase grid only the solids listed in the visited cells are tested, in id
    order, and the ground only when a visited cell is flagged: the same sums as testing all.
    """
    dx = p1[0] - p0[0]
    dy = p1[1] - p0[1]
    dz = p1[2] - p0[2]
    seg_len = math.sqrt(dx * dx + dy * dy + dz * dz)
    inside = 0.0
    count = 0
    flagged = True
    n = -1
    if world.grid_n[0] > 0:
        buf, n, flagged = segment_candidates(p0, p1, world.grid_lo, world.grid_cell_m, world.grid_n,
                                             world.grid_start, world.grid_solids, world.grid_ground, buf)
        for m in range(n):
            t_in, t_out = _solid_chord(p0, p1, world, buf[m])
            if t_out > t_in:
                inside += (t_out - t_in) * seg_len
                count += 1
    if n < 0:  # no grid, or the segment leaves it: every solid, kind by kind (same id order)
        s = world.spheres
        for i in range(s.shape[0]):
            t_in, t_out = sphere_interval(p0, p1, s[i, 0], s[i, 1], s[i, 2], s[i, 3])
            if t_out > t_in:
                inside += (t_out - t_in) * seg_len
                count += 1
        c = world.cylinders
        for i in range(c.shape[0]):
            t_in, t_out = cylinder_interval(p0, p1, c[i, 0], c[i, 1], c[i, 2], c[i, 3], c[i, 4])
            if t_out > t_in:
                inside += (t_out - t_in) * seg_len
                count += 1
        b = world.boxes
        for i in range(b.shape[0]):
            t_in, t_out = box_interval(p0, p1, b[i, 0], b[i, 1], b[i, 2], b[i, 3], b[i, 4], b[i, 5])
            if t_out > t_in:
                inside += (t_out - t_in) * seg_len
                count += 1
    ground = 0.0
    if check_ground and world.terrain_on > 0.0 and flagged:
        lo = world.agl_lo_m + world.terrain_pad_m
        hi = world.agl_hi_m - world.terrain_pad_m
        ground = segment_ground_length(p0, p1, world.peaks, lo, hi, world.terrain_pad_m,
                                       world.terrain_max_step_m)
    return inside, count, ground, buf


@kernel
def segment_solid_terms(p0, p1, world):
    """(length inside inflated solids, number of solids entered) for one segment."""
    inside, count, _ = segment_collision(p0, p1, world, False)
    return inside, count


@kernel
def path_terms_into(path, world, op_range_m, out):
    """Write the five cost terms of one (K, 3) path into ``out`` (see ``arrays.TERM_*``)."""
    length = 0.0
    solid_len = 0.0
    solid_count = 0.0
    terrain_len = 0.0
    buf = candidate_buffer(world)
    for j in range(path.shape[0] - 1):
        p0 = path[j]
        p1 = path[j + 1]
        dx = p1[0] - p0[0]
        dy = p1[1] - p0[1]
        dz = p1[2] - p0[2]
        length += math.sqrt(dx * dx + dy * dy + dz * dz)
        inside, count, ground, buf = segment_collision_buf(p0, p1, world, not _is_ground_leg(path, j), buf)
        solid_len += inside
        solid_count += count
        terrain_len += ground
    out[0] = length
    out[1] = solid_len
    out[2] = solid_count
    out[3] = terrain_len
    out[4] = max(0.0, length - op_range_m)


@kernel
def fitness(terms, params):
    """Paper Eq. 21 with Eq. 19's "+1 per collision": the scalar every planner minimises."""
    collision = terms[1] + terms[2] + terms[3]
    return terms[0] + params.w1 * collision + params.w2 * terms[4]


@kernel
def path_cost(path, world, params):
    """Fitness of one (K, 3) path."""
    terms = np.empty(N_TERMS)
    path_terms_into(path, world, params.op_range_m, terms)
    return fitness(terms, params)


@kernel(parallel=True)
def batch_cost(paths, world, params, out):
    """Fitness of P paths, ``paths`` (P, K, 3), into ``out`` (P,), one thread per path."""
    for p in prange(paths.shape[0]):
        out[p] = path_cost(paths[p], world, params)


@kernel(parallel=True)
def batch_terms(paths, world, params, out):
    """Cost terms of P paths into ``out`` (P, N_TERMS)."""
    for p in prange(paths.shape[0]):
        path_terms_into(paths[p], world, params.op_range_m, out[p])
