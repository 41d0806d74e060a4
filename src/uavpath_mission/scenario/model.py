"""What a scenario file describes, as frozen values (defaults are the documented ones)."""

from __future__ import annotations

from dataclasses import dataclass

from ..geo.frames import Home
from ..world.world import World

__all__ = ["Home", "PlannerConfig", "Scenario", "Vehicle"]


@dataclass(frozen=True)
class Vehicle:
    op_range_m: float = 5000.0  # the paper's OP: metres of flight the battery allows
    max_leg_m: float | None = None  # longest leg between two waypoints; None = no limit
    cruise_speed_mps: float = 10.0
    climb_rate_mps: float = 3.0
    descent_rate_mps: float = 1.5
    safety_margin_m: float = 1.0  # kept from every solid, and from the ground
    min_agl_m: float = 0.0
    max_agl_m: float = 120.0
    # The autopilot's RTL return altitude above where it armed (ArduPilot RTL_ALT, PX4
    # RTL_RETURN_ALT, in metres); None: the firmware's default (mission.route.DEFAULT_RTL_ALT_M).
    rtl_alt_m: float | None = None


@dataclass(frozen=True)
class PlannerConfig:
    algorithm: str = "boa"
    population: int = 50
    iterations: int = 300
    max_waypoints: int = 5  # intermediate points between start and goal
    w1: float = 3.0  # collision weight (paper default)
    w2: float = 2.0  # operational-power weight (paper default)
    seed: int = 1


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    source: str  # the file it came from, for messages
    world: World
    start: tuple[float, float, float]
    goal: tuple[float, float, float]
    home: Home
    vehicle: Vehicle
    planner: PlannerConfig
