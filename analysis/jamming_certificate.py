r"""Certification of jammed hard-sphere packings: contacts, rattlers, isostaticity, order.

Contact network, rattlers, isostaticity (:mod:`packing.contacts`)
    Pairs within a relative gap tolerance, faces within tol·r_i; rattlers
    (fewer than d + 1 = 4 contacts) removed iteratively (Donev, Torquato &
    Stillinger 2005, PRE 71, 011105, doi:10.1103/PhysRevE.71.011105); the
    backbone of N_nr spheres is isostatic when its N_c contacts meet
    N_c ≥ 3·N_nr − t + 1, t the periodic axes (O'Hern, Silbert, Liu & Nagel
    2003, PRE 68, 011306: Z_nr → 2d = 6 for a random jammed packing; FCC
    is hyperstatic, 12). :func:`packing.jamming.jam` decides "jammed" with
    the same network on the packing it returns, so its ``jammed`` and this
    certificate at its ``contact_tolerance`` and ``pressure`` agree.

Tolerance (:func:`certify`)
    By default (``tolerance="auto"``) the packing's own contact scale: the
    smallest relative gap tolerance, scanned 10 per decade from 10⁻⁷ to
    10⁻², at which the rattler-free network is isostatic
    (:func:`packing.contacts.isostatic_tolerance`), with the cumulative
    contact number Z(tol) over the scan. A packing isostatic at none of them
    is not jammed. A given number is used as it is (a generator that knows
    its contact scale, such as :func:`packing.jamming.jam`, gives its own).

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

from morphopack.packing.contacts import (MIN_CONTACTS, SCAN_TOLERANCES, TOLERANCE, ContactNetwork, IsostaticScan,
                                         contact_network, isostatic_tolerance)
from morphopack.packing.errors import InputError
from morphopack.packing.model import Packing

from .order import freud_module, freud_system, radial_distribution, steinhardt_q6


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
    """Outcome of :func:`certify`: the network, the decision, the tolerance scan and the order metrics.

    ``scan`` is None when the tolerance was given, ``order`` when not asked for.
    """

    network: ContactNetwork
    jammed: bool
    decided_by: str
    pressure: float | None
    order: dict | None
    scan: IsostaticScan | None = None

    def as_dict(self) -> dict:
        """JSON-ready summary for run records."""
        net = self.network
        out = {
            "jammed": self.jammed,
            "decided_by": self.decided_by,
            "tolerance": net.tolerance,
            "tolerance_rule": "given" if self.scan is None else (
                f"auto: the smallest of {len(self.scan.tolerances)} relative gap tolerances "
                f"{self.scan.tolerances[0]:.0e} … {self.scan.tolerances[-1]:.0e} at which the backbone is isostatic"
                + ("" if self.scan.tolerance is not None else " (none: the largest shown)")),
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
        if self.scan is not None:
            out["contact_curve"] = {"tolerance": self.scan.tolerances.tolist(), "z_all": self.scan.z.tolist()}
        if self.order is not None:
            out.update(self.order)
        return out


#: ``tolerance`` of :func:`certify` that finds the packing's own contact scale (module docstring).
AUTO = "auto"


def certify(packing: Packing, tolerance=AUTO, pressure=None, order=True) -> JammingCertificate:
    """Is ``packing`` jammed? Counting on the rattler-free network, and the pressure when given.

    Parameters
    ----------
    packing : Packing
        Hard spheres.
    tolerance : float or "auto"
        Relative gap tolerance of a contact (dimensionless, a fraction of
        r_i + r_j). ``"auto"`` (default): the smallest of
        :data:`packing.contacts.SCAN_TOLERANCES` (10⁻⁷ … 10⁻²) at which the
        backbone is isostatic (module docstring), not jammed when there is
        none. For a packing of :func:`packing.jamming.jam` its own
        ``contact_tolerance`` (run.json: ``jamming.contact_tolerance``, about
        10⁻³) gives the verdict of ``jam``'s ``jammed``.
    pressure : float, optional
        Pressure, or mean relative overlap, of the state the packing came
        from (e.g. ``JammingResult.pressure``); must be > 0 for jammed.
    order : bool
        Also compute :func:`order_metrics`.

    Returns
    -------
    JammingCertificate
    """
    scan = None
    if isinstance(tolerance, str):
        if tolerance != AUTO:
            raise InputError(f"certificate tolerance must be a number or {AUTO!r}, got {tolerance!r}")
        scan = isostatic_tolerance(packing, SCAN_TOLERANCES)
        net = scan.network
    else:
        net = contact_network(packing, tolerance)
    if not net.isostatic:
        where = "" if scan is None else f"not isostatic at any relative gap tolerance up to {net.tolerance:.0e}; there "
        jammed, how = False, f"not jammed: {where}{net.counting()}"
    elif pressure is not None and not float(pressure) > 0.0:
        jammed, how = False, f"not jammed: counting holds but the pressure is {float(pressure):g}"
    else:
        jammed = True
        how = (f"jammed: {net.counting()} (Z_nr = {net.z_backbone:.3f})"
               + ("" if scan is None else f", isostatic from a relative gap tolerance of {net.tolerance:.2g} on")
               + ("" if pressure is None else f", pressure {float(pressure):.2g} > 0"))
    return JammingCertificate(net, jammed, how, None if pressure is None else float(pressure),
                              order_metrics(packing) if order else None, scan)


__all__ = ["AUTO", "MIN_CONTACTS", "TOLERANCE", "ContactNetwork", "JammingCertificate", "certify", "contact_network",
           "order_metrics", "second_peak"]
