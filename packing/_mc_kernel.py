"""Numba kernels of the Monte Carlo translation engine (see :mod:`packing.montecarlo`).

Data layout (all arrays in *internal* order: spheres sorted by cell once at
construction, the caller keeps the permutation to the original order; the two
per-sphere arrays are 64-byte aligned so that one row is one cache line):

``S``       (N, 8) float64  x, y, z, r, then the reference centre rx, ry, rz
                             (position at the last re-listing), then unused
``nbr``     (N, K) int32    Verlet list: nbr[i, 0] = m, nbr[i, 1:m+1] the j with
                             |ref_i − ref_j| < r_i + r_j + skin; K a multiple of 16
``cells``   (M, C) int32    members of each cell, binned by *reference* centre
``ccount``  (M,)   int32    cell occupancies
``cell_of`` (N,)   int32    cell of each reference centre
``box``     (9, 3) float64  rows: wrap_lo, wrap_hi, L, L/2, wall_lo, wall_hi, lo, n/L,
                             container (c_x, c_y, R_c) of :mod:`packing.container`
                             (periodic axis: wrap bounds = box, walls = ∓inf, L/2 finite;
                             closed axis: wrap bounds = ∓inf, walls = box, L/2 = inf;
                             R_c = inf: the box alone)
``ncell``   (3,)   int64    cells per axis, cell side h = L/n ≥ 2·r_max + skin

Invariant: every sphere stays within skin/2 of its reference centre, and the
lists are exact for the reference centres. Then a trial position t of sphere
i with |t − ref_i| ≤ skin/2 can only overlap spheres of its list (triangle
inequality on the torus). Every trial is first tested against the list (an
overlap there rejects it wherever t lies); one that passes but lies farther
from ref_i takes the slow path: a cell search over the 27 (or fewer, never
repeated) neighbouring cells, and if accepted sphere i alone is re-listed
with reference t. There is no global rebuild, so the cost of a trial move
does not grow with N.

The overlap test is the exact rule of the API: reject iff
dx² + dy² + dz² < (r_i + r_j)², with d the minimum image of t − c_j on
periodic axes (t and c_j both wrapped into [lo, hi)), summed in that order, no
fused multiply-add (numba does not contract without fastmath).
"""

from __future__ import annotations

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic

PAPER = 0
METROPOLIS = 1

# columns of S
REF = 4  # reference centre at S[:, 4:7]
# counters array (int64): trial moves, accepted, slow-path trials, re-listings
TRIALS, ACCEPTED, SLOW, RELISTS = 0, 1, 2, 3
# _run status: which array must grow before the interrupted trial is repeated
GROW_LISTS, GROW_CELLS = 1, 2
# look-ahead ring of picks (prefetch distance, in sequences)
AHEAD = 8
# list width granule: 16 int32 = one 64-byte cache line
LIST_GRANULE = 16


def _prefetch_intrinsic(locality):
    """An intrinsic ``f(array, index, line)`` that prefetches cache line ``line`` (0, 1, …) of row
    ``array[index]`` (64-byte lines), llvm.prefetch locality ``locality`` (1: prefetcht2, into L2/L3;
    3: prefetcht0, into L1)."""

    def prefetch(typingctx, array, index, line):
        if not (isinstance(array, types.Array) and isinstance(index, types.Integer)
                and isinstance(line, types.Integer)):
            return None

        def codegen(context, builder, signature, args):
            ary = context.make_array(signature.args[0])(context, builder, args[0])
            row = builder.mul(context.cast(builder, args[1], signature.args[1], types.intp),
                              builder.extract_value(ary.strides, 0))
            extra = builder.mul(context.cast(builder, args[2], signature.args[2], types.intp),
                                ir.Constant(row.type, 64))
            byte_ptr = ir.IntType(8).as_pointer()
            address = builder.gep(builder.bitcast(ary.data, byte_ptr), [builder.add(row, extra)])
            i32 = ir.IntType(32)
            fn = cgutils.get_or_insert_function(
                builder.module, ir.FunctionType(ir.VoidType(), [byte_ptr, i32, i32, i32]), "llvm.prefetch.p0i8")
            # read, the given locality, data cache
            builder.call(fn, [address, ir.Constant(i32, 0), ir.Constant(i32, locality), ir.Constant(i32, 1)])
            return context.get_dummy_value()

        return types.void(array, index, line), codegen

    prefetch.__name__ = prefetch.__qualname__ = f"prefetch_locality_{locality}"
    return intrinsic(prefetch)


# The checkerboard kernel prefetches into L2/L3 (prefetcht2: prefetcht0 measured 0.92-0.95x there at
# N = 1e6), the sequential one into L1 (prefetcht0: 1.04-1.16x prefetcht2 at N = 1e4, 1.05-1.12x at 1e6,
# interleaved A/B on a shared machine); speed only.
_prefetch_line = _prefetch_intrinsic(1)
_prefetch_line_l1 = _prefetch_intrinsic(3)


# numpy's PCG64: state ← state·M + inc (mod 2¹²⁸), output XSL-RR (O'Neill 2014)
_PCG_MULTIPLIER = (2549297995355413924 << 64) + 4865540595714422341


@intrinsic
def _pcg64_next(typingctx, state):
    """Next output of numpy's PCG64 bit generator, advancing ``state`` (uint64 [s_lo, s_hi, inc_lo, inc_hi]).

    s ← s·M + inc mod 2¹²⁸, then the 64-bit output rotr(s_hi ⊕ s_lo, s ≫ 122)
    (XSL-RR; O'Neill, "PCG: a family of simple fast space-efficient
    statistically good algorithms for random number generation", HMC-CS-2014-0905),
    as numpy's ``pcg64_next64``: the same stream as ``np.random.PCG64``.
    """
    if not (isinstance(state, types.Array) and state.dtype == types.uint64):
        return None

    def codegen(context, builder, signature, args):
        ary = context.make_array(signature.args[0])(context, builder, args[0])
        i64, i128 = ir.IntType(64), ir.IntType(128)
        words = [builder.gep(ary.data, [ir.Constant(i64, k)]) for k in range(4)]

        def wide(lo, hi):
            return builder.or_(builder.shl(builder.zext(builder.load(words[hi]), i128), ir.Constant(i128, 64)),
                               builder.zext(builder.load(words[lo]), i128))

        s = builder.add(builder.mul(wide(0, 1), ir.Constant(i128, _PCG_MULTIPLIER)), wide(2, 3))
        lo = builder.trunc(s, i64)
        hi = builder.trunc(builder.lshr(s, ir.Constant(i128, 64)), i64)
        builder.store(lo, words[0])
        builder.store(hi, words[1])
        rot = builder.trunc(builder.lshr(s, ir.Constant(i128, 122)), i64)
        x = builder.xor(hi, lo)
        fshr = cgutils.get_or_insert_function(builder.module, ir.FunctionType(i64, [i64, i64, i64]), "llvm.fshr.i64")
        return builder.call(fshr, [x, x, rot])

    return types.uint64(state), codegen


@njit(cache=True, inline="always")
def _uniform(rng, pcg):
    """``rng.random()``, drawn inline from ``pcg`` (:func:`_pcg64_next`) when that holds rng's PCG64 state.

    u = (z ≫ 11)·2⁻⁵³ from the next 64-bit output z, as numpy's
    ``next_double``: the same bits either way.
    """
    if pcg.shape[0] == 0:
        return rng.random()
    return np.float64(_pcg64_next(pcg) >> np.uint64(11)) * (1.0 / 9007199254740992.0)


@njit(cache=True, inline="always")
def _prefetch(array, index):
    """Prefetch the first cache line of row ``array[index]``."""
    _prefetch_line(array, index, 0)


@njit(cache=True, inline="always")
def _prefetch_l1(array, index):
    """Prefetch the first cache line of row ``array[index]`` into L1."""
    _prefetch_line_l1(array, index, 0)


@njit(cache=True, inline="always")
def _mi(d, length, half):
    """Minimum image of a coordinate difference (half = inf on closed axes)."""
    if d > half:
        return d - length
    if d < -half:
        return d + length
    return d


@njit(cache=True, inline="always")
def _wrap(t, lo, hi, length):
    """lo + (t − lo) mod L when t left [lo, hi) (as packing.wrap_into_box)."""
    if t < lo or t >= hi:
        t = lo + (t - lo) % length
        if t >= hi:
            t = lo
    return t


@njit(cache=True, inline="always")
def _inside_walls(tx, ty, tz, ri, box):
    """True iff a sphere of radius ri centred at t stays within the walls and the container.

    Walls: box[4] + ri ≤ t ≤ box[5] − ri; container (row 8, z-axis cylinder):
    ri ≤ R_c and (t_x − c_x)² + (t_y − c_y)² ≤ (R_c − ri)², always true for R_c = ∞.
    Branch-free (``&``): one basic block, so that numba drops the reference
    counting of ``box`` where it is inlined (an ``and`` chain left an atomic
    incref/decref pair in every trial, 10–15 % of the kernel's time).
    """
    ex = tx - box[8, 0]
    ey = ty - box[8, 1]
    rc = box[8, 2] - ri
    return ((tx >= box[4, 0] + ri) & (tx <= box[5, 0] - ri)
            & (ty >= box[4, 1] + ri) & (ty <= box[5, 1] - ri)
            & (tz >= box[4, 2] + ri) & (tz <= box[5, 2] - ri)
            & (rc >= 0.0) & (ex * ex + ey * ey <= rc * rc))


@njit(cache=True, inline="always")
def _list_overlap(i, tx, ty, tz, ri, S, nbr, L0, L1, L2, h0, h1, h2):
    """True iff sphere i moved to t overlaps a sphere j of its list: |t − c_j|² < (r_i + r_j)² (minimum image)."""
    for q in range(1, nbr[i, 0] + 1):
        j = np.uint32(nbr[i, q])  # list entries are ≥ 0: unsigned, no negative-index wrap per access
        ax = _mi(tx - S[j, 0], L0, h0)
        ay = _mi(ty - S[j, 1], L1, h1)
        az = _mi(tz - S[j, 2], L2, h2)
        contact = ri + S[j, 3]
        if ax * ax + ay * ay + az * az < contact * contact:
            return True
    return False


@njit(cache=True, inline="always")
def _distance2(tx, ty, tz, S, j, col, box):
    """Squared minimum-image distance |t − S[j, col:col+3]|² (the overlap rule's d²)."""
    dx = _mi(tx - S[j, col], box[2, 0], box[3, 0])
    dy = _mi(ty - S[j, col + 1], box[2, 1], box[3, 1])
    dz = _mi(tz - S[j, col + 2], box[2, 2], box[3, 2])
    return dx * dx + dy * dy + dz * dz


@njit(cache=True)
def cell_index(x, y, z, box, ncell):
    """Linear cell index (x fastest) of a point; coordinates clamped to the grid."""
    cx = int((x - box[6, 0]) * box[7, 0])
    cy = int((y - box[6, 1]) * box[7, 1])
    cz = int((z - box[6, 2]) * box[7, 2])
    cx = min(max(cx, 0), ncell[0] - 1)
    cy = min(max(cy, 0), ncell[1] - 1)
    cz = min(max(cz, 0), ncell[2] - 1)
    return cx + ncell[0] * (cy + ncell[1] * cz)


@njit(cache=True)
def _stencil(x, y, z, box, ncell, out, idx, cnt):
    """Write the distinct cells within one cell of the point's cell; return their count.

    ``idx`` (3, 3) and ``cnt`` (3,) int64 are work arrays. Duplicates (a
    periodic axis with fewer than 3 cells) are dropped, so no cell is visited
    twice.
    """
    cnt[:] = 0
    coord = (x, y, z)
    for a in range(3):
        n = ncell[a]
        c = min(max(int((coord[a] - box[6, a]) * box[7, a]), 0), n - 1)
        periodic = box[3, a] != np.inf
        for o in (-1, 0, 1):
            cc = c + o
            if periodic:
                cc %= n
            elif cc < 0 or cc >= n:
                continue
            seen = False
            for q in range(cnt[a]):
                if idx[a, q] == cc:
                    seen = True
            if not seen:
                idx[a, cnt[a]] = cc
                cnt[a] += 1
    m = 0
    for qz in range(cnt[2]):
        for qy in range(cnt[1]):
            for qx in range(cnt[0]):
                out[m] = idx[0, qx] + ncell[0] * (idx[1, qy] + ncell[1] * idx[2, qz])
                m += 1
    return m


@njit(cache=True)
def _grow_columns(a, width):
    b = np.full((a.shape[0], width), -1, a.dtype)
    b[:, : a.shape[1]] = a
    return b


@njit(cache=True)
def _remove(row, first, count, value):
    """Swap-remove ``value`` from row[first:first+count]; return the new count."""
    last = first + count - 1
    for q in range(first, last + 1):
        if row[q] == value:
            row[q] = row[last]
            row[last] = -1
            return count - 1
    return count


@njit(cache=True)
def _slow_search(i, tx, ty, tz, S, cells, ccount, box, ncell, skin, margin, buf, work):
    """Cell search for a trial far from ref_i.

    Returns −1 if t overlaps a sphere j ≠ i, else the number m of spheres
    j ≠ i whose reference centre is within r_i + r_j + skin (+ margin) of t,
    written to buf. ``work`` = (stencil (27,), idx (3, 3), cnt (3,)) int64
    work arrays. The candidate loop is branch-free (every candidate is
    tested, the flags accumulated): its trip counts are short and random.
    """
    return search_around(i, tx, ty, tz, tx, ty, tz, S, cells, ccount, box, ncell, skin, margin, buf, work)


@njit(cache=True, inline="always")
def search_around(i, tx, ty, tz, rx, ry, rz, S, cells, ccount, box, ncell, skin, margin, buf, work):
    """:func:`_slow_search` with the list made around a reference point r other than the tested centre t.

    Needs ``|t − r|`` ≤ skin/2 (then every sphere overlapping t has its
    reference within one cell of r).
    """
    stencil, idx, cnt = work
    ns = _stencil(rx, ry, rz, box, ncell, stencil, idx, cnt)
    L0, L1, L2 = box[2, 0], box[2, 1], box[2, 2]
    h0, h1, h2 = box[3, 0], box[3, 1], box[3, 2]
    ri = S[i, 3]
    extra = skin + margin
    m = 0
    hit = False
    for q in range(ns):
        c = stencil[q]
        for s in range(ccount[c]):
            j = cells[c, s]
            ax = _mi(tx - S[j, 0], L0, h0)
            ay = _mi(ty - S[j, 1], L1, h1)
            az = _mi(tz - S[j, 2], L2, h2)
            ex = _mi(rx - S[j, REF], L0, h0)
            ey = _mi(ry - S[j, REF + 1], L1, h1)
            ez = _mi(rz - S[j, REF + 2], L2, h2)
            contact = ri + S[j, 3]
            cut = contact + extra
            other = j != i
            hit |= other and ax * ax + ay * ay + az * az < contact * contact
            buf[m] = j
            m += other and ex * ex + ey * ey + ez * ez < cut * cut
    return -1 if hit else m


@njit(cache=True)
def _relist(i, tx, ty, tz, m, buf, S, nbr, cells, ccount, cell_of, box, ncell):
    """Move sphere i to t, make t its reference and buf[:m] its list.

    Returns 0 when done, or (changing nothing) GROW_LISTS / GROW_CELLS when
    ``nbr`` / ``cells`` has no room.
    """
    need = m
    for q in range(m):
        need = max(need, nbr[buf[q], 0] + 1)
    if need >= nbr.shape[1]:
        return GROW_LISTS
    c_new = cell_index(tx, ty, tz, box, ncell)
    c_old = cell_of[i]
    if c_new != c_old and ccount[c_new] == cells.shape[1]:
        return GROW_CELLS
    for q in range(1, nbr[i, 0] + 1):
        j = nbr[i, q]
        nbr[j, 0] = _remove(nbr[j], 1, nbr[j, 0], i)
    nbr[i, :] = -1
    for q in range(m):
        j = buf[q]
        nbr[i, q + 1] = j
        nbr[j, 0] += 1
        nbr[j, nbr[j, 0]] = i
    nbr[i, 0] = m
    if c_new != c_old:
        ccount[c_old] = _remove(cells[c_old], 0, ccount[c_old], i)
        cells[c_new, ccount[c_new]] = i
        ccount[c_new] += 1
        cell_of[i] = c_new
    S[i, 0] = S[i, REF] = tx
    S[i, 1] = S[i, REF + 1] = ty
    S[i, 2] = S[i, REF + 2] = tz
    return 0


@njit(cache=True)
def _draw_pick(rng, n):
    """Sphere index k = ⌊u·N⌋, u = rng.random() (bias below N·2⁻⁵³)."""
    return _pick_index(rng.random(), n)


@njit(cache=True, inline="always")
def _pick_index(u, n):
    """k = ⌊u·n⌋, at most n − 1."""
    k = int(u * n)
    return k if k < n else n - 1


@njit(cache=True)
def fill_ring(rng, ring, n):
    """First picks of the look-ahead ring (drawn once, at construction)."""
    for q in range(ring.shape[0]):
        ring[q] = _draw_pick(rng, n)


@njit(cache=True)
def _run(S, nbr, cells, ccount, cell_of, box, ncell, rng, pcg, n_moves,
         move, step, repeats, skin, margin, seq, seq_d, ring, counters):
    """Up to ``n_moves`` trial moves; return (moves done, 0 or GROW_* status).

    The loop stops before a trial whose re-listing needs more room, leaving
    the state as if that trial had not begun: the caller grows the array and
    calls again, which repeats the same trial.
    """
    n = S.shape[0]
    depth = ring.shape[0]
    skin2 = 0.25 * skin * skin
    i = seq[0]
    left = seq[1]
    pos = seq[2]
    dx = seq_d[0]
    dy = seq_d[1]
    dz = seq_d[2]
    trials = counters[TRIALS]
    accepted = counters[ACCEPTED]
    slow = counters[SLOW]
    relists = counters[RELISTS]
    buf = np.empty(27 * cells.shape[1], np.int32)
    work = (np.empty(27, np.int64), np.empty((3, 3), np.int64), np.empty(3, np.int64))
    wlo0, wlo1, wlo2 = box[0, 0], box[0, 1], box[0, 2]
    whi0, whi1, whi2 = box[1, 0], box[1, 1], box[1, 2]
    L0, L1, L2 = box[2, 0], box[2, 1], box[2, 2]
    h0, h1, h2 = box[3, 0], box[3, 1], box[3, 2]
    status = 0
    done = 0
    while done < n_moves:
        if left == 0:
            # sequence start: take the pick drawn `depth` sequences ago, draw
            # its replacement and prefetch its row and list; prefetch the
            # neighbours of the pick half-way along the ring (list now cached)
            i = ring[pos]
            k = _pick_index(_uniform(rng, pcg), n)
            ring[pos] = k
            _prefetch_l1(S, k)
            for line in range(nbr.shape[1] // LIST_GRANULE):
                _prefetch_line_l1(nbr, k, line)
            half = pos + depth // 2  # ring positions wrap by a compare, not an integer division
            mid = ring[half - depth if half >= depth else half]
            for q in range(1, nbr[mid, 0] + 1):
                _prefetch_l1(S, nbr[mid, q])
            pos = pos + 1 if pos + 1 < depth else 0
            if move == PAPER:
                norm = 0.0
                while norm == 0.0:
                    gx = rng.standard_normal()
                    gy = rng.standard_normal()
                    gz = rng.standard_normal()
                    norm = np.sqrt(gx * gx + gy * gy + gz * gz)
                f = step / norm
                dx = gx * f
                dy = gy * f
                dz = gz * f
                left = repeats
            else:
                dx = step * (2.0 * _uniform(rng, pcg) - 1.0)
                dy = step * (2.0 * _uniform(rng, pcg) - 1.0)
                dz = step * (2.0 * _uniform(rng, pcg) - 1.0)
                left = 1
        ri = S[i, 3]
        tx = _wrap(S[i, 0] + dx, wlo0, whi0, L0)
        ty = _wrap(S[i, 1] + dy, wlo1, whi1, L1)
        tz = _wrap(S[i, 2] + dz, wlo2, whi2, L2)
        # the list first: an overlap with a listed sphere rejects the
        # trial wherever t lies, and is the common way to be rejected
        ok = _inside_walls(tx, ty, tz, ri, box) and not _list_overlap(i, tx, ty, tz, ri, S, nbr, L0, L1, L2, h0, h1, h2)
        if ok:
            ex = _mi(tx - S[i, REF], L0, h0)
            ey = _mi(ty - S[i, REF + 1], L1, h1)
            ez = _mi(tz - S[i, REF + 2], L2, h2)
            if ex * ex + ey * ey + ez * ez <= skin2:
                # within the skin the list is complete: accepted
                S[i, 0] = tx
                S[i, 1] = ty
                S[i, 2] = tz
            else:
                # beyond it, only a cell search can accept
                m = _slow_search(i, tx, ty, tz, S, cells, ccount, box, ncell, skin, margin, buf, work)
                if m < 0:
                    ok = False
                else:
                    status = _relist(i, tx, ty, tz, m, buf, S, nbr, cells, ccount, cell_of, box, ncell)
                    if status:
                        break
                    relists += 1
                slow += 1
        trials += 1
        done += 1
        if ok:
            accepted += 1
            left -= 1
        else:
            left = 0
    seq[0] = i
    seq[1] = left
    seq[2] = pos
    seq_d[0] = dx
    seq_d[1] = dy
    seq_d[2] = dz
    counters[TRIALS] = trials
    counters[ACCEPTED] = accepted
    counters[SLOW] = slow
    counters[RELISTS] = relists
    return done, status


@njit(cache=True)
def advance(S, nbr, cells, ccount, cell_of, box, ncell, rng, pcg, n_moves,
            move, step, repeats, skin, margin, seq, seq_d, ring, counters):
    """Perform ``n_moves`` trial moves; return the (possibly enlarged) ``nbr`` and ``cells``.

    A *sequence* is one random pick of an internal sphere index and a
    displacement d, then up to ``repeats`` trials of c ← c + d stopping at the
    first rejection. Picks go through a look-ahead ring of ``len(ring)``
    entries (for prefetching): a sequence uses the pick drawn that many
    sequences earlier and draws its replacement (``_draw_pick``) before its
    displacement. ``move`` PAPER draws d = step·g/|g| with g three
    ``rng.standard_normal()`` (uniform direction) and uses ``repeats``;
    METROPOLIS draws d_a = step·(2·rng.random() − 1) per axis and makes one
    trial. ``seq`` = [sphere, trials left, ring position] and ``seq_d`` = d
    carry a sequence cut by the budget over to the next call, so that any
    split of the budget gives the same trajectory. ``pcg``: rng's PCG64 state
    (``_pcg64_next``), advanced in place instead of rng and handed back to it
    by the caller (the same numbers, drawn without a call per number), or
    empty to draw from rng itself.
    """
    done = 0
    while done < n_moves:
        k, status = _run(S, nbr, cells, ccount, cell_of, box, ncell, rng, pcg, n_moves - done,
                         move, step, repeats, skin, margin, seq, seq_d, ring, counters)
        done += k
        nbr, cells = grow(status, nbr, cells)
    return nbr, cells


@njit(cache=True)
def grow(status, nbr, cells):
    """``(nbr, cells)`` after a run stopped with ``status``: lists one granule wider (GROW_LISTS) or cells twice as deep (GROW_CELLS)."""
    if status == GROW_LISTS:
        nbr = _grow_columns(nbr, nbr.shape[1] + LIST_GRANULE)
    elif status == GROW_CELLS:
        cells = _grow_columns(cells, 2 * cells.shape[1])
    return nbr, cells


@njit(cache=True)
def bin_cells(S, box, ncell):
    """Cells of every reference centre: (cells, ccount, cell_of), capacity max + 2."""
    n = S.shape[0]
    m = ncell[0] * ncell[1] * ncell[2]
    cell_of = np.empty(n, np.int32)
    ccount = np.zeros(m, np.int32)
    for i in range(n):
        c = cell_index(S[i, REF], S[i, REF + 1], S[i, REF + 2], box, ncell)
        cell_of[i] = c
        ccount[c] += 1
    cap = 2
    for c in range(m):
        cap = max(cap, ccount[c] + 2)
    cells = np.full((m, cap), -1, np.int32)
    ccount[:] = 0
    for i in range(n):
        c = cell_of[i]
        cells[c, ccount[c]] = i
        ccount[c] += 1
    return cells, ccount, cell_of


@njit(cache=True)
def _closest(i, S, cells, ccount, box, ncell, work):
    """Sphere j ≠ i of most negative gap |c_i − c_j| − r_i − r_j near i, and that gap."""
    stencil, idx, cnt = work
    ns = _stencil(S[i, 0], S[i, 1], S[i, 2], box, ncell, stencil, idx, cnt)
    best, worst = -1, np.inf
    for q in range(ns):
        c = stencil[q]
        for s in range(ccount[c]):
            j = cells[c, s]
            gap = np.sqrt(_distance2(S[i, 0], S[i, 1], S[i, 2], S, j, 0, box)) - S[i, 3] - S[j, 3]
            if j != i and gap < worst:
                best, worst = j, gap
    return best, worst


@njit(cache=True)
def build_lists(S, nbr, cells, ccount, box, ncell, skin, margin):
    """Fill the Verlet lists of all spheres (reference centres already in S).

    ``nbr`` must be wide enough (see :func:`list_lengths`). Returns
    (i, j, gap): when two spheres overlap, (i, j, gap) names the first
    overlapping pair found (internal indices, gap = distance − r_i − r_j < 0)
    and the lists are incomplete; otherwise i = j = −1.
    """
    buf = np.empty(27 * cells.shape[1], np.int32)
    work = (np.empty(27, np.int64), np.empty((3, 3), np.int64), np.empty(3, np.int64))
    for i in range(S.shape[0]):
        m = _slow_search(i, S[i, 0], S[i, 1], S[i, 2], S, cells, ccount, box, ncell, skin, margin, buf, work)
        if m < 0:
            j, gap = _closest(i, S, cells, ccount, box, ncell, work)
            return i, j, gap
        if m < nbr.shape[1]:
            nbr[i, 0] = m
            nbr[i, 1:m + 1] = buf[:m]
        else:
            nbr[i, 0] = -m  # too narrow: the caller widens and builds again
    return -1, -1, 0.0
