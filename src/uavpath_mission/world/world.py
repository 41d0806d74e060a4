"""The world: bounds, obstacles and terrain, and its one-time compilation for the kernels."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..core.arrays import WorldArrays
from .obstacles import Box, Cylinder, Obstacle, Sphere, solid_form
from .terrain import Terrain

# The kernels grow every solid by this much more than the validator does, so a path the cost
# kernel calls clean (tangent at worst) clears the validator's exact test with room to spare:
# a mission's coordinates are whole 1e-7 degrees (up to 1.1 cm), and the final refinement
# (core.polish) ends paths exactly on the kernel's boundary, so with a hair's slack the mission
# items, or the track flown through them, would be rounded into the margin.
KERNEL_EXTRA_MARGIN_M = 0.02

# The cost kernel keeps this much extra height above ground and samples the terrain finely
# enough that its sampled test can miss at most this much: kernel-clean implies truly clean.
KERNEL_TERRAIN_PAD_M = 0.1

# Coarsest terrain sampling step the kernel uses, whatever the slope bound allows.
KERNEL_TERRAIN_MAX_STEP_M = 1.0


@dataclass(frozen=True)
class HeightBand:
    """Allowed height above ground for every point of the path but the take-off/landing legs."""

    lo_m: float  # max(safety margin, minimum AGL)
    hi_m: float  # maximum AGL


@dataclass(frozen=True)
class World:
    """Where the vehicle may fly. ``dimensions == 2`` worlds fly at the fixed ``altitude_m``."""

    dimensions: int
    bounds_lo: tuple[float, float, float]
    bounds_hi: tuple[float, float, float]
    obstacles: tuple[Obstacle, ...] = ()
    terrain: Terrain = field(default_factory=Terrain)
    altitude_m: float = 0.0

    @property
    def has_ground(self) -> bool:
        """3-D worlds have ground (flat at z = 0 plus any peaks); 2-D worlds ignore it."""
        return self.dimensions == 3

    def solids(self) -> list[tuple[int, Sphere | Cylinder | Box]]:
        """(index in ``obstacles``, 3-D solid) pairs."""
        return [(i, solid_form(o)) for i, o in enumerate(self.obstacles)]

    def terrain_step_m(self, tolerance_m: float) -> float:
        """Sampling step along a path in the bounds that keeps the ground error <= tolerance."""
        return self.terrain.sampling_step_m(tolerance_m, self.bounds_lo[:2], self.bounds_hi[:2])

    def height_band(self, margin_m: float, min_agl_m: float, max_agl_m: float) -> HeightBand:
        return HeightBand(max(margin_m, min_agl_m), max_agl_m)

    def compile(self, margin_m: float, min_agl_m: float = 0.0, max_agl_m: float = math.inf) -> WorldArrays:
        """Contiguous float64 arrays for the kernels, solids grown by ``margin_m``."""
        grow = margin_m + KERNEL_EXTRA_MARGIN_M
        spheres, cylinders, boxes = [], [], []
        for _, s in self.solids():
            if isinstance(s, Sphere):
                spheres.append((*s.center, s.radius_m + grow))
            elif isinstance(s, Cylinder):
                cylinders.append((*s.center, s.radius_m + grow, s.z_min_m - grow, s.z_max_m + grow))
            else:
                boxes.append((*(np.asarray(s.min) - grow), *(np.asarray(s.max) + grow)))
        band = self.height_band(margin_m, min_agl_m, max_agl_m)
        step = min(KERNEL_TERRAIN_MAX_STEP_M, self.terrain_step_m(KERNEL_TERRAIN_PAD_M))
        return WorldArrays(
            bounds_lo=_vec(self.bounds_lo),
            bounds_hi=_vec(self.bounds_hi),
            spheres=_rows(spheres, 4),
            cylinders=_rows(cylinders, 5),
            boxes=_rows(boxes, 6),
            peaks=np.ascontiguousarray(self.terrain.as_array()),
            terrain_on=1.0 if self.has_ground else 0.0,
            agl_lo_m=float(band.lo_m),
            agl_hi_m=float(band.hi_m),
            terrain_step_m=float(step),
            terrain_pad_m=KERNEL_TERRAIN_PAD_M,
            terrain_max_step_m=KERNEL_TERRAIN_MAX_STEP_M,
        )


def _vec(v) -> np.ndarray:
    return np.ascontiguousarray(np.asarray(v, dtype=np.float64).reshape(3))


def _rows(rows: list, n_cols: int) -> np.ndarray:
    return np.ascontiguousarray(np.array(rows, dtype=np.float64).reshape(len(rows), n_cols))
