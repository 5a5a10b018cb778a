"""numba kernel of the random implantation of unequal spheres in a container (see packing.polydisperse)."""

import numba
import numpy as np


@numba.njit(cache=True)
def _draw(rng, r, lo, hi, periodic, row):
    """A uniform position of a sphere of radius r in the box walls and the container (rejection in the disc)."""
    p = np.empty(3)
    while True:
        for d in range(3):
            if periodic[d]:
                p[d] = lo[d] + rng.random() * (hi[d] - lo[d])
            else:
                p[d] = lo[d] + r + rng.random() * (hi[d] - lo[d] - 2.0 * r)
        ex = p[0] - row[0]
        ey = p[1] - row[1]
        rc = row[2] - r
        if ex * ex + ey * ey <= rc * rc:
            return p


@numba.njit(cache=True)
def _axis_cells(c, n, periodic, out):
    """Cells within one of cell c on an axis of n cells, each once (wrapped on a periodic axis); returns their count."""
    k = 0
    if n < 3:
        for m in range(n):
            out[k] = m
            k += 1
        return k
    for a in range(-1, 2):
        m = c + a
        if m < 0 or m >= n:
            if not periodic:
                continue
            m %= n
        out[k] = m
        k += 1
    return k


@numba.njit(cache=True)
def _free(p, r, head, chain, centres, radii, cell, ncell, periodic, length, near):
    """True iff a sphere (p, r) overlaps no centre binned in the cells around ``cell`` (minimum image)."""
    counts = np.empty(3, np.int64)
    for d in range(3):
        counts[d] = _axis_cells(cell[d], ncell[d], periodic[d], near[d])
    for a in range(counts[0]):
        for b in range(counts[1]):
            for c in range(counts[2]):
                j = head[near[0, a], near[1, b], near[2, c]]
                while j >= 0:
                    s2 = 0.0
                    for d in range(3):
                        e = p[d] - centres[j, d]
                        if periodic[d]:
                            e -= length[d] * np.round(e / length[d])
                        s2 += e * e
                    if s2 < (r + radii[j]) * (r + radii[j]):
                        return False
                    j = chain[j]
    return True


@numba.njit(cache=True)
def random_fill(rng, radii, lo, hi, periodic, row, ncell, attempts_per_sphere):
    """Random sequential addition of ``radii`` (in that order) inside the walls and the container.

    Each sphere gets up to ``attempts_per_sphere`` uniform positions
    (:func:`_draw`) and keeps the first that overlaps no sphere placed before
    it: |c_i − c_j|² ≥ (r_i + r_j)² (minimum image on periodic axes; touching
    allowed). Placed centres are binned in ``ncell`` cells per axis of side
    ≥ 2·r_max (linked lists), so a candidate is checked against the 27 cells
    around it (fewer when an axis has fewer than 3 cells). Returns
    (centres (N, 3), placed count): the spheres after the first that found
    no room are not placed.
    """
    n = radii.shape[0]
    length = hi - lo
    side = length / ncell
    head = np.full((ncell[0], ncell[1], ncell[2]), -1, np.int64)
    chain = np.full(n, -1, np.int64)
    centres = np.zeros((n, 3))
    cell = np.empty(3, np.int64)
    near = np.empty((3, 3), np.int64)
    for i in range(n):
        r = radii[i]
        placed = False
        for _ in range(attempts_per_sphere):
            p = _draw(rng, r, lo, hi, periodic, row)
            for d in range(3):
                cell[d] = min(int((p[d] - lo[d]) / side[d]), ncell[d] - 1)
            if _free(p, r, head, chain, centres, radii, cell, ncell, periodic, length, near):
                centres[i] = p
                chain[i] = head[cell[0], cell[1], cell[2]]
                head[cell[0], cell[1], cell[2]] = i
                placed = True
                break
        if not placed:
            return centres, i
    return centres, n
