"""Measured references in a ball: the bundled Finney set by name, histograms in windows wholly inside a ball.

Measured dense packings often fill a roughly spherical sample (Finney's 4021
ball bearings fill a ball of radius ≈ 18.5 R; Finney 1970, Proc. R. Soc.
Lond. A 319, 479, DOI 10.1098/rspa.1970.0189). ``--region ball`` takes the
reference's statistics where the data are complete:

* the ball W is :func:`analysis.twopoint.auto_ball_region` (centroid of the
  centres; radius the largest centre distance minus the mean radius, which
  leaves out the ragged outer layer);
* the local-number histograms count the centres in the windows of the usual
  grids (step s from the window spec) that lie **wholly inside W**: the
  windows inside a voxel mask of the voxels wholly inside W
  (:func:`ball_mask`, voxel ``MASK_VOXEL``·R̄), so no window crosses the ball's
  surface (a box lies in a ball iff its eight corners do; a voxel wholly
  inside has its farthest corner within the radius);
* count, density p = Σ_{c_i ∈ W} (4/3)πr_i³ / ``|W|`` and radii are those of the
  centres in W.

The simulation domain of such a reference is a **periodic cube of the
ball's volume** centred on the ball (the kernels have no spherical wall, and
a cube of the same volume keeps the count and the density): the simulated
structure is a periodic representative volume of the material whose
histograms are compared with those of the ball.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from morphopack.analysis.histograms import local_number_histograms, window_specs
from morphopack.analysis.images import VoxelImage
from morphopack.analysis.twopoint import auto_ball_region
from morphopack.packing.errors import InputError
from morphopack.workflows.pipelines.options import StructureInput
from morphopack.workflows.pipelines.reference import Reference, as_targets, default_windows
from morphopack.workflows.runtime.datasets import finney_packing

#: References given by name instead of a path (bundled data).
NAMED_REFERENCES = {"FINNEY": finney_packing}
#: Value of ``region`` that measures a reference in its fitted ball.
BALL = "ball"
#: Edge of the mask voxels, in mean radii (windows are kept if every voxel they overlap lies wholly inside W).
MASK_VOXEL = 0.25


def reference_path(text) -> str:
    """``text``, or the bundled file of a named reference (:data:`NAMED_REFERENCES`) when no such file exists."""
    text = str(text)
    if text in NAMED_REFERENCES and not Path(text).exists():
        return str(NAMED_REFERENCES[text]())
    return text


def ball_mask(centre, radius, voxel) -> VoxelImage:
    """Voxel mask (z, y, x) of the voxels lying wholly inside the ball (centre, radius), voxel edge ``voxel``.

    The grid covers the ball's bounding cube from its corner centre − radius.
    """
    centre = np.asarray(centre, dtype=np.float64)
    size = int(math.ceil(2.0 * radius / voxel))
    lo = centre - radius
    edges = [lo[d] + np.arange(size) * voxel for d in range(3)]
    far = [np.maximum((e - c) ** 2, (e + voxel - c) ** 2) for e, c in zip(edges, centre)]
    inside = far[2][:, None, None] + far[1][None, :, None] + far[0][None, None, :] <= radius * radius
    return VoxelImage(inside, voxel, lo)


def ball_reference(packing, windows=None, source="packing", kind="packing") -> Reference:
    """Reference of ``packing`` measured in its fitted ball (module docstring); domain: a periodic cube of that volume."""
    if np.any(packing.periodic):
        raise InputError(f"{source}: --region ball needs a non-periodic reference (measured data in a ball)")
    ball = auto_ball_region(packing)
    inside = ball.contains(packing.centres)
    n = int(np.count_nonzero(inside))
    if n == 0 or ball.radius <= 0:
        raise InputError(f"{source}: no sphere centre in the fitted ball (radius {ball.radius:.4g})")
    radii = packing.radii[inside]
    volume = ball.volume()
    density = float(np.sum(4.0 / 3.0 * math.pi * radii**3) / volume)
    specs = window_specs(windows or default_windows(radii.mean()), ("x", "y", "z"))
    hists = local_number_histograms(packing, specs, mask=ball_mask(ball.centre, ball.radius,
                                                                   MASK_VOXEL * float(radii.mean())))
    for h in hists:
        if h.windows == 0:
            raise InputError(f"{source}: window {h.spec.label} ({h.spec.orientation}) does not fit in the ball "
                             f"of radius {ball.radius:.4g}")
    half = 0.5 * volume ** (1.0 / 3.0)
    centre = np.array(ball.centre)
    info = {"measured_in": {"ball_centre": list(ball.centre), "ball_radius": ball.radius, "ball_volume": volume,
                            "simulation_box": "periodic cube of the ball's volume"}}
    return Reference(str(source), kind, as_targets(hists), specs, centre - half, centre + half, np.ones(3, bool),
                     n, density, radii.copy(), packing, None, info)


def load_ball_reference(path, windows=None, structure=None) -> Reference:
    """:func:`ball_reference` of a packing or image file (or a named reference)."""
    path = Path(reference_path(path))
    if path.suffix.lower() == ".json":
        raise InputError(f"{path}: a histogram specification has no spheres to fit a ball to")
    if not path.exists():
        raise InputError(f"{path}: no such reference file")
    structure = StructureInput() if structure is None else structure
    kind = "image" if structure.is_image(path) else "packing"
    return ball_reference(structure.load(path), windows, str(path), kind)
