r"""Order metrics of packings: Steinhardt Q6, g(r), coordination number.

Q6 and g(r) are computed by freud (``freud.order.Steinhardt``,
``freud.density.RDF``), the coordination number with a scipy k-d tree
(:func:`packing.contacts.contact_pairs`).

freud needs a box centred on the origin; :func:`freud_system` shifts the
centres by −(lo + hi)/2 and gives freud the packing box with its periodic
flags. A non-periodic axis gets a box edge 2·L + 4·r_max + 1 (no point near
its faces) and ``periodic = False``, so no image is seen on it.

Global Steinhardt order (Steinhardt, Nelson & Ronchetti 1983), l = 6 and the
k = 12 nearest neighbours of every sphere:

.. math::

    \bar Q_{6m} = \frac{1}{N}\sum_i q_{6m}(i),\quad
    q_{6m}(i) = \frac1{k}\sum_{j\in\mathcal N_k(i)} Y_{6m}(\hat{\mathbf r}_{ij}),\qquad
    Q_6 = \sqrt{\frac{4\pi}{13}\sum_{m=-6}^{6}|\bar Q_{6m}|^2}.

Every sphere has exactly k bonds, so the average over particles of q_6m(i)
is the average over all bonds, i.e. the standard global Q6. It is freud's
``Steinhardt(6, average=False, weighted=False).order`` ("system wide
normalization ... averaging the q_lm values over all particles before
computing the rotationally-invariant order parameter", freud 3.4 docs),
computed with ``{"num_neighbors": k, "exclude_ii": True}``. A perfect FCC
crystal gives Q6 = 0.57452; a disordered packing gives a small value that
falls like N^(-1/2) (the mean of N weakly correlated q_6m(i));
:func:`q6_random_reference` measures it for uniform random points.

Reproducibility: freud sums in float32 over TBB threads, so with several
threads the order of the sums, hence the last bits of Q6, changes from run to
run (about 1e-8). Every freud call here goes through :func:`freud_module`,
which runs freud on one thread: the same packing then gives the same bits.
"""

from __future__ import annotations

import numpy as np

from morphopack.packing.contacts import contact_pairs
from morphopack.packing.errors import InputError

#: Q6 of the perfect FCC crystal with 12 nearest neighbours.
FCC_Q6 = 0.5745242597140699


def freud_module():
    """freud, set to one thread so that its float32 sums are bit-reproducible (module docstring)."""
    import freud

    freud.parallel.set_num_threads(1)
    return freud


def freud_system(packing):
    """(freud.box.Box, points float32 (N, 3)) for ``packing`` (see module docstring)."""
    freud = freud_module()

    size = packing.box_size
    r_max = float(packing.radii.max()) if packing.n else 0.0
    edges = np.where(packing.periodic, size, 2.0 * size + 4.0 * r_max + 1.0)
    box = freud.box.Box(Lx=float(edges[0]), Ly=float(edges[1]), Lz=float(edges[2]))
    box.periodic = [bool(flag) for flag in packing.periodic]
    points = packing.centres - 0.5 * (packing.lo + packing.hi)
    return box, np.ascontiguousarray(points, dtype=np.float32)


def _check_neighbours(packing, neighbours):
    neighbours = int(neighbours)
    if neighbours < 1:
        raise InputError(f"neighbours must be ≥ 1, got {neighbours}")
    if packing.n <= neighbours:
        raise InputError(f"Steinhardt Q6 with {neighbours} neighbours needs more than {neighbours} spheres, got {packing.n}")
    return neighbours


def _steinhardt(packing, neighbours):
    freud = freud_module()
    neighbours = _check_neighbours(packing, neighbours)
    compute = freud.order.Steinhardt(6, average=False, weighted=False)
    try:
        compute.compute(freud_system(packing), neighbors={"num_neighbors": neighbours, "exclude_ii": True})
    except RuntimeError as error:
        if "too large" not in str(error):
            raise
        raise InputError(f"Steinhardt Q6: the {neighbours} nearest neighbours of a sphere lie beyond half the periodic "
                         f"box edge {0.5 * float(packing.box_size[packing.periodic].min()):g} (freud finds "
                         f"neighbours within half the box only); use a larger box (about 10 R or more) or fewer "
                         f"neighbours") from None
    return compute


def steinhardt_q6(packing, neighbours=12) -> float:
    """Global Steinhardt Q6 over all bonds to the ``neighbours`` nearest neighbours.

    freud ``Steinhardt(6).order`` (module docstring). Dimensionless;
    0.5745 for FCC, O(N^{-1/2}) for a disordered packing of N spheres.
    """
    return float(_steinhardt(packing, neighbours).order)


def local_q6_mean(packing, neighbours=12) -> float:
    """Mean over spheres of the local q6(i) = √(4π/13·Σ_m ``|q_6m(i)|²``) (freud ``particle_order``).

    Unlike Q6 it stays large in a fluid (≈ 0.3–0.4 for 12 neighbours), since
    each local environment is anisotropic; FCC gives 0.5745.
    """
    return float(np.nanmean(_steinhardt(packing, neighbours).particle_order))


def radial_distribution(packing, r_max, bins=200, region=None):
    """Radial distribution function g(r) of the sphere centres (freud RDF).

    Parameters
    ----------
    packing : Packing
    r_max : float
        Largest distance (length units); on a periodic axis at most L/2.
    bins : int
        Number of bins on [0, r_max].
    region : None, "box", "ball", BoxRegion or BallRegion
        Non-periodic packings only: where centres are completely recorded
        (as in :func:`analysis.twopoint.two_point_functions`).

    Returns
    -------
    r : ndarray
        Bin centres (length units).
    g : ndarray
        g(r) = ⟨n(r)⟩ / (λ·4πr²·Δr), λ the number density (dimensionless).

    Notes
    -----
    Periodic on all axes: freud ``RDF(bins, r_max)`` on all centres. Otherwise
    minus-sampling: the reference spheres are those whose centre lies in the
    region eroded by r_max (on the non-periodic axes), their partners all
    spheres, and λ = N_inner / ``|inner region|``; freud normalises with N/V_box
    of its enlarged box, so its g is rescaled by (N / V_box) / λ.
    """
    from .twopoint import resolve_region

    freud = freud_module()

    r_max = float(r_max)
    bins = int(bins)
    if not (r_max > 0 and bins >= 1):
        raise InputError(f"radial_distribution needs r_max > 0 and bins ≥ 1, got {r_max!r}, {bins!r}")
    size = packing.box_size
    if np.any(packing.periodic & (2.0 * r_max > size)):
        raise InputError(f"r_max = {r_max:g} exceeds half the periodic box edge {0.5 * size.min():g}")
    box, points = freud_system(packing)
    if np.any(packing.periodic):  # freud compares r_max with half the box in float32: stay clear of it
        r_max = min(r_max, 0.5 * float(size[packing.periodic].min()) * (1.0 - 1e-6))
    rdf = freud.density.RDF(bins=bins, r_max=r_max)
    if np.all(packing.periodic):
        rdf.compute((box, points), reset=True)
        return np.asarray(rdf.bin_centers, float), np.asarray(rdf.rdf, float)
    observed = resolve_region(packing, region)
    inner_region = observed.eroded(r_max, packing.periodic, packing.lo, packing.hi)
    volume = inner_region.volume()
    inner = inner_region.contains(packing.centres) if volume > 0 else np.zeros(packing.n, bool)
    if not np.any(inner):
        raise InputError(f"radial_distribution: no sphere centre in the {observed.describe()} eroded by r_max = {r_max:g}")
    order = np.concatenate([np.flatnonzero(inner), np.flatnonzero(~inner)])
    points = points[order]
    query = points[: int(inner.sum())]
    rdf.compute((box, points), query_points=query, neighbors={"r_max": r_max, "exclude_ii": True}, reset=True)
    scale = (packing.n / box.volume) / (inner.sum() / volume)
    return np.asarray(rdf.bin_centers, float), np.asarray(rdf.rdf, float) * scale


def coordination_number(packing, tolerance=1e-6) -> float:
    """Mean number of contacts per sphere, 2·(pairs with d ≤ (r_i + r_j)(1 + tolerance)) / N.

    ``tolerance`` is relative (a gap ε = tolerance·(r_i + r_j) in length
    units). Averaged over all spheres; in a non-periodic packing spheres at
    the boundary lower the mean. FCC at p = π/√18 gives 12.
    """
    if packing.n == 0:
        raise InputError("coordination number of an empty packing")
    return 2.0 * len(contact_pairs(packing, tolerance)) / packing.n


def q6_random_reference(n, neighbours=12, seed=0, samples=1):
    """Q6 of ``samples`` ideal-gas configurations (uniform centres) of n points in a periodic cube.

    A baseline for "disordered" at the same N. Returns an array of Q6 values.
    """
    freud = freud_module()
    rng = np.random.default_rng(seed)
    side = float(n) ** (1.0 / 3.0)
    box = freud.box.Box.cube(side)
    values = []
    for _ in range(int(samples)):
        points = rng.uniform(-side / 2, side / 2, (int(n), 3)).astype(np.float32)
        compute = freud.order.Steinhardt(6)
        compute.compute((box, points), neighbors={"num_neighbors": int(neighbours), "exclude_ii": True})
        values.append(float(compute.order))
    return np.array(values)


__all__ = [
    "FCC_Q6",
    "contact_pairs",
    "coordination_number",
    "freud_system",
    "local_q6_mean",
    "q6_random_reference",
    "radial_distribution",
    "steinhardt_q6",
]
