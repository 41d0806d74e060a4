"""The cost kernel's test of one cell's solids, in two passes, and its list of hits.

A cell's spheres sit in structure-of-arrays rows (``WorldArrays.grid_sphere_soa``: centre x, y, z
and radius, one row each, in the order of ``grid_solids``). The first pass, ``candidate_mask``,
computes for up to ``CHUNK`` of them the discriminant of the exact test's quadratic with the
same operations as ``geometry.sphere_interval_along``, so with the same bits, and sets a bit
where it is positive. The loop has no branch, so LLVM runs it on four spheres at a time (AVX2,
with ``fastmath`` off; the vector and scalar code round alike). A segment can only enter a
sphere whose discriminant is positive, so the exact test, which needs a square root and two
divisions, runs only for the set bits: at 1000 spheres about two of the ~70 a leg lists.
Cylinders and boxes have an infinite radius there: their bit is always set and they get their
own exact test.

The entered solids are appended to the hit list unsorted, with their chords, and sorted (and a
solid entered from two cells kept once) when the leg is done, so the chords are still summed
in id order; an insertion per hit cost more, as did a branch per tested solid.
"""

import numpy as np

from ._jit import kernel

CHUNK = 64  # bits in a mask


@kernel
def candidate_mask(soa, first, count, x0, y0, z0, dx, dy, dz, a):
    """Bit ``q`` set where sphere row ``first + q`` (``q < count <= CHUNK``) has a positive
    discriminant with the segment from (x0, y0, z0) along (dx, dy, dz), ``a = |d|^2``.

    The row index is unsigned: a signed one makes Numba wrap negative indices, a select per
    element that turns the contiguous loads into gathers.
    """
    mask = np.uint64(0)
    for q in range(count):
        m = np.uint64(first + q)
        fx = x0 - soa[0, m]
        fy = y0 - soa[1, m]
        fz = z0 - soa[2, m]
        r = soa[3, m]
        b = 2.0 * (fx * dx + fy * dy + fz * dz)
        c = fx * fx + fy * fy + fz * fz - r * r
        mask |= np.uint64(1 if b * b - 4.0 * a * c > 0.0 else 0) << np.uint64(q)
    return mask


@kernel
def sort_unique(ids, values, count):
    """Sort ``ids[:count]`` ascending with ``values`` beside them, keeping one of each id; the
    new count. A solid met from two cells has the same chord both times (the same test on the
    same numbers), so which copy is kept does not matter."""
    for q in range(1, count):
        s = ids[q]
        v = values[q]
        m = q
        while m > 0 and ids[m - 1] > s:
            ids[m] = ids[m - 1]
            values[m] = values[m - 1]
            m -= 1
        ids[m] = s
        values[m] = v
    kept = min(count, 1)
    for q in range(1, count):
        if ids[q] != ids[kept - 1]:
            ids[kept] = ids[q]
            values[kept] = values[q]
            kept += 1
    return kept
