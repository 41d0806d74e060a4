"""The planning contract (after OMPL): problem, termination, status and result as values."""

from __future__ import annotations

import enum
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, ClassVar, Protocol

import numpy as np

from ..core.arrays import N_TERMS, CostParams, WorldArrays
from ..core.cost import batch_terms, fitness
from ..errors import InputError
from ..world.broadphase import broad_phase_pays, with_broad_phase
from ..world.decomposition import FREE, Decomposition, decompose
from ..world.world import KERNEL_TERRAIN_PAD_M, World
from .seeding import RouteTrees, route_trees

# The seed routes use the finest level with at most this many cells: fine enough for passages
# a few cells wide in 2-D (level 4 on the shipped scenarios, 17-28 ms of tree building). In 3-D
# a level has 8x the cells of the one above and a leg over terrain costs a sampled ground test:
# fig12's level 2 (3840 cells) took 188 ms, level 1 about 30 ms.
ROUTE_MAX_CELLS = 5000
ROUTE_MAX_CELLS_3D = 1000


class PlanStatus(enum.Enum):
    EXACT = "exact"  # collision-free and within the operational range, by the cost kernel
    INFEASIBLE = "infeasible"  # best path found still collides or is too long
    STUCK = "stuck"  # a local method stopped short of the goal (APF)


@dataclass(frozen=True)
class PlannerSpecs:
    stochastic: bool
    anytime: bool
    uses_decomposition: bool


@dataclass(frozen=True)
class Termination:
    """When a run stops: whichever limit comes first. Kernels run in chunks between checks."""

    max_iters: int = 300
    max_seconds: float | None = None
    max_evaluations: int | None = None  # cost evaluations, the fair budget across planners


@dataclass(frozen=True)
class CostBreakdown:
    cost: float
    length_m: float
    solid_collision_length_m: float
    collisions: int
    terrain_collision_length_m: float
    op_excess_m: float

    @property
    def collision_length_m(self) -> float:
        return self.solid_collision_length_m + self.terrain_collision_length_m

    @property
    def feasible(self) -> bool:
        clean = self.collisions == 0 and self.terrain_collision_length_m == 0.0 and self.op_excess_m == 0.0
        return clean and math.isfinite(self.cost)


@dataclass(frozen=True)
class PlanResult:
    status: PlanStatus
    path: np.ndarray  # (N, 3) local ENU metres, start and goal included
    breakdown: CostBreakdown
    history: np.ndarray  # (iterations,) best cost after each iteration
    iterations: int
    evaluations: int
    planner: str
    params: Mapping[str, Any]
    seed: int
    stuck_at: np.ndarray | None = None  # (3,) where a local method (APF) stopped, with STUCK


# Called between chunks of iterations with (iterations done, total, best cost so far).
Progress = Callable[[int, int, float], None]


@dataclass(frozen=True)
class PlanningProblem:
    """Everything a planner needs: the world compiled once, the end points and the weights.

    ``head`` and ``tail`` are the fixed ends of every path: the start (then, when the start is
    on the ground, the top of a vertical take-off climb) and, mirrored, the goal.
    """

    world: World
    arrays: WorldArrays
    params: CostParams
    start: np.ndarray
    goal: np.ndarray
    head: np.ndarray  # (1 or 2, 3)
    tail: np.ndarray  # (1 or 2, 3)
    free_dims: int  # coordinates a planner chooses per intermediate point: 2 or 3
    lo: np.ndarray = field(repr=False)
    hi: np.ndarray = field(repr=False)

    @cached_property
    def seed_space(self) -> Decomposition:
        """The square decomposition the seeds come from (built once, on first use): the finest
        level with at most ROUTE_MAX_CELLS cells (ROUTE_MAX_CELLS_3D in 3-D)."""
        w = self.hi - self.lo
        side = min(w[0], w[1]) / 8.0
        cap = ROUTE_MAX_CELLS_3D if self.free_dims == 3 else ROUTE_MAX_CELLS
        level = 1
        for candidate in (2, 3, 4):
            a = side / 2 ** (candidate - 1)
            cells = math.ceil(w[0] / a) * math.ceil(w[1] / a) * (math.ceil(w[2] / a) if self.free_dims == 3 else 1)
            if cells <= cap:
                level = candidate
        return decompose(self.world, self.arrays, shape="square", level=level)

    @property
    def free_space(self) -> Decomposition | None:
        """``seed_space``, or None when it has no FREE cell to draw seed points from."""
        dec = self.seed_space
        return dec if np.any(dec.status == FREE) else None

    @cached_property
    def route_trees(self) -> RouteTrees | None:
        """Any-angle trees from both ends over ``seed_space``; None when no route connects them."""
        return route_trees(self.seed_space, self.departure, self.arrival, self.arrays)

    @property
    def departure(self) -> np.ndarray:
        return self.head[-1]

    @property
    def arrival(self) -> np.ndarray:
        return self.tail[0]

    def full_path(self, inner: np.ndarray) -> np.ndarray:
        return np.ascontiguousarray(np.vstack([self.head, np.asarray(inner, float).reshape(-1, 3), self.tail]))

    def evaluate(self, path: np.ndarray) -> CostBreakdown:
        terms = np.empty((1, N_TERMS))
        batch_terms(np.ascontiguousarray(path, dtype=np.float64)[None], self.arrays, self.params, terms)
        t = terms[0]
        return CostBreakdown(
            cost=float(fitness(t, self.params)),
            length_m=float(t[0]),
            solid_collision_length_m=float(t[1]),
            collisions=int(round(t[2])),
            terrain_collision_length_m=float(t[3]),
            op_excess_m=float(t[4]),
        )


def make_problem(world: World, start, goal, *, margin_m: float, min_agl_m: float, max_agl_m: float,
                 op_range_m: float, w1: float, w2: float, broad_phase: bool | None = None) -> PlanningProblem:
    """Compile ``world`` and fix the path's ends, adding vertical take-off/landing legs.

    An end point closer to the ground than the kernel's clearance band gets a vertical leg to
    ``band + 2 pad`` above ground: the vehicle climbs straight up from its pad before it turns.
    Raises ``InputError`` (naming ``start`` or ``goal``) when that climb leaves the bounds.
    ``broad_phase`` None builds the kernel's grid where it pays (``broad_phase_pays``); True or
    False forces it. The costs are the same either way, to the last bit.
    """
    arrays = world.compile(margin_m, min_agl_m, max_agl_m)
    if broad_phase or (broad_phase is None and broad_phase_pays(arrays)):
        arrays = with_broad_phase(arrays, world.dimensions)
    start = np.asarray(start, float)
    goal = np.asarray(goal, float)
    ends = []
    for name, point in (("start", start), ("goal", goal)):
        pts = [point]
        if world.has_ground:
            ground = float(world.terrain.height_at(point[0], point[1]))
            if point[2] - ground < arrays.agl_lo_m + arrays.terrain_pad_m:
                top = point.copy()
                top[2] = ground + arrays.agl_lo_m + 2.0 * KERNEL_TERRAIN_PAD_M
                if top[2] > world.bounds_hi[2]:
                    raise InputError(f"{name}: the vertical climb to {top[2]:.2f} m leaves the bounds")
                pts.append(top)
        ends.append(np.array(pts))
    head = ends[0]
    tail = ends[1][::-1].copy()
    return PlanningProblem(
        world=world,
        arrays=arrays,
        params=CostParams(float(w1), float(w2), float(op_range_m)),
        start=start,
        goal=goal,
        head=np.ascontiguousarray(head),
        tail=np.ascontiguousarray(tail),
        free_dims=world.dimensions,
        lo=np.asarray(world.bounds_lo, float),
        hi=np.asarray(world.bounds_hi, float),
    )


class Planner(Protocol):
    name: ClassVar[str]
    specs: ClassVar[PlannerSpecs]

    def solve(self, problem: PlanningProblem, stop: Termination, rng: np.random.Generator,
              progress: Progress | None = None) -> PlanResult: ...
