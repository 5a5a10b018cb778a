"""Checkerboard Metropolis sweeps on every core: the domain-decomposed schedule of :mod:`packing.montecarlo`.

One sweep ``s`` (the state arrays are those of :mod:`packing._mc_kernel`):

1. **Domains.** The box is cut into a grid of domains, D_a wide along axis a
   (:func:`domain_grid`), its origin shifted by −u_a·D_a with u_a uniform in
   [0, 1) drawn for the sweep. A periodic axis has an even number of domains
   (or one); a closed axis n_a ≥ 1 domains of L_a/n_a plus one, the first and
   last cut by the walls. Every sphere belongs to the domain of its centre for
   the whole sweep.
2. **Eight phases.** A domain g = (g_x, g_y, g_z) has the colour
   (g_x mod 2) + 2·(g_y mod 2) + 4·(g_z mod 2). In phase c = 0, …, 7 every
   domain of colour c with n_g spheres makes n_g Metropolis trial moves, the
   domains of the phase in parallel (numba ``prange``): a sphere i picked
   uniformly among the domain's, a displacement d uniform in [−step, step]³,
   t = c_i + d wrapped; rejected if t lies in another domain, else accepted
   iff the usual rule of :mod:`packing._mc_kernel` holds (walls and
   container, no overlap; the Verlet list and re-listing of that module).
   A sweep is N trial moves.

**Balance.** A trial of sphere i confined to its domain is a symmetric
proposal (t leaves the domain iff c_i does from t, the domain test being one
function of the position) accepted by the hard-sphere rule: it satisfies
detailed balance for the uniform measure on overlap-free configurations with
the domain occupation fixed. A phase composes such moves in an order that
depends on the random numbers only (the pick is uniform whatever the listing
order of the domain), so it leaves the measure invariant; a sweep composes
phases (global balance). The random shift of the grid moves the domain
boundaries, which makes the chain ergodic (a sphere near a boundary in one
sweep is inside a domain in the next).

**Independence of the domains.** Same-colour domains differ by at least 2
along some axis, so a whole domain (≥ D_min) lies between them. With
D_min = max(4·r_max + 3·skin, 2·h + skin/2) (h the largest cell side of the
Verlet cells, ≥ 2·r_max + skin; plus the list margin), every sphere, list
row, cell and count that the moves of one domain read or write is out of
reach of those of another domain of the same colour: spheres stay within
skin/2 of their reference, lists reach r_i + r_j + skin of the reference,
and a cell search reads the cells within one cell of the trial's. The
domains of a phase are thus independent, and the result of a sweep is the
same for any number of threads and any order in which they run the domains.

**Random numbers** come from a counter-based generator, not from a stream
per thread: SplitMix64 (Steele, Lea & Flood, "Fast splittable pseudorandom
number generators", OOPSLA 2014, doi:10.1145/2660193.2660195), its k-th
output z_k = mix(key + (k + 1)·γ), γ = 0x9E3779B97F4A7C15, keyed by
(seed, sweep, stream): stream 0 draws the grid shift, stream g + 1 the moves
of domain g (trial q uses outputs 4q … 4q + 3: pick, d_x, d_y, d_z). A uniform
is u = ⌊z/2¹¹⌋·2⁻⁵³ ∈ [0, 1). A seed thus gives the same bits on any machine
and thread count.

A domain task that needs wider Verlet lists or deeper cells stops before the
trial, leaving the state as if it had not begun; once the phase's other
domains are done the arrays are grown and the task resumes at that trial
(same random numbers), so growth never changes the trajectory either.

Reference for the checkerboard decomposition of hard-sphere Monte Carlo:
Anderson, Jankowski, Grubb, Engel & Glotzer, J. Comput. Phys. 254, 27
(2013), doi:10.1016/j.jcp.2013.07.023.
"""

from __future__ import annotations

import numba
import numpy as np
from numba import njit, prange

from ._mc_kernel import (ACCEPTED, AHEAD, GROW_CELLS, GROW_LISTS, LIST_GRANULE, REF, RELISTS, SLOW, TRIALS,
                         _inside_walls, _list_overlap, _mi, _prefetch, _prefetch_line, _relist, _slow_search, _wrap,
                         grow)

# spheres from which they are sorted by domain in parallel
_PARALLEL_SORT = 1 << 16
# int64 entries in a cache line: the padding that keeps rows written by different threads off a shared line
_LINE = 8
# columns of the per-domain tallies: the counters of packing._mc_kernel (TRIALS … RELISTS), then
# the trials rejected because t left the sphere's domain
OUTSIDE = 4
N_COUNTERS = 5
# rows of the domain geometry array ``geo`` (3 columns, one per axis)
ORIGIN, WIDTH, COUNT, PERIODIC, INVERSE = 0, 1, 2, 3, 4

_GAMMA = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)
_UNIT = 2.0 ** -53


@njit(cache=True, inline="always")
def _mix(z):
    """SplitMix64 finaliser of a uint64 (a bijection with good avalanche)."""
    z = (z ^ (z >> np.uint64(30))) * _MIX1
    z = (z ^ (z >> np.uint64(27))) * _MIX2
    return z ^ (z >> np.uint64(31))


@njit(cache=True)
def stream_key(seed, sweep, stream):
    """Key of the random stream ``stream`` of sweep ``sweep`` under ``seed`` (non-negative integers)."""
    z = _mix(np.uint64(seed) * _GAMMA + _GAMMA)
    z = _mix(z ^ (np.uint64(sweep) * _GAMMA))
    return _mix(z ^ (np.uint64(stream) * _GAMMA + np.uint64(1)))


@njit(cache=True, inline="always")
def uniform(key, k):
    """k-th uniform of a stream, ⌊mix(key + (k + 1)·γ)/2¹¹⌋·2⁻⁵³ ∈ [0, 1)."""
    return np.float64(_mix(key + np.uint64(k + 1) * _GAMMA) >> np.uint64(11)) * _UNIT


def domain_grid(lo, hi, periodic, min_width, target_width=0.0):
    """Domains per axis: the geometry rows (origin, width D, count, periodic, 1/D) before the shift.

    An axis of length L fits f = ⌊L/min_width⌋ domains; with a
    ``target_width`` D_t > 0 it gets n = min(f, max(4, ⌊L/D_t⌋)) of them (the
    fewest near D_t wide, still four per axis where they fit), otherwise
    n = f. A periodic axis takes the largest even count ≤ n (or one domain
    when n < 2) of L/count; a closed axis max(1, n) domains of L/n, plus one
    for the shift (the first and the last cut by the walls).
    """
    geo = np.zeros((5, 3))
    for a in range(3):
        length = float(hi[a] - lo[a])
        fit = int(np.floor(length / min_width))
        if target_width > 0.0:
            fit = min(fit, max(4, int(np.floor(length / target_width))))
        if periodic[a]:
            count = fit - fit % 2 if fit >= 2 else 1
            geo[:, a] = (lo[a], length / count, count, 1.0, count / length)
        else:
            count = max(1, fit)
            geo[:, a] = (lo[a], length / count, count + 1, 0.0, count / length)
    return geo


@njit(cache=True, inline="always")
def _axis_domain(x, a, geo, box):
    """Domain index along axis a of the coordinate x (wrapped), on the shifted grid."""
    u = x - geo[ORIGIN, a]
    length = box[2, a]
    u = u - length if (geo[PERIODIC, a] != 0.0) & (u >= length) else u  # a select: no branch
    return min(max(int(u * geo[INVERSE, a]), 0), int(geo[COUNT, a]) - 1)


@njit(cache=True, inline="always")
def _domain(x, y, z, geo, box):
    """Linear domain index (x fastest) of a wrapped point."""
    nx = int(geo[COUNT, 0])
    ny = int(geo[COUNT, 1])
    return _axis_domain(x, 0, geo, box) + nx * (_axis_domain(y, 1, geo, box) + ny * _axis_domain(z, 2, geo, box))


@njit(cache=True)
def _colour(g, geo):
    """Colour (g_x mod 2) + 2·(g_y mod 2) + 4·(g_z mod 2) of the linear domain index g."""
    nx = int(geo[COUNT, 0])
    ny = int(geo[COUNT, 1])
    return (g % nx) % 2 + 2 * ((g // nx) % ny % 2) + 4 * ((g // (nx * ny)) % 2)


@njit(cache=True, inline="always")
def _pick(key, q, first, count, members):
    """Sphere of trial q of a domain: members[first + ⌊u·n⌋], u the stream's output 4q, n = count."""
    return members[first + min(int(uniform(key, 4 * q) * count), count - 1)]


@njit(cache=True)
def _domain_moves(g, first, count, q0, key, members, S, nbr, cells, ccount, cell_of, box, geo,
                  ncell, step, skin, margin, buf, work, ring, tally):
    """Trials q0, …, count − 1 of domain g; return (next trial, 0) when done, or (the trial, GROW_*).

    ``ring`` (AHEAD,) int64 work array: the picks of trials q, …, q + AHEAD − 1
    (trial q' at q' mod AHEAD), each drawn once.
    """
    skin2 = 0.25 * skin * skin
    wlo0, wlo1, wlo2 = box[0, 0], box[0, 1], box[0, 2]
    whi0, whi1, whi2 = box[1, 0], box[1, 1], box[1, 2]
    L0, L1, L2 = box[2, 0], box[2, 1], box[2, 2]
    h0, h1, h2 = box[3, 0], box[3, 1], box[3, 2]
    trials = accepted = slow = relists = outside = 0
    stop, status = count, 0
    lines = nbr.shape[1] // LIST_GRANULE
    for q in range(q0, q0 + AHEAD):
        ring[q % AHEAD] = _pick(key, q, first, count, members)
    for q in range(q0, count):
        # prefetch as packing._mc_kernel: the row and list of the pick AHEAD trials on, the
        # neighbours of the pick half-way there (its list now cached)
        i = ring[q % AHEAD]
        k = _pick(key, q + AHEAD, first, count, members)
        ring[q % AHEAD] = k
        _prefetch(S, k)
        for line in range(lines):
            _prefetch_line(nbr, k, line)
        k = ring[(q + AHEAD // 2) % AHEAD]
        for r in range(1, nbr[k, 0] + 1):
            _prefetch(S, nbr[k, r])
        tx = _wrap(S[i, 0] + step * (2.0 * uniform(key, 4 * q + 1) - 1.0), wlo0, whi0, L0)
        ty = _wrap(S[i, 1] + step * (2.0 * uniform(key, 4 * q + 2) - 1.0), wlo1, whi1, L1)
        tz = _wrap(S[i, 2] + step * (2.0 * uniform(key, 4 * q + 3) - 1.0), wlo2, whi2, L2)
        # the test of packing._mc_kernel._run, written out again: as one shared numba function
        # the sequential kernel measured 1.7x slower
        ri = S[i, 3]
        inside = _domain(tx, ty, tz, geo, box) == g
        ok = (inside and _inside_walls(tx, ty, tz, ri, box)
              and not _list_overlap(i, tx, ty, tz, ri, S, nbr, L0, L1, L2, h0, h1, h2))
        if ok:
            ex = _mi(tx - S[i, REF], L0, h0)
            ey = _mi(ty - S[i, REF + 1], L1, h1)
            ez = _mi(tz - S[i, REF + 2], L2, h2)
            if ex * ex + ey * ey + ez * ez <= skin2:
                S[i, 0] = tx
                S[i, 1] = ty
                S[i, 2] = tz
            else:
                m = _slow_search(i, tx, ty, tz, S, cells, ccount, box, ncell, skin, margin, buf, work)
                if m < 0:
                    ok = False
                else:
                    status = _relist(i, tx, ty, tz, m, buf, S, nbr, cells, ccount, cell_of, box, ncell)
                    if status:
                        stop = q
                        break
                    relists += 1
                slow += 1
        trials += 1
        accepted += ok
        outside += not inside
    tally[TRIALS] += trials
    tally[ACCEPTED] += accepted
    tally[SLOW] += slow
    tally[RELISTS] += relists
    tally[OUTSIDE] += outside
    return stop, status


@njit(cache=True, inline="always")
def _task(g, t, seed, sweep, start, members, resume, status, S, nbr, cells, ccount, cell_of,
          box, geo, ncell, step, skin, margin, bufs, stencils, idxs, cnts, rings, tallies):
    """Domain g from its trial resume[g] on the work arrays of thread t; status[g] = 0 or GROW_*."""
    work = (stencils[t], idxs[t], cnts[t])
    key = stream_key(seed, sweep, g + 1)
    resume[g], status[g] = _domain_moves(
        g, start[g], start[g + 1] - start[g], resume[g], key, members, S, nbr, cells, ccount, cell_of,
        box, geo, ncell, step, skin, margin, bufs[t], work, rings[t], tallies[g])


@njit(cache=True, parallel=True)
def _phase(todo, ntodo, seed, sweep, start, members, resume, status, S, nbr, cells, ccount, cell_of,
           box, geo, ncell, step, skin, margin, bufs, stencils, idxs, cnts, rings, tallies):
    """The domains todo[:ntodo] in parallel (:func:`_task`)."""
    for p in prange(ntodo):
        _task(todo[p], numba.get_thread_id(), seed, sweep, start, members, resume, status, S, nbr, cells,
              ccount, cell_of, box, geo, ncell, step, skin, margin, bufs, stencils, idxs, cnts, rings, tallies)


@njit(cache=True, inline="always")
def _block(b, blocks, n):
    """Spheres lo, …, hi − 1 of block b of ``blocks`` equal blocks of n."""
    return b * n // blocks, (b + 1) * n // blocks


@njit(cache=True, inline="always")
def _count_block(b, blocks, S, geo, box, dom, counts):
    """dom[i] = domain of sphere i for the spheres of block b; counts[b, g] = how many of them lie in g."""
    lo, hi = _block(b, blocks, S.shape[0])
    counts[b, :] = 0
    for i in range(lo, hi):
        g = _domain(S[i, 0], S[i, 1], S[i, 2], geo, box)
        dom[i] = g
        counts[b, g] += 1


@njit(cache=True, inline="always")
def _scatter_block(b, blocks, dom, slots, members):
    """members[slots[b, g]++] = i for the spheres i of block b, in order (slots: the block's first slot per domain)."""
    lo, hi = _block(b, blocks, dom.shape[0])
    for i in range(lo, hi):
        g = dom[i]
        members[slots[b, g]] = i
        slots[b, g] += 1


@njit(cache=True, parallel=True)
def _count_parallel(S, geo, box, dom, counts):
    for b in prange(counts.shape[0]):
        _count_block(b, counts.shape[0], S, geo, box, dom, counts)


@njit(cache=True, parallel=True)
def _scatter_parallel(dom, slots, members):
    for b in prange(slots.shape[0]):
        _scatter_block(b, slots.shape[0], dom, slots, members)


@njit(cache=True)
def sort_by_domain(S, geo, box, dom, counts, start, members, parallel):
    """The spheres grouped by domain: members[start[g]:start[g + 1]] lists those of domain g, in increasing index.

    A stable counting sort in ``counts.shape[0]`` blocks of consecutive
    spheres: each block counts its spheres per domain (``dom``, ``counts``
    work arrays), the prefix sums over (domain, block) give every block its
    first slot per domain, and each block writes its spheres from there. The
    result is that of one serial pass for any number of blocks; the blocks
    run in parallel when ``parallel`` is true.
    """
    blocks, m = counts.shape
    if parallel:
        _count_parallel(S, geo, box, dom, counts)
    else:
        for b in range(blocks):
            _count_block(b, blocks, S, geo, box, dom, counts)
    total = 0
    for g in range(m):
        start[g] = total
        for b in range(blocks):
            c = counts[b, g]
            counts[b, g] = total  # now the block's first slot in domain g
            total += c
    start[m] = total
    if parallel:
        _scatter_parallel(dom, counts, members)
    else:
        for b in range(blocks):
            _scatter_block(b, blocks, dom, counts, members)


@njit(cache=True)
def sweeps(S, nbr, cells, ccount, cell_of, box, ncell, grid, seed, first_sweep, n_sweeps,
           step, skin, margin, counters, outside, threads, pool):
    """Sweeps first_sweep, …, first_sweep + n_sweeps − 1 of the checkerboard schedule (module docstring).

    ``grid`` is :func:`domain_grid` (unshifted), ``threads`` the numba
    threads set to run (one: no parallel region), ``pool`` the number of
    numba threads there are (work arrays per thread), ``counters`` the
    four counters of :mod:`packing._mc_kernel` and ``outside[0]`` the trials
    that left their domain (int64, added to). Returns the (possibly enlarged)
    ``nbr`` and ``cells``.
    """
    n = S.shape[0]
    geo = grid.copy()
    m = int(geo[COUNT, 0]) * int(geo[COUNT, 1]) * int(geo[COUNT, 2])
    colour = np.empty(m, np.int64)
    for g in range(m):
        colour[g] = _colour(g, geo)
    dom = np.empty(n, np.int32)
    blocks = threads if threads > 1 and n >= _PARALLEL_SORT else 1
    counts = np.empty((blocks, m), np.int64)
    start = np.zeros(m + 1, np.int64)
    members = np.empty(n, np.int32)
    resume = np.zeros(m, np.int64)
    status = np.zeros(m, np.int64)
    todo = np.empty(m, np.int64)
    tallies = np.zeros((m, N_COUNTERS), np.int64)
    stencils = np.empty((pool, 27), np.int64)
    idxs = np.empty((pool, 3, 3), np.int64)
    cnts = np.empty((pool, 3), np.int64)
    rings = np.empty((pool, AHEAD + _LINE), np.int64)  # a spare cache line between two threads' rows
    for sweep in range(first_sweep, first_sweep + n_sweeps):
        key = stream_key(seed, sweep, 0)
        for a in range(3):
            geo[ORIGIN, a] = grid[ORIGIN, a] - uniform(key, a) * grid[WIDTH, a]
        sort_by_domain(S, geo, box, dom, counts, start, members, blocks > 1)
        for c in range(8):
            ntodo = 0
            for g in range(m):
                if colour[g] == c and start[g + 1] > start[g]:
                    resume[g] = 0
                    todo[ntodo] = g
                    ntodo += 1
            while ntodo > 0:
                bufs = np.empty((pool, 27 * cells.shape[1]), np.int32)
                if threads > 1 and ntodo > 1:
                    _phase(todo, ntodo, seed, sweep, start, members, resume, status, S, nbr, cells, ccount,
                           cell_of, box, geo, ncell, step, skin, margin, bufs, stencils, idxs, cnts, rings, tallies)
                else:  # the same tasks without waking the thread pool
                    for p in range(ntodo):
                        _task(todo[p], 0, seed, sweep, start, members, resume, status, S, nbr, cells, ccount,
                              cell_of, box, geo, ncell, step, skin, margin, bufs, stencils, idxs, cnts, rings, tallies)
                stopped = 0
                lists = False
                deeper = False
                for p in range(ntodo):
                    g = todo[p]
                    if status[g]:
                        lists |= status[g] == GROW_LISTS
                        deeper |= status[g] == GROW_CELLS
                        todo[stopped] = g
                        stopped += 1
                if lists:
                    nbr, cells = grow(GROW_LISTS, nbr, cells)
                if deeper:
                    nbr, cells = grow(GROW_CELLS, nbr, cells)
                ntodo = stopped
    for g in range(m):
        for k in range(OUTSIDE):
            counters[k] += tallies[g, k]
        outside[0] += tallies[g, OUTSIDE]
    return nbr, cells
