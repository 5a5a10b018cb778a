"""Typed options shared by the pipelines: how to read an image, how to segment it, what a structure input is.

The command line and the scene files build these (with :func:`from_mapping`
from their flat option names); nothing below them sees an argparse
namespace, and every default is stated here once.
"""

from __future__ import annotations

import dataclasses
import typing
from dataclasses import dataclass, field

import numpy as np

from morphopack.analysis.chunked_segmentation import segment_chunked
from morphopack.analysis.formats import read_packing
from morphopack.analysis.granulometry import grains_to_packing, measure_grains
from morphopack.analysis.images import is_image_path, read_image
from morphopack.analysis.grain_shapes import cut_labels
from morphopack.analysis.masks import mask_for
from morphopack.analysis.phases import remove_trends, select_phase
from morphopack.analysis.segmentation import segment
from morphopack.packing.errors import InputError
from morphopack.workflows.runtime.cluster import connect


@dataclass(frozen=True)
class ImageOptions:
    """How to read a 3D image (:func:`morphopack.analysis.images.read_image`).

    Attributes
    ----------
    voxel_size : float, optional
        Voxel edge in length units; overrides the file's calibration (default:
        the file's, else 1).
    image_format : str, optional
        Image format when the extension does not say it.
    raw_shape : tuple of int, optional
        Raw files: (slices, rows, columns), x varying fastest in the file.
    raw_dtype : str, optional
        Raw files: voxel type (``uint8``, ``uint16``, ``float32``, ...).
    byte_order : {"little", "big", "native"}
        Raw files: byte order of multi-byte voxels.
    raw_offset : int
        Raw files: header bytes to skip.
    """

    voxel_size: float | None = None
    image_format: str | None = None
    raw_shape: tuple | None = None
    raw_dtype: str | None = None
    byte_order: str = "little"
    raw_offset: int = 0

    def read(self, path):
        """The image at ``path``, as a :class:`~morphopack.analysis.images.VoxelImage`."""
        return read_image(path, **self.read_options())

    def read_options(self) -> dict:
        """The keyword arguments of :func:`~morphopack.analysis.images.read_image` for these options."""
        return {"format": self.image_format, "voxel_size": self.voxel_size,
                "shape": None if self.raw_shape is None else tuple(self.raw_shape), "dtype": self.raw_dtype,
                "byte_order": self.byte_order, "offset": self.raw_offset}


@dataclass(frozen=True)
class SegmentationOptions:
    """How to segment an image into grains (:func:`morphopack.analysis.segmentation.segment`; lengths in voxels).

    Attributes
    ----------
    threshold : float or "otsu"
        Inclusions are voxels brighter than it (darker with ``dark``).
    dark : bool
        Inclusions are darker than the matrix.
    smooth : float
        Gaussian smoothing before the threshold, standard deviation (voxels).
    separate : {"none", "erode", "watershed"}
        Separation of touching grains.
    erosion, min_core, min_distance, min_peak : optional
        Separation parameters (defaults from the radius estimated from the mask).
    min_volume : int
        Grains of fewer voxels go back to the matrix.
    periodic : bool, optional
        The image is one period of a periodic structure (default: from its metadata).
    mask : str, optional
        Field of view of a real specimen: ``auto`` (fitted cylinder),
        ``cylinder:CX,CY,R[,Z0,Z1]`` (voxels) or a mask image; thresholds are
        then computed inside it and grains touching its boundary are cut.
    mask_margin : float
        ``auto``: voxels kept clear of the fitted boundary.
    phase : {"dark", "bright"}, optional
        The inclusion phase, chosen by multi-level Otsu inside the mask (pores,
        paste and aggregates told apart); implies ``mask = "auto"`` if unset.
    phase_fraction : float, optional
        Impose the phase's volume fraction in the mask instead of Otsu's thresholds.
    detrend : bool
        Remove the radial and axial grey-level trends inside the mask first.
    chunks : int, optional
        Segment out of core in cubic chunks of this edge (voxels) on Dask
        (:mod:`morphopack.analysis.chunked_segmentation`); default in memory.
    halo : int, optional
        Chunks: halo around each chunk (voxels; default 5 estimated grain radii, grown where a grain needs it).
    scheduler : str, optional
        Chunks: address of a Dask distributed scheduler (default Dask's local threaded scheduler).
    """

    threshold: float | str = "otsu"
    dark: bool = False
    smooth: float = 0.0
    separate: str = "erode"
    erosion: int | None = None
    min_core: int | None = None
    min_distance: int | None = None
    min_peak: float | None = None
    min_volume: int = 1
    periodic: bool | None = None
    mask: str | None = None
    mask_margin: float = 2.0
    phase: str | None = None
    phase_fraction: float | None = None
    detrend: bool = False
    chunks: int | None = None
    halo: int | None = None
    scheduler: str | None = None

    def segment(self, image):
        """The :class:`~morphopack.analysis.segmentation.Segmentation` of ``image`` (inside its field of view)."""
        return self.segment_field(image)[0]

    def segment_field(self, image):
        """(Segmentation, FieldOfView or None): the segmentation and, with ``mask`` or ``phase``, the field of view.

        Without ``mask`` and ``phase``: a threshold of the whole image. With
        either: the field of view (:func:`morphopack.analysis.masks.mask_for`,
        ``auto`` by default), optionally its grey-level trends removed
        (:func:`morphopack.analysis.phases.remove_trends`), the phase chosen
        inside it by multi-level Otsu (or at ``phase_fraction``;
        :func:`morphopack.analysis.phases.select_phase`), then the separation
        of touching grains; grains touching the mask boundary are flagged as cut.
        """
        if self.mask is None and self.phase is None:
            return segment(image, self.threshold, dark=self.dark, smooth=self.smooth, separate=self.separate,
                           erosion=self.erosion, min_core=self.min_core, min_distance=self.min_distance,
                           min_peak=self.min_peak, min_volume=self.min_volume,
                           periodic=image.periodic if self.periodic is None else self.periodic), None
        spec = self.mask or "auto"
        mask = mask_for(image, spec, self.mask_margin)
        record = {"mask": {"spec": spec, "margin_voxels": self.mask_margin, "voxels": int(mask.sum())}}
        grey = image.data
        if self.detrend:
            grey, trends = remove_trends(image.data, mask)
            record["trends"] = {"radial_amplitude": trends.radial_amplitude, "axial_amplitude": trends.axial_amplitude}
        phase = self.phase or ("dark" if self.dark else "bright")
        selected, phases = select_phase(grey, mask, phase, smooth=self.smooth, fraction=self.phase_fraction)
        record["phases"] = {"phase": phase, **phases.summary()}
        seg = segment(image.with_data(selected.astype(np.uint8)), 0.5, separate=self.separate, erosion=self.erosion,
                      min_core=self.min_core, min_distance=self.min_distance, min_peak=self.min_peak,
                      min_volume=self.min_volume, periodic=False)
        cut = cut_labels(seg.labels, seg.n, mask)
        record["cut_grains"] = int(cut.sum())
        return seg, FieldOfView(mask, cut, record)

    def segment_chunks(self, path, reading, labels_path=None, progress=False):
        """The :class:`~morphopack.analysis.chunked_segmentation.ChunkedSegmentation` of the image at ``path``
        (read with the :class:`ImageOptions` ``reading``), chunk by chunk on Dask: on the scheduler at
        :attr:`scheduler` if given, else on Dask's local threaded scheduler."""
        if self.mask is not None or self.phase is not None or self.detrend:
            raise InputError("--chunks segments the whole image: --mask, --phase and --detrend need it in memory "
                             "(drop --chunks)")
        client = connect(self.scheduler) if self.scheduler else None
        try:
            return segment_chunked(path, self.chunks, read_options=reading.read_options(), threshold=self.threshold,
                                   dark=self.dark, smooth=self.smooth, separate=self.separate, erosion=self.erosion,
                                   min_core=self.min_core, min_distance=self.min_distance, min_peak=self.min_peak,
                                   min_volume=self.min_volume, periodic=self.periodic, halo=self.halo, client=client,
                                   labels_path=labels_path, progress=progress)
        finally:
            if client is not None:
                client.close()


@dataclass(frozen=True, eq=False)
class FieldOfView:
    """Where a specimen was imaged: its mask, the grains it cuts, and what was found (JSON-ready ``record``)."""

    mask: np.ndarray
    cut: np.ndarray
    record: dict

    def apply(self, grains):
        """``grains`` with the cut ones flagged as border grains and the volume fraction relative to the mask."""
        return dataclasses.replace(grains, border=grains.border | self.cut[1:], image_voxels=int(self.mask.sum()))


@dataclass(frozen=True)
class StructureInput:
    """How to turn a file into a packing: a packing file, or the grain centres of a 3D image.

    Attributes
    ----------
    format : str, optional
        Packing format when the extension does not say it.
    image : ImageOptions
    segmentation : SegmentationOptions
    """

    format: str | None = None
    image: ImageOptions = field(default_factory=ImageOptions)
    segmentation: SegmentationOptions = field(default_factory=SegmentationOptions)

    def is_image(self, path) -> bool:
        """Whether ``path`` is read as an image (by extension, a folder, or an explicit image format)."""
        return bool(is_image_path(path) or self.image.image_format)

    def load(self, path):
        """A :class:`~morphopack.packing.model.Packing` from ``path``.

        Images are read and segmented with :attr:`image` and
        :attr:`segmentation`, and their grains (border grains included)
        become spheres of the same volume at their centroids; other paths go
        to :func:`morphopack.analysis.formats.read_packing`.
        """
        if self.is_image(path):
            image = self.image.read(path)
            if self.segmentation.chunks:
                grains = self.segmentation.segment_chunks(path, self.image).grains(image)
                return grains_to_packing(grains, include_border=True)
            seg, field = self.segmentation.segment_field(image)
            grains = measure_grains(seg, image)
            return grains_to_packing(grains if field is None else field.apply(grains), include_border=True)
        return read_packing(path, format=self.format)


def from_mapping(cls, values):
    """An instance of the dataclass ``cls`` from the flat mapping ``values``.

    A field takes ``values[name]`` when present (else its default); a field
    whose type is itself a dataclass is built from the same flat mapping, so
    ``--voxel-size`` fills ``StructureInput.image.voxel_size``. Keys that are
    not fields are ignored (see :func:`field_names`).
    """
    hints = typing.get_type_hints(cls)
    kwargs = {}
    for item in dataclasses.fields(cls):
        kind = hints[item.name]
        if dataclasses.is_dataclass(kind):
            kwargs[item.name] = from_mapping(kind, values)
        elif item.name in values:
            kwargs[item.name] = values[item.name]
    return cls(**kwargs)


def from_dict(cls, values):
    """An instance of the dataclass ``cls`` from :func:`dataclasses.asdict` output (nested dicts rebuilt)."""
    hints = typing.get_type_hints(cls)
    kwargs = {}
    for name, value in values.items():
        kind = hints.get(name)
        kwargs[name] = from_dict(kind, value) if dataclasses.is_dataclass(kind) and isinstance(value, dict) else value
    return cls(**kwargs)


def field_names(cls) -> set:
    """The flat option names :func:`from_mapping` reads for ``cls`` (nested dataclasses included)."""
    hints = typing.get_type_hints(cls)
    names = set()
    for item in dataclasses.fields(cls):
        kind = hints[item.name]
        names |= field_names(kind) if dataclasses.is_dataclass(kind) else {item.name}
    return names


def flat_annotations(cls) -> dict:
    """{flat option name: annotation text} of ``cls`` (nested dataclasses included), for scene type checks."""
    hints = typing.get_type_hints(cls)
    annotations = {}
    for item in dataclasses.fields(cls):
        kind = hints[item.name]
        if dataclasses.is_dataclass(kind):
            annotations.update(flat_annotations(kind))
        else:
            annotations[item.name] = item.type if isinstance(item.type, str) else str(item.type)
    return annotations
