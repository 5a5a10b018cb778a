"""Voxel masks of an observed region, eroded for minus-sampling.

A region W observed through a voxel mask (the field of view of a tomogram,
:mod:`analysis.masks`) is measured without edge bias by counting only the
spheres whose centre lies in W eroded by a margin m (h_max + 2·r_max for
B(h)): their partners are then observed whole. On voxels, the eroded mask
keeps a voxel of W when the Euclidean distance from its centre to the
nearest voxel centre outside W (or outside the image) is at least

.. math::

    m + |v|,\\qquad |v| = \\sqrt{v_x^2 + v_y^2 + v_z^2},

so every point of a kept voxel is at least m from the outside (distances
between voxel centres understate the distance to the outside by at most
the diagonal ``|v|``). :func:`erode` is the one rule, used by
``analysis.twopoint.MaskRegion`` for the measurement and by the two-point
control of the annealing (:mod:`packing.twopoint_control`), so both count
the same spheres.

Arrays are in array-axis order (z, y, x); voxel sizes and origins in (x, y,
z), length units.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage


def erode(mask, voxel_size, margin) -> np.ndarray:
    """The voxels of ``mask`` (bool (nz, ny, nx)) at least ``margin`` + ``|v|`` from its outside (module docstring).

    Parameters
    ----------
    mask : array_like of bool, shape (nz, ny, nx)
        The observed region W.
    voxel_size : array_like (3,)
        Voxel edges (v_x, v_y, v_z), length units.
    margin : float
        Erosion distance m ≥ 0, length units.
    """
    voxel = np.broadcast_to(np.asarray(voxel_size, float), (3,))
    padded = np.pad(np.asarray(mask, bool), 1)
    distance = ndimage.distance_transform_edt(padded, sampling=voxel[::-1])[1:-1, 1:-1, 1:-1]
    return distance >= margin + float(np.linalg.norm(voxel))


def voxel_index(points, origin, voxel_size) -> np.ndarray:
    """Integer voxel coordinates (i, j, k) = ⌊(x − origin) / v⌋ of points (n, 3) (x, y, z order)."""
    return np.floor((np.asarray(points, float).reshape(-1, 3) - origin) / voxel_size).astype(np.int64)
