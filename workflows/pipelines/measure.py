"""Measurements of one structure (``morphopack measure PACKING -o DIR``).

A small plugin host. Each entry of :data:`MEASUREMENTS` is an object with

* ``name`` (str),
* ``requested(settings) -> bool`` — whether the :class:`MeasureSettings` ask for it,
* ``measure(structure, settings, out_dir) -> dict`` — writes its own files into
  ``out_dir`` (atomically) and returns the entries it adds to
  ``metrics.json``.

The input is read once (any packing format of :mod:`morphopack.analysis.formats`,
or the grain centres of a 3D image; :class:`~morphopack.workflows.pipelines.options.StructureInput`)
and given to every requested measurement;
``metrics.json`` gets ``input``, ``n``, ``box_density`` (Σ v_i / box volume),
``density`` (the same, or with ``--two-point`` the estimator's: the inner
region's under minus-sampling) and the merged entries.

Measurements here: ``two-point`` (B(h), C(h), C_c; ``twopoint.csv``,
``twopoint_B.png``) and ``order`` (global Steinhardt Q6, mean local q6,
coordination number, g(r) in ``rdf.csv``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from morphopack.analysis.atomic import atomic_path, atomic_write
from morphopack.analysis.jamming_certificate import AUTO as CERTIFICATE_TOLERANCE, certify
from morphopack.packing.errors import InputError

from morphopack.workflows.pipelines.measure_histograms import MEASUREMENT as HISTOGRAMS
from morphopack.workflows.pipelines.metrics import write_metrics
from morphopack.workflows.pipelines.options import StructureInput
from morphopack.workflows.plotting.contacts import plot_contact_curve
from morphopack.workflows.runtime.overlaps import warn_if_overlapping


@dataclass(frozen=True)
class MeasureSettings:
    """What ``morphopack measure`` measures (see its ``--help`` for every option and unit).

    Attributes
    ----------
    packing : Path
        The structure: a packing file, or a 3D image (its grain centres).
    output : Path
        Output folder (created if missing).
    structure : StructureInput
        How ``packing`` (and ``compare``) are read and, for images, segmented.
    two_point, directions, hmax, dh, region, compare
        Two-point functions: whether, along which directions (x, y, z, iso,
        vectors a:b:c), largest lag and lag step (length units; default 10 R
        and R/20), the region of complete centres for minus-sampling, and a
        second structure overlaid on the plot.
    order, neighbours, contact_tolerance, rdf_rmax, rdf_bins, certificate_tolerance
        Order metrics: whether, Steinhardt neighbours, relative contact
        tolerance, g(r) range (length units; default 5 R) and bins, and the
        relative gap tolerance of the contact network of the jamming
        certificate (:func:`morphopack.analysis.jamming_certificate.certify`;
        ``"auto"``: the smallest at which the network is isostatic).
    histograms, histogram_orientations
        Local-number histograms: window shapes and steps ``AxBxC@S,...``
        (length units), orientations among x, y, z.
    """

    packing: Path
    output: Path
    structure: StructureInput = field(default_factory=StructureInput)
    two_point: bool = False
    directions: str = "x,y,z,iso"
    hmax: float | None = None
    dh: float | None = None
    region: str | None = None
    compare: Path | None = None
    order: bool = False
    neighbours: int = 12
    contact_tolerance: float = 1e-6
    rdf_rmax: float | None = None
    rdf_bins: int = 250
    certificate_tolerance: float | str = CERTIFICATE_TOLERANCE
    histograms: str | None = None
    histogram_orientations: str = "x,y,z"


def _numbers(text, count, what):
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        values = []
    if len(values) != count:
        raise InputError(f"--region {what}: expected {count} comma-separated numbers, got {text!r}")
    return values


def parse_region(text):
    """``--region`` value → region argument of two_point_functions.

    ``box`` (the packing box, default), ``ball`` (fitted: centroid of the
    centres, radius max distance − R_mean), ``ball:X,Y,Z,RADIUS`` or
    ``box:X0,Y0,Z0,X1,Y1,Z1``; six bare numbers are a box, four a ball.
    """
    from morphopack.analysis.twopoint import BallRegion, BoxRegion

    if text is None or text in ("box", "ball"):
        return text
    kind, _, rest = text.partition(":")
    if not rest and text.count(",") in (3, 5):
        kind, rest = ("ball" if text.count(",") == 3 else "box"), text
    if kind == "ball":
        x, y, z, radius = _numbers(rest, 4, "ball")
        return BallRegion((x, y, z), radius)
    if kind == "box":
        values = _numbers(rest, 6, "box")
        return BoxRegion(tuple(values[:3]), tuple(values[3:]))
    raise InputError(f"--region: expected box, ball, [ball:]X,Y,Z,R or [box:]X0,Y0,Z0,X1,Y1,Z1; got {text!r}")


class TwoPoint:
    """B(h), C(h) along directions, C_c; optional overlay of another packing."""

    name = "two-point"

    def requested(self, settings):
        return bool(settings.two_point)

    def _compute(self, packing, settings):
        from morphopack.analysis.twopoint import convergence_criteria, two_point_functions

        tp = two_point_functions(packing, directions=settings.directions, h_max=settings.hmax, dh=settings.dh,
                                 region=parse_region(settings.region))
        cc = convergence_criteria(tp) if tp.h[-1] >= 10.0 * tp.radius * (1 - 1e-9) else None
        return tp, cc

    def measure(self, packing, settings, out_dir):
        tp, cc = self._compute(packing, settings)
        write_twopoint_csv(tp, out_dir / "twopoint.csv")
        curves = [(str(settings.packing), tp)]
        result = {
            "density": tp.density,
            "Cc": cc,
            "two_point": {
                "h_max": float(tp.h[-1]), "dh": float(tp.h[1] - tp.h[0]) if tp.h.size > 1 else None,
                "radius": tp.radius, "directions": tp.names(), "edge_correction": tp.edge_correction,
                "spheres_used": tp.n_used, "C0": {k: float(v[0]) for k, v in tp.C.items()},
                # B(0): volume fraction covered twice (overlapping spheres, e.g. measured data); 0 if hard
                "B0": float(next(iter(tp.B.values()))[0]),
            },
        }
        if cc is None:
            result["two_point"]["note"] = "h_max < 10 R: C_c not computed"
        if settings.compare is not None:
            other = settings.structure.load(settings.compare)
            tp_other, cc_other = self._compute(other, settings)
            curves.append((str(settings.compare), tp_other))
            result["compare"] = {"input": str(settings.compare), "n": other.n, "density": tp_other.density,
                                 "Cc": cc_other}
        plot_b(curves, out_dir / "twopoint_B.png")
        return result


class Order:
    """Global Steinhardt Q6, mean local q6, coordination number, g(r), and the jamming certificate.

    The certificate (:mod:`morphopack.analysis.jamming_certificate`) adds the
    contact network at ``certificate_tolerance``: rattlers, Z among
    non-rattlers, the contact-number distribution, isostatic counting and the
    jammed verdict, the distribution of local q6 with the crystalline
    fraction (ten Wolde, Ruiz-Montero & Frenkel 1996), and the split second
    peak of g(r).
    """

    name = "order"

    def requested(self, settings):
        return bool(settings.order)

    def measure(self, packing, settings, out_dir):
        from morphopack.analysis.order import coordination_number, local_q6_mean, radial_distribution, steinhardt_q6

        radius = float(packing.radii.mean())
        r_max = settings.rdf_rmax or 5.0 * radius
        periodic_edges = packing.box_size[packing.periodic]
        if periodic_edges.size:
            r_max = min(r_max, 0.5 * float(periodic_edges.min()) * (1 - 1e-9))
        r, g = radial_distribution(packing, r_max, settings.rdf_bins, region=parse_region(settings.region))
        with atomic_write(out_dir / "rdf.csv") as handle:
            handle.write("r,g\n")
            np.savetxt(handle, np.column_stack([r, g]), delimiter=",", fmt="%.10g")
        return {
            "Q6": steinhardt_q6(packing, settings.neighbours),
            "local_q6_mean": local_q6_mean(packing, settings.neighbours),
            "neighbours": settings.neighbours,
            "coordination": coordination_number(packing, settings.contact_tolerance),
            "contact_tolerance": {"value": settings.contact_tolerance, "kind": "relative to r_i + r_j"},
            "certificate": self.certificate(packing, settings, out_dir),
        }

    @staticmethod
    def certificate(packing, settings, out_dir) -> dict:
        """The certificate's summary; with an automatic tolerance also ``contacts.png``, its Z(tol) curve."""
        if packing.n <= 12:
            return {"note": "12 spheres or fewer: no certificate"}
        summary = certify(packing, tolerance=settings.certificate_tolerance).as_dict()
        if "contact_curve" in summary:
            plot_contact_curve(summary, out_dir / "contacts.png")
        return summary


#: The measurements, in the order they run.
MEASUREMENTS = [TwoPoint(), Order(), HISTOGRAMS]


def write_twopoint_csv(tp, path):
    """``h, B_<dir>…, C_<dir>…`` (one row per lag), written atomically."""
    names = tp.names()
    header = ",".join(["h"] + [f"B_{n}" for n in names] + [f"C_{n}" for n in names])
    table = np.column_stack([tp.h] + [tp.B[n] for n in names] + [tp.C[n] for n in names])
    with atomic_write(path) as handle:
        handle.write(header + "\n")
        np.savetxt(handle, table, delimiter=",", fmt="%.12g")


def _short(label):
    parts = Path(label).parts
    return "/".join(parts[-2:]) if parts else label


def plot_b(curves, path):
    """PNG of B(h) per direction (one panel each) for one or more (label, TwoPointFunctions)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = curves[0][1].names()
    fig, axes = plt.subplots(1, len(names), figsize=(4.2 * len(names), 3.6), squeeze=False, sharey=True)
    for ax, name in zip(axes[0], names):
        for index, (label, tp) in enumerate(curves):
            if name not in tp.B:
                continue
            colour = f"C{index}"
            ax.plot(tp.h / tp.radius, tp.B[name], color=colour, lw=1.2, label=f"{_short(label)} (p={tp.density:.3f})")
            ax.axhline(tp.density**2, color=colour, lw=0.8, ls="--")
        ax.set_title(f"B(h), direction {name}")
        ax.set_xlabel("h / R")
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("B(h)  (dashed: p²)")
    axes[0][0].legend(fontsize=7)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=130)
    plt.close(fig)


def measure(settings: MeasureSettings) -> dict:
    """Run every requested measurement; write ``metrics.json``; return the metrics."""
    wanted = [m for m in MEASUREMENTS if m.requested(settings)]
    if not wanted:
        flags = ", ".join(f"--{m.name}" for m in MEASUREMENTS)
        raise InputError(f"nothing to measure: give at least one of {flags}")
    structure = settings.structure.load(settings.packing)
    if not settings.structure.is_image(settings.packing):
        warn_if_overlapping(structure, str(settings.packing), "it is measured as given")
    out_dir = Path(settings.output)
    out_dir.mkdir(parents=True, exist_ok=True)
    metrics = {"input": str(settings.packing), "n": structure.n, "density": structure.volume_fraction,
               "box_density": structure.volume_fraction}
    for measurement in wanted:
        metrics.update(measurement.measure(structure, settings, out_dir))
    write_metrics(out_dir / "metrics.json", metrics)
    return metrics
