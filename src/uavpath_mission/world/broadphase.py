"""The cost kernel's broad phase: a uniform grid of cube cells with per-cell solid lists.

``with_broad_phase(arrays)`` returns the same compiled world with the grid filled in (see
``core.broadphase`` for what a cell holds and why the walk is exact). The cell side comes from
the solids (``cell_side_m``): about two typical solid sizes, and never so small that a cell
holds less than two solids' share of the world (four sizes and sixteen solids' share when
most solids are spheres, whose first test is a cheap vector pass). Over hills it is also at most the level-2 side
of the square decomposition (``a_2 = min(W, H) / 16``), so the ground flags stay useful. The
last row and column run past the bounds instead of being clipped; 2-D worlds get one unbounded
layer. ``level=L`` instead asks for the decomposition's level-L lattice (the tests use it).
"""

from __future__ import annotations

import math

import numpy as np

from ..core import broadphase as K
from ..core.arrays import WorldArrays
from ..core.cells import terrain_bounds
from .decomposition import LEVEL1_DIVISIONS, TERRAIN_MAX_SAMPLES, TERRAIN_TOL_M

BASE_LEVEL = 2
MAX_CELLS = 1 << 21  # ~2 M cells: 17 MB of offsets and flags at most
SIZES_PER_CELL = 2.0  # cell side / median solid size
SOLIDS_PER_CELL = 2.0  # a cell is at least this many solids' share of the world's volume (area)
# Twice the side when most solids are spheres: a listed sphere costs a share of a vector pass
# (core.cellscan) where a cylinder or box gets its exact test, so larger cells, walked in
# fewer steps, pay (benchmarks/scaling.py, 100-10 000 spheres: 2x the side is 10-20 % faster
# than 1x, 1.5x, 2.5x or 3x).
SPHERE_SIZES_PER_CELL = 4.0
SPHERE_SOLIDS_PER_CELL = 16.0
MIN_SOLIDS = 32  # below this, testing every solid is as fast as walking the grid
# Points this far outside the bounds still fall in the grid (rounding in the planners' clamps).
GRID_PAD_M = 1.0e-3


def n_solids_of(arrays: WorldArrays) -> int:
    return arrays.spheres.shape[0] + arrays.cylinders.shape[0] + arrays.boxes.shape[0]


def broad_phase_pays(arrays: WorldArrays) -> bool:
    """Whether the grid makes scoring cheaper: more than a few dozen solids, or hills.

    Measured by ``benchmarks/broad_phase.py`` (one core, 10-point paths through the world):
    testing every solid costs about 2.7 ns per solid and leg, walking the grid about 10 ns a
    cell plus ~6 ns per listed solid, so the grid breaks even near 30 spheres and is twice as
    fast from 100 on (see ``docs/decomposition.md``). Over hills most legs skip the sampled ground test,
    which pays with any number of solids.
    """
    hills = arrays.terrain_on > 0.0 and arrays.peaks.shape[0] > 0
    return hills or n_solids_of(arrays) >= MIN_SOLIDS


def _level_side(extent: np.ndarray, level: int) -> float:
    return float(min(extent[0], extent[1])) / LEVEL1_DIVISIONS / 2 ** (level - 1)


def _solid_sizes(arrays: WorldArrays, dimensions: int) -> np.ndarray:
    """Each solid's largest extent along the grid's axes (x and y only in 2-D)."""
    axes = 3 if dimensions == 3 else 2
    s, c, b = arrays.spheres, arrays.cylinders, arrays.boxes
    sizes = [2.0 * s[:, 3], 2.0 * c[:, 2]]
    if axes == 3:
        sizes[1] = np.maximum(sizes[1], c[:, 4] - c[:, 3])
    sizes.append(np.max(b[:, 3:3 + axes] - b[:, :axes], axis=1) if b.shape[0] else np.zeros(0))
    return np.concatenate(sizes)


def cell_side_m(arrays: WorldArrays, dimensions: int) -> float:
    """Cube side of the grid: ``max(2 x median solid size, side holding 2 solids' share)``, or
    ``max(4 x median size, side holding 16 solids' share)`` when most solids are spheres.

    Chosen by measurement (``benchmarks/broad_phase.py --sides``, ``benchmarks/scaling.py``):
    with cells much smaller than a solid every solid is listed, and re-tested, in many cells;
    with cells much larger a leg tests solids far from it.
    """
    lo = arrays.bounds_lo - GRID_PAD_M
    hi = arrays.bounds_hi + GRID_PAD_M
    extent = (hi - lo)[: 3 if dimensions == 3 else 2]
    n = max(n_solids_of(arrays), 1)
    spheres_first = 2 * arrays.spheres.shape[0] > n
    per_cell = SPHERE_SOLIDS_PER_CELL if spheres_first else SOLIDS_PER_CELL
    share = (per_cell * float(np.prod(extent)) / n) ** (1.0 / extent.size)
    sizes = _solid_sizes(arrays, dimensions)
    typical = float(np.median(sizes)) if sizes.size else 0.0
    side = max((SPHERE_SIZES_PER_CELL if spheres_first else SIZES_PER_CELL) * typical, share)
    if arrays.terrain_on > 0.0 and arrays.peaks.shape[0] > 0:
        side = min(side, _level_side(hi - lo, BASE_LEVEL))
    return min(side, float(np.max(extent)))


def with_broad_phase(arrays: WorldArrays, dimensions: int, level: int | None = None,
                     side_m: float | None = None) -> WorldArrays:
    """``arrays`` with its broad-phase grid: cells of ``side_m``, of the level-``level``
    lattice, or (both None) of ``cell_side_m``."""
    lo = arrays.bounds_lo - GRID_PAD_M
    hi = arrays.bounds_hi + GRID_PAD_M
    extent = hi - lo
    if side_m is not None:
        side = float(side_m)
    elif level is not None:
        side = _level_side(extent, level)
    else:
        side = cell_side_m(arrays, dimensions)
    n = np.ones(3, dtype=np.int64)
    n[:2] = np.ceil(extent[:2] / side).astype(np.int64)
    if dimensions == 3:
        n[2] = max(1, math.ceil(extent[2] / side))
    while int(np.prod(n)) > MAX_CELLS:  # a very long, thin world: coarsen until it fits
        side *= 2.0
        n[:2] = np.ceil(extent[:2] / side).astype(np.int64)
        if dimensions == 3:
            n[2] = max(1, math.ceil(extent[2] / side))
    cell_m = np.array([side, side, side if n[2] > 1 else max(float(extent[2]), 1.0)])
    start, solids = K.build_cell_lists(arrays.spheres, arrays.cylinders, arrays.boxes, lo, cell_m, n)
    flags = _ground_flags(arrays, lo, cell_m, n)
    return arrays._replace(grid_lo=np.ascontiguousarray(lo), grid_cell_m=cell_m, grid_n=n,
                           grid_start=start, grid_solids=solids, grid_ground=flags,
                           grid_sphere_soa=_sphere_soa(arrays.spheres, solids))


def _sphere_soa(spheres: np.ndarray, solids: np.ndarray) -> np.ndarray:
    soa = np.zeros((4, solids.shape[0]))
    soa[3] = np.inf  # cylinders and boxes always pass the first pass, to get their own test
    is_sphere = solids < spheres.shape[0]
    soa[:, is_sphere] = spheres[solids[is_sphere]].T
    return soa


def _ground_flags(arrays: WorldArrays, lo: np.ndarray, cell_m: np.ndarray, n: np.ndarray) -> np.ndarray:
    n_cells = int(np.prod(n))
    if arrays.terrain_on <= 0.0:
        return np.zeros(n_cells, dtype=np.int8)
    i, j = np.meshgrid(np.arange(n[0]), np.arange(n[1]), indexing="ij")
    x0 = (lo[0] + i * cell_m[0] - K.GRID_SLACK_M).ravel(order="F")
    y0 = (lo[1] + j * cell_m[1] - K.GRID_SLACK_M).ravel(order="F")
    grow = cell_m[:2] + 2 * K.GRID_SLACK_M
    bbox = np.ascontiguousarray(np.stack([x0, y0, x0 + grow[0], y0 + grow[1]], axis=1))
    ground = np.empty((bbox.shape[0], 2))
    if arrays.peaks.shape[0]:
        terrain_bounds(arrays.peaks, bbox, TERRAIN_MAX_SAMPLES, TERRAIN_TOL_M, ground)
    else:
        ground[:] = 0.0
    band_lo = arrays.agl_lo_m + arrays.terrain_pad_m
    band_hi = arrays.agl_hi_m - arrays.terrain_pad_m
    return K.ground_flags(ground, lo, cell_m, n, band_lo, band_hi)
