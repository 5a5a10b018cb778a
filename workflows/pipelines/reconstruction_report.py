"""Validation report of a reconstruction (method step 9; the paper's Figs. 7–9).

Compares the reference, the homogeneous start and the simulated structure:

* local-number histograms of every shape and orientation (one PNG per
  shape), the distance of each to the reference histogram, and the
  *orientation contrast* EMD(f_z, f_x), EMD(f_z, f_y), EMD(f_x, f_y) within
  each structure (centres per window): a structure of flat aggregates
  orthogonal to z has a large z–x and z–y contrast for long windows and a
  small x–y one, and the simulation must show the same;
* the anisotropy indicator A of :mod:`analysis.histogram_distances`;
* B(h) along x, y and z (:func:`analysis.twopoint.two_point_functions`,
  exact from the centres; minus-sampling for non-periodic references) and
  the RMS difference to the reference's, RMS = √(mean_h (B_sim − B_ref)²) on
  the common lags 0 … h_max (dimensionless), and the *excess integral*
  ∫_{3R}^{10R} (B(h) − p²) dh per axis (length units; p the structure's
  own volume fraction, the upper end h_max if it is shorter) of each
  structure, and the simulation's as a fraction of the reference's
  (recovered);
* the volume fraction and the global Steinhardt Q6 (12 neighbours, freud);
  in a box, the jamming certificate of each structure at its own contact
  scale (jammed, Z among non-rattlers, rattlers, crystalline fraction);
* the anisotropy of B itself: A_B = max over axis pairs (a, b) of
  √(mean_h (B_a − B_b)²), the same for the reference and the simulation when
  they are alike;
* sections through the middle of the box, normal to z and to x, side by side
  (reference | start | simulation), like Fig. 9, with the container drawn;
* the volume granulometry F(d) = Σ_{d_i ≤ d} V_i / Σ V_i of the spheres
  (equivalent diameters d = 2r) of the simulation against the reference's,
  with the largest gap ``max_d |F_sim − F_ref|`` (Kolmogorov–Smirnov
  statistic on volume);
* the distance along the run (deletions, then annealing trials).

A specimen reference (a field of view and a container,
:func:`workflows.reference.specimen_reference`) is measured the same way in
the simulation: histograms of the windows wholly inside its mask, B(h) by
minus-sampling in the mask (:class:`analysis.twopoint.MaskRegion`), volume
fractions relative to the container.

Files: ``report.md``, ``histograms_<shape>.png``, ``twopoint_B.png``,
``slices.png``, ``granulometry.png``, ``distance.png``, ``metrics.json`` (all
written atomically).
"""

from __future__ import annotations

import json
import math

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import PatchCollection  # noqa: E402
from matplotlib.patches import Circle, Rectangle  # noqa: E402

from morphopack.analysis.grain_shapes import volume_granulometry  # noqa: E402

from morphopack.analysis.atomic import atomic_path, atomic_write  # noqa: E402
from morphopack.analysis.histogram_distances import anisotropy, frequency_distance, spec_distance  # noqa: E402
from morphopack.analysis.histograms import local_number_histograms  # noqa: E402
from morphopack.analysis.jamming_certificate import certify  # noqa: E402

from morphopack.workflows.pipelines.two_point_control import report_lags  # noqa: E402
from morphopack.workflows.plotting.sections import slice_discs  # noqa: E402

NAMES = ("reference", "start", "simulation")
COLOURS = {"reference": "k", "start": "0.6", "simulation": "#c0392b"}
STYLES = {"reference": "-", "start": "--", "simulation": "-"}


def _clean(value):
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    return value


def _save(fig, path):
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=120, bbox_inches="tight")
    plt.close(fig)


# ---------------------------------------------------------------- measurements
def orientation_contrast(hists) -> dict:
    """EMD between the orientations of each shape: {shape: {"z-x": …, "z-y": …, "x-y": …}} (centres per window)."""
    out = {}
    for label in hists.shapes:
        f = {h.spec.orientation: h.frequencies for h in hists if h.spec.label == label}
        pairs = {}
        for a, b in (("z", "x"), ("z", "y"), ("x", "y")):
            if a in f and b in f:
                pairs[f"{a}-{b}"] = frequency_distance(f[a], f[b], "emd")
        out[label] = pairs
    return out


def histogram_metrics(reference, structures, metric) -> dict:
    """Per spec: mean, variance and distance to the reference; per shape: anisotropy and contrast."""
    targets = reference.targets
    result = {"metric": metric, "specs": [], "anisotropy": {}, "orientation_contrast": {}}
    for k, spec in enumerate(reference.specs):
        row = {"shape": spec.label, "step": spec.step, "orientation": spec.orientation}
        t = targets.get(spec.label, spec.orientation)
        row["reference"] = {"mean": t.mean, "variance": t.variance, "windows": t.windows}
        for name, hists in structures.items():
            h = hists.get(spec.label, spec.orientation)
            row[name] = {"mean": h.mean, "variance": h.variance, "windows": h.windows,
                         "distance": spec_distance(h, t, metric)}
        result["specs"].append(row)
    for name, hists in (("reference", targets), *structures.items()):
        result["anisotropy"][name] = {k: v["max"] for k, v in anisotropy(hists).items()}
        result["orientation_contrast"][name] = orientation_contrast(hists)
    return result


def twopoint_metrics(reference, structures, settings):
    """B(h) along x, y, z of every structure and the RMS difference to the reference's."""
    from morphopack.analysis.twopoint import two_point_functions

    radius = float(reference.radii.mean())
    h_max, dh = report_lags(reference, settings.hmax)
    curves = {}
    mask = reference.mask
    if reference.packing is not None:
        region = mask
        if region is None and not np.all(reference.packing.periodic):
            region = settings.twopoint_region
        curves["reference"] = two_point_functions(reference.packing, ("x", "y", "z"), h_max=h_max, dh=dh,
                                                  region=region)
    for name, packing in structures.items():
        curves[name] = two_point_functions(packing, ("x", "y", "z"), h_max=h_max, dh=dh, region=mask)
    rms = {}
    if "reference" in curves:
        ref = curves["reference"]
        for name in structures:
            rms[name] = {d: float(np.sqrt(np.mean((curves[name].B[d] - ref.B[d]) ** 2))) for d in "xyz"}
            rms[name]["mean"] = float(np.mean([rms[name][d] for d in "xyz"]))
    integrals = {name: excess_integrals(tp, radius) for name, tp in curves.items()}
    recovered = {name: {d: (v[d] / integrals["reference"][d] if integrals["reference"][d] else None) for d in v}
                 for name, v in integrals.items() if name != "reference" and "reference" in integrals}
    return curves, {"h_max": h_max, "dh": dh, "rms": rms, "anisotropy": {k: b_anisotropy(v) for k, v in curves.items()},
                    "excess_integral": {"range_R": [3.0, min(10.0, h_max / radius)], "integral": integrals,
                                        "recovered": recovered},
                    "edge_correction": {k: v.edge_correction for k, v in curves.items()}}


def excess_integrals(tp, radius, lower=3.0, upper=10.0) -> dict:
    """∫_{lower·R}^{upper·R} (B(h) − p²) dh per axis of ``tp`` (trapezoids, B interpolated at the ends; length units).

    The upper end is cut at the last lag; None when the lags do not reach past lower·R.
    """
    a, b = lower * radius, min(upper * radius, float(tp.h[-1]))
    if b <= a:
        return {d: None for d in tp.B}
    grid = np.concatenate([[a], tp.h[(tp.h > a) & (tp.h < b)], [b]])
    out = {}
    for d, values in tp.B.items():
        excess = np.interp(grid, tp.h, values) - tp.density**2
        out[d] = float(np.sum(0.5 * (excess[1:] + excess[:-1]) * np.diff(grid)))
    return out


def b_anisotropy(tp) -> dict:
    """{"x-y", "x-z", "y-z": √(mean_h (B_a − B_b)²), "max": their largest} of one structure (dimensionless)."""
    out = {f"{a}-{b}": float(np.sqrt(np.mean((tp.B[a] - tp.B[b]) ** 2))) for a, b in (("x", "y"), ("x", "z"), ("y", "z"))}
    out["max"] = max(out.values())
    return out


def granulometry_metrics(reference, structures) -> tuple:
    """Volume granulometries {name: (d, F)} and {"ks": ``max |F_sim − F_ref|``, quantiles d10/d50/d90 by volume}."""
    curves = {}
    packings = dict(structures)
    if reference.packing is not None:
        packings = {"reference": reference.packing, **packings}
    for name, p in packings.items():
        curves[name] = volume_granulometry(4.0 / 3.0 * math.pi * p.radii**3)
    out = {"quantiles": {}, "ks": {}}
    for name, (d, F) in curves.items():
        out["quantiles"][name] = {f"d{q}": float(np.interp(q / 100.0, F, d)) for q in (10, 50, 90)}
    if "reference" in curves:
        d_ref, F_ref = curves["reference"]
        for name in structures:
            d, F = curves[name]
            grid = np.union1d(d, d_ref)
            step = lambda x, y: np.concatenate([[0.0], y])[np.searchsorted(x, grid, side="right")]  # noqa: E731
            out["ks"][name] = float(np.max(np.abs(step(d, F) - step(d_ref, F_ref))))
    return curves, out


#: The parts of a jamming certificate the report shows.
CERTIFICATE_KEYS = ("jammed", "tolerance", "z_backbone", "rattler_fraction", "crystalline_fraction")


def order_metrics(reference, structures):
    """Global Q6 (12 neighbours), the jamming certificate and volume fractions (relative to the container).

    The certificate (:func:`morphopack.analysis.jamming_certificate.certify`
    at its automatic tolerance: each structure at its own contact scale) is
    given in a box only: its contact network counts flat faces, not a
    cylinder's wall.
    """
    from morphopack.analysis.order import steinhardt_q6

    out = {"Q6": {}, "certificate": {}, "density": {"reference": reference.density}}
    packings = dict(structures)
    if reference.packing is not None:
        packings = {"reference": reference.packing, **packings}
    for name, p in packings.items():
        try:
            certificate = certify(p).as_dict() if reference.container.is_box and p.n > 12 else None
            out["Q6"][name] = steinhardt_q6(p) if certificate is None else certificate["q6"]
            out["certificate"][name] = None if certificate is None else {k: certificate[k] for k in CERTIFICATE_KEYS}
        except Exception as error:  # freud may refuse tiny systems; report, do not fail the run
            out["Q6"].setdefault(name, None)
            out["certificate"][name] = None
            out.setdefault("notes", []).append(f"order of {name}: {error}")
    volume = reference.container.volume(reference.lo, reference.hi)
    for name, p in structures.items():
        out["density"][name] = float(np.sum(4.0 / 3.0 * math.pi * p.radii**3) / volume)
    return out


# ---------------------------------------------------------------- pictures
def histogram_pictures(out, reference, structures):
    """One PNG per shape: frequencies against count, one panel per orientation."""
    files = []
    for label in reference.targets.shapes:
        specs = [s for s in reference.specs if s.label == label]
        fig, axes = plt.subplots(1, len(specs), figsize=(4.2 * len(specs), 3.4), sharey=True, squeeze=False)
        for ax, spec in zip(axes[0], specs):
            series = {"reference": reference.targets.get(spec.label, spec.orientation)}
            series.update({n: h.get(spec.label, spec.orientation) for n, h in structures.items()})
            for name, h in series.items():
                f = h.frequencies
                ax.step(np.arange(f.size), f, where="mid", color=COLOURS[name], linestyle=STYLES[name], label=name)
            ax.set_title(f"{label} along {spec.orientation}")
            ax.set_xlabel("centres per window")
        axes[0][0].set_ylabel("frequency")
        axes[0][0].legend(fontsize=8)
        name = f"histograms_{label}.png"
        _save(fig, out / name)
        files.append(name)
    return files


def twopoint_picture(out, curves, density):
    fig, axes = plt.subplots(1, 3, figsize=(12.6, 3.4), sharey=True)
    for ax, d in zip(axes, "xyz"):
        for name, tp in curves.items():
            ax.plot(tp.h, tp.B[d], color=COLOURS[name], linestyle=STYLES[name], label=name)
        ax.axhline(density**2, color="0.8", linewidth=0.8)
        ax.set_title(f"B(h) along {d}")
        ax.set_xlabel("h (length units)")
    axes[0].set_ylabel("B(h)")
    axes[0].legend(fontsize=8)
    _save(fig, out / "twopoint_B.png")
    return "twopoint_B.png"


def _section(ax, packing, axis, position, lo, hi, title, container=None):
    centres, radii = slice_discs(packing, axis, position)
    others = [a for a in range(3) if a != axis]
    keep = np.all((centres >= lo[others] - radii[:, None]) & (centres <= hi[others] + radii[:, None]), axis=1)
    ax.add_collection(PatchCollection([Circle(c, r) for c, r in zip(centres[keep], radii[keep])],
                                      facecolor="#4a7ab7", edgecolor="#1d3557", linewidth=0.2))
    ax.add_patch(Rectangle(lo[others], *(hi[others] - lo[others]), fill=False, edgecolor="k", linewidth=0.8))
    if container is not None and not container.is_box:
        if axis == 2:
            ax.add_patch(Circle((container.cx, container.cy), container.radius, fill=False, edgecolor="#c0392b",
                                linewidth=0.8))
        else:
            centre = (container.cy, container.cx)[axis]
            half = math.sqrt(max(container.radius**2 - (position - (container.cx, container.cy)[axis]) ** 2, 0.0))
            ax.add_patch(Rectangle((centre - half, lo[2]), 2 * half, hi[2] - lo[2], fill=False,
                                   edgecolor="#c0392b", linewidth=0.8))
    ax.set_xlim(lo[others[0]], hi[others[0]])
    ax.set_ylim(lo[others[1]], hi[others[1]])
    ax.set_aspect("equal")
    ax.set_title(title, fontsize=9)
    ax.set_xlabel("xyz"[others[0]])
    ax.set_ylabel("xyz"[others[1]])


def slices_picture(out, reference, structures):
    """Sections normal to z and to x through the middle of the reference domain, side by side."""
    packings = {}
    if reference.packing is not None:
        packings["reference"] = reference.packing
    packings.update(structures)
    lo, hi = reference.lo, reference.hi
    middle = 0.5 * (lo + hi)
    fig, axes = plt.subplots(2, len(packings), figsize=(4.0 * len(packings), 8.0), squeeze=False)
    for row, axis in enumerate((2, 0)):
        for col, (name, p) in enumerate(packings.items()):
            _section(axes[row][col], p, axis, middle[axis], lo, hi, f"{name}: {'xyz'[axis]} = {middle[axis]:.3g}",
                     reference.container)
    _save(fig, out / "slices.png")
    return "slices.png"


def granulometry_picture(out, curves):
    """Volume granulometry F(d) of every structure (step curves)."""
    fig, ax = plt.subplots(figsize=(6.0, 3.6))
    for name, (d, F) in curves.items():
        ax.step(d, F, where="post", color=COLOURS[name], linestyle=STYLES[name], label=name)
    ax.set_xlabel("equivalent diameter d (length units)")
    ax.set_ylabel("volume fraction of spheres with d_i ≤ d")
    ax.legend(fontsize=8)
    _save(fig, out / "granulometry.png")
    return "granulometry.png"


def distance_picture(out, record):
    fig, ax = plt.subplots(figsize=(6.0, 3.6))
    offset = 0
    if "deletion" in record:
        d = [record["start"]["distance"]] + record["deletion"]["distance_history"]
        ax.plot(np.arange(len(d)), d, color="#8e44ad", label="deletions")
        offset = len(d) - 1
    h = record["annealing"]["history"]
    ax.plot(offset + np.asarray(h["step"]), h["distance"], color=COLOURS["simulation"], label="annealing trials")
    ax.set_xlabel("deletions, then annealing trials")
    ax.set_ylabel(f"histogram distance ({record['settings']['metric']})")
    if min(h["distance"]) > 0:
        ax.set_yscale("log")
    ax.legend(fontsize=8)
    _save(fig, out / "distance.png")
    return "distance.png"


# ---------------------------------------------------------------- the report
def write_report(out, reference, start, final, record, settings) -> dict:
    """Write the report files into ``out``; return a short summary (also in ``metrics.json``)."""
    structures_p = {"start": start, "simulation": final}
    hists = {name: local_number_histograms(p, reference.specs, mask=reference.mask) for name, p in structures_p.items()}
    metrics = {"histograms": histogram_metrics(reference, hists, settings.metric)}
    curves, metrics["two_point"] = twopoint_metrics(reference, structures_p, settings)
    metrics.update(order_metrics(reference, structures_p))
    granulometry, metrics["granulometry"] = granulometry_metrics(reference, structures_p)
    metrics["container"] = reference.container.as_dict()
    metrics["distance"] = {"start": record["start"]["distance"], "final": record["final"]["distance"]}
    if "deletion" in record:
        metrics["distance"]["after_deletion"] = record["deletion"]["distance"]
    files = histogram_pictures(out, reference, hists)
    files.append(twopoint_picture(out, curves, reference.density))
    files.append(slices_picture(out, reference, structures_p))
    files.append(granulometry_picture(out, granulometry))
    files.append(distance_picture(out, record))
    metrics["files"] = files
    metrics = _clean(metrics)
    with atomic_write(out / "metrics.json") as handle:
        json.dump(metrics, handle, indent=1)
        handle.write("\n")
    with atomic_write(out / "report.md") as handle:
        handle.write(markdown(metrics, record, reference))
    return {"distance": metrics["distance"], "Q6": metrics["Q6"], "two_point_rms": metrics["two_point"]["rms"],
            "two_point_anisotropy": {k: v["max"] for k, v in metrics["two_point"]["anisotropy"].items()},
            "granulometry_ks": metrics["granulometry"]["ks"], "density": metrics["density"],
            "files": ["report.md", "metrics.json"] + files}


def _f(value, digits=4):
    return "–" if value is None else f"{value:.{digits}g}"


def _certificate_rows(certificates) -> list:
    """Table rows of the jamming certificates (none in a cylinder: :func:`order_metrics`)."""
    if not any(certificates.values()):
        return []

    def cell(name, show):
        c = certificates.get(name)
        return "–" if c is None else show(c)

    rows = [("jammed (at its contact tolerance)",
             lambda c: f"yes ({c['tolerance']:.2g})" if c["jammed"] else "no"),
            ("Z among non-rattlers / rattlers",
             lambda c: "–" if c["z_backbone"] is None else f"{c['z_backbone']:.3g} / {100 * c['rattler_fraction']:.2g} %"),
            ("crystalline fraction", lambda c: _f(c["crystalline_fraction"], 3))]
    return [f"| {label} | " + " | ".join(cell(name, show) for name in NAMES) + " |" for label, show in rows]


def diagnosis(metrics, record) -> list:
    """Plain-language notes on where the method stopped (jammed start, kept crystal order, little progress)."""
    notes = []
    a = record["annealing"]
    if a["acceptance"] < 0.01:
        notes.append(f"the annealing accepted {100 * a['acceptance']:.2g} % of its trials: the start is jammed "
                     f"(p = {record['final']['density']:.3f}); translations cannot change the window counts, only "
                     "deletions (gap generation) can")
    q6 = metrics["Q6"]
    if q6.get("simulation") is not None and q6.get("reference") is not None \
            and q6["simulation"] > 0.2 and q6["reference"] < 0.1:
        notes.append(f"Q6 = {q6['simulation']:.3f} against {q6['reference']:.3f} for the reference: the lattice "
                     "order of the implantation survives (random structures are not reachable from FCC above "
                     "p ~ 0.55)")
    d = metrics["distance"]
    if d["start"] and d["final"] > 0.5 * d["start"]:
        notes.append(f"the histogram distance fell only from {d['start']:.4g} to {d['final']:.4g}")
    return notes


def markdown(metrics, record, reference) -> str:
    """The text of report.md."""
    s = record["settings"]
    a = record["annealing"]
    h = metrics["histograms"]
    lines = [f"# Reconstruction of `{reference.source}`", ""]
    method = "gap generation (dense start, controlled deletion) + annealing" if "deletion" in record else "annealing"
    lines += [f"Method: {method}; histogram distance `{h['metric']}` summed over {len(reference.specs)} window "
              f"specs; seed {s['seed']}.", ""]
    if not reference.container.is_box:
        c = reference.container
        lines += [f"Container: cylinder, axis ({c.cx:.4g}, {c.cy:.4g}) along z, radius {c.radius:.4g}, "
                  f"z {reference.lo[2]:.4g} … {reference.hi[2]:.4g}; every sphere wholly inside (checked "
                  f"independently); implantation: {record['start'].get('implantation')}. Windows wholly inside "
                  f"the mask ({reference.describe()['mask_voxels']} voxels); volume fractions relative to the "
                  "container (the reference's to its mask).", ""]
    lines += ["| | reference | start | simulation |", "|---|---|---|---|",
              f"| spheres | {reference.n} | {record['start']['n']} | {record['final']['n']} |",
              f"| volume fraction | {_f(metrics['density']['reference'])} | {_f(metrics['density']['start'])} | "
              f"{_f(metrics['density']['simulation'])} |",
              f"| Q6 (12 neighbours) | {_f(metrics['Q6'].get('reference'))} | {_f(metrics['Q6'].get('start'))} | "
              f"{_f(metrics['Q6'].get('simulation'))} |",
              *_certificate_rows(metrics["certificate"]),
              f"| histogram distance | 0 | {_f(metrics['distance']['start'])} | {_f(metrics['distance']['final'])} |",
              ""]
    if "deletion" in record:
        d = record["deletion"]
        lines += [f"Gap generation: {d['initial_count']} spheres at D_sim = {d['D_sim']:g} → {d['final_count']} "
                  f"({d['deletions']} deletions, {d['forced_deletions']} forced, {d['trials']} candidates); distance "
                  f"{_f(d['initial_distance'])} → {_f(d['distance'])} in {d['wall_time_s']:.3g} s.", ""]
    lines += [f"Annealing: N = {a['steps']} trials, d(i) = {a['d0']:.4g}·exp(−{a['alpha']:.4g}·i/N) "
              f"(final range {a['d_final']:.3g}), rule: distance {'decreases' if a['strict'] else 'does not increase'};"
              f" acceptance {a['acceptance']:.3f} (rejected: {a['rejected_overlap']} overlap, "
              f"{a['rejected_histogram']} histogram); {a['trial_moves_per_s']:.3g} trials/s; distance "
              f"{_f(a['initial_distance'])} → {_f(a['distance'])} (recount {_f(record['final']['distance'])}, drift "
              f"{record['final']['distance_drift']:.2g}). Overlap check: "
              f"{'none' if record['final']['overlap_check']['ok'] else 'OVERLAPS'} "
              f"(min gap {record['final']['overlap_check']['min_gap']}).", ""]
    if "two_point_distance" in record["final"]:
        lines += [f"Control: histogram distance + W·two-point distance, W = {a['two_point_weight']:g} "
                  f"({a['two_point_lags']} lags per axis, step {a['two_point_dh']:.3g}); two-point distance "
                  f"{_f(a['initial_two_point_distance'])} → {_f(a['two_point_distance'])} (recount "
                  f"{_f(record['final']['two_point_distance'])}).", ""]
    lines += ["## Histograms", "", "| shape | orientation | mean ref | mean start | mean sim | var ref | var sim | "
              "d(start) | d(sim) |", "|---|---|---|---|---|---|---|---|---|"]
    for row in h["specs"]:
        lines.append(f"| {row['shape']}@{row['step']:g} | {row['orientation']} | {_f(row['reference']['mean'])} | "
                     f"{_f(row['start']['mean'])} | {_f(row['simulation']['mean'])} | "
                     f"{_f(row['reference']['variance'])} | {_f(row['simulation']['variance'])} | "
                     f"{_f(row['start']['distance'])} | {_f(row['simulation']['distance'])} |")
    lines += ["", "Orientation contrast (EMD between the histograms of two orientations of the same shape, "
              "centres per window) and anisotropy A:", "",
              "| shape | pair | reference | start | simulation |", "|---|---|---|---|---|"]
    oc = h["orientation_contrast"]
    for label in reference.targets.shapes:
        for pair in oc["reference"].get(label, {}):
            lines.append(f"| {label} | {pair} | {_f(oc['reference'][label][pair])} | "
                         f"{_f(oc['start'][label].get(pair))} | {_f(oc['simulation'][label].get(pair))} |")
        lines.append(f"| {label} | A | {_f(h['anisotropy']['reference'].get(label))} | "
                     f"{_f(h['anisotropy']['start'].get(label))} | {_f(h['anisotropy']['simulation'].get(label))} |")
    lines += [""] + [f"![{f}]({f})" for f in metrics["files"] if f.startswith("histograms_")] + [""]
    tp = metrics["two_point"]
    lines += ["## Two-point function B(h)", "",
              f"Exact from the centres, lags 0 … {tp['h_max']:.3g} step {tp['dh']:.3g}.", ""]
    if tp["rms"]:
        lines += ["| RMS(B − B_ref) | x | y | z | mean |", "|---|---|---|---|---|"]
        for name, r in tp["rms"].items():
            lines.append(f"| {name} | {_f(r['x'], 3)} | {_f(r['y'], 3)} | {_f(r['z'], 3)} | {_f(r['mean'], 3)} |")
    else:
        lines.append("(no reference spheres: histogram specification only)")
    an = tp["anisotropy"]
    lines += ["", "Anisotropy of B, √(mean_h (B_a − B_b)²):", "", "| structure | x-y | x-z | y-z | max |",
              "|---|---|---|---|---|"]
    for name, r in an.items():
        lines.append(f"| {name} | {_f(r['x-y'], 3)} | {_f(r['x-z'], 3)} | {_f(r['y-z'], 3)} | {_f(r['max'], 3)} |")
    ex = tp["excess_integral"]
    lines += ["", f"Excess integral ∫ (B − p²) dh over {ex['range_R'][0]:g}R … {ex['range_R'][1]:.3g}R per axis "
              "(length units; recovered: fraction of the reference's):", "", "| structure | x | y | z |",
              "|---|---|---|---|"]
    rows = [(name, v) for name, v in ex["integral"].items()] + [(f"{n}, recovered", v) for n, v in ex["recovered"].items()]
    for name, v in rows:
        lines.append(f"| {name} | {_f(v['x'], 3)} | {_f(v['y'], 3)} | {_f(v['z'], 3)} |")
    lines += ["", "![B(h)](twopoint_B.png)", ""]
    g = metrics["granulometry"]
    lines += ["", "## Granulometry", "", "Volume quantiles of the equivalent diameter (length units) and the largest "
              "gap between the volume granulometries (KS on volume):", "",
              "| structure | d10 | d50 | d90 | KS to reference |", "|---|---|---|---|---|"]
    for name, q in g["quantiles"].items():
        lines.append(f"| {name} | {_f(q['d10'])} | {_f(q['d50'])} | {_f(q['d90'])} | {_f(g['ks'].get(name), 3)} |")
    lines += ["", "![granulometry](granulometry.png)", ""]
    lines += ["## Sections", "", "![sections](slices.png)", "",
              "## Distance along the run", "", "![distance](distance.png)", ""]
    for note in diagnosis(metrics, record) + metrics.get("notes", []):
        lines.append(f"Note: {note}")
    return "\n".join(lines) + "\n"
