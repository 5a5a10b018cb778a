r"""Two-point functions of sphere packings: B(h), the covariance C(h), and C_c.

Exact computation from the sphere centres (no voxels), Delarue & Jeulin step 4.

Definitions (A_i the sphere i, A = ∪ A_i, x uniform in the observation region):

* B(h) = P{x ∈ A_i, x + h ∈ A_j, i ≠ j}, the "different spheres" function,
* C(h) = P{x ∈ A, x + h ∈ A}, the covariance.

With the lens volume V(d; r_i, r_j) = ``|S(0, r_i) ∩ S(d·e, r_j)|`` of two spheres
at centre distance d,

.. math::

    B(\mathbf h) = \frac1{|W|}\sum_i\sum_{j\ne i}
        V(|\mathbf c_j - \mathbf c_i - \mathbf h|;\, r_i, r_j),\qquad
    C(\mathbf h) = B(\mathbf h) + \frac1{|W|}\sum_i V(|\mathbf h|;\, r_i, r_i),

because ∫ 1{x ∈ A_i}·1{x + h ∈ A_j} dx = ``|A_i ∩ (A_j − h)|``. In a periodic box
W the sums run over every periodic image of c_j (the torus is the sample);
the images of sphere i itself go to C, not to B. Hence B → p² at large h and
C(0) = p (for non-overlapping spheres; in general C(0) = p + B(0)). When spheres overlap (measured data), C counts a doubly covered
point twice: it is then the covariance of Σ_i 1_{A_i}, which exceeds that of A
by at most 2·(overlap volume fraction).

Lens volume (σ = r_i + r_j, δ = ``|r_i − r_j|``)::

    V(d) = 0                                         d ≥ σ
    V(d) = (4/3)·π·min(r_i, r_j)³                    d ≤ δ
    V(d) = π·(σ − d)²·(d² + 2σd − 3δ²) / (12·d)      δ < d < σ

(equal radii R: V(d) = (4/3)πR³·(1 − 3d/(4R) + d³/(16R³))).

Orientation average ("iso"). For a pair at distance r = ``|d|`` and ω uniform on
the unit sphere, ``|d − hω|²`` = r² + h² − 2rh·μ with μ = cos θ uniform on
[−1, 1], so s ds = −rh dμ and

.. math::

    \langle V(|\mathbf d - h\boldsymbol\omega|)\rangle_\omega
      = \frac{1}{2rh}\int_{|r-h|}^{r+h} V(s)\,s\,ds
      = \frac{G(r+h) - G(|r-h|)}{2rh},\qquad G(s)=\int_0^s V(t)\,t\,dt,

a closed form because V(t)·t = (π/12)(σ − t)²(t² + 2σt − 3δ²) is a
polynomial on δ < t < σ:
G(s) = (2π/3)·m³·s² for s ≤ δ (m = min radius), and
G(s) = G(δ) + (π/12)·[Q(s) − Q(δ)] for δ < s ≤ σ, G(s) = G(σ) beyond, with
Q(s) = s⁵/5 − (σ² + δ²)s³ + (σ³ + 3σδ²)s² − 3σ²δ²s. B_iso(h) is then the
sum of this over the pair distances (the pair-distance distribution), and
C_iso(h) = B_iso(h) + (1/``|W|``)·Σ_i V(h; r_i, r_i).

Non-periodic data (edge correction, *centre-based minus-sampling*). Only
spheres i whose centre lies in the inner region W⊖ = W eroded by
h_max + 2·r_max enter the sum over i; every j (anywhere) enters the sum over
j, and the normaliser is ``|W⊖|``. Every j that can contribute lies within
h_max + 2·r_max of c_i, hence inside the observed region W, so nothing is
missed; and by Campbell's theorem for a stationary particle process
E[Σ_{c_i ∈ W⊖} f_i] = ``|W⊖|``·(B or C), so the estimator is unbiased. The
density reported with it is p = Σ_{c_i ∈ W⊖} (4/3)πr_i³ / ``|W⊖|``, so that
C(0) = p still holds. W is the packing box, a ball, or a voxel mask
(:class:`MaskRegion`, e.g. the field of view of the tomogram the spheres come
from), eroded on the voxel grid with one voxel diagonal to spare.

Units: h, dh, h_max, radii in the packing's length unit; B, C, p and C_c are
dimensionless.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from morphopack.analysis.resources import check_memory
from morphopack.packing.errors import InputError
from morphopack.packing.masks import erode as erode_mask
from morphopack.packing.masks import voxel_index

from . import _twopoint_kernel as _k

AXES = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0)}
ISO = "iso"


# --------------------------------------------------------------------------- lens volumes


def lens_volume(d, r1, r2):
    """Volume of the intersection of two spheres (vectorised over d, r1, r2).

    Parameters
    ----------
    d : array_like
        Centre distances ≥ 0 (length units).
    r1, r2 : array_like
        Radii > 0 (length units), broadcast against ``d``.

    Returns
    -------
    ndarray
        V(d) (length units cubed): 0 for d ≥ r1 + r2, (4/3)π·min(r1, r2)³ for
        d ≤ ``|r1 − r2|``, else π(σ − d)²(d² + 2σd − 3δ²)/(12d) with σ = r1 + r2,
        δ = ``|r1 − r2|``.
    """
    d, r1, r2 = np.broadcast_arrays(np.asarray(d, float), np.asarray(r1, float), np.asarray(r2, float))
    sig = r1 + r2
    dl = np.abs(r1 - r2)
    inner = 4.0 / 3.0 * np.pi * np.minimum(r1, r2) ** 3
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        lens = np.pi * (sig - d) ** 2 * (d + 2 * sig - 3 * dl * (dl / d)) / 12
    return np.where(d >= sig, 0.0, np.where(d <= dl, inner, lens))


def lens_volume_iso(r, h, r1, r2):
    """Orientation average ⟨V(``|d − h·ω|``)⟩ over unit vectors ω for ``|d|`` = r (vectorised).

    Closed form (G(r + h) − G(``|r − h|``)) / (2rh) with G(s) = ∫_0^s V(t)·t dt
    (module docstring); V(r) at h = 0 and V(h) at r = 0; for min(r, h) < σ/20
    the integral of V(s)·s is taken piecewise by exact Gauss–Legendre instead
    (no cancellation). Length units cubed.
    """
    r, h, r1, r2 = np.broadcast_arrays(*(np.asarray(a, float) for a in (r, h, r1, r2)))
    flat = [np.array(a, dtype=np.float64).ravel() for a in (r, h, r1, r2)]
    return _k.lens_iso_array(*flat).reshape(r.shape)


# --------------------------------------------------------------------------- regions


@dataclass(frozen=True)
class BoxRegion:
    """Axis-aligned box [lo, hi] where every sphere centre is recorded (length units)."""

    lo: tuple
    hi: tuple

    def eroded(self, margin, periodic, box_lo, box_hi):
        """Eroded by ``margin`` on the non-periodic axes; the packing box [box_lo, box_hi] on the others."""
        lo = np.where(periodic, box_lo, np.array(self.lo, float) + margin)
        hi = np.where(periodic, box_hi, np.array(self.hi, float) - margin)
        return BoxRegion(tuple(lo.tolist()), tuple(hi.tolist()))

    def volume(self):
        return float(np.prod(np.clip(np.array(self.hi) - np.array(self.lo), 0.0, None)))

    def contains(self, points):
        return np.all((points >= np.array(self.lo)) & (points <= np.array(self.hi)), axis=1)

    def describe(self):
        return f"box lo={_fmt(self.lo)} hi={_fmt(self.hi)}"


@dataclass(frozen=True)
class BallRegion:
    """Ball (centre, radius) where every sphere centre is recorded (length units)."""

    centre: tuple
    radius: float

    def eroded(self, margin, periodic, box_lo=None, box_hi=None):
        """Concentric ball of radius − margin (no periodic axis allowed)."""
        if np.any(periodic):
            raise InputError("a ball region needs a packing with no periodic axis")
        return BallRegion(self.centre, self.radius - margin)

    def volume(self):
        return 4.0 / 3.0 * math.pi * max(self.radius, 0.0) ** 3

    def contains(self, points):
        return np.linalg.norm(points - np.array(self.centre), axis=1) <= self.radius

    def describe(self):
        return f"ball centre={_fmt(self.centre)} radius={self.radius:.6g}"


@dataclass(frozen=True, eq=False)
class MaskRegion:
    """A voxel mask (``analysis.images.VoxelImage`` of bool) where every sphere centre is recorded.

    The observed region W is the union of the mask's voxels, in the
    packing's coordinates (e.g. the cylindrical field of view of the
    tomogram the spheres were segmented from, :mod:`analysis.masks`).
    """

    mask: object

    def eroded(self, margin, periodic, box_lo=None, box_hi=None):
        """The mask voxels whose centre is at least margin + ``|v|`` from every voxel outside it or the image.

        ``|v|`` is the voxel diagonal: any point of a kept voxel is then at
        least ``margin`` from the outside (the distance transform is measured
        between voxel centres), so W⊖ ⊂ W eroded by ``margin``. No periodic
        axis allowed.
        """
        if np.any(periodic):
            raise InputError("a mask region needs a packing with no periodic axis")
        return MaskRegion(self.mask.with_data(erode_mask(self.mask.data, self.mask.voxel_size, margin)))

    def volume(self):
        return float(np.count_nonzero(self.mask.data) * np.prod(self.mask.voxel_size))

    def contains(self, points):
        mask = self.mask
        index = voxel_index(points, mask.origin, mask.voxel_size)
        ok = np.all((index >= 0) & (index < mask.shape_xyz), axis=1)
        inside = np.zeros(len(index), bool)
        i, j, k = index[ok].T
        inside[ok] = np.asarray(mask.data)[k, j, i]
        return inside

    def describe(self):
        mask = self.mask
        return (f"mask of {int(np.count_nonzero(mask.data))} voxels (voxel {_fmt(mask.voxel_size)}, "
                f"image {_fmt(mask.lo)}–{_fmt(mask.hi)})")


def _fmt(values):
    return "(" + ", ".join(f"{v:.6g}" for v in values) + ")"


def auto_ball_region(packing) -> BallRegion:
    """Ball for data filling a roughly spherical region (e.g. the Finney packing).

    Centre: the centroid of the sphere centres. Radius: the largest distance
    of a centre from it minus the mean radius (the outermost, ragged layer of
    centres is left out of the region where the data count as complete).
    """
    if packing.n == 0:
        raise InputError("cannot fit a ball region to an empty packing")
    centre = packing.centres.mean(axis=0)
    radius = float(np.linalg.norm(packing.centres - centre, axis=1).max() - packing.radii.mean())
    return BallRegion(tuple(centre.tolist()), radius)


def resolve_region(packing, region):
    """The observed region: None/"box" → packing box, "ball" → auto_ball_region, a mask image → MaskRegion, or the region given."""
    if region is None:
        return BoxRegion(tuple(packing.lo.tolist()), tuple(packing.hi.tolist()))
    if isinstance(region, str):
        if region == "ball":
            return auto_ball_region(packing)
        if region == "box":
            return resolve_region(packing, None)
        raise InputError(f"unknown region {region!r}; use 'box', 'ball', a BoxRegion or a BallRegion")
    if isinstance(region, (BoxRegion, BallRegion, MaskRegion)):
        return region
    if hasattr(region, "data") and hasattr(region, "voxel_size"):  # a VoxelImage mask
        return MaskRegion(region.with_data(np.asarray(region.data) != 0))
    raise InputError(f"region must be None, 'box', 'ball', BoxRegion, BallRegion or a mask image, got {region!r}")


# --------------------------------------------------------------------------- result


@dataclass
class TwoPointFunctions:
    """Two-point functions on a grid of lags.

    Attributes
    ----------
    h : ndarray (K,)
        Lags h_k = k·dh, 0 ≤ h ≤ h_max (length units).
    B, C : dict of str → ndarray (K,)
        B(h) and C(h) per direction name ("x", "y", "z", "iso", or
        "a:b:c" for a user vector, normalised), dimensionless.
    density : float
        p used in the estimator, Σ (4/3)πr_i³ / ``|W|`` over the spheres i used
        (the inner region under minus-sampling); C(0) = p + B(0), and
        B(0) = 0 unless spheres overlap.
    radius : float
        Mean sphere radius R (length units), the scale of C_c.
    edge_correction : str
        "none (periodic on all axes)" or a description of the minus-sampling
        region.
    directions : dict of str → tuple
        Unit vector of each direction (None for "iso").
    volume : float
        Normalising volume ``|W|`` or ``|W⊖|`` (length units cubed).
    n_used : int
        Number of spheres i in the sum over i.
    """

    h: np.ndarray
    B: dict
    C: dict
    density: float
    radius: float
    edge_correction: str
    directions: dict = field(default_factory=dict)
    volume: float = float("nan")
    n_used: int = 0

    def names(self):
        """Direction names in order."""
        return list(self.B)


def direction_vector(direction):
    """(name, unit vector or None) for "x", "y", "z", "iso" or a 3-vector."""
    if isinstance(direction, str):
        key = direction.strip().lower()
        if key in AXES:
            return key, np.array(AXES[key])
        if key == ISO:
            return ISO, None
        parts = key.replace(",", ":").split(":")
        if len(parts) == 3:
            try:
                return direction_vector(tuple(float(p) for p in parts))
            except ValueError:
                pass
        raise InputError(f"unknown direction {direction!r}; use x, y, z, iso or a vector such as 1:1:0")
    vector = np.asarray(direction, float).reshape(-1)
    if vector.shape != (3,) or not np.all(np.isfinite(vector)) or not np.any(vector):
        raise InputError(f"a direction vector needs 3 finite components, not all zero; got {direction!r}")
    name = ":".join(f"{v:g}" for v in vector)
    return name, vector / np.linalg.norm(vector)


def _cells(packing, target, use):
    """Kernel arguments with the spheres sorted by cell (memory locality of the neighbour loops).

    Cells of edge ≈ ``target`` (at most max(64, 8N) cells). Returns the tuple
    (centres, radii, lo, size, periodic, ncell, start, items, use) of the
    kernels, in cell order (items is then the identity).
    """
    size = packing.box_size
    limit = max(64, 8 * packing.n)
    with np.errstate(over="ignore"):
        ncell = np.clip(np.floor(size / target), 1, limit).astype(np.int64)
    while np.prod(ncell.astype(float)) > limit:
        ncell = np.maximum(1, ncell // 2)
    start, items = _k.build_cells(packing.centres, packing.lo, size, ncell)
    return (np.ascontiguousarray(packing.centres[items]), np.ascontiguousarray(packing.radii[items]), packing.lo,
            size, packing.periodic, ncell, start, np.arange(packing.n, dtype=np.int64),
            np.ascontiguousarray(use[items]))


def check_work(packing, args, h_max, nh, directions) -> None:
    """Refuse lag counts and neighbour searches too large for memory, with the estimate, before a kernel runs.

    The lag arrays hold ``nh`` float64 values per direction and function; a
    sphere's search visits the cells within h_max + 2·r_max of it, Π_a
    (2·reach_a/width_a + 2) of them (16 bytes of buffer each), and on a
    periodic axis as many images of the box as the reach covers.
    """
    check_memory(16.0 * nh * directions, f"two-point functions with {nh:.3g} lags (h_max = {h_max:g})")
    size, ncell = args[3], args[5]
    reach = h_max + 4.0 * float(packing.radii.max())
    cells = math.prod(2.0 * reach / (float(s) / float(c)) + 2.0 for s, c in zip(size, ncell))
    check_memory(32.0 * cells, f"two-point functions with h_max = {h_max:g}: {cells:.3g} neighbour cells per "
                 f"sphere in a box of {size.tolist()}")


def _self_term(packing, use, h, vector):
    """Σ_{i: use} Σ_images V(``|h·u − n·L|``; r_i, r_i) (or its orientation average for vector=None)."""
    radii = packing.radii[use]
    if radii.size == 0:
        return np.zeros_like(h)
    values, counts = np.unique(radii, return_counts=True)
    size = packing.box_size
    reach = h[-1] + 2.0 * values.max()
    ranges = [range(-int(math.ceil(reach / size[a])), int(math.ceil(reach / size[a])) + 1)
              if packing.periodic[a] else range(0, 1) for a in range(3)]
    total = np.zeros_like(h)
    for nx in ranges[0]:
        for ny in ranges[1]:
            for nz in ranges[2]:
                shift = np.array([nx, ny, nz]) * size
                for r, c in zip(values, counts):
                    if vector is None:
                        total += c * lens_volume_iso(np.linalg.norm(shift), h, r, r)
                    else:
                        total += c * lens_volume(np.linalg.norm(h[:, None] * vector - shift, axis=1), r, r)
    return total


def _default_steps(packing, h_max, dh):
    if packing.n == 0:
        raise InputError("two-point functions need at least one sphere")
    radius = float(packing.radii.mean())
    h_max = 10.0 * radius if h_max is None else float(h_max)
    dh = radius / 20.0 if dh is None else float(dh)
    if not (dh > 0 and math.isfinite(dh)):
        raise InputError(f"dh must be positive, got {dh!r}")
    if not (h_max >= 0 and math.isfinite(h_max)):
        raise InputError(f"h_max must be ≥ 0, got {h_max!r}")
    nh = int(math.floor(h_max / dh + 1e-9)) + 1
    return radius, dh, nh


def two_point_functions(packing, directions=("x", "y", "z", "iso"), h_max=None, dh=None, region=None):
    """Exact B(h) and C(h) from the sphere centres (module docstring for formulas).

    Parameters
    ----------
    packing : packing.Packing
        Spheres; periodic axes use every periodic image.
    directions : sequence
        Any of "x", "y", "z", "iso" (orientation average), a unit-vector
        string "a:b:c", or a 3-tuple (normalised here).
    h_max : float, optional
        Largest lag (default 10·R, R the mean radius; length units).
    dh : float, optional
        Lag step (default R/20). Lags are k·dh, k = 0 … ⌊h_max/dh⌋.
    region : None, "box", "ball", BoxRegion, BallRegion, MaskRegion or a mask VoxelImage
        Where centres are completely recorded, used only when an axis is not
        periodic: minus-sampling keeps the spheres i whose centre lies in the
        region eroded by h_max + 2·r_max (on the non-periodic axes). None or
        "box": the packing box; "ball": :func:`auto_ball_region`; a mask:
        the support of the data (e.g. a tomogram's field of view), eroded
        on the voxel grid (:meth:`MaskRegion.eroded`).

    Returns
    -------
    TwoPointFunctions

    Raises
    ------
    InputError
        For an unknown direction, bad steps, or an empty inner region.
    """
    radius, dh, nh = _default_steps(packing, h_max, dh)
    h = dh * np.arange(nh)
    if isinstance(directions, str):
        directions = [d for d in directions.split(",") if d.strip()]
    resolved = {}
    for direction in directions:
        name, vector = direction_vector(direction)
        resolved[name] = vector
    if not resolved:
        raise InputError("no direction requested")
    r_max = float(packing.radii.max())

    if np.all(packing.periodic):
        if region is not None and not (isinstance(region, str) and region == "box"):
            raise InputError("a region (minus-sampling) applies only to packings with a non-periodic axis")
        use = np.ones(packing.n, bool)
        volume = packing.volume
        density = packing.volume_fraction
        edge = "none (periodic on all axes)"
    else:
        margin = h[-1] + 2.0 * r_max
        observed = resolve_region(packing, region)
        inner = observed.eroded(margin, packing.periodic, packing.lo, packing.hi)
        volume = inner.volume()
        use = inner.contains(packing.centres) if volume > 0 else np.zeros(packing.n, bool)
        if volume <= 0 or not np.any(use):
            raise InputError(
                f"minus-sampling: the {observed.describe()} eroded by h_max + 2 r_max = {margin:.6g} "
                f"holds no sphere centre; lower --hmax"
            )
        density = float(4.0 / 3.0 * np.pi * np.sum(packing.radii[use] ** 3) / volume)
        closed = "".join(a for a, p in zip("xyz", packing.periodic) if not p)
        edge = (
            f"minus-sampling (centre-based): spheres with centre in the {observed.describe()} eroded by "
            f"h_max + 2 r_max = {margin:.6g} along {closed} ({inner.describe()}, volume {volume:.6g}, "
            f"{int(use.sum())} of {packing.n} spheres); all spheres as partners"
        )

    args = _cells(packing, radius, use)
    equal = bool(np.all(packing.radii == packing.radii[0]))
    if ISO in resolved:
        args_iso = _cells(packing, 2.0 * radius, use)
    check_work(packing, args if ISO not in resolved else args_iso, h[-1], nh, len(resolved))
    B, C = {}, {}
    for name, vector in resolved.items():
        if vector is None:
            pair = _k.isotropic(*args_iso, dh, nh, equal)
        else:
            pair = _k.directional(*args, np.ascontiguousarray(vector), dh, nh)
        B[name] = pair / volume
        C[name] = B[name] + _self_term(packing, use, h, vector) / volume
    return TwoPointFunctions(
        h=h, B=B, C=C, density=density, radius=radius, edge_correction=edge,
        directions={k: (None if v is None else tuple(v.tolist())) for k, v in resolved.items()},
        volume=volume, n_used=int(use.sum()),
    )


# --------------------------------------------------------------------------- convergence criterion


def convergence_criterion(h, B, density, radius) -> float:
    r"""Dimensionless convergence criterion C_c of B(h) (:ref:`method-cc`).

    .. math::

        C_c = \frac{\int_{2R}^{10R} (10R - h)\,(B(h) - p^2)^2\,dh}
                   {p^2 (1-p)^2 \int_{2R}^{10R} (10R - h)\,dh},
        \qquad \int_{2R}^{10R}(10R-h)\,dh = 32R^2.

    The numerator is the trapezoidal rule on the given lags inside
    [2R, 10R], with B linearly interpolated at 2R and 10R. It is evaluated
    as the integral of (10R − h)·((B − p²)/(p(1 − p)))² so that no underflow
    or division by zero occurs for tiny p.

    Parameters
    ----------
    h, B : array_like
        Lags (increasing, length units, must reach 10R) and B(h).
    density : float
        p (0 < p < 1).
    radius : float
        R (length units).
    """
    h = np.asarray(h, float)
    B = np.asarray(B, float)
    if h.shape != B.shape or h.ndim != 1 or h.size < 2:
        raise InputError("convergence_criterion needs 1D arrays h and B of the same length ≥ 2")
    if not (0.0 < density < 1.0):
        raise InputError(f"convergence_criterion needs 0 < p < 1, got {density!r}")
    if not (np.isfinite(radius) and radius > 0):
        raise InputError(f"convergence_criterion needs a positive finite radius R, got {radius!r}")
    a, b = 2.0 * radius, 10.0 * radius
    if h[0] > a + 1e-9 * radius or h[-1] < b - 1e-9 * radius:
        raise InputError(f"convergence_criterion needs lags covering [2R, 10R] = [{a:g}, {b:g}], got [{h[0]:g}, {h[-1]:g}]")
    inside = (h > a) & (h < b)
    grid = np.concatenate([[a], h[inside], [b]])
    values = np.interp(grid, h, B)
    scaled = (values - density**2) / density / (1.0 - density)
    integrand = (b - grid) * scaled**2
    numerator = float(np.sum(0.5 * (integrand[1:] + integrand[:-1]) * np.diff(grid)))
    return numerator / (0.5 * (b - a) ** 2)


def convergence_criteria(tp: TwoPointFunctions) -> dict:
    """C_c per direction of ``tp`` and "mean".

    "mean" is the mean over the non-"iso" directions (x, y, z, vectors) when
    there are any — the paper averages the axes — else the "iso" value.
    """
    result = {name: convergence_criterion(tp.h, values, tp.density, tp.radius) for name, values in tp.B.items()}
    axes = [v for k, v in result.items() if k != ISO]
    result["mean"] = float(np.mean(axes)) if axes else result[ISO]
    return result


# --------------------------------------------------------------------------- FFT covariance of images


@dataclass
class ImageCovariance:
    """Covariance C at integer voxel lags, on the lag grid of the FFT.

    Arrays follow the image convention of :mod:`analysis.images`: index
    (k, j, i) = (z, y, x). ``values[kz mod m_z, ky mod m_y, kx mod m_x]`` is
    C at the lag (kx·v_x, ky·v_y, kz·v_z), negative lags at the end of each
    axis (numpy FFT order): m = n entries on a periodic axis of n voxels; on
    a non-periodic one m ≥ 2n − 1 (the FFT length), lags −(n−1) … n−1 are
    valid and the entries between them (``|lag|`` ≥ n, no voxel pair) are 0.

    Attributes
    ----------
    values : ndarray (z, y, x)
    voxel_size : tuple (v_x, v_y, v_z), length units
    periodic : tuple of bool (x, y, z)
    image_shape : tuple (n_z, n_y, n_x)
    pairs : ndarray (z, y, x) or None
        With a mask: the number of voxel pairs x, x + k both inside it
        (the estimator's denominator; ``values`` is NaN where it is < ½).
    """

    values: np.ndarray
    voxel_size: tuple
    periodic: tuple
    image_shape: tuple
    pairs: np.ndarray | None = None


def _xyz_flags(value, what):
    flags = np.broadcast_to(np.asarray(value), (3,))
    if what == "periodic":
        return tuple(bool(f) for f in flags)
    flags = flags.astype(float)
    if not np.all(np.isfinite(flags) & (flags > 0)):
        raise InputError(f"voxel_size must be positive, got {value!r}")
    return tuple(float(f) for f in flags)


def _autocorrelation(data, padded, dtype, workers):
    """Σ_x f(x)·f(x + k) for every lag k of the padded grid: IFFT(``|FFT(f)|²``), ``|F|²`` formed in place."""
    from scipy import fft

    grid = np.zeros(padded, dtype)
    grid[: data.shape[0], : data.shape[1], : data.shape[2]] = data
    spectrum = fft.rfftn(grid, overwrite_x=True, workers=workers)
    del grid
    for start in range(0, spectrum.shape[0], 16):  # |F|² in place, small temporaries
        block = spectrum[start : start + 16]
        np.multiply(block, block.conj(), out=block)
    return fft.irfftn(spectrum, s=padded, overwrite_x=True, workers=workers)


def covariance_fft(image, periodic=None, voxel_size=1.0, dtype=np.float64, workers=-1, binary=True,
                   mask=None) -> ImageCovariance:
    r"""Covariance C(h) = P{x ∈ X, x + h ∈ X} of a 3D binary image, by FFT.

    Periodic axes wrap around; non-periodic axes are zero-padded to at least
    2n − 1 voxels (no wrap-around; the next fast FFT length, e.g. 512 for
    n = 256) and the correlation is divided by the number of voxel pairs
    inside the image (minus-sampling on the voxel grid). ``|FFT|²`` is formed in
    place; peak memory about two padded arrays (float64 256³ open: ~2 GB):

    .. math::

        C(\mathbf k) = \frac{\sum_{\mathbf x} I(\mathbf x)\,I(\mathbf x + \mathbf k)}
                          {\prod_{a\,\mathrm{periodic}} n_a
                           \prod_{a\,\mathrm{open}} (n_a - |k_a|)},
        \qquad \sum_{\mathbf x} I(\mathbf x) I(\mathbf x + \mathbf k)
        = \mathrm{IFFT}\big(|\mathrm{FFT}(I)|^2\big)(\mathbf k).

    With a ``mask`` M of the observed support (e.g. the cylindrical field of
    view of a tomogram, :mod:`analysis.masks`) the pairs counted are those
    with both voxels inside it, the standard unbiased (minus-sampling)
    estimator for a support of any shape:

    .. math::

        C(\mathbf k) = \frac{\sum_{\mathbf x} (IM)(\mathbf x)\,(IM)(\mathbf x + \mathbf k)}
                          {\sum_{\mathbf x} M(\mathbf x)\,M(\mathbf x + \mathbf k)},

    both correlations by FFT (twice the work of the unmasked one); NaN at
    lags with no pair. Without a mask the denominator is the product above (M = 1).

    Parameters
    ----------
    image : array_like (z, y, x), or an :class:`analysis.images.VoxelImage`
        Nonzero = phase X. A VoxelImage brings its voxel size and periodic
        flags (the arguments are then ignored).
    periodic : bool or 3 bools (x, y, z), optional
        Default: True without a mask, False with one.
    voxel_size : float or 3 floats (v_x, v_y, v_z)
        Voxel edges (length units); lags are k·v.
    dtype : np.float32 or np.float64
        Precision of the real FFT: float32 halves the memory (relative
        error ~1e-6 of C), float64 by default.
    workers : int
        scipy.fft workers (−1: all cores).
    binary : bool
        True: I = 1 where the image is nonzero. False: I = the voxel values
        (e.g. a partial-volume occupancy in [0, 1]), giving E[I(x)·I(x + k)].
    mask : array_like of bool (z, y, x) or VoxelImage, optional
        Observed support, the image's shape; nonzero = inside.

    Returns
    -------
    ImageCovariance
        With a mask, :attr:`ImageCovariance.pairs` holds the denominator.

    References
    ----------
    J. Serra, *Image Analysis and Mathematical Morphology* (Academic Press,
    1982, ISBN 0-12-637240-3), ch. 9 (covariance, minus-sampling).
    """
    from scipy import fft

    if hasattr(image, "data") and hasattr(image, "voxel_size"):
        periodic, voxel_size, image = image.periodic, image.voxel_size, image.data
    image = np.asarray(image)
    if image.ndim != 3:
        raise InputError(f"covariance_fft needs a 3D image, got {image.ndim} dimensions")
    dtype = np.dtype(dtype)
    if dtype not in (np.float32, np.float64):
        raise InputError("covariance_fft dtype must be float32 or float64")
    if mask is not None:
        mask = np.asarray(getattr(mask, "data", mask)) != 0
        if mask.shape != image.shape:
            raise InputError(f"covariance_fft: mask of shape {mask.shape} does not match the image {image.shape}")
        if not mask.any():
            raise InputError("covariance_fft: the mask holds no voxel")
    flags = _xyz_flags(mask is None if periodic is None else periodic, "periodic")
    voxel = _xyz_flags(voxel_size, "voxel_size")
    shape = image.shape
    wrap = flags[::-1]  # array axes are (z, y, x)
    # open axes: any FFT length m ≥ 2n − 1 avoids wrap-around; take a fast one (512 for n = 256)
    padded = tuple(n if w else fft.next_fast_len(2 * n - 1, real=True) for n, w in zip(shape, wrap))
    data = (image != 0) if binary else image
    if mask is not None:
        values = _autocorrelation(np.where(mask, data, 0), padded, dtype, workers)
        pairs = np.rint(_autocorrelation(mask, padded, dtype, workers))
        with np.errstate(invalid="ignore", divide="ignore"):
            values = np.where(pairs >= 0.5, values / pairs, np.nan)
        return ImageCovariance(values.astype(dtype, copy=False), voxel, flags, tuple(shape), pairs)
    values = _autocorrelation(data, padded, dtype, workers)
    for axis, (n, m, w) in enumerate(zip(shape, padded, wrap)):
        index = np.arange(m)
        lag = np.where(index < m - index, index, index - m)  # k for k < m/2, else k − m
        pairs = np.full(m, n) if w else n - np.abs(lag)
        scale = np.where(pairs > 0, 1.0 / np.maximum(pairs, 1), 0.0).astype(values.dtype)
        view = [None, None, None]
        view[axis] = slice(None)
        values *= scale[tuple(view)]
    return ImageCovariance(values.astype(dtype, copy=False), voxel, flags, tuple(shape))


def _array_axis(axis):
    if isinstance(axis, str):
        if axis not in AXES:
            raise InputError(f"axis must be x, y, z (or an array axis 0, 1, 2 = z, y, x), got {axis!r}")
        return 2 - "xyz".index(axis)
    if axis not in (0, 1, 2):
        raise InputError(f"axis must be x, y, z (or an array axis 0, 1, 2 = z, y, x), got {axis!r}")
    return int(axis)


def _lag_limit(cov, array_axis):
    n = cov.image_shape[array_axis]
    return n // 2 if cov.periodic[2 - array_axis] else n - 1


def covariance_along(cov, axis, h_max=None):
    """Profile (h, C(h)) of an image covariance along +x, +y or +z.

    Parameters
    ----------
    cov : ImageCovariance
    axis : {"x", "y", "z"} or array axis 0, 1, 2 (= z, y, x)
    h_max : float, optional
        Largest lag (length units); default n/2 voxels on a periodic axis,
        n − 1 otherwise.

    Returns
    -------
    h : ndarray
        k·v_axis, k = 0, 1, … (length units).
    C : ndarray (float64)
    """
    array_axis = _array_axis(axis)
    step = cov.voxel_size[2 - array_axis]
    k_max = _lag_limit(cov, array_axis)
    if h_max is not None:
        k_max = min(k_max, int(math.floor(h_max / step + 1e-9)))
    index = [0, 0, 0]
    index[array_axis] = slice(0, k_max + 1)
    return step * np.arange(k_max + 1), np.array(cov.values[tuple(index)], dtype=float)


def covariance_diagonal(cov, direction, h_max=None):
    """Profile along a lattice direction of small integers (a, b, c) in x, y, z, e.g. (1, 1, 0).

    Lags k·(a·v_x, b·v_y, c·v_z); returns (h, C) with h = k·``|(a·v_x, b·v_y, c·v_z)|``.
    """
    step = np.asarray(direction, int).reshape(3)
    if not np.any(step):
        raise InputError("covariance_diagonal needs a nonzero integer direction")
    length = float(np.linalg.norm(step * np.array(cov.voxel_size)))
    k_max = min(_lag_limit(cov, 2 - a) // abs(step[a]) for a in range(3) if step[a] != 0)
    if h_max is not None:
        k_max = min(k_max, int(math.floor(h_max / length + 1e-9)))
    k = np.arange(k_max + 1)
    shape = cov.values.shape
    index = tuple((k * step[2 - axis]) % shape[axis] for axis in range(3))
    return length * k, np.array(cov.values[index], dtype=float)
