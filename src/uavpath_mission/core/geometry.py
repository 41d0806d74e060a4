"""Exact segment-versus-solid chords and the sampled segment-versus-terrain test.

A segment is ``p(t) = p0 + t (p1 - p0)``, ``t`` in [0, 1]. Each ``*_interval`` kernel returns
the parameter interval ``(t_in, t_out)`` spent strictly inside the solid, empty when
``t_out <= t_in``; the chord length is ``(t_out - t_in) * |p1 - p0|``. A tangent segment has an
empty interval, so touching the inflated boundary is not a collision.
"""

import math

import numpy as np

from ._jit import kernel


@kernel
def _quadratic_interval(a, b, c):
    """Interval where ``a t^2 + b t + c < 0`` intersected with [0, 1]; (1, 0) when empty."""
    if a < 1e-24:
        # No motion in the quadratic's plane (under 1e-12 m, where a^2 would underflow the
        # discriminant): the segment is a point there, inside everywhere or nowhere.
        if c < 0.0:
            return 0.0, 1.0
        return 1.0, 0.0
    disc = b * b - 4.0 * a * c
    if disc <= 0.0:
        return 1.0, 0.0
    root = math.sqrt(disc)
    # Numerically stable roots: avoid subtracting nearly equal numbers.
    q = -0.5 * (b + math.copysign(root, b))
    t1 = q / a
    t2 = c / q if q != 0.0 else t1
    lo = min(t1, t2)
    hi = max(t1, t2)
    return max(lo, 0.0), min(hi, 1.0)


@kernel
def sphere_interval(p0, p1, cx, cy, cz, r):
    return sphere_interval_along(p0[0], p0[1], p0[2], p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2], cx, cy, cz, r)


@kernel
def sphere_interval_along(x0, y0, z0, dx, dy, dz, cx, cy, cz, r):
    """``sphere_interval`` of the segment from (x0, y0, z0) along (dx, dy, dz): the same code, so
    the same bits. Scalars only, so a loop over many spheres keeps the segment in registers
    (an array argument is re-read after every store the compiler cannot rule out as aliasing it).
    """
    fx = x0 - cx
    fy = y0 - cy
    fz = z0 - cz
    a = dx * dx + dy * dy + dz * dz
    b = 2.0 * (fx * dx + fy * dy + fz * dz)
    c = fx * fx + fy * fy + fz * fz - r * r
    return _quadratic_interval(a, b, c)


@kernel
def _slab(p0, d, lo, hi, t_in, t_out):
    """Clip (t_in, t_out) to the open slab lo < p0 + t d < hi along one axis."""
    if d == 0.0:
        if p0 <= lo or p0 >= hi:
            return 1.0, 0.0
        return t_in, t_out
    ta = (lo - p0) / d
    tb = (hi - p0) / d
    if ta > tb:
        ta, tb = tb, ta
    return max(t_in, ta), min(t_out, tb)


@kernel
def cylinder_interval(p0, p1, cx, cy, r, z_lo, z_hi):
    dx = p1[0] - p0[0]
    dy = p1[1] - p0[1]
    fx = p0[0] - cx
    fy = p0[1] - cy
    a = dx * dx + dy * dy
    b = 2.0 * (fx * dx + fy * dy)
    c = fx * fx + fy * fy - r * r
    t_in, t_out = _quadratic_interval(a, b, c)
    if t_out <= t_in:
        return t_in, t_out
    return _slab(p0[2], p1[2] - p0[2], z_lo, z_hi, t_in, t_out)


@kernel
def box_interval(p0, p1, lo_x, lo_y, lo_z, hi_x, hi_y, hi_z):
    t_in, t_out = 0.0, 1.0
    t_in, t_out = _slab(p0[0], p1[0] - p0[0], lo_x, hi_x, t_in, t_out)
    if t_out <= t_in:
        return t_in, t_out
    t_in, t_out = _slab(p0[1], p1[1] - p0[1], lo_y, hi_y, t_in, t_out)
    if t_out <= t_in:
        return t_in, t_out
    return _slab(p0[2], p1[2] - p0[2], lo_z, hi_z, t_in, t_out)


@kernel
def terrain_height(peaks, x, y):
    """Ground height at (x, y): the sum of Gaussian peaks (0 for flat ground)."""
    h = 0.0
    for i in range(peaks.shape[0]):
        ex = x - peaks[i, 1]
        ey = y - peaks[i, 2]
        h += peaks[i, 0] * math.exp(-(ex * ex + ey * ey) / peaks[i, 3])
    return h


@kernel
def _band_margin(peaks, x, y, z, lo, hi):
    """Signed distance into the allowed band lo <= z - h(x, y) <= hi (negative = violation)."""
    agl = z - terrain_height(peaks, x, y)
    return min(agl - lo, hi - agl)


@kernel
def segment_terrain_length(p0, p1, peaks, lo, hi, step_m):
    """Length of the segment whose height above ground leaves [lo, hi] (sampled, Eq. 20).

    Samples every ``step_m`` along the segment; between two samples the margin is taken as
    linear, so a partly violating interval contributes its interpolated share.
    """
    dx, dy, dz, length, n, ds = _sampling(p0, p1, step_m)
    m_prev = _band_margin(peaks, p0[0], p0[1], p0[2], lo, hi)
    total = 0.0
    for k in range(1, n + 1):
        t = k / n
        m = _band_margin(peaks, p0[0] + t * dx, p0[1] + t * dy, p0[2] + t * dz, lo, hi)
        total += _outside_share(m_prev, m, ds)
        m_prev = m
    return total


@kernel
def _sampling(p0, p1, step_m):
    """(dx, dy, dz, length, n, ds): the segment cut into n equal intervals of ds <= step_m."""
    dx = p1[0] - p0[0]
    dy = p1[1] - p0[1]
    dz = p1[2] - p0[2]
    length = math.sqrt(dx * dx + dy * dy + dz * dz)
    n = max(1, int(math.ceil(length / step_m)))
    return dx, dy, dz, length, n, length / n


@kernel
def _outside_share(m_prev, m, ds):
    """Length of an interval of ds out of the band, its margin linear between m_prev and m."""
    if m_prev < 0.0 and m < 0.0:
        return ds
    if m_prev < 0.0:
        return ds * ((-m_prev) / (m - m_prev))
    if m < 0.0:
        return ds * ((-m) / (m_prev - m))
    return 0.0


# The adaptive ground test bounds the slope separately on pieces of at most this length.
GROUND_PIECE_M = 4.0


@kernel
def peak_slope_bound(peaks, x_lo, y_lo, x_hi, y_hi):
    """Upper bound on |grad h| over the rectangle: each peak's slope at its nearest distance.

    A peak's slope ``2 H r / s exp(-r^2 / s)`` is largest at ``r = sqrt(s / 2)`` and falls
    beyond, so over a rectangle at distance ``d`` it is at most the slope at ``max(d, sqrt(s/2))``.
    """
    g = 0.0
    for i in range(peaks.shape[0]):
        a = peaks[i, 1]
        b = peaks[i, 2]
        s = peaks[i, 3]
        dx = max(0.0, x_lo - a, a - x_hi)
        dy = max(0.0, y_lo - b, b - y_hi)
        r = max(math.sqrt(dx * dx + dy * dy), math.sqrt(s / 2.0))
        e = (r * r) / s
        if e <= 700.0:  # beyond, the slope underflows to 0 (and inf * 0 would be NaN)
            g += abs(peaks[i, 0]) * 2.0 * r / s * math.exp(-e)
    return g


@kernel
def _share_below(z0, z1, level):
    """Share of t in [0, 1] where z0 + t (z1 - z0) < level."""
    if z0 == z1:
        return 1.0 if z0 < level else 0.0
    t = (level - z0) / (z1 - z0)
    t = min(max(t, 0.0), 1.0)
    return t if z0 < z1 else 1.0 - t


@kernel
def flat_band_length(z0, z1, lo, hi, length):
    """Exact length of a segment over flat ground (h = 0) whose height leaves [lo, hi]."""
    below = _share_below(z0, z1, lo)
    above = 1.0 - _share_below(z0, z1, hi)
    if z0 == z1 and z0 == hi:
        above = 0.0
    return length * min(1.0, below + above)


# Lipschitz certificates must beat this much floating-point error in the margins (metres).
CERTIFY_TOL_M = 1e-9
STACK_DEPTH = 64  # pending sample intervals of the pruned ground test (n < 2^60 samples)


@kernel
def _sample_margin(p0, dx, dy, dz, k, n, peaks, lo, hi):
    """Band margin at sample k of n, at the very point ``segment_terrain_length`` samples."""
    t = k / n
    return _band_margin(peaks, p0[0] + t * dx, p0[1] + t * dy, p0[2] + t * dz, lo, hi)


@kernel
def _pruned_terrain_length(p0, p1, peaks, lo, hi, step_m, slope, stack_i, stack_m):
    """``segment_terrain_length(p0, p1, peaks, lo, hi, step_m)``, bit for bit, sampling less.

    The margin changes along the segment by at most ``lip`` per metre (``slope`` bounds the
    ground's gradient over the segment's footprint), so a run of samples whose end margins m_i
    and m_j satisfy (m_i + m_j - lip * distance) / 2 > 0 has a positive margin at every sample
    in between: those intervals add nothing, and they are skipped unsampled. Runs that are not
    certified are halved; the intervals that remain are scored, in order, from the same samples
    by the same rule, so the sum is the same to the last bit. Legs well inside the band cost a
    handful of samples instead of one per few centimetres over steep ground.
    """
    dx, dy, dz, length, n, ds = _sampling(p0, p1, step_m)
    if length == 0.0:
        return 0.0
    lip = (abs(dz) + slope * math.sqrt(dx * dx + dy * dy)) / length
    total = 0.0
    top = 0
    stack_i[0, 0] = 0
    stack_i[0, 1] = n
    stack_m[0, 0] = _band_margin(peaks, p0[0], p0[1], p0[2], lo, hi)
    stack_m[0, 1] = _sample_margin(p0, dx, dy, dz, n, n, peaks, lo, hi)
    top = 1
    while top > 0:
        top -= 1
        i = stack_i[top, 0]
        j = stack_i[top, 1]
        m_prev = stack_m[top, 0]
        m = stack_m[top, 1]
        if j - i == 1:
            total += _outside_share(m_prev, m, ds)
            continue
        if 0.5 * (m_prev + m - lip * ((j - i) * ds)) > CERTIFY_TOL_M:
            continue
        mid = (i + j) // 2
        m_mid = _sample_margin(p0, dx, dy, dz, mid, n, peaks, lo, hi)
        # Right half first, so the left half is scored first: the intervals add up in order.
        stack_i[top, 0] = mid
        stack_i[top, 1] = j
        stack_m[top, 0] = m_mid
        stack_m[top, 1] = m
        stack_i[top + 1, 0] = i
        stack_i[top + 1, 1] = mid
        stack_m[top + 1, 0] = m_prev
        stack_m[top + 1, 1] = m_mid
        top += 2
    return total


@kernel
def segment_ground_length(p0, p1, peaks, lo, hi, pad_m, max_step_m):
    """``segment_terrain_length`` with a step fitted to the local slope, piece by piece.

    Each piece of at most ``GROUND_PIECE_M`` is sampled at ``2 pad / sqrt(1 + G^2)`` (at most
    ``max_step_m``), G the slope bound over the piece's footprint, so the sampled clearance is
    never more than ``pad_m`` above the true one: far from the peaks the steps grow long. Within
    a piece, runs of samples that G proves inside the band are skipped
    (``_pruned_terrain_length``): the result is the one of sampling them all, bit for bit.
    """
    length = math.sqrt((p1[0] - p0[0]) ** 2 + (p1[1] - p0[1]) ** 2 + (p1[2] - p0[2]) ** 2)
    if peaks.shape[0] == 0:
        return flat_band_length(p0[2], p1[2], lo, hi, length)
    pieces = max(1, int(math.ceil(length / GROUND_PIECE_M)))
    a = np.empty(3)
    b = np.empty(3)
    stack_i = np.empty((STACK_DEPTH, 2), dtype=np.int64)
    stack_m = np.empty((STACK_DEPTH, 2))
    total = 0.0
    for k in range(pieces):
        t0 = k / pieces
        t1 = (k + 1) / pieces
        for axis in range(3):
            a[axis] = p0[axis] + t0 * (p1[axis] - p0[axis])
            b[axis] = p0[axis] + t1 * (p1[axis] - p0[axis])
        g = peak_slope_bound(peaks, min(a[0], b[0]), min(a[1], b[1]), max(a[0], b[0]), max(a[1], b[1]))
        step = min(max_step_m, 2.0 * pad_m / math.sqrt(1.0 + g * g))
        total += _pruned_terrain_length(a, b, peaks, lo, hi, step, g, stack_i, stack_m)
    return total
