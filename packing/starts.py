r"""Starts of a structure in a container: a lattice, random addition, or a dense growth.

:func:`start_packing` chooses: the lattice implantation
(:func:`packing.polydisperse.implant`) when it holds the spheres (in a
cylinder only up to :data:`CONTAINER_LATTICE_LIMIT`: above it translations
from a lattice would not melt it), else random sequential addition, largest
first (:func:`packing.polydisperse.random_implant`), else, in a cylinder, a
growth (:func:`grown_implant`): the jamming generator
(:mod:`packing.jamming`) compresses a box, not a cylinder.

Growth (:func:`grown_implant`), in the spirit of Lubachevsky–Stillinger
growth (Lubachevsky & Stillinger 1990, J. Stat. Phys. 60, 561,
DOI 10.1007/BF01025983) with Monte Carlo translations in place of
event-driven dynamics:

1. every radius R_i is shrunk by a common factor to the fraction
   :data:`START_FRACTION` and the spheres placed by random sequential
   addition in the container;
2. repeatedly: ``sweeps`` Metropolis sweeps in the container
   (:class:`packing.montecarlo.MonteCarlo`, step tuned to 40 % acceptance),
   then each radius grows towards its target by its room,

   .. math::

      r_i ← \min\big(R_i,\; r_i + \min(\min_j s_{ij} g_{ij},\; w_i)\big),
      \quad g_{ij} = |c_i − c_j| − r_i − r_j,

   s_ij = ½ when sphere j still grows and 1 when it has its target, w_i the
   distance to the container's wall and the closed faces (w_i = R_c − ρ_i − r_i
   for a cylinder, ρ_i the distance to the axis): two neighbours growing
   together use at most the gap between them, so no overlap can appear
   (10⁻⁹ of the largest radius is kept free against rounding);
3. until every radius is its target (the packing then has exactly the given
   radii), or ``cycles`` are spent, or the missing volume Σ (R_i³ − r_i³) fell
   by less than 1 % over :data:`STALL_CYCLES` cycles (InputError: jammed
   below the target).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import cKDTree

from .container import Container
from .errors import InputError
from .model import Packing
from .montecarlo import MonteCarlo
from .polydisperse import implant, random_implant

#: Fraction above which a start in a cylinder container is not taken from a lattice: random translations
#: from a lattice give random structures only below hard-sphere freezing (0.494; Hoover & Ree 1968,
#: J. Chem. Phys. 49, 3609, DOI 10.1063/1.1670641).
CONTAINER_LATTICE_LIMIT = 0.48
#: Volume fraction of the random sequential addition the growth starts from.
START_FRACTION = 0.30
#: Cycles over which the volume fraction must grow by 10⁻⁴, else the growth has stalled (jammed).
STALL_CYCLES = 50
#: Gap kept free at every growth, relative to the largest radius (rounding of the distances).
_MARGIN = 1e-9


def _room(packing: Packing, container: Container, done, margin) -> np.ndarray:
    """Per sphere: how much its radius may grow (length units; module docstring, step 2).

    A gap g to a sphere that still grows is shared (g/2 each), to a sphere
    at its target or to a wall it is the sphere's own; ``margin`` is kept free.
    """
    c, r = packing.centres, packing.radii
    room = np.full(packing.n, np.inf)
    for a in range(3):
        if not packing.periodic[a]:
            room = np.minimum(room, np.minimum(c[:, a] - packing.lo[a], packing.hi[a] - c[:, a]) - r)
    if not container.is_box:
        rho = np.hypot(c[:, 0] - container.cx, c[:, 1] - container.cy)
        room = np.minimum(room, container.radius - rho - r)
    reach = 2.0 * float(r.max()) + 2.0 * float(np.max(np.where(np.isfinite(room), room, 0.0)))
    pairs = cKDTree(c).query_pairs(reach, output_type="ndarray")
    if len(pairs):
        i, j = pairs[:, 0], pairs[:, 1]
        g = np.linalg.norm(c[i] - c[j], axis=1) - r[i] - r[j] - margin
        np.minimum.at(room, i, np.where(done[j], g, 0.5 * g))
        np.minimum.at(room, j, np.where(done[i], g, 0.5 * g))
    return np.maximum(room - margin, 0.0)


def grown_implant(radii, lo, hi, periodic, seed=0, container=None, sweeps=10, cycles=2000) -> Packing:
    """Spheres of exactly the given radii, wholly in the container, grown from a dilute start (module docstring).

    Parameters
    ----------
    radii : array_like (N,)
        Target radii (length units).
    lo, hi, periodic
        The box (walls on closed axes).
    seed : int
        Seed of the start and of every Monte Carlo run (cycle k uses seed + 1 + k).
    container : Container, optional
        Default: the box.
    sweeps : float
        Metropolis sweeps between two growth steps.
    cycles : int
        Growth steps allowed.

    Returns
    -------
    Packing
    """
    target = np.asarray(radii, dtype=np.float64).reshape(-1)
    if target.size == 0 or not np.all(np.isfinite(target)) or np.any(target <= 0):
        raise InputError("grown_implant needs at least one radius, all finite and > 0")
    container = Container() if container is None else container
    lo = np.asarray(lo, dtype=np.float64)
    hi = np.asarray(hi, dtype=np.float64)
    periodic = np.asarray(periodic, dtype=bool)
    volume = container.volume(lo, hi)
    p = float(np.sum(4.0 / 3.0 * math.pi * target**3)) / volume
    if p >= 1.0:
        raise InputError(f"{target.size} spheres fill {p:.3g} times the {container.describe()} container")
    packing = random_implant(target * min(1.0, (START_FRACTION / p) ** (1.0 / 3.0)), lo, hi, periodic, seed=seed,
                             container=container)
    history = []
    for cycle in range(int(cycles)):
        r = packing.radii
        if np.array_equal(r, target):
            return packing
        mc = MonteCarlo(packing, move="metropolis", seed=seed + 1 + cycle, tune_sweeps=min(5, int(sweeps)),
                        container=container)
        mc.run(sweeps)
        packing = mc.packing
        allowed = r + _room(packing, container, r == target, _MARGIN * float(target.max()))
        grown = np.where(allowed >= target, target, allowed)
        packing = Packing(packing.centres, grown, lo, hi, periodic)
        history.append(float(np.sum(target**3 - grown**3)))
        if len(history) > STALL_CYCLES and history[-1] > 0.99 * history[-1 - STALL_CYCLES]:
            break
    reached = float(np.sum(4.0 / 3.0 * math.pi * packing.radii**3)) / volume
    if np.array_equal(packing.radii, target):
        return packing
    raise InputError(f"growing {target.size} spheres to p = {p:.4f} in the {container.describe()} container "
                     f"stalled at p = {reached:.4f}")


def start_packing(radii, lo, hi, periodic, seed=0, container=None):
    """(packing, method): a lattice, random addition or growth (module docstring).

    ``method`` is ``"lattice"``, ``"random"`` or ``"grown"``; InputError when
    nothing places the spheres.
    """
    container = Container() if container is None else container
    radii = np.asarray(radii, dtype=np.float64).reshape(-1)
    p = float(np.sum(4.0 / 3.0 * math.pi * radii**3)) / container.volume(lo, hi)
    errors = []
    if container.is_box or p <= CONTAINER_LATTICE_LIMIT:
        try:
            return implant(radii, lo, hi, periodic, seed=seed, container=container), "lattice"
        except InputError as error:
            errors.append(str(error))
    try:
        return random_implant(radii, lo, hi, periodic, seed=seed, container=container), "random"
    except InputError as error:
        errors.append(str(error))
    if container.is_box:
        raise InputError("; ".join(errors))
    return grown_implant(radii, lo, hi, periodic, seed=seed, container=container), "grown"
