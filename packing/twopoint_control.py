r"""Two-point control of the annealing: the distance between reference and simulated B(h) along x, y, z.

Yeong & Torquato reconstruct a medium by annealing a two-point function to
its reference; here that control is added to the paper's histogram control
(method step 13). The annealing (:class:`packing.annealing.Annealing`)
judges a trial by

.. math::

    \Delta d_{\mathrm{hist}} + W\,\Delta d_{\mathrm{2pt}},\qquad
    d_{\mathrm{2pt}} = \frac{1}{p(1-p)}\sum_{a\in\{x,y,z\}}
      \Big(\frac1{n_h}\sum_{k=0}^{n_h-1}
      \big(B_a(h_k) - B_a^{\mathrm{ref}}(h_k)\big)^2\Big)^{1/2},

h_k = k·dh (k = 0 … n_h − 1, length units), B_a(h) = P{x ∈ A_i,
x + h·e_a ∈ A_j, i ≠ j} (dimensionless), p the reference volume fraction:
the sum over the axes of the RMS differences of the validation report,
in units of p(1 − p) (the scale of B − p², as in C_c). d_2pt is
dimensionless; W weighs it against the histogram distance.

B is exact (lens volumes, :mod:`packing._twopoint_control_kernel`) and
measured as ``analysis.twopoint.two_point_functions`` measures it: every
periodic image (a periodic side must exceed h_max + 4·r_max); with a closed
axis, centre-based minus-sampling (spheres i with centre in the observed
region eroded by h_max + 2·r_max, every j as partner, normaliser the eroded
volume ``|W⊖|``), h_max = (n_h − 1)·dh. The observed region is the box, or the
voxel mask of a specimen (its field of view, :attr:`TwoPointTarget.region`,
eroded by :func:`packing.masks.erode` as the measurement erodes it).
A trial costs two neighbourhood sums (the moved sphere at its old and new
place, every partner within h_max + 2·r_max along an axis and 2·r_max across
it), never a recount; the sums are integer quanta, so the incremental B
equals a recount from the positions bit for bit.

References
----------
C. L. Y. Yeong, S. Torquato, "Reconstructing random media", Phys. Rev. E 57
(1998) 495–506, doi:10.1103/PhysRevE.57.495.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import _twopoint_control_kernel as kernel
from .errors import InputError
from .masks import erode

#: Quantum of a lens volume: (4/3)π·r_max³ / 2**QUANTUM_BITS.
QUANTUM_BITS = 32


@dataclass(frozen=True)
class TwoPointTarget:
    """Reference B(h) along x, y, z and the weight of the two-point distance.

    Attributes
    ----------
    B : ndarray (3, n_h)
        B_a(h_k) of the reference along x, y, z at h_k = k·dh (dimensionless).
    dh : float
        Lag step (length units).
    density : float
        Reference volume fraction p (the distance is in units of p(1 − p)).
    weight : float
        W ≥ 0; W = 0 records the distance without controlling by it.
    region : tuple or None
        The observed region W of a specimen as a voxel mask ``(mask, origin,
        voxel_size)``: bool (nz, ny, nx), its lowest corner and voxel edges
        (x, y, z, length units); None: the box.
    """

    B: np.ndarray
    dh: float
    density: float
    weight: float = 1.0
    region: tuple | None = None

    def __post_init__(self):
        B = np.array(self.B, dtype=np.float64)
        if B.ndim != 2 or B.shape[0] != 3 or B.shape[1] < 1 or not np.all(np.isfinite(B)):
            raise InputError(f"two-point target: B must be 3 finite rows (x, y, z) of lags, got shape {B.shape}")
        for name, value, ok in (("dh", self.dh, lambda v: v > 0), ("density", self.density, lambda v: 0 < v < 1),
                                ("weight", self.weight, lambda v: v >= 0)):
            if not (isinstance(value, (int, float, np.floating)) and math.isfinite(value) and ok(value)):
                raise InputError(f"two-point target: bad {name} {value!r}")
        B.setflags(write=False)
        object.__setattr__(self, "B", B)
        if self.region is not None:
            object.__setattr__(self, "region", _checked_region(self.region))

    @property
    def h_max(self) -> float:
        """Largest lag (n_h − 1)·dh (length units)."""
        return float(self.dh * (self.B.shape[1] - 1))


def _checked_region(region) -> tuple:
    try:
        mask, origin, voxel = region
        mask = np.array(mask, dtype=bool)
        origin = np.array(origin, dtype=np.float64).reshape(3)
        voxel = np.array(voxel, dtype=np.float64).reshape(3)
    except (TypeError, ValueError):
        raise InputError("two-point target: region must be (mask, origin, voxel_size)") from None
    if mask.ndim != 3 or not mask.any() or not np.all(np.isfinite(origin)) or not np.all(np.isfinite(voxel) & (voxel > 0)):
        raise InputError("two-point target: the region needs a 3D mask with a voxel, a finite origin and voxel "
                         "edges > 0")
    for array in (mask, origin, voxel):
        array.setflags(write=False)
    return mask, origin, voxel


def check_box(target: TwoPointTarget, lo, hi, periodic, r_max) -> float:
    """The volume ``|W⊖|`` of the observed region eroded for minus-sampling; InputError when it cannot hold the lags.

    A periodic side must exceed h_max + 4·r_max (so that at most one image
    of a pair reaches a lag); the box eroded by h_max + 2·r_max on its
    closed axes (or the region's mask, :func:`inner_mask`) must not be empty.
    """
    return _inner_region(target, lo, hi, periodic, r_max)[0]


def _inner_region(target, lo, hi, periodic, r_max) -> tuple:
    """(``|W⊖|``, the eroded mask or None for the box) of :func:`check_box`."""
    lo, hi, periodic = np.asarray(lo, float), np.asarray(hi, float), np.asarray(periodic, bool)
    if target.region is not None:
        if np.any(periodic):
            raise InputError("two-point control in a mask: the box must have no periodic axis")
        inner = inner_mask(target, r_max)
        return float(np.count_nonzero(inner) * np.prod(target.region[2])), inner
    length = hi - lo
    short = [a for a in range(3) if periodic[a] and length[a] <= target.h_max + 4.0 * r_max]
    if short:
        raise InputError(f"two-point control: the periodic side {'xyz'[short[0]]} = {length[short[0]]:.6g} must "
                         f"exceed h_max + 4 r_max = {target.h_max + 4.0 * r_max:.6g}; lower --hmax")
    inner_length = length - 2.0 * np.where(periodic, 0.0, target.h_max + 2.0 * r_max)
    if np.any(inner_length <= 0.0):
        raise InputError(f"two-point control: the box eroded by h_max + 2 r_max = {target.h_max + 2.0 * r_max:.6g} "
                         "on its closed axes is empty; lower --hmax")
    return float(np.prod(inner_length)), None


def kernel_state(target: TwoPointTarget, S, box, lo, hi, periodic) -> tuple:
    """The kernel's state tuple (module :mod:`packing._twopoint_control_kernel`) for the spheres ``S``.

    ``S`` and ``box`` are the hard-sphere rows of :mod:`packing._mc_kernel`
    (internal order, centres wrapped into the box); Q is counted here.

    Raises
    ------
    InputError
        As :func:`check_box`.
    """
    lo = np.asarray(lo, float)
    hi = np.asarray(hi, float)
    periodic = np.asarray(periodic, bool)
    length = hi - lo
    n = S.shape[0]
    r_max = float(S[:, 3].max())
    volume, inner = _inner_region(target, lo, hi, periodic, r_max)
    reach = target.h_max + 2.0 * r_max
    margin = np.where(periodic, 0.0, reach)
    edge = 2.0 * r_max
    ncell = np.maximum(1, np.floor(length / edge)).astype(np.int64)
    while np.prod(ncell.astype(float)) > max(4096, 16 * n):
        ncell = np.maximum(1, ncell // 2)
    width = length / ncell
    offsets = _bar_offsets(np.ceil(reach / width).astype(np.int64), ncell, periodic)
    quantum = 4.0 / 3.0 * math.pi * r_max**3 / 2.0**QUANTUM_BITS
    geo = np.zeros((8, 3))
    geo[kernel.ORIGIN] = lo
    geo[kernel.INV_CELL] = ncell / length
    geo[kernel.INNER_LO] = np.where(periodic, -np.inf, lo + margin)
    geo[kernel.INNER_HI] = np.where(periodic, np.inf, hi - margin)
    geo[kernel.LAGS] = (target.dh, quantum, quantum / volume)
    geo[kernel.NORM, 0] = 1.0 / (target.density * (1.0 - target.density))
    geo[kernel.MASK_VOXEL] = np.inf
    if inner is None:
        inner = np.ones((1, 1, 1), bool)
    else:  # the mask decides alone, as the measurement's MaskRegion does
        geo[kernel.INNER_LO], geo[kernel.INNER_HI] = -np.inf, np.inf
        geo[kernel.MASK_ORIGIN], geo[kernel.MASK_VOXEL] = target.region[1], target.region[2]
    nh = target.B.shape[1]
    cells = int(np.prod(ncell))
    state = (geo, ncell, periodic.copy(), offsets, np.full(cells, -1, np.int64), np.empty(n, np.int64),
             np.empty(n, np.int64), np.empty(n, np.int64), np.zeros((3, nh), np.int64), np.zeros((3, nh), np.int64),
             np.array(target.B), inner)
    kernel.build(S, *state[:2], *state[4:8])
    kernel.recount(S, box, *state)
    return state


def inner_mask(target: TwoPointTarget, r_max) -> np.ndarray:
    """The region's mask eroded by h_max + 2·r_max (:func:`packing.masks.erode`); InputError when empty."""
    mask, _, voxel = target.region
    reach = target.h_max + 2.0 * r_max
    inner = erode(mask, voxel, reach)
    if not inner.any():
        raise InputError(f"two-point control: the mask eroded by h_max + 2 r_max = {reach:.6g} is empty; "
                         "lower --hmax")
    return inner


def _bar_offsets(reach_cells, ncell, periodic):
    """Cell offsets of the three bars (±reach along axis a, ±1 across), each cell once."""
    rows = []
    for a in range(3):
        ranges = [np.arange(-reach_cells[a], reach_cells[a] + 1) if b == a else np.arange(-1, 2) for b in range(3)]
        rows.append(np.stack(np.meshgrid(*ranges, indexing="ij"), axis=-1).reshape(-1, 3))
    offsets = np.concatenate(rows)
    offsets = np.where(periodic, offsets % ncell, offsets)
    return np.ascontiguousarray(np.unique(offsets, axis=0), dtype=np.int64)


def empty_state() -> tuple:
    """A state of the kernel's types with no lag, for runs without two-point control."""
    return (np.zeros((8, 3)), np.ones(3, np.int64), np.ones(3, bool), np.zeros((1, 3), np.int64),
            np.full(1, -1, np.int64), np.empty(0, np.int64), np.empty(0, np.int64), np.empty(0, np.int64),
            np.zeros((3, 0), np.int64), np.zeros((3, 0), np.int64), np.zeros((3, 0)), np.ones((1, 1, 1), bool))


def curves(state) -> np.ndarray:
    """B_a(h_k) (3, n_h) of the state's sums (dimensionless)."""
    return state[8] * state[0][kernel.LAGS, 2]


def recount(state, S, box) -> tuple:
    """(sums Q recounted from the positions ``S``, distance); the state is left unchanged."""
    copy = tuple(np.array(a) for a in state)
    kernel.build(S, *copy[:2], *copy[4:8])
    distance = kernel.recount(S, box, *copy)
    return copy[8], float(distance)


def distance(state) -> float:
    """d_2pt of the state's sums."""
    state[9][:, :] = 0
    return float(kernel.distance_of(state[8], state[9], state[10], state[0]))
