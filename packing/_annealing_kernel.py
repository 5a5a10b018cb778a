"""numba kernels of the annealing translations and of the controlled deletion.

See :mod:`packing.annealing` and :mod:`packing.gaps`. The hard-sphere state
is that of :mod:`packing._mc_kernel` (rows ``S``, Verlet lists ``nbr``, cells;
internal order), and its helpers make the overlap test and the re-listing,
so that "no overlap" means exactly what it means for the Monte Carlo engine.

The histogram controller is injected: ``hmove(x_old, x_new, *hstate)`` and
``hupdate(x, sign, *hstate)`` are numba-jitted functions supplied by the
caller, with ``hstate`` a tuple of arrays they own. Their contract (that of
``analysis._histogram_kernel.move`` / ``update`` on
``WindowCounts.kernel_state``):

* ``hmove`` moves the centre x_old to x_new (both wrapped into the box),
  ``hupdate`` adds (sign = +1) or removes (−1) the centre x;
* both change ``hstate`` in place and return (Δd, top): the change of the
  distance d between the simulated and the reference histograms, and the
  largest window count reached;
* the inverse operation (``hmove(x_new, x_old)``, ``hupdate(x, −sign)``)
  restores ``hstate`` exactly (integer counts).

A trial is therefore applied to the histograms, judged, and reverted if
rejected: two histogram updates for an accepted trial, four for a rejected
one, never a recount.

With two-point control (``use_tp``; :mod:`packing.twopoint_control`) a trial
that passes the overlap test also gets the two-point distance of the moved
configuration (:func:`packing._twopoint_control_kernel.trial`, exact
neighbourhood sums) and is judged on Δd_hist + W·Δd_2pt; an accepted one
applies the pending sums (``accept``). ``dist`` holds [d_hist, d_2pt].
"""

from __future__ import annotations

import numpy as np
from numba import njit

from . import _twopoint_control_kernel as tpk
from ._mc_kernel import (GROW_CELLS, GROW_LISTS, LIST_GRANULE, REF, _draw_pick, _grow_columns, _inside_walls,
                         _list_overlap, _mi, _relist, _slow_search, _wrap)

# counters (int64): trials, accepted, rejected by overlap (or walls), rejected
# by the histogram rule, slow-path trials, re-listings
TRIALS, ACCEPTED, OVERLAP, HISTOGRAM, SLOW, RELISTS = 0, 1, 2, 3, 4, 5
N_COUNTERS = 6
# statuses of _run besides GROW_LISTS (1) and GROW_CELLS (2)
DONE, GROW_HISTOGRAMS, BELOW_EPSILON = 0, 3, 4
# the pending trial: [drawn (0/1), internal sphere index, dx, dy, dz]
PENDING, SPHERE, DX = 0, 1, 2


@njit(cache=True)
def _draw_trial(rng, n, d, trial):
    """Sphere k = ⌊u·N⌋ and a displacement uniform in the ball of radius d.

    Direction g/|g| from three ``rng.standard_normal()``, length d·v^(1/3)
    from v = ``rng.random()`` (so that the displacement is uniform in volume).
    """
    k = _draw_pick(rng, n)
    norm = 0.0
    gx = gy = gz = 0.0
    while norm == 0.0:
        gx = rng.standard_normal()
        gy = rng.standard_normal()
        gz = rng.standard_normal()
        norm = np.sqrt(gx * gx + gy * gy + gz * gz)
    f = d * rng.random() ** (1.0 / 3.0) / norm
    trial[PENDING] = 1.0
    trial[SPHERE] = k
    trial[DX] = gx * f
    trial[DX + 1] = gy * f
    trial[DX + 2] = gz * f



@njit(cache=True, inline="always")
def _accepted(change, strict, tol):
    """The annealing's rule: Δd < −tol with ``strict`` (the paper's), else Δd ≤ tol."""
    return change < -tol if strict else change <= tol

@njit(cache=True)
def _run(S, nbr, cells, ccount, cell_of, box, ncell, skin, margin, hmove, hstate, rng, n_moves, total,
         d0, alpha, strict, tol, epsilon, capacity, trial, counters, dist, record_every, rec_step, rec_dist,
         rec_accepted, rec_count, use_tp, weight, tp, rec_dist2):
    """Up to ``n_moves`` annealing trials; return (trials done, status).

    Status DONE, GROW_LISTS / GROW_CELLS (the pending trial needs room: the
    caller grows the array and calls again, which repeats the same trial),
    GROW_HISTOGRAMS (an accepted trial reached a count above ``capacity``:
    the caller grows the histogram bins, fetches ``hstate`` again and goes on)
    or BELOW_EPSILON (the objective d_hist + W·d_2pt fell to ``epsilon`` or below).
    """
    n = S.shape[0]
    skin2 = 0.25 * skin * skin
    buf = np.empty(27 * cells.shape[1], np.int32)
    work = (np.empty(27, np.int64), np.empty((3, 3), np.int64), np.empty(3, np.int64))
    xo = np.empty(3)
    xn = np.empty(3)
    L0, L1, L2 = box[2, 0], box[2, 1], box[2, 2]
    h0, h1, h2 = box[3, 0], box[3, 1], box[3, 2]
    status = DONE
    done = 0
    while done < n_moves:
        step = counters[TRIALS]
        if trial[PENDING] == 0.0:
            _draw_trial(rng, n, d0 * np.exp(-alpha * step / total), trial)
        i = int(trial[SPHERE])
        ri = S[i, 3]
        tx = _wrap(S[i, 0] + trial[DX], box[0, 0], box[1, 0], L0)
        ty = _wrap(S[i, 1] + trial[DX + 1], box[0, 1], box[1, 1], L1)
        tz = _wrap(S[i, 2] + trial[DX + 2], box[0, 2], box[1, 2], L2)
        ok = _inside_walls(tx, ty, tz, ri, box)
        near = False
        slow = False
        m = 0
        if ok:
            ex = _mi(tx - S[i, REF], L0, h0)
            ey = _mi(ty - S[i, REF + 1], L1, h1)
            ez = _mi(tz - S[i, REF + 2], L2, h2)
            near = ex * ex + ey * ey + ez * ez <= skin2
            if near:
                ok = not _list_overlap(i, tx, ty, tz, ri, S, nbr, L0, L1, L2, h0, h1, h2)
            else:
                slow = True
                m = _slow_search(i, tx, ty, tz, S, cells, ccount, box, ncell, skin, margin, buf, work)
                ok = m >= 0
        accepted = False
        top = 0
        delta = 0.0
        if ok:
            xo[0] = S[i, 0]
            xo[1] = S[i, 1]
            xo[2] = S[i, 2]
            xn[0] = tx
            xn[1] = ty
            xn[2] = tz
            delta, top = hmove(xo, xn, *hstate)
            d2 = dist[1]
            change = delta
            if use_tp:
                # d_2pt ≥ 0 bounds the change from below (the same float operations, rounding is monotone):
                # a trial that fails with d_2pt = 0 fails, and its neighbourhood sums are not needed
                change = delta + weight * (0.0 - dist[1])
                if _accepted(change, strict, tol):
                    d2 = tpk.trial(i, tx, ty, tz, S, box, *tp)
                    change = delta + weight * (d2 - dist[1])
            accepted = _accepted(change, strict, tol)
            if accepted:
                if near:
                    S[i, 0] = tx
                    S[i, 1] = ty
                    S[i, 2] = tz
                else:
                    grow = _relist(i, tx, ty, tz, m, buf, S, nbr, cells, ccount, cell_of, box, ncell)
                    if grow:
                        hmove(xn, xo, *hstate)  # undo; the same trial is made again after growing
                        status = grow
                        break
                    counters[RELISTS] += 1
                if use_tp:
                    tpk.accept(i, tx, ty, tz, S, box, *tp)
                dist[0] += delta
                dist[1] = d2
            else:
                hmove(xn, xo, *hstate)
                counters[HISTOGRAM] += 1
        else:
            counters[OVERLAP] += 1
        if slow:
            counters[SLOW] += 1
        trial[PENDING] = 0.0
        counters[TRIALS] += 1
        done += 1
        if accepted:
            counters[ACCEPTED] += 1
        if counters[TRIALS] % record_every == 0 and rec_count[0] < rec_step.shape[0]:
            r = rec_count[0]
            rec_step[r] = counters[TRIALS]
            rec_dist[r] = dist[0]
            rec_dist2[r] = dist[1]
            rec_accepted[r] = counters[ACCEPTED]
            rec_count[0] = r + 1
        if accepted and top > capacity:
            status = GROW_HISTOGRAMS
            break
        if accepted and dist[0] + weight * dist[1] <= epsilon:
            status = BELOW_EPSILON
            break
    return done, status


@njit(cache=True)
def anneal(S, nbr, cells, ccount, cell_of, box, ncell, skin, margin, hmove, hstate, rng, n_moves, total,
           d0, alpha, strict, tol, epsilon, capacity, trial, counters, dist, record_every, rec_step, rec_dist,
           rec_accepted, rec_count, use_tp, weight, tp, rec_dist2):
    """Make up to ``n_moves`` annealing trials; return (trials done, status, nbr, cells).

    Trial i (i = trials made since the start, 0 ≤ i < ``total``) picks a
    sphere at random and a displacement uniform in the ball of radius
    d(i) = d0·exp(−α·i/total) (see :func:`_draw_trial`). It is accepted iff
    the moved sphere stays inside the walls and overlaps no other sphere
    (the rule of :mod:`packing._mc_kernel`) and the objective does not grow:
    Δd ≤ tol, or with ``strict`` decreases: Δd < −tol (tol absorbs the
    rounding of Δd, e.g. a move within the same windows), with Δd the change
    of the histogram distance, plus W times that of the two-point distance
    when ``use_tp`` (state ``tp``, weight W = ``weight``).

    The Verlet-list and cell arrays are grown here when needed (returned);
    the loop returns to the caller on GROW_HISTOGRAMS and BELOW_EPSILON
    (statuses of :func:`_run`). ``dist[0]`` accumulates Δd of the accepted
    trials and ``dist[1]`` is the two-point distance; every ``record_every``
    trials (trial count, both distances, accepted count) go to the next
    ``rec_*`` row while rows remain.
    """
    done = 0
    status = DONE
    while done < n_moves:
        k, status = _run(S, nbr, cells, ccount, cell_of, box, ncell, skin, margin, hmove, hstate, rng,
                         n_moves - done, total, d0, alpha, strict, tol, epsilon, capacity, trial, counters, dist,
                         record_every, rec_step, rec_dist, rec_accepted, rec_count, use_tp, weight, tp, rec_dist2)
        done += k
        if status == GROW_LISTS:
            nbr = _grow_columns(nbr, nbr.shape[1] + LIST_GRANULE)
        elif status == GROW_CELLS:
            cells = _grow_columns(cells, 2 * cells.shape[1])
        else:
            break
    return done, status, nbr, cells


@njit(cache=True, inline="always")
def _record_deletion(i, d, was_forced, alive, dist, deleted, rec_dist, forced, made):
    """Centre i deleted with distance change d as deletion number ``made``: alive, dist and records; returns made + 1."""
    alive[i] = False
    dist[0] += d
    deleted[made] = i
    rec_dist[made] = dist[0]
    forced[made] = was_forced
    return made + 1


@njit(cache=True)
def delete_controlled(X, alive, target, hupdate, hstate, rng, strict, tol, dist, order, deleted, rec_dist,
                      forced):
    """Delete centres one at a time while the histogram distance decreases, down to ``target`` alive.

    Passes over the alive centres in a random order (Fisher–Yates with
    ``rng.random()``): each candidate is removed from the histograms and
    kept removed iff Δd < −tol (``strict``, the paper's rule) or Δd ≤ tol;
    otherwise it is put back. A pass that deletes nothing deletes the
    candidate of smallest Δd of that pass (the state did not change during
    the pass, so that Δd is exact) and marks it ``forced``; so the count
    reaches ``target`` exactly. ``deleted[k]``, ``rec_dist[k]`` and
    ``forced[k]`` describe the k-th deletion. Returns (deletions, trials).
    """
    n_alive = 0
    for i in range(alive.shape[0]):
        if alive[i]:
            n_alive += 1
    made = 0
    trials = 0
    while n_alive > target:
        m = 0
        for i in range(alive.shape[0]):
            if alive[i]:
                order[m] = i
                m += 1
        for q in range(m - 1, 0, -1):
            r = int(rng.random() * (q + 1))
            if r > q:
                r = q
            order[q], order[r] = order[r], order[q]
        any_deleted = False
        best = -1
        best_delta = np.inf
        for q in range(m):
            i = order[q]
            d, _ = hupdate(X[i], -1, *hstate)
            trials += 1
            if _accepted(d, strict, tol):
                made = _record_deletion(i, d, False, alive, dist, deleted, rec_dist, forced, made)
                n_alive -= 1
                any_deleted = True
                if n_alive == target:
                    break
            else:
                hupdate(X[i], 1, *hstate)
                if d < best_delta:
                    best_delta = d
                    best = i
        if not any_deleted and n_alive > target:
            d, _ = hupdate(X[best], -1, *hstate)
            made = _record_deletion(best, d, True, alive, dist, deleted, rec_dist, forced, made)
            n_alive -= 1
    return made, trials
