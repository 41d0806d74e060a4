"""Hypothesis strategies shared by the kernel tests: bounds, obstacles, peaks, paths."""

import numpy as np
from hypothesis import HealthCheck, assume, settings
from hypothesis import strategies as st

from uavpath_mission.world.obstacles import Box, Circle, Cylinder, Rectangle, Sphere
from uavpath_mission.world.terrain import Peak

SETTINGS = settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])

LO = (-60.0, -60.0, 0.0)
HI = (60.0, 60.0, 80.0)

xy = st.floats(-55.0, 55.0, allow_nan=False)
zs = st.floats(0.0, 75.0, allow_nan=False)

obstacles = st.one_of(
    st.builds(lambda x, y, z, r: Sphere((x, y, z), r), xy, xy, zs, st.floats(1.0, 20.0)),
    st.builds(lambda x, y, r, z0, h: Cylinder((x, y), r, z0, z0 + h), xy, xy, st.floats(1.0, 15.0), zs,
              st.floats(1.0, 40.0)),
    st.builds(lambda x, y, z, sx, sy, sz: Box((x, y, z), (x + sx, y + sy, z + sz)), xy, xy, zs,
              st.floats(1.0, 30.0), st.floats(1.0, 30.0), st.floats(1.0, 30.0)),
    st.builds(lambda x, y, r: Circle((x, y), r), xy, xy, st.floats(1.0, 15.0)),
    st.builds(lambda x, y, sx, sy: Rectangle((x, y), (x + sx, y + sy)), xy, xy, st.floats(1.0, 30.0),
              st.floats(1.0, 30.0)),
)

peaks = st.builds(lambda h, x, y, s: Peak(h, (x, y), s), st.floats(1.0, 40.0), xy, xy, st.floats(5.0, 300.0))


@st.composite
def paths(draw, n_points=None):
    """(K, 3) paths inside the bounds; some legs vertical, some points repeated."""
    k = draw(st.integers(2, 6)) if n_points is None else n_points
    pts = [np.array([draw(xy), draw(xy), draw(zs)])]
    for _ in range(k - 1):
        p = np.array([draw(xy), draw(xy), draw(zs)])
        kind = draw(st.sampled_from(["free", "free", "free", "vertical", "repeat", "level"]))
        if kind == "vertical":
            p[:2] = pts[-1][:2]
        elif kind == "repeat":
            p = pts[-1].copy()
        elif kind == "level":
            p[2] = pts[-1][2]
        pts.append(p)
    path = np.ascontiguousarray(np.array(pts))
    # Legs of zero length or longer than 1e-100 m (see resolvable() in test_geometry.py).
    legs = np.diff(path, axis=0)
    for length in (np.hypot(np.hypot(legs[:, 0], legs[:, 1]), legs[:, 2]), np.hypot(legs[:, 0], legs[:, 1])):
        assume(np.all((length == 0.0) | (length > 1e-100)))
    return path


