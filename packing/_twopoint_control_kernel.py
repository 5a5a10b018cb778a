r"""numba kernels of the two-point control of the annealing (see :mod:`packing.twopoint_control`).

For non-overlapping spheres the "different spheres" function along a unit
axis e_a at the lag h is a sum of lens volumes over ordered pairs,

.. math::

    B_a(h) = \frac1{|W|}\sum_{i\,\mathrm{inner}}\sum_{j\ne i}
             V(|\mathbf c_j - \mathbf c_i - h\,\mathbf e_a|;\, r_i, r_j),

(``analysis.twopoint``; "inner": every sphere in a periodic box, the
centres in the box eroded by h_max + 2·r_max under minus-sampling, or in
the eroded voxel mask ``inner`` of an observed region (:mod:`packing.masks`);
on a periodic axis every image of c_j, of which at most one reaches a lag
when L_a > h_max + 4·r_max), so a
move of sphere k changes only the terms with i = k or j = k: the change is
exact and costs O(neighbours × lags). Each lens volume is rounded to an
integer number of quanta q = (4/3)π·r_max³·2⁻³² before it is summed, so the
sums ``Q[a, k]`` (int64) are exact: an update followed by its inverse
restores them bit for bit, and after any number of moves they equal a
recount from the positions (:func:`recount`), which is how a checkpoint is
resumed. B_a(h_k) = q·Q[a, k] / ``|W|``.

Pair terms. For u = c_j − c_i (minimum image on periodic axes) the
lateral distance ρ² = u_b² + u_c² (b, c the other axes) must be below σ² =
(r_i + r_j)²; the lags touched are then those with ``|u_a − h|`` < √(σ² − ρ²)
(and the same for the image u_a + L_a on a periodic axis),
and V is the closed form of ``analysis.twopoint.lens_volume``. The term of
the reverse pair (j, i) is that of −u, computed by negation: the same bits
as the subtraction c_i − c_j.

Neighbours. A cell grid of edge ≥ 2·r_max (linked lists ``head``/``nxt``/
``prv``); the partners of a sphere lie in three "bars" of cells through its
own, one per axis: ±1 cell across, ±m_a = ⌈(h_max + 2 r_max)/edge_a⌉
along. ``offsets`` lists the union once (residues modulo the cell count on
periodic axes, so that no cell is visited twice in a small box).

State tuple ``tp`` (the order of the arguments after ``box``)::

    geo    (8, 3) float64  cell origin; cells per unit length; inner lo;
                           inner hi (∓inf on periodic axes and with a mask);
                           [dh, q, q/|W⊖|]; [1/(p(1 − p)), 0, 0]; mask
                           origin; mask voxel size (inf: no mask)
    ncell  (3,)   int64    cells per axis
    period (3,)   bool     periodic axes
    offsets (M, 3) int64   cell offsets of the three bars
    head   (cells,) int64  first sphere of each cell (−1: empty)
    nxt, prv, cell_of (N,) int64
    Q, dQ  (3, nh) int64   sums of quanta; the change of the pending trial
    ref    (3, nh) float64 reference B_a(h_k)
    inner  (nz, ny, nx) bool  the eroded mask (one True voxel: no mask);
                           a centre is inner iff it lies in the inner box
                           and in a True voxel ⌊(x − origin)/v⌋

with ``box`` the hard-sphere box rows of :mod:`packing._mc_kernel` (row 2:
L, row 3: L/2, inf on closed axes) and ``S`` its sphere rows (x, y, z, r).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ._mc_kernel import _mi

# rows of geo
ORIGIN, INV_CELL, INNER_LO, INNER_HI, LAGS, NORM, MASK_ORIGIN, MASK_VOXEL = 0, 1, 2, 3, 4, 5, 6, 7


@njit(cache=True, inline="always")
def _lens(d, sig, dl, inner):
    """V(d) of two spheres, σ = r_i + r_j, δ = ``|r_i − r_j|``, inner = (4/3)π·min(r)³ (analysis.twopoint)."""
    if d >= sig:
        return 0.0
    if d <= dl:
        return inner
    if dl == 0.0:  # equal radii: no division
        return np.pi / 12.0 * (sig - d) ** 2 * (d + 2.0 * sig)
    return np.pi / 12.0 * (sig - d) ** 2 * (d + 2.0 * sig - 3.0 * dl * (dl / d))


@njit(cache=True, inline="always")
def _axis_terms(a, along, rho2, sig, dl, inner, dh, per_quantum, sign, Q, wrap):
    """Add sign·⌊V/q⌉ at every lag h_k of axis a with ``|along − h_k|`` < √(σ² − ρ²), ``along`` and ``along + wrap``.

    ``per_quantum`` is 1/q.

    ``wrap`` is the period L_a (0 on a closed axis): the minimum image
    ``along`` ≥ −L_a/2 may stand for the image ``along`` + L_a in the lag
    window (−σ, h_max + σ); only one of the two can lie in it (L_a > h_max + 2σ).
    """
    if rho2 >= sig * sig:
        return
    w = np.sqrt(sig * sig - rho2)
    _lag_terms(a, along, rho2, w, sig, dl, inner, dh, per_quantum, sign, Q)
    if wrap > 0.0:
        _lag_terms(a, along + wrap, rho2, w, sig, dl, inner, dh, per_quantum, sign, Q)


@njit(cache=True, inline="always")
def _lag_terms(a, along, rho2, w, sig, dl, inner, dh, per_quantum, sign, Q):
    nh = Q.shape[1]
    k0 = int(np.floor((along - w) / dh))
    k1 = int(np.floor((along + w) / dh)) + 1
    if k0 < 0:
        k0 = 0
    if k1 > nh - 1:
        k1 = nh - 1
    for k in range(k0, k1 + 1):
        t = along - k * dh
        v = _lens(np.sqrt(t * t + rho2), sig, dl, inner)
        if v > 0.0:
            Q[a, k] += sign * np.int64(np.rint(v * per_quantum))


@njit(cache=True, inline="always")
def _pair(ux, uy, uz, ri, rj, dh, per_quantum, sign, Q, wraps):
    """The terms of one ordered pair with separation u = c_j − c_i (minimum image), along x, y and z."""
    sig = ri + rj
    dl = abs(ri - rj)
    m = min(ri, rj)
    inner = 4.0 / 3.0 * np.pi * m * m * m
    _axis_terms(0, ux, uy * uy + uz * uz, sig, dl, inner, dh, per_quantum, sign, Q, wraps[0])
    _axis_terms(1, uy, ux * ux + uz * uz, sig, dl, inner, dh, per_quantum, sign, Q, wraps[1])
    _axis_terms(2, uz, ux * ux + uy * uy, sig, dl, inner, dh, per_quantum, sign, Q, wraps[2])


@njit(cache=True, inline="always")
def _inner(x, y, z, geo, inner):
    if not (x >= geo[INNER_LO, 0] and x <= geo[INNER_HI, 0] and y >= geo[INNER_LO, 1] and y <= geo[INNER_HI, 1]
            and z >= geo[INNER_LO, 2] and z <= geo[INNER_HI, 2]):
        return False
    if geo[MASK_VOXEL, 0] == np.inf:  # no mask: the box decides (no divisions on the hot path)
        return True
    i = int(np.floor((x - geo[MASK_ORIGIN, 0]) / geo[MASK_VOXEL, 0]))
    j = int(np.floor((y - geo[MASK_ORIGIN, 1]) / geo[MASK_VOXEL, 1]))
    k = int(np.floor((z - geo[MASK_ORIGIN, 2]) / geo[MASK_VOXEL, 2]))
    if i < 0 or j < 0 or k < 0 or i >= inner.shape[2] or j >= inner.shape[1] or k >= inner.shape[0]:
        return False
    return inner[k, j, i]


@njit(cache=True, inline="always")
def _cell_coord(x, a, geo, ncell):
    c = int((x - geo[ORIGIN, a]) * geo[INV_CELL, a])
    if c < 0:
        return 0
    if c >= ncell[a]:
        return ncell[a] - 1
    return c


@njit(cache=True)
def _contribution(k, x, y, z, sign, both, S, box, geo, ncell, period, offsets, head, nxt, Q, inner):
    """sign × the terms of sphere k placed at (x, y, z) with every other sphere j.

    ``both``: the pairs (k, j) (if k is inner) and (j, k) (if j is inner),
    for a move; otherwise (k, j) only, for a recount.
    """
    dh = geo[LAGS, 0]
    per_quantum = 1.0 / geo[LAGS, 1]
    rk = S[k, 3]
    k_inner = _inner(x, y, z, geo, inner)
    cx = _cell_coord(x, 0, geo, ncell)
    cy = _cell_coord(y, 1, geo, ncell)
    cz = _cell_coord(z, 2, geo, ncell)
    L0, L1, L2 = box[2, 0], box[2, 1], box[2, 2]
    h0, h1, h2 = box[3, 0], box[3, 1], box[3, 2]
    wraps = (L0 if period[0] else 0.0, L1 if period[1] else 0.0, L2 if period[2] else 0.0)
    for q in range(offsets.shape[0]):
        ox = cx + offsets[q, 0]
        oy = cy + offsets[q, 1]
        oz = cz + offsets[q, 2]
        if period[0]:
            ox %= ncell[0]
        elif ox < 0 or ox >= ncell[0]:
            continue
        if period[1]:
            oy %= ncell[1]
        elif oy < 0 or oy >= ncell[1]:
            continue
        if period[2]:
            oz %= ncell[2]
        elif oz < 0 or oz >= ncell[2]:
            continue
        j = head[ox + ncell[0] * (oy + ncell[1] * oz)]
        while j >= 0:
            if j != k:
                ux = _mi(S[j, 0] - x, L0, h0)
                uy = _mi(S[j, 1] - y, L1, h1)
                uz = _mi(S[j, 2] - z, L2, h2)
                if k_inner:
                    _pair(ux, uy, uz, rk, S[j, 3], dh, per_quantum, sign, Q, wraps)
                if both and _inner(S[j, 0], S[j, 1], S[j, 2], geo, inner):
                    _pair(-ux, -uy, -uz, S[j, 3], rk, dh, per_quantum, sign, Q, wraps)
            j = nxt[j]


@njit(cache=True)
def distance_of(Q, dQ, ref, geo):
    """Σ_a √(mean_k (B_a(h_k) − B_ref,a(h_k))²) / (p(1 − p)) for the sums Q + dQ."""
    scale = geo[LAGS, 2]
    nh = Q.shape[1]
    total = 0.0
    for a in range(3):
        s = 0.0
        for k in range(nh):
            e = (Q[a, k] + dQ[a, k]) * scale - ref[a, k]
            s += e * e
        total += np.sqrt(s / nh)
    return total * geo[NORM, 0]


@njit(cache=True)
def trial(k, x, y, z, S, box, geo, ncell, period, offsets, head, nxt, prv, cell_of, Q, dQ, ref, inner):
    """Two-point distance if sphere k moved to (x, y, z) (all others in place); the change stays in ``dQ``."""
    dQ[:, :] = 0
    _contribution(k, S[k, 0], S[k, 1], S[k, 2], -1, True, S, box, geo, ncell, period, offsets, head, nxt, dQ, inner)
    _contribution(k, x, y, z, 1, True, S, box, geo, ncell, period, offsets, head, nxt, dQ, inner)
    return distance_of(Q, dQ, ref, geo)


@njit(cache=True, inline="always")
def _unlink(k, head, nxt, prv, cell_of):
    c = cell_of[k]
    if prv[k] >= 0:
        nxt[prv[k]] = nxt[k]
    else:
        head[c] = nxt[k]
    if nxt[k] >= 0:
        prv[nxt[k]] = prv[k]


@njit(cache=True, inline="always")
def _link(k, c, head, nxt, prv, cell_of):
    cell_of[k] = c
    prv[k] = -1
    nxt[k] = head[c]
    if head[c] >= 0:
        prv[head[c]] = k
    head[c] = k


@njit(cache=True)
def accept(k, x, y, z, S, box, geo, ncell, period, offsets, head, nxt, prv, cell_of, Q, dQ, ref, inner):
    """Apply the pending trial of :func:`trial`: Q += dQ and sphere k to the cell of (x, y, z).

    The caller moves ``S[k]`` itself.
    """
    Q += dQ
    c = (_cell_coord(x, 0, geo, ncell)
         + ncell[0] * (_cell_coord(y, 1, geo, ncell) + ncell[1] * _cell_coord(z, 2, geo, ncell)))
    if c != cell_of[k]:
        _unlink(k, head, nxt, prv, cell_of)
        _link(k, c, head, nxt, prv, cell_of)


@njit(cache=True)
def build(S, geo, ncell, head, nxt, prv, cell_of):
    """Link every sphere into the cell of its centre."""
    head[:] = -1
    for k in range(S.shape[0] - 1, -1, -1):
        c = (_cell_coord(S[k, 0], 0, geo, ncell)
             + ncell[0] * (_cell_coord(S[k, 1], 1, geo, ncell) + ncell[1] * _cell_coord(S[k, 2], 2, geo, ncell)))
        _link(k, c, head, nxt, prv, cell_of)


@njit(cache=True)
def recount(S, box, geo, ncell, period, offsets, head, nxt, prv, cell_of, Q, dQ, ref, inner):
    """Q from scratch: the terms of every ordered pair (i inner, j ≠ i); returns the distance."""
    Q[:, :] = 0
    for i in range(S.shape[0]):
        _contribution(i, S[i, 0], S[i, 1], S[i, 2], 1, False, S, box, geo, ncell, period, offsets, head, nxt, Q,
                      inner)
    dQ[:, :] = 0
    return distance_of(Q, dQ, ref, geo)
