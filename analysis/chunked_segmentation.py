"""Out-of-core segmentation of a memory-mapped 3D image, chunk by chunk on Dask.

The image is cut into cubic chunks of edge c (the *cores*); each core is
segmented together with a halo of H voxels around it (``dask.array.map_overlap``
on the memory-mapped file, clipped at the image faces) by the in-memory
methods of :mod:`analysis.segmentation`. The result equals the in-memory
segmentation grain for grain because:

* the threshold is global: Otsu's threshold from the histogram summed over
  the chunks (the same voxels and bins as :func:`analysis.segmentation.otsu_threshold`);
  the radius estimate r̂ = 4.5·V/F (hence every default separation
  parameter) is global too, V and F summed over the cores;
* every step is local: the smoothing reaches ⌈4σ⌉ + 1 voxels, the erosion
  and the power-distance reassignment e + 1, the distance transform D of a
  voxel is exact when its nearest matrix voxel lies in the block, the
  markers look m voxels around, and a grain's flood is decided by its own
  marker and those of its neighbours;
* a grain is identified by its *key*, the raster index
  (z·n_y + y)·n_x + x of its first voxel in the image, which every chunk
  that sees the whole grain computes alike; so the pieces of a grain in
  several cores get one label (the labels are merged across the chunk faces
  by key), and a grain is *owned* (measured: voxels, centroid, border flag,
  sphericity) by the one chunk whose core holds its first voxel.

A chunk is accepted when every grain that has a voxel in its core stays
clear of the faces where the block cuts the image by the largest extent of
these grains plus the smoothing reach (so that the grain and its neighbours,
their cores, markers and distances, are computed as in the whole image:
within a grain's extent of a cut face the erosion, the distance transform
and the markers differ; a connected component of ``none`` needs only to not
touch a cut face); otherwise the chunk is
segmented again with the halo grown by the voxels missing. The default halo,
H = ⌈5·r̂⌉ (2.5 mean grain diameters, at least the reach of the separation),
holds the grains of most chunks at once. Labels are numbered 1…n in the
raster order of the grains' first voxels (as :func:`scipy.ndimage.label`
numbers components; the in-memory erode and watershed number them by their
markers instead: the same grains under other numbers).

Memory: per running chunk the block (c + 2H)³ in the image type plus about
26 bytes per voxel (mask, distance, levels, labels, queue; measured by
``benchmarks/image_out_of_core.py``), and the chunks Dask keeps for the halos
of their neighbours; :func:`chunked_bytes` estimates it. Periodic images and
fields of view (masks, phases) are segmented in memory only.

References
----------
M. Rocklin, "Dask: parallel computation with blocked algorithms and task
scheduling", Proc. 14th Python in Science Conf. (2015) 130–136,
DOI 10.25080/Majora-7b98e3ed-013.
N. Otsu, "A threshold selection method from gray-level histograms", IEEE
Trans. Syst. Man Cybern. 9 (1979) 62–66, DOI 10.1109/TSMC.1979.4310076.
"""

from __future__ import annotations

import functools
import math
import os
import time
from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

from morphopack.packing.errors import InputError

from .grain_shapes import sphericity
from .granulometry import Grains, grains_from_moments
from .images import read_image
from .segmentation import SEPARATIONS, separate_mask, separation_parameters

#: Working bytes per block voxel on top of the image type (mask, float32 D², levels, int32 labels and queue).
BYTES_PER_BLOCK_VOXEL = 26
#: Default halo in units of the radius estimate r̂.
HALO_RADII = 5.0
#: Voxels above which Otsu's histogram is taken on every second voxel per axis (as in memory).
SUBSAMPLE = 2**24


@dataclass(frozen=True)
class ImageSource:
    """A memory-mapped image that pickles as its path and reading options (for Dask workers).

    Indexing returns a numpy array (a copy) of the selected voxels. The file
    is memory-mapped afresh for each read and unmapped after it, so that the
    pages read do not stay in the process's resident memory; an image that
    cannot be memory-mapped (compressed TIFF, VTK) is read once per process.
    """

    path: str
    options: tuple = ()

    @property
    def image(self):
        """The :class:`~analysis.images.VoxelImage` (memory-mapped where the format allows)."""
        if self._header[2]:
            return read_image(self.path, **dict(self.options))
        return _open(self.path, self.options, _stamp(self.path))

    @property
    def _header(self):
        return _header(self.path, self.options, _stamp(self.path))

    @property
    def shape(self):
        return self._header[0]

    @property
    def dtype(self):
        return self._header[1]

    @property
    def ndim(self):
        return 3

    def __getitem__(self, key):
        data = self.image.data
        out = np.array(data[key])
        del data
        return out


def _stamp(path):
    """(modification time, size) of a file or folder: a changed file is read again."""
    info = os.stat(path)
    return info.st_mtime_ns, info.st_size


@functools.lru_cache(maxsize=4)
def _header(path, options, stamp):
    """(shape, dtype, memory-mapped) of an image."""
    data = read_image(path, **dict(options)).data
    return tuple(int(s) for s in data.shape), data.dtype, isinstance(data, np.memmap)


@functools.lru_cache(maxsize=2)
def _open(path, options, stamp):
    """An image that cannot be memory-mapped, read once per process."""
    return read_image(path, **dict(options))


@dataclass
class ChunkedSegmentation:
    """Grains of an image segmented chunk by chunk (arrays of length n, grain k has label k + 1).

    Attributes
    ----------
    n : int
    voxels : ndarray int64
    centroids : ndarray (n, 3) float64
        Mean voxel index, z y x.
    border : ndarray bool
        Touches a face of the image.
    sphericity : ndarray float64
        Wadell's sphericity (:func:`analysis.grain_shapes.sphericity`).
    threshold : float
    mask_voxels : int
    parameters : dict
        Every parameter used, defaults resolved, chunking included.
    middle : ndarray int32 (ny, nx)
        Labels of the middle z slice (for pictures).
    labels : path or None
        The label image written (``.npy``, int32), if asked for.
    seconds : dict
    """

    n: int
    voxels: np.ndarray
    centroids: np.ndarray
    border: np.ndarray
    sphericity: np.ndarray
    threshold: float
    mask_voxels: int
    parameters: dict = field(default_factory=dict)
    middle: np.ndarray | None = None
    labels: object = None
    seconds: dict = field(default_factory=dict)

    def grains(self, image) -> Grains:
        """The :class:`~analysis.granulometry.Grains` (geometry of ``image``, the image segmented)."""
        return grains_from_moments(self.voxels, self.centroids, self.border, image, False, self.mask_voxels)


# ------------------------------------------------------------------ Dask plumbing
def _grid(shape, chunks):
    """Core chunk edges per axis, as ``dask.array`` chunks (the last one shorter)."""
    return tuple(tuple(min(chunks, n - k) for k in range(0, n, chunks)) for n in shape)


def _starts(grid):
    return [np.concatenate([[0], np.cumsum(axis)[:-1]]).astype(int) for axis in grid]


def image_array(source, chunks):
    """``dask.array`` view of ``source`` in cubic chunks of ``chunks`` voxels."""
    import dask.array as da

    return da.from_array(source, chunks=_grid(source.shape, chunks), asarray=False,
                         meta=np.empty((0, 0, 0), dtype=source.dtype), name=f"image-{source.path}-{chunks}")


def _cell(function):
    """``function`` returning an object as a (1, 1, 1) object block (a task result of ``map_overlap``)."""

    @functools.wraps(function)
    def wrapped(block, block_id=None, **kwargs):
        out = np.empty((1, 1, 1), dtype=object)
        out[0, 0, 0] = function(block, block_id, **kwargs)
        return out

    return wrapped


def map_chunks(function, array, depth, client=None, progress=False, desc="chunks", **kwargs):
    """Results of ``function(block, block_id, **kwargs)`` on every chunk of ``array`` with a halo of ``depth``.

    ``dask.array.map_overlap`` (halos clipped at the image faces; at most the
    smallest chunk edge deep, passed to ``function`` as ``given``); run on
    ``client`` (a :class:`distributed.Client`) or on Dask's local threaded
    scheduler. A tqdm bar counts the chunks done when ``progress``. Returns
    the results in chunk order (C order of the chunk grid).
    """
    import dask
    import dask.array as da
    from tqdm import tqdm

    depth = int(min(depth, *(min(axis) for axis in array.chunks)))  # deeper halos are read by the task itself
    cells = da.map_overlap(_cell(function), array, depth=depth, boundary="none", trim=False, dtype=object,
                           chunks=(1, 1, 1), meta=np.empty((0, 0, 0), dtype=object), given=depth, **kwargs)
    tasks = cells.to_delayed().ravel().tolist()
    results = [None] * len(tasks)
    with tqdm(total=len(tasks), desc=desc, unit="chunk", disable=not progress) as bar:
        if client is not None:
            from distributed import as_completed

            futures = client.compute(tasks)
            index = {future.key: i for i, future in enumerate(futures)}
            for future in as_completed(futures):
                results[index[future.key]] = future.result()[0, 0, 0]
                future.release()
                bar.update(1)
            return results
        from dask.callbacks import Callback

        names = {task.key for task in tasks}

        class Progress(Callback):
            def _posttask(self, key, result, dsk, state, worker_id):
                if key in names:
                    bar.update(1)

        with Progress():
            values = dask.compute(*tasks, scheduler="threads")
        return [value[0, 0, 0] for value in values]


def _block_bounds(block_id, grid, starts, shape, halo):
    """(core start, core stop, block start, block stop) per axis, the block clipped at the image."""
    c0 = np.array([starts[a][block_id[a]] for a in range(3)])
    c1 = c0 + np.array([grid[a][block_id[a]] for a in range(3)])
    b0 = np.maximum(0, c0 - halo)
    b1 = np.minimum(np.array(shape), c1 + halo)
    return c0, c1, b0, b1


def _fetch(block, block_id, source, grid, starts, shape, given, wanted):
    """(block with a halo of ``wanted``, its bounds): Dask's block of halo ``given``, cropped, or read from ``source``."""
    bounds = _block_bounds(block_id, grid, starts, shape, wanted)
    b0, b1 = bounds[2:]
    if wanted <= given:
        g0 = _block_bounds(block_id, grid, starts, shape, given)[2]
        return block[tuple(slice(lo - g, hi - g) for lo, hi, g in zip(b0, b1, g0))], bounds
    return source[tuple(slice(lo, hi) for lo, hi in zip(b0, b1))], bounds


# ------------------------------------------------------------------ thresholds
def _mask(block, threshold, dark, smooth):
    """Inclusion mask of a block (Gaussian smoothing in float32, replicated faces: as in memory)."""
    values = ndimage.gaussian_filter(block.astype(np.float32), smooth, mode="nearest") if smooth > 0 else block
    return np.less(values, threshold) if dark else np.greater(values, threshold)


def smoothing_reach(smooth) -> int:
    """Voxels a smoothing of σ = ``smooth`` reaches: ⌈4σ⌉ + 1 (0 without smoothing)."""
    return int(math.ceil(4 * smooth)) + 1 if smooth > 0 else 0


def global_threshold(array, client=None):
    """Otsu's threshold of a chunked volume, from its histogram summed over the chunks.

    Same voxels (every second one per axis above 2²⁴ voxels) and bins (one
    per level for integer images spanning < 65536 levels, else 256 between
    the extremes) as :func:`analysis.segmentation.otsu_threshold`, hence the
    same value.
    """
    import dask
    from skimage.filters import threshold_otsu

    data = array[::2, ::2, ::2] if array.size > SUBSAMPLE else array
    lo, hi = _compute([data.min(), data.max()], client)
    lo, hi = float(lo), float(hi)
    if lo == hi:
        raise InputError(f"image is uniform (every voxel = {lo:g}): no inclusions to segment")
    blocks = data.to_delayed().ravel().tolist()
    if data.dtype.kind in "biu" and hi - lo < 65536:
        size = int(hi - lo) + 1
        parts = [dask.delayed(_level_counts)(b, int(lo), size) for b in blocks]
        centres = np.arange(size) + lo
    else:
        edges = np.linspace(lo, hi, 257)
        parts = [dask.delayed(_bin_counts)(b, edges) for b in blocks]
        centres = 0.5 * (edges[1:] + edges[:-1])
    counts = _compute([dask.delayed(sum)(parts)], client)[0]
    keep = counts > 0
    return float(threshold_otsu(hist=(counts[keep], centres[keep])))


def _compute(values, client):
    """Values of a list of Dask collections, on ``client`` or the local threaded scheduler."""
    import dask

    if client is not None:
        return client.gather(client.compute(values))
    return list(dask.compute(*values, scheduler="threads"))


def _level_counts(block, lo, size):
    return np.bincount(np.asarray(block).ravel().astype(np.int64) - lo, minlength=size)


def _bin_counts(block, edges):
    return np.histogram(block, bins=edges)[0]


def _faces(block, block_id, *, source, given, grid, starts, shape, threshold, dark, smooth):
    """(mask voxels, mask/matrix faces) of a core (each face counted by the core of its lower voxel)."""
    block, (c0, c1, b0, b1) = _fetch(block, block_id, source, grid, starts, shape, given, smoothing_reach(smooth) + 1)
    mask = _mask(block, threshold, dark, smooth)
    core = tuple(slice(lo - b, hi - b) for lo, hi, b in zip(c0, c1, b0))
    faces = 0
    for axis in range(3):
        stop = min(c1[axis], shape[axis] - 1) - b0[axis]
        lower = list(core)
        lower[axis] = slice(c0[axis] - b0[axis], stop)
        upper = list(core)
        upper[axis] = slice(c0[axis] - b0[axis] + 1, stop + 1)
        faces += int(np.count_nonzero(mask[tuple(lower)] != mask[tuple(upper)]))
    return int(np.count_nonzero(mask[core])), faces


# ------------------------------------------------------------------ one chunk
def _segment_block(block, block_id, *, source, given, halo, grid, starts, shape, threshold, dark, smooth, method,
                   parameters, labels_path, shapes):
    """Segment one chunk with a halo of ``halo`` (grown until it holds the grains of the core: module
    docstring); measure the grains it owns, write its core labels (local numbers) into ``labels_path``."""
    reach = smoothing_reach(smooth)
    wanted = halo
    while True:
        data, (c0, c1, b0, b1) = _fetch(block, block_id, source, grid, starts, shape, given, wanted)
        mask = _mask(data, threshold, dark, smooth)
        del data
        core = tuple(slice(lo - b, hi - b) for lo, hi, b in zip(c0, c1, b0))
        mask_voxels = int(np.count_nonzero(mask[core]))
        labels, n = separate_mask(mask, method, parameters)
        del mask
        present = np.flatnonzero(np.bincount(labels[core].ravel(), minlength=n + 1)[1:]) + 1
        boxes = ndimage.find_objects(labels, max_label=n)
        lacking = _shortfall([boxes[k - 1] for k in present], labels.shape, b0 > 0, b1 < np.array(shape), reach,
                             method != "none")
        if lacking <= 0 or (b0 == 0).all() and (b1 == np.array(shape)).all():
            break
        wanted += lacking
    keys = np.zeros(n + 1, dtype=np.int64)
    owned = []
    for k in present:
        box = boxes[k - 1]
        first = np.unravel_index(int(np.argmax(labels[box] == k)), tuple(s.stop - s.start for s in box))
        z, y, x = (int(f + s.start + b) for f, s, b in zip(first, box, b0))
        keys[k] = (z * shape[1] + y) * shape[2] + x + 1  # 0 is the matrix
        if c0[0] <= z < c1[0] and c0[1] <= y < c1[1] and c0[2] <= x < c1[2]:
            owned.append(k)
    owned = np.array(owned, dtype=np.int64)
    voxels = np.zeros(owned.size, dtype=np.int64)
    sums = np.zeros((owned.size, 3))
    border = np.zeros(owned.size, dtype=bool)
    for i, k in enumerate(owned):
        box = boxes[k - 1]
        where = np.nonzero(labels[box] == k)
        voxels[i] = where[0].size
        for a in range(3):
            sums[i, a] = float(np.sum(where[a], dtype=np.int64) + voxels[i] * (box[a].start + b0[a]))
            border[i] |= box[a].start + b0[a] == 0 or box[a].stop + b0[a] == shape[a]
    mapping = np.zeros(n + 1, dtype=np.int32)
    mapping[owned] = np.arange(1, owned.size + 1, dtype=np.int32)
    psi = sphericity(np.take(mapping, labels), int(owned.size)) if shapes and owned.size else np.full(owned.size, np.nan)
    core_labels = labels[core]
    if labels_path is not None:
        out = np.load(labels_path, mmap_mode="r+")
        out[tuple(slice(lo, hi) for lo, hi in zip(c0, c1))] = core_labels
        out.flush()
        del out
    middle = shape[0] // 2
    section = core_labels[middle - c0[0]].copy() if c0[0] <= middle < c1[0] else None
    return {"keys": keys, "owned": keys[owned], "voxels": voxels, "sums": sums, "border": border, "psi": psi,
            "mask_voxels": mask_voxels, "halo": int(wanted), "section": section,
            "core": (c0, c1)}


def _shortfall(boxes, size, cut_low, cut_high, reach, neighbours=True) -> int:
    """Voxels of halo missing: every box (a grain with voxels in the core) must stay clear of the faces where
    the block cuts the image by the largest extent of these boxes plus ``reach`` (by ``reach`` + 1 without
    ``neighbours``: a connected component depends on itself only). 0 or less when none is missing."""
    if not boxes:
        return 0
    start = np.array([[s.start for s in box] for box in boxes])
    stop = np.array([[s.stop for s in box] for box in boxes])
    band = (int((stop - start).max()) if neighbours else 1) + reach
    low = np.where(cut_low, band - start, 0)
    high = np.where(cut_high, band - (np.asarray(size) - stop), 0)
    return int(max(low.max(), high.max()))


# ------------------------------------------------------------------ pipeline
def chunked_bytes(shape, dtype, chunks, halo, workers=None) -> float:
    """Estimated peak bytes of a chunked segmentation.

    ``workers`` (default one per core: the threads of Dask's local
    scheduler) blocks of (c + 2H)³ voxels at the image's bytes plus
    :data:`BYTES_PER_BLOCK_VOXEL` each, plus the image chunks of two layers of
    the chunk grid kept for the halos of their neighbours.
    """
    workers = (os.cpu_count() or 1) if workers is None else workers
    edge = [min(n, chunks + 2 * halo) for n in shape]
    item = np.dtype(dtype).itemsize
    block = math.prod(float(e) for e in edge) * (item + BYTES_PER_BLOCK_VOXEL)
    layers = 2.0 * min(chunks, shape[0]) * float(shape[1]) * float(shape[2]) * item
    return workers * block + layers


def segment_chunked(path, chunks, *, read_options=None, threshold="otsu", dark=False, smooth=0.0, separate="erode",
                    erosion=None, min_core=None, min_distance=None, min_peak=None, min_volume=1, periodic=None,
                    halo=None,
                    client=None, labels_path=None, shapes=True, progress=False) -> ChunkedSegmentation:
    """Segment the image at ``path`` chunk by chunk (module docstring); same options as
    :func:`analysis.segmentation.segment`.

    Parameters
    ----------
    path : path
        The image (memory-mapped: raw, .npy, uncompressed TIFF).
    chunks : int
        Core chunk edge c, voxels.
    read_options : dict, optional
        Keyword arguments of :func:`analysis.images.read_image`.
    periodic : bool, optional
        Must be false (default: the image's metadata): periodic images are segmented in memory.
    halo : int, optional
        First halo H (voxels; default ⌈5·r̂⌉, at least the reach of the
        separation); grown for a chunk whose grains it does not hold.
    client : distributed.Client, optional
        Run on this Dask cluster (workers must see ``path`` and
        ``labels_path``); default Dask's local threaded scheduler.
    labels_path : path, optional
        Write the int32 label image there (``.npy``, memory-mapped, chunk by chunk).
    shapes : bool
        Measure the sphericity of every grain (else NaN).
    progress : bool
        tqdm bars over the chunks.
    """
    start = time.perf_counter()
    if separate not in SEPARATIONS:
        raise InputError(f"unknown separation {separate!r}; choose one of {', '.join(SEPARATIONS)}")
    chunks = int(chunks)
    if chunks < 8:
        raise InputError(f"--chunks must be at least 8 voxels, got {chunks}")
    min_volume = int(min_volume)
    if min_volume < 1:
        raise InputError(f"min_volume must be >= 1 voxel, got {min_volume}")
    source = ImageSource(str(path), tuple(sorted((read_options or {}).items())))
    image = source.image
    if np.any(image.periodic if periodic is None else periodic):
        raise InputError(f"{path}: a periodic image is segmented in memory only (drop --chunks, or --no-periodic)")
    shape = tuple(int(s) for s in image.data.shape)
    array = image_array(source, chunks)
    grid = _grid(shape, chunks)
    starts = _starts(grid)
    smooth = float(smooth)
    reach = smoothing_reach(smooth)
    clock = {"start": time.perf_counter()}
    if isinstance(threshold, str):
        if threshold.lower() != "otsu":
            raise InputError(f"threshold must be a number or 'otsu', got {threshold!r}")
        t = global_threshold(array, client)
    else:
        t = float(threshold)
        if not math.isfinite(t):
            raise InputError(f"threshold must be finite, got {threshold!r}")
    common = {"grid": grid, "starts": starts, "shape": shape, "threshold": t, "dark": bool(dark), "smooth": smooth}
    params = {"threshold": t, "threshold_method": "otsu" if isinstance(threshold, str) else "value",
              "dark": bool(dark), "smooth_sigma_voxels": smooth, "min_volume_voxels": min_volume,
              "connectivity": 6, "periodic": [False, False, False]}
    needs_radius = halo is None or (separate == "erode" and erosion is None) or (
        separate == "watershed" and (min_distance is None or min_peak is None))
    r_hat = None
    if needs_radius:
        counts = map_chunks(_faces, array, reach + 1, client, progress, "radius", source=source, **common)
        volume, faces = (sum(c[i] for c in counts) for i in range(2))
        if volume == 0:
            raise InputError(f"no voxel {'below' if dark else 'above'} the threshold {t:g}: the image is all matrix "
                             f"(one phase)")
        r_hat = 4.5 * volume / faces if faces else float(max(shape))
        if separate != "none":
            params["radius_estimate_voxels"] = r_hat
    params.update(separation_parameters(separate, r_hat, erosion=erosion, min_core=min_core,
                                        min_distance=min_distance, min_peak=min_peak))
    reach_separation = params.get("reach_voxels", params.get("min_distance_voxels", 1))
    halo = int(halo) if halo is not None else int(math.ceil(HALO_RADII * r_hat))
    halo = max(halo, reach_separation + reach, 1)
    clock["radius"] = time.perf_counter()
    if labels_path is not None:
        np.lib.format.open_memmap(labels_path, mode="w+", dtype=np.int32, shape=shape).flush()
    parts = map_chunks(_segment_block, array, halo, client, progress, "segment", source=source, halo=halo,
                       method=separate, parameters=params, labels_path=None if labels_path is None else str(labels_path),
                       shapes=bool(shapes), **common)
    clock["segment"] = time.perf_counter()
    keys = np.concatenate([p["owned"] for p in parts])
    voxels = np.concatenate([p["voxels"] for p in parts])
    sums = np.concatenate([p["sums"] for p in parts])
    border = np.concatenate([p["border"] for p in parts])
    psi = np.concatenate([p["psi"] for p in parts])
    mask_voxels = sum(p["mask_voxels"] for p in parts)
    if mask_voxels == 0:
        raise InputError(f"no voxel {'below' if dark else 'above'} the threshold {t:g}: the image is all matrix "
                         f"(one phase)")
    order = np.argsort(keys, kind="stable")
    keep = order[voxels[order] >= min_volume]
    ranked = keys[keep]  # keys of the grains kept, sorted: label k + 1 is ranked[k]
    middle = np.zeros(shape[1:], dtype=np.int32)
    for part in parts:
        ids = _global_ids(part["keys"], ranked)
        c0, c1 = part["core"]
        if part["section"] is not None:
            middle[c0[1]:c1[1], c0[2]:c1[2]] = np.take(ids, part["section"])
        if labels_path is not None:
            out = np.load(labels_path, mmap_mode="r+")
            region = tuple(slice(lo, hi) for lo, hi in zip(c0, c1))
            out[region] = np.take(ids, out[region])
            out.flush()
            del out
    params.update({"chunk_voxels": chunks, "halo_voxels": halo, "largest_halo_voxels": max(p["halo"] for p in parts),
                   "chunks": len(parts), "scheduler": "distributed" if client is not None else "threads"})
    n = int(keep.size)
    clock["merge"] = time.perf_counter()
    seconds = {"threshold_and_radius": clock["radius"] - clock["start"], "segment": clock["segment"] - clock["radius"],
               "merge": clock["merge"] - clock["segment"], "total": clock["merge"] - start}
    return ChunkedSegmentation(n, voxels[keep], sums[keep] / voxels[keep, None], border[keep], psi[keep], t,
                               mask_voxels, params, middle, labels_path, seconds)


def _global_ids(keys, ranked):
    """Global label of each local label (0: matrix or a grain dropped as too small)."""
    pos = np.searchsorted(ranked, keys)
    pos = np.minimum(pos, max(ranked.size - 1, 0))
    found = (keys > 0) & (ranked.size > 0)
    found &= ranked[pos] == keys if ranked.size else False
    return np.where(found, pos + 1, 0).astype(np.int32)

