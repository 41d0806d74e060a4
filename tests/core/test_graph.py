"""The seed-route kernels: any-angle trees, string pulling and the cut to k clear points."""

import math

import numpy as np
import pytest
from worlds import problem_for

from uavpath_mission.core.cost import segment_collision
from uavpath_mission.core.graph import any_angle_tree, reduce_to, string_pull
from uavpath_mission.world.decomposition import decompose
from uavpath_mission.world.obstacles import Circle, Rectangle, Sphere
from uavpath_mission.world.terrain import Peak, Terrain
from uavpath_mission.world.world import World

ALT = 10.0


def flat(*obstacles, side=40.0):
    return World(2, (0.0, 0.0, ALT), (side, side, ALT), tuple(obstacles), altitude_m=ALT)


def clear(a, b, arrays):
    inside, hits, below = segment_collision(np.asarray(a, float), np.asarray(b, float), arrays, False)
    return inside == 0.0 and hits == 0 and below == 0.0


def tree(world, level=3):
    p = problem_for(world, (1.0, 1.0, ALT), (39.0, 39.0, ALT), margin_m=0.5)
    dec = decompose(world, p.arrays, shape="square", level=level)
    source = int(dec.cell_of(np.array([[1.0, 1.0, ALT]]))[0])
    pos = np.ascontiguousarray(dec.centres.copy())
    pos[source] = (1.0, 1.0, ALT)
    dist, parent = any_angle_tree(dec.indptr, dec.indices, pos, source, p.arrays)
    return p, dec, pos, source, dist, parent


def test_in_an_empty_world_every_node_is_reached_straight_from_the_source():
    _, _, pos, source, dist, parent = tree(flat())
    assert np.all(parent == source)
    assert np.allclose(dist, np.linalg.norm(pos - pos[source], axis=1), rtol=0, atol=1e-12)


def test_tree_legs_are_clear_and_distances_add_up_along_them():
    world = flat(Circle((20.0, 20.0), 8.0), Rectangle((5.0, 25.0), (15.0, 30.0)))
    p, dec, pos, source, dist, parent = tree(world)
    reached = np.flatnonzero(parent >= 0)
    assert reached.size > 0.8 * dec.n_cells - np.count_nonzero(dec.status == 2)
    for v in reached:
        u = parent[v]
        if u == v:
            continue
        assert clear(pos[u], pos[v], p.arrays)
        assert dist[v] == pytest.approx(dist[u] + np.linalg.norm(pos[v] - pos[u]), abs=1e-9)
        assert dist[v] >= np.linalg.norm(pos[v] - pos[source]) - 1e-9
    # Behind the disc the tree bends: straight from the source would cross it.
    far = int(dec.cell_of(np.array([[30.0, 30.0, ALT]]))[0])
    assert parent[far] != source and dist[far] > np.linalg.norm(pos[far] - pos[source]) + 0.1


def theta_star_twin(indptr, indices, pos, source, arrays):
    """The tree the naive way: a heap of Python tuples and one check per leg, as it is asked for."""
    import heapq

    check_ground = arrays.terrain_on > 0.0
    n = len(indptr) - 1
    dist, parent, done = np.full(n, np.inf), np.full(n, -1), np.zeros(n, bool)
    dist[source], parent[source] = 0.0, source

    def sees(a, b):
        inside, hits, below = segment_collision(pos[a], pos[b], arrays, check_ground)
        return inside == 0.0 and hits == 0 and below == 0.0

    heap = [(0.0, source)]
    while heap:
        _, u = heapq.heappop(heap)
        if done[u]:
            continue
        done[u] = True
        pu = parent[u]
        for v in indices[indptr[u]:indptr[u + 1]]:
            if done[v]:
                continue
            via = pu if pu != u and sees(pu, v) else (u if sees(u, v) else -1)
            if via < 0:
                continue
            step = math.sqrt(sum((pos[v, i] - pos[via, i]) ** 2 for i in range(3)))
            if dist[via] + step < dist[v]:
                dist[v], parent[v] = dist[via] + step, via
                heapq.heappush(heap, (dist[v], v))
    return dist, parent


@pytest.mark.parametrize("case", ["2d", "3d-terrain"])
def test_the_batched_tree_is_the_naive_one_bit_for_bit(case):
    # The kernel checks a node's legs in batches, every edge up front; its tree must be the one
    # that checking each leg when Theta* asks for it gives.
    if case == "2d":
        world = flat(Circle((20.0, 20.0), 8.0), Rectangle((5.0, 25.0), (15.0, 30.0)), Circle((30.0, 8.0), 4.0))
        start, level = (1.0, 1.0, ALT), 3
    else:
        world = World(3, (0.0, 0.0, 0.0), (40.0, 40.0, 30.0),
                      (Sphere((20.0, 20.0, 12.0), 6.0), Sphere((10.0, 28.0, 8.0), 4.0)),
                      terrain=Terrain((Peak(9.0, (12.0, 12.0), 40.0), Peak(6.0, (30.0, 25.0), 60.0))))
        start, level = (1.0, 1.0, 2.0), 2
    p = problem_for(world, start, (39.0, 39.0, start[2]), margin_m=0.5, min_agl_m=1.0, max_agl_m=28.0)
    dec = decompose(world, p.arrays, shape="square", level=level)
    source = int(dec.cell_of(np.array([start]))[0])
    pos = np.ascontiguousarray(dec.centres.copy())
    pos[source] = start
    dist, parent = any_angle_tree(dec.indptr, dec.indices, pos, source, p.arrays)
    twin_dist, twin_parent = theta_star_twin(dec.indptr, dec.indices, pos, source, p.arrays)
    assert np.array_equal(parent, twin_parent) and np.array_equal(dist, twin_dist)
    assert np.count_nonzero(parent >= 0) > 10 and np.any((parent >= 0) & (parent != source))


def test_string_pull_keeps_only_the_vertices_an_obstacle_needs():
    arrays = problem_for(flat(), (1.0, 1.0, ALT), (39.0, 39.0, ALT)).arrays
    line = np.column_stack([np.linspace(1, 39, 12), np.linspace(1, 39, 12) ** 1.1 / 39 ** 0.1, np.full(12, ALT)])
    assert string_pull(np.ascontiguousarray(line), arrays).shape == (2, 3)
    world = flat(Circle((20.0, 20.0), 8.0))
    p = problem_for(world, (1.0, 1.0, ALT), (39.0, 39.0, ALT), margin_m=0.5)
    theta = np.linspace(math.pi * 1.25, math.pi * 0.25, 30)
    arc = np.column_stack([20 + 12 * np.cos(theta), 20 - 12 * np.sin(theta), np.full(30, ALT)])
    route = np.vstack([[1.0, 1.0, ALT], arc, [39.0, 39.0, ALT]])
    pulled = string_pull(np.ascontiguousarray(route), p.arrays)
    assert 3 <= len(pulled) < len(route)
    assert all(clear(a, b, p.arrays) for a, b in zip(pulled[:-1], pulled[1:]))
    assert not any(clear(pulled[i - 1], pulled[i + 1], p.arrays) for i in range(1, len(pulled) - 1))


@pytest.mark.parametrize("k", [3, 5, 8])
def test_reduce_to_gives_k_points_that_keep_a_taut_route_around_a_disc_clear(k):
    world = flat(Circle((20.0, 20.0), 8.0))
    p = problem_for(world, (1.0, 1.0, ALT), (39.0, 39.0, ALT), margin_m=0.5)
    r = 8.6  # 40 points this far out: the chords between them stay 0.1 m off the 8.5 m disc
    theta = np.linspace(math.pi * 0.75 + 0.3, math.pi * 0.25 - 0.3, 40)
    route = np.vstack([[1.0, 1.0, ALT], np.column_stack([20 + r * np.cos(theta), 20 + r * np.sin(theta),
                                                        np.full(40, ALT)]), [39.0, 39.0, ALT]])
    assert all(clear(a, b, p.arrays) for a, b in zip(route[:-1], route[1:]))
    route = string_pull(np.ascontiguousarray(route), p.arrays)
    pts = reduce_to(route, k, p.lo, p.hi, p.arrays)
    assert pts.shape == (k, 3)
    full = np.vstack([route[0], pts, route[-1]])
    assert all(clear(a, b, p.arrays) for a, b in zip(full[:-1], full[1:]))
