"""Glue: the two-point target of a reconstruction, on the lags of its validation report.

``packing`` may not import ``analysis``; the reference's B(h) along x, y, z
is measured here (:func:`analysis.twopoint.two_point_functions`, exact from
the centres, minus-sampling in the chosen region for a non-periodic
reference, in the specimen's mask for an image reference) and handed to
:class:`packing.twopoint_control.TwoPointTarget`, with the mask as the
region where the simulation is observed too.
The lags are those of the report (:mod:`workflows.pipelines.reconstruction_report`):
h_k = k·R/10 up to h_max = ``--hmax`` (default 10·R), R the reference's mean radius;
the control uses every ``--two-point-stride``-th of them (k = 0, s, 2s, …):
fewer lens volumes per trial, the same neighbour search, so the saving is
modest (1.1–1.25× per evaluation at s = 5 in ``benchmarks/two_point_control.py``).
"""

from __future__ import annotations

import numpy as np

from morphopack.analysis.images import VoxelImage
from morphopack.analysis.twopoint import two_point_functions
from morphopack.packing.errors import InputError
from morphopack.packing.twopoint_control import TwoPointTarget

#: The choices of ``--control``: the paper's histograms, or histograms and B(h).
CONTROLS = ("histograms", "histograms,two-point")


def report_lags(reference, hmax=None):
    """(h_max, dh) of the report's B(h): h_max = ``hmax`` or 10·R, dh = R/10 (length units)."""
    radius = float(reference.radii.mean())
    return (10.0 * radius if hmax is None else float(hmax)), radius / 10.0


def reference_curves(reference, settings):
    """The reference's B(h) along x, y, z (:class:`analysis.twopoint.TwoPointFunctions`) on the report's lags."""
    h_max, dh = report_lags(reference, settings.hmax)
    return two_point_functions(reference.packing, ("x", "y", "z"), h_max=h_max, dh=dh,
                               region=observed_region(reference, settings))


def observed_region(reference, settings):
    """Where B(h) is measured: the specimen's mask, the chosen region of a closed box, None for a periodic one."""
    if getattr(reference, "mask", None) is not None:
        return reference.mask
    return None if np.all(reference.packing.periodic) else settings.twopoint_region


def two_point_target(reference, settings):
    """The :class:`TwoPointTarget` of ``--control histograms,two-point`` (None for the histograms alone)."""
    if settings.control == CONTROLS[0]:
        return None
    if reference.packing is None:
        raise InputError("--control histograms,two-point needs a reference with spheres (a packing or an image), "
                         "not a histogram specification")
    curves = reference_curves(reference, settings)
    stride = settings.two_point_stride
    dh = report_lags(reference, settings.hmax)[1] * stride
    mask = getattr(reference, "mask", None)
    region = None if mask is None else (np.asarray(mask.data, bool), mask.origin, mask.voxel_size)
    return TwoPointTarget(np.stack([curves.B[a][::stride] for a in "xyz"]), dh, curves.density,
                          settings.two_point_weight, region)


def measured_distance(target: TwoPointTarget, packing) -> float:
    """d_2pt of ``packing`` to ``target`` recounted by :func:`analysis.twopoint.two_point_functions` (independent check).

    Measured in the target's region (a specimen's mask) when it has one.
    """
    region = None if target.region is None else VoxelImage(target.region[0], target.region[2], target.region[1])
    curves = two_point_functions(packing, ("x", "y", "z"), h_max=target.h_max, dh=target.dh, region=region)
    B = np.stack([curves.B[a] for a in "xyz"])
    rms = np.sqrt(np.mean((B - target.B) ** 2, axis=1))
    return float(rms.sum() / (target.density * (1.0 - target.density)))
