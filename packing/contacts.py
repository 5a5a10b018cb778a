r"""Contact networks of sphere packings: touching pairs and faces, rattlers, isostatic counting.

Contacts (:func:`contact_pairs`, :func:`contact_network`)
    Spheres i, j touch when d_ij ≤ (r_i + r_j)·(1 + tol), tol a gap
    relative to the contact distance (minimum image on periodic axes;
    overlapping pairs count); a sphere touches a closed face when its gap to
    it is ≤ tol·r_i (its gap to its mirror image within tol·2r_i).

Rattlers
    Spheres with fewer than d + 1 = 4 contacts cannot be held by
    frictionless contacts; they are removed, which may leave neighbours
    with fewer than 4, and so on until every remaining sphere has ≥ 4
    contacts with remaining spheres or faces (Donev, Torquato & Stillinger
    2005, PRE 71, 011105, doi:10.1103/PhysRevE.71.011105). The rest is the
    backbone of N_nr spheres.

Isostaticity
    A rigid frictionless backbone needs at least as many contacts as degrees
    of freedom: N_c ≥ 3·N_nr − t + 1, t the periodic axes (the trivial
    translations; t = 3 gives 3·(N_nr − 1) + 1, Donev et al. 2005), the
    + 1 for the density that jamming maximises. A random jammed packing is
    isostatic, Z_nr = 2·N_c/N_nr → 2d = 6 (O'Hern, Silbert, Liu & Nagel
    2003, PRE 68, 011306, doi:10.1103/PhysRevE.68.011306); a crystal is
    hyperstatic (FCC: 12).

One rule for the generator and the certificate: :func:`packing.jamming.jam`
decides "jammed" with :func:`contact_network` on the packing it returns,
and :func:`analysis.jamming_certificate.certify` with the same function.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from .errors import InputError
from .model import Packing

#: Contacts a frictionless sphere in 3D needs to be held (d + 1).
MIN_CONTACTS = 4
#: Default relative gap tolerance of a contact network.
TOLERANCE = 1e-4


def _check_tolerance(tolerance) -> None:
    if not (isinstance(tolerance, (int, float)) and math.isfinite(tolerance) and tolerance >= 0):
        raise InputError(f"contact tolerance must be a finite number ≥ 0, got {tolerance!r}")


@dataclass(frozen=True, eq=False)
class _Near:
    """Pairs and faces within a relative gap ``tolerance`` (filtered again for any smaller one).

    ``distance`` and ``contact`` (= r_i + r_j) of each pair (i < j); ``walls``
    (sphere, axis) of the faces, ``wall_gap`` the gap to the face and
    ``wall_radius`` r_i (the face counts when gap ≤ tol·r_i).
    """

    pairs: np.ndarray
    distance: np.ndarray
    contact: np.ndarray
    walls: np.ndarray
    wall_gap: np.ndarray
    wall_radius: np.ndarray

    def within(self, tolerance):
        """(pairs, walls) in contact at ``tolerance`` ≤ the one they were gathered at."""
        pairs = self.pairs[self.distance <= self.contact * (1.0 + tolerance)]
        return pairs, self.walls[self.wall_gap <= tolerance * self.wall_radius]


def _near(packing, tolerance) -> _Near:
    """Every pair and face of ``packing`` within the relative gap ``tolerance`` (module docstring)."""
    pairs = np.zeros((0, 2), np.int64)
    distance = np.zeros(0)
    if packing.n >= 2:
        lengths = packing.box_size
        periodic = packing.periodic
        local = packing.centres - packing.lo
        reach = 2.0 * float(packing.radii.max()) * (1.0 + tolerance) * (1.0 + 1e-9)
        extent = np.ptp(local, axis=0)
        boxsize = np.where(periodic, lengths, 2.0 * extent + 2.0 * reach + 1.0)
        shifted = np.where(periodic, np.mod(local, lengths), local - local.min(axis=0))
        shifted[shifted >= boxsize] = 0.0
        pairs = np.asarray(cKDTree(shifted, boxsize=boxsize).query_pairs(reach, output_type="ndarray"),
                           dtype=np.int64).reshape(-1, 2)
        delta = packing.centres[pairs[:, 1]] - packing.centres[pairs[:, 0]]
        delta = np.where(periodic, delta - lengths * np.rint(delta / lengths), delta)
        distance = np.sqrt(np.einsum("ij,ij->i", delta, delta))
    contact = packing.radii[pairs[:, 0]] + packing.radii[pairs[:, 1]]
    walls, gaps = [], []
    for axis in np.flatnonzero(~packing.periodic):
        x = packing.centres[:, axis]
        for gap in (x - packing.lo[axis] - packing.radii, packing.hi[axis] - x - packing.radii):
            near = np.flatnonzero(gap <= tolerance * packing.radii)
            walls += [(int(i), int(axis)) for i in near]
            gaps.append(gap[near])
    walls = np.array(walls, dtype=np.int64).reshape(-1, 2)
    wall_gap = np.concatenate(gaps) if gaps else np.zeros(0)
    keep = distance <= contact * (1.0 + tolerance)
    return _Near(pairs[keep], distance[keep], contact[keep], walls, wall_gap, packing.radii[walls[:, 0]])


def contact_pairs(packing, tolerance=1e-6):
    """Pairs (i < j) in contact: d_ij ≤ (r_i + r_j)·(1 + tolerance) (minimum image on periodic axes).

    ``tolerance`` is *relative* to the contact distance r_i + r_j; overlapping
    pairs (d < r_i + r_j) count as contacts.
    """
    _check_tolerance(tolerance)
    return _near(packing, tolerance).pairs


@dataclass(frozen=True, eq=False)
class ContactNetwork:
    """Contacts of a packing at a relative gap tolerance (module docstring).

    Attributes
    ----------
    pairs : ndarray (M, 2)
        Sphere pairs in contact (i < j).
    walls : ndarray (W, 2)
        (sphere, axis) of sphere–face contacts (a sphere touching both faces
        of an axis appears twice).
    rattler : ndarray bool (N,)
        Rattlers after iterative removal.
    contacts : ndarray int (N,)
        Contacts of each sphere (pairs and faces, all spheres).
    backbone_contacts : ndarray int (N,)
        Contacts of each sphere with non-rattlers and faces (0 for rattlers).
    tolerance : float
    periodic_axes : int
    """

    pairs: np.ndarray
    walls: np.ndarray
    rattler: np.ndarray
    contacts: np.ndarray
    backbone_contacts: np.ndarray
    tolerance: float
    periodic_axes: int

    @property
    def n(self) -> int:
        return int(self.rattler.size)

    @property
    def n_backbone(self) -> int:
        """N_nr, the non-rattlers."""
        return int(np.count_nonzero(~self.rattler))

    @property
    def backbone_contact_count(self) -> int:
        """N_c: contacts between non-rattlers, plus their face contacts."""
        # Σ backbone_contacts = 2·(pair contacts) + face contacts
        return int(self.backbone_contacts.sum() + self.backbone_walls) // 2

    @property
    def backbone_walls(self) -> int:
        """Face contacts of non-rattlers."""
        return int(np.count_nonzero(~self.rattler[self.walls[:, 0]])) if len(self.walls) else 0

    @property
    def required_contacts(self) -> int:
        """3·N_nr − t + 1 (module docstring)."""
        return 3 * self.n_backbone - self.periodic_axes + 1

    @property
    def isostatic(self) -> bool:
        """N_nr > 0 and N_c ≥ 3·N_nr − t + 1."""
        return self.n_backbone > 0 and self.backbone_contact_count >= self.required_contacts

    @property
    def z_backbone(self) -> float:
        """Z_nr = mean contacts per non-rattler (faces included); NaN without a backbone."""
        return float(self.backbone_contacts[~self.rattler].mean()) if self.n_backbone else float("nan")

    def contact_distribution(self) -> dict:
        """Fraction of spheres with k contacts, k = 0 … max (all spheres)."""
        counts = np.bincount(self.contacts)
        return {int(k): float(c / self.n) for k, c in enumerate(counts) if c}

    def counting(self) -> str:
        """One line: the counting bound and whether it holds, e.g. for a ``decided_by``."""
        if self.n_backbone == 0:
            return "every sphere is a rattler (no backbone)"
        relation = ">=" if self.isostatic else "<"
        return (f"{self.backbone_contact_count} backbone contacts {relation} 3*N_nr - t + 1 = "
                f"{self.required_contacts}" + ("" if self.isostatic else " (hypostatic)"))


def _checked(packing, tolerance) -> float:
    if not isinstance(packing, Packing):
        raise InputError(f"contact_network needs a Packing, got {type(packing).__name__}")
    tolerance = float(tolerance)
    if not (np.isfinite(tolerance) and 0.0 <= tolerance < 1.0):
        raise InputError(f"contact tolerance must be in [0, 1), got {tolerance!r}")
    return tolerance


def _network(packing: Packing, pairs, walls, tolerance: float) -> ContactNetwork:
    """The network of the contacts ``pairs`` and ``walls`` (at ``tolerance``), rattlers removed iteratively."""
    n = packing.n
    wall_count = np.bincount(walls[:, 0], minlength=n) if len(walls) else np.zeros(n, np.int64)
    contacts = np.bincount(pairs.ravel(), minlength=n) + wall_count
    rattler = np.zeros(n, bool)
    while True:
        alive = ~rattler
        keep = alive[pairs[:, 0]] & alive[pairs[:, 1]]
        backbone = np.bincount(pairs[keep].ravel(), minlength=n) + wall_count
        backbone[rattler] = 0
        new = alive & (backbone < MIN_CONTACTS)
        if not new.any():
            break
        rattler |= new
    return ContactNetwork(pairs, walls, rattler, contacts, backbone, tolerance, int(packing.periodic.sum()))


def contact_network(packing: Packing, tolerance=TOLERANCE) -> ContactNetwork:
    """Contact network at the relative gap ``tolerance``, rattlers removed iteratively (module docstring)."""
    tolerance = _checked(packing, tolerance)
    return _network(packing, *_near(packing, tolerance).within(tolerance), tolerance)


@dataclass(frozen=True, eq=False)
class IsostaticScan:
    """Outcome of :func:`isostatic_tolerance`.

    Attributes
    ----------
    tolerance : float or None
        The smallest scanned tolerance at which the backbone is isostatic
        (None: at none of them).
    network : ContactNetwork
        The network at ``tolerance`` (at the largest scanned one when None).
    tolerances, z : ndarray
        The scanned tolerances and the mean contact number Z(tol) of all
        spheres at each (pairs and faces), the cumulative curve of Donev et al.
    """

    tolerance: float | None
    network: ContactNetwork
    tolerances: np.ndarray
    z: np.ndarray


#: Tolerances :func:`isostatic_tolerance` scans: 10 per decade from 10⁻⁷ to 10⁻².
SCAN_TOLERANCES = 10.0 ** (np.arange(-70, -19) / 10.0)


def isostatic_tolerance(packing: Packing, tolerances=SCAN_TOLERANCES) -> IsostaticScan:
    r"""The smallest relative gap tolerance at which the rattler-free network of ``packing`` is isostatic.

    A packing that is jammed up to a numerical gap h* (an exact overlap
    removal, a finite compression rate, a file rounded to a few digits)
    has its contacts spread over relative gaps 0 … h*, with the near
    contacts beyond (g(r) − 1 ∝ (r/D − 1)^−0.4 just above contact, Donev,
    Torquato & Stillinger 2005, PRE 71, 011105, doi:10.1103/PhysRevE.71.011105).
    The cumulative contact number Z(tol) = (2·N_pairs(tol) + N_faces(tol)) / N
    then rises to the isostatic value about 2d = 6 at tol ≈ h* and on
    slowly: the tolerance at which the network first meets the counting
    bound N_c ≥ 3·N_nr − t + 1 (module docstring) is the packing's own
    contact scale. Scanned in increasing order over ``tolerances``
    (dimensionless, relative to r_i + r_j; default :data:`SCAN_TOLERANCES`,
    10⁻⁷ … 10⁻²); a fluid or a random sequential addition meets it at none
    (their Z(10⁻²) is about 1), a jam packing at 10⁻³·⁵ … 10⁻³, a crystal
    at contact at the first.

    Parameters
    ----------
    packing : Packing
    tolerances : array_like
        Increasing relative tolerances in [0, 1).

    Returns
    -------
    IsostaticScan
    """
    tolerances = np.asarray(tolerances, dtype=float)
    if not (tolerances.ndim == 1 and tolerances.size and np.all(np.diff(tolerances) > 0)):
        raise InputError("isostatic_tolerance needs increasing tolerances")
    largest = _checked(packing, tolerances[-1])
    _checked(packing, tolerances[0])
    contacts = list(map(_near(packing, largest).within, tolerances))
    z = np.array([(2 * len(pairs) + len(walls)) / packing.n for pairs, walls in contacts])
    for tolerance, (pairs, walls) in zip(tolerances, contacts):
        network = _network(packing, pairs, walls, float(tolerance))
        if network.isostatic:
            return IsostaticScan(float(tolerance), network, tolerances, z)
    return IsostaticScan(None, network, tolerances, z)


__all__ = ["MIN_CONTACTS", "SCAN_TOLERANCES", "TOLERANCE", "ContactNetwork", "IsostaticScan", "contact_network",
           "contact_pairs", "isostatic_tolerance"]
