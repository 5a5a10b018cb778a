"""``morphopack image2spheres IMAGE -o DIR``: grains of a 3D image → centres, granulometry.

Reads a 3D image (multi-page TIFF, folder of TIFF slices, raw, .npy, .vti;
see :mod:`analysis.images`), thresholds it (a value or Otsu's), labels the
inclusions, optionally separates touching grains (erosion or distance
transform watershed; :mod:`analysis.segmentation`) and writes into DIR:

=============================  ====================================================
``packing.txt``                grain centroids with equivalent radii (YADE text,
                               box = image box, periodic axes as segmented)
``granulometry.csv``           one line per grain: label, x, y, z, volume, radius,
                               voxels, border
``size_distribution.csv``      histogram of equivalent radii (number and volume
                               fractions, cumulatives), border grains left out
``volume_granulometry.csv``    cumulative volume fraction against equivalent
                               diameter (the paper's Fig. 8), border grains out
``granulometry.png``           the size distribution (histogram and cumulatives)
``section.png``                middle z slice: grey levels, grain outlines, centres
``metrics.json``               volume fraction, grain counts, size statistics,
                               sphericity, the field of view (mask, phases, cut
                               grains), every segmentation parameter, timings
=============================  ====================================================

With ``--labels`` the label image is written too (``labels.tif``). With
``--chunks C`` the image is segmented out of core, in chunks of C³ voxels on
Dask (:mod:`morphopack.analysis.chunked_segmentation`; ``--scheduler`` for a
Dask cluster): the same grains, and ``labels.npy`` (int32, memory-mapped,
written chunk by chunk) for the label image.

:class:`~morphopack.workflows.pipelines.options.StructureInput` lets other
pipelines (``measure``, ``reconstruct``) take an image wherever they take a packing.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from morphopack.analysis.atomic import atomic_path, atomic_write
from morphopack.analysis.grain_shapes import sphericity, volume_granulometry
from morphopack.analysis.formats import write_packing
from morphopack.analysis.granulometry import (grains_to_packing, measure_grains, size_distribution, summary,
                                              write_distribution_csv, write_grains_csv)
from morphopack.analysis.images import write_image
from morphopack.packing.errors import InputError
from morphopack.workflows.pipelines.metrics import write_metrics
from morphopack.workflows.pipelines.options import ImageOptions, SegmentationOptions



@dataclass(frozen=True)
class Image2SpheresSettings:
    """What ``morphopack image2spheres`` does (see its ``--help`` for units).

    Attributes
    ----------
    image : Path
        The 3D image.
    output : Path
        Output folder (created if missing).
    reading : ImageOptions
    segmentation : SegmentationOptions
    drop_border : bool
        Leave grains cut by the image border out of ``packing.txt`` too.
    bins : int or str
        Radius bins of the size distribution: a count or a numpy rule.
    labels : bool
        Also write the label image ``labels.tif``.
    """

    image: Path
    output: Path
    reading: ImageOptions = field(default_factory=ImageOptions)
    segmentation: SegmentationOptions = field(default_factory=SegmentationOptions)
    drop_border: bool = False
    bins: int | str = "auto"
    labels: bool = False


def granulometry_picture(grains, distribution, path, unit="length units"):
    """PNG like the paper's Fig. 8: histogram of equivalent radii and cumulative distributions."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    edges = distribution["edges"]
    fig, (left, right) = plt.subplots(1, 2, figsize=(10, 4))
    left.bar(edges[:-1], distribution["number_fraction"], width=np.diff(edges), align="edge",
             color="#4a7ab7", edgecolor="#1d3557", linewidth=0.5)
    left.set_xlabel(f"equivalent radius ({unit})")
    left.set_ylabel("fraction of grains")
    n = int(distribution["count"].sum())
    left.set_title(f"granulometry: {n} grains (border grains left out)")
    right.step(edges[1:], distribution["cumulative_number"], where="post", label="by number")
    right.step(edges[1:], distribution["cumulative_volume"], where="post", label="by volume")
    right.set_xlabel(f"equivalent radius ({unit})")
    right.set_ylabel("cumulative fraction")
    right.set_ylim(0, 1.02)
    right.legend()
    right.grid(alpha=0.3)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=130)
    plt.close(fig)


def section_picture(image, section, grains, path):
    """PNG of the middle z slice: grey levels, grain outlines (``section``: its labels), centres within r/2."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    k = image.data.shape[0] // 2
    grey = np.asarray(image.data[k], dtype=np.float64)
    lab = np.asarray(section)
    edge = np.zeros(lab.shape, dtype=bool)
    edge[1:, :] |= lab[1:, :] != lab[:-1, :]
    edge[:, 1:] |= lab[:, 1:] != lab[:, :-1]
    lo, hi = image.lo, image.hi
    extent = (lo[0], hi[0], lo[1], hi[1])
    fig, ax = plt.subplots(figsize=(6, 6))
    ax.imshow(grey, cmap="gray", origin="lower", extent=extent, interpolation="nearest")
    ax.imshow(np.ma.masked_where(~edge, edge), cmap="autumn", origin="lower", extent=extent, interpolation="nearest",
              alpha=0.8)
    z = image.origin[2] + (k + 0.5) * image.voxel_size[2]
    near = np.abs(grains.centre[:, 2] - z) < 0.5 * grains.radius
    ax.plot(grains.centre[near, 0], grains.centre[near, 1], "c+", ms=5)
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    ax.set_title(f"slice z = {z:.4g}: grain outlines, centres within r/2")
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=130, bbox_inches="tight")
    plt.close(fig)


def write_volume_granulometry(grains, path) -> None:
    """``diameter,passing``: cumulative volume fraction against equivalent diameter (the paper's Fig. 8),
    interior grains, written atomically (:func:`morphopack.analysis.grain_shapes.volume_granulometry`)."""
    diameter, passing = volume_granulometry(grains.volume[~grains.border])
    with atomic_write(path) as handle:
        handle.write("diameter,passing\n")
        np.savetxt(handle, np.column_stack([diameter, passing]), delimiter=",", fmt="%.10g")


def _bins(text):
    try:
        return int(text)
    except (TypeError, ValueError):
        return text


def image2spheres(settings: Image2SpheresSettings, progress=False) -> dict:
    """Read, segment, measure, write into ``settings.output``; return the metrics.

    With ``settings.segmentation.chunks`` the image is segmented out of core,
    chunk by chunk on Dask (:mod:`morphopack.analysis.chunked_segmentation`;
    ``progress``: a bar over the chunks), and the label image, if asked for,
    is written chunk by chunk as ``labels.npy``.
    """
    start = time.perf_counter()
    image = settings.reading.read(settings.image)
    read_time = time.perf_counter() - start
    out = Path(settings.output)
    field = None
    if settings.segmentation.chunks:
        chunked = _segment_chunks(settings, out, progress)
        grains, psi = chunked.grains(image), chunked.sphericity
        method, parameters, middle = settings.segmentation.separate, chunked.parameters, chunked.middle
    else:
        seg, field = settings.segmentation.segment_field(image)
        grains = measure_grains(seg, image)
        if field is not None:
            grains = field.apply(grains)
        psi = sphericity(seg.labels, seg.n)
        method, parameters, middle = seg.method, seg.parameters, seg.labels[image.data.shape[0] // 2]
    seg_time = time.perf_counter() - start - read_time
    if grains.n == 0:
        raise InputError(f"{settings.image}: no grain left after segmentation (check --threshold and --min-volume)")
    out.mkdir(parents=True, exist_ok=True)
    packing = grains_to_packing(grains, include_border=not settings.drop_border)
    write_packing(packing, out / "packing.txt")
    write_grains_csv(grains, out / "granulometry.csv")
    metrics = {
        "input": str(settings.image),
        "image": {"shape_zyx": list(image.data.shape), "dtype": str(image.data.dtype),
                  "voxel_size": image.voxel_size.tolist(), "origin": image.origin.tolist(),
                  "calibrated": image.calibrated, "box_lo": image.lo.tolist(), "box_hi": image.hi.tolist()},
        "segmentation": {"method": method, **parameters},
    }
    if field is not None:
        metrics["field_of_view"] = field.record
    metrics.update(summary(grains))
    metrics["packing_spheres"] = packing.n
    psi = psi[~grains.border]
    if psi.size:
        metrics["sphericity"] = {"median": float(np.median(psi)), "p10": float(np.quantile(psi, 0.1)),
                                 "p90": float(np.quantile(psi, 0.9)), "grains": int(psi.size)}
    if (~grains.border).any():
        distribution = size_distribution(grains, bins=_bins(settings.bins))
        write_distribution_csv(distribution, out / "size_distribution.csv")
        write_volume_granulometry(grains, out / "volume_granulometry.csv")
        granulometry_picture(grains, distribution, out / "granulometry.png")
    else:
        metrics["note"] = "every grain touches the image border: no size distribution"
    section_picture(image, middle, grains, out / "section.png")
    if settings.labels and not settings.segmentation.chunks:
        write_image(image.with_data(seg.labels), out / "labels.tif")
    metrics["seconds"] = {"read": read_time, "segment": seg_time, "total": time.perf_counter() - start}
    write_metrics(out / "metrics.json", metrics)
    return metrics


def _segment_chunks(settings, out, progress):
    """The chunked segmentation; with ``settings.labels`` the int32 labels written to ``out/labels.npy``
    (memory-mapped, chunk by chunk, renamed into place once complete) with a JSON sidecar of the geometry."""
    if not settings.labels:
        return settings.segmentation.segment_chunks(settings.image, settings.reading, progress=progress)
    out.mkdir(parents=True, exist_ok=True)
    with atomic_path(out / "labels.npy") as tmp:
        chunked = settings.segmentation.segment_chunks(settings.image, settings.reading, tmp, progress)
    image = settings.reading.read(settings.image)
    geometry = {"voxel_size": image.voxel_size.tolist(), "origin": image.origin.tolist(),
                "periodic": [False, False, False], "shape": list(image.data.shape), "dtype": "int32"}
    with atomic_write(out / "labels.npy.json") as handle:
        json.dump(geometry, handle, indent=1)
        handle.write("\n")
    return chunked
