"""Study: gap generation and two-point control against annealing alone on a real concrete specimen.

Reference: the neutron tomogram of the concrete core shipped by ``spam``
(``workflows.runtime.datasets.fetch_concrete``; lengths in voxels), segmented
as the ``concrete`` scene does (field of view fitted, ``--mask auto``,
grey-level trends removed, dark phase by multi-level Otsu, watershed, grains
of 8 voxels or more): its grains, their
histograms of local numbers in windows wholly inside the mask, and B(h) by
minus-sampling in the mask. Each reconstruction puts the same number of
spheres, radii drawn from the grains' granulometry, wholly inside the fitted
cylinder (``workflows.pipelines.reconstruct``), then:

* **annealing alone**: random implantation at the reference fraction,
  random translations, annealing under histogram control;
* **gap generation** (``--gap-from D``): the same start at the denser D, the
  controlled deletion down to the reference count, then the same annealing;
* **two-point control** (``--control histograms,two-point``, weight W):
  annealing alone, judged by the histogram distance plus W times the
  distance between the reference and simulated B(h) along x, y, z
  (:mod:`packing.twopoint_control`).

B(h) is measured on the lags of the scene and of the control (h_max = 12
voxels, all that the radius-43 cylinder allows after the erosion by
h_max + 2·r_max; dh = R/10) by minus-sampling in the mask: only the sphere
centres in the eroded mask (about a tenth of the spheres) enter the sum
over i, so every figure of B carries the sampling noise of so few centres.

Figures per run (and the mean and spread over seeds):

* the final histogram distance (EMD summed over the 6 window specs,
  recounted) against its *noise floor*, the distance between the histograms
  of two annealing-alone results of different seeds (same law, different
  realisations: a distance below it is as good as one realisation can be);
* the RMS difference of B(h) to the reference's along x, y, z (and over
  h ≥ 2R only), and d_2pt;
* the anisotropy of B, A_B = max over axis pairs of √(mean_h (B_a − B_b)²),
  and per pair; its *recovered fraction* A_sim / A_ref (per pair too), and
  the *projection* Σ_pairs,h D_sim·D_ref / Σ D_ref² with D = B_a − B_b, the
  amount of the reference's own anisotropy pattern in the simulation (1:
  all of it; an isotropic structure scores about 0, while its A_sim / A_ref
  is raised by sampling noise);
* the excess integral I_a = ∫_0^{h_max} (B_a(h) − p_ref²) dh per axis,
  p_ref the reference's volume fraction in the eroded mask (one p for every
  structure, so that I_sim − I_ref = ∫ (B_sim − B_ref) dh; each structure's
  own p there fluctuates by a few per cent, and 2·p·δp·h_max would swamp
  the integrals). Its isotropic part (the exclusion hole below 2R, which
  every structure has) is the same for all; the anisotropy is
  δI_a = I_a − mean over axes, p-free; recovered per axis δI_a,sim / δI_a,ref
  and as the projection Σ_a δI_a,sim·δI_a,ref / Σ δI_a,ref²;
* the heterogeneity H of the start and of the result (count variance over
  that of independent uniform centres, mean over the window specs), the
  volume fraction in the cylinder, acceptance, trial moves/s and the time
  of the annealing (in the kernel, compilation excluded), CPU time.

The runs under histogram control alone (annealing and gap generation, every
seed) also give the *chance level*: the anisotropy that a structure without
B(h) control shows in this small region by sampling alone.

    .venv/bin/python benchmarks/concrete_reconstruction.py           # 3 seeds, a few minutes
    .venv/bin/python benchmarks/concrete_reconstruction.py --quick   # 1 seed, fewer trials, W = 1 only
"""

from __future__ import annotations

import argparse
import itertools
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "benchmarks"))

from _report import RESULTS, Machine, fmt, markdown_table, write_text  # noqa: E402

from morphopack.analysis.formats import read_packing  # noqa: E402
from morphopack.analysis.histogram_distances import histogram_distance  # noqa: E402
from morphopack.analysis.histograms import local_number_histograms  # noqa: E402
from morphopack.analysis.twopoint import two_point_functions  # noqa: E402
from morphopack.packing.errors import InputError  # noqa: E402
from morphopack.workflows.pipelines.options import SegmentationOptions, StructureInput  # noqa: E402
from morphopack.workflows.pipelines.reconstruct import ReconstructSettings, reconstruct  # noqa: E402
from morphopack.workflows.pipelines.reconstruction_report import b_anisotropy, excess_integrals  # noqa: E402
from morphopack.workflows.pipelines.reference import load_reference  # noqa: E402
from morphopack.workflows.pipelines.two_point_control import (measured_distance, reference_curves,  # noqa: E402
                                                              report_lags, two_point_target)
from morphopack.workflows.runtime.datasets import fetch_concrete  # noqa: E402

WINDOWS = "12x12x24@6,12x12x48@6"  # voxels, as the concrete scene
H_MAX = 12.0  # voxels, as the concrete scene
SEGMENTATION = SegmentationOptions(mask="auto", phase="dark", detrend=True, separate="watershed", min_volume=8)
PAIRS = ("x-y", "x-z", "y-z")
GOAL = 0.9  # fraction of the reference's anisotropy to recover


def settings_for(reference, method, seed=1, steps=None, sweeps=200):
    """The ReconstructSettings of a method: "annealing", a gap-from fraction, or "W<weight>" (two-point control)."""
    settings = ReconstructSettings(reference=reference.source, windows=WINDOWS, steps=steps, mc_sweeps=sweeps,
                                   seed=seed, report=False, hmax=H_MAX,
                                   structure=StructureInput(segmentation=SEGMENTATION))
    if method.startswith("W"):
        return replace(settings, control="histograms,two-point", two_point_weight=float(method[1:]))
    if method != "annealing":
        return replace(settings, gap_from=float(method))
    return settings


def method_name(method):
    if method == "annealing":
        return "annealing alone"
    if method.startswith("W"):
        return f"two-point control, W = {method[1:]}"
    return f"gap generation from {method}"


def run_one(reference, method, seed, steps, sweeps, folder):
    """(final packing, start packing, record) of one reconstruction."""
    out = Path(folder) / f"{method}-{seed}"
    began = time.process_time()
    record = reconstruct(settings_for(reference, method, seed, steps, sweeps), out, progress=False,
                         reference=reference, checkpoint_every=None)
    record["cpu_s"] = time.process_time() - began
    return read_packing(out / "packing.txt"), read_packing(out / "start.txt"), record


def curves(packing, reference):
    """B(h) along x, y, z of ``packing`` on the control's lags, minus-sampling in the reference's mask."""
    h_max, dh = report_lags(reference, H_MAX)
    return two_point_functions(packing, ("x", "y", "z"), h_max=h_max, dh=dh, region=reference.mask)


def b_figures(tp, ref, p_ref):
    """RMS to the reference per axis, A_B per pair, excess integrals against p_ref and their anisotropy."""
    own = excess_integrals(tp, tp.radius, 0.0, np.inf)  # ∫_0^{h_max} (B − p_own²) dh
    integral = {a: own[a] + (tp.density**2 - p_ref**2) * float(tp.h[-1]) for a in "xyz"}
    mean = np.mean([integral[a] for a in "xyz"])
    far = tp.h >= 2.0 * ref.radius
    return {"rms": {a: float(np.sqrt(np.mean((tp.B[a] - ref.B[a]) ** 2))) for a in "xyz"},
            "rms_far": float(np.mean([np.sqrt(np.mean((tp.B[a][far] - ref.B[a][far]) ** 2)) for a in "xyz"])),
            "A": b_anisotropy(tp), "D": {f"{a}-{b}": tp.B[a] - tp.B[b] for a, b in (p.split("-") for p in PAIRS)},
            "I": integral, "dI": {a: integral[a] - mean for a in "xyz"}, "p": tp.density, "n_used": tp.n_used}


def recovered(fig, ref_fig):
    """Recovered fractions of the reference's anisotropy (see the module docstring)."""
    out = {"A": fig["A"]["max"] / ref_fig["A"]["max"]}
    out.update({pair: fig["A"][pair] / ref_fig["A"][pair] for pair in PAIRS})
    out["A_proj"] = (sum(float(np.sum(fig["D"][p] * ref_fig["D"][p])) for p in PAIRS)
                     / sum(float(np.sum(ref_fig["D"][p] ** 2)) for p in PAIRS))
    out.update({f"dI_{a}": fig["dI"][a] / ref_fig["dI"][a] for a in "xyz"})
    out["dI_proj"] = (sum(fig["dI"][a] * ref_fig["dI"][a] for a in "xyz")
                      / sum(ref_fig["dI"][a] ** 2 for a in "xyz"))
    return out


def heterogeneity(packing, reference):
    """Mean over the window specs of H = count variance / that of independent uniform centres (in the mask)."""
    return float(np.mean([h.heterogeneity for h in local_number_histograms(packing, reference.specs,
                                                                          mask=reference.mask)]))


def mean_sd(values, digits=3):
    values = np.array([v for v in values if v is not None], float)
    if values.size == 0:
        return "–"
    return fmt(values.mean(), digits) + (f" ± {fmt(values.std(ddof=1), 2)}" if values.size > 1 else "")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="one seed, 50 000 annealing trials, W = 1 only")
    parser.add_argument("--gaps", default="0.42,0.45", help="gap-generation start fractions D (comma-separated)")
    parser.add_argument("--weights", default="1,10", help="two-point weights W (comma-separated; --quick: 1)")
    parser.add_argument("--out", type=Path, default=RESULTS / "concrete_reconstruction.md")
    args = parser.parse_args(argv)
    machine = Machine("python benchmarks/concrete_reconstruction.py" + (" --quick" if args.quick else ""))
    seeds = (1,) if args.quick else (1, 2, 3)
    steps = 50_000 if args.quick else 200_000
    sweeps = 100 if args.quick else 200
    weights = ["1"] if args.quick else [w.strip() for w in args.weights.split(",") if w.strip()]
    methods = (["annealing"] + [g.strip() for g in args.gaps.split(",") if g.strip()]
               + [f"W{float(w):g}" for w in weights])

    path = fetch_concrete()["neutron"]
    reference = load_reference(path, WINDOWS, None, StructureInput(segmentation=SEGMENTATION))
    mask = reference.mask
    control_settings = settings_for(reference, "W1")
    ref_b = reference_curves(reference, control_settings)
    target = two_point_target(reference, control_settings)
    ref_fig = b_figures(ref_b, ref_b, ref_b.density)
    results = {}
    with tempfile.TemporaryDirectory() as folder:
        for method, seed in itertools.product(methods, seeds):
            try:
                packing, start, record = run_one(reference, method, seed, steps, sweeps, folder)
            except InputError as error:
                results.setdefault(method, []).append({"error": str(error)})
                continue
            fig = b_figures(curves(packing, reference), ref_b, ref_b.density)
            a = record["annealing"]
            results.setdefault(method, []).append({
                "seed": seed, "packing": packing, "start_packing": start, "distance": record["final"]["distance"],
                "start": record["start"]["distance"], "after_deletion": record.get("deletion", {}).get("distance"),
                "density": record["final"]["density"], "cpu_s": record["cpu_s"],
                "d2": record["final"].get("two_point_distance", measured_distance(target, packing)),
                "h_start": heterogeneity(start, reference), "h_final": heterogeneity(packing, reference),
                "acceptance": a["acceptance"], "rate": a["trial_moves_per_s"], "anneal_s": a["wall_time_s"],
                "fig": fig, "rec": recovered(fig, ref_fig)})
    ok = {m: [r for r in rows if "error" not in r] for m, rows in results.items()}
    floor, start_floor = [], []
    for a, b in itertools.combinations(ok.get("annealing", []), 2):
        for key, out in (("packing", floor), ("start_packing", start_floor)):
            ha = local_number_histograms(a[key], reference.specs, mask=mask)
            hb = local_number_histograms(b[key], reference.specs, mask=mask)
            out.append(histogram_distance(ha, hb, metric="emd"))
    noise = float(np.mean(floor)) if floor else None
    for rows_ in ok.values():
        for r in rows_:
            r["ratio"] = None if noise is None else r["distance"] / noise

    ref_h = heterogeneity(reference.packing, reference)
    ref_a = ref_fig["A"]
    lines = ["# Gap generation and two-point control against annealing alone on the concrete specimen", "",
             machine.line(), ""]
    lines += findings(methods, ok, ref_fig, noise, floor) + [""]
    lines += [f"Reference: {path.name}, {reference.n} grains, aggregate fraction {reference.density:.4f} in the mask "
              f"({reference.describe()['mask_voxels']} voxels); container {reference.container.describe()} "
              f"(voxels), z {reference.lo[2]:.3f} … {reference.hi[2]:.3f}; windows {WINDOWS} in x, y, z; "
              f"{steps} annealing trials after {sweeps} sweeps of random translations; seeds {list(seeds)}. "
              f"B(h) on {ref_b.h.size} lags 0 … {ref_b.h[-1]:.3f} (dh = R/10 = {ref_b.h[1]:.4f}, R = "
              f"{ref_b.radius:.3f}): {ref_fig['n_used']} of the reference's centres lie in the eroded mask "
              f"(|W⊖| = {ref_b.volume:.0f} voxels), p_ref = {ref_b.density:.4f} there. Reference A_B = "
              f"{fmt(ref_a['max'])} (x-y {fmt(ref_a['x-y'])}, x-z {fmt(ref_a['x-z'])}, y-z {fmt(ref_a['y-z'])}); "
              f"I = ∫_0^h_max (B − p_ref²) dh x / y / z = "
              + " / ".join(fmt(ref_fig["I"][a]) for a in "xyz") + ", anisotropy δI = "
              + " / ".join(fmt(ref_fig["dI"][a]) for a in "xyz") + " (voxels). The reference's grains are "
              f"equivalent spheres of watershed regions and overlap: B_ref(0) = {fmt(ref_b.B['x'][0])} where any "
              "non-overlapping structure has B(0) = 0, so B RMS and d_2pt keep a floor set at h < 2R (hence the "
              "RMS over h ≥ 2R too), and I of every simulation lies below the reference's by about the same "
              "amount on each axis, which δI cancels.", ""]
    if floor:
        lines += [f"Noise floor of the histogram distance (EMD between the histograms of two annealing-alone "
                  f"results of different seeds): {fmt(noise)} (pairs: {', '.join(fmt(f) for f in floor)}); "
                  f"between their homogeneous starts: {fmt(np.mean(start_floor))}. There is no second specimen: "
                  "this floor is the spread between reconstructions, not the reference's own sampling noise; "
                  "annealing alone is the other yardstick.", ""]

    lines += ["Mean ± sd over seeds:", "", markdown_table(
        ["method", "runs", "d_hist", "d_hist / floor", "d_2pt", "B RMS to ref", "B RMS, h ≥ 2R", f"A_B (ref {fmt(ref_a['max'])})",
         "A_sim / A_ref", "A projection", "δI projection", "acceptance", "trials/s", "annealing s", "CPU s"],
        [summary_row(method, results, ok) for method in methods]), ""]
    lines += ["Two-point figures per run (recovered: fraction of the reference's; I against p_ref):", "",
              markdown_table(["method", "seed", "RMS x", "RMS y", "RMS z", "A_B", "A/A_ref", "x-y", "x-z", "y-z",
                              "A proj.", "I x", "I y", "I z", "δI x", "δI y", "δI z", "δI proj.", "p in W⊖",
                              "centres in W⊖"],
                             [["reference", "–", "–", "–", "–", fmt(ref_a["max"]), "1", "1", "1", "1", "1",
                               *(fmt(ref_fig["I"][a]) for a in "xyz"), "1", "1", "1", "1", fmt(ref_b.density, 4),
                               str(ref_fig["n_used"])]]
                             + [b_row(method, r) for method in methods for r in ok.get(method, [])]), ""]
    lines += ["Histograms and speed per run:", "", markdown_table(
        ["method", "seed", "start distance", "after deletion", "final d_hist", "d_hist / floor", "d_2pt",
         "H start", f"H final (ref {fmt(ref_h)})", "volume fraction", "acceptance", "trials/s", "annealing s"],
        [[method_name(method), str(r["seed"]), fmt(r["start"]), fmt(r["after_deletion"]), fmt(r["distance"]),
          fmt(r["ratio"]), fmt(r["d2"]), fmt(r["h_start"]), fmt(r["h_final"]), fmt(r["density"], 4),
          fmt(r["acceptance"]), f"{r['rate']:.3g}", fmt(r["anneal_s"])]
         for method in methods for r in ok.get(method, [])]), ""]
    for method, rows_ in results.items():
        for r in rows_:
            if "error" in r:
                lines.append(f"- {method_name(method)} failed: {r['error']}")
    text = "\n".join(lines) + "\n"
    print(text)
    write_text(args.out if not args.quick else args.out.with_name(args.out.stem + "_quick.md"), text)
    return 0


def summary_row(method, results, ok):
    good = ok.get(method, [])
    failed = len(results.get(method, [])) - len(good)
    column = lambda f: [f(r) for r in good]  # noqa: E731
    return [method_name(method), f"{len(good)}" + (f" ({failed} failed)" if failed else ""),
            mean_sd(column(lambda r: r["distance"])), mean_sd(column(lambda r: r["ratio"])),
            mean_sd(column(lambda r: r["d2"])), mean_sd(column(lambda r: np.mean(list(r["fig"]["rms"].values())))),
            mean_sd(column(lambda r: r["fig"]["rms_far"])),
            mean_sd(column(lambda r: r["fig"]["A"]["max"])), mean_sd(column(lambda r: r["rec"]["A"])),
            mean_sd(column(lambda r: r["rec"]["A_proj"])), mean_sd(column(lambda r: r["rec"]["dI_proj"])),
            mean_sd(column(lambda r: r["acceptance"])), mean_sd(column(lambda r: r["rate"])),
            mean_sd(column(lambda r: r["anneal_s"])), mean_sd(column(lambda r: r["cpu_s"]))]


def b_row(method, r):
    fig, rec = r["fig"], r["rec"]
    return [method_name(method), str(r["seed"]), *(fmt(fig["rms"][a]) for a in "xyz"), fmt(fig["A"]["max"]),
            fmt(rec["A"]), *(fmt(rec[p]) for p in PAIRS), fmt(rec["A_proj"]), *(fmt(fig["I"][a]) for a in "xyz"),
            *(fmt(rec[f"dI_{a}"]) for a in "xyz"), fmt(rec["dI_proj"]), fmt(fig["p"], 4), str(fig["n_used"])]


def findings(methods, ok, ref_fig, noise, floor):
    """Plain-language findings: the 90 % goal on this specimen, the histogram distance under two-point control."""
    lines = ["## Findings", ""]
    plain = [r for m in methods if not m.startswith("W") for r in ok.get(m, [])]
    ref_a = ref_fig["A"]["max"]
    if plain:
        chance = [r["fig"]["A"]["max"] for r in plain]
        proj = [r["rec"]["A_proj"] for r in plain]
        dproj = [r["rec"]["dI_proj"] for r in plain]
        sd = {a: np.std([r["fig"]["dI"][a] for r in plain], ddof=1) if len(plain) > 1 else np.nan for a in "xyz"}
        clear = [a for a in "xyz" if abs(ref_fig["dI"][a]) > 2.0 * sd[a]]
        lines.append(
            f"- Chance level: the {len(plain)} runs under histogram control alone (no B(h) control) have A_B "
            f"{mean_sd(chance)}, the reference {fmt(ref_a)} ({fmt(ref_a / np.mean(chance))}× "
            f"theirs): only the part of the reference's A_B above theirs stands out of the sampling noise of the "
            f"{ref_fig['n_used']} centres in the eroded mask, and A_sim / A_ref of about "
            f"{fmt(np.mean(chance) / ref_a, 2)} comes with no anisotropy control at all. Their projection on the "
            f"reference's pattern is {mean_sd(proj)} (B_a − B_b) and {mean_sd(dproj)}"
            f" (δI). The reference's δI x / y / z = "
            + " / ".join(fmt(ref_fig["dI"][a]) for a in "xyz") + " against their spread (sd) "
            + " / ".join(fmt(sd[a], 2) for a in "xyz")
            + f": beyond 2 sd along {', '.join(clear) if clear else 'no axis'}"
            + ("" if len(clear) == 3 else "; the per-axis fraction of an axis within the spread is noise, the "
               "projection weighs each axis by the reference's value") + ".")
    for method in [m for m in methods if m.startswith("W")]:
        good = ok.get(method, [])
        if not good:
            continue
        rec = {k: np.array([r["rec"][k] for r in good]) for k in ("A", "A_proj", "dI_proj", *PAIRS)}
        worst_pair = min(float(rec[p].min()) for p in PAIRS)
        met = all(float(rec[k].min()) >= GOAL for k in ("A", "A_proj", "dI_proj")) and worst_pair >= GOAL
        ratio = [r["ratio"] for r in good if r["ratio"] is not None]
        below = bool(ratio) and max(ratio) <= 1.0
        lines.append(
            f"- {method_name(method)}: the 90 % goal is {'met' if met else 'not met'} on the concrete "
            f"(lowest of {len(good)} seed{'s' if len(good) > 1 else ''}): A_sim / A_ref {fmt(rec['A'].min())} (mean "
            f"{fmt(rec['A'].mean())}), every axis pair ≥ {fmt(worst_pair)}; projection on the reference's pattern of "
            f"B_a − B_b {fmt(rec['A_proj'].min())} (mean {fmt(rec['A_proj'].mean())}); excess-integral "
            f"anisotropy δI projection {fmt(rec['dI_proj'].min())} (mean {fmt(rec['dI_proj'].mean())}). "
            + (f"Histogram distance / noise floor {', '.join(fmt(v) for v in ratio)}: "
               f"{'at or below the floor in every seed' if below else 'above the floor in some seed'}."
               if ratio else "No noise floor (one annealing-alone seed)."))
    if floor and len(floor) < 3:
        lines.append(f"- The noise floor rests on {len(floor)} pair(s) of seeds only.")
    return lines

if __name__ == "__main__":
    raise SystemExit(main())
