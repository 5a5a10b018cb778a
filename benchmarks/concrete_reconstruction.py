"""Study: does gap generation beat annealing alone on a real concrete specimen?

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
  controlled deletion down to the reference count, then the same annealing.

Figures per run (the mean over seeds, and the spread): the heterogeneity
H of the start and of the result (count variance over that of independent
uniform centres, mean over the window specs: 1 uniform, > 1 clustered), the final histogram
distance (EMD summed over the 6 window specs, recounted), the RMS
difference of B(h) to the reference's along x, y, z, the anisotropy of B,
A_B = max over axis pairs of √(mean_h (B_a − B_b)²), against the
reference's, and the volume fraction in the cylinder. The *noise floor* of
the distance is the distance between the histograms of two annealing
results of different seeds (same law, different realisations): a distance
to the reference below it is as good as one realisation can be.

    .venv/bin/python benchmarks/concrete_reconstruction.py           # 3 seeds, ~3 min of CPU
    .venv/bin/python benchmarks/concrete_reconstruction.py --quick   # 1 seed, fewer trials
"""

from __future__ import annotations

import argparse
import itertools
import sys
import tempfile
import time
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
from morphopack.workflows.pipelines.reconstruction_report import b_anisotropy  # noqa: E402
from morphopack.workflows.pipelines.reference import load_reference  # noqa: E402
from morphopack.workflows.runtime.datasets import fetch_concrete  # noqa: E402

WINDOWS = "12x12x24@6,12x12x48@6"  # voxels, as the concrete scene
H_MAX = 12.0  # voxels
SEGMENTATION = SegmentationOptions(mask="auto", phase="dark", detrend=True, separate="watershed", min_volume=8)


def curves(packing, mask):
    return two_point_functions(packing, ("x", "y", "z"), h_max=H_MAX, dh=0.25, region=mask)


def run_one(reference, method, seed, steps, sweeps, folder):
    """(final packing, record) of one reconstruction; ``method`` "annealing" or a gap-from fraction."""
    gap = None if method == "annealing" else float(method)
    settings = ReconstructSettings(reference=reference.source, windows=WINDOWS, gap_from=gap, steps=steps,
                                   mc_sweeps=sweeps, seed=seed, report=False, structure=StructureInput(
                                       segmentation=SEGMENTATION))
    out = Path(folder) / f"{method}-{seed}"
    began = time.process_time()
    record = reconstruct(settings, out, progress=False, reference=reference, checkpoint_every=None)
    record["cpu_s"] = time.process_time() - began
    return read_packing(out / "packing.txt"), read_packing(out / "start.txt"), record


def heterogeneity(packing, reference):
    """Mean over the window specs of H = count variance / that of independent uniform centres (in the mask)."""
    return float(np.mean([h.heterogeneity for h in local_number_histograms(packing, reference.specs,
                                                                          mask=reference.mask)]))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="one seed, 50 000 annealing trials")
    parser.add_argument("--gaps", default="0.42,0.45", help="gap-generation start fractions D (comma-separated)")
    parser.add_argument("--out", type=Path, default=RESULTS / "concrete_reconstruction.md")
    args = parser.parse_args(argv)
    machine = Machine("python benchmarks/concrete_reconstruction.py" + (" --quick" if args.quick else ""))
    seeds = (1,) if args.quick else (1, 2, 3)
    steps = 50_000 if args.quick else 200_000
    sweeps = 100 if args.quick else 200
    methods = ["annealing"] + [g.strip() for g in args.gaps.split(",") if g.strip()]

    path = fetch_concrete()["neutron"]
    reference = load_reference(path, WINDOWS, None, StructureInput(segmentation=SEGMENTATION))
    mask = reference.mask
    ref_b = curves(reference.packing, mask)
    ref_a = b_anisotropy(ref_b)["max"]
    results = {}
    with tempfile.TemporaryDirectory() as folder:
        for method, seed in itertools.product(methods, seeds):
            try:
                packing, start, record = run_one(reference, method, seed, steps, sweeps, folder)
            except InputError as error:
                results.setdefault(method, []).append({"error": str(error)})
                continue
            b = curves(packing, mask)
            results.setdefault(method, []).append({
                "packing": packing, "start_packing": start, "distance": record["final"]["distance"], "start": record["start"]["distance"],
                "after_deletion": record.get("deletion", {}).get("distance"), "density": record["final"]["density"],
                "b_rms": float(np.mean([np.sqrt(np.mean((b.B[d] - ref_b.B[d]) ** 2)) for d in "xyz"])),
                "b_anisotropy": b_anisotropy(b)["max"], "cpu_s": record["cpu_s"],
                "h_start": heterogeneity(start, reference), "h_final": heterogeneity(packing, reference),
                "acceptance": record["annealing"]["acceptance"]})
    ok = {m: [r for r in rows if "error" not in r] for m, rows in results.items()}
    floor, start_floor = [], []
    for a, b in itertools.combinations(ok.get("annealing", []), 2):
        for key, out in (("packing", floor), ("start_packing", start_floor)):
            ha = local_number_histograms(a[key], reference.specs, mask=mask)
            hb = local_number_histograms(b[key], reference.specs, mask=mask)
            out.append(histogram_distance(ha, hb, metric="emd"))

    def stat(rows, key):
        values = np.array([r[key] for r in rows if r.get(key) is not None], float)
        if values.size == 0:
            return "–"
        return fmt(values.mean()) + (f" ± {fmt(values.std(ddof=1), 2)}" if values.size > 1 else "")

    ref_h = heterogeneity(reference.packing, reference)
    header = ["method", "runs", "start distance", "after deletion", "final distance", "B RMS to ref",
              "A_B (ref " + fmt(ref_a) + ")", "H start", "H final (ref " + fmt(ref_h) + ")", "volume fraction",
              "acceptance", "CPU s"]
    rows = []
    for method in methods:
        good = ok.get(method, [])
        failed = len(results.get(method, [])) - len(good)
        name = "annealing alone" if method == "annealing" else f"gap generation from {method}"
        rows.append([name, f"{len(good)}" + (f" ({failed} failed)" if failed else ""), stat(good, "start"),
                     stat(good, "after_deletion"), stat(good, "distance"), stat(good, "b_rms"),
                     stat(good, "b_anisotropy"), stat(good, "h_start"), stat(good, "h_final"), stat(good, "density"),
                     stat(good, "acceptance"), stat(good, "cpu_s")])
    base = ok.get("annealing", [])
    lines = ["# Gap generation against annealing alone on the concrete specimen", "", machine.line(), "",
             f"Reference: {path.name}, {reference.n} grains, aggregate fraction {reference.density:.4f} in the mask "
             f"({reference.describe()['mask_voxels']} voxels); container {reference.container.describe()} "
             f"(voxels), z {reference.lo[2]:.3f} … {reference.hi[2]:.3f}; windows {WINDOWS} in x, y, z; "
             f"{steps} annealing trials after {sweeps} sweeps of random translations; seeds {list(seeds)}.", "",
             markdown_table(header, rows), ""]
    if floor:
        lines += [f"Noise floor (EMD between the histograms of two annealing results of different seeds): "
                  f"{fmt(np.mean(floor))} (over {len(floor)} pairs); between their homogeneous starts: "
                  f"{fmt(np.mean(start_floor))}.", ""]
    for method in methods[1:]:
        good = ok.get(method, [])
        if good and base:
            ratio = np.mean([r["distance"] for r in good]) / np.mean([r["distance"] for r in base])
            gap_a = abs(np.mean([r["b_anisotropy"] for r in good]) - ref_a)
            base_a = abs(np.mean([r["b_anisotropy"] for r in base]) - ref_a)
            lines.append(f"- gap generation from {method}: final distance {fmt(ratio)}× that of annealing alone; "
                         f"|A_B − A_B,ref| {fmt(gap_a)} against {fmt(base_a)}.")
    for method, rows_ in results.items():
        for r in rows_:
            if "error" in r:
                lines.append(f"- {method} failed: {r['error']}")
    text = "\n".join(lines) + "\n"
    print(text)
    write_text(args.out if not args.quick else args.out.with_name(args.out.stem + "_quick.md"), text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
