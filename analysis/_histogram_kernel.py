"""numba kernels of the local-number histograms (see :mod:`analysis.histograms`).

State layout (S window specs = shape × orientation; arrays owned by
:class:`analysis.histograms.WindowCounts`, passed as the tuple
``WindowCounts.kernel_state`` in the order of :data:`STATE`):

``geom``    (S, 6, 3) float64  rows: lo (grid corner), s (step), a (edge lengths,
                               local frame for rotated windows), L (period; 0 on
                               closed axes), bmin, bmax (axis-aligned bounding box
                               of the window relative to its lower corner)
``ints``    (S, 3, 3) int64    rows: n (windows per axis), first (index of the first
                               origin: o_i = lo + (first + i)·s), periodic flag
``rot``     (S, 3, 3) float64  rotation M of the window (identity when aligned):
                               window = {o + M·u : 0 ≤ u < a}
``kind``    (S,)      int64    ALIGNED or ROTATED
``offset``  (S + 1,)  int64    start of each spec's windows in ``counts``
                               (window (i, j, k) at offset + (i·n_y + j)·n_z + k)
``counts``  (W_tot,)  int64    centres (images included) in each window
``active``  (W_tot,)  bool     the window belongs to the histogram (False: outside
                               a mask; counted, never binned)
``hist``    (S, K)    int64    h_c = number of windows with count c
``cum``     (S, K)    int64    C_c = Σ_{c' ≤ c} h_c' (cumulative, for the EMD)
``ref_f``   (S, K)    float64  reference frequencies r_c (0 when no reference)
``ref_F``   (S, K)    float64  reference cumulative frequencies R_c
``nwin``    (S,)      float64  W = windows per spec (normalises h_c)
``weight``  (S,)      float64  weight of each spec in the distance
``metric``  (1,)      int64    NONE, L1, L2, CHI2 or EMD
``buf``     (4, B)    int64    scratch: window indices along each axis (rows
                               0–2) and windows holding a centre (row 3)

Membership rule (the reference convention, used identically by the brute
force of the tests): on each axis, a coordinate y lies in the window of index
i when ``o <= y < o + a`` with ``o = lo + (first + i)*s`` evaluated in float64
in that order. On a periodic axis the images y = x + j·L (j = 0, 1, …; j·L in
float64) are tested and each image inside counts once; on a closed axis only
y = x. Rotated windows: u = Mᵀ·(y − o) (float64) with 0 ≤ u_d < a_d on every
axis, images y = x + j·L with j of either sign.

Every update keeps ``hist`` and ``cum`` consistent with ``counts`` and returns
the change of the weighted distance Σ_s w_s·d_s to the reference (0 when
``metric`` is NONE), accumulated bin by bin, and the largest count reached
(the caller grows K when it comes within a margin of K − 1).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

ALIGNED, ROTATED = 0, 1
COUNT_ONLY, NONE, L1, L2, CHI2, EMD = -2, -1, 0, 1, 2, 3

# typed (non-literal) constants: literal arguments would compile one
# specialisation of every callee per value
_PLUS, _MINUS = np.int64(1), np.int64(-1)
_NONE, _COUNT_ONLY = np.int64(NONE), np.int64(COUNT_ONLY)

#: Order of the arrays in ``WindowCounts.kernel_state``.
STATE = ("geom", "ints", "rot", "kind", "offset", "counts", "active", "hist", "cum",
         "ref_f", "ref_F", "nwin", "weight", "metric", "buf")


@njit(cache=True, inline="always")
def _term(metric, h, inv_w, r):
    """Per-bin term of the bin-wise distances, f = h/W against r (scalars only)."""
    f = h * inv_w
    d = f - r
    if metric == L1:
        return abs(d)
    if metric == L2:
        return d * d
    s = f + r
    if s > 0.0:
        return d * d / s
    return 0.0


@njit(cache=True)
def _image_range(x, d, w, geom, ints):
    """Image indices j (y = x + j·L) that can fall in a window of axis d: (j0, j1)."""
    if ints[w, 2, d] == 0:
        return 0, 0
    lo = geom[w, 0, d]
    s = geom[w, 1, d]
    L = geom[w, 3, d]
    first = ints[w, 1, d]
    n = ints[w, 0, d]
    low = lo + first * s + geom[w, 4, d]
    high = lo + (first + n - 1) * s + geom[w, 5, d]
    return int(math.floor((low - x) / L)) - 1, int(math.floor((high - x) / L)) + 1


@njit(cache=True)
def _rotated_windows(x, w, geom, ints, rot, buf):
    """Write to buf[3, :k] the windows (within the spec) of a rotated spec holding an image of x; return k."""
    n1 = ints[w, 0, 1]
    n2 = ints[w, 0, 2]
    if ints[w, 0, 0] <= 0 or n1 <= 0 or n2 <= 0:
        return 0
    jx0, jx1 = _image_range(x[0], 0, w, geom, ints)
    jy0, jy1 = _image_range(x[1], 1, w, geom, ints)
    jz0, jz1 = _image_range(x[2], 2, w, geom, ints)
    y = np.empty(3)
    lo_i = np.empty(3, np.int64)
    hi_i = np.empty(3, np.int64)
    o = np.empty(3)
    count = 0
    for jx in range(jx0, jx1 + 1):
        y[0] = x[0] + jx * geom[w, 3, 0] if jx != 0 else x[0]
        for jy in range(jy0, jy1 + 1):
            y[1] = x[1] + jy * geom[w, 3, 1] if jy != 0 else x[1]
            for jz in range(jz0, jz1 + 1):
                y[2] = x[2] + jz * geom[w, 3, 2] if jz != 0 else x[2]
                empty = False
                for d in range(3):
                    lo = geom[w, 0, d]
                    s = geom[w, 1, d]
                    first = ints[w, 1, d]
                    lo_i[d] = max(int(math.floor((y[d] - lo - geom[w, 5, d]) / s)) - first, 0)
                    hi_i[d] = min(int(math.floor((y[d] - lo - geom[w, 4, d]) / s)) + 1 - first, ints[w, 0, d] - 1)
                    if lo_i[d] > hi_i[d]:
                        empty = True
                if empty:
                    continue
                for i in range(lo_i[0], hi_i[0] + 1):
                    o[0] = geom[w, 0, 0] + (ints[w, 1, 0] + i) * geom[w, 1, 0]
                    for j in range(lo_i[1], hi_i[1] + 1):
                        o[1] = geom[w, 0, 1] + (ints[w, 1, 1] + j) * geom[w, 1, 1]
                        for k in range(lo_i[2], hi_i[2] + 1):
                            o[2] = geom[w, 0, 2] + (ints[w, 1, 2] + k) * geom[w, 1, 2]
                            inside = True
                            for e in range(3):
                                u = (rot[w, 0, e] * (y[0] - o[0]) + rot[w, 1, e] * (y[1] - o[1])
                                     + rot[w, 2, e] * (y[2] - o[2]))
                                if not (0.0 <= u and u < geom[w, 2, e]):
                                    inside = False
                                    break
                            if inside:
                                buf[3, count] = (i * n1 + j) * n2 + k
                                count += 1
    return count


@njit(cache=True)
def _update_all(x, sign, geom, ints, rot, kind, offset, counts, active, hist, cum, ref_f, ref_F, nwin, weight, m, buf):
    """Add (+1) or remove (−1) centre x in every spec; return (Σ_s w_s·Δd_s, largest count reached).

    For each spec, buf[3, :k] receives the windows holding x (once per image
    inside, so periodic windows longer than the box count several images).
    Axis-aligned specs: along each axis d, buf[d, :k_d] lists the window
    indices whose interval holds an image of x; the windows are the products
    of the three lists. Then each window count c → t = c ± 1, with
    h_c −= 1, h_t += 1, C_b −= ±1 (b = c when adding, t when removing) and the
    change of the distance terms of those bins.

    The enumeration and the update are written out here rather than in
    helpers taking arrays: such calls between compiled functions were found
    to cost ~200 ns each, ten times the update itself.
    """
    delta = 0.0
    top = 0
    for w in range(kind.shape[0]):
        nl = 0
        if kind[w] != ALIGNED:
            nl = _rotated_windows(x, w, geom, ints, rot, buf)
        else:
            kx = ky = kz = 0
            for d in range(3):
                lo = geom[w, 0, d]
                s = geom[w, 1, d]
                a = geom[w, 2, d]
                L = geom[w, 3, d]
                n = ints[w, 0, d]
                first = ints[w, 1, d]
                periodic = ints[w, 2, d] != 0
                k = 0
                last_end = lo + (first + n - 1) * s + a
                j = 0
                while n > 0:
                    y = x[d]
                    if j > 0:
                        y = x[d] + j * L
                    if y >= last_end:
                        break
                    i0 = max(int(math.floor((y - lo - a) / s)) - first, 0)
                    i1 = min(int(math.floor((y - lo) / s)) + 1 - first, n - 1)
                    for i in range(i0, i1 + 1):
                        o = lo + (first + i) * s
                        if o <= y and y < o + a:
                            buf[d, k] = i
                            k += 1
                    if not periodic:
                        break
                    j += 1
                if k == 0:
                    break
                if d == 0:
                    kx = k
                elif d == 1:
                    ky = k
                else:
                    kz = k
            if kx == 0 or ky == 0 or kz == 0:
                continue
            ny = ints[w, 0, 1]
            nz = ints[w, 0, 2]
            for p in range(kx):
                for q in range(ky):
                    row = (buf[0, p] * ny + buf[1, q]) * nz
                    for r in range(kz):
                        buf[3, nl] = row + buf[2, r]
                        nl += 1
        base = offset[w]
        inv_w = 1.0 / nwin[w]
        dw = 0.0
        for e in range(nl):
            lin = base + buf[3, e]
            c = counts[lin]
            t = c + sign
            counts[lin] = t
            top = max(top, t)
            if m == COUNT_ONLY or not active[lin]:
                continue
            b = c if sign > 0 else t  # the one cumulative bin that changes
            if m == EMD:
                C = cum[w, b]
                dw += abs((C - sign) * inv_w - ref_F[w, b]) - abs(C * inv_w - ref_F[w, b])
            elif m >= 0:
                hc = hist[w, c]
                ht = hist[w, t]
                rc = ref_f[w, c]
                rt = ref_f[w, t]
                dw += (_term(m, hc - 1, inv_w, rc) - _term(m, hc, inv_w, rc)
                       + _term(m, ht + 1, inv_w, rt) - _term(m, ht, inv_w, rt))
            cum[w, b] -= sign
            hist[w, c] -= 1
            hist[w, t] += 1
        delta += weight[w] * dw
    return delta, top


@njit(cache=True)
def update(x, sign, geom, ints, rot, kind, offset, counts, active, hist, cum, ref_f, ref_F, nwin, weight, metric, buf):
    """Add (sign = +1) or remove (sign = −1) the centre x in every spec.

    Returns (Δ distance, largest count reached). Removing a centre that was
    never added corrupts the state (the caller keeps track of who is in).
    """
    return _update_all(x, sign, geom, ints, rot, kind, offset, counts, active, hist, cum, ref_f, ref_F, nwin, weight,
                       metric[0], buf)


@njit(cache=True)
def count_many(X, geom, ints, rot, kind, offset, counts, active, hist, cum, ref_f, ref_F, nwin, weight, metric, buf):
    """Add every row of X (N, 3) to ``counts`` only (``hist``/``cum`` untouched); return the largest count."""
    top = 0
    for p in range(X.shape[0]):
        _, t = _update_all(X[p], _PLUS, geom, ints, rot, kind, offset, counts, active, hist, cum, ref_f, ref_F, nwin, weight,
                           _COUNT_ONLY, buf)
        if t > top:
            top = t
    return top


@njit(cache=True)
def move(x_old, x_new, geom, ints, rot, kind, offset, counts, active, hist, cum, ref_f, ref_F, nwin, weight, metric, buf):
    """Commit a move x_old → x_new (both already wrapped); return (Δ distance, top)."""
    m = metric[0]
    d1, t1 = _update_all(x_old, _MINUS, geom, ints, rot, kind, offset, counts, active, hist, cum, ref_f, ref_F, nwin, weight,
                         m, buf)
    d2, t2 = _update_all(x_new, _PLUS, geom, ints, rot, kind, offset, counts, active, hist, cum, ref_f, ref_F, nwin, weight,
                         m, buf)
    return d1 + d2, max(t1, t2)


@njit(cache=True)
def trial_move(x_old, x_new, geom, ints, rot, kind, offset, counts, active, hist, cum, ref_f, ref_F, nwin, weight, metric,
               buf):
    """Δ distance of the move x_old → x_new; the state is left unchanged (apply, then revert).

    Callable from other jitted code (the annealing loop) with ``*kernel_state``.
    """
    m = metric[0]
    d1, _ = _update_all(x_old, _MINUS, geom, ints, rot, kind, offset, counts, active, hist, cum, ref_f, ref_F, nwin, weight,
                        m, buf)
    d2, _ = _update_all(x_new, _PLUS, geom, ints, rot, kind, offset, counts, active, hist, cum, ref_f, ref_F, nwin, weight,
                        m, buf)
    _update_all(x_new, _MINUS, geom, ints, rot, kind, offset, counts, active, hist, cum, ref_f, ref_F, nwin, weight,
                _NONE, buf)
    _update_all(x_old, _PLUS, geom, ints, rot, kind, offset, counts, active, hist, cum, ref_f, ref_F, nwin, weight,
                _NONE, buf)
    return d1 + d2


@njit(cache=True)
def trial_update(x, sign, geom, ints, rot, kind, offset, counts, active, hist, cum, ref_f, ref_F, nwin, weight, metric,
                 buf):
    """Δ distance of adding (sign = +1) or deleting (−1) the centre x; the state is left unchanged."""
    d, _ = _update_all(x, sign, geom, ints, rot, kind, offset, counts, active, hist, cum, ref_f, ref_F, nwin, weight,
                       metric[0], buf)
    _update_all(x, -sign, geom, ints, rot, kind, offset, counts, active, hist, cum, ref_f, ref_F, nwin, weight,
                _NONE, buf)
    return d


@njit(cache=True)
def wrap(x, lo, hi, periodic):
    """Wrap a point into [lo, hi) on periodic axes, in place (as packing.wrap_into_box)."""
    for d in range(3):
        if periodic[d]:
            if x[d] < lo[d] or x[d] >= hi[d]:
                length = hi[d] - lo[d]
                x[d] = lo[d] + (x[d] - lo[d]) % length
                if x[d] >= hi[d]:
                    x[d] = lo[d]
    return x


# ---------------------------------------------------------------- summed-area path
@njit(cache=True)
def bin_images(X, bounds, nb, period, periodic, lut, nlut, inv_h, grid, cells):
    """Count grid of centres and their periodic images in the cells between boundaries.

    ``bounds`` (3, B) float64 holds the sorted boundaries b of each axis in
    its first ``nb[d]`` entries; cell m holds b[m] ≤ y < b[m + 1]. On a
    periodic axis the images y = x + j·L (j ≥ 0) below the last boundary
    are located, each in its cell; on a closed axis y = x only.
    ``lut[d, u]`` (u < nlut[d]) is a first guess of the cell of
    y ∈ [b[0] + u/inv_h[d], b[0] + (u + 1)/inv_h[d]), corrected by exact
    comparisons (the result does not depend on the table, only the speed).
    ``grid`` (nb0 − 1, nb1 − 1, nb2 − 1) int64 is incremented once per
    image; ``cells`` (3, J) int64 is scratch (J ≥ images per axis). One pass
    over the centres, everything written out (no helper calls: see
    :func:`_update_all`).
    """
    k0 = k1 = k2 = 0
    for p in range(X.shape[0]):
        for d in range(3):
            b0 = bounds[d, 0]
            last = bounds[d, nb[d] - 1]
            top = nlut[d] - 1
            k = 0
            j = 0
            while True:
                y = X[p, d]
                if j > 0:
                    y = X[p, d] + j * period[d]
                if y >= last:
                    break
                if b0 <= y:
                    u = min(int((y - b0) * inv_h[d]), top)
                    m = lut[d, u]
                    while bounds[d, m] > y:
                        m -= 1
                    while bounds[d, m + 1] <= y:
                        m += 1
                    cells[d, k] = m
                    k += 1
                if not periodic[d]:
                    break
                j += 1
            if d == 0:
                k0 = k
            elif d == 1:
                k1 = k
            else:
                k2 = k
            if k == 0:
                break
        if k0 == 0 or k1 == 0 or k2 == 0:
            continue
        for a in range(k0):
            for b in range(k1):
                for c in range(k2):
                    grid[cells[0, a], cells[1, b], cells[2, c]] += 1


@njit(cache=True, parallel=True)
def bin_images_parallel(X, bounds, nb, period, periodic, lut, nlut, inv_h, grids, cells):
    """:func:`bin_images` on T = grids.shape[0] contiguous chunks of the centres in parallel.

    Chunk t is binned into its own ``grids[t]`` (no shared writes) with
    scratch ``cells[t]``; the caller sums the grids.
    """
    T = grids.shape[0]
    n = X.shape[0]
    for t in prange(T):
        bin_images(X[n * t // T:n * (t + 1) // T], bounds, nb, period, periodic, lut, nlut, inv_h, grids[t],
                   cells[t])


@njit(cache=True)
def summed_area(grid, table):
    """table[i, j, k] = Σ grid[:i, :j, :k] (table has one more row, column and layer of zeros in front)."""
    n0, n1, n2 = grid.shape
    for i in range(n0):
        for j in range(n1):
            run = 0
            for k in range(n2):
                run += grid[i, j, k]
                table[i + 1, j + 1, k + 1] = run + table[i + 1, j, k + 1]
        for j in range(n1 + 1):
            for k in range(n2 + 1):
                table[i + 1, j, k] += table[i, j, k]


@njit(cache=True, parallel=True)
def window_sums(table, p0, q0, p1, q1, p2, q2, out):
    """out[i, j, k] = Σ of the grid over cells [p0_i, q0_i) × [p1_j, q1_j) × [p2_k, q2_k) (8-term table lookup).

    Parallel over i (numba threads).
    """
    for i in prange(p0.shape[0]):
        a0 = p0[i]
        b0 = q0[i]
        for j in range(p1.shape[0]):
            a1 = p1[j]
            b1 = q1[j]
            for k in range(p2.shape[0]):
                a2 = p2[k]
                b2 = q2[k]
                out[i, j, k] = (table[b0, b1, b2] - table[a0, b1, b2] - table[b0, a1, b2] - table[b0, b1, a2]
                                + table[a0, a1, b2] + table[a0, b1, a2] + table[b0, a1, a2] - table[a0, a1, a2])
