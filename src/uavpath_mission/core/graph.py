"""Seed routes over a cell adjacency graph (CSR): any-angle trees, string pulling, k clear points."""

import heapq
import math

import numpy as np

from ._jit import kernel
from .cost import GROUND_ALL, GROUND_NONE, _rows_terms, segment_collision


@kernel
def _clear(a, b, world):
    """True when the segment a-b misses every inflated solid and stays in the ground band."""
    inside, hits, below = segment_collision(a, b, world, world.terrain_on > 0.0)
    return inside == 0.0 and hits == 0 and below == 0.0


@kernel
def _clear_all(segs, count, world, terms, clear):
    """``clear[i] = _clear(segs[i, 0], segs[i, 1], world)`` for ``i < count``, in one call of the
    cost kernel (``terms``: its scratch). Called leg by leg, the call's own cost (the world's
    arrays taken and released, its buffers allocated: ~0.8 us) was most of a check."""
    mode = np.int64(GROUND_ALL if world.terrain_on > 0.0 else GROUND_NONE)
    _rows_terms(segs, np.int64(0), np.int64(count), world, math.inf, mode, terms, np.int64(0))
    for i in range(count):
        clear[i] = terms[i, 1] == 0.0 and terms[i, 2] == 0.0 and terms[i, 3] == 0.0


@kernel
def any_angle_tree(indptr, indices, pos, source, world):
    """Theta* shortest-path tree from node ``source`` over a cell graph: (dist, parent).

    Nodes stand at ``pos`` (cell centres, the source at its own point). Relaxing u -> v first
    tries the straight leg from u's parent, so routes bend only where an obstacle makes them:
    on a 4-connected grid every monotone staircase has the same length, and the corridor a
    plain Dijkstra picks is decided by ties, not by geometry. Every leg of the tree is checked
    exactly (``_clear``); an unreached node has parent -1.

    The checks are batched (``_clear_all``), with the same answers: every edge u -> v up front in
    one call (cheaper than one call per node, though some are never asked for), and the legs from
    a node's parent to its open neighbours in one call when the node is settled. The 2-D and
    sphere trees of the shipped scenarios got 2x faster; fig12's, whose ground tests dominate,
    about even.
    """
    n = indptr.shape[0] - 1
    dist = np.full(n, np.inf)
    parent = np.full(n, -1, dtype=np.int64)
    done = np.zeros(n, dtype=np.bool_)
    n_edges = indices.shape[0]
    segs = np.empty((max(n_edges, 1), 2, 3))
    for u in range(n):
        for e in range(indptr[u], indptr[u + 1]):
            segs[e, 0] = pos[u]
            segs[e, 1] = pos[indices[e]]
    terms = np.empty((max(n_edges, 1), 5))
    edge_clear = np.zeros(max(n_edges, 1), dtype=np.bool_)
    _clear_all(segs, n_edges, world, terms, edge_clear)
    from_parent = np.zeros(max(n_edges, 1), dtype=np.bool_)
    dist[source] = 0.0
    parent[source] = source
    heap = [(0.0, source)]
    while len(heap) > 0:
        d, u = heapq.heappop(heap)
        if done[u]:
            continue
        done[u] = True
        pu = parent[u]
        if pu != u:
            m = 0
            for e in range(indptr[u], indptr[u + 1]):
                if not done[indices[e]]:
                    segs[m, 0] = pos[pu]
                    segs[m, 1] = pos[indices[e]]
                    m += 1
            _clear_all(segs, m, world, terms, from_parent)
        q = -1
        for e in range(indptr[u], indptr[u + 1]):
            v = indices[e]
            if done[v]:
                continue
            q += 1
            if pu != u and from_parent[q]:
                via = pu
            elif edge_clear[e]:
                via = u
            else:
                continue
            step = math.sqrt((pos[v, 0] - pos[via, 0]) ** 2 + (pos[v, 1] - pos[via, 1]) ** 2
                             + (pos[v, 2] - pos[via, 2]) ** 2)
            if dist[via] + step < dist[v]:
                dist[v] = dist[via] + step
                parent[v] = via
                heapq.heappush(heap, (dist[v], v))
    return dist, parent


@kernel
def string_pull(points, world):
    """The polyline ``points`` with every vertex dropped that a clear straight leg can skip.

    Greedy from the first point: each kept vertex is followed by the farthest one it sees.
    """
    n = points.shape[0]
    keep = np.zeros(n, dtype=np.bool_)
    keep[0] = True
    i = 0
    while i < n - 1:
        j = n - 1
        while j > i + 1 and not _clear(points[i], points[j], world):
            j -= 1
        keep[j] = True
        i = j
    return points[keep].copy()


@kernel
def _corner(a, b, c, d, out):
    """Where the line a->b meets the line d->c (ahead of b and of c); False when it does not.

    In 3-D the two lines are usually skew: the midpoint of their closest points stands in.
    """
    u0, u1, u2 = b[0] - a[0], b[1] - a[1], b[2] - a[2]
    v0, v1, v2 = c[0] - d[0], c[1] - d[1], c[2] - d[2]
    w0, w1, w2 = a[0] - d[0], a[1] - d[1], a[2] - d[2]
    uu = u0 * u0 + u1 * u1 + u2 * u2
    uv = u0 * v0 + u1 * v1 + u2 * v2
    vv = v0 * v0 + v1 * v1 + v2 * v2
    uw = u0 * w0 + u1 * w1 + u2 * w2
    vw = v0 * w0 + v1 * w1 + v2 * w2
    den = uu * vv - uv * uv
    if den <= 1e-12 * uu * vv:
        return False
    s = (uv * vw - vv * uw) / den  # along a->b, in units of |b - a|
    t = (uu * vw - uv * uw) / den  # along d->c
    if s < 1.0 or t < 1.0:
        return False
    out[0] = 0.5 * (a[0] + s * u0 + d[0] + t * v0)
    out[1] = 0.5 * (a[1] + s * u1 + d[1] + t * v1)
    out[2] = 0.5 * (a[2] + s * u2 + d[2] + t * v2)
    return True


@kernel
def _dist(a, b):
    return math.sqrt((b[0] - a[0]) ** 2 + (b[1] - a[1]) ** 2 + (b[2] - a[2]) ** 2)


@kernel
def reduce_to(points, k, lo, hi, world):
    """``k`` intermediate points for the polyline ``points`` (ends included), keeping it clear.

    A taut route wraps obstacles with many vertices; spreading k points along it would cut its
    corners through them. Instead, while there are too many, the pair of neighbours whose two
    outer legs, extended, meet at the clear corner that lengthens the route least is replaced
    by that corner (outside a convex obstacle the extended legs meet outside it). When no pair
    can merge, the vertex whose removal costs least length is dropped (the route may then
    collide; the planner repairs it). Too few vertices are made up by splitting the longest legs.
    """
    pts = points.copy()
    n = pts.shape[0]
    corner = np.empty(3)
    best_pt = np.empty(3)
    while n - 2 > k:
        best = -1
        best_gain = np.inf
        for i in range(1, n - 2):
            if i + 2 > n - 1 or not _corner(pts[i - 1], pts[i], pts[i + 1], pts[i + 2], corner):
                continue
            inside = False
            for axis in range(3):
                if corner[axis] < lo[axis] or corner[axis] > hi[axis]:
                    inside = True
            if inside or not (_clear(pts[i - 1], corner, world) and _clear(corner, pts[i + 2], world)):
                continue
            gain = (_dist(pts[i - 1], corner) + _dist(corner, pts[i + 2])
                    - _dist(pts[i - 1], pts[i]) - _dist(pts[i], pts[i + 1]) - _dist(pts[i + 1], pts[i + 2]))
            if gain < best_gain:
                best_gain = gain
                best = i
                best_pt[:] = corner
        if best >= 0:
            pts[best] = best_pt
            pts[best + 1:n - 1] = pts[best + 2:n].copy()
            n -= 1
            continue
        drop = 1
        drop_gain = np.inf
        for i in range(1, n - 1):
            gain = _dist(pts[i - 1], pts[i + 1]) - _dist(pts[i - 1], pts[i]) - _dist(pts[i], pts[i + 1])
            if gain < drop_gain:
                drop_gain = gain
                drop = i
        pts[drop:n - 1] = pts[drop + 1:n].copy()
        n -= 1
    out = np.empty((k, 3))
    m = n - 2
    for i in range(m):
        out[i] = pts[i + 1]
    # Split the longest legs (a point in the middle changes nothing) until there are k.
    count = m
    while count < k:
        longest = 0
        longest_m = -1.0
        for j in range(count + 1):
            a = pts[0] if j == 0 else out[j - 1]
            b = pts[n - 1] if j == count else out[j]
            if _dist(a, b) > longest_m:
                longest_m = _dist(a, b)
                longest = j
        a = pts[0] if longest == 0 else out[longest - 1]
        b = pts[n - 1] if longest == count else out[longest]
        mid = 0.5 * (a + b)
        for j in range(count, longest, -1):
            out[j] = out[j - 1]
        out[longest] = mid
        count += 1
    return out
