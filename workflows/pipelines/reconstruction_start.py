r"""The start of a reconstruction: a lattice melted by translations, or a jammed random packing.

Random translations from a lattice randomise a hard-sphere structure only
below the density at which the crystal is the stable (or a long-lived
metastable) phase: Metropolis moves from FCC give a random structure at
p ≤ :data:`LATTICE_LIMIT` = 0.48 (benchmarks/results/convergence.md:
converged up to 0.45, Q6 = 0.37 still after 10⁵ sweeps at 0.50), which agrees
with hard-sphere freezing at 0.494 and melting at 0.545 (Hoover & Ree 1968,
J. Chem. Phys. 49, 3609, DOI 10.1063/1.1670641). A denser reference (e.g.
Finney's random close packing, p ≈ 0.64) reconstructed from a lattice keeps
the crystal (Q6 ≈ 0.53 after 1000 sweeps, against ≈ 0.02 for a random packing).

``start`` of :class:`workflows.pipelines.reconstruct.ReconstructSettings`:

* ``lattice``: implantation on a lattice, then ``mc_sweeps`` random
  translations (:func:`workflows.pipelines.reconstruct.homogeneous_start`);
* ``jam``: a random packing from the jamming generator
  (:func:`packing.jamming.jam`, random centres compressed to the target),
  brought to the start density p exactly (:func:`jammed_start`);
* ``auto`` (default): ``jam`` when p > :data:`LATTICE_LIMIT`, else ``lattice``
  (:func:`choose_start`). p is the density of the structure the run starts
  from: the reference's, or D_sim of gap generation.

A jammed start lies close to its jamming point, so the annealing translations
of the default range d0 = R̄ are all refused. With a jammed start the
schedule options left at their defaults are (:func:`jam_schedule`): range
d0 = :data:`JAM_RANGE`·ḡ (:func:`jam_range`), ḡ the median gap between a
sphere and its nearest neighbour (ḡ = median_i min_j (``|c_i − c_j|`` − r_i −
r_j)), :data:`JAM_TRIALS_PER_SPHERE` trials per sphere and α =
:data:`JAM_ALPHA`. On the Finney reference (3444 spheres at p = 0.6386,
seed 1, d0 = 0.0013 R) the distance falls from 0.802 to 0.650 in 2000 trials
per sphere with α = 1 (acceptance 0.32); over five seeds from 0.844 ± 0.16 to
0.673 ± 0.15, against a noise floor of 0.872 ± 0.20
(``benchmarks/results/finney_reconstruction.md``); trials of 0.05 R are
accepted 0.5 % of the time and of 1 R never. These moves keep the density.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from morphopack.analysis.overlap import check_overlaps
from morphopack.packing.errors import InputError
from morphopack.packing.jamming import DEFAULT_RATE, jam
from morphopack.packing.model import Packing

#: Start choices (``--start``).
STARTS = ("auto", "lattice", "jam")
#: Density up to which translations from a lattice randomise the structure (``auto``: lattice at or below it).
LATTICE_LIMIT = 0.48
#: Annealing range of a jammed start, in median nearest-neighbour gaps.
JAM_RANGE = 3.0
#: Annealing trials per sphere and decay rate α of a jammed start (defaults of :func:`jam_schedule`).
JAM_TRIALS_PER_SPHERE = 2000
JAM_ALPHA = 1.0
#: Compressions tried in turn until one reaches the target: (Lubachevsky–Stillinger rate, seed offset).
#: A slower compression jams denser (and, below ~3·10⁻³, starts to crystallise equal spheres).
JAM_ATTEMPTS = ((DEFAULT_RATE, 0), (DEFAULT_RATE / 3.0, 0), (DEFAULT_RATE / 3.0, 1000), (DEFAULT_RATE / 10.0, 0))
#: Shortfall of the first jam below the target beyond which slower compressions are not tried (they gain
#: about 0.01 in φ_J for equal spheres: 0.6440 → 0.6456 from rate 3·10⁻² to 10⁻², benchmarks/results/dense_packings.md).
RETRY_WINDOW = 0.01
#: The jam aims at the target × this, and the packing is dilated back to the target: every gap opens by at least
#: (JAM_MARGIN)^(1/3) − 1 = 5·10⁻⁴ of its centre distance. A packing compressed exactly to a target it can reach
#: is held by its contacts (gaps of 10⁻⁹ R, the annealing range d0 with them); this is the room for the moves.
JAM_MARGIN = 1.0015
#: Relative tolerance on the edges of a cubic box.
_CUBE_TOLERANCE = 1e-9


@dataclass(frozen=True)
class StartChoice:
    """Which start a reconstruction uses and why (recorded in ``run.json``)."""

    requested: str
    used: str
    density: float
    reason: str

    def describe(self) -> dict:
        """JSON-ready record."""
        return {"requested": self.requested, "used": self.used, "density": self.density,
                "lattice_limit": LATTICE_LIMIT, "reason": self.reason}


def choose_start(requested: str, density: float) -> StartChoice:
    """The start for ``requested`` (``auto``, ``lattice`` or ``jam``) at the start density ``density``."""
    if requested not in STARTS:
        raise InputError(f"unknown start {requested!r}; choose one of {', '.join(STARTS)}")
    if requested != "auto":
        return StartChoice(requested, requested, density, f"--start {requested}")
    if density > LATTICE_LIMIT:
        return StartChoice(requested, "jam", density,
                           f"p = {density:.4f} > {LATTICE_LIMIT}: translations from a lattice do not randomise "
                           "it (the crystal stays); random start from the jamming generator")
    return StartChoice(requested, "lattice", density,
                       f"p = {density:.4f} <= {LATTICE_LIMIT}: translations from a lattice randomise it")


def _cube_edge(lo, hi) -> float:
    edges = np.asarray(hi, float) - np.asarray(lo, float)
    if np.ptp(edges) > _CUBE_TOLERANCE * edges.max():
        raise InputError(f"a jammed start needs a cubic simulation box, got edges {edges.tolist()}; "
                         "use --start lattice or a cubic --region")
    return float(edges.max())


def jammed_start(radii, lo, hi, periodic, density, seed) -> tuple:
    """A random hard-sphere start at ``density`` in the cube [lo, hi] from the jamming generator; (packing, record).

    :func:`packing.jamming.jam` with ``target_density`` = ``density`` ×
    :data:`JAM_MARGIN` stops there when it lies below the jamming point of its
    compression, or else returns the jammed packing it reached (denser or
    looser than the target).
    A looser one is tried again with the slower compressions of
    :data:`JAM_ATTEMPTS` (denser jamming points) until one is not looser
    (else the densest is kept), unless the first falls short by more than
    :data:`RETRY_WINDOW` (a target no compression rate reaches). A denser
    packing is dilated about its corner (centres × λ, λ³ = p_jam / p ≥ the
    margin when the jam reached its aim; radii kept: every gap grows, so it
    stays hard), which also maps its cube
    onto the simulation box; a looser one (the target is not reachable) keeps
    its own, larger cube and a warning says so. The box then grows by a few
    ulps if rounding put a pair 1 ulp inside contact (checked on the exact
    rule of :func:`analysis.overlap.check_overlaps`).

    Parameters
    ----------
    radii : ndarray (N,)
        Radii (length units).
    lo, hi : ndarray (3,)
        The simulation box, a cube.
    periodic : ndarray (3,) of bool
    density : float
        Target volume fraction (Σ (4/3)πr³ / ``|box|``).
    seed : int
        Seed of the jamming generator (same seed, same bits).
    """
    began = time.perf_counter()
    edge = _cube_edge(lo, hi)
    attempts, result = [], None
    for rate, offset in JAM_ATTEMPTS:
        trial = jam(radii, periodic=tuple(bool(p) for p in periodic), rate=rate,
                    target_density=density * JAM_MARGIN, seed=seed + offset)
        attempts.append({"rate": rate, "seed": seed + offset, "density": trial.density,
                         "wall_time_s": trial.wall_time})
        if result is None or trial.density > result.density:
            result = trial
        if trial.density >= density * (1.0 - 1e-12) or density - attempts[0]["density"] > RETRY_WINDOW:
            break
    jammed = result.packing
    own_edge = float(jammed.box_size.max())
    scale = max(edge / own_edge, 1.0)
    lo = np.asarray(lo, dtype=np.float64)
    centres = lo + jammed.centres * scale
    side = max(edge, own_edge)
    for ulps in (0, 1, 4, 16, 64, 256):
        grown = side * (1.0 + ulps * 2.0**-52)
        packing = Packing(centres, jammed.radii, lo, lo + grown, np.asarray(periodic, bool))
        if check_overlaps(packing).ok:
            break
    else:
        raise InputError("jammed start: the dilated packing overlaps after rounding (please report)")
    reached = abs(packing.volume_fraction - density) <= 1e-9 * density
    if not reached:
        print(f"morphopack: warning: the jamming generator jammed at p = {result.density:.4f} below the target "
              f"{density:.4f}; the start keeps p = {packing.volume_fraction:.4f} in a box of edge {grown:.6g} "
              f"(the simulation box has {edge:.6g})", file=sys.stderr)
    record = {"n": packing.n, "density": packing.volume_fraction, "target_density": density,
              "target_reached": bool(reached), "dilation": scale, "box_growth_ulps": ulps,
              "jamming": result.summary(), "attempts": attempts, "wall_time_s": time.perf_counter() - began}
    return packing, record


def jam_range(packing: Packing) -> float:
    """d0 = :data:`JAM_RANGE` × the median nearest-neighbour gap (length units; module docstring)."""
    size = packing.box_size
    boxsize = np.where(packing.periodic, size, 3.0 * size)  # a closed axis: a period no pair reaches across
    centres = np.where(packing.periodic, np.mod(packing.centres - packing.lo, size), packing.centres - packing.lo)
    centres = np.where(centres >= boxsize, 0.0, centres)  # a coordinate rounded up to the period
    tree = cKDTree(centres, boxsize=boxsize)
    mean = float(np.mean(packing.radii))
    if packing.n < 2:
        return mean
    k = min(13, packing.n)
    distance, index = tree.query(centres, k=k)
    gaps = distance[:, 1:] - packing.radii[:, None] - packing.radii[index[:, 1:]]
    gap = float(np.median(gaps.min(axis=1)))
    return JAM_RANGE * gap if gap > 0 else JAM_RANGE * 1e-3 * mean


def jam_schedule(settings, start: Packing, n: int):
    """(settings, d0) for a jammed start (module docstring): ``steps`` and ``alpha`` left at None are set in the
    settings (so that a resumed run rebuilds the same schedule); d0, when None, is :func:`jam_range` of the start.

    ``n`` is the number of spheres annealed (the reference count).
    """
    settings = dataclasses.replace(
        settings, steps=JAM_TRIALS_PER_SPHERE * int(n) if settings.steps is None else settings.steps,
        alpha=JAM_ALPHA if settings.alpha is None else settings.alpha)
    return settings, jam_range(start) if settings.d0 is None else settings.d0


def start_density(radii, volume) -> float:
    """Volume fraction Σ (4/3)πr³ / V of ``radii`` in a box of volume ``volume``."""
    return float(np.sum(4.0 / 3.0 * math.pi * np.asarray(radii) ** 3) / volume)
