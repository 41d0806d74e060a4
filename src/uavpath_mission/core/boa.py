"""Butterfly optimisation with the intelligent throwing agent, over the shared cost.

Arora & Singh, "Butterfly optimization algorithm", Soft Computing 23 (2019) 715-734, as used by
Mazaheri, Goli & Nourollah, Sci. Rep. 14 (2024) (Eqs. 22-25, Fig. 4). ``docs/algorithms/boa.md``
explains every choice; the symbols map to the code as follows:

=====================  =======================  ==============================================
paper                  code                     meaning
=====================  =======================  ==============================================
x_i^t                  ``us[i]``, ``active[i]`` butterfly i: K normalised points, which are in use
g*                     ``us[g]``                best butterfly of the population (step weights)
fragrance f_i (22)     ``fragrance``            c * I_i^a
c (sensory modality)   ``c``                    c <- c + 0.025 / (c T)  (reference code)
a (power exponent)     ``cfg.a``
I_i (stimulus)         ``fit[i] / cost_scale``  fitness relative to the straight-line length
p (switch)             ``cfg.p``                probability of the global move (24) vs local (25)
r                      ``r1 * r2``              the reference code's product of two uniforms
Step (penalty)         ``penalty_scale(...)``   collision/OP weights ramp from s0 to 1
throw regions 1-8      ``region``               2-D: 45-degree sectors; 3-D: the octants
throw length n         ``throw``                shrinks linearly over the run
=====================  =======================  ==============================================
"""

import math
from typing import NamedTuple

import numpy as np

from ._jit import kernel
from .arrays import N_TERMS
from .cost import _is_ground_leg, batch_terms, path_terms_into, segment_collision
from .encoding import decode_masked_into, encode_point


class BoaSettings(NamedTuple):
    p: float  # switch probability
    a: float  # power exponent
    stall_iters: float  # iterations without improvement that trigger a throw
    ratio_max: float  # length / straight distance above which a throw comes twice as early
    throw0: float  # initial throw length, normalised units
    s0: float  # penalty scale at the first iteration (1 = constant weights)
    agent: float  # 1.0: the throwing agent is on; 0.0: canonical BOA (for the ablation)


@kernel
def penalty_scale(it, total_iters, s0):
    """The paper's step-dependent penalty: light early, the full weights for the last 20 %."""
    ramp = min(1.0, it / max(0.8 * total_iters, 1.0))
    return s0 + (1.0 - s0) * ramp


@kernel
def weighted(terms, w1, w2):
    """Eq. 21 with the given weights (the step-scaled ones during the run)."""
    return terms[0] + w1 * (terms[1] + terms[2] + terms[3]) + w2 * terms[4]


@kernel
def _decode_all(us, active, line, half_m, lo, hi, head, tail, paths):
    for i in range(us.shape[0]):
        decode_masked_into(us[i], active[i], line, half_m, lo, hi, head, tail, paths[i])


@kernel
def _worst_segment(path, world):
    """Index of the segment with the most collision (solids and ground), or -1 when clean."""
    worst = -1
    worst_len = 0.0
    for j in range(path.shape[0] - 1):
        inside, count, ground = segment_collision(path[j], path[j + 1], world, not _is_ground_leg(path, j))
        bad = inside + count + ground
        if bad > worst_len:
            worst_len = bad
            worst = j
    return worst


@kernel
def _throw_direction(region, d, rng, out):
    """A unit direction (in normalised space) inside throw region ``region`` (0-7)."""
    if d == 2:
        theta = (region + rng.random()) * (math.pi / 4.0)
        out[0] = math.cos(theta)
        out[1] = math.sin(theta)
        return
    norm = 0.0
    for a in range(3):
        sign = 1.0 if (region >> a) & 1 else -1.0
        out[a] = sign * (abs(rng.standard_normal()) + 1e-3)
        norm += out[a] * out[a]
    norm = math.sqrt(norm)
    for a in range(3):
        out[a] /= norm


@kernel
def boa_iterate(us, active, terms, stall, elite_u, elite_active, elite, c, history, counts, it0, n_iters,
                total_iters, cfg, cost_scale, straight_m, line, half_m, lo, hi, head, tail, world, params, rng):
    """Run ``n_iters`` BOA iterations in place from iteration ``it0``; returns (elite, c).

    ``us`` (P, K*d) normalised points, ``active`` (P, K) uint8, ``terms`` (P, N_TERMS) the cost
    terms of each butterfly, ``stall`` (P,) iterations since it last improved. The elite
    (best path under the true weights) is ``elite_u``, ``elite_active``, ``elite``;
    ``history[it]`` receives it. ``counts`` (2,) accumulates [evaluations, throws].
    """
    n_pop, n_var = us.shape
    k = line.shape[0]
    d = n_var // k
    n_pts = head.shape[0] + k + tail.shape[0]
    trial_u = np.empty_like(us)
    trial_terms = np.empty((n_pop, N_TERMS))
    paths = np.empty((n_pop, n_pts, 3))
    cand_u = np.empty((8, n_var))
    cand_active = np.empty((8, k), dtype=np.uint8)
    cand_paths = np.empty((8, n_pts, 3))
    cand_terms = np.empty((8, N_TERMS))
    one_path = np.empty((1, n_pts, 3))
    one_terms = np.empty((1, N_TERMS))
    direction = np.empty(3)
    fit = np.empty(n_pop)
    for it in range(it0, it0 + n_iters):
        s = penalty_scale(it, total_iters, cfg.s0)
        w1 = params.w1 * s
        w2 = params.w2 * s
        g = 0
        for i in range(n_pop):
            fit[i] = weighted(terms[i], w1, w2)
            if fit[i] < fit[g]:
                g = i
        # Eqs. 22-25: every butterfly moves by its fragrance, globally or locally.
        for i in range(n_pop):
            fragrance = c * (fit[i] / cost_scale) ** cfg.a
            if rng.random() < cfg.p:
                for v in range(n_var):
                    r = rng.random() * rng.random()
                    trial_u[i, v] = us[i, v] + (r * us[g, v] - us[i, v]) * fragrance
            else:
                j = int(rng.random() * n_pop)
                m = int(rng.random() * n_pop)
                for v in range(n_var):
                    r = rng.random() * rng.random()
                    trial_u[i, v] = us[i, v] + (r * us[j, v] - us[m, v]) * fragrance
            for v in range(n_var):
                trial_u[i, v] = min(max(trial_u[i, v], -1.0), 1.0)
        _decode_all(trial_u, active, line, half_m, lo, hi, head, tail, paths)
        batch_terms(paths, world, params, trial_terms)
        counts[0] += n_pop
        for i in range(n_pop):
            if weighted(trial_terms[i], w1, w2) <= fit[i]:
                if weighted(trial_terms[i], w1, w2) < fit[i]:
                    stall[i] = 0
                else:
                    stall[i] += 1
                us[i] = trial_u[i]
                terms[i] = trial_terms[i]
            else:
                stall[i] += 1
            true_cost = weighted(terms[i], params.w1, params.w2)
            if true_cost < elite:
                elite = true_cost
                elite_u[:] = us[i]
                elite_active[:] = active[i]
        if cfg.agent > 0.0:
            progress = (it + 1.0) / total_iters
            throw = cfg.throw0 * 0.02**progress  # from coarse jumps to fine local moves
            for i in range(n_pop):
                early = terms[i, 0] > cfg.ratio_max * straight_m
                limit = cfg.stall_iters * (0.5 if early else 1.0)
                if stall[i] < limit:
                    continue
                # (a) the point to throw: an end of the worst colliding segment, else any slot.
                decode_masked_into(us[i], active[i], line, half_m, lo, hi, head, tail, one_path[0])
                seg = _worst_segment(one_path[0], world)
                if seg >= 0:
                    # Path point q is slot q - len(head): take either end of the segment.
                    slot = seg - head.shape[0] + (1 if rng.random() < 0.5 else 0)
                    if slot < 0:
                        slot = 0
                    if slot >= k:
                        slot = k - 1
                else:
                    slot = int(rng.random() * k)
                # (b)-(e) one throw into each of the 8 regions; the butterfly lands on the best.
                for r8 in range(8):
                    cand_u[r8] = us[i]
                    cand_active[r8] = active[i]
                    if not cand_active[r8, slot]:
                        # Inserting a point: start it where the deleted slot lies on the path.
                        encode_point(one_path[0, head.shape[0] + slot], line[slot], half_m, d, cand_u[r8], slot)
                        cand_active[r8, slot] = 1
                    _throw_direction(r8, d, rng, direction)
                    length = throw * (0.5 + 0.5 * rng.random())
                    for a in range(d):
                        v = slot * d + a
                        cand_u[r8, v] = min(max(cand_u[r8, v] + length * direction[a], -1.0), 1.0)
                    decode_masked_into(cand_u[r8], cand_active[r8], line, half_m, lo, hi, head, tail, cand_paths[r8])
                # Serial on purpose: a parallel launch per throw costs more than 8 evaluations.
                for r8 in range(8):
                    path_terms_into(cand_paths[r8], world, params.op_range_m, cand_terms[r8])
                counts[0] += 8
                counts[1] += 1
                best_r = 0
                for r8 in range(1, 8):
                    if weighted(cand_terms[r8], w1, w2) < weighted(cand_terms[best_r], w1, w2):
                        best_r = r8
                stall[i] = 0
                if i == g and weighted(cand_terms[best_r], w1, w2) >= fit[i]:
                    continue  # the guide is only refined by a throw, never thrown away
                us[i] = cand_u[best_r]
                active[i] = cand_active[best_r]
                terms[i] = cand_terms[best_r]
                # Delete a bad point: drop one random active point when the path is no worse.
                victim = int(rng.random() * k)
                n_active = 0
                for q in range(k):
                    n_active += active[i, q]
                if active[i, victim] and n_active > 1:
                    active[i, victim] = 0
                    decode_masked_into(us[i], active[i], line, half_m, lo, hi, head, tail, one_path[0])
                    path_terms_into(one_path[0], world, params.op_range_m, one_terms[0])
                    counts[0] += 1
                    if weighted(one_terms[0], w1, w2) <= weighted(terms[i], w1, w2):
                        terms[i] = one_terms[0]
                    else:
                        active[i, victim] = 1
                true_cost = weighted(terms[i], params.w1, params.w2)
                if true_cost < elite:
                    elite = true_cost
                    elite_u[:] = us[i]
                    elite_active[:] = active[i]
        c = c + 0.025 / (c * total_iters)
        history[it] = elite
    return elite, c
