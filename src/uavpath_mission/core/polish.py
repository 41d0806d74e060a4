"""Final refinement of a clean path: a (1+1)-CMA-ES with constraint handling.

Why this exists: a population method on the K-point encoding ends near, not at, the best
polyline of its corridor. Where several legs touch obstacles, every move of one point either
lengthens the path or makes it collide, while a coordinated move of several points shortens it:
the best path sits at the end of a narrow ridge of the penalised cost. Single-point moves (the
throws' fine local search, PSO's and ACO's steps late in a run) stall on that ridge; measured on
fig08, a local search of single-point moves started at the exact optimum ended 1.5 % above the
best five-point polyline of the same corridor, which SLSQP puts at +0.22 %.

The method is Arnold & Hansen, "A (1+1)-CMA-ES for constrained optimisation", GECCO 2012: one
parent, a Cholesky-like factor ``A`` of the search distribution learned from successful steps
(Igel, Suttorp & Hansen 2006), and, for every constraint a candidate violates, a fading record
of the steps that violated it, along which the distribution is shrunk. It learns the ridge's
direction from the steps, so it needs nothing but a yes/no per constraint and the length.

Constraints: one per leg that moves (clean of solids and of the ground band, by the cost
kernel's exact tests), one for the bounds and one for the operational range. The objective is
the path's length, so a refined path is clean and never longer than the one it started from.
"""

import math

import numpy as np

from ._jit import kernel
from .cost import _is_ground_leg, segment_collision

# Arnold & Hansen's settings, as functions of the dimension n (their Table 1).
P_TARGET = 2.0 / 11.0
C_P = 1.0 / 12.0
N_ANCESTOR = 5  # a failure worse than the fifth last success shrinks A along its step
SIGMA_MIN_M = 1e-6  # steps below a micrometre cannot shorten a path measurably


@kernel
def _solve(a, b, out, work):
    """``out = a^-1 b`` by Gaussian elimination with partial pivoting (``work``: (n, n + 1))."""
    n = b.shape[0]
    for i in range(n):
        for j in range(n):
            work[i, j] = a[i, j]
        work[i, n] = b[i]
    for col in range(n):
        piv = col
        for r in range(col + 1, n):
            if abs(work[r, col]) > abs(work[piv, col]):
                piv = r
        if piv != col:
            for j in range(col, n + 1):
                tmp = work[col, j]
                work[col, j] = work[piv, j]
                work[piv, j] = tmp
        d = work[col, col]
        for r in range(col + 1, n):
            f = work[r, col] / d
            if f != 0.0:
                for j in range(col, n + 1):
                    work[r, j] -= f * work[col, j]
    for i in range(n - 1, -1, -1):
        acc = work[i, n]
        for j in range(i + 1, n):
            acc -= work[i, j] * out[j]
        out[i] = acc / work[i, i]


@kernel
def _check(path, first, last, fixed_m, lo, hi, d, world, op_range_m, viol):
    """Length of ``path`` and its violated constraints (``viol``, 1 per violation); returns (length, count).

    Constraint j < m is leg ``first - 1 + j`` (m = last - first + 1 legs move), m the bounds of
    the moved points, m + 1 the operational range.
    """
    m = last - first + 1
    count = 0
    length = fixed_m
    for j in range(m):
        leg = first - 1 + j
        a = path[leg]
        b = path[leg + 1]
        length += math.sqrt((b[0] - a[0]) ** 2 + (b[1] - a[1]) ** 2 + (b[2] - a[2]) ** 2)
        ground = world.terrain_on > 0.0 and not _is_ground_leg(path, leg)
        inside, hits, below = segment_collision(a, b, world, ground)
        viol[j] = 1 if (inside > 0.0 or hits > 0 or below > 0.0) else 0
        count += viol[j]
    out = 0
    for i in range(first, last):
        for k in range(d):
            if path[i, k] < lo[k] or path[i, k] > hi[k]:
                out = 1
    viol[m] = out
    viol[m + 1] = 1 if length > op_range_m else 0
    return length, count + viol[m] + viol[m + 1]


@kernel
def polish_path(path, first, last, d, unit_m, sigma0, lo, hi, world, op_range_m, max_evals, rng):
    """Shorten the clean ``path`` (N, 3) in place by moving points ``first .. last - 1``.

    Only their first ``d`` coordinates move (2-D worlds keep their altitude). ``unit_m`` scales
    the search space (one unit = ``unit_m`` metres), ``sigma0`` is the first step in units.
    Stops after ``max_evals`` candidates, or when steps have fallen under a micrometre and a
    restart from the best path gained nothing. Returns
    (evaluations, length); the path is left untouched when it was not clean to begin with.
    """
    n = (last - first) * d
    m = last - first + 1
    nc = m + 2
    viol = np.zeros(nc, dtype=np.int64)
    fixed_m = 0.0
    for leg in range(path.shape[0] - 1):
        if leg < first - 1 or leg > last - 1:
            a = path[leg]
            b = path[leg + 1]
            fixed_m += math.sqrt((b[0] - a[0]) ** 2 + (b[1] - a[1]) ** 2 + (b[2] - a[2]) ** 2)
    fx, bad = _check(path, first, last, fixed_m, lo, hi, d, world, op_range_m, viol)
    if n == 0 or bad > 0:
        return 1, fx
    damp = 1.0 + n / 2.0
    c = 2.0 / (n + 2.0)
    c_plus = 2.0 / (n * n + 6.0)
    c_minus = 0.4 / (n ** 1.6 + 1.0)
    c_c = 1.0 / (n + 2.0)
    beta = 0.1 / (n + 2.0)
    A = np.eye(n)
    s = np.zeros(n)
    V = np.zeros((nc, n))
    W = np.zeros((nc, n))
    z = np.empty(n)
    Az = np.empty(n)
    w = np.empty(n)
    work = np.empty((n, n + 1))
    base = path[first:last].copy()
    x = np.zeros(n)
    y = np.empty(n)
    cand = path.copy()
    ancestors = np.full(N_ANCESTOR, np.inf)
    n_success = 0
    p_succ = P_TARGET
    sigma = sigma0
    evals = 1
    restart_from = fx
    while evals < max_evals:
        if sigma * unit_m <= SIGMA_MIN_M:
            # Converged: a restart (a fresh distribution around the best path) either finds the
            # ridge the collapsed one had lost, or shows that there is nothing left to gain.
            if restart_from - fx <= SIGMA_MIN_M:
                break
            restart_from = fx
            for i in range(n):
                base[i // d, i % d] += unit_m * x[i]
                x[i] = 0.0
                s[i] = 0.0
                for j in range(n):
                    A[i, j] = 1.0 if i == j else 0.0
            V[:, :] = 0.0
            ancestors[:] = np.inf
            n_success = 0
            p_succ = P_TARGET
            sigma = sigma0
        for i in range(n):
            z[i] = rng.standard_normal()
        for i in range(n):
            acc = 0.0
            for j in range(n):
                acc += A[i, j] * z[j]
            Az[i] = acc
            y[i] = x[i] + sigma * acc
        for i in range(last - first):
            for k in range(d):
                cand[first + i, k] = base[i, k] + unit_m * y[i * d + k]
        fy, bad = _check(cand, first, last, fixed_m, lo, hi, d, world, op_range_m, viol)
        evals += 1
        if bad > 0:
            # Shrink the distribution along the recent steps that broke each violated constraint.
            for j in range(nc):
                if viol[j]:
                    for i in range(n):
                        V[j, i] = (1.0 - c_c) * V[j, i] + c_c * Az[i]
                    _solve(A, V[j], W[j], work)
            for j in range(nc):
                if viol[j]:
                    ww = 0.0
                    for i in range(n):
                        ww += W[j, i] * W[j, i]
                    if ww > 0.0:
                        f = beta / bad / ww
                        for r in range(n):
                            for q in range(n):
                                A[r, q] -= f * V[j, r] * W[j, q]
            continue
        if fy <= fx:
            for i in range(n):
                x[i] = y[i]
            fx = fy
            for i in range(last - first):
                for k in range(d):
                    path[first + i, k] = cand[first + i, k]
            p_succ = (1.0 - C_P) * p_succ + C_P
            for i in range(n):
                s[i] = (1.0 - c) * s[i] + math.sqrt(c * (2.0 - c)) * Az[i]
            _solve(A, s, w, work)
            ww = 0.0
            for i in range(n):
                ww += w[i] * w[i]
            if ww > 0.0:
                a = math.sqrt(1.0 - c_plus)
                g = a / ww * (math.sqrt(1.0 + c_plus * ww / (1.0 - c_plus)) - 1.0)
                for r in range(n):
                    for q in range(n):
                        A[r, q] = a * A[r, q] + g * s[r] * w[q]
            ancestors[n_success % N_ANCESTOR] = fx
            n_success += 1
        else:
            p_succ = (1.0 - C_P) * p_succ
            if n_success >= N_ANCESTOR and fy > ancestors[n_success % N_ANCESTOR]:
                zz = 0.0
                for i in range(n):
                    zz += z[i] * z[i]
                cm = c_minus
                if 1.0 - cm * zz / (1.0 + cm) < 0.0:
                    cm = 1.0 / (2.0 * zz - 1.0)
                a = math.sqrt(1.0 + cm)
                g = a / zz * (math.sqrt(max(0.0, 1.0 - cm * zz / (1.0 + cm))) - 1.0)
                for r in range(n):
                    for q in range(n):
                        A[r, q] = a * A[r, q] + g * Az[r] * z[q]
        sigma *= math.exp((p_succ - P_TARGET) / (damp * (1.0 - P_TARGET)))
    return evals, fx
