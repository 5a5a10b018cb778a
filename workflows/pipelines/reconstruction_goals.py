r"""The figures a reconstruction is judged by, against its goals (``run.json`` ``goals``, a section of ``report.md``).

* **Histogram distance** d (the run's metric, summed over the window specs)
  against the **noise floor** d₀: the distance from the reference to an
  independent start of the same kind (same count, radii, box and start rule,
  seed + 1; :func:`noise_floor`), what a structure of the right kind scores
  without histogram control. Goal: d ≤ d₀.
* **g(r)**: RMS = √(mean_r (g_sim(r) − g_ref(r))²) over the bins of
  [0, r_max], r_max = :data:`G_RANGE`·R̄ (at most 0.45 of the shortest
  periodic edge), :data:`G_BINS` bins (``analysis.order.radial_distribution``;
  minus-sampling in the reference's region for non-periodic data). Reported,
  and beyond the contact peak (r ≥ :data:`CONTACT_END`·2R̄), where
  measurement noise does not enter: measured centres smear the contact
  peak (Finney's: g ≈ 24 at contact in bins of R/50) that a hard-sphere
  packing near jamming has as a near-delta (g ≈ 40 there).
* **B(h)**: the RMS difference along x, y, z of the report
  (``workflows.pipelines.reconstruction_report``), averaged. Reported.
* **Q6** (global, 12 neighbours): goal Q6 ≤ :data:`Q6_GOAL` (a random
  structure; FCC 0.5745).
* **Density**: goal ``|p_sim − p_ref|`` ≤ :data:`DENSITY_GOAL`.

Q6 and g(r) of a random packing: Steinhardt, Nelson & Ronchetti 1983, Phys.
Rev. B 28, 784, DOI 10.1103/PhysRevB.28.784.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from morphopack.analysis.atomic import atomic_write
from morphopack.analysis.histogram_distances import histogram_distance
from morphopack.analysis.histograms import local_number_histograms
from morphopack.analysis.order import radial_distribution, steinhardt_q6
from morphopack.workflows.pipelines.dense_reference import BALL

#: Goal on the global Q6 of the simulated structure.
Q6_GOAL = 0.05
#: Goal on the density difference to the reference.
DENSITY_GOAL = 0.005
#: g(r) range (mean radii) and bins.
G_RANGE = 5.0
G_BINS = 250
#: Start of the g(r) range "beyond the contact peak", in mean diameters.
CONTACT_END = 1.05


def report_settings(settings):
    """The settings the report measures with: B(h) of a reference measured in a ball is minus-sampled in that ball."""
    if settings.region == BALL:
        return dataclasses.replace(settings, twopoint_region=BALL)
    return settings


def noise_floor(reference, independent, metric) -> float:
    """Distance from the reference's histograms to those of ``independent`` (a packing), in ``metric``."""
    hists = local_number_histograms(independent, reference.specs, mask=getattr(reference, "mask", None))
    return float(histogram_distance(hists, reference.targets, metric=metric))


def g_rms(reference_packing, simulated, region) -> dict:
    """RMS difference of g(r) on common bins (module docstring); ``region`` of the non-periodic reference."""
    r_max = G_RANGE * float(reference_packing.radii.mean())
    for packing in (reference_packing, simulated):
        if np.any(packing.periodic):
            r_max = min(r_max, 0.45 * float(packing.box_size[packing.periodic].min()))
    r, g_ref = radial_distribution(reference_packing, r_max, G_BINS,
                                   region=None if np.all(reference_packing.periodic) else region)
    _, g_sim = radial_distribution(simulated, r_max, G_BINS)
    beyond = r >= CONTACT_END * 2.0 * float(reference_packing.radii.mean())
    return {"r_max": r_max, "bins": G_BINS, "rms": float(np.sqrt(np.mean((g_sim - g_ref) ** 2))),
            "rms_beyond_contact": float(np.sqrt(np.mean((g_sim[beyond] - g_ref[beyond]) ** 2))) if beyond.any()
            else None,
            "peak_reference": float(g_ref.max()), "peak_simulation": float(g_sim.max())}


def goals(reference, final, record, settings) -> dict:
    """The goal figures of a finished run (module docstring), JSON-ready."""
    out = {"distance": record["final"]["distance"], "noise_floor": record.get("noise_floor", {}).get("distance"),
           "density_reference": reference.density, "density_simulation": record["final"]["density"]}
    out["density_difference"] = abs(out["density_simulation"] - out["density_reference"])
    out["q6"] = steinhardt_q6(final)
    rms = record.get("report", {}).get("two_point_rms", {}).get("simulation")
    out["B_rms"] = None if rms is None else rms["mean"]
    out["g"] = None if reference.packing is None else g_rms(reference.packing, final, settings.twopoint_region)
    out["reached"] = {"distance_at_or_below_noise_floor": None if out["noise_floor"] is None
                      else bool(out["distance"] <= out["noise_floor"]),
                      "q6": bool(out["q6"] <= Q6_GOAL), "density": bool(out["density_difference"] <= DENSITY_GOAL)}
    return out


def markdown(figures) -> str:
    """The ``## Goals`` section of report.md."""
    def f(value, digits=4):
        return "–" if value is None or (isinstance(value, float) and not math.isfinite(value)) else f"{value:.{digits}g}"

    def mark(key):
        value = figures["reached"][key]
        return "–" if value is None else ("reached" if value else "not reached")

    g = figures["g"]
    floor = figures["noise_floor"]
    ratio = None if not floor else figures["distance"] / floor
    lines = ["## Goals", "", "| figure | value | goal | |", "|---|---|---|---|",
             f"| histogram distance | {f(figures['distance'])} | ≤ noise floor {f(floor)} (ratio {f(ratio, 3)}) | "
             f"{mark('distance_at_or_below_noise_floor')} |",
             f"| Q6 | {f(figures['q6'], 3)} | ≤ {Q6_GOAL:g} | {mark('q6')} |",
             f"| density | {f(figures['density_simulation'])} (reference {f(figures['density_reference'])}, "
             f"difference {f(figures['density_difference'], 2)}) | within {DENSITY_GOAL:g} | {mark('density')} |",
             f"| RMS(g − g_ref) | {'–' if g is None else f(g['rms'], 3)} | reported (0 … "
             f"{'–' if g is None else f(g['r_max'], 3)}) | |",
             f"| RMS(g − g_ref) beyond contact | {'–' if g is None else f(g['rms_beyond_contact'], 3)} | reported "
             f"(r ≥ {2 * CONTACT_END:g} R̄) | |",
             f"| RMS(B − B_ref) | {f(figures['B_rms'], 3)} | reported (mean over x, y, z) | |", ""]
    if floor is None:
        lines += ["Noise floor not measured (run with --noise-floor).", ""]
    return "\n".join(lines)


def write_goals(out, reference, final, record, settings) -> dict:
    """Compute the goal figures and append their section to ``out/report.md`` (rewritten atomically)."""
    figures = goals(reference, final, record, settings)
    path = out / "report.md"
    text = path.read_text(encoding="utf-8") if path.exists() else ""
    with atomic_write(path) as handle:
        handle.write(text + "\n" + markdown(figures) + "\n")
    return figures
