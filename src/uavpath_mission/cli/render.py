"""What ``plan`` shows: the JSON summary and the human table built from it."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # annotations only: rendering a summary needs no planner
    from ..planning.problem import PlanResult
    from ..safety.validator import ValidationReport
    from ..scenario.model import Scenario


def _num(x: float) -> float | None:
    """JSON has no infinity: an unbounded clearance is written as null."""
    return None if not math.isfinite(x) else round(float(x), 6)


def plan_summary(scenario: Scenario, result: PlanResult, report: ValidationReport, runtime_s: float,
                 files: list[str]) -> dict[str, Any]:
    b = result.breakdown
    return {
        "scenario": scenario.name,
        "algorithm": result.planner,
        "seed": result.seed,
        "status": result.status.value,
        "feasible": bool(report.ok and b.feasible),
        "cost": b.cost,
        "length_m": report.length_m,
        "collision_length_m": b.collision_length_m,
        "collisions": b.collisions,
        "op_used_m": report.length_m,
        "op_limit_m": scenario.vehicle.op_range_m,
        "runtime_s": round(runtime_s, 4),
        "iterations": result.iterations,
        "evaluations": result.evaluations,
        # null where a planner had no path yet (APF until it stops)
        "convergence": [float(c) if math.isfinite(c) else None for c in result.history],
        "validation": {
            "ok": report.ok,
            "violations": [v.message for v in report.violations],
            "min_solid_clearance_m": _num(report.min_solid_clearance_m),
            "min_ground_clearance_m": _num(report.min_ground_clearance_m),
            "terrain_tolerance_m": report.terrain_tolerance_m,
            "safety_margin_m": scenario.vehicle.safety_margin_m,
        },
        "path": [[float(c) for c in p] for p in result.path],
        "stuck_at": None if result.stuck_at is None else [float(c) for c in result.stuck_at],
        "files": files,
    }


def summary_table(s: dict[str, Any]) -> str:
    v = s["validation"]
    rows = [
        ("scenario", s["scenario"]),
        ("algorithm / seed", f"{s['algorithm']} / {s['seed']}"),
        ("status", f"{s['status']}, validator {'accepts' if v['ok'] else 'REJECTS'} the path"),
        ("cost", f"{s['cost']:.3f}"),
        ("length", f"{s['length_m']:.2f} m of {s['op_limit_m']:g} m operational range"),
        ("collisions", f"{s['collisions']} ({s['collision_length_m']:.3f} m inside obstacles or terrain)"),
        ("clearance", _clearance(v)),
        ("waypoints", f"{len(s['path'])} points along the path"),
        ("iterations", f"{s['iterations']} ({s['evaluations']} cost evaluations) in {s['runtime_s']:.2f} s"),
    ]
    if s["stuck_at"] is not None:
        rows.append(("stuck at", "(" + ", ".join(f"{c:.2f}" for c in s["stuck_at"]) + ") in a local minimum"))
    m = s.get("mission")
    if s.get("mission_error"):
        rows.append(("mission", f"NOT EXPORTED: {s['mission_error']}"))
    if m is not None:
        fence = f", {m['fence_items']} fence items" if m["fence"] else ""
        rows.append(("mission", f"{m['items']} items for {m['firmware']} ({m['frame']} altitudes, ends with "
                                f"{m['end']}{fence}); flies {m['length_m']:.0f} m in about "
                                f"{m['flight_time_s']:.0f} s, needs {m['required_m']:.0f} m of "
                                f"{m['available_m']:.0f} m with {m['reserve']:.0%} reserve"))
    if s.get("upload"):
        u = s["upload"]
        verified = ", ".join(f"{n} {k}" for k, n in u["verified"].items())
        r = u.get("rechecked")  # a vehicle of the other firmware: its RTL at its own default return altitude
        rechecked = ("" if not r else f"; RTL return checked again at the vehicle's default {r['rtl_alt_m']:g} m "
                                      f"(flies {r['length_m']:.0f} m, needs {r['required_m']:.0f} m of range)")
        rows.append(("upload", f"verified on {u['connection']} ({u['firmware']}, {u['backend']}): {verified} items"
                               f"{rechecked}"))
    if s.get("upload_error"):
        rows.append(("upload", f"FAILED: {s['upload_error']}"))
    if s["files"]:
        rows.append(("written", ", ".join(s["files"])))
    width = max(len(k) for k, _ in rows)
    return "".join(f"{k:<{width}}  {val}\n" for k, val in rows)


def _clearance(v: dict[str, Any]) -> str:
    parts = []
    if v["min_solid_clearance_m"] is not None:
        parts.append(f"{v['min_solid_clearance_m']:.3f} m to solids")
    if v["min_ground_clearance_m"] is not None:
        parts.append(f"{v['min_ground_clearance_m']:.3f} m above ground (+-{v['terrain_tolerance_m']:g} m)")
    parts.append(f"margin {v['safety_margin_m']:g} m")
    return ", ".join(parts)
