"""Multi-scale histograms of local grain numbers (method step 5, Figs. 4–7).

A *window* is a parallelepiped of edges (a, b, c) (length units). Its
*orientation* puts its longest side along x, y or z (the cyclic axis
permutations of the shape: for 64×64×128, ``z`` is 64×64×128, ``x`` is
128×64×64, ``y`` is 64×128×64), or is an arbitrary rotation M (the window is
{o + M·u : 0 ≤ u < (a, b, c)} with the shape in its ``z`` orientation).

Windows have their lower corner o on the grid lo + s·(i, j, k), lo the corner
of the box or of the region. A sphere centre x counts in a window when
o ≤ x < o + a on each axis (evaluated in float64 exactly as written, with
o = lo + i·s). The *histogram* of a window spec is the distribution of the
count n over all windows: frequencies f_n = #{windows with n centres} / W,
mean n̄ = Σ n·f_n and variance Σ (n − n̄)²·f_n (population variance).

Domains
    *Periodic box* (no region): on a periodic axis the grid has
    round(L/s) origins (half up, at least one) and windows wrap: the images
    x + j·L (j ≥ 0) are tested, each image inside counts, so a window longer
    than the box counts a centre several times. When L/s is not an integer
    the last origins are closer to the first ones than s across the boundary.
    *Closed axes or a region* ``(x0, y0, z0, x1, y1, z1)``: only windows
    fully inside, o + a ≤ hi on each axis, origins i = 0, 1, …; centres
    outside the region count nowhere (for non-periodic data: images, the
    Finney set). A region never wraps, even in a periodic box.
    *Mask* (a boolean voxel image of the observed support, e.g. the
    cylindrical field of view of a tomogram, :mod:`analysis.masks`): the
    windows are those of the region spanned by the mask image that lie
    wholly inside the mask, i.e. every voxel they overlap (voxel i covers
    [o + i·v, o + (i+1)·v); a window [w, w + a) overlaps voxels
    ⌊(w − o)/v⌋ … ⌈(w + a − o)/v⌉ − 1, a face within 10⁻⁹ voxel of a
    voxel face counting as on it) is inside. Each window's number of
    outside voxels is an 8-term lookup in a summed-area table of the
    outside, so the test costs O(voxels + windows). Minus-sampling: a window
    inside the support sees all of its centres, so the counts are unbiased
    for a stationary process; the domain volume is the mask's volume and
    the centres counted are those in mask voxels. Axis-aligned windows only.

Algorithms (both exact, identical results)
    *Summed-area table* (``method="sat"``, default for axis-aligned windows):
    along each axis the cell boundaries are the union of every window face
    lo + i·s and lo + i·s + a (so window faces are on the grid by
    construction, whatever the lengths); centres (and periodic images) are
    binned in these cells (b_m ≤ x < b_{m+1}: a lookup-table guess corrected
    by exact comparisons, chunks of centres on the numba threads), the grid
    is cumulated along the three axes, and each window count is the 8-term
    inclusion–exclusion of the table: O(N + cells + windows) per call.
    *Direct* (``method="direct"``, needed for rotated windows): each centre
    enumerates the windows that hold it (O(N·a·b·c/s³)); this is the kernel of
    the incremental :class:`WindowCounts`.

Examples
--------
>>> h = local_number_histograms(packing, "64x64x128@32,64x64x256@32")  # doctest: +SKIP
>>> h.get("64x64x256", "z").frequencies, h.summary()
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

import numba
import numpy as np

from morphopack.packing.errors import InputError
from morphopack.packing.model import Packing

from . import _histogram_kernel as _k
from .images import VoxelImage
from .masks import check_nonempty

AXES = "xyz"
_NUMBER = r"(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][-+]?\d+)?"
_WINDOW = re.compile(rf"^\s*({_NUMBER})\s*[xX×]\s*({_NUMBER})\s*[xX×]\s*({_NUMBER})\s*(?:@\s*({_NUMBER}))?\s*$")
# largest summed-area grid (cells) before falling back to the direct path
_MAX_SAT_CELLS = 20_000_000
#: Most periodic images of one centre in one window: beyond it a window repeats the box thousands of
#: times along each axis, and counting the images would take hours.
_MAX_IMAGES_PER_WINDOW = 100_000


# ---------------------------------------------------------------- window specs
@dataclass(frozen=True)
class WindowSpec:
    """One window shape in one orientation.

    Attributes
    ----------
    shape : tuple of 3 float
        Edges as given (length units); ``label`` names them.
    step : float
        Grid step s between window origins (length units).
    orientation : str
        ``"x"``, ``"y"``, ``"z"`` (axis of the longest side) or ``"r<k>"`` for
        the k-th rotation given.
    lengths : tuple of 3 float
        Axis-aligned: edge along x, y, z. Rotated: edges in the window frame
        (the ``z`` orientation of the shape).
    rotation : tuple or None
        3×3 rotation matrix (rows) for rotated windows.
    """

    shape: tuple
    step: float
    orientation: str
    lengths: tuple
    rotation: tuple | None = None

    @property
    def label(self) -> str:
        """Shape label, e.g. ``"64x64x128"``."""
        return "x".join(f"{v:g}" for v in self.shape)

    @property
    def volume(self) -> float:
        """Window volume a·b·c (length units cubed)."""
        return float(np.prod(self.lengths))

    @property
    def aligned(self) -> bool:
        """True for x/y/z orientations (summed-area path available)."""
        return self.rotation is None


def parse_windows(text) -> list:
    """Parse ``"AxBxC@S,AxBxC@S"`` into [((a, b, c), s or None), ...].

    Lengths are decimals in the packing's units; ``@S`` (the grid step) may be
    omitted when a default step is given elsewhere.
    """
    if not isinstance(text, str):
        raise InputError(f"windows must be a string like '64x64x128@32', got {text!r}")
    out = []
    for item in text.split(","):
        if not item.strip():
            continue
        m = _WINDOW.match(item)
        if not m:
            raise InputError(f"bad window {item.strip()!r}: expected AxBxC@S (e.g. 64x64x128@32, decimals allowed)")
        shape = tuple(float(v) for v in m.group(1, 2, 3))
        step = float(m.group(4)) if m.group(4) is not None else None
        out.append((shape, step))
    if not out:
        raise InputError("no window given: expected e.g. '64x64x128@32,64x64x256@32'")
    return out


def _check_positive(name, value):
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a number, got {value!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise InputError(f"{name} must be a finite length > 0, got {value!r}")
    return v


def _oriented(shape, axis):
    """Cyclic permutation of ``shape`` putting its (first) longest side on ``axis``."""
    longest = int(np.argmax(shape))
    return tuple(float(shape[(d - axis + longest) % 3]) for d in range(3))


def _rotation(matrix):
    m = np.array(matrix, dtype=np.float64)
    if m.shape != (3, 3) or not np.all(np.isfinite(m)):
        raise InputError(f"a window rotation must be a finite 3x3 matrix, got shape {m.shape}")
    if not np.allclose(m @ m.T, np.eye(3), atol=1e-9) or np.linalg.det(m) < 0:
        raise InputError("a window rotation must be a proper rotation matrix (M·Mᵀ = I, det M = +1)")
    return tuple(tuple(float(v) for v in row) for row in m)


def window_specs(windows, orientations=("x", "y", "z"), step=None) -> list:
    """Window specs for several shapes × orientations ("multi-scale").

    Parameters
    ----------
    windows : str, list or WindowSpec list
        ``"64x64x128@32,64x64x256@32"``, or a list of shapes ``(a, b, c)`` or
        ``((a, b, c), s)`` pairs, or ready :class:`WindowSpec` objects
        (returned unchanged).
    orientations : sequence
        Items ``"x"``, ``"y"``, ``"z"`` (longest side along that axis) or 3×3
        rotation matrices (labelled ``r0``, ``r1``, … in the given order).
    step : float, optional
        Grid step s for shapes given without one (length units).

    Returns
    -------
    list of WindowSpec
        Shape-major order: every orientation of the first shape, then the next.
    """
    if isinstance(windows, str):
        items = parse_windows(windows)
    else:
        items = []
        for w in windows:
            if isinstance(w, WindowSpec):
                items.append(w)
            elif len(w) == 2 and np.ndim(w[0]) == 1:
                items.append((tuple(w[0]), w[1]))
            else:
                items.append((tuple(w), None))
    if isinstance(orientations, str):
        orientations = tuple(orientations)
    specs = []
    for item in items:
        if isinstance(item, WindowSpec):
            specs.append(item)
            continue
        shape, s = item
        if len(shape) != 3:
            raise InputError(f"a window shape needs 3 edges, got {shape!r}")
        shape = tuple(_check_positive("window edge", v) for v in shape)
        s = step if s is None else s
        if s is None:
            raise InputError(f"window {'x'.join(f'{v:g}' for v in shape)} has no step: write it as AxBxC@S")
        s = _check_positive("window step", s)
        n_rot = 0
        for o in orientations:
            if isinstance(o, str):
                if o not in AXES:
                    raise InputError(f"unknown window orientation {o!r}: use x, y, z or a 3x3 rotation matrix")
                specs.append(WindowSpec(shape, s, o, _oriented(shape, AXES.index(o))))
            else:
                specs.append(WindowSpec(shape, s, f"r{n_rot}", _oriented(shape, 2), _rotation(o)))
                n_rot += 1
    keys = [(sp.label, sp.step, sp.orientation) for sp in specs]
    if len(set(keys)) != len(keys):
        raise InputError("the same window shape, step and orientation is listed twice")
    return specs


# ---------------------------------------------------------------- domain and grids
@dataclass(frozen=True)
class Domain:
    """Where windows live: corner lo, corner hi, wrapping per axis (length units)."""

    lo: np.ndarray
    hi: np.ndarray
    periodic: np.ndarray

    @property
    def volume(self) -> float:
        return float(np.prod(self.hi - self.lo))

    def inside(self, centres) -> np.ndarray:
        """Centres counted by the domain: lo ≤ x < hi on closed axes (all on periodic ones)."""
        closed = ~self.periodic
        if not closed.any():
            return np.ones(len(centres), bool)
        x = centres[:, closed]
        return np.all((x >= self.lo[closed]) & (x < self.hi[closed]), axis=1)


def make_domain(packing: Packing, region=None) -> Domain:
    """The packing's box (its periodicity), or a region (x0, y0, z0, x1, y1, z1) with no wrapping."""
    if region is None:
        return Domain(packing.lo.copy(), packing.hi.copy(), packing.periodic.copy())
    r = np.array(region, dtype=np.float64).reshape(-1)
    if r.shape != (6,) or not np.all(np.isfinite(r)):
        raise InputError(f"region must be 6 finite numbers x0,y0,z0,x1,y1,z1, got {region!r}")
    if np.any(r[3:] <= r[:3]):
        raise InputError(f"region must have x1 > x0, y1 > y0, z1 > z0, got {r.tolist()}")
    return Domain(r[:3].copy(), r[3:].copy(), np.zeros(3, bool))


@dataclass(frozen=True)
class _Grid:
    lo: np.ndarray       # grid corner per axis
    step: np.ndarray     # s per axis
    lengths: np.ndarray  # a per axis (window frame for rotated)
    period: np.ndarray   # L on periodic axes, 0 on closed ones
    bmin: np.ndarray     # bounding box of the window relative to o
    bmax: np.ndarray
    n: np.ndarray        # windows per axis
    first: np.ndarray    # o_i = lo + (first + i)·s
    periodic: np.ndarray
    multiplicity: int    # most images of one centre in one window

    @property
    def windows(self) -> int:
        return int(np.prod(self.n))


def _origins_count_closed(lo, hi, s, bmin, bmax):
    """first, n with lo + (first+i)·s + bmin ≥ lo and lo + (first+i)·s + bmax ≤ hi (float64 as written)."""
    first = max(0, math.ceil(-bmin / s) - 1)
    while lo + first * s + bmin < lo:
        first += 1
    last = math.floor((hi - lo - bmax) / s) + 1
    while last >= first and lo + last * s + bmax > hi:
        last -= 1
    while lo + (last + 1) * s + bmax <= hi:
        last += 1
    return first, max(0, last - first + 1)


def _grid(spec: WindowSpec, domain: Domain) -> _Grid:
    lengths = np.array(spec.lengths)
    if spec.rotation is None:
        bmin, bmax = np.zeros(3), lengths.copy()
    else:
        m = np.array(spec.rotation)
        corners = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)], float) * lengths
        pts = corners @ m.T
        bmin, bmax = pts.min(axis=0), pts.max(axis=0)
    s = spec.step
    n = np.zeros(3, np.int64)
    first = np.zeros(3, np.int64)
    period = np.zeros(3)
    mult = 1
    for d in range(3):
        lo, hi = float(domain.lo[d]), float(domain.hi[d])
        if domain.periodic[d]:
            L = hi - lo
            period[d] = L
            n[d] = max(1, int(math.floor(L / s + 0.5)))
            mult *= int(math.ceil((bmax[d] - bmin[d]) / L)) + 1
        elif spec.rotation is None:
            first[d], n[d] = 0, _origins_count_closed(lo, hi, s, 0.0, float(lengths[d]))[1]
        else:
            first[d], n[d] = _origins_count_closed(lo, hi, s, float(bmin[d]), float(bmax[d]))
    if mult > _MAX_IMAGES_PER_WINDOW:
        box = "x".join(f"{float(domain.hi[d] - domain.lo[d]):g}" for d in range(3))
        raise InputError(f"windows {'x'.join(f'{v:g}' for v in lengths)} in the periodic box {box}: one window holds "
                         f"up to {mult:.3g} images of a centre ({_MAX_IMAGES_PER_WINDOW:.0e} at most); windows much "
                         f"longer than the box repeat it: use windows at most a few box edges long")
    return _Grid(domain.lo.astype(float), np.full(3, s), lengths, period, bmin, bmax, n, first,
                 domain.periodic.copy(), mult)


def _axis_faces(grid: _Grid, d):
    """Window origins and ends along axis d (float64, o = lo + i·s, e = o + a)."""
    o = grid.lo[d] + np.arange(grid.n[d]) * grid.step[d]
    return o, o + grid.lengths[d]


_MAX_WINDOWS_PER_CENTRE = 10_000_000


def _scratch_sizes(g: _Grid):
    """Bounds on the window indices per axis and on the windows holding one centre (kernel scratch)."""
    per_axis = []
    for d in range(3):
        extent = float(g.bmax[d] - g.bmin[d])
        k = int(math.ceil(extent / g.step[d])) + 2
        if g.periodic[d]:
            k *= int(math.ceil((g.n[d] * g.step[d] + extent) / g.period[d])) + 3
        per_axis.append(min(k, int(g.n[d]) * g.multiplicity + 2))
    total = min(int(np.prod(per_axis)), g.windows * g.multiplicity + 2)
    if total > _MAX_WINDOWS_PER_CENTRE:
        raise InputError(f"windows {g.lengths.tolist()} every {g.step[0]:g}: one centre lies in up to {total} "
                         f"windows; use a larger step")
    return max(per_axis), total


# ---------------------------------------------------------------- results
@dataclass(frozen=True, eq=False)
class WindowHistogram:
    """Counts and histogram of one window spec.

    Attributes
    ----------
    spec : WindowSpec
    counts : ndarray, shape (n_x, n_y, n_z), int64
        Centres in window (i, j, k).
    histogram : ndarray, int64
        h_n = number of windows holding n centres, n = 0 … max.
    centres : int
        Centres counted by the domain (N in the box, or inside the region).
    domain_volume : float
        V (length units cubed).
    domain_size : ndarray of 3 float, optional
        Domain edges L_d (length units); used by :attr:`random_variance` for
        windows longer than a periodic box.
    inside : ndarray of bool, shape (n_x, n_y, n_z), optional
        With a mask: the windows of the grid wholly inside it; ``counts`` is
        then 1D, the counts of those windows in grid (C) order.
    """

    spec: WindowSpec
    counts: np.ndarray
    histogram: np.ndarray
    centres: int
    domain_volume: float
    domain_size: np.ndarray | None = None
    inside: np.ndarray | None = None

    @property
    def windows(self) -> int:
        """W, the number of windows."""
        return int(self.counts.size)

    @property
    def frequencies(self) -> np.ndarray:
        """f_n = h_n / W (empty when no window fits)."""
        if self.windows == 0:
            return np.zeros(0)
        return self.histogram / self.windows

    @property
    def mean(self) -> float:
        """n̄ = Σ n·f_n (centres per window); NaN without windows."""
        return float(self.counts.mean()) if self.windows else math.nan

    @property
    def variance(self) -> float:
        """Σ (n − n̄)²·f_n (population variance, centres²); NaN without windows."""
        return float(self.counts.var()) if self.windows else math.nan

    @property
    def expected_mean(self) -> float:
        """ρ·v = N·v/V, the mean count of uniform placement at the same density."""
        return self.centres * self.spec.volume / self.domain_volume

    @property
    def random_variance(self) -> float:
        """Count variance of N independent uniform centres in one window.

        N·q·(1 − q), q = v/V (binomial), when every edge is shorter than the
        box. On a torus a window edge a_d longer than L_d counts a centre m_d
        times: with f_d = a_d/L_d = k_d + r_d (k_d integer), m_d = k_d + 1
        with probability r_d, else k_d, so E[m_d²] = k_d² + (2k_d + 1)·r_d and
        the variance is N·(Π_d E[m_d²] − q²), q = Π_d f_d (on closed axes
        windows lie inside the domain, f_d ≤ 1 and E[m_d²] = f_d). NaN when
        that is 0.
        """
        q = self.spec.volume / self.domain_volume
        if self.domain_size is None or not self.spec.aligned:
            return self.centres * q * (1.0 - q) if q < 1.0 else math.nan
        f = np.asarray(self.spec.lengths, float) / self.domain_size
        k = np.floor(f)
        second_moment = float(np.prod(k * k + (2.0 * k + 1.0) * (f - k)))
        variance = self.centres * (second_moment - q * q)
        return variance if variance > 0 else math.nan

    @property
    def heterogeneity(self) -> float:
        """H = variance / (N·q·(1 − q)) (dimensionless).

        1 for independent uniform centres, < 1 for a more regular structure
        (hard spheres, lattices), > 1 for clustered (aggregated) ones.
        """
        rv = self.random_variance
        if not (rv > 0) or self.windows == 0:
            return math.nan
        return self.variance / rv


class HistogramSet:
    """A sequence ``items`` of histograms, each with a ``spec`` (:class:`WindowSpec`), looked up by shape and orientation.

    The base of :class:`Histograms` and of the reconstruction targets
    (``workflows.reference.TargetHistograms``); subclasses define ``items``.
    """

    items: tuple

    def __iter__(self):
        return iter(self.items)

    def __len__(self):
        return len(self.items)

    def get(self, label, orientation):
        """The histogram of shape ``label`` (e.g. ``"64x64x128"``) in ``orientation``."""
        for h in self.items:
            if h.spec.label == label and h.spec.orientation == orientation:
                return h
        raise KeyError((label, orientation))

    @property
    def shapes(self) -> list:
        """Shape labels in order of first appearance."""
        return list(dict.fromkeys(h.spec.label for h in self.items))


@dataclass(frozen=True, eq=False)
class Histograms(HistogramSet):
    """Histograms of several window specs (one :class:`WindowHistogram` each), in spec order."""

    items: tuple
    domain: Domain = field(repr=False)

    def rows(self):
        """(shape, orientation, count, frequency) for every count 0 … max of every spec."""
        out = []
        for h in self.items:
            for n, f in enumerate(h.frequencies):
                out.append((h.spec.label, h.spec.orientation, n, float(f)))
        return out

    def summary(self) -> dict:
        """Per shape and orientation: windows, mean, variance, expected mean, anisotropy, heterogeneity.

        ``{shape: {orientation: {...}, "anisotropy": max over orientations}}``;
        see :mod:`analysis.histogram_distances` for the indicators.
        """
        from .histogram_distances import summary

        return summary(self)


# ---------------------------------------------------------------- summed-area path
_MAX_GUESS = 1 << 18
# centres from which the binning runs on all numba threads
_PARALLEL_MIN = 20_000


def _guess_tables(bounds):
    """Per axis: lut[u] = largest m with b[m] ≤ b[0] + u·h, h ≤ half the smallest boundary gap (capped size)."""
    rows = []
    for b in bounds:
        span = float(b[-1] - b[0])
        gap = float(np.min(np.diff(b)))
        n = int(min(_MAX_GUESS, max(1, math.ceil(2.0 * span / gap) + 1)))
        inv_h = n / span
        edges = b[0] + np.arange(n) / inv_h
        rows.append((np.clip(np.searchsorted(b, edges, side="right") - 1, 0, b.size - 2), n, inv_h))
    width = max(r[1] for r in rows)
    lut = np.zeros((3, width), np.int64)
    for d, r in enumerate(rows):
        lut[d, :r[1]] = r[0]
    return lut, np.array([r[1] for r in rows], np.int64), np.array([r[2] for r in rows])


def _cell_bounds(grids):
    """Per axis: the sorted union of every window face lo + i·s and lo + i·s + a of the (aligned) specs."""
    bounds = []
    for d in range(3):
        faces = [np.concatenate(_axis_faces(g, d)) for g in grids if g.n[d] > 0]
        bounds.append(np.unique(np.concatenate(faces)) if faces else np.zeros(0))
    return bounds


def count_grid(centres, domain: Domain, bounds, parallel=None):
    """The binning step: centres (and periodic images) per cell between the boundaries ``bounds``.

    Cell (l, m, n) holds the centres with b_l ≤ x < b_{l+1} (each axis), the
    images x + j·L (j ≥ 0) counted on periodic axes; see the module
    docstring. Returns an int32 (int64 for > 2³¹ images) array of shape
    (len(b) − 1 per axis). ``parallel``: bin chunks of the centres on the
    numba threads into separate grids, then add them (default: when there
    are at least 20 000 centres); the result is the same.
    """
    cells = [b.size - 1 for b in bounds]
    period = (domain.hi - domain.lo).astype(np.float64)
    nb = np.array([b.size for b in bounds], np.int64)
    padded = np.full((3, int(nb.max())), np.inf)
    for d in range(3):
        padded[d, :nb[d]] = bounds[d]
    images = [int(math.ceil((bounds[d][-1] - domain.lo[d]) / period[d])) + 2 if domain.periodic[d] else 1
              for d in range(3)]
    lut, nlut, inv_h = _guess_tables(bounds)
    # int32 when the total (images included) fits: half the cache footprint of the random increments
    total = len(centres) * int(np.prod([i if p else 1 for i, p in zip(images, domain.periodic)]))
    dtype = np.int32 if total < 2**31 - 1 else np.int64
    centres = np.ascontiguousarray(centres, dtype=np.float64)
    flags = domain.periodic.astype(np.bool_)
    threads = 1
    if parallel or (parallel is None and len(centres) >= _PARALLEL_MIN):
        threads = max(2, numba.get_num_threads()) if parallel else numba.get_num_threads()
    if threads > 1:
        grids = np.zeros((threads, *cells), dtype)
        _k.bin_images_parallel(centres, padded, nb, period, flags, lut, nlut, inv_h, grids,
                               np.empty((threads, 3, max(images)), np.int64))
        return grids.sum(axis=0, dtype=dtype)
    grid = np.zeros(tuple(cells), dtype)
    _k.bin_images(centres, padded, nb, period, flags, lut, nlut, inv_h, grid, np.empty((3, max(images)), np.int64))
    return grid


def _sat_histograms(centres, domain, specs, grids):
    """Counts of axis-aligned windows from one summed-area table shared by all specs."""
    bounds = _cell_bounds(grids)
    if any(b.size < 2 for b in bounds):
        return [np.zeros(tuple(g.n), np.int64) for g in grids]
    cells = [b.size - 1 for b in bounds]
    if np.prod(np.array(cells, dtype=np.float64)) > _MAX_SAT_CELLS:
        return None
    grid = count_grid(centres, domain, bounds)
    table = np.zeros((cells[0] + 1, cells[1] + 1, cells[2] + 1), grid.dtype)
    _k.summed_area(grid, table)
    out = []
    for g in grids:
        counts = np.zeros(tuple(g.n), np.int64)
        if g.windows:
            pq = []
            for d in range(3):
                o, e = _axis_faces(g, d)
                pq += [np.searchsorted(bounds[d], o), np.searchsorted(bounds[d], e)]
            _k.window_sums(table, *pq, counts)
        out.append(counts)
    return out


# ---------------------------------------------------------------- masked support
def _mask_image(mask):
    """``mask`` as a VoxelImage of bool (an ndarray gets unit voxels at the origin); InputError if empty."""
    if isinstance(mask, VoxelImage):
        return mask.with_data(check_nonempty(np.asarray(mask.data) != 0))
    return VoxelImage(check_nonempty(np.asarray(mask) != 0), 1.0, 0.0)


def _voxel_span(start, end, origin, voxel, n):
    """First and one-past-last voxel overlapped by [start, end) on one axis (1e-9 voxel tolerance)."""
    first = np.floor((start - origin) / voxel + 1e-9).astype(np.int64)
    last = np.ceil((end - origin) / voxel - 1e-9).astype(np.int64)
    return np.clip(first, 0, n), np.clip(last, 0, n)


def windows_inside_mask(mask, grids) -> list:
    """Per grid, the bool array (n_x, n_y, n_z) of windows whose overlapped voxels are all in ``mask`` (module docstring)."""
    outside = np.ascontiguousarray((~np.asarray(mask.data, bool)).transpose(2, 1, 0), dtype=np.int32)  # (x, y, z)
    table = np.zeros(tuple(n + 1 for n in outside.shape), np.int64)
    _k.summed_area(outside, table)
    shape = outside.shape
    out = []
    for g in grids:
        pq = []
        for d in range(3):
            o, e = _axis_faces(g, d)
            pq += _voxel_span(o, e, mask.origin[d], mask.voxel_size[d], shape[d])
        missing = np.zeros(tuple(g.n), np.int64)
        if g.windows:
            _k.window_sums(table, *pq, missing)
        out.append(missing == 0)
    return out


def _centres_in_mask(centres, mask) -> int:
    index = np.floor((np.asarray(centres, float).reshape(-1, 3) - mask.origin) / mask.voxel_size).astype(np.int64)
    shape = np.array(mask.data.shape[::-1])
    ok = np.all((index >= 0) & (index < shape), axis=1)
    i, j, k = index[ok].T
    return int(np.count_nonzero(np.asarray(mask.data)[k, j, i]))


def binning_step(packing: Packing, windows, orientations=("x", "y", "z"), step=None, region=None):
    """A callable doing only the binning of the summed-area path (for timing): returns the count grid."""
    specs = [s for s in window_specs(windows, orientations, step) if s.aligned]
    domain = make_domain(packing, region)
    bounds = _cell_bounds([_grid(s, domain) for s in specs])
    centres = np.ascontiguousarray(packing.centres)
    return lambda: count_grid(centres, domain, bounds)


def _histogram_of(counts):
    return np.bincount(counts.ravel()) if counts.size else np.zeros(0, np.int64)


def local_number_histograms(packing: Packing, windows, orientations=("x", "y", "z"), step=None, region=None,
                            method="auto", mask=None) -> Histograms:
    """Histograms of the number of sphere centres per window, for several shapes and orientations.

    Parameters
    ----------
    packing : Packing
        Centres (length units); radii are not used.
    windows : str or list
        Window shapes and steps, see :func:`window_specs`
        (e.g. ``"64x64x128@32,64x64x256@32"``).
    orientations : sequence
        ``"x"``, ``"y"``, ``"z"`` and/or 3×3 rotation matrices.
    step : float, optional
        Grid step for shapes given without ``@S``.
    region : sequence of 6 floats, optional
        ``x0, y0, z0, x1, y1, z1``: only windows fully inside, no wrapping
        (non-periodic data). Default: the packing's box and periodicity.
    method : {"auto", "sat", "direct"}
        Summed-area table (axis-aligned windows) or per-centre enumeration;
        both give identical counts. ``auto`` uses the table for aligned specs
        unless its grid exceeds 2·10⁷ cells.
    mask : VoxelImage or ndarray of bool, optional
        Observed support (z, y, x), in the packing's coordinates (an ndarray:
        unit voxels from the origin): only windows wholly inside count
        (module docstring); excludes ``region``; axis-aligned windows only.

    Returns
    -------
    Histograms
    """
    if not isinstance(packing, Packing):
        raise InputError(f"local_number_histograms needs a Packing, got {type(packing).__name__}")
    if method not in ("auto", "sat", "direct"):
        raise InputError(f"unknown method {method!r}: choose auto, sat or direct")
    specs = window_specs(windows, orientations, step)
    if mask is not None:
        if region is not None:
            raise InputError("give a region or a mask, not both")
        if not all(s.aligned for s in specs):
            raise InputError("windows inside a mask must be axis-aligned (orientations x, y, z)")
        mask = _mask_image(mask)
        region = np.concatenate([mask.lo, mask.hi])
    domain = make_domain(packing, region)
    grids = [_grid(s, domain) for s in specs]
    centres = packing.centres
    counts = [None] * len(specs)
    aligned = [k for k, s in enumerate(specs) if s.aligned]
    if method in ("auto", "sat") and aligned:
        sat = _sat_histograms(centres, domain, [specs[k] for k in aligned], [grids[k] for k in aligned])
        if sat is None and method == "sat":
            raise InputError("summed-area grid too large for these windows: use method='direct'")
        if sat is not None:
            for k, c in zip(aligned, sat):
                counts[k] = c
    missing = [k for k in range(len(specs)) if counts[k] is None]
    if missing:
        if method == "sat":
            raise InputError("rotated windows need method='direct' (or 'auto')")
        direct = WindowCounts(packing, [specs[k] for k in missing], region=region)
        for k, c in zip(missing, direct.all_counts()):
            counts[k] = c
    if mask is not None:
        volume = float(np.count_nonzero(mask.data) * np.prod(mask.voxel_size))
        n_in = _centres_in_mask(centres, mask)
        items = tuple(WindowHistogram(s, c[inside], _histogram_of(c[inside]), n_in, volume, None, inside)
                      for s, c, inside in zip(specs, counts, windows_inside_mask(mask, grids)))
        return Histograms(items, domain)
    n_in = int(np.count_nonzero(domain.inside(centres)))
    items = tuple(WindowHistogram(s, c, _histogram_of(c), n_in, domain.volume, domain.hi - domain.lo)
                  for s, c in zip(specs, counts))
    return Histograms(items, domain)


# ---------------------------------------------------------------- incremental counts
class WindowCounts:
    """Window counts and histograms kept up to date under moves, deletions and additions.

    Parameters
    ----------
    packing : Packing
        Initial centres; the box gives the wrapping of moved centres.
    windows, orientations, step, region, mask
        As in :func:`local_number_histograms`: with a ``mask`` only the
        windows wholly inside it make the histograms (the others are counted
        and never binned), the same windows as ``local_number_histograms``
        with that mask.

    Notes
    -----
    Each operation enumerates only the windows holding the old and/or new
    centre (a/s·b/s·c/s per spec, times images), so its cost does not depend
    on the box size; ``hist`` (h_n per spec) and the distance to a reference
    (:meth:`set_reference`) are updated bin by bin in the same pass.

    Trial methods (``trial_move``, ``trial_delete``, ``trial_add``) return the
    change Δd of the distance without changing the state (they apply the
    change and revert it, exact in integers); the committing methods
    (``move``, ``delete``, ``add``) return Δd too and keep :attr:`distance` up
    to date (accumulated in float64; :meth:`distance_to` recomputes it).

    Sphere indices are those of the initial packing; :meth:`add` returns new
    indices after them, and a deleted index stays unused. Centres are wrapped
    into the box on its periodic axes.

    For compiled callers (the annealing loop), :attr:`kernel_state` is the
    tuple of arrays of :mod:`analysis._histogram_kernel` (order
    ``_histogram_kernel.STATE``), to be passed as ``*state`` to its jitted
    functions, callable from other ``numba.njit`` code:

    * ``trial_move(x_old, x_new, *state) -> Δd`` (state unchanged),
    * ``trial_update(x, sign, *state) -> Δd`` (add +1 / delete −1, unchanged),
    * ``move(x_old, x_new, *state) -> (Δd, top)`` (committed),
    * ``update(x, sign, *state) -> (Δd, top)`` (committed),

    with positions already wrapped (``_histogram_kernel.wrap``); the caller
    keeps the positions. After a committed operation whose ``top`` exceeds
    :attr:`capacity_limit`, call :meth:`ensure_capacity` ``(top)``, which may
    replace the arrays (fetch ``kernel_state`` again). Speed on the paper's
    configuration (97 556 centres, 6 specs, EMD): ~10⁵ trial moves/s in a
    compiled loop, ~3·10⁴/s through :meth:`trial_move`
    (``benchmarks/results/histogram_speed.md``).

    Examples
    --------
    >>> wc = WindowCounts(packing, "64x64x128@32")            # doctest: +SKIP
    >>> wc.set_reference(reference_histograms, metric="emd")
    >>> dd = wc.trial_move(7, new_position)
    >>> if dd <= 0: wc.move(7, new_position)
    """

    def __init__(self, packing: Packing, windows, orientations=("x", "y", "z"), step=None, region=None, mask=None):
        if not isinstance(packing, Packing):
            raise InputError(f"WindowCounts needs a Packing, got {type(packing).__name__}")
        self._specs = window_specs(windows, orientations, step)
        if mask is not None:
            if region is not None:
                raise InputError("give a region or a mask, not both")
            if not all(s.aligned for s in self._specs):
                raise InputError("windows inside a mask must be axis-aligned (orientations x, y, z)")
            mask = _mask_image(mask)
            region = np.concatenate([mask.lo, mask.hi])
        self._mask = mask
        self._domain = make_domain(packing, region)
        self._box = (packing.lo.copy(), packing.hi.copy(), packing.periodic.copy())
        grids = [_grid(s, self._domain) for s in self._specs]
        self._grids = grids
        inside = windows_inside_mask(mask, grids) if mask is not None else [np.ones(tuple(g.n), bool) for g in grids]
        self._inside = inside
        S = len(grids)
        geom = np.zeros((S, 6, 3))
        ints = np.zeros((S, 3, 3), np.int64)
        rot = np.zeros((S, 3, 3))
        kind = np.zeros(S, np.int64)
        offset = np.zeros(S + 1, np.int64)
        axis_len, list_len = 1, 1
        for w, (spec, g) in enumerate(zip(self._specs, grids)):
            geom[w] = (g.lo, g.step, g.lengths, g.period, g.bmin, g.bmax)
            ints[w] = (g.n, g.first, g.periodic.astype(np.int64))
            rot[w] = np.eye(3) if spec.rotation is None else np.array(spec.rotation)
            kind[w] = _k.ALIGNED if spec.aligned else _k.ROTATED
            offset[w + 1] = offset[w] + g.windows
            a, b = _scratch_sizes(g)
            axis_len, list_len = max(axis_len, a), max(list_len, b)
        self._margin = max([g.multiplicity for g in grids] + [1]) + 1
        self._geom, self._ints, self._rot, self._kind, self._offset = geom, ints, rot, kind, offset
        self._nwin = np.array([max(int(np.count_nonzero(a)), 1) for a in inside], dtype=np.float64)
        self._windows = np.array([g.windows for g in grids], np.int64)
        self._active = np.concatenate([a.ravel() for a in inside] + [np.zeros(0, bool)])
        self._weight = np.ones(S)
        self._metric = np.full(1, _k.NONE, np.int64)
        self._buf = np.zeros((4, max(axis_len, list_len)), np.int64)
        self._counts = np.zeros(int(offset[-1]), np.int64)
        self._reference = None
        self._distance = 0.0
        # centres
        n = packing.n
        self._pos = np.array(packing.centres, dtype=np.float64).reshape(-1, 3).copy()
        self._rad = np.array(packing.radii, dtype=np.float64).copy()
        self._alive = np.ones(n, bool)
        self._size = n
        # counts first (no histogram bookkeeping), then histograms sized to fit
        self._K = 0
        self._hist = np.zeros((S, 1), np.int64)
        self._cum = np.zeros((S, 1), np.int64)
        self._ref_f = np.zeros((S, 1))
        self._ref_F = np.zeros((S, 1))
        if n:
            _k.count_many(self._pos[:n], *self.kernel_state)
        self._rebuild_histograms()

    # ------------------------------------------------------------ bookkeeping
    @property
    def kernel_state(self) -> tuple:
        """The kernel arrays, in the order of ``_histogram_kernel.STATE`` (shared, not copies)."""
        return (self._geom, self._ints, self._rot, self._kind, self._offset, self._counts, self._active, self._hist,
                self._cum, self._ref_f, self._ref_F, self._nwin, self._weight, self._metric, self._buf)

    @property
    def capacity_limit(self) -> int:
        """Counts may reach this value before :meth:`ensure_capacity` must grow the bins."""
        return self._K - 1 - self._margin

    def _rebuild_histograms(self, K=None):
        top = int(self._counts.max()) if self._counts.size else 0
        K = max(K or 0, 2 * top + 2 * self._margin + 16)
        S = len(self._specs)
        hist = np.zeros((S, K), np.int64)
        for w in range(S):
            c = self._counts[self._offset[w]:self._offset[w + 1]][self._active[self._offset[w]:self._offset[w + 1]]]
            if c.size:
                hist[w, :top + 1] = np.bincount(c, minlength=top + 1)
        self._hist = hist
        self._cum = np.cumsum(hist, axis=1)
        ref_f = np.zeros((S, K))
        ref_F = np.ones((S, K))
        if self._K:
            m = min(self._K, K)
            ref_f[:, :m] = self._ref_f[:, :m]
            ref_F[:, :m] = self._ref_F[:, :m]
        self._ref_f, self._ref_F = ref_f, ref_F
        self._K = K

    def ensure_capacity(self, top=None):
        """Grow the bins so that counts up to ``top`` (default: the largest count) fit with the margin.

        May replace the arrays of :attr:`kernel_state`.
        """
        top = int(self._counts.max()) if top is None and self._counts.size else (top or 0)
        if top > self.capacity_limit:
            self._rebuild_histograms(max(2 * self._K, int(top) + 2 * self._margin + 16))

    def _check_index(self, i):
        if isinstance(i, bool) or not isinstance(i, (int, np.integer)) or not (0 <= i < self._size) \
                or not self._alive[i]:
            raise InputError(f"no sphere with index {i!r} (deleted or out of range)")
        return int(i)

    def _wrap(self, pos):
        """Position as a float64 (3,) array wrapped on periodic axes (as :func:`packing.wrap_into_box`)."""
        p = np.array(pos, dtype=np.float64).reshape(-1)
        if p.shape != (3,) or not np.isfinite(p).all():
            raise InputError(f"a position must be 3 finite numbers, got {pos!r}")
        lo, hi, periodic = self._box
        for d in range(3):
            if periodic[d] and not lo[d] <= p[d] < hi[d]:
                v = float(lo[d] + (p[d] - lo[d]) % (hi[d] - lo[d]))  # same remainder as np.mod
                p[d] = lo[d] if v >= hi[d] else v
        return p

    # ------------------------------------------------------------ reading
    @property
    def specs(self) -> list:
        """The window specs, in kernel order."""
        return list(self._specs)

    @property
    def n(self) -> int:
        """Spheres present."""
        return int(np.count_nonzero(self._alive[:self._size]))

    @property
    def indices(self) -> np.ndarray:
        """Indices of the spheres present, increasing."""
        return np.flatnonzero(self._alive[:self._size])

    def position(self, i) -> np.ndarray:
        """Current centre of sphere i (a copy)."""
        return self._pos[self._check_index(i)].copy()

    @property
    def packing(self) -> Packing:
        """Spheres present (in index order) in the original box."""
        keep = self.indices
        lo, hi, periodic = self._box
        return Packing(self._pos[keep], self._rad[keep], lo, hi, periodic)

    def counts(self, k) -> np.ndarray:
        """Window counts of spec k, shape (n_x, n_y, n_z) (a copy)."""
        g = self._grids[k]
        return self._counts[self._offset[k]:self._offset[k + 1]].reshape(tuple(g.n)).copy()

    def all_counts(self) -> list:
        """Window counts of every spec."""
        return [self.counts(k) for k in range(len(self._specs))]

    def histogram(self, k) -> np.ndarray:
        """h_n of spec k, n = 0 … max count (a copy)."""
        h = self._hist[k]
        nz = np.flatnonzero(h)
        return h[:nz[-1] + 1].copy() if nz.size else np.zeros(0, np.int64)

    @property
    def histograms(self) -> Histograms:
        """The current :class:`Histograms`."""
        if self._mask is not None:
            mask = self._mask
            volume = float(np.count_nonzero(mask.data) * np.prod(mask.voxel_size))
            n_in = _centres_in_mask(self._pos[self.indices], mask)
            items = tuple(WindowHistogram(s, self.counts(k)[self._inside[k]], self.histogram(k), n_in, volume, None,
                                          self._inside[k]) for k, s in enumerate(self._specs))
            return Histograms(items, self._domain)
        inside = self._domain.inside(self._pos[self.indices])
        n_in = int(np.count_nonzero(inside))
        items = tuple(WindowHistogram(s, self.counts(k), self.histogram(k), n_in, self._domain.volume,
                                      self._domain.hi - self._domain.lo)
                      for k, s in enumerate(self._specs))
        return Histograms(items, self._domain)

    # ------------------------------------------------------------ distance
    def set_reference(self, reference, metric="emd", weights=None) -> float:
        """Track the distance to ``reference`` (Histograms with the same shape labels and orientations).

        Parameters
        ----------
        reference : Histograms or WindowCounts
            Reference histograms (any number of windows per spec).
        metric : {"emd", "l1", "l2", "chi2"}
            See :mod:`analysis.histogram_distances` (default EMD, the
            annealing default).
        weights : sequence of float, optional
            Weight of each spec (kernel order), default 1.

        Returns
        -------
        float
            The current distance, also :attr:`distance`.
        """
        from .histogram_distances import metric_code

        if isinstance(reference, WindowCounts):
            reference = reference.histograms
        code = metric_code(metric)
        freqs = []
        for spec in self._specs:
            try:
                h = reference.get(spec.label, spec.orientation)
            except KeyError:
                raise InputError(f"reference has no histogram for window {spec.label} orientation "
                                 f"{spec.orientation}") from None
            if h.windows == 0:
                raise InputError(f"reference window {spec.label} ({spec.orientation}) has no window in its domain")
            freqs.append((np.asarray(h.histogram, np.int64), h.windows))
        S = len(self._specs)
        w = np.ones(S) if weights is None else np.array(weights, dtype=np.float64).reshape(-1)
        if w.shape != (S,) or np.any(~np.isfinite(w)) or np.any(w < 0):
            raise InputError(f"weights must be {S} finite numbers >= 0 (one per window spec)")
        need = max(len(h) for h, _ in freqs) + self._margin + 2
        if need > self._K:
            self._rebuild_histograms(need)
        self._ref_f[:] = 0.0
        self._ref_F[:] = 1.0
        for k, (h, W) in enumerate(freqs):
            self._ref_f[k, :len(h)] = h / W
            self._ref_F[k, :len(h)] = np.cumsum(h) / W
        self._weight[:] = w
        self._metric[0] = code
        self._reference = (reference, metric, w.copy())
        self._distance = self.distance_to()
        return self._distance

    @property
    def distance(self) -> float:
        """Distance to the reference, updated by every committed operation (NaN without reference)."""
        return self._distance if self._reference is not None else math.nan

    def distance_to(self, reference=None, metric=None, weights=None) -> float:
        """Distance recomputed from the histograms (default: the reference, metric and weights set)."""
        from .histogram_distances import histogram_distance

        if reference is None:
            if self._reference is None:
                raise InputError("no reference histograms: call set_reference first or pass one")
            reference, m, w = self._reference
            metric = metric or m
            weights = w if weights is None else weights
        if isinstance(reference, WindowCounts):
            reference = reference.histograms
        return histogram_distance(self.histograms, reference, metric=metric or "emd", weights=weights)

    def _need_reference(self):
        if self._reference is None:
            raise InputError("trial operations need a reference: call set_reference first")

    # ------------------------------------------------------------ trials (state unchanged)
    def trial_move(self, i, new_pos) -> float:
        """Δ distance if sphere i moved to ``new_pos``; nothing changes."""
        self._need_reference()
        i = self._check_index(i)
        return float(_k.trial_move(self._pos[i], self._wrap(new_pos), *self.kernel_state))

    def trial_delete(self, i) -> float:
        """Δ distance if sphere i were deleted; nothing changes."""
        self._need_reference()
        i = self._check_index(i)
        return float(_k.trial_update(self._pos[i], -1, *self.kernel_state))

    def trial_add(self, pos) -> float:
        """Δ distance if a centre were added at ``pos``; nothing changes."""
        self._need_reference()
        return float(_k.trial_update(self._wrap(pos), 1, *self.kernel_state))

    # ------------------------------------------------------------ commits
    def move(self, i, new_pos) -> float:
        """Move sphere i to ``new_pos`` (wrapped); return Δ distance (0 without reference)."""
        i = self._check_index(i)
        x = self._wrap(new_pos)
        delta, top = _k.move(self._pos[i].copy(), x, *self.kernel_state)
        self._pos[i] = x
        return self._committed(delta, top)

    def delete(self, i) -> float:
        """Delete sphere i; return Δ distance."""
        i = self._check_index(i)
        delta, top = _k.update(self._pos[i], -1, *self.kernel_state)
        self._alive[i] = False
        return self._committed(delta, top)

    def add(self, pos, radius=None) -> int:
        """Add a sphere at ``pos`` (radius default: the mean radius); return its index.

        The change of distance is available as :attr:`last_delta`.
        """
        x = self._wrap(pos)
        if radius is None:
            radius = float(self._rad[self.indices].mean()) if self.n else 1.0
        radius = _check_positive("radius", radius)
        if self._size == self._pos.shape[0]:
            cap = max(8, 2 * self._size)
            self._pos = np.concatenate([self._pos, np.zeros((cap - self._size, 3))])
            self._rad = np.concatenate([self._rad, np.ones(cap - self._size)])
            self._alive = np.concatenate([self._alive, np.zeros(cap - self._size, bool)])
        i = self._size
        self._pos[i] = x
        self._rad[i] = radius
        self._alive[i] = True
        self._size += 1
        delta, top = _k.update(x, 1, *self.kernel_state)
        self._committed(delta, top)
        return i

    def _committed(self, delta, top):
        delta = float(delta) if self._reference is not None else 0.0
        self._distance += delta
        self.last_delta = delta
        if top > self.capacity_limit:
            self.ensure_capacity(top)
        return delta

    last_delta = 0.0

    def __repr__(self):
        shapes = ", ".join(f"{s.label}@{s.step:g}:{s.orientation}" for s in self._specs)
        return f"WindowCounts(n={self.n}, windows=[{shapes}])"
