"""From a grey-level 3D image to labelled inclusions (grains).

Pipeline (:func:`segment`): optional Gaussian smoothing → threshold (a value,
or Otsu's) → labelling of 6-connected inclusions → optional separation of
touching grains → removal of grains below a volume. Arrays are in (z, y, x)
order (see :mod:`analysis.images`); lengths below are in voxels.

Separation methods
------------------
``none``
    Connected components of the mask (6-connectivity).
``erode`` (default; fast)
    Markers are the connected components ("cores") of the mask eroded by a
    ball of radius e (approximated by a 6-neighbour and b 26-neighbour
    erosions, a ≈ 0.634·e, a + b = e: within 3.4 % of the ball). Every mask voxel x goes to the core k, among those
    within a cube of half-width e + 1 around it, that minimises the power
    distance ``|x − c_k|²`` − (r_k + e)², with c_k the core centroid and r_k its
    equivalent radius (3·V_k/4π)^(1/3). For spheres touching at a point the
    split is the contact plane whatever their radii. Cores smaller than a ball
    of radius (r̂ − e)/3 (bits of bridges between grains) are not markers. Mask voxels that no core
    reaches form grains of their own (grains thinner than 2e, e.g. small
    grains or slivers cut by the image border) or, if they touch a grain,
    join the one they share most faces with (protrusions). Default e = max(1, round(0.45·r̂)).
``watershed`` (exact distances)
    Exact Euclidean distance transform D of the mask (Felzenszwalb &
    Huttenlocher 2012, multithreaded by the ``edt`` package); markers are the
    local maxima of D over a cube of half-width m with D ≥ h (maximum voxels
    26-connected, or in groups whose centroids lie within m of each other,
    form one marker); a marker-controlled watershed of −D restricted to the
    mask (6-connected flooding by a hierarchical queue, in the order of
    scikit-image's ``watershed``) gives the grains; unreached mask voxels
    become grains of their own. Defaults m = max(1, round(r̂/2)),
    h = max(1, r̂/3).

r̂ is the grain radius estimated from the mask alone, r̂ = 4.5·V/F with V the
foreground voxel count and F the number of foreground/background voxel faces
(for a digitised ball F ≈ 6πr², three projections of area πr² counted on both
sides, so V/F = 2r/9).

Periodic images (``periodic`` per axis, x y z): the image is one period of a
periodic structure; grains cut by a face are joined with their other part,
the erosion, distance transform, filters and watershed wrap around, and
centroids are computed with the minimum-image convention.

Large volumes are processed in slabs of slices (with a halo), so that the
temporaries of scipy and scikit-image stay a fraction of the volume; the
watershed floods the whole volume at once (periodic faces wrap in the kernel,
10 bytes per voxel: levels, labels and queue). The outputs are the mask
(bool) and the labels (int32).

References
----------
P. F. Felzenszwalb & D. P. Huttenlocher, "Distance transforms of sampled
functions", Theory of Computing 8 (2012) 415–428, DOI 10.4086/toc.2012.v008a019.
S. Beucher & F. Meyer, "The morphological approach to segmentation: the
watershed transformation", in *Mathematical Morphology in Image Processing*
(Marcel Dekker, 1993) 433–481, DOI 10.1201/9781482277234-12.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage, sparse
from scipy.sparse import csgraph

from morphopack.packing.errors import InputError

from .images import VoxelImage, check_finite, check_sigma, check_volume

SEPARATIONS = ("none", "erode", "watershed")
#: Slices per slab (the core of a block; halos are added on both sides).
SLAB = 48
_BIG = np.iinfo(np.int32).max


@dataclass
class Segmentation:
    """Labelled grains of an image.

    Attributes
    ----------
    labels : ndarray of int32, shape (nz, ny, nx)
        0 in the matrix, 1…n in the grains.
    n : int
        Number of grains.
    threshold : float
        Grey level used: inclusions are voxels > threshold (< with ``dark``).
    mask_voxels : int
        Voxels classified as inclusion by the threshold (before small grains
        are removed).
    periodic : ndarray of bool (3,), x y z
    method : str
        Separation method.
    parameters : dict
        Every parameter used, defaults resolved (for reports).
    seconds : dict
        Wall time of the steps: ``threshold`` (smoothing included),
        ``separate`` (labelling and separation), ``clean`` (small grains).
    """

    labels: np.ndarray
    n: int
    threshold: float
    mask_voxels: int
    periodic: np.ndarray
    method: str
    parameters: dict = field(default_factory=dict)
    seconds: dict = field(default_factory=dict)


# ---------------------------------------------------------------- slab helpers
def _periodic_zyx(periodic):
    flags = np.broadcast_to(np.asarray(periodic, dtype=bool), (3,))
    return tuple(bool(f) for f in flags[::-1])


def _slabs(n, size=SLAB):
    for k0 in range(0, n, size):
        yield k0, min(n, k0 + size)


def _block(array, k0, k1, halo, wrap):
    """Slices [k0 − halo, k1 + halo) of ``array`` along axis 0 (wrapped, or clipped at the ends),
    padded by ``halo`` on axes 1 and 2 where ``wrap`` says so (wrap mode).

    Returns (block, inner) with ``inner`` the index of the [k0, k1) part
    without the padding of axes 1, 2.
    """
    n = array.shape[0]
    if wrap[0]:
        start, stop = k0 - halo, k1 + halo
        if start >= 0 and stop <= n:
            block = array[start:stop]
        else:
            block = array[np.arange(start, stop) % n]
        first = halo
    else:
        start, stop = max(0, k0 - halo), min(n, k1 + halo)
        block = array[start:stop]
        first = k0 - start
    pads = [(0, 0), (halo, halo) if wrap[1] else (0, 0), (halo, halo) if wrap[2] else (0, 0)]
    if halo and (wrap[1] or wrap[2]):
        block = np.pad(block, pads, mode="wrap")
    inner = (
        slice(first, first + (k1 - k0)),
        slice(pads[1][0], block.shape[1] - pads[1][1]),
        slice(pads[2][0], block.shape[2] - pads[2][1]),
    )
    return block, inner


# ------------------------------------------------------------------ threshold
def otsu_threshold(data) -> float:
    """Otsu's threshold of a volume (histogram of 256 bins, or one bin per level for integer images).

    Computed slab by slab (no copy of the volume), on every second voxel per
    axis when the volume has more than 2²⁴ voxels. Raises InputError when every
    voxel has the same value.
    """
    from skimage.filters import threshold_otsu

    data = check_volume(data)
    if data.size > 2**24:  # every second voxel per axis: the histogram of 1/8 of the voxels
        data = data[::2, ::2, ::2]
    lo = min(float(np.min(data[k0:k1])) for k0, k1 in _slabs(data.shape[0]))
    hi = max(float(np.max(data[k0:k1])) for k0, k1 in _slabs(data.shape[0]))
    if lo == hi:
        raise InputError(f"image is uniform (every voxel = {lo:g}): no inclusions to segment")
    if data.dtype.kind in "biu" and hi - lo < 65536:
        counts = np.zeros(int(hi - lo) + 1, dtype=np.int64)
        for k0, k1 in _slabs(data.shape[0]):
            counts += np.bincount((np.asarray(data[k0:k1]).ravel().astype(np.int64) - int(lo)), minlength=counts.size)
        centres = np.arange(counts.size) + lo
    else:
        edges = np.linspace(lo, hi, 257)
        counts = np.zeros(256, dtype=np.int64)
        for k0, k1 in _slabs(data.shape[0]):
            counts += np.histogram(data[k0:k1], bins=edges)[0]
        centres = 0.5 * (edges[1:] + edges[:-1])
    keep = counts > 0
    return float(threshold_otsu(hist=(counts[keep], centres[keep])))


def binarize(data, threshold="otsu", *, dark=False, smooth=0.0, periodic=False):
    """Inclusion mask of a grey-level volume.

    Parameters
    ----------
    data : ndarray (nz, ny, nx)
    threshold : float or "otsu"
        Inclusions are voxels with value > threshold (< with ``dark``). Otsu's
        threshold is computed on the unsmoothed histogram.
    dark : bool
        Inclusions darker than the matrix.
    smooth : float
        Gaussian smoothing σ (voxels) applied before thresholding (0: none);
        computed in float32 slabs with a halo of ⌈4σ⌉ + 1, wrapped on periodic
        axes and replicated at other image faces.
    periodic : bool or (3,) bool, x y z

    Returns
    -------
    mask : ndarray of bool, t : float
    """
    data = check_volume(data)
    check_finite(data)
    if isinstance(threshold, str):
        if threshold.lower() != "otsu":
            raise InputError(f"threshold must be a number or 'otsu', got {threshold!r}")
        t = otsu_threshold(data)
    else:
        t = float(threshold)
        if not math.isfinite(t):
            raise InputError(f"threshold must be finite, got {threshold!r}")
    smooth = check_sigma(smooth, data.shape, "smoothing")
    wrap = _periodic_zyx(periodic)
    mask = np.empty(data.shape, dtype=bool)
    halo = int(math.ceil(4 * smooth)) + 1 if smooth > 0 else 0
    modes = ["wrap" if w else "nearest" for w in wrap]
    for k0, k1 in _slabs(data.shape[0]):
        if smooth > 0:
            block, inner = _block(data, k0, k1, halo, wrap)
            values = ndimage.gaussian_filter(block.astype(np.float32), smooth, mode=modes)[inner]
        else:
            values = data[k0:k1]
        if dark:
            np.less(values, t, out=mask[k0:k1])
        else:
            np.greater(values, t, out=mask[k0:k1])
    count = int(np.count_nonzero(mask))
    side = "below" if dark else "above"
    if count == 0:
        raise InputError(f"no voxel {side} the threshold {t:g}: the image is all matrix (one phase)")
    if count == mask.size:
        raise InputError(f"every voxel is {side} the threshold {t:g}: the image is all inclusion (one phase)")
    return mask, t


def estimate_radius(mask, periodic=False) -> float:
    """Grain radius r̂ = 4.5·V/F in voxels (module docstring); F counts faces across periodic faces too."""
    wrap = _periodic_zyx(periodic)
    volume = int(np.count_nonzero(mask))
    faces = 0
    for axis in range(3):
        a = np.moveaxis(mask, axis, 0)
        for k0, k1 in _slabs(a.shape[0] - 1):
            faces += int(np.count_nonzero(a[k0:k1] != a[k0 + 1:k1 + 1]))
        if wrap[axis]:
            faces += int(np.count_nonzero(a[0] != a[-1]))
    return 4.5 * volume / faces if faces else float(max(mask.shape))


# ------------------------------------------------------------------- labelling
def join_periodic(labels, n, periodic):
    """Merge labels that touch across opposite faces of periodic axes; relabel 1…m in place.

    Returns m. Face connectivity: voxel 0 and voxel n − 1 of a periodic axis
    are neighbours.
    """
    wrap = _periodic_zyx(periodic)
    rows, cols = [], []
    for axis in range(3):
        if not wrap[axis] or labels.shape[axis] < 2:
            continue
        a, b = labels.take(0, axis=axis), labels.take(-1, axis=axis)
        both = (a > 0) & (b > 0)
        rows.append(a[both])
        cols.append(b[both])
    if not rows or not sum(r.size for r in rows):
        return n
    rows, cols = np.concatenate(rows), np.concatenate(cols)
    graph = sparse.coo_matrix((np.ones(rows.size, np.int8), (rows, cols)), shape=(n + 1, n + 1))
    _, component = csgraph.connected_components(graph, directed=False)
    # renumber: 0 stays 0, components numbered in the order of their first label
    _, first, inverse = np.unique(component[1:], return_index=True, return_inverse=True)
    rank = np.empty(first.size, dtype=np.int32)
    rank[np.argsort(first, kind="stable")] = np.arange(1, first.size + 1, dtype=np.int32)
    mapping = np.zeros(n + 1, dtype=np.int32)
    mapping[1:] = rank[inverse]
    for k0, k1 in _slabs(labels.shape[0]):
        np.take(mapping, labels[k0:k1], out=labels[k0:k1])
    return int(first.size)


def label_components(mask, periodic=False, offset=0):
    """6-connected components of ``mask`` (joined across periodic faces).

    Returns (labels int32, n); labels start at ``offset`` + 1.
    """
    labels = np.zeros(mask.shape, dtype=np.int32)
    n = ndimage.label(mask, output=labels)
    n = join_periodic(labels, n, periodic)
    if offset and n:
        labels[labels > 0] += offset
    return labels, n


def _wrapping(labels, n, wrap):
    """Per periodic axis, the labels present on both of its faces (grains cut by that face)."""
    flags = []
    for axis in range(3):
        both = np.zeros(n + 1, dtype=bool)
        if wrap[axis]:
            low = np.zeros(n + 1, dtype=bool)
            low[np.unique(labels.take(0, axis=axis))] = True
            high = np.zeros(n + 1, dtype=bool)
            high[np.unique(labels.take(-1, axis=axis))] = True
            both = low & high
            both[0] = False
        flags.append(both)
    return flags


def label_moments(labels, n, periodic=False, slab=8, sparse=False):
    """Voxel count and centroid (array indices, z y x) of labels 1…n.

    Centroid = mean voxel index. On a periodic axis a grain present on both
    faces is unwrapped by moving its voxels of index ≥ n_axis/2 down by
    n_axis (so grains must be shorter than half the period), and the result
    is wrapped into [0, n_axis). Streams over slabs with per-label bincounts
    (no coordinate arrays): per voxel four bincount passes. ``sparse``: for
    images with few labelled voxels (e.g. cores), work on the list of them.

    Returns
    -------
    counts : ndarray (n + 1,) int64, centroids : ndarray (n + 1, 3) float64 (row 0 unused)
    """
    wrap = _periodic_zyx(periodic)
    if sparse:
        return _sparse_moments(labels, n, wrap)
    nz, ny, nx = labels.shape
    counts = np.zeros(n + 1, dtype=np.float64)
    sums = np.zeros((3, n + 1))
    upper = np.zeros((3, n + 1))  # voxels in the upper half of each periodic axis
    weight_y = np.tile(np.repeat(np.arange(ny, dtype=np.float64), nx), slab)
    weight_x = np.tile(np.arange(nx, dtype=np.float64), ny * slab)
    for k0 in range(0, nz, slab):
        k1 = min(nz, k0 + slab)
        block = np.asarray(labels[k0:k1])
        m = k1 - k0
        flat = block.reshape(-1)
        size = flat.size
        per_slice = [np.bincount(block[i].reshape(-1), minlength=n + 1) for i in range(m)]
        for i, c in enumerate(per_slice):
            counts += c
            sums[0] += (k0 + i) * c
            if wrap[0] and k0 + i >= nz / 2:
                upper[0] += c
        sums[1] += np.bincount(flat, weights=weight_y[:size], minlength=n + 1)
        sums[2] += np.bincount(flat, weights=weight_x[:size], minlength=n + 1)
        if wrap[1]:
            upper[1] += np.bincount(block[:, int(math.ceil(ny / 2)):, :].reshape(-1), minlength=n + 1)
        if wrap[2]:
            upper[2] += np.bincount(block[:, :, int(math.ceil(nx / 2)):].reshape(-1), minlength=n + 1)
    return _centroids(labels, n, wrap, counts, sums, upper)


def _centroids(labels, n, wrap, counts, sums, upper):
    """Counts and centroids from per-label sums; grains on both faces of a periodic axis moved down by
    a period for their voxels in the upper half (``upper`` counts them)."""
    shape = labels.shape
    flags = _wrapping(labels, n, wrap)
    centroids = np.zeros((n + 1, 3))
    filled = counts > 0
    for a in range(3):
        if wrap[a]:
            sums[a] -= shape[a] * upper[a] * flags[a]
        centroids[filled, a] = sums[a][filled] / counts[filled]
        if wrap[a]:
            centroids[:, a] = np.mod(centroids[:, a], shape[a])
    counts[0] = 0
    return counts.astype(np.int64), centroids


def _sparse_moments(labels, n, wrap):
    """label_moments on the list of labelled voxels (same unwrapping rule)."""
    shape = labels.shape
    plane = shape[1] * shape[2]
    counts = np.zeros(n + 1)
    sums = np.zeros((3, n + 1))
    upper = np.zeros((3, n + 1))
    for k0, k1 in _slabs(shape[0]):
        flat = np.asarray(labels[k0:k1]).reshape(-1)
        where = np.flatnonzero(flat)
        if not where.size:
            continue
        lab = flat[where]
        counts += np.bincount(lab, minlength=n + 1)
        coords = np.unravel_index(where + k0 * plane, shape)
        for a in range(3):
            sums[a] += np.bincount(lab, weights=coords[a], minlength=n + 1)
            if wrap[a]:
                high = coords[a] >= shape[a] / 2
                upper[a] += np.bincount(lab[high], minlength=n + 1)
    return _centroids(labels, n, wrap, counts, sums, upper)


def border_labels(labels, n, periodic=False) -> np.ndarray:
    """Boolean array (n + 1,): label touches a face of the image on a non-periodic axis."""
    wrap = _periodic_zyx(periodic)
    touched = np.zeros(n + 1, dtype=bool)
    for axis in range(3):
        if wrap[axis]:
            continue
        for face in (labels.take(0, axis=axis), labels.take(-1, axis=axis)):
            touched[np.unique(face)] = True
    touched[0] = False
    return touched


def _relabel_consecutive(labels, n):
    """Renumber the labels present to 1…m (in place); return m."""
    present = np.zeros(n + 1, dtype=bool)
    for k0, k1 in _slabs(labels.shape[0]):
        present[np.unique(labels[k0:k1])] = True
    present[0] = False
    mapping = np.zeros(n + 1, dtype=np.int32)
    mapping[present] = np.arange(1, int(present.sum()) + 1, dtype=np.int32)
    for k0, k1 in _slabs(labels.shape[0]):
        np.take(mapping, labels[k0:k1], out=labels[k0:k1])
    return int(present.sum())


def _add_unreached(labels, n, mask, periodic, attach=True):
    """Give the mask voxels still at 0 a grain.

    Each 6-connected component of them (periodic faces included) that touches
    labelled grains joins the grain it shares most faces with (``attach``;
    protrusions beyond the reach of the markers); the others become grains of
    their own, numbered n + 1, n + 2, … Works on the list of such voxels
    (a sparse graph), not on the volume.
    """
    wrap = _periodic_zyx(periodic)
    shape = labels.shape
    flat_labels = labels.reshape(-1)
    plane = shape[1] * shape[2]
    left = []
    for k0, k1 in _slabs(shape[0]):
        hit = np.flatnonzero(np.asarray(mask[k0:k1]) & (labels[k0:k1] == 0))
        if hit.size:
            left.append(hit + k0 * plane)
    if not left:
        return n
    left = np.concatenate(left)
    coords = np.unravel_index(left, shape)
    rows, cols, owner, touched = [], [], [], []
    for axis in range(3):
        for step in (-1, 1):
            c = coords[axis] + step
            if wrap[axis]:
                c %= shape[axis]
                valid = np.ones(c.size, dtype=bool)
            else:
                valid = (c >= 0) & (c < shape[axis])
            moved = [coords[a] if a != axis else c for a in range(3)]
            where = np.flatnonzero(valid)
            nb = np.ravel_multi_index([m[where] for m in moved], shape)
            pos = np.minimum(np.searchsorted(left, nb), left.size - 1)
            inside = left[pos] == nb
            rows.append(where[inside])
            cols.append(pos[inside])
            lab = flat_labels[nb[~inside]]
            keep = lab > 0
            owner.append(where[~inside][keep])
            touched.append(lab[keep])
    rows, cols = np.concatenate(rows), np.concatenate(cols)
    graph = sparse.coo_matrix((np.ones(rows.size, np.int8), (rows, cols)), shape=(left.size, left.size))
    m, component = csgraph.connected_components(graph, directed=False)
    target = np.zeros(m, dtype=np.int64)
    owner, touched = np.concatenate(owner), np.concatenate(touched).astype(np.int64)
    if attach and owner.size:
        key = component[owner].astype(np.int64) * (n + 1) + touched
        pairs, faces = np.unique(key, return_counts=True)
        comp, lab = pairs // (n + 1), pairs % (n + 1)
        order = np.lexsort((-faces, comp))  # per component, most faces first
        first = np.ones(order.size, dtype=bool)
        first[1:] = comp[order][1:] != comp[order][:-1]
        target[comp[order][first]] = lab[order][first]
    alone = target == 0
    target[alone] = n + 1 + np.arange(int(alone.sum()))
    flat_labels[left] = target[component]
    return n + int(alone.sum())


def remove_small(labels, n, min_volume, periodic=False):
    """Set grains of fewer than ``min_volume`` voxels to 0 and renumber; return the new count."""
    if min_volume <= 1 or n == 0:
        return n
    counts = np.zeros(n + 1, dtype=np.int64)
    for k0, k1 in _slabs(labels.shape[0]):
        counts += np.bincount(np.asarray(labels[k0:k1]).ravel(), minlength=n + 1)
    keep = counts >= min_volume
    keep[0] = False
    mapping = np.zeros(n + 1, dtype=np.int32)
    mapping[keep] = np.arange(1, int(keep.sum()) + 1, dtype=np.int32)
    for k0, k1 in _slabs(labels.shape[0]):
        np.take(mapping, labels[k0:k1], out=labels[k0:k1])
    return int(keep.sum())


# ------------------------------------------------------------------ separation
def ball_decomposition(radius):
    """(a, b) with a + b = e: an octahedron of L1 radius a (a 6-neighbour erosions) ⊕ a cube of
    half-width b (b 26-neighbour erosions) approximating the ball of radius e.

    The support function a·‖u‖∞ + b·‖u‖₁ equals e along the axes and the body
    diagonals for a = (√3 − 1)/(√3 − 1/√3)·e ≈ 0.634·e; along face diagonals
    it is 0.966·e.
    """
    e = int(radius)
    a = int(round(0.634 * e))
    return a, e - a


def erode_cores(mask, radius, periodic=False):
    """Mask eroded by (an approximation of) a ball of ``radius`` voxels: a 6-neighbour erosions then
    b 26-neighbour ones (see :func:`ball_decomposition`), wrapped on periodic axes; the outside of
    other faces counts as inclusion, so grains cut by the border keep a core."""
    wrap = _periodic_zyx(periodic)
    a, b = ball_decomposition(radius)
    cross = ndimage.generate_binary_structure(3, 1)
    cube = np.ones((3, 3, 3), dtype=bool)
    cores = np.empty(mask.shape, dtype=bool)
    for k0, k1 in _slabs(mask.shape[0], 2 * SLAB):
        block, inner = _block(mask, k0, k1, int(radius), wrap)
        if a:
            block = ndimage.binary_erosion(block, cross, iterations=a, border_value=1)
        if b:
            block = ndimage.binary_erosion(block, cube, iterations=b, border_value=1)
        cores[k0:k1] = block[inner]
    return cores


def _face_groups(labels, n, wrap):
    """Groups of labels joined across periodic faces: (group of each label 0…n, number of groups)."""
    rows, cols = [], []
    for axis in range(3):
        if wrap[axis] and labels.shape[axis] > 1:
            a, b = labels.take(0, axis=axis), labels.take(-1, axis=axis)
            both = (a > 0) & (b > 0)
            rows.append(a[both])
            cols.append(b[both])
    group = np.arange(n + 1)
    if rows and sum(r.size for r in rows):
        rows, cols = np.concatenate(rows), np.concatenate(cols)
        graph = sparse.coo_matrix((np.ones(rows.size, np.int8), (rows, cols)), shape=(n + 1, n + 1))
        _, component = csgraph.connected_components(graph, directed=False)
        _, first, inverse = np.unique(component[1:], return_index=True, return_inverse=True)
        rank = np.empty(first.size, dtype=np.int64)
        rank[np.argsort(first, kind="stable")] = np.arange(1, first.size + 1)
        group[1:] = rank[inverse]
    return group, int(group.max())


def _grouped_moments(counts, centroids, group, m, shape, wrap):
    """Counts and centroids of groups of labels, pieces shifted by whole periods next to the first piece."""
    total = np.zeros(m + 1)
    np.add.at(total, group, counts)
    ref = np.zeros((m + 1, 3))
    order = np.arange(group.size)[::-1]
    ref[group[order]] = centroids[order]  # the first label of each group wins
    shifted = centroids.copy()
    for a in range(3):
        if wrap[a]:
            d = centroids[:, a] - ref[group, a]
            shifted[:, a] -= shape[a] * np.rint(d / shape[a])
    sums = np.zeros((m + 1, 3))
    np.add.at(sums, group, shifted * counts[:, None])
    out = np.zeros((m + 1, 3))
    filled = total > 0
    out[filled] = sums[filled] / total[filled, None]
    for a in range(3):
        if wrap[a]:
            out[:, a] = np.mod(out[:, a], shape[a])
    return total, out


def separate_erode(mask, erosion, periodic=False, min_core=1):
    """Split touching grains by erosion and power-distance reassignment (module docstring).

    Cores of fewer than ``min_core`` voxels are discarded (bits of bridges
    between grains). Returns (labels int32, n).
    """
    wrap = _periodic_zyx(periodic)
    e = int(erosion)
    cores = erode_cores(mask, e, periodic) if e > 0 else mask.copy()
    raw = np.zeros(mask.shape, dtype=np.int32)
    n_raw = ndimage.label(cores, output=raw)
    del cores
    shape = np.array(mask.shape)
    counts, centres = label_moments(raw, n_raw, False, sparse=True)
    group, m = _face_groups(raw, n_raw, wrap)
    total, centres = _grouped_moments(counts, centres, group, m, shape, wrap)
    keep = total >= min_core
    keep[0] = False
    renumber = np.zeros(m + 1, dtype=np.int64)
    renumber[keep] = np.arange(1, int(keep.sum()) + 1)
    n = int(keep.sum())
    label_type = np.uint16 if n < 65535 else np.int32
    big = np.iinfo(label_type).max
    mapping = renumber[group].astype(label_type)  # raw core label → core id (0: dropped)
    centres = centres[keep]
    centres = np.vstack([np.zeros((1, 3)), centres])
    weight = np.concatenate([[0.0], ((3.0 * total[keep] / (4.0 * np.pi)) ** (1.0 / 3.0) + e) ** 2])
    labels = np.zeros(mask.shape, dtype=np.int32)
    k = e + 1
    size = 2 * k + 1
    for k0, k1 in _slabs(mask.shape[0]):
        raw_block, inner = _block(raw, k0, k1, k, wrap)
        block = np.take(mapping, raw_block)
        del raw_block
        high = ndimage.maximum_filter(block, size=size, mode="constant", cval=0)[inner]
        low = block
        low[block == 0] = big
        low = ndimage.minimum_filter(low, size=size, mode="constant", cval=big)[inner]
        m_slab = np.asarray(mask[k0:k1])
        out = labels[k0:k1]
        np.copyto(out, high, where=m_slab)
        idx = np.nonzero(m_slab & (low != high) & (high > 0))
        if idx[0].size:
            own = mapping[raw[k0:k1][idx]].astype(np.int64)
            x = np.stack([idx[0] + k0, idx[1], idx[2]], axis=1).astype(np.float64)
            a, b = low[idx].astype(np.int64), high[idx].astype(np.int64)

            def power(lab):
                d = x - centres[lab]
                for axis in range(3):
                    if wrap[axis]:
                        d[:, axis] -= shape[axis] * np.rint(d[:, axis] / shape[axis])
                return np.einsum("ij,ij->i", d, d) - weight[lab]

            out[idx] = np.where(own > 0, own, np.where(power(a) <= power(b), a, b))
    del raw
    n = _add_unreached(labels, n, mask, periodic)
    return labels, n


def _squared_distance(mask, periodic, halo):
    """Squared Euclidean distance transform (float32, integer values) of :func:`distance_transform`."""
    import edt

    from ._watershed_kernel import threads

    wrap = _periodic_zyx(periodic)
    halo = int(halo or 16)
    out = np.empty(mask.shape, dtype=np.float32)
    slabs = list(_slabs(mask.shape[0], max(2 * SLAB, 2**27 // max(1, mask.shape[1] * mask.shape[2]))))
    i = 0
    while i < len(slabs):
        k0, k1 = slabs[i]
        block, inner = _block(mask, k0, k1, halo, wrap)
        d2 = edt.edtsq(np.ascontiguousarray(block).view(np.uint8), black_border=False, parallel=threads())[inner]
        limit = halo if (any(wrap) or mask.shape[0] > block.shape[0]) else np.inf
        if d2.size and d2.max() > limit**2 and halo < max(mask.shape):
            halo *= 2
            continue
        out[k0:k1] = d2
        i += 1
    return out


def distance_transform(mask, periodic=False, halo=None):
    """Euclidean distance (voxels, float32) from each mask voxel to the nearest matrix voxel.

    The exact transform of the ``edt`` package (Felzenszwalb & Huttenlocher
    2012, one thread per core) on slabs of about 2²⁷ voxels with a halo H
    (default 16): a value d ≤ H is exact (the nearest matrix voxel lies within
    the block); H is doubled until every value is. Periodic axes wrap;
    non-periodic faces are not matrix.
    """
    return np.sqrt(_squared_distance(mask, periodic, halo))


def _chebyshev_groups(points, reach, box):
    """Connected groups of points closer than ``reach`` (max norm, ≤) in a box wrapped at ``box``.

    Returns the group of each point, 0…g − 1, numbered in the order of their first point.
    """
    from scipy.spatial import cKDTree

    pairs = cKDTree(points, boxsize=box).query_pairs(reach, p=np.inf, output_type="ndarray")
    graph = sparse.coo_matrix((np.ones(len(pairs), np.int8), (pairs[:, 0], pairs[:, 1])),
                              shape=(len(points), len(points)))
    _, component = csgraph.connected_components(graph, directed=False)
    _, first, inverse = np.unique(component, return_index=True, return_inverse=True)
    rank = np.empty(first.size, dtype=np.int64)
    rank[np.argsort(first, kind="stable")] = np.arange(first.size)
    return rank[inverse]


def find_markers(distance, mask, min_distance, min_peak, periodic=False):
    """Marker image (int32) of the watershed: maxima of D over a cube of half-width m with D ≥ h.

    Maximum voxels that are 26-connected (across periodic faces too) form a
    group; groups whose centroids (minimum image) lie within m of each other
    (max norm) form one marker. Markers are numbered in the raster order of
    their first voxel. Returns (markers, count).
    """
    return _markers(distance, mask, int(min_distance), float(min_peak), _periodic_zyx(periodic))


def _markers(values, mask, m, low, wrap):
    """:func:`find_markers` on any increasing function of D (``low`` the same function of h)."""
    from ._watershed_kernel import peak_candidates

    where = np.flatnonzero(peak_candidates(values, mask, low, m, wrap))
    markers = np.zeros(mask.shape, dtype=np.int32)
    if not where.size:
        return markers, 0
    shape = np.array(mask.shape, dtype=np.float64)
    periodic_axes = np.array(wrap)
    box = np.where(periodic_axes, shape, 4 * shape)  # closed axes: a box too large to wrap
    points = np.column_stack(np.unravel_index(where, mask.shape)).astype(np.float64)
    group = _chebyshev_groups(points, 1.0, box)
    _, first = np.unique(group, return_index=True)
    offset = points - points[first][group]
    offset[:, periodic_axes] -= shape[periodic_axes] * np.rint(offset[:, periodic_axes] / shape[periodic_axes])
    size = np.bincount(group)
    centres = points[first] + np.column_stack([np.bincount(group, offset[:, a]) for a in range(3)]) / size[:, None]
    centres[:, periodic_axes] = np.mod(centres[:, periodic_axes], shape[periodic_axes])
    marker = _chebyshev_groups(centres, float(max(m, 1)), box)[group] + 1
    markers.reshape(-1)[where] = marker
    return markers, int(marker.max())


def separate_watershed(mask, min_distance, min_peak, periodic=False, halo=None):
    """Distance-transform watershed (module docstring). Returns (labels int32, n).

    ``halo``: first halo of the distance transform's slabs (see
    :func:`distance_transform`). The flooding (a hierarchical queue, see
    :mod:`analysis._watershed_kernel`) gives the labels of scikit-image's
    ``watershed(-D, markers, mask=mask)`` and wraps around periodic faces.
    Memory: the mask, 4 bytes per voxel for D², then 10 for the labels,
    levels and queue.
    """
    from ._watershed_kernel import flood, squared_levels

    wrap = _periodic_zyx(periodic)
    squared = _squared_distance(mask, periodic, halo)
    labels, n = _markers(squared, mask, int(min_distance), float(min_peak) ** 2, wrap)
    level_type = np.uint16 if float(squared.max()) < 65000 else np.uint32
    none = level_type(np.iinfo(level_type).max)
    levels = np.empty(mask.shape, dtype=level_type)
    squared_levels(squared, mask, levels, none)
    del squared
    queue = np.empty(int(np.count_nonzero(mask)), dtype=np.int32 if mask.size < 2**31 else np.int64)
    flood(levels, labels, none, wrap, queue)
    del levels, queue
    n = _add_unreached(labels, n, mask, periodic)
    return labels, n


# ------------------------------------------------------------------- pipeline
def separation_parameters(separate, r_hat, *, erosion=None, min_core=None, min_distance=None, min_peak=None) -> dict:
    """The parameters of a separation method, defaults resolved from the radius estimate ``r_hat`` (voxels).

    ``erode``: ``erosion_radius_voxels`` e (default max(1, round(0.45·r̂))),
    ``reach_voxels`` e + 1, ``min_core_voxels`` (default the volume of a ball
    of radius (r̂ − e)/3, at least 1); ``watershed``: ``min_distance_voxels``
    m (default max(1, round(r̂/2))), ``min_peak_voxels`` h (default
    max(1, r̂/3)); ``none``: no parameter. Raises InputError for a value out
    of range.
    """
    if separate == "erode":
        e = int(erosion) if erosion is not None else max(1, int(round(0.45 * r_hat)))
        if e < 0:
            raise InputError(f"erosion radius must be >= 0 voxels, got {e}")
        core = int(min_core) if min_core is not None else max(
            1, int(round(4.0 / 3.0 * math.pi * max((r_hat - e) / 3.0, 0.0) ** 3)))
        return {"erosion_radius_voxels": e, "reach_voxels": e + 1, "min_core_voxels": core}
    if separate == "watershed":
        m = int(min_distance) if min_distance is not None else max(1, int(round(r_hat / 2)))
        h = float(min_peak) if min_peak is not None else max(1.0, r_hat / 3)
        if m < 1 or not h > 0:
            raise InputError(f"watershed needs min_distance >= 1 and min_peak > 0, got {m} and {h:g}")
        return {"min_distance_voxels": m, "min_peak_voxels": h}
    return {}


def separate_mask(mask, method, parameters, periodic=False):
    """Labels (int32) and count of the grains of ``mask`` separated by ``method`` (none, erode, watershed)
    with the ``parameters`` of :func:`separation_parameters`."""
    if method == "none":
        return label_components(mask, periodic)
    if method == "erode":
        return separate_erode(mask, parameters["erosion_radius_voxels"], periodic, parameters["min_core_voxels"])
    return separate_watershed(mask, parameters["min_distance_voxels"], parameters["min_peak_voxels"], periodic)


def segment(image, threshold="otsu", *, dark=False, smooth=0.0, separate="erode", erosion=None,
            min_core=None, min_distance=None, min_peak=None, min_volume=1, periodic=False) -> Segmentation:
    """Threshold, label and (optionally) separate the inclusions of a 3D image.

    Parameters
    ----------
    image : VoxelImage or ndarray (nz, ny, nx)
    threshold : float or "otsu"
        See :func:`binarize`.
    dark : bool
        Inclusions darker than the matrix.
    smooth : float
        Gaussian smoothing σ before thresholding, voxels (0: none).
    separate : {"none", "erode", "watershed"}
        Separation of touching grains (module docstring).
    erosion : int, optional
        ``erode``: ball radius e in voxels (default max(1, round(0.45·r̂))).
    min_core : int, optional
        ``erode``: cores of fewer voxels are not markers (default the volume
        of a ball of radius (r̂ − e)/3, at least 1).
    min_distance : int, optional
        ``watershed``: half-width m of the maximum filter, voxels (default
        max(1, round(r̂/2))).
    min_peak : float, optional
        ``watershed``: smallest distance value h of a marker, voxels (default
        max(1, r̂/3)).
    min_volume : int
        Grains of fewer voxels are dropped (returned to the matrix).
    periodic : bool or (3,) bool, x y z
        The image is one period of a periodic structure.

    Returns
    -------
    Segmentation
    """
    data = image.data if isinstance(image, VoxelImage) else check_volume(image)
    if separate not in SEPARATIONS:
        raise InputError(f"unknown separation {separate!r}; choose one of {', '.join(SEPARATIONS)}")
    min_volume = int(min_volume)
    if min_volume < 1:
        raise InputError(f"min_volume must be >= 1 voxel, got {min_volume}")
    periodic3 = np.broadcast_to(np.asarray(periodic, dtype=bool), (3,)).copy()
    clock = [time.perf_counter()]
    mask, t = binarize(data, threshold, dark=dark, smooth=smooth, periodic=periodic3)
    mask_voxels = int(np.count_nonzero(mask))
    clock.append(time.perf_counter())
    params = {"threshold": t, "threshold_method": "otsu" if isinstance(threshold, str) else "value",
              "dark": bool(dark), "smooth_sigma_voxels": float(smooth), "min_volume_voxels": min_volume,
              "connectivity": 6, "periodic": periodic3.tolist()}
    r_hat = None
    if separate != "none":
        r_hat = estimate_radius(mask, periodic3)
        params["radius_estimate_voxels"] = r_hat
    params.update(separation_parameters(separate, r_hat, erosion=erosion,
                                        min_core=min_core, min_distance=min_distance, min_peak=min_peak))
    labels, n = separate_mask(mask, separate, params, periodic3)
    del mask
    clock.append(time.perf_counter())
    n = remove_small(labels, n, min_volume, periodic3)
    clock.append(time.perf_counter())
    seconds = {name: clock[i + 1] - clock[i] for i, name in enumerate(("threshold", "separate", "clean"))}
    return Segmentation(labels, n, t, mask_voxels, periodic3, separate, params, seconds)
