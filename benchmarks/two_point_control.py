"""Reconstruction under histogram and two-point control on the flat-aggregate scene.

Accuracy. The reference of ``workflows/scenes/reconstruct_aggregates.toml``
(35 % flat disks orthogonal to z carved from a 46 % Monte Carlo matrix of
2048 spheres, matrix seed 1, aggregate seed 6) is reconstructed by
``morphopack reconstruct`` with the scene's settings (annealing alone, 2000
Metropolis sweeps for the start, seed 2), once under the paper's histogram
control and once per weight W under ``--control histograms,two-point``.
For each run: the excess integral ∫_{3R}^{10R} (B(h) − p²) dh per axis of
the report (the two-point anisotropy: the disks raise it along x and y) and
the fraction of the reference's recovered, the final histogram distance
against its *noise floor* (the mean distance from the reference's
histograms to those of independent realisations of the same structure:
other matrix and aggregate seeds, what a perfect reconstruction scores), and
the two-point distance d_2pt (:mod:`packing.twopoint_control`, recounted).
The same realisations give the sampling spread of the excess integrals.

Speed. Trial moves per second of the annealing kernel (compilation
excluded; Annealing.stats) under histogram control alone and under both
controls, on the scene (N = 1558) and on an isotropic 40 % fluid of N = 1000
(the first case of benchmarks/annealing_speed.py), fastest of ``--repeats``;
and, in the same run, the cost of one two-point evaluation: the incremental
one (``_twopoint_control_kernel.trial``, random displacements of the
annealing's initial range from the start state) against a full recount of
B(h) along x, y, z by ``analysis.twopoint.two_point_functions`` (what a
recount-based control pays per trial that passes the overlap test).

    python benchmarks/two_point_control.py            # full (about 10 minutes)
    python benchmarks/two_point_control.py --quick    # two weights, one realisation, one repeat

The markdown tables are printed and written to benchmarks/results/two_point_control.md.
"""

from __future__ import annotations

import os

os.environ["NUMBA_NUM_THREADS"] = "1"  # before numba is imported

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
import tomllib  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
from numba import njit  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _report import Machine, fmt, markdown_table, write_text  # noqa: E402

from morphopack.analysis.formats import read_packing  # noqa: E402
from morphopack.analysis.histogram_distances import histogram_distance  # noqa: E402
from morphopack.analysis.histograms import WindowCounts, local_number_histograms  # noqa: E402
from morphopack.analysis.twopoint import two_point_functions  # noqa: E402
from morphopack.packing import _twopoint_control_kernel as tp_kernel  # noqa: E402
from morphopack.packing.annealing import Annealing  # noqa: E402
from morphopack.workflows.cli.generate import scene_settings as generate_settings  # noqa: E402
from morphopack.workflows.pipelines.generate import generate  # noqa: E402
from morphopack.workflows.pipelines.reconstruct import (ReconstructSettings, aggregate_reference,  # noqa: E402
                                                        reconstruct)
from morphopack.workflows.pipelines.reconstruction_report import excess_integrals  # noqa: E402
from morphopack.workflows.pipelines.reference import packing_reference  # noqa: E402
from morphopack.workflows.pipelines.two_point_control import (measured_distance, reference_curves,  # noqa: E402
                                                              two_point_target)
from morphopack.workflows.pipelines.window_control import window_control  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "workflows" / "scenes" / "reconstruct_aggregates.toml"
RESULTS = Path(__file__).resolve().parent / "results" / "two_point_control.md"
QUICK_RESULTS = RESULTS.with_name("two_point_control_quick.md")
REFERENCE_SEEDS = (1, 6)
REALISATION_SEEDS = ((11, 16), (12, 17), (13, 18))


def parse_args(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="two weights, one realisation, one repeat")
    parser.add_argument("--weights", type=float, nargs="+", default=[1.0, 10.0, 100.0],
                        help="weights W of the two-point distance (default 1 10 100)")
    parser.add_argument("--strides", type=int, nargs="+", default=[1, 5],
                        help="lag strides of the control (every S-th report lag; default 1 5)")
    parser.add_argument("--repeats", type=int, default=2, help="timings per speed case; the fastest counts")
    parser.add_argument("--evaluations", type=int, default=20000, help="incremental two-point evaluations timed")
    parser.add_argument("--out", type=Path, default=None,
                        help=f"markdown output (default {RESULTS}, with --quick {QUICK_RESULTS.name})")
    args = parser.parse_args(argv)
    if args.out is None:
        args.out = QUICK_RESULTS if args.quick else RESULTS
    if args.quick:
        args.weights, args.strides, args.repeats, args.evaluations = [10.0, 100.0], [5], 1, 5000
    return args


# ---------------------------------------------------------------- structures
def scene_tables():
    with open(SCENE, "rb") as handle:
        scene = tomllib.load(handle)
    return scene["generate"], scene["reconstruct"]


def aggregate_structure(work, matrix_seed, aggregate_seed):
    """The scene's reference built with these seeds (matrix by ``generate``, disks by ``aggregate_reference``)."""
    gen, rec = scene_tables()
    folder = work / f"matrix{matrix_seed}"
    if not (folder / "packing.txt").is_file():
        generate(generate_settings({**gen, "seed": matrix_seed}, folder), folder, progress=False, checkpoint_every=None)
    options = {**rec["aggregates"], "seed": aggregate_seed}
    return aggregate_reference(ReconstructSettings(reference=str(folder / "packing.txt")), options,
                               work / f"reference_{matrix_seed}_{aggregate_seed}")


def scene_settings(reference_path, control="histograms", weight=1.0, stride=1):
    _, rec = scene_tables()
    return ReconstructSettings(reference=str(reference_path), mc_sweeps=rec["mc_sweeps"], seed=rec["seed"],
                               control=control, two_point_weight=weight, two_point_stride=stride)


# ---------------------------------------------------------------- accuracy
def noise(reference, realisations, settings):
    """Noise floor of the histogram distance and the excess integrals of independent realisations."""
    radius = float(reference.radii.mean())
    floors, integrals, d2 = [], [], []
    target = two_point_target(reference, scene_settings(reference.source, "histograms,two-point"))
    for other in realisations:
        floors.append(histogram_distance(local_number_histograms(other.packing, reference.specs), reference.targets,
                                         metric=settings.metric))
        integrals.append(excess_integrals(reference_curves(other, settings), radius))
        d2.append(measured_distance(target, other.packing))
    return {"floor": float(np.mean(floors)), "floors": floors, "integrals": integrals, "d2": d2}


def accuracy(work, reference, weights, strides):
    """One reconstruction per control: final distances, excess integrals, speed of the run."""
    rows = []
    target = two_point_target(reference, scene_settings(reference.source, "histograms,two-point"))
    runs = [("histograms", None, 1)] + [("histograms,two-point", w, s) for s in strides for w in weights]
    for control, weight, stride in runs:
        label = "histograms" if weight is None else f"W{weight:g}_s{stride}"
        settings = scene_settings(reference.source, control, 1.0 if weight is None else weight, stride)
        out = work / f"run_{label}"
        record = reconstruct(settings, out, progress=False, reference=reference, checkpoint_every=None)
        metrics = json.loads((out / "metrics.json").read_text(encoding="utf-8"))
        ex = metrics["two_point"]["excess_integral"]
        a = record["annealing"]
        rows.append({"control": control, "weight": weight, "stride": stride, "distance": record["final"]["distance"],
                     "start_distance": record["start"]["distance"],
                     "d2": record["final"].get("two_point_distance", measured_distance(target, _final(out))),
                     "integral": ex["integral"]["simulation"], "start_integral": ex["integral"]["start"],
                     "recovered": ex["recovered"]["simulation"], "reference_integral": ex["integral"]["reference"],
                     "acceptance": a["acceptance"], "rate": a["trial_moves_per_s"], "wall": a["wall_time_s"],
                     "trials": a["trial_moves"], "n": record["final"]["n"]})
    return rows


def _final(out, name="packing.txt"):
    return read_packing(out / name)


# ---------------------------------------------------------------- speed
def isotropic_case():
    """Reference and start of the first speed case of annealing_speed.py (N = 1000, p = 0.40)."""
    from annealing_speed import homogeneous

    return homogeneous(1000, 0.40, seed=1), homogeneous(1000, 0.40, seed=2)


def kernel_rates(reference_packing, start, repeats, stride, weight=10.0):
    """Best trial moves/s of the annealing kernel: histograms alone, both controls (N = 25 trials per sphere)."""
    reference = packing_reference(reference_packing)
    settings = scene_settings("reference", "histograms,two-point", weight, stride)
    target = two_point_target(reference, settings)
    rates = {}
    for label, tp in (("histograms", None), ("both", target)):
        best = 0.0
        for _ in range(repeats + 1):  # the first call compiles
            counts = WindowCounts(start, reference.specs)
            counts.set_reference(reference.targets)
            run = Annealing(start, window_control(counts), steps=25 * start.n, seed=3, two_point=tp)
            run.run()
            best = max(best, run.stats()["trial_moves_per_s"])
        rates[label] = best
    return rates, target


def evaluation_costs(reference_packing, start, target, evaluations):
    """(s per incremental two-point evaluation, s per full recount of B along x, y, z) on ``start``."""
    counts = WindowCounts(start, "4x4x8@2")
    counts.set_reference(local_number_histograms(reference_packing, "4x4x8@2"))
    run = Annealing(start, window_control(counts), steps=1, seed=3, two_point=target)
    S, box, state = run._mc.kernel_state()[0], run._mc.kernel_state()[5], run._tp  # benchmark only
    rng = np.random.default_rng(5)
    picks = rng.integers(start.n, size=evaluations)
    steps = rng.normal(size=(evaluations, 3)) * float(start.radii.mean()) / 3.0
    lo, length = start.lo, start.hi - start.lo
    targets = lo + (S[picks, :3] + steps - lo) % length
    _evaluate(picks[:1], targets[:1], S, box, state)  # compiled
    began = time.perf_counter()
    _evaluate(picks, targets, S, box, state)
    incremental = (time.perf_counter() - began) / evaluations
    recount = min(_timed(lambda: two_point_functions(start, ("x", "y", "z"), h_max=target.h_max, dh=target.dh))
                  for _ in range(3))
    return incremental, recount


@njit
def _evaluate(picks, targets, S, box, state):
    """Σ of the two-point distances of the trials (sphere picks[q] to targets[q]), each from the same state."""
    total = 0.0
    for q in range(picks.shape[0]):
        total += tp_kernel.trial(picks[q], targets[q, 0], targets[q, 1], targets[q, 2], S, box, *state)
    return total


def _timed(fn):
    began = time.perf_counter()
    fn()
    return time.perf_counter() - began


# ---------------------------------------------------------------- report
def report(machine, reference, noise_stats, rows, speed):
    ref = rows[0]["reference_integral"]
    spread = {d: float(np.std([i[d] for i in noise_stats["integrals"]])) for d in "xyz"}
    lines = ["## Two-point control of the reconstruction (flat aggregates)", "", machine.line(), "",
             __doc__.split("\n\n", 1)[1].split("\n\n    python")[0], ""]
    lines += [f"Reference: {reference.n} spheres, p = {reference.density:.4f}; excess integral ∫_3R^10R (B − p²) dh "
              f"x / y / z = {fmt(ref['x'])} / {fmt(ref['y'])} / {fmt(ref['z'])} (length units, R = 1); independent "
              f"realisations ({len(noise_stats['floors'])}): "
              + ", ".join(f"{fmt(i['x'])} / {fmt(i['y'])} / {fmt(i['z'])}" for i in noise_stats["integrals"])
              + f" (sd {fmt(spread['x'])} / {fmt(spread['y'])} / {fmt(spread['z'])}); histogram noise floor "
              f"{fmt(noise_stats['floor'])} (EMD, mean of {', '.join(fmt(f) for f in noise_stats['floors'])}); "
              f"their two-point distance to the reference {', '.join(fmt(d) for d in noise_stats['d2'])}.", ""]
    header = ["control", "W", "stride", "∫(B−p²) x", "y", "z", "recovered x", "recovered y", "recovered z",
              "d_hist", "d_hist / floor", "d_2pt", "acceptance", "trials/s", "annealing (s)"]
    table = []
    for r in rows:
        table.append([r["control"], "–" if r["weight"] is None else f"{r['weight']:g}",
                      "–" if r["weight"] is None else str(r["stride"]), fmt(r["integral"]["x"]),
                      fmt(r["integral"]["y"]), fmt(r["integral"]["z"]), fmt(r["recovered"]["x"]),
                      fmt(r["recovered"]["y"]), fmt(r["recovered"]["z"]), fmt(r["distance"]),
                      fmt(r["distance"] / noise_stats["floor"]), fmt(r["d2"]), fmt(r["acceptance"]),
                      f"{r['rate']:.3g}", fmt(r["wall"])])
    start = rows[0]["start_integral"]
    lines += [f"Reconstructions ({rows[0]['n']} spheres, {rows[0]['trials']} trials; the homogeneous start has "
              f"∫(B−p²) {fmt(start['x'])} / {fmt(start['y'])} / {fmt(start['z'])} and d_hist "
              f"{fmt(rows[0]['start_distance'])}):", "", markdown_table(header, table), ""]
    header = ["case", "N", "lags per axis", "histograms (trials/s)", "both controls (trials/s)", "both / histograms",
              "incremental B (µs)", "full recount of B (ms)", "recount / incremental"]
    table = [[s["case"], str(s["n"]), str(s["lags"]), f"{s['rates']['histograms']:.3g}", f"{s['rates']['both']:.3g}",
              fmt(s["rates"]["both"] / s["rates"]["histograms"]), fmt(1e6 * s["incremental"]),
              fmt(1e3 * s["recount"]), f"{s['recount'] / s['incremental']:.3g}"] for s in speed]
    lines += ["Speed (annealing kernel, 25 trials per sphere, best of repeats; one two-point evaluation: the "
              "moved sphere's old and new neighbourhood sums, against a recount of B along x, y, z at the same "
              "lags):", "", markdown_table(header, table), ""]
    findings = {"rows": rows, "noise": noise_stats, "speed": speed}
    lines.append(f"<!-- findings: {json.dumps(findings, default=float)} -->")
    return "\n".join(lines) + "\n"


def main(argv=None):
    args = parse_args(argv)
    machine = Machine(" ".join(["python benchmarks/two_point_control.py", *(argv if argv is not None
                                                                            else sys.argv[1:])]))
    with tempfile.TemporaryDirectory(prefix="two_point_control_") as tmp:
        work = Path(tmp)
        reference = aggregate_structure(work, *REFERENCE_SEEDS)
        seeds = REALISATION_SEEDS[:1] if args.quick else REALISATION_SEEDS
        realisations = [aggregate_structure(work, *s) for s in seeds]
        noise_stats = noise(reference, realisations, scene_settings(reference.source))
        rows = accuracy(work, reference, args.weights, args.strides)
        speed = []
        start = _final(work / "run_histograms", "start.txt")  # the scene's homogeneous start
        cases = [("flat aggregates 35 %", reference.packing, start), ("isotropic 40 %", *isotropic_case())]
        for case, ref_packing, start in cases:
            for stride in args.strides:
                rates, target = kernel_rates(ref_packing, start, args.repeats, stride)
                inc, full = evaluation_costs(ref_packing, start, target, args.evaluations)
                speed.append({"case": case, "n": start.n, "stride": stride, "lags": target.B.shape[1],
                              "rates": rates, "incremental": inc, "recount": full})
    text = report(machine, reference, noise_stats, rows, speed)
    print(text)
    write_text(args.out, text)


if __name__ == "__main__":
    main()
