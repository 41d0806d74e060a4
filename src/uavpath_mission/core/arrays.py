"""The array contract between the domain model and the kernels.

Everything a kernel sees is a float64 C-contiguous array or a float, in local east-north-up
metres (x east, y north, z up from home). Obstacles arrive already inflated by the safety margin.
"""

from typing import NamedTuple

import numpy as np


class WorldArrays(NamedTuple):
    """A compiled world. Built once by ``World.compile``; never mutated.

    Terrain is ``h(x, y) = sum_i height_i * exp(-((x - a_i)^2 + (y - b_i)^2) / spread_i)``
    (paper Eq. 7 as we read it, see ``missions/README.md``). A path point is clear of the
    terrain when its height above ground, ``z - h(x, y)``, lies in ``[agl_lo_m, agl_hi_m]``.
    """

    bounds_lo: np.ndarray  # (3,)
    bounds_hi: np.ndarray  # (3,)
    spheres: np.ndarray  # (Ns, 4): cx, cy, cz, radius (inflated)
    cylinders: np.ndarray  # (Nc, 5): cx, cy, radius, z_lo, z_hi (inflated); 2-D circles too
    boxes: np.ndarray  # (Nb, 6): x_lo, y_lo, z_lo, x_hi, y_hi, z_hi (inflated); 2-D rectangles too
    peaks: np.ndarray  # (Np, 4): height_m, a (east), b (north), spread_m2
    terrain_on: float  # 1.0 when the ground is checked (3-D worlds), else 0.0
    agl_lo_m: float  # required clearance above ground: max(safety margin, min AGL)
    agl_hi_m: float  # maximum height above ground
    terrain_step_m: float  # a sampling step that is safe anywhere in the bounds (global slope bound)
    terrain_pad_m: float  # extra clearance that makes the sampled test conservative
    terrain_max_step_m: float = 1.0  # coarsest step of the adaptive ground test
    # Broad phase (core.broadphase): off while grid_n is all zeros.
    grid_lo: np.ndarray = np.zeros(3)  # (3,) corner of cell (0, 0, 0)
    grid_cell_m: np.ndarray = np.ones(3)  # (3,) cell size per axis
    grid_n: np.ndarray = np.zeros(3, dtype=np.int64)  # (3,) cells per axis
    grid_start: np.ndarray = np.zeros(1, dtype=np.int64)  # (C + 1,) CSR offsets into grid_solids
    grid_solids: np.ndarray = np.zeros(0, dtype=np.int64)  # solid ids: spheres, cylinders, boxes
    grid_ground: np.ndarray = np.zeros(0, dtype=np.int8)  # (C,) 1 where the ground test is needed
    # (4, M) rows cx, cy, cz, radius of the sphere at grid_solids[m] (radius inf for other kinds):
    # a cell's spheres side by side, one row per coordinate, so the cost kernel's first pass
    # over them runs on vectors (core.cellscan).
    grid_sphere_soa: np.ndarray = np.zeros((4, 0))


class CostParams(NamedTuple):
    """Weights and limits of the fitness (paper Eq. 21): length + w1*collision + w2*OP excess."""

    w1: float  # weight of the collision term (paper default 3)
    w2: float  # weight of the operational-power excess (paper default 2)
    op_range_m: float  # metres of flight the battery allows (the paper's OP)


# Indices into the terms vector returned by core.cost.path_terms.
TERM_LENGTH = 0  # path length, m (Eq. 15-16)
TERM_SOLID_LENGTH = 1  # length inside inflated solids, m (Eq. 18-19)
TERM_SOLID_COUNT = 2  # number of (segment, solid) collisions (Eq. 19)
TERM_TERRAIN_LENGTH = 3  # length outside the allowed height band above ground, m (Eq. 20)
TERM_OP_EXCESS = 4  # metres beyond the operational range (Eq. 17)
N_TERMS = 5


def empty_rows(n_cols: int) -> np.ndarray:
    """A (0, n_cols) float64 array: the kernels' spelling of "no obstacles of this kind"."""
    return np.zeros((0, n_cols), dtype=np.float64)
