"""The cost kernel's broad phase: the square decomposition's lattice with per-cell solid lists.

``with_broad_phase(arrays)`` returns the same compiled world with the grid filled in (see
``core.broadphase`` for what a cell holds and why the walk is exact). The grid is the level-L
square lattice of ``world.decomposition`` (side ``a_L = min(W, H) / 8 / 2**(L - 1)``, cube
cells in 3-D, one unbounded layer in 2-D) with the last row and column running past the bounds
instead of being clipped. L grows with the number of solids so that a cell lists about as
many solids at 10 000 as at 10.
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
SOLIDS_PER_LEVEL_CELL = 64  # each finer level takes 8x (3-D) or 4x (2-D) as many solids
MIN_SOLIDS = 1500  # below this, testing every solid is faster than walking the grid
# Points this far outside the bounds still fall in the grid (rounding in the planners' clamps).
GRID_PAD_M = 1.0e-3


def broad_phase_pays(arrays: WorldArrays) -> bool:
    """Whether the grid makes scoring cheaper: many solids, or hills whose test it can skip.

    Measured by ``benchmarks/broad_phase.py`` (one core, random 8-point paths): testing every
    solid costs about 2-3 ns per sphere and segment (the loops vectorise), so the walk (~20 ns a
    cell) pays only from about 1200 spheres (2000: 1.5x, 10 000: 3x). Over hills most legs
    skip the sampled ground test, which does pay (fig12: 1.4x).
    """
    n_solids = arrays.spheres.shape[0] + arrays.cylinders.shape[0] + arrays.boxes.shape[0]
    hills = arrays.terrain_on > 0.0 and arrays.peaks.shape[0] > 0
    return hills or n_solids >= MIN_SOLIDS


def broad_phase_level(n_solids: int, dimensions: int) -> int:
    """Lattice level for ``n_solids``: 2 up to 64 solids, one level finer per 8x (4x in 2-D)."""
    per_level = 8.0 if dimensions == 3 else 4.0
    if n_solids <= SOLIDS_PER_LEVEL_CELL:
        return BASE_LEVEL
    return BASE_LEVEL + math.ceil(math.log(n_solids / SOLIDS_PER_LEVEL_CELL, per_level))


def with_broad_phase(arrays: WorldArrays, dimensions: int, level: int | None = None) -> WorldArrays:
    """``arrays`` with its broad-phase grid; ``level`` None picks it from the solid count."""
    n_solids = arrays.spheres.shape[0] + arrays.cylinders.shape[0] + arrays.boxes.shape[0]
    if level is None:
        level = broad_phase_level(n_solids, dimensions)
    lo = arrays.bounds_lo - GRID_PAD_M
    hi = arrays.bounds_hi + GRID_PAD_M
    extent = hi - lo
    side = float(min(extent[0], extent[1])) / LEVEL1_DIVISIONS / 2 ** (level - 1)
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
                           grid_start=start, grid_solids=solids, grid_ground=flags)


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
