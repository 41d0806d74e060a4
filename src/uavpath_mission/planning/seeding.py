"""Initial paths through the decomposition's free space ("reducing the random states").

Two kinds of seed, both ordered from departure to arrival:

* **cell points**: K points drawn uniformly from FREE cells, sorted along the departure-arrival
  direction: random, but never inside an obstacle;
* **graph routes**: any-angle shortest routes over the cell adjacency graph through a random
  via cell (``RouteTrees``), pulled taut and resampled to K points evenly spaced along the
  route. Different via cells take different sides of the obstacles, narrow passages included,
  so whole populations start in the right corridors, which the metaheuristics then straighten.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.arrays import WorldArrays
from ..core.graph import any_angle_tree, reduce_to, string_pull
from ..world.decomposition import BLOCKED, Decomposition

# Via cells whose route is this much longer than the shortest (relative) are e^-1 as likely.
VIA_TEMPERATURE = 0.02


def cell_point_seeds(dec: Decomposition, departure, arrival, n: int, k: int, rng: np.random.Generator) -> np.ndarray:
    """(n, k, 3) free points, each row sorted along the departure-arrival direction."""
    pts = dec.random_free_points(rng, n * k).reshape(n, k, 3)
    order = np.argsort(pts @ (np.asarray(arrival) - np.asarray(departure)), axis=1)
    return np.take_along_axis(pts, order[..., None], axis=1)


@dataclass(frozen=True, eq=False)
class RouteTrees:
    """Any-angle shortest-path trees over one decomposition, from the departure and the arrival.

    Built once per problem (``PlanningProblem.route_trees``) and shared by every run and seed.
    """

    dec: Decomposition
    pos_out: np.ndarray  # (N, 3) node positions, the departure's cell at the departure
    pos_back: np.ndarray  # (N, 3) the same with the arrival's cell at the arrival
    dist_out: np.ndarray  # (N,) m from the departure
    parent_out: np.ndarray  # (N,) int64, -1 unreached
    dist_back: np.ndarray  # (N,) m to the arrival
    parent_back: np.ndarray


def route_trees(dec: Decomposition, departure, arrival, world: WorldArrays) -> RouteTrees | None:
    """The two trees, or None when an end lies outside the graph or nothing connects them."""
    a, b = (int(c) for c in dec.cell_of(np.array([departure, arrival])))
    if a < 0 or b < 0 or dec.status[a] == BLOCKED or dec.status[b] == BLOCKED:
        return None
    pos_out = np.ascontiguousarray(dec.centres.copy())
    pos_out[a] = departure
    pos_back = np.ascontiguousarray(dec.centres.copy())
    pos_back[b] = arrival
    dist_out, parent_out = any_angle_tree(dec.indptr, dec.indices, pos_out, a, world)
    dist_back, parent_back = any_angle_tree(dec.indptr, dec.indices, pos_back, b, world)
    if not np.isfinite(dist_out[b]):
        return None
    return RouteTrees(dec, pos_out, pos_back, dist_out, parent_out, dist_back, parent_back)


def graph_route_seeds(trees: RouteTrees, world: WorldArrays, lo, hi, n: int, k: int,
                      rng: np.random.Generator) -> np.ndarray:
    """(n, k, 3) points along taut routes through random via cells.

    A via cell c gives the route departure -> c -> arrival of the two trees, pulled taut
    (``core.graph.string_pull``) and cut to k points that keep it clear (``reduce_to``). Cells are drawn with weight ``exp(-excess / VIA_TEMPERATURE)``,
    where excess is how much longer than the shortest route the one through c is, relative to
    it: near-shortest routes on every side of every obstacle (the other corridors, the narrow
    passages) are drawn, long detours almost never.
    """
    total = trees.dist_out + trees.dist_back
    best = float(np.min(total))
    weight = np.exp(-(total - best) / (VIA_TEMPERATURE * best))
    weight[~np.isfinite(total)] = 0.0
    vias = rng.choice(total.shape[0], size=n, p=weight / weight.sum())
    out = np.empty((n, k, 3))
    for i, c in enumerate(vias):
        poly = np.vstack([_chain(trees.pos_out, trees.parent_out, int(c))[::-1],
                          _chain(trees.pos_back, trees.parent_back, int(c))[1:]])
        out[i] = reduce_to(string_pull(np.ascontiguousarray(poly), world), k, lo, hi, world)
    return out


def _chain(pos: np.ndarray, parent: np.ndarray, c: int) -> np.ndarray:
    """Positions from node c up its tree to the root."""
    nodes = [c]
    while parent[nodes[-1]] != nodes[-1]:
        nodes.append(int(parent[nodes[-1]]))
    return pos[nodes]


def _resample(poly: np.ndarray, k: int) -> np.ndarray:
    """k points strictly inside the polyline, evenly spaced by arc length."""
    seg = np.linalg.norm(np.diff(poly, axis=0), axis=1)
    s = np.r_[0.0, np.cumsum(seg)]
    targets = s[-1] * (np.arange(1, k + 1) / (k + 1))
    return np.column_stack([np.interp(targets, s, poly[:, axis]) for axis in range(3)])
