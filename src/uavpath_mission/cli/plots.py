"""Figures (matplotlib, imported only here): convergence over seeds (Fig. 19) and paths (Figs 13-17)."""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any

import numpy as np

from ..files import write_atomic_bytes
from ..planning.optimum import Reference
from ..scenario.model import Scenario
from ..world.obstacles import Box, Cylinder, Sphere


def comparison_figure(target: Path, scenario: Scenario, runs: dict[str, list[dict[str, Any]]],
                      reference: Reference) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_c, ax_p) = plt.subplots(1, 2, figsize=(13, 5.5))
    for name, rs in runs.items():
        n = min(len(r["history"]) for r in rs)
        if n == 0:
            continue
        h = np.array([r["history"][:n] for r in rs])
        evals = np.median([r["evaluations"] for r in rs]) * np.arange(1, n + 1) / n
        # NaN where a planner had no path yet: APF has one only when it stops, so it is a point.
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # the all-NaN columns
            med, q25, q75 = np.nanmedian(h, axis=0), np.nanpercentile(h, 25, axis=0), np.nanpercentile(h, 75, axis=0)
        single = np.count_nonzero(np.isfinite(med)) == 1
        label = f"{name} ({'final path, ' if single else ''}median of {len(rs)})"
        (line,) = ax_c.plot(evals, med, marker="o" if single else None, label=label)
        ax_c.fill_between(evals, q25, q75, color=line.get_color(), alpha=0.2)
        best = min(rs, key=lambda r: r["cost"])
        ax_p.plot(best["path"][:, 0], best["path"][:, 1], "-o", ms=3, color=line.get_color(),
                  label=f"{name}, seed {best['seed']}: {best['length_m']:.2f} m")
    ax_c.axhline(reference.length_m, color="k", ls="--", lw=1, label=f"reference length {reference.length_m:.2f} m")
    ax_c.set_xlabel("cost evaluations")
    ax_c.set_ylabel("best cost (Eq. 21)")
    ax_c.set_title(f"{scenario.name}: convergence, median and quartiles over seeds")
    ax_c.legend(fontsize=8)
    draw_world_top(ax_p, scenario)
    ax_p.plot(reference.path[:, 0], reference.path[:, 1], "k--", lw=1, label="reference")
    ax_p.set_title("best path of each planner (top view)")
    ax_p.legend(fontsize=8)
    return _save(fig, target)


def _save(fig, target: Path) -> Path:
    """Render the whole figure in memory, then write it atomically."""
    import io

    import matplotlib.pyplot as plt

    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format=target.suffix.lstrip(".").lower(), dpi=110)
    plt.close(fig)
    write_atomic_bytes(target, buf.getvalue())
    return target


def draw_world_top(ax, scenario: Scenario) -> None:
    """Obstacles as footprints, terrain as contour lines (Fig. 2), bounds as the frame."""
    import matplotlib.patches as mp

    w = scenario.world
    lo, hi = np.asarray(w.bounds_lo), np.asarray(w.bounds_hi)
    if w.terrain.peaks:
        x, y = np.meshgrid(np.linspace(lo[0], hi[0], 200), np.linspace(lo[1], hi[1], 200))
        cs = ax.contour(x, y, w.terrain.height_at(x, y), levels=10, cmap="terrain", linewidths=0.8)
        ax.clabel(cs, fontsize=6)
    for _, s in w.solids():
        if isinstance(s, Sphere):
            ax.add_patch(mp.Circle(s.center[:2], s.radius_m, color="tab:red", alpha=0.35))
        elif isinstance(s, Cylinder):
            ax.add_patch(mp.Circle(s.center, s.radius_m, color="tab:brown", alpha=0.45))
        elif isinstance(s, Box):
            ax.add_patch(mp.Rectangle(s.min[:2], s.max[0] - s.min[0], s.max[1] - s.min[1], color="tab:gray", alpha=0.5))
    ax.plot(*scenario.start[:2], "g^", ms=9)
    ax.plot(*scenario.goal[:2], "r*", ms=11)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")


def plan_figure(target: Path, scenario: Scenario, path: np.ndarray, cells=None) -> Path:
    """The world and the path: a top view (Fig. 2 contours, Fig. 18 cells when given) and, in
    3-D, the altitude profile along the path over the ground it crosses."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    three_d = scenario.world.dimensions == 3
    fig, axes = plt.subplots(1, 2 if three_d else 1, figsize=(13 if three_d else 7, 6), squeeze=False)
    top = axes[0, 0]
    if cells is not None:
        draw_cells(top, cells, float(np.median(path[:, 2])))
    draw_world_top(top, scenario)
    top.plot(path[:, 0], path[:, 1], "-o", color="tab:blue", ms=4, label="path")
    top.set_title(f"{scenario.name}: top view")
    top.legend(fontsize=8)
    if three_d:
        draw_profile(axes[0, 1], scenario, path)
    return _save(fig, target)


def draw_profile(ax, scenario: Scenario, path: np.ndarray) -> None:
    """Altitude along the path against the ground and the required clearance below it."""
    v = scenario.vehicle
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    s = np.r_[0.0, np.cumsum(seg)]
    fine = np.linspace(0.0, s[-1], 600)
    xy = np.column_stack([np.interp(fine, s, path[:, a]) for a in range(3)])
    ground = scenario.world.terrain.height_at(xy[:, 0], xy[:, 1])
    ax.fill_between(fine, 0.0, ground, color="tab:brown", alpha=0.5, label="ground")
    ax.plot(fine, ground + max(v.safety_margin_m, v.min_agl_m), color="tab:brown", ls=":", lw=1,
            label="required clearance")
    ax.plot(s, path[:, 2], "-o", color="tab:blue", ms=4, label="path altitude")
    ax.set_xlabel("distance along the path (m)")
    ax.set_ylabel("altitude above home (m)")
    ax.set_title("altitude profile")
    ax.legend(fontsize=8)


def draw_cells(ax, cells, z_m: float) -> None:
    """The decomposition's cells (Fig. 18) in the layer containing ``z_m``, by status."""
    from matplotlib.collections import PolyCollection

    layer = int(np.clip(np.searchsorted(cells.z_edges, z_m) - 1, 0, cells.n_layers - 1))
    idx = np.arange(cells.n_columns) + layer * cells.n_columns
    colours = {0: (0.6, 0.9, 0.6, 0.35), 1: (1.0, 0.85, 0.4, 0.45), 2: (0.5, 0.5, 0.5, 0.55)}
    polys = [cells.polygons[c, : cells.n_vertices[c]] for c in range(cells.n_columns)]
    ax.add_collection(PolyCollection(polys, facecolors=[colours[int(cells.status[i])] for i in idx],
                                     edgecolors=(0.3, 0.3, 0.3, 0.4), linewidths=0.4))
