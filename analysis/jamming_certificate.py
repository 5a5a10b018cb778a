r"""Certification of jammed hard-sphere packings: contacts, rattlers, isostaticity, order.

Contact network (:func:`contact_network`)
    Spheres i, j touch when d_ij ≤ (r_i + r_j)·(1 + tol) (relative gap
    tolerance, :func:`analysis.order.contact_pairs`); a sphere touches a
    closed face when its gap to it is ≤ tol·r_i (its gap to its mirror image
    within tol·2r_i).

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
    2003, PRE 68, 011306); a crystal is hyperstatic (FCC: 12).

``is_jammed`` (:func:`certify`)
    True when the backbone is not empty, meets the counting bound, and —
    when a pressure (or mean relative overlap of the soft state it came
    from) is given — the pressure is positive. Counting is a necessary
    condition of collective jamming, exact on the cases that matter here
    (random close packings, crystals at contact, loose random packings) but
    not a proof; ``decided_by`` says which tests were made.

Order (:func:`order_metrics`)
    Global Q6 (:func:`analysis.order.steinhardt_q6`, 12 neighbours); local
    q6(i) distribution; crystalline spheres after ten Wolde, Ruiz-Montero &
    Frenkel (1996, J. Chem. Phys. 104, 9932, doi:10.1063/1.471721): bond i–j
    solid-like when Re Σ_m q̂_6m(i)·q̂*_6m(j) > 0.7 (normalised q_6m over the
    12 nearest neighbours), a sphere crystalline with ≥ 7 solid-like bonds
    (``freud.order.SolidLiquid`` for the bond products); and the split
    second peak of g(r) at √3·2R and 2·2R (R the mean radius), present in
    jammed random packings and absent from fluids (Donev et al. 2005).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from morphopack.packing.errors import InputError
from morphopack.packing.model import Packing

from .order import contact_pairs, freud_module, freud_system, radial_distribution, steinhardt_q6

#: Contacts a frictionless sphere in 3D needs to be held (d + 1).
MIN_CONTACTS = 4
#: Default relative gap tolerance of a contact.
TOLERANCE = 1e-4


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


def contact_network(packing: Packing, tolerance=TOLERANCE) -> ContactNetwork:
    """Contact network, rattlers removed iteratively (module docstring)."""
    if not isinstance(packing, Packing):
        raise InputError(f"contact_network needs a Packing, got {type(packing).__name__}")
    tolerance = float(tolerance)
    if not (np.isfinite(tolerance) and 0.0 <= tolerance < 1.0):
        raise InputError(f"contact tolerance must be in [0, 1), got {tolerance!r}")
    n = packing.n
    pairs = np.asarray(contact_pairs(packing, tolerance), dtype=np.int64).reshape(-1, 2)
    walls = []
    for axis in np.flatnonzero(~packing.periodic):
        x = packing.centres[:, axis]
        for gap in (x - packing.lo[axis] - packing.radii, packing.hi[axis] - x - packing.radii):
            walls += [(int(i), int(axis)) for i in np.flatnonzero(gap <= tolerance * packing.radii)]
    walls = np.array(walls, dtype=np.int64).reshape(-1, 2)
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


def order_metrics(packing: Packing, bins=50) -> dict:
    """Q6, local q6 distribution, crystalline fraction and g(r) second peak (module docstring)."""
    freud = freud_module()
    if packing.n <= 12:
        raise InputError(f"order metrics need more than 12 spheres, got {packing.n}")
    system = freud_system(packing)
    neighbours = {"num_neighbors": 12, "exclude_ii": True}
    local = freud.order.Steinhardt(6)
    local.compute(system, neighbors=neighbours)
    q6 = np.asarray(local.particle_order, dtype=float)
    solid = freud.order.SolidLiquid(6, q_threshold=0.7, solid_threshold=7, normalize_q=True)
    solid.compute(system, neighbors=neighbours)
    connections = np.asarray(solid.num_connections)
    counts, edges = np.histogram(q6[np.isfinite(q6)], bins=bins, range=(0.0, 0.6))
    return {
        "q6": steinhardt_q6(packing),
        "local_q6_mean": float(np.nanmean(q6)),
        "local_q6_histogram": {"edges": edges.tolist(), "counts": counts.tolist()},
        "crystalline_fraction": float(np.mean(connections >= 7)),
        "g_second_peak": second_peak(packing),
    }


def second_peak(packing: Packing, bins=110) -> dict:
    """g(r) near √3·2R and 2·2R (R the mean radius, bins of 0.02·2R): peaks, the dip between, split or not.

    Peaks are the maxima of g over [0.98, 1.04]·r₀ for r₀ = √3·2R and 4R,
    the dip the minimum between them; ``split`` when both peaks exceed the
    dip by 5 %. ``None`` when the box is too small (r up to 4.4R needed).
    """
    diameter = 2.0 * float(packing.radii.mean())
    r_max = 2.2 * diameter
    if np.any(packing.periodic & (2.0 * r_max > packing.box_size)):
        return None
    try:
        r, g = radial_distribution(packing, r_max, bins=bins)
    except InputError:
        return None
    a, b = np.sqrt(3.0) * diameter, 2.0 * diameter
    near_a = (r >= 0.98 * a) & (r <= 1.04 * a)
    near_b = (r >= 0.98 * b) & (r <= 1.04 * b)
    between = (r > a) & (r < b)
    peak_a, peak_b = float(g[near_a].max()), float(g[near_b].max())
    dip = float(g[between].min())
    return {"r_sqrt3": float(a), "g_sqrt3": peak_a, "r_2": float(b), "g_2": peak_b, "g_dip": dip,
            "split": bool(peak_a > 1.05 * dip and peak_b > 1.05 * dip)}


@dataclass(frozen=True, eq=False)
class JammingCertificate:
    """Outcome of :func:`certify`: the network, the decision and the order metrics (``order`` may be None)."""

    network: ContactNetwork
    jammed: bool
    decided_by: str
    pressure: float | None
    order: dict | None

    def as_dict(self) -> dict:
        """JSON-ready summary for run records."""
        net = self.network
        out = {
            "jammed": self.jammed,
            "decided_by": self.decided_by,
            "tolerance": net.tolerance,
            "contacts": int(len(net.pairs) + len(net.walls)),
            "rattlers": int(net.rattler.sum()),
            "rattler_fraction": float(net.rattler.mean()),
            "backbone": net.n_backbone,
            "backbone_contacts": net.backbone_contact_count,
            "required_contacts": net.required_contacts,
            "isostatic": net.isostatic,
            "z_backbone": net.z_backbone,
            "z_all": float(net.contacts.mean()),
            "contact_distribution": net.contact_distribution(),
            "pressure": self.pressure,
        }
        if self.order is not None:
            out.update(self.order)
        return out


def certify(packing: Packing, tolerance=TOLERANCE, pressure=None, order=True) -> JammingCertificate:
    """Is ``packing`` jammed? Counting on the rattler-free network, and the pressure when given.

    Parameters
    ----------
    packing : Packing
        Hard spheres.
    tolerance : float
        Relative gap tolerance of a contact (default 1e-4: above the gaps
        that the exact overlap removal of :func:`packing.jamming.jam` leaves
        in the force network, below the near contacts).
    pressure : float, optional
        Pressure, or mean relative overlap, of the state the packing came
        from (e.g. ``JammingResult.pressure``); must be > 0 for jammed.
    order : bool
        Also compute :func:`order_metrics`.

    Returns
    -------
    JammingCertificate
    """
    net = contact_network(packing, tolerance)
    if net.n_backbone == 0:
        jammed, how = False, "not jammed: every sphere is a rattler (no backbone)"
    elif not net.isostatic:
        jammed, how = False, (f"not jammed: {net.backbone_contact_count} backbone contacts < 3*N_nr - t + 1 = "
                              f"{net.required_contacts} (hypostatic)")
    elif pressure is not None and not float(pressure) > 0.0:
        jammed, how = False, f"not jammed: counting holds but the pressure is {float(pressure):g}"
    else:
        jammed = True
        how = (f"jammed: {net.backbone_contact_count} backbone contacts >= 3*N_nr - t + 1 = {net.required_contacts}"
               f" (Z_nr = {net.z_backbone:.3f})"
               + ("" if pressure is None else f", pressure {float(pressure):.2g} > 0"))
    return JammingCertificate(net, jammed, how, None if pressure is None else float(pressure),
                              order_metrics(packing) if order else None)
