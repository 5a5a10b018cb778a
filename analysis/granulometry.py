"""Granulometry of segmented grains: volumes, equivalent radii, centroids, a Packing.

For grain g of N_g voxels in an image of voxel sizes (v_x, v_y, v_z):

* volume V_g = N_g·v_x·v_y·v_z (length³);
* equivalent radius r_g = (3·V_g/(4π))^(1/3) (length), the radius of the
  sphere of the same volume;
* centre c_g = o + (ī_g + ½)·v, ī_g the mean voxel index (minimum image on
  periodic axes; see :func:`analysis.segmentation.label_moments`);
* border grain: touches a face of the image on a non-periodic axis. Its
  volume and centre are truncated: it counts for the volume fraction but is
  left out of the size distribution (and, on request, of the Packing).

Volume fraction p = (voxels of all grains) / (voxels of the image); the
fraction of voxels above the threshold is reported too (it also holds the
specks removed as too small).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from morphopack.packing.errors import InputError
from morphopack.packing.model import Packing, wrap_into_box

from .atomic import atomic_write
from .images import VoxelImage
from .segmentation import Segmentation, border_labels, label_moments


@dataclass(frozen=True, eq=False)
class Grains:
    """Per-grain measurements (arrays of length n, grain k has label k + 1).

    Attributes
    ----------
    voxels : ndarray int64
    volume : ndarray float64, length³
    radius : ndarray float64, equivalent radius, length
    centre : ndarray (n, 3) float64, x y z, length
    border : ndarray bool
    lo, hi : ndarray (3,), image box (x y z)
    periodic : ndarray bool (3,)
    image_voxels : int
    mask_voxels : int
    """

    voxels: np.ndarray
    volume: np.ndarray
    radius: np.ndarray
    centre: np.ndarray
    border: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    periodic: np.ndarray
    image_voxels: int
    mask_voxels: int

    @property
    def n(self) -> int:
        """Number of grains."""
        return int(self.voxels.size)

    @property
    def volume_fraction(self) -> float:
        """Σ N_g / image voxels (border grains included)."""
        return float(self.voxels.sum() / self.image_voxels)

    def select(self, include_border=True) -> np.ndarray:
        """Boolean mask of the grains kept (all, or the interior ones)."""
        return np.ones(self.n, dtype=bool) if include_border else ~self.border


def measure_grains(segmentation: Segmentation, image: VoxelImage) -> Grains:
    """Volumes, equivalent radii, centres and border flags of the grains of ``segmentation``.

    ``image`` supplies the geometry (voxel size, origin); its shape must be
    that of the labels.
    """
    labels = segmentation.labels
    if labels.shape != image.data.shape:
        raise InputError(f"labels of shape {labels.shape} do not match the image {image.data.shape}")
    n = segmentation.n
    counts, centroids = label_moments(labels, n, segmentation.periodic)
    border = border_labels(labels, n, segmentation.periodic)
    return grains_from_moments(counts[1:], centroids[1:], border[1:], image, segmentation.periodic,
                               segmentation.mask_voxels)


def grains_from_moments(voxels, centroids, border, image: VoxelImage, periodic, mask_voxels) -> Grains:
    """:class:`Grains` from per-grain voxel counts, centroids (array indices, z y x) and border flags.

    ``image`` supplies the geometry (voxel size, origin, box; the volume
    fraction is relative to its voxel count).
    """
    voxels = np.asarray(voxels, dtype=np.int64)
    volume = voxels * float(np.prod(image.voxel_size))
    radius = (3.0 * volume / (4.0 * np.pi)) ** (1.0 / 3.0)
    periodic = np.broadcast_to(np.asarray(periodic, dtype=bool), (3,)).copy()
    centre = wrap_into_box(image.voxel_centres(np.reshape(centroids, (-1, 3))), image.lo, image.hi, periodic)
    return Grains(voxels, volume, radius, centre, np.asarray(border, dtype=bool), image.lo, image.hi, periodic,
                  int(image.data.size), int(mask_voxels))


def grains_to_packing(grains: Grains, include_border=True) -> Packing:
    """Packing of the grain centres with their equivalent radii in the image box.

    Periodic axes of the segmentation are periodic in the Packing.
    """
    keep = grains.select(include_border)
    if not keep.any():
        raise InputError("no grain to make a packing of (all grains touch the image border)")
    return Packing(grains.centre[keep], grains.radius[keep], grains.lo, grains.hi, grains.periodic)


#: Most bins of a size distribution, and numpy's rules for a number of bins (``numpy.histogram_bin_edges``).
MAX_BINS = 100_000
BIN_RULES = ("auto", "fd", "doane", "scott", "stone", "rice", "sturges", "sqrt")


def size_distribution(grains: Grains, bins="auto", include_border=False) -> dict:
    """Distribution of equivalent radii (number- and volume-weighted).

    Parameters
    ----------
    bins : int, sequence or str
        As :func:`numpy.histogram_bin_edges` (radius, length units).
    include_border : bool
        Border grains (truncated) are left out by default.

    Returns
    -------
    dict with ``edges`` (m + 1), ``count`` (m), ``number_fraction`` (count / n),
    ``volume_fraction`` (Σ V in the bin / Σ V), ``cumulative_number`` and
    ``cumulative_volume`` (fraction with r below the upper edge).
    """
    keep = grains.select(include_border)
    radius, volume = grains.radius[keep], grains.volume[keep]
    if radius.size == 0:
        raise InputError("no grain for a size distribution (all grains touch the image border)")
    if isinstance(bins, str) and bins not in BIN_RULES:
        raise InputError(f"bins must be a count or one of numpy's rules {', '.join(BIN_RULES)}, got {bins!r}")
    if radius.min() == radius.max() and isinstance(bins, str):
        edges = np.array([radius.min() * 0.95, radius.max() * 1.05])
    else:
        if isinstance(bins, (int, np.integer)) and not 1 <= bins <= MAX_BINS:
            raise InputError(f"bins must be a count from 1 to {MAX_BINS} or a numpy rule (auto, fd, sturges, ...), "
                             f"got {bins!r}")
        try:
            edges = np.histogram_bin_edges(radius, bins=bins)
        except (TypeError, ValueError) as error:
            raise InputError(f"bins {bins!r}: {' '.join(str(error).split())}") from None
    count, _ = np.histogram(radius, bins=edges)
    vol, _ = np.histogram(radius, bins=edges, weights=volume)
    return {
        "edges": edges,
        "count": count,
        "number_fraction": count / radius.size,
        "volume_fraction": vol / volume.sum(),
        "cumulative_number": np.cumsum(count) / radius.size,
        "cumulative_volume": np.cumsum(vol) / volume.sum(),
    }


def summary(grains: Grains, include_border=False) -> dict:
    """Volume fraction, grain counts and size statistics (JSON-ready)."""
    keep = grains.select(include_border)
    r, v = grains.radius[keep], grains.volume[keep]

    def stats(x):
        if x.size == 0:
            return None
        return {"mean": float(x.mean()), "std": float(x.std(ddof=1)) if x.size > 1 else 0.0,
                "min": float(x.min()), "median": float(np.median(x)), "max": float(x.max())}

    return {
        "volume_fraction": grains.volume_fraction,
        "volume_fraction_above_threshold": grains.mask_voxels / grains.image_voxels,
        "grains": grains.n,
        "border_grains": int(grains.border.sum()),
        "grains_in_statistics": int(keep.sum()),
        "equivalent_radius": stats(r),
        "volume": stats(v),
        "box_lo": grains.lo.tolist(),
        "box_hi": grains.hi.tolist(),
        "periodic": grains.periodic.tolist(),
    }


def write_grains_csv(grains: Grains, path) -> None:
    """One line per grain: label, x, y, z, volume, equivalent radius, voxels, border (0/1)."""
    with atomic_write(path) as handle:
        handle.write("label,x,y,z,volume,radius,voxels,border\n")
        for k in range(grains.n):
            x, y, z = grains.centre[k]
            handle.write(f"{k + 1},{x:.17g},{y:.17g},{z:.17g},{grains.volume[k]:.17g},{grains.radius[k]:.17g},"
                         f"{grains.voxels[k]},{int(grains.border[k])}\n")


def write_distribution_csv(distribution: dict, path) -> None:
    """One line per radius bin: r_lo, r_hi, count, number_fraction, volume_fraction, cumulatives."""
    e = distribution["edges"]
    with atomic_write(path) as handle:
        handle.write("r_lo,r_hi,count,number_fraction,volume_fraction,cumulative_number,cumulative_volume\n")
        for k in range(len(e) - 1):
            handle.write(
                f"{e[k]:.10g},{e[k + 1]:.10g},{distribution['count'][k]},{distribution['number_fraction'][k]:.10g},"
                f"{distribution['volume_fraction'][k]:.10g},{distribution['cumulative_number'][k]:.10g},"
                f"{distribution['cumulative_volume'][k]:.10g}\n"
            )
