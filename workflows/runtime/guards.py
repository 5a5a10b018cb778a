"""Memory guards, run on a command's settings before it allocates (command line and scene steps alike).

Each ``check_*`` estimates what a pipeline will hold in memory from its
settings and the *headers* of its inputs (image shapes and voxel types, a
packing's box), and refuses with :func:`morphopack.analysis.resources.check_memory`
when the estimate exceeds the available memory:

* images (``image2spheres``, ``measure`` and ``reconstruct`` of an image):
  voxels × (voxel bytes + 16 working bytes: mask, int32 labels, float32
  distance or blur), from the header only (TIFF pages, .npy header, raw
  ``--raw-shape``/``--raw-dtype`` or sidecar, VTK ``WholeExtent``, a folder:
  slices × first slice); with ``--chunks``, the blocks being segmented and the
  chunks Dask keeps for their halos instead
  (:func:`morphopack.analysis.chunked_segmentation.chunked_bytes`);
* ``voxelize``: the box over ``--voxel-size`` × (image bytes + 16);
* ``measure --two-point`` with ``--hmax``/``--dh``: the lag arrays
  (:func:`analysis.resources.lag_bytes`);
* ``measure --histograms``: the windows of every shape and orientation
  (8 bytes of count each, ×3 orientations).

``generate`` and ``reconstruct`` check the number of spheres themselves
(they run from scene files too). An input that cannot be probed is left to
the command, which reports it.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from morphopack.analysis.chunked_segmentation import chunked_bytes
from morphopack.analysis.histograms import window_specs
from morphopack.analysis.resources import check_memory, format_bytes, grid_voxels, image_bytes, lag_bytes
from morphopack.analysis.twopoint import direction_vector
from morphopack.packing.errors import InputError
from morphopack.workflows.pipelines.measure import parse_region


# ---------------------------------------------------------------------- image headers
def image_header(path, reading=None):
    """(shape (nz, ny, nx), dtype) of an image from its header, or None if it cannot be told cheaply.

    ``reading`` is the :class:`~morphopack.workflows.pipelines.options.ImageOptions` it is read with.
    """
    from morphopack.analysis.images import image_format

    path = Path(path)
    try:
        kind = image_format(path, getattr(reading, "image_format", None))
    except InputError:
        return None
    try:
        if kind == "npy":
            with open(path, "rb") as handle:
                version = np.lib.format.read_magic(handle)
                shape, _, dtype = np.lib.format._read_array_header(handle, version)
            return tuple(shape), dtype
        if kind == "raw":
            shape, dtype = getattr(reading, "raw_shape", None), getattr(reading, "raw_dtype", None)
            if shape is None or dtype is None:
                side = path.with_name(path.name + ".json")
                if side.is_file():
                    import json

                    meta = json.loads(side.read_text(encoding="utf-8"))
                    shape, dtype = shape or meta.get("shape"), dtype or meta.get("dtype")
            return (tuple(int(s) for s in shape), np.dtype(dtype)) if shape and dtype else None
        if kind == "tiff":
            import tifffile

            with tifffile.TiffFile(path) as tif:
                series = tif.series[0]
                return tuple(series.shape), np.dtype(series.dtype)
        if kind == "tiff-folder":
            import tifffile

            slices = sorted(p for p in path.iterdir() if p.suffix.lower() in (".tif", ".tiff"))
            if not slices:
                return None
            with tifffile.TiffFile(slices[0]) as tif:
                page = tif.pages[0]
                return (len(slices), *page.shape[-2:]), np.dtype(page.dtype)
        if kind == "vti":
            with open(path, "rb") as handle:
                head = handle.read(1 << 16).decode("latin-1")
            extent = re.search(r'WholeExtent="([^"]*)"', head)
            kind_type = re.search(r'<DataArray[^>]*type="(\w+)"', head)
            if not extent:
                return None
            e = [int(v) for v in extent.group(1).split()]
            shape = (e[5] - e[4] + 1, e[3] - e[2] + 1, e[1] - e[0] + 1)
            vtk = {"Int8": "i1", "UInt8": "u1", "Int16": "i2", "UInt16": "u2", "Int32": "i4", "UInt32": "u4",
                   "Int64": "i8", "UInt64": "u8", "Float32": "f4", "Float64": "f8"}
            return shape, np.dtype(vtk.get(kind_type.group(1), "f8") if kind_type else "f8")
    except Exception:  # noqa: BLE001 - a header we cannot read is the reader's to report
        return None
    return None


def check_image(path, reading, what="image", segmentation=None) -> None:
    """Refuse an image whose pipeline would not fit in memory (header only; ``reading``: its ImageOptions).

    With ``segmentation.chunks`` (its SegmentationOptions) the estimate is that
    of the chunked run (:func:`morphopack.analysis.chunked_segmentation.chunked_bytes`,
    the halo taken as ``segmentation.halo`` or a quarter of the chunk edge).
    """
    header = image_header(path, reading)
    if header is None:
        return
    shape, dtype = header
    if any(s < 0 for s in shape):
        return
    voxels = "x".join(str(s) for s in shape)
    chunks = getattr(segmentation, "chunks", None)
    if chunks:
        halo = segmentation.halo if segmentation.halo is not None else max(1, int(chunks) // 4)
        check_memory(chunked_bytes(shape, dtype, int(chunks), int(halo)),
                     f"{path}: {what} of {voxels} {dtype} voxels in chunks of {chunks}^3 (halo {halo})")
        return
    check_memory(image_bytes(shape, dtype), f"{path}: {what} of {voxels} {dtype} voxels")


# ---------------------------------------------------------------------- per pipeline
def check_measure(settings) -> None:
    """Guard of :class:`~morphopack.workflows.pipelines.measure.MeasureSettings`.

    The option texts (directions, region, windows and orientations) are parsed
    first, so that a typo is refused before the first measurement runs.
    """
    structure = settings.structure
    check_measure_options(settings)
    if structure.is_image(settings.packing):
        check_image(settings.packing, structure.image, "segmenting an image", structure.segmentation)
        return
    if settings.two_point and (settings.hmax is not None or settings.dh is not None):
        radius = None
        if settings.hmax is None or settings.dh is None:
            radius = _mean_radius(settings.packing, structure.format)
            if radius is None:
                return
        h_max = settings.hmax if settings.hmax is not None else 10.0 * radius
        dh = settings.dh if settings.dh is not None else radius / 20.0
        directions = max(1, len([d for d in str(settings.directions).split(",") if d.strip()]))
        check_memory(lag_bytes(h_max, dh, directions),
                     f"two-point functions with h_max = {h_max:g}, dh = {dh:g} ({h_max / dh:.3g} lags)")
    if settings.histograms:
        packing = _read(settings.packing, structure.format)
        if packing is None:
            return
        specs = window_specs(settings.histograms, _orientations(settings))
        windows = sum(grid_voxels(packing.box_size, spec.step) for spec in specs)
        check_memory(8.0 * windows, f"histograms {settings.histograms}: {windows:.3g} windows")


def _orientations(settings):
    return [o.strip() for o in str(settings.histogram_orientations).split(",") if o.strip()]


def check_measure_options(settings) -> None:
    """InputError for a direction, region, window or orientation text that does not parse (no file is read)."""
    if settings.two_point:
        for direction in str(settings.directions).split(","):
            if direction.strip():
                direction_vector(direction.strip())
        parse_region(settings.region)
    if settings.histograms:
        window_specs(settings.histograms, _orientations(settings))


def check_voxelize(settings) -> None:
    """Guard of :class:`~morphopack.workflows.pipelines.voxelize.VoxelizeSettings`."""
    packing = _read(settings.packing, settings.format)
    if packing is None:
        return
    voxels = grid_voxels(packing.box_size, settings.voxel_size)
    dtype = np.dtype(settings.dtype or "uint8")
    with np.errstate(over="ignore"):
        shape = [max(1.0, float(a / settings.voxel_size)) for a in packing.box_size]
    check_memory(voxels * (dtype.itemsize + 16), f"voxelizing at {settings.voxel_size:g}: an image of "
                 f"{'x'.join(f'{s:.4g}' for s in shape[::-1])} voxels ({format_bytes(voxels * dtype.itemsize)} "
                 f"as {dtype})")


def check_reference(path, structure) -> None:
    """Guard of a reconstruction's reference (a StructureInput): an image is checked as image2spheres checks it."""
    if path is not None and structure.is_image(path):
        check_image(path, structure.image, "segmenting the reference image", structure.segmentation)


def _read(path, format):
    from morphopack.analysis.formats import read_packing

    try:
        return read_packing(path, format=format)
    except InputError:
        return None  # the command reports it


def _mean_radius(path, format):
    packing = _read(path, format)
    return float(packing.radii.mean()) if packing is not None and packing.n else None
