"""Broad phase of the cost kernel: a uniform grid of boxes, each listing the solids near it.

The grid is the square decomposition's lattice (``world.broadphase`` chooses the level). Each
cell lists every grown solid that comes within ``GRID_SLACK_M`` of it and carries a ground flag
that is 0 only when every point of the cell (grown by the slack) sits inside the kernel's padded
height band. A segment visits its cells with a 3-D DDA (Amanatides & Woo); the solids it can
touch are the union of the visited lists, and when no visited cell is flagged its ground length
is exactly 0. Cells are numbered ``i + nx * (j + ny * k)``; a solid id counts spheres first, then
cylinders, then boxes, so sorting the candidates reproduces the exhaustive loop's order and the
broad phase changes no cost, not even in the last bit.

Why the slack: two DDA crossings closer in ``t`` than the rounding error may be taken in the
wrong order, so the walk can visit a neighbour instead of a cell the segment only grazes for a
few ulps. Every point of the grazed cell is then within the slack of the visited one, whose
list and flag cover it.
"""

import math

import numpy as np

from ._jit import kernel
from .geometry import box_interval, cylinder_interval, sphere_interval

GRID_SLACK_M = 1.0e-6


@kernel
def _axis_range(lo, hi, origin, size, n):
    """Cell indices [a, b] along one axis whose closed interval meets [lo, hi] (slack included)."""
    if n == 1:
        return 0, 0
    a = int(math.floor((lo - GRID_SLACK_M - origin) / size))
    b = int(math.floor((hi + GRID_SLACK_M - origin) / size))
    return max(a, 0), min(b, n - 1)


@kernel
def _cell_box(grid_lo, cell_m, n, i, axis):
    """Closed extent of cell ``i`` along ``axis``, grown by the slack (unbounded if n == 1)."""
    if n == 1:
        return -math.inf, math.inf
    lo = grid_lo[axis] + i * cell_m[axis]
    return lo - GRID_SLACK_M, lo + cell_m[axis] + GRID_SLACK_M


@kernel
def _solid_extent(spheres, cylinders, boxes, s):
    """Axis-aligned bounds (x0, y0, z0, x1, y1, z1) of solid id ``s``."""
    ns = spheres.shape[0]
    nc = cylinders.shape[0]
    if s < ns:
        x, y, z, r = spheres[s, 0], spheres[s, 1], spheres[s, 2], spheres[s, 3]
        return x - r, y - r, z - r, x + r, y + r, z + r
    if s < ns + nc:
        c = cylinders[s - ns]
        return c[0] - c[2], c[1] - c[2], c[3], c[0] + c[2], c[1] + c[2], c[4]
    b = boxes[s - ns - nc]
    return b[0], b[1], b[2], b[3], b[4], b[5]


@kernel
def _gap(v, lo, hi):
    return max(0.0, lo - v, v - hi)


@kernel
def _solid_meets_cell(spheres, cylinders, boxes, s, x0, x1, y0, y1, z0, z1):
    """Whether solid ``s`` comes within the slack of the (already grown) cell box."""
    ns = spheres.shape[0]
    nc = cylinders.shape[0]
    if s < ns:
        dx = _gap(spheres[s, 0], x0, x1)
        dy = _gap(spheres[s, 1], y0, y1)
        dz = _gap(spheres[s, 2], z0, z1)
        return dx * dx + dy * dy + dz * dz < spheres[s, 3] ** 2
    if s < ns + nc:
        c = cylinders[s - ns]
        dx = _gap(c[0], x0, x1)
        dy = _gap(c[1], y0, y1)
        return dx * dx + dy * dy < c[2] ** 2 and c[3] <= z1 and c[4] >= z0
    return True  # a box meets every cell of its index range


@kernel
def _cell_pairs(spheres, cylinders, boxes, grid_lo, cell_m, n, counts, fill, out):
    """Count (``fill`` False) or write (``fill`` True) the (cell, solid) pairs, solid by solid."""
    n_solids = spheres.shape[0] + cylinders.shape[0] + boxes.shape[0]
    for s in range(n_solids):
        ex0, ey0, ez0, ex1, ey1, ez1 = _solid_extent(spheres, cylinders, boxes, s)
        ia, ib = _axis_range(ex0, ex1, grid_lo[0], cell_m[0], n[0])
        ja, jb = _axis_range(ey0, ey1, grid_lo[1], cell_m[1], n[1])
        ka, kb = _axis_range(ez0, ez1, grid_lo[2], cell_m[2], n[2])
        for k in range(ka, kb + 1):
            z0, z1 = _cell_box(grid_lo, cell_m, n[2], k, 2)
            for j in range(ja, jb + 1):
                y0, y1 = _cell_box(grid_lo, cell_m, n[1], j, 1)
                for i in range(ia, ib + 1):
                    x0, x1 = _cell_box(grid_lo, cell_m, n[0], i, 0)
                    if not _solid_meets_cell(spheres, cylinders, boxes, s, x0, x1, y0, y1, z0, z1):
                        continue
                    cell = i + n[0] * (j + n[1] * k)
                    if fill:
                        out[counts[cell]] = s
                    counts[cell] += 1


@kernel
def build_cell_lists(spheres, cylinders, boxes, grid_lo, cell_m, n):
    """CSR ``(start, solids)``: cell ``c`` lists ``solids[start[c]:start[c + 1]]``, ascending."""
    n_cells = n[0] * n[1] * n[2]
    counts = np.zeros(n_cells, dtype=np.int64)
    dummy = np.empty(0, dtype=np.int64)
    _cell_pairs(spheres, cylinders, boxes, grid_lo, cell_m, n, counts, False, dummy)
    start = np.zeros(n_cells + 1, dtype=np.int64)
    for c in range(n_cells):
        start[c + 1] = start[c] + counts[c]
    solids = np.empty(start[n_cells], dtype=np.int64)
    cursor = start[:n_cells].copy()
    # Solids are visited in id order, so every cell's list comes out sorted.
    _cell_pairs(spheres, cylinders, boxes, grid_lo, cell_m, n, cursor, True, solids)
    return start, solids


@kernel
def ground_flags(column_ground, grid_lo, cell_m, n, band_lo, band_hi):
    """(n_cells,) int8: 1 where the padded band may be left, from each column's ground (min, max).

    ``column_ground[i + nx * j]`` bounds the ground over column (i, j) grown by the slack; a cell
    is clear (0) when its lowest point is at least ``band_lo`` above the highest ground and its
    highest point at most ``band_hi`` above the lowest ground.
    """
    n_cols = n[0] * n[1]
    flags = np.empty(n_cols * n[2], dtype=np.int8)
    for k in range(n[2]):
        z0, z1 = _cell_box(grid_lo, cell_m, n[2], k, 2)
        for col in range(n_cols):
            clear = z0 - column_ground[col, 1] >= band_lo and z1 - column_ground[col, 0] <= band_hi
            flags[col + n_cols * k] = 0 if clear else 1
    return flags


@kernel
def _index(v, origin, per_m, n):
    """Cell index of coordinate ``v`` on one axis (``per_m`` = 1 / cell side), or -1 off the grid."""
    if n == 1:
        return 0
    f = (v - origin) * per_m
    if not (f >= 0.0 and f <= n):  # also rejects NaN
        return -1
    return min(int(f), n - 1)


@kernel
def solid_interval(p0, p1, spheres, cylinders, boxes, s):
    """Parameter interval of the segment inside solid id ``s`` (spheres, cylinders, boxes)."""
    ns = spheres.shape[0]
    nc = cylinders.shape[0]
    if s < ns:
        return sphere_interval(p0, p1, spheres[s, 0], spheres[s, 1], spheres[s, 2], spheres[s, 3])
    if s < ns + nc:
        c = s - ns
        return cylinder_interval(p0, p1, cylinders[c, 0], cylinders[c, 1], cylinders[c, 2], cylinders[c, 3],
                                 cylinders[c, 4])
    b = s - ns - nc
    return box_interval(p0, p1, boxes[b, 0], boxes[b, 1], boxes[b, 2], boxes[b, 3], boxes[b, 4], boxes[b, 5])


@kernel
def axis_walk(v0, v1, origin, size, per_m, n):
    """(first cell, last cell, t of the first crossing, t between crossings) on one axis.

    ``per_m`` is ``1 / size``: products by reciprocals instead of four divisions per axis, a
    sizeable part of a short leg's walk. They move a cell index or a crossing by an ulp or two,
    far inside ``GRID_SLACK_M``, so the visited lists still cover every point of the segment.
    """
    a = _index(v0, origin, per_m, n)
    b = _index(v1, origin, per_m, n)
    if a < 0 or b < 0 or a == b:
        return a, b, math.inf, math.inf
    boundary = origin + (a + 1 if b > a else a) * size
    per_d = 1.0 / (v1 - v0)
    return a, b, (boundary - v0) * per_d, size * abs(per_d)


@kernel
def walk_step(i, j, k, i1, j1, k1, ti, tj, tk, di, dj, dk):
    """One DDA step to the face neighbour whose boundary comes first: the new (i, j, k, ti, tj, tk).

    Axes already at their last cell never step again: their t is pushed to infinity. A walk of
    ``|i1 - i| + |j1 - j| + |k1 - k|`` steps therefore ends in the end point's cell.

    The axis is picked by comparing the t alone (an axis at its last cell has an infinite t, one
    that is not a finite t; ties go to x, then y) and every update is a select: along a slanted
    leg the axis changes with no pattern a branch predictor could learn. On its own this walk
    is slower than a branchy one (each step waits for the last), but inside the cost kernel the
    exact tests overlap it instead of being flushed by mispredictions: 1000 spheres, K = 5,
    231 -> 217 ns a leg.
    """
    step_x = (ti <= tj) & (ti <= tk)
    step_y = (not step_x) & (tj <= tk)
    step_z = not (step_x | step_y)
    i_next = i + ((1 if i1 > i else -1) if step_x else 0)
    j_next = j + ((1 if j1 > j else -1) if step_y else 0)
    k_next = k + ((1 if k1 > k else -1) if step_z else 0)
    ti = math.inf if i_next == i1 else (ti + di if step_x else ti)
    tj = math.inf if j_next == j1 else (tj + dj if step_y else tj)
    tk = math.inf if k_next == k1 else (tk + dk if step_z else tk)
    return i_next, j_next, k_next, ti, tj, tk


@kernel
def segment_cells(p0, p1, grid_lo, cell_m, n, out):
    """Number of cells the segment visits, their ids in ``out`` in walk order; -1 off the grid.

    The cost kernel's walk (``cost._leg_collision``); ``out`` needs ``n[0] + n[1] + n[2]`` entries.
    """
    i, i1, ti, di = axis_walk(p0[0], p1[0], grid_lo[0], cell_m[0], 1.0 / cell_m[0], n[0])
    j, j1, tj, dj = axis_walk(p0[1], p1[1], grid_lo[1], cell_m[1], 1.0 / cell_m[1], n[1])
    k, k1, tk, dk = axis_walk(p0[2], p1[2], grid_lo[2], cell_m[2], 1.0 / cell_m[2], n[2])
    if min(i, i1, j, j1, k, k1) < 0:
        return -1
    steps = abs(i1 - i) + abs(j1 - j) + abs(k1 - k)
    for q in range(steps + 1):
        out[q] = i + n[0] * (j + n[1] * k)
        if q < steps:
            i, j, k, ti, tj, tk = walk_step(i, j, k, i1, j1, k1, ti, tj, tk, di, dj, dk)
    return steps + 1
