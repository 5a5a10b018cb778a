"""Argument types and option groups shared by the commands (images, segmentation, checkpoints).

Defaults come from the settings dataclasses of :mod:`morphopack.workflows.pipelines.options`,
so each is stated once.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from morphopack.analysis.images import FORMATS
from morphopack.analysis.segmentation import SEPARATIONS
from morphopack.packing.errors import InputError
from morphopack.workflows.pipelines.options import ImageOptions, SegmentationOptions, from_mapping
from morphopack.workflows.runtime import checkpoint

IMAGE = ImageOptions()
SEGMENTATION = SegmentationOptions()


def positive(text):
    """argparse type: a finite number > 0."""
    value = _number(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
    return value


def non_negative(text):
    """argparse type: a finite number >= 0."""
    value = _number(text)
    if not value >= 0:
        raise argparse.ArgumentTypeError(f"expected a number >= 0, got {text!r}")
    return value


def tolerance_or_auto(text):
    """argparse type: ``auto`` or a relative tolerance, a finite number in [0, 1)."""
    if text == "auto":
        return text
    try:
        value = _number(text)
    except argparse.ArgumentTypeError:
        value = math.nan
    if not 0 <= value < 1:
        raise argparse.ArgumentTypeError(f"expected auto or a number in [0, 1), got {text!r}")
    return value


def _number(text):
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def seed(text):
    """argparse type: a seed, an integer >= 0 (numpy's generators take no negative seed)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {text!r}")
    return value


def threshold(text):
    """argparse type: a grey level or ``otsu``."""
    if text.lower() == "otsu":
        return "otsu"
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a grey level or 'otsu', got {text!r}") from None


def shape(text):
    """argparse type: three positive counts ``NZ,NY,NX`` (or ``NZxNYxNX``)."""
    try:
        values = [int(v) for v in text.replace("x", ",").split(",")]
    except ValueError:
        values = []
    if len(values) != 3 or min(values) < 1:
        raise argparse.ArgumentTypeError(f"expected three positive counts NZ,NY,NX, got {text!r}")
    return tuple(values)


def add_image_arguments(parser) -> None:
    """Options to read an image (the fields of :class:`ImageOptions`)."""
    group = parser.add_argument_group("image input")
    group.add_argument("--voxel-size", type=positive, default=IMAGE.voxel_size, metavar="V",
                       help="voxel edge in length units (overrides the file's calibration; default: the file's, else 1)")
    group.add_argument("--image-format", choices=FORMATS, default=IMAGE.image_format,
                       help="image format when the extension does not say it")
    group.add_argument("--raw-shape", type=shape, default=IMAGE.raw_shape, metavar="NZ,NY,NX",
                       help="raw files: slices, rows, columns (x varies fastest in the file)")
    group.add_argument("--raw-dtype", default=IMAGE.raw_dtype, metavar="TYPE",
                       help="raw files: voxel type, e.g. uint8, uint16, float32")
    group.add_argument("--byte-order", choices=("little", "big", "native"), default=IMAGE.byte_order,
                       help="raw files: byte order of multi-byte voxels")
    group.add_argument("--raw-offset", type=int, default=IMAGE.raw_offset, metavar="BYTES",
                       help="raw files: header bytes to skip")


def add_segmentation_arguments(parser) -> None:
    """Options of the segmentation (the fields of :class:`SegmentationOptions`)."""
    group = parser.add_argument_group("segmentation (lengths in voxels)")
    group.add_argument("--threshold", type=threshold, default=SEGMENTATION.threshold, metavar="T|otsu",
                       help="inclusions are voxels brighter than T (darker with --dark); otsu: Otsu's threshold")
    group.add_argument("--dark", action="store_true", default=SEGMENTATION.dark,
                       help="inclusions are darker than the matrix")
    group.add_argument("--smooth", type=non_negative, default=SEGMENTATION.smooth, metavar="SIGMA",
                       help="Gaussian smoothing before the threshold, standard deviation in voxels (0: none)")
    group.add_argument("--separate", choices=SEPARATIONS, default=SEGMENTATION.separate,
                       help="separation of touching grains: none (connected components), erode (cores of the mask "
                       "eroded by a ball, voxels reassigned by power distance; fast), watershed (distance-transform "
                       "watershed; slower)")
    group.add_argument("--erosion", type=int, default=SEGMENTATION.erosion, metavar="E",
                       help="erode: ball radius (default round(0.45 r), r the radius estimated from the mask)")
    group.add_argument("--min-core", type=int, default=SEGMENTATION.min_core, metavar="VOXELS",
                       help="erode: smallest core that is a marker (default a ball of radius (r - E)/3)")
    group.add_argument("--min-distance", type=int, default=SEGMENTATION.min_distance, metavar="M",
                       help="watershed: half-width of the maximum filter for markers (default round(r/2))")
    group.add_argument("--min-peak", type=positive, default=SEGMENTATION.min_peak, metavar="H",
                       help="watershed: smallest distance-transform value of a marker (default r/3)")
    group.add_argument("--min-volume", type=int, default=SEGMENTATION.min_volume, metavar="VOXELS",
                       help="grains of fewer voxels are returned to the matrix")
    group.add_argument("--periodic", action=argparse.BooleanOptionalAction, default=SEGMENTATION.periodic,
                       help="the image is one period of a periodic structure: grains cut by a face are joined with "
                       "their other part (default: from the image metadata, written by 'voxelize')")
    group = parser.add_argument_group("real specimens: field of view and phases (lengths in voxels)")
    group.add_argument("--mask", default=SEGMENTATION.mask, metavar="auto|cylinder:CX,CY,R[,Z0,Z1]|IMAGE",
                       help="field of view: auto (cylinder fitted to the bright specimen), a z-axis cylinder, or a "
                       "mask image; thresholds are computed inside it and grains touching its boundary are cut "
                       "(flagged, out of the size distribution); the volume fraction is the mask's")
    group.add_argument("--mask-margin", type=non_negative, default=SEGMENTATION.mask_margin, metavar="VOXELS",
                       help="auto mask: voxels kept clear of the fitted boundary")
    group.add_argument("--phase", choices=("dark", "bright"), default=SEGMENTATION.phase,
                       help="the inclusion phase, chosen by multi-level Otsu inside the mask (pores, paste and "
                       "aggregates told apart); implies --mask auto")
    group.add_argument("--phase-fraction", type=positive, default=SEGMENTATION.phase_fraction, metavar="F",
                       help="impose the phase's volume fraction in the mask (0 < F < 1) instead of Otsu's thresholds")
    group.add_argument("--detrend", action="store_true", default=SEGMENTATION.detrend,
                       help="remove the radial and axial grey-level trends inside the mask first (X-ray beam "
                       "hardening)")
    group = parser.add_argument_group("out of core (Dask)")
    group.add_argument("--chunks", type=int, default=SEGMENTATION.chunks, metavar="VOXELS",
                       help="segment the memory-mapped image chunk by chunk on Dask, in cubic chunks of this edge "
                       "(e.g. 128); the result equals the in-memory one; default: in memory")
    group.add_argument("--halo", type=int, default=SEGMENTATION.halo, metavar="VOXELS",
                       help="with --chunks: voxels of image around each chunk (default 5 estimated grain radii; grown "
                       "for a chunk whose grains need more)")
    group.add_argument("--scheduler", default=SEGMENTATION.scheduler, metavar="ADDRESS",
                       help="with --chunks: address of a Dask distributed scheduler (tcp://HOST:8786); workers must "
                       "see the image and output paths (default: Dask's local threaded scheduler)")


def settings_from_args(cls, args, **overrides):
    """The settings dataclass ``cls`` from parsed arguments (``vars(args)``, then ``overrides``)."""
    return from_mapping(cls, {**vars(args), **overrides})


def add_checkpoint_arguments(parser, during="the run") -> None:
    """``--checkpoint-every SECONDS``, ``--no-checkpoint`` and ``--resume DIR`` of a long-running command."""
    group = parser.add_argument_group("checkpoints")
    group.add_argument("--checkpoint-every", type=float, default=checkpoint.EVERY, metavar="SECONDS",
                       help=f"write DIR/{checkpoint.FILENAME} (atomically) at least this many seconds apart during {during}; "
                       "removed when the run ends")
    group.add_argument("--no-checkpoint", action="store_true", help="write no checkpoint")
    group.add_argument("--resume", type=Path, default=None, metavar="DIR",
                       help="continue the interrupted run of DIR from its checkpoint, with its settings and seed "
                       "(bit-identical to an uninterrupted run)")


def checkpoint_interval(args):
    """Seconds between checkpoints from the parsed options (None with --no-checkpoint)."""
    if args.no_checkpoint:
        return None
    every = args.checkpoint_every
    if not (math.isfinite(every) and every > 0):
        raise InputError(f"--checkpoint-every must be a positive number of seconds, got {every!r}")
    return every
