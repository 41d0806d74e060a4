"""Artificial potential field descent (Khatib, IJRR 5(1) 1986) over the compiled world.

Symbols of the literature and their names here (see ``docs/algorithms/apf.md``):

=================  ==========================  =============================================
symbol             code                        meaning
=================  ==========================  =============================================
q, q_g             ``q``, ``goal``             current position, goal (the arrival point)
rho_g              ``rg``                      distance to the goal
zeta, d*           ``zeta``, ``d_star``        attractive gain; quadratic -> conic switch
eta, rho_0         ``eta``, ``rho0``           repulsive gain; influence distance
rho, grad rho      ``rho``, ``gx, gy, gz``     distance to an inflated solid and its gradient
alpha              ``step_m``                  fixed step along F / |F|
=================  ==========================  =============================================

Attraction (Choset's bounded form): ``F_att = -zeta (q - q_g)`` for ``rho_g <= d*``, else
``-zeta d* (q - q_g) / rho_g``. Repulsion of each solid (spheres, vertical cylinders, which
include the 2-D circles, and boxes, which include the 2-D rectangles) and, in 3-D worlds, of the
ground band: ``F_rep = eta (1/rho - 1/rho_0) rho^-2 grad rho`` for ``rho < rho_0``. Near the goal
the repulsion is scaled by ``s = min(1, (rho_g / shield)^2)`` (Ge & Cui's GNRON fix, saturated),
which keeps the goal the global minimum when it sits close to the ground or a solid (a landing
leg's top is 0.1 m above the padded ground band).

The kernels only read the world; no function is ever passed in.
"""

import math

import numpy as np

from ._jit import kernel
from .cost import segment_collision

# Descent states returned by ``apf_descend``.
APF_RUNNING = 0
APF_REACHED = 1
APF_STUCK = 2

# Smallest distance used in the repulsion: inside a solid (rho <= 0) the force is that of a point
# this close to its surface, pointing out through the nearest face.
RHO_MIN_M = 1.0e-3


@kernel
def _sphere_distance(q, cx, cy, cz, r):
    """(rho, unit gradient) of the distance from q to a sphere's surface (negative inside)."""
    vx = q[0] - cx
    vy = q[1] - cy
    vz = q[2] - cz
    n = math.sqrt(vx * vx + vy * vy + vz * vz)
    if n == 0.0:
        return -r, 1.0, 0.0, 0.0
    return n - r, vx / n, vy / n, vz / n


@kernel
def _cylinder_distance(q, cx, cy, r, z_lo, z_hi):
    """(rho, unit gradient) to a finite vertical cylinder; 2-D circles have z_lo, z_hi = -+1e9."""
    vx = q[0] - cx
    vy = q[1] - cy
    rxy = math.sqrt(vx * vx + vy * vy)
    if rxy > 0.0:
        ux = vx / rxy
        uy = vy / rxy
    else:
        ux = 1.0
        uy = 0.0
    dr = rxy - r
    dz = 0.0
    sz = 0.0
    if q[2] < z_lo:
        dz = z_lo - q[2]
        sz = -1.0
    elif q[2] > z_hi:
        dz = q[2] - z_hi
        sz = 1.0
    if dr > 0.0 and dz > 0.0:
        rho = math.sqrt(dr * dr + dz * dz)
        return rho, dr * ux / rho, dr * uy / rho, dz * sz / rho
    if dr > 0.0:
        return dr, ux, uy, 0.0
    if dz > 0.0:
        return dz, 0.0, 0.0, sz
    # Inside: leave through the nearest face (side, bottom or top).
    below = q[2] - z_lo
    above = z_hi - q[2]
    if -dr <= below and -dr <= above:
        return dr, ux, uy, 0.0
    if below <= above:
        return -below, 0.0, 0.0, -1.0
    return -above, 0.0, 0.0, 1.0


@kernel
def _box_distance(q, b):
    """(rho, unit gradient) to an axis-aligned box row ``b`` = (lo_x, lo_y, lo_z, hi_x, hi_y, hi_z)."""
    d0 = q[0] - min(max(q[0], b[0]), b[3])
    d1 = q[1] - min(max(q[1], b[1]), b[4])
    d2 = q[2] - min(max(q[2], b[2]), b[5])
    rho = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
    if rho > 0.0:
        return rho, d0 / rho, d1 / rho, d2 / rho
    # Inside: the face with the least penetration.
    best = math.inf
    axis = 0
    sign = 1.0
    for k in range(3):
        lo_pen = q[k] - b[k]
        hi_pen = b[k + 3] - q[k]
        if lo_pen < best:
            best = lo_pen
            axis = k
            sign = -1.0
        if hi_pen < best:
            best = hi_pen
            axis = k
            sign = 1.0
    if axis == 0:
        return -best, sign, 0.0, 0.0
    if axis == 1:
        return -best, 0.0, sign, 0.0
    return -best, 0.0, 0.0, sign


@kernel
def _terrain_and_gradient(peaks, x, y):
    """Ground height h(x, y) and its gradient (dh/dx, dh/dy)."""
    h = 0.0
    hx = 0.0
    hy = 0.0
    for i in range(peaks.shape[0]):
        ex = x - peaks[i, 1]
        ey = y - peaks[i, 2]
        e = peaks[i, 0] * math.exp(-(ex * ex + ey * ey) / peaks[i, 3])
        h += e
        hx += -2.0 * ex / peaks[i, 3] * e
        hy += -2.0 * ey / peaks[i, 3] * e
    return h, hx, hy


@kernel
def _khatib(rho, rho0, eta):
    """(force magnitude along grad rho, potential) of one repulsive source; zero beyond rho0."""
    if rho >= rho0:
        return 0.0, 0.0
    r = max(rho, RHO_MIN_M)
    k = 1.0 / r - 1.0 / rho0
    return eta * k / (r * r), 0.5 * eta * k * k


@kernel
def apf_force(q, goal, zeta, d_star, eta, rho0, shield_m, planar, world, out):
    """Total force at ``q`` into ``out`` (3,); returns |F|. ``planar`` > 0 zeroes F_z (2-D)."""
    dx = q[0] - goal[0]
    dy = q[1] - goal[1]
    dz = q[2] - goal[2]
    rg = math.sqrt(dx * dx + dy * dy + dz * dz)
    # Attraction: quadratic near the goal, conic (bounded) beyond d*.
    ka = zeta if rg <= d_star else zeta * d_star / rg
    fx = -ka * dx
    fy = -ka * dy
    fz = -ka * dz
    # Repulsion, summed over every source within rho0.
    rx = 0.0
    ry = 0.0
    rz = 0.0
    u_rep = 0.0
    s = world.spheres
    for i in range(s.shape[0]):
        rho, gx, gy, gz = _sphere_distance(q, s[i, 0], s[i, 1], s[i, 2], s[i, 3])
        m, u = _khatib(rho, rho0, eta)
        rx += m * gx
        ry += m * gy
        rz += m * gz
        u_rep += u
    c = world.cylinders
    for i in range(c.shape[0]):
        rho, gx, gy, gz = _cylinder_distance(q, c[i, 0], c[i, 1], c[i, 2], c[i, 3], c[i, 4])
        m, u = _khatib(rho, rho0, eta)
        rx += m * gx
        ry += m * gy
        rz += m * gz
        u_rep += u
    b = world.boxes
    for i in range(b.shape[0]):
        rho, gx, gy, gz = _box_distance(q, b[i])
        m, u = _khatib(rho, rho0, eta)
        rx += m * gx
        ry += m * gy
        rz += m * gz
        u_rep += u
    if world.terrain_on > 0.0:
        # The height band above ground: the clearance to its floor (the cost kernel's, padded)
        # and to its ceiling, with the exact gradient of the vertical clearance.
        h, hx, hy = _terrain_and_gradient(world.peaks, q[0], q[1])
        agl = q[2] - h
        floor = world.agl_lo_m + world.terrain_pad_m
        ceiling = world.agl_hi_m - world.terrain_pad_m
        m, u = _khatib(agl - floor, rho0, eta)
        rx += m * -hx
        ry += m * -hy
        rz += m
        u_rep += u
        m, u = _khatib(ceiling - agl, rho0, eta)
        rx += m * hx
        ry += m * hy
        rz -= m
        u_rep += u
    # GNRON (Ge & Cui 2000), saturated: U = s U_rep, s = min(1, (rg / shield)^2), so
    # F = s F_rep - U_rep grad s, and grad s = 2 (q - q_g) / shield^2 inside shield of the goal.
    if rg < shield_m:
        sc = (rg / shield_m) ** 2
        kg = 2.0 * u_rep / (shield_m * shield_m)
        fx += sc * rx - kg * dx
        fy += sc * ry - kg * dy
        fz += sc * rz - kg * dz
    else:
        fx += rx
        fy += ry
        fz += rz
    if planar > 0.0:
        fz = 0.0
    out[0] = fx
    out[1] = fy
    out[2] = fz
    return math.sqrt(fx * fx + fy * fy + fz * fz)


@kernel
def apf_descend(traj, best_dist, k0, history, it0, n_iters, steps_per_iter, max_steps, goal,
                zeta, d_star, eta, rho0, shield_m, step_m, goal_tol_m, window, min_progress_m,
                force_eps, planar, lo, hi, world):
    """Descend from ``traj[k0]`` for up to ``n_iters`` iterations of ``steps_per_iter`` steps.

    ``traj`` (max_steps + 1, 3) receives the positions, ``best_dist`` (max_steps + 1,) the
    smallest distance to the goal reached up to each step, ``history[it]`` that distance after
    iteration ``it``. Stops at the goal (within ``goal_tol_m``), when stuck (the best distance
    improved by less than ``min_progress_m`` over the last ``window`` steps, or |F| below
    ``force_eps``) or at ``max_steps``. Returns (state, k, iterations run); ``traj[k]`` is the
    last position and ``k`` the number of steps (= force evaluations) so far.
    """
    force = np.empty(3)
    k = k0
    state = APF_RUNNING
    iters = 0
    for it in range(it0, it0 + n_iters):
        for _ in range(steps_per_iter):
            q = traj[k]
            dx = q[0] - goal[0]
            dy = q[1] - goal[1]
            dz = q[2] - goal[2]
            if math.sqrt(dx * dx + dy * dy + dz * dz) <= goal_tol_m:
                state = APF_REACHED
                break
            if k >= max_steps:
                break
            if k >= window and best_dist[k - window] - best_dist[k] < min_progress_m:
                state = APF_STUCK
                break
            f = apf_force(q, goal, zeta, d_star, eta, rho0, shield_m, planar, world, force)
            if not f > force_eps:  # also catches NaN
                state = APF_STUCK
                break
            for a in range(3):
                traj[k + 1, a] = min(max(q[a] + step_m * force[a] / f, lo[a]), hi[a])
            k += 1
            p = traj[k]
            d = math.sqrt((p[0] - goal[0]) ** 2 + (p[1] - goal[1]) ** 2 + (p[2] - goal[2]) ** 2)
            best_dist[k] = min(best_dist[k - 1], d)
        history[it] = best_dist[k]
        iters += 1
        if state != APF_RUNNING or k >= max_steps:
            break
    return state, k, iters


@kernel
def _leg_is_clean(p0, p1, world):
    """No solid entered and (3-D) no ground-band violation on the leg, by the cost kernel."""
    # The cost kernel's own tests, so a leg kept here is clean when the path is scored.
    _, count, ground = segment_collision(p0, p1, world, True)
    return count == 0 and ground <= 0.0


@kernel
def _point_segment_distance(p, a, b):
    abx = b[0] - a[0]
    aby = b[1] - a[1]
    abz = b[2] - a[2]
    apx = p[0] - a[0]
    apy = p[1] - a[1]
    apz = p[2] - a[2]
    ll = abx * abx + aby * aby + abz * abz
    t = 0.0
    if ll > 0.0:
        t = min(max((apx * abx + apy * aby + apz * abz) / ll, 0.0), 1.0)
    ex = apx - t * abx
    ey = apy - t * aby
    ez = apz - t * abz
    return math.sqrt(ex * ex + ey * ey + ez * ez)


@kernel
def simplify_trajectory(traj, tol_m, world):
    """Douglas-Peucker over the (n, 3) trajectory; returns the boolean mask of points kept.

    A run of points is replaced by one leg only if no point of it lies farther than ``tol_m``
    from the leg *and* the leg is clean by the cost kernel (no solid entered, ground band kept),
    so the simplification never adds a collision; otherwise the run is split at its farthest
    point. The ends are always kept.
    """
    n = traj.shape[0]
    keep = np.zeros(n, dtype=np.bool_)
    keep[0] = True
    keep[n - 1] = True
    stack = np.empty((n, 2), dtype=np.int64)
    top = 0
    if n > 2:
        stack[0, 0] = 0
        stack[0, 1] = n - 1
        top = 1
    while top > 0:
        top -= 1
        i = stack[top, 0]
        j = stack[top, 1]
        if j <= i + 1:
            continue
        far = i + 1
        dmax = -1.0
        for m in range(i + 1, j):
            d = _point_segment_distance(traj[m], traj[i], traj[j])
            if d > dmax:
                dmax = d
                far = m
        if dmax > tol_m or not _leg_is_clean(traj[i], traj[j], world):
            keep[far] = True
            stack[top, 0] = i
            stack[top, 1] = far
            stack[top + 1, 0] = far
            stack[top + 1, 1] = j
            top += 2
    return keep
