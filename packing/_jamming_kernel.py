"""Numba kernels of the soft-sphere jamming generator (see :mod:`packing.jamming`).

Soft spheres interact by the harmonic pair energy

    U = ½ Σ_{i<j} (σ_ij − d_ij)² · [d_ij < σ_ij],   σ_ij = r_i + r_j,

(stiffness 1, unit mass) and by the same law with a closed box face at the
distance of a sphere centre (σ = r_i). The force on i from j is
(σ_ij − d_ij)·(c_i − c_j)/d_ij, minimum image on periodic axes.

Data layout (the kernel's internal order, box corner at the origin):

``x``       (N, 3) float64  centres; periodic axes wrapped into [0, L) at each
                             list build, closed axes in [0, L] up to the soft
                             face overlap
``r``       (N,)   float64  current radii (compression scales them)
``v, f``    (N, 3) float64  velocities, forces
``nbr``     (N, K) int32    half Verlet lists: the j > i with
                             d_ij < r_i + r_j + skin at the build
``cnt``     (N,)   int32    list lengths
``x_ref``   (N, 3) float64  centres at the build
``box``     (4, 3) float64  rows: L; L on periodic axes, else 0 (image
                             shift); L/2 on periodic axes, else +inf; 1 on
                             closed axes, else 0
The lists stay exact while the sum of the two largest displacements since
the build plus 2·(largest radius growth since the build) stays below the
skin (triangle inequality: a pair moves closer by at most the sum of its
two displacements); each step checks it and rebuilds when it fails. Each
build bins the centres in cells of side ≥ 2·r_max + skin for the current
radii. All loops are
serial, so results are bit-identical run to run (on a shared machine,
fine-grained thread launches cost more than they save).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# status codes
ZERO_ENERGY, BALANCED, STEP_LIMIT, LIST_OVERFLOW = 0, 1, 2, 3
DENSITY_REACHED, PRESSURE_REACHED = 0, 1
# FIRE 2.0 parameters (Guénolé et al. 2020, table 1)
_N_DELAY, _F_INC, _F_DEC, _ALPHA0, _F_ALPHA = 20, 1.1, 0.5, 0.25, 0.99


def box_rows(box, periodic):
    """The (4, 3) ``box`` array of the module docstring."""
    box = np.asarray(box, dtype=np.float64)
    per = np.asarray(periodic, dtype=bool)
    return np.ascontiguousarray(np.stack([box, np.where(per, box, 0.0), np.where(per, 0.5 * box, np.inf),
                                          np.where(per, 0.0, 1.0)]))


@njit(cache=True, inline="always")
def _image(d, box, a):
    """Minimum image of a coordinate difference |d| < 3L/2 (centres wrapped at the last build, moved < L/2)."""
    if d > box[2, a]:
        return d - box[1, a]
    if d < -box[2, a]:
        return d + box[1, a]
    return d


@njit(cache=True)
def build_lists(x, r, box, skin, nbr, cnt, x_ref):
    """Wrap periodic axes, bin the centres in cells (side ≥ 2·r_max + skin) and rebuild the half lists.

    Returns the longest list; lists longer than K are cut, and the caller
    grows ``nbr`` and calls again when the result exceeds K.
    """
    n = x.shape[0]
    K = nbr.shape[1]
    for i in range(n):
        for a in range(3):
            if box[1, a] > 0.0:
                y = x[i, a] % box[0, a]
                x[i, a] = y if y < box[0, a] else 0.0
            x_ref[i, a] = x[i, a]
    r_max = 0.0
    for i in range(n):
        r_max = max(r_max, r[i])
    ncell = np.empty(3, np.int64)
    for a in range(3):
        ncell[a] = max(1, int(math.floor(box[0, a] / (2.0 * r_max + skin))))
    m = ncell[0] * ncell[1] * ncell[2]
    cell = np.empty(n, np.int64)
    start = np.zeros(m + 1, np.int64)
    for i in range(n):
        c = 0
        for a in range(3):
            k = int(math.floor(x[i, a] / box[0, a] * ncell[a]))
            c = c * ncell[a] + min(max(k, 0), ncell[a] - 1)
        cell[i] = c
        start[c + 1] += 1
    for c in range(m):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    members = np.empty(n, np.int64)
    for i in range(n):
        members[fill[cell[i]]] = i
        fill[cell[i]] += 1
    xs = np.empty((n, 3))  # centres and radii in cell order: the candidates of a cell lie contiguous
    rs = np.empty(n)
    for p in range(n):
        j = members[p]
        xs[p, 0] = x[j, 0]
        xs[p, 1] = x[j, 1]
        xs[p, 2] = x[j, 2]
        rs[p] = r[j]
    longest = 0
    lo = np.empty(3, np.int64)
    hi = np.empty(3, np.int64)
    home = np.empty(3, np.int64)
    for q in range(n):  # spheres in cell order
        i = members[q]
        xi = xs[q, 0]
        yi = xs[q, 1]
        zi = xs[q, 2]
        ri = rs[q] + skin
        c = cell[i]
        home[2] = c % ncell[2]
        home[1] = (c // ncell[2]) % ncell[1]
        home[0] = c // (ncell[1] * ncell[2])
        for a in range(3):
            # -1, 0, +1 around the home cell, or every cell once on an axis of fewer than 3
            if ncell[a] >= 3:
                lo[a], hi[a] = home[a] - 1, home[a] + 1
            else:
                lo[a], hi[a] = 0, ncell[a] - 1
        k = 0
        for gx in range(lo[0], hi[0] + 1):
            if box[1, 0] > 0.0:
                gx %= ncell[0]
            elif gx < 0 or gx >= ncell[0]:
                continue
            for gy in range(lo[1], hi[1] + 1):
                if box[1, 1] > 0.0:
                    gy %= ncell[1]
                elif gy < 0 or gy >= ncell[1]:
                    continue
                for gz in range(lo[2], hi[2] + 1):
                    if box[1, 2] > 0.0:
                        gz %= ncell[2]
                    elif gz < 0 or gz >= ncell[2]:
                        continue
                    g = (gx * ncell[1] + gy) * ncell[2] + gz
                    for p in range(start[g], start[g + 1]):
                        j = members[p]
                        if j <= i:
                            continue
                        dx = _image(xi - xs[p, 0], box, 0)
                        dy = _image(yi - xs[p, 1], box, 1)
                        dz = _image(zi - xs[p, 2], box, 2)
                        cut = ri + rs[p]
                        if dx * dx + dy * dy + dz * dz < cut * cut:
                            if k < K:
                                nbr[i, k] = j
                            k += 1
        cnt[i] = min(k, K)
        longest = max(longest, k)
    return longest


@njit(cache=True)
def forces(x, r, box, nbr, cnt, f, v, sums):
    """Forces f (overwritten) and sums[:6] = (energy U, virial W = Σ (σ − d)·d, contacts, Σ overlaps, F·v, F·F),
    sums[7] = the largest overlap.

    Faces count as contacts; their virial term is (overlap)·(centre–face
    distance). The half lists hold only j > i, so f_i is final once row i
    is done: the power F·v and F·F of FIRE are summed in the same pass.
    """
    n = x.shape[0]
    energy = 0.0
    virial = 0.0
    contacts = 0.0
    overlap = 0.0
    power = 0.0
    f2 = 0.0
    largest = 0.0
    f[:, :] = 0.0
    for i in range(n):
        xi = x[i, 0]
        yi = x[i, 1]
        zi = x[i, 2]
        ri = r[i]
        fx = f[i, 0]
        fy = f[i, 1]
        fz = f[i, 2]
        for k in range(cnt[i]):
            j = nbr[i, k]
            dx = _image(xi - x[j, 0], box, 0)
            dy = _image(yi - x[j, 1], box, 1)
            dz = _image(zi - x[j, 2], box, 2)
            d2 = dx * dx + dy * dy + dz * dz
            s = ri + r[j]
            if d2 < s * s:
                d = math.sqrt(d2)
                ov = s - d
                g = ov / d if d > 0.0 else 0.0
                fx += g * dx
                fy += g * dy
                fz += g * dz
                f[j, 0] -= g * dx
                f[j, 1] -= g * dy
                f[j, 2] -= g * dz
                energy += 0.5 * ov * ov
                virial += ov * d
                contacts += 1.0
                overlap += ov
                largest = max(largest, ov)
        for a in range(3):
            if box[3, a] > 0.0:
                for side in range(2):
                    ov = ri - x[i, a] if side == 0 else x[i, a] + ri - box[0, a]
                    if ov > 0.0:
                        push = ov if side == 0 else -ov
                        if a == 0:
                            fx += push
                        elif a == 1:
                            fy += push
                        else:
                            fz += push
                        energy += 0.5 * ov * ov
                        virial += ov * (ri - ov)
                        contacts += 1.0
                        overlap += ov
                        largest = max(largest, ov)
        f[i, 0] = fx
        f[i, 1] = fy
        f[i, 2] = fz
        power += fx * v[i, 0] + fy * v[i, 1] + fz * v[i, 2]
        f2 += fx * fx + fy * fy + fz * fz
    sums[0] = energy
    sums[1] = virial
    sums[2] = contacts
    sums[3] = overlap
    sums[4] = power
    sums[5] = f2
    sums[7] = largest


@njit(cache=True)
def fire_minimise(x, r, box, skin, nbr, cnt, x_ref, max_steps, energy_zero, overlap_floor, largest_stop,
                  force_tol, dt_start, dt_max, sums):
    """FIRE 2.0 minimisation of U at fixed radii (Bitzek et al. 2006; Guénolé et al. 2020, semi-implicit Euler).

    Stops at the first of: U/N < ``energy_zero``, or after 100 steps a mean
    overlap per contact below ``overlap_floor``, or the largest overlap below
    ``largest_stop`` (status ZERO_ENERGY: no contact is left, or the overlaps
    drain far below the pressure sought: the state is unjammed); rms force below ``force_tol``
    times the mean contact force Σ overlaps / contacts (BALANCED: a force
    network in mechanical equilibrium); ``max_steps`` steps (STEP_LIMIT); a
    list overflow (LIST_OVERFLOW, the state kept: grow ``nbr`` and call
    again). ``sums`` receives the final (U, W, contacts, Σ overlaps, F·v, F·F),
    sums[6] the number of list builds and sums[7] the largest overlap.

    One step is two passes over the spheres: the forces (with F·v and F·F)
    and the update v ← (1 − α)(v + Δt·F) + α·|v + Δt·F|·F/|F|,
    x ← x + Δt·v, where |v + Δt·F|² = |v|² + 2Δt·F·v + Δt²·|F|² comes from
    the sums of the force pass.

    Returns (status, steps).
    """
    n = x.shape[0]
    v = np.zeros((n, 3))
    f = np.zeros((n, 3))
    if build_lists(x, r, box, skin, nbr, cnt, x_ref) > nbr.shape[1]:
        return LIST_OVERFLOW, 0
    builds = 1.0
    forces(x, r, box, nbr, cnt, f, v, sums)
    dt = dt_start
    alpha = _ALPHA0
    positive = 0
    step = 0
    v2 = 0.0
    while True:
        sums[6] = builds
        mean_force = sums[3] / sums[2] if sums[2] > 0.0 else 0.0
        if sums[0] < energy_zero * n or (step > 100 and mean_force < overlap_floor) or sums[7] < largest_stop:
            return ZERO_ENERGY, step
        power = sums[4]
        f2 = sums[5]
        if math.sqrt(f2 / n) < force_tol * mean_force:
            return BALANCED, step
        if step >= max_steps:
            return STEP_LIMIT, step
        back = 0.0  # x ← x − back·v, then v ← 0, on an uphill step
        keep = 1.0
        if power > 0.0:
            positive += 1
            if positive > _N_DELAY:
                dt = min(dt * _F_INC, dt_max)
                alpha *= _F_ALPHA
        else:
            positive = 0
            if step >= _N_DELAY:
                dt = max(dt * _F_DEC, 0.02 * dt_start)
                alpha = _ALPHA0
            back = 0.5 * dt
            keep = 0.0
            v2 = 0.0
            power = 0.0
        w2 = max(v2 + 2.0 * dt * power + dt * dt * f2, 0.0)  # |v + dt·F|²
        mix = alpha * math.sqrt(w2 / f2) if f2 > 0.0 else 0.0
        damp = 1.0 - alpha
        far1 = 0.0  # the two largest squared displacements since the build
        far2 = 0.0
        v2 = 0.0
        for i in range(n):
            m = 0.0
            for a in range(3):
                x[i, a] -= back * v[i, a]
                w = damp * (keep * v[i, a] + dt * f[i, a]) + mix * f[i, a]
                v[i, a] = w
                v2 += w * w
                x[i, a] += dt * w
                d = x[i, a] - x_ref[i, a]
                m += d * d
            if m > far2:
                far2 = m
                if far2 > far1:
                    far1, far2 = far2, far1
        step += 1
        if math.sqrt(far1) + math.sqrt(far2) >= skin:
            if build_lists(x, r, box, skin, nbr, cnt, x_ref) > nbr.shape[1]:
                sums[6] = builds
                return LIST_OVERFLOW, step
            builds += 1.0
        forces(x, r, box, nbr, cnt, f, v, sums)


@njit(cache=True)
def compress_md(x, v, r, box, skin, nbr, cnt, x_ref, temperature, growth, dt, max_steps, density_stop,
                pressure_stop, sample_every, samples, sums):
    """Thermal compression: velocity Verlet at constant kinetic temperature T while every radius grows.

    Each step multiplies the radii by (1 + growth·dt) (growth: relative
    diameter growth per unit time) and rescales the velocities so that
    Σ m·v² = 3·(N − 1)·T (isokinetic; the factor is applied with the next
    step's first half kick). Stops when the volume fraction reaches ``density_stop`` (DENSITY_REACHED), when the compressibility
    factor Z = P·V/(N·T) = 1 + W/(3·N·T) reaches ``pressure_stop``
    (PRESSURE_REACHED: the fluid has arrested), after ``max_steps`` steps
    (STEP_LIMIT), or on a list overflow (LIST_OVERFLOW).

    ``samples`` (S, 3) receives (step, φ, Z) every ``sample_every`` steps,
    sums[6] the number of list builds.
    Returns (status, steps, samples written).
    """
    n = x.shape[0]
    volume = box[0, 0] * box[0, 1] * box[0, 2]
    f = np.zeros((n, 3))
    if build_lists(x, r, box, skin, nbr, cnt, x_ref) > nbr.shape[1]:
        return LIST_OVERFLOW, 0, 0
    forces(x, r, box, nbr, cnt, f, v, sums)
    factor = 1.0 + growth * dt
    r_max = 0.0
    for i in range(n):
        r_max = max(r_max, r[i])
    r_built = r_max
    builds = 1.0
    kinetic = 3.0 * (n - 1) * temperature
    written = 0
    step = 0
    c = 1.0  # isokinetic rescaling of the last step, applied with the next half kick
    while True:
        sums[6] = builds
        if step % sample_every == 0 or step >= max_steps:
            cubes = 0.0
            for i in range(n):
                cubes += r[i] * r[i] * r[i]
            phi = 4.0 / 3.0 * math.pi * cubes / volume
            z = 1.0 + sums[1] / (3.0 * n * temperature)
            if written < samples.shape[0]:
                samples[written, 0] = step
                samples[written, 1] = phi
                samples[written, 2] = z
                written += 1
            if phi >= density_stop:
                return DENSITY_REACHED, step, written
            if z >= pressure_stop:
                return PRESSURE_REACHED, step, written
            if step >= max_steps:
                return STEP_LIMIT, step, written
        far1 = 0.0
        far2 = 0.0
        for i in range(n):
            m = 0.0
            for a in range(3):
                v[i, a] = c * v[i, a] + 0.5 * dt * f[i, a]
                x[i, a] += dt * v[i, a]
                d = x[i, a] - x_ref[i, a]
                m += d * d
            if m > far2:
                far2 = m
                if far2 > far1:
                    far1, far2 = far2, far1
            r[i] *= factor
        r_max *= factor
        step += 1
        if math.sqrt(far1) + math.sqrt(far2) + 2.0 * (r_max - r_built) >= skin:
            if build_lists(x, r, box, skin, nbr, cnt, x_ref) > nbr.shape[1]:
                return LIST_OVERFLOW, step, written
            r_built = r_max
            builds += 1.0
        forces(x, r, box, nbr, cnt, f, v, sums)
        v2 = 0.0
        for i in range(n):
            for a in range(3):
                v[i, a] += 0.5 * dt * f[i, a]
                v2 += v[i, a] * v[i, a]
        c = math.sqrt(kinetic / v2) if v2 > 0.0 else 1.0


@njit(cache=True)
def gap_ratio(x, r, box, nbr, cnt):
    """min over listed pairs of d_ij/(r_i + r_j) and over closed faces of (centre–face distance)/r_i.

    Decided on the exact rule of the API with a margin: the result is < 1
    iff some pair has d² < (r_i + r_j)²·(1 + 8ε) (ε = 2⁻⁵², so that a check
    summing the three squares in another order, e.g. numpy's einsum, still
    finds d² ≥ (r_i + r_j)²; the pair's ratio is then √(d²/that bound)) or
    some centre lies closer than r_i to a face (x − r < 0 or x + r > L).
    The lists must hold every pair with d < r_i + r_j.
    """
    best = np.inf
    below = np.nextafter(1.0, 0.0)
    margin = 1.0 + 8.0 * np.finfo(np.float64).eps
    for i in range(x.shape[0]):
        for k in range(cnt[i]):
            j = nbr[i, k]
            d2 = 0.0
            for a in range(3):
                d = _image(x[i, a] - x[j, a], box, a)
                d2 += d * d
            s = r[i] + r[j]
            q = math.sqrt(d2) / s
            bound = s * s * margin
            if d2 < bound:
                q = min(math.sqrt(d2 / bound), below)
            best = min(best, q)
        for a in range(3):
            if box[3, a] > 0.0:
                q = min(x[i, a], box[0, a] - x[i, a]) / r[i]
                if x[i, a] - r[i] < 0.0 or x[i, a] + r[i] > box[0, a]:
                    q = min(q, below)
                best = min(best, q)
    return best
