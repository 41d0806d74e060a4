"""How much range and time a mission takes, from the path as :func:`build_mission` flies it.

The flown line is the one the mission commands: straight up from the start to the take-off
altitude, the waypoints, then for "land" (and "loiter": the vehicle must come down some time)
to the goal at the last altitude and straight down to the ground; for "rtl" the autopilot's
return (``mission.route.rtl_legs``, the rule the route check and the mock vehicle fly by): up to
the return altitude ``rtl_alt_m`` above the start pad unless already higher, back over the pad
(where the vehicle armed: its home) at that altitude, and down.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import InputError, PlanningError
from .build import ENDINGS, check_path, profile
from .route import check_rtl_alt, rtl_legs


@dataclass(frozen=True)
class MissionBudget:
    length_m: float  # flown 3-D length, take-off climb and final descent included
    climb_m: float
    descent_m: float
    flight_time_s: float
    required_m: float  # length_m * (1 + reserve)
    available_m: float  # the vehicle's op_range_m
    reserve: float = 0.2
    ok: bool = True


def flown_line(path_enu, takeoff_alt_m: float | None = None, end: str = "land", ground_m=None,
               rtl_alt_m: float | None = None) -> np.ndarray:
    """(M, 3) ENU corners of the line the mission flies, from the ground at the start to the end;
    ``rtl_alt_m`` (the vehicle's RTL return altitude, above the start pad) is needed for "rtl"."""
    if end not in ENDINGS:
        raise InputError(f"mission ending must be one of {list(ENDINGS)} (got {end!r})")
    if end == "rtl" and rtl_alt_m is None:
        # No default here: it is the firmware's parameter (route.DEFAULT_RTL_ALT_M), and the
        # range of the way home depends on it.
        raise InputError("an rtl ending needs the vehicle's RTL return altitude (rtl_alt_m)")
    rows = check_path(path_enu, ground_m)
    takeoff, waypoints, _ = profile(rows, takeoff_alt_m, end)
    goal = rows[-1]
    pad = (float(rows[0, 0]), float(rows[0, 1]), float(rows[0, 3]))
    pts = [np.array(pad), takeoff[:3], *waypoints[:, :3]]
    last = pts[-1]
    if end == "rtl":
        home = rtl_legs(tuple(float(c) for c in last), pad, check_rtl_alt(rtl_alt_m))
        pts += [np.array(p) for p in home]
    else:
        pts += [np.array([goal[0], goal[1], last[2]]), np.array([goal[0], goal[1], goal[3]])]
    return np.array(pts)


def mission_budget(path_enu, *, op_range_m: float, cruise_speed_mps: float, climb_rate_mps: float,
                   descent_rate_mps: float, takeoff_alt_m: float | None = None, end: str = "land",
                   reserve: float = 0.2, ground_m=None, rtl_alt_m: float | None = None) -> MissionBudget:
    """Range and time of the mission; a leg takes as long as its slowest axis (horizontal at
    cruise speed, vertical at the climb or descent rate), as the flight controllers limit them."""
    if not (isinstance(reserve, (int, float)) and 0.0 <= reserve < 1.0):
        raise InputError(f"range reserve {reserve!r} must be a fraction in [0, 1)")
    for name, v in (("op_range_m", op_range_m), ("cruise_speed_mps", cruise_speed_mps),
                    ("climb_rate_mps", climb_rate_mps), ("descent_rate_mps", descent_rate_mps)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise InputError(f"{name} {v!r} must be a finite number > 0")
    d = np.diff(flown_line(path_enu, takeoff_alt_m, end, ground_m, rtl_alt_m), axis=0)
    h, dz = np.hypot(d[:, 0], d[:, 1]), d[:, 2]
    length = float(np.sum(np.hypot(h, dz)))
    up, down = np.clip(dz, 0, None), np.clip(-dz, 0, None)
    t = np.maximum.reduce([h / cruise_speed_mps, up / climb_rate_mps, down / descent_rate_mps])
    required = length * (1.0 + reserve)
    return MissionBudget(length_m=length, climb_m=float(up.sum()), descent_m=float(down.sum()),
                         flight_time_s=float(t.sum()), required_m=required, available_m=float(op_range_m),
                         reserve=float(reserve), ok=required <= op_range_m)


def check_budget(budget: MissionBudget) -> None:
    """Raise :class:`PlanningError` when the vehicle's range does not cover the mission + reserve."""
    if budget.ok:
        return
    raise PlanningError(
        f"mission needs {budget.required_m:.0f} m of range with the {budget.reserve * 100:.0f} % reserve "
        f"({budget.length_m:.0f} m flown + {budget.required_m - budget.length_m:.0f} m reserve) "
        f"but the vehicle has {budget.available_m:.0f} m (op_range_m)")
