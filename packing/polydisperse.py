"""Radii from a granulometry, and an ordered implantation of unequal spheres in any box.

Radii (:func:`draw_radii`)
    Real inclusions are not of one size: a reconstruction takes its radii from
    the reference granulometry (equivalent radii of the segmented grains, or
    the radii of a reference packing), or from a given list or histogram.
    ``method="quantile"`` (default) takes the n stratified quantiles
    r_k = Q((k + ½)/n), k = 0 … n − 1, of the distribution (Q the quantile
    function: linear interpolation of the sorted sample, or the inverse of the
    piecewise-uniform cumulative of a histogram) and shuffles them with the
    seed: the empirical distribution of the n radii is then the reference one
    up to 1/n, with none of the noise of independent draws. ``"bootstrap"``
    draws n values of the sample with replacement.

Implantation (:func:`implant`)
    The FCC lattice of :mod:`packing.lattice` lives in a periodic cube; a
    reconstruction keeps the reference box, which may be any box, periodic or
    closed per axis. Here the box gets k_x × k_y × k_z cubic-like cells
    (4 sites each) with the half-spacings h_d = L_d/(2k_d) on a periodic axis
    (sites lo + (j + ½)·h_d) or h_d = (L_d − 2r_max)/(2k_d − 1) on a closed one
    (sites lo + r_max + j·h_d, inside the walls), j = 0 … 2k_d − 1, with an
    even index sum. The cell counts, searched around (4V/N)^(1/3) per cell,
    maximise the smallest site distance
    δ = min(√(h_x² + h_y²), √(h_y² + h_z²), √(h_x² + h_z²), 2h_d) with at least N
    sites. N sites are chosen uniformly at random and the radii assigned to
    them in a random order; δ ≥ 2·r_max guarantees non-overlap (otherwise
    InputError: the structure is too dense for an ordered start with these
    radii). Random translations (:class:`packing.montecarlo.MonteCarlo`)
    then remove the order. In a container (:mod:`packing.container`, e.g. the
    cylinder of a specimen) only the sites where a sphere of radius r_max lies
    wholly inside count, and the lattice is refined until N of them remain.

Random implantation (:func:`random_implant`)
    Very unequal radii (r_max several times the mean, as for the aggregates
    of a concrete) do not fit on a lattice of spacing 2·r_max at useful
    densities. Random sequential addition, largest sphere first, places them
    instead: each sphere at the first of up to ``attempts`` uniform positions
    in the container that overlaps no sphere already placed (the small ones
    fill the gaps between the large). :func:`packing.starts.start_packing`
    chooses between the two, and grows dense starts in a container.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from ._implant_kernel import random_fill
from .container import Container
from .errors import InputError
from .model import Packing

METHODS = ("quantile", "bootstrap")


def quantile_function(sample=None, edges=None, weights=None):
    """Quantile function Q(u), u ∈ [0, 1], of a sample or of a histogram.

    Parameters
    ----------
    sample : array_like, optional
        Radii (length units), e.g. equivalent radii of grains.
    edges, weights : array_like, optional
        Histogram of radii instead: bin edges (increasing, length units) and
        the weight (count, frequency) of each bin; radii are uniform within a
        bin.

    Returns
    -------
    callable
        ``Q(u)`` for an array u.
    """
    if (sample is None) == (edges is None):
        raise InputError("give the radii either as a sample or as a histogram (edges and weights)")
    if sample is not None:
        values = np.sort(np.asarray(sample, dtype=np.float64).reshape(-1))
        if values.size == 0 or not np.all(np.isfinite(values)) or values[0] <= 0:
            raise InputError("a radius sample needs at least one finite radius, all > 0")
        if values.size == 1:
            return lambda u: np.full(np.shape(u), values[0])
        grid = (np.arange(values.size) + 0.5) / values.size
        return lambda u: np.interp(u, grid, values)
    e = np.asarray(edges, dtype=np.float64).reshape(-1)
    w = np.asarray(weights, dtype=np.float64).reshape(-1)
    if e.size < 2 or w.size != e.size - 1:
        raise InputError(f"a radius histogram needs n + 1 edges for n weights, got {e.size} edges and {w.size} weights")
    if not (np.all(np.isfinite(e)) and np.all(np.diff(e) > 0) and e[0] > 0):
        raise InputError("radius histogram edges must be finite, > 0 and increasing")
    if not (np.all(np.isfinite(w)) and np.all(w >= 0) and w.sum() > 0):
        raise InputError("radius histogram weights must be finite, >= 0 and not all 0")
    cdf = np.concatenate([[0.0], np.cumsum(w) / w.sum()])
    return lambda u: np.interp(u, cdf, e)


def draw_radii(n, sample=None, *, edges=None, weights=None, quantile=None, seed=0, method="quantile") -> np.ndarray:
    """n radii following a granulometry (module docstring).

    Parameters
    ----------
    n : int
        Number of radii.
    sample, edges, weights
        The distribution, see :func:`quantile_function`.
    quantile : callable, optional
        Or the quantile function Q(u) itself (e.g. of a closed-form
        distribution, :mod:`packing.radii`); ``method="quantile"`` only.
    seed : int
        Seed of ``np.random.Generator(np.random.PCG64(seed))`` (order, or draws).
    method : {"quantile", "bootstrap"}

    Returns
    -------
    ndarray (n,)
        Radii (length units), in random order.
    """
    if isinstance(n, bool) or int(n) != n or n < 1:
        raise InputError(f"number of radii must be a positive integer, got {n!r}")
    if method not in METHODS:
        raise InputError(f"unknown radius method {method!r}: choose one of {', '.join(METHODS)}")
    n = int(n)
    rng = np.random.Generator(np.random.PCG64(seed))
    if method == "bootstrap":
        if sample is None:
            raise InputError("bootstrap draws need a radius sample (not a histogram)")
        values = np.asarray(sample, dtype=np.float64).reshape(-1)
        quantile_function(sample)  # validates
        return values[rng.integers(0, values.size, n)]
    q = quantile if quantile is not None else quantile_function(sample, edges, weights)
    return rng.permutation(q((np.arange(n) + 0.5) / n))


def count_for_density(density, volume, radii_sample) -> int:
    """N = round(p·V / v̄), v̄ = mean of (4/3)·π·r³ over the sample: the count giving fraction p."""
    r = np.asarray(radii_sample, dtype=np.float64)
    v = float(np.mean(4.0 / 3.0 * math.pi * r**3))
    return max(1, int(round(float(density) * float(volume) / v)))


def _half_spacings(k, length, periodic, r_max):
    h = np.empty(3)
    for d in range(3):
        if periodic[d]:
            h[d] = length[d] / (2 * k[d])
        else:
            h[d] = (length[d] - 2.0 * r_max) / (2 * k[d] - 1)
    return h


def _site_distance(h, k, periodic):
    """Smallest distance between two sites of the distorted FCC lattice."""
    pairs = [math.hypot(h[a], h[b]) for a, b in ((0, 1), (1, 2), (0, 2))]
    # two planes per axis only: a periodic axis with k = 1 has its second
    # neighbour at 2h = L, the site's own image (not a pair)
    single = [2.0 * h[d] for d in range(3) if not (periodic[d] and k[d] == 1)]
    return min(pairs + single)


def lattice_cells(n, lo, hi, periodic, r_max):
    """Cells (k_x, k_y, k_z) and the smallest site distance δ of the implantation (module docstring)."""
    length = np.asarray(hi, float) - np.asarray(lo, float)
    periodic = np.asarray(periodic, bool)
    inner = np.where(periodic, length, length - 2.0 * r_max)
    if np.any(inner <= 0):
        raise InputError(f"the box {length.tolist()} is too small for spheres of radius {r_max:g} inside walls")
    a0 = (4.0 * float(np.prod(inner)) / n) ** (1.0 / 3.0)
    ranges = []
    for d in range(3):
        c = inner[d] / a0
        ranges.append(range(max(1, int(math.floor(c)) - 2), int(math.ceil(c)) + 3))
    best = None
    for k in itertools.product(*ranges):
        if 4 * k[0] * k[1] * k[2] < n:
            continue
        if any(not periodic[d] and inner[d] <= 0 for d in range(3)):
            continue
        h = _half_spacings(k, length, periodic, r_max)
        delta = _site_distance(h, k, periodic)
        key = (delta, -k[0] * k[1] * k[2])
        if best is None or key > best[0]:
            best = (key, k, delta)
    if best is None:
        raise InputError(f"no lattice of the box {length.tolist()} holds {n} sites")
    return best[1], best[2]


def implant(radii, lo, hi, periodic, seed=0, container=None) -> Packing:
    """Spheres of the given radii on random sites of an FCC-like lattice filling the box.

    Parameters
    ----------
    radii : array_like (N,)
        Radii (length units); N ≥ 1.
    lo, hi : array_like (3,)
        Box corners.
    periodic : array_like of 3 bool
    seed : int
        Seed of the choice of sites and of the assignment of radii.
    container : Container, optional
        Keep only the sites where a sphere of radius r_max lies wholly inside
        it (default: the box).

    Returns
    -------
    Packing
        Overlap-free, inside the walls of closed axes and the container.

    Raises
    ------
    InputError
        When the lattice cannot hold N spheres of radius r_max apart
        (δ < 2·r_max).
    """
    radii = np.asarray(radii, dtype=np.float64).reshape(-1)
    if radii.size == 0 or not np.all(np.isfinite(radii)) or np.any(radii <= 0):
        raise InputError("implant needs at least one radius, all finite and > 0")
    lo = np.asarray(lo, dtype=np.float64)
    hi = np.asarray(hi, dtype=np.float64)
    periodic = np.asarray(periodic, dtype=bool)
    n = radii.size
    r_max = float(radii.max())
    container = _container(container, lo, hi, periodic)
    sites, delta = _sites(n, lo, hi, periodic, r_max, container)
    if delta < 2.0 * r_max:
        volume = float(np.prod(hi - lo))
        p = float(np.sum(4.0 / 3.0 * math.pi * radii**3)) / volume
        raise InputError(
            f"{n} spheres (p = {p:.4f}, r_max = {r_max:g}) do not fit apart on a lattice of this box "
            f"(smallest site distance {delta:.4g} < 2 r_max = {2 * r_max:g}); lower the density or the largest radius")
    rng = np.random.Generator(np.random.PCG64(seed))
    chosen = np.sort(rng.choice(len(sites), size=n, replace=False))
    return Packing(sites[chosen], rng.permutation(radii), lo, hi, periodic)


def _container(container, lo, hi, periodic):
    container = Container() if container is None else container
    if not isinstance(container, Container):
        raise InputError(f"container must be a Container, got {type(container).__name__}")
    container.check_box(lo, hi, periodic)
    return container


def _sites(n, lo, hi, periodic, r_max, container):
    """(sites inside the container, smallest site distance δ) of the lattice with at least n of them."""
    want = n
    for _ in range(60):
        k, delta = lattice_cells(want, lo, hi, periodic, r_max)
        sites = _lattice_sites(k, lo, hi, periodic, r_max)
        sites = sites[container.inside(sites, np.full(len(sites), r_max))]
        if len(sites) >= n:
            return sites, delta
        want = max(want + 1, int(math.ceil(want * 1.02 * n / max(len(sites), 1))))
    raise InputError(f"no lattice of the box puts {n} sites inside the {container.describe()} container")


def _lattice_sites(k, lo, hi, periodic, r_max):
    h = _half_spacings(k, hi - lo, periodic, r_max)
    axes = []
    for d in range(3):
        j = np.arange(2 * k[d])
        axes.append(lo[d] + (j + 0.5) * h[d] if periodic[d] else lo[d] + r_max + j * h[d])
    J = np.stack(np.meshgrid(*[np.arange(2 * k[d]) for d in range(3)], indexing="ij"), axis=-1).reshape(-1, 3)
    J = J[J.sum(axis=1) % 2 == 0]
    sites = np.column_stack([axes[d][J[:, d]] for d in range(3)])
    if not periodic.all():
        closed = ~periodic
        sites[:, closed] = np.clip(sites[:, closed], lo[closed] + r_max, hi[closed] - r_max)
    return sites


def random_implant(radii, lo, hi, periodic, seed=0, container=None, attempts=20000) -> Packing:
    """Spheres of the given radii placed by random sequential addition, largest first (module docstring).

    Parameters
    ----------
    radii : array_like (N,)
        Radii (length units), N ≥ 1.
    lo, hi, periodic
        The box (walls on closed axes).
    seed : int
        Seed of ``np.random.Generator(np.random.PCG64(seed))`` (positions).
    container : Container, optional
        Every sphere wholly inside it (default: the box).
    attempts : int
        Positions tried per sphere before giving up.

    Returns
    -------
    Packing
        Overlap-free, in the given radius order (not sorted).

    Raises
    ------
    InputError
        When a sphere finds no room in ``attempts`` positions (too dense).
    """
    radii = np.asarray(radii, dtype=np.float64).reshape(-1)
    if radii.size == 0 or not np.all(np.isfinite(radii)) or np.any(radii <= 0):
        raise InputError("random_implant needs at least one radius, all finite and > 0")
    if isinstance(attempts, bool) or int(attempts) != attempts or attempts < 1:
        raise InputError(f"attempts must be a positive integer, got {attempts!r}")
    lo = np.asarray(lo, dtype=np.float64)
    hi = np.asarray(hi, dtype=np.float64)
    periodic = np.asarray(periodic, dtype=bool)
    container = _container(container, lo, hi, periodic)
    r_max = float(radii.max())
    length = hi - lo
    room = np.where(periodic, length, length - 2.0 * r_max)
    if np.any(room < 0) or (not container.is_box and r_max > container.radius):
        raise InputError(f"a sphere of radius {r_max:g} does not fit in the {container.describe()} container "
                         f"of the box {length.tolist()}")
    order = np.argsort(-radii, kind="stable")
    ncell = np.maximum(1, np.floor(length / (2.0 * r_max))).astype(np.int64)
    ncell = np.minimum(ncell, max(1, int(round((16 * radii.size) ** (1 / 3)))))
    rng = np.random.Generator(np.random.PCG64(seed))
    centres, placed = random_fill(rng, radii[order], lo, hi, periodic, container.kernel_row(), ncell, int(attempts))
    if placed < radii.size:
        volume = container.volume(lo, hi)
        p = float(np.sum(4.0 / 3.0 * math.pi * radii**3)) / volume
        raise InputError(f"random implantation of {radii.size} spheres (p = {p:.4f} in the {container.describe()} "
                         f"container) found no room for sphere {placed + 1} (radius {radii[order][placed]:g}) "
                         f"in {attempts} positions; lower the density")
    out = np.empty_like(centres)
    out[order] = centres
    return Packing(out, radii, lo, hi, periodic)
