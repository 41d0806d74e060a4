"""Every planner by name. A new planner is one line here; the shared test suite then covers it.

A planner's module (and so its Numba kernels) is imported only when that planner is asked for:
``plan --algorithm boa`` never imports ACO's, APF's or PSO's kernels, and the names alone
(``PLANNERS``, for option choices and the scenario loader) import nothing.
"""

from __future__ import annotations

import importlib

# name -> (module in this package, planner class with ``from_settings(population=, n_points=)`` and ``solve(...)``).
_WHERE = {
    "boa": ("boa", "BoaPlanner"),
    "pso": ("pso", "PsoPlanner"),
    "aco": ("aco", "AcoPlanner"),
    "apf": ("apf", "ApfPlanner"),
}
PLANNERS = tuple(_WHERE)


def _load(name: str) -> type:
    module, cls = _WHERE[name]  # KeyError for an unknown name
    return getattr(importlib.import_module(f".{module}", __package__), cls)


def __getattr__(attr: str):
    """``PLANNER_CLASSES``, name -> class, built (importing every planner) on first use."""
    if attr == "PLANNER_CLASSES":
        classes = {name: _load(name) for name in _WHERE}
        globals()["PLANNER_CLASSES"] = classes
        return classes
    raise AttributeError(f"module {__name__!r} has no attribute {attr!r}")


def planner_class(name: str) -> type:
    """The class of planner ``name``, importing only its module; ``KeyError`` for an unknown name."""
    classes = globals().get("PLANNER_CLASSES")  # once built (or patched by a test), it is the registry
    return classes[name] if classes is not None else _load(name)


def make_planner(name: str, *, population: int, n_points: int):
    """A planner by name with the shared settings; ``KeyError`` for an unknown name."""
    return planner_class(name).from_settings(population=population, n_points=n_points)
