"""Reconstruction of a dense real reference: Finney's packing from a jammed start against the lattice route.

The reference is Finney's measured random close packing (bundled data) in its
fitted ball (``--region ball``: 3444 centres, p = 0.6386); the simulation is
a periodic cube of the ball's volume with the same count. Two starts, the
same annealing (translations under histogram control, the same trials), run
for every seed:

* ``jam`` (what ``--start auto`` picks above p = 0.48): a random packing of
  the jamming generator brought exactly to p; annealing range from its gaps;
* ``lattice`` (the paper's route, the baseline of the time ratio): lattice
  implantation and Metropolis translations, which keep the crystal at this
  density.

Figures (``workflows.pipelines.reconstruction_goals``): histogram distance
(EMD summed over 4x4x8@2 and 4x4x16@2 in x, y, z) against the noise floor,
RMS of g − g_ref on 0 … 5 R (and beyond the contact peak, r ≥ 2.1 R), RMS of
B − B_ref along x, y, z (mean) on 0 … 6 R, Q6, density, wall and CPU time.

The noise floor is the distance from the reference to a jammed start without
histogram control, over independent realisations: the jammed starts of the
runs themselves (one per seed) and ``--floor-extra`` more jammed starts
(seeds 1001, 1002, …); it is given as mean ± standard deviation and range.

    flock /tmp/morphopack-bench.lock python benchmarks/finney_reconstruction.py [--quick]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _report import RESULTS, Machine, fmt, markdown_table, write_text  # noqa: E402

from morphopack.analysis.formats import read_packing  # noqa: E402
from morphopack.workflows.pipelines.dense_reference import BALL, load_ball_reference  # noqa: E402
from morphopack.workflows.pipelines.reconstruct import ReconstructSettings, reconstruct  # noqa: E402
from morphopack.workflows.pipelines.reconstruction_goals import (CONTACT_END, DENSITY_GOAL, G_BINS,  # noqa: E402
                                                                 G_RANGE, Q6_GOAL, g_rms, noise_floor)
from morphopack.workflows.pipelines.reconstruction_start import jammed_start  # noqa: E402
from morphopack.workflows.runtime.datasets import finney_packing  # noqa: E402

STARTS = ("jam", "lattice")
#: First seed of the extra noise-floor realisations (far from the run seeds).
FLOOR_SEED = 1001


def run(reference, start, trials, sweeps, seed, folder) -> dict:
    """One reconstruction of the Finney ball (``trials`` annealing trials per sphere): its figures."""
    settings = ReconstructSettings(reference=str(finney_packing()), region=BALL, start=start,
                                   steps=trials * reference.n, alpha=1.0, hmax=6.0, seed=seed, mc_sweeps=sweeps)
    wall, cpu = time.perf_counter(), time.process_time()
    record = reconstruct(settings, folder, progress=False, reference=reference, checkpoint_every=None)
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    goals = record["goals"]
    start_g = g_rms(reference.packing, read_packing(Path(folder) / "start.txt"), BALL)
    return {"seed": seed, "start": start, "d_start": record["start"]["distance"], "d": goals["distance"],
            "g": goals["g"]["rms"], "g_beyond": goals["g"]["rms_beyond_contact"], "B": goals["B_rms"],
            "q6": goals["q6"], "q6_start": record["report"]["Q6"]["start"],
            "q6_reference": record["report"]["Q6"]["reference"], "density": goals["density_simulation"],
            "density_reference": goals["density_reference"], "dp": goals["density_difference"],
            "g_start": start_g["rms"], "g_beyond_start": start_g["rms_beyond_contact"],
            "g_peak": goals["g"]["peak_simulation"], "g_peak_reference": goals["g"]["peak_reference"],
            "B_start": record["report"]["two_point_rms"]["start"]["mean"],
            "acceptance": record["annealing"]["acceptance"], "d0": record["annealing"]["d0"],
            "wall": wall, "cpu": cpu}


def floor_realisation(reference, seed) -> float:
    """Distance from the reference to a jammed start of ``seed`` (no histogram control)."""
    packing, _ = jammed_start(reference.radii, reference.lo, reference.hi, reference.periodic, reference.density, seed)
    return noise_floor(reference, packing, "emd")


def spread(values) -> dict:
    """Mean, sample standard deviation, min and max of ``values``."""
    v = np.asarray(values, dtype=np.float64)
    return {"mean": float(v.mean()), "sd": float(v.std(ddof=1)) if v.size > 1 else float("nan"),
            "min": float(v.min()), "max": float(v.max()), "n": int(v.size)}


def pm(values, digits=3) -> str:
    """``mean ± sd`` of ``values``."""
    s = spread(values)
    return f"{fmt(s['mean'], digits)} ± {fmt(s['sd'], 2)}"


def column(rows, key):
    return [r[key] for r in rows]


def findings(runs, floor, trials) -> list:
    """The findings section: each goal, met or not, with its figures."""
    jam, lattice = runs["jam"], runs["lattice"]
    f = spread(floor)
    d = spread(column(jam, "d"))
    s = len(jam)
    below_mean = sum(r["d"] <= f["mean"] for r in jam)
    below_min = sum(r["d"] <= f["min"] for r in jam)
    above = [np.mean(np.asarray(floor) > r["d"]) for r in jam]
    margin = (f["mean"] - d["mean"]) / f["sd"] if f["sd"] > 0 else float("nan")
    q6 = spread(column(jam, "q6"))
    dp = max(column(jam, "dp"))

    def mean(rows, key):
        return spread(column(rows, key))["mean"]

    g_order = "below" if mean(lattice, "g") < mean(jam, "g") else "above"
    verdict = ("met, below every floor realisation" if below_min == s else
               "met against the floor's mean, not beyond its scatter" if below_mean == s else "not met")
    gain = 1.0 - float(np.mean([r["d"] / r["d_start"] for r in jam]))
    return [
        f"- **Histogram distance ≤ noise floor: {verdict}.** After {trials} trials per sphere the jammed route "
        f"ends at d = {pm(column(jam, 'd'))} (range {fmt(d['min'])} … {fmt(d['max'])}, {s} seeds) against the noise "
        f"floor {pm(floor)} (range {fmt(f['min'])} … {fmt(f['max'])}, {f['n']} independent jammed starts): "
        f"d / floor = {pm([r['d'] / f['mean'] for r in jam], 2)}, {below_mean}/{s} seeds at or below the "
        f"floor's mean, {fmt(margin, 2)} floor standard deviations below it; {below_min}/{s} at or below the "
        f"lowest floor realisation, and on average {fmt(100 * float(np.mean(above)), 2)} % of the floor "
        f"realisations lie above a run's final distance. The annealing lowers each run's distance to "
        f"{pm([r['d'] / r['d_start'] for r in jam], 2)} of its own start's, so the final distance follows the "
        f"start's (from {fmt(min(column(jam, 'd_start')))} … {fmt(max(column(jam, 'd_start')))} to "
        f"{fmt(d['min'])} … {fmt(d['max'])}): the control gains {fmt(100 * gain, 2)} % of the start's "
        f"distance, the floor scatters by {fmt(100 * f['sd'] / f['mean'], 2)} % of its mean between starts. The "
        f"lattice route ends at d = {pm(column(lattice, 'd'))}, {fmt(mean(lattice, 'd') / f['mean'], 3)}× the floor.",
        f"- **Q6 ≤ {Q6_GOAL:g}: {'met' if q6['max'] <= Q6_GOAL else 'not met'}**: {pm(column(jam, 'q6'), 2)} "
        f"(largest {fmt(q6['max'], 2)}; the reference {fmt(jam[0]['q6_reference'], 2)}); the lattice route "
        f"keeps the crystal, Q6 = {pm(column(lattice, 'q6'), 2)}.",
        f"- **Density within {DENSITY_GOAL:g} of the reference's: {'met' if dp <= DENSITY_GOAL else 'not met'}**: "
        f"p = {fmt(jam[0]['density'], 6)} against {fmt(jam[0]['density_reference'], 6)}, largest |Δp| "
        f"{fmt(dp, 2)} over the seeds (both routes start at the reference's density and keep it).",
        f"- **g(r) (reported, no numeric goal)**: RMS(g − g_ref) on 0 … 5 R = {pm(column(jam, 'g'))} "
        f"(the uncontrolled jammed start {pm(column(jam, 'g_start'))}; the lattice route "
        f"{pm(column(lattice, 'g'))}, {g_order} the jammed route's there). It is the contact peak: the "
        f"near-jammed structure has it as a near-delta, g = {pm(column(jam, 'g_peak'), 3)} in bins of R/50, "
        f"where the measured centres (noisy by a few 10⁻² R) give {fmt(jam[0]['g_peak_reference'], 3)} (the "
        f"lattice route {pm(column(lattice, 'g_peak'), 3)}). Beyond the peak (r ≥ 2.1 R) "
        f"{pm(column(jam, 'g_beyond'))} (start {pm(column(jam, 'g_beyond_start'))}), the lattice route "
        f"{pm(column(lattice, 'g_beyond'))}, {fmt(mean(lattice, 'g_beyond') / mean(jam, 'g_beyond'), 2)}× the "
        "jammed route's (whose annealing leaves g(r) as its start had it).",
        f"- **B(h) (reported)**: RMS(B − B_ref) along x, y, z on 0 … 6 R = {pm(column(jam, 'B'), 2)} "
        f"(start {pm(column(jam, 'B_start'), 2)}; lattice route {pm(column(lattice, 'B'), 2)}, "
        f"{fmt(mean(lattice, 'B') / mean(jam, 'B'), 2)}× the jammed route's).",
        f"- **Time**: jammed route {pm(column(jam, 'wall'), 3)} s wall, {pm(column(jam, 'cpu'), 3)} s CPU per run "
        f"(jam and annealing), {fmt(mean(jam, 'cpu') / mean(lattice, 'cpu'), 2)}× the CPU time of the lattice "
        f"route ({pm(column(lattice, 'wall'), 3)} s wall, {pm(column(lattice, 'cpu'), 3)} s CPU), whose "
        f"annealing accepts {fmt(mean(lattice, 'acceptance'), 2)} of its moves in the dense crystal (the jammed "
        f"route {fmt(mean(jam, 'acceptance'), 2)}).",
    ]


def run_rows(runs, floor_mean) -> list:
    rows = []
    for start in STARTS:
        for r in runs[start]:
            rows.append([start, str(r["seed"]), fmt(r["d_start"]), fmt(r["d"]), fmt(r["d"] / r["d_start"]),
                         fmt(r["d"] / floor_mean),
                         fmt(r["g"]), fmt(r["g_beyond"]), fmt(r["B"], 2), fmt(r["q6"], 2), fmt(r["density"], 6),
                         fmt(r["dp"], 2), fmt(r["acceptance"], 2), fmt(r["d0"], 2), f"{r['wall']:.0f}",
                         f"{r['cpu']:.0f}"])
    return rows


def summary_rows(runs, floor_mean) -> list:
    rows = []
    for start in STARTS:
        rs = runs[start]
        rows.append([start, str(len(rs)), pm(column(rs, "d_start")), pm(column(rs, "d")),
                     pm([r["d"] / r["d_start"] for r in rs], 2), pm([r["d"] / floor_mean for r in rs], 2),
                     pm(column(rs, "g")), pm(column(rs, "g_beyond")),
                     pm(column(rs, "B"), 2), pm(column(rs, "q6"), 2), fmt(max(column(rs, "dp")), 2),
                     pm(column(rs, "wall"), 3), pm(column(rs, "cpu"), 3)])
    return rows


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true",
                        help="2 seeds, 200 annealing trials and 100 lattice sweeps per sphere, 1 extra floor start")
    parser.add_argument("--seeds", type=int, default=None, help="seeds 1 … S of both routes (default 5; quick 2)")
    parser.add_argument("--floor-extra", type=int, default=None,
                        help="jammed starts for the noise floor beyond the runs' own (default 5; quick 1)")
    args = parser.parse_args(argv)
    trials, sweeps = (200, 100) if args.quick else (2000, 1000)
    seeds = list(range(1, 1 + (args.seeds or (2 if args.quick else 5))))
    extra = args.floor_extra if args.floor_extra is not None else (1 if args.quick else 5)
    if len(seeds) < 2 or extra < 0:
        parser.error("needs at least 2 seeds and --floor-extra >= 0")
    command = "python benchmarks/finney_reconstruction.py" + (" --quick" if args.quick else "")
    for flag, value in (("--seeds", args.seeds), ("--floor-extra", args.floor_extra)):
        if value is not None:
            command += f" {flag} {value}"
    machine = Machine(command)
    reference = load_ball_reference(finney_packing())
    runs = {start: [] for start in STARTS}
    with tempfile.TemporaryDirectory() as tmp:
        for seed in seeds:
            for start in STARTS:
                runs[start].append(run(reference, start, trials, sweeps, seed, Path(tmp) / f"{start}{seed}"))
                print(f"[{start} seed {seed}] d {runs[start][-1]['d']:.4f}, Q6 {runs[start][-1]['q6']:.3f}, "
                      f"{runs[start][-1]['wall']:.0f} s", flush=True)
    floor_seeds = [FLOOR_SEED + k for k in range(extra)]
    floor = column(runs["jam"], "d_start") + [floor_realisation(reference, seed) for seed in floor_seeds]
    f = spread(floor)
    described = reference.describe()
    floor_rows = [[str(s), "start of the jam run", fmt(v, 4)] for s, v in zip(seeds, column(runs["jam"], "d_start"))]
    floor_rows += [[str(s), "extra jammed start", fmt(v, 4)] for s, v in zip(floor_seeds, floor[len(seeds):])]
    per_run = markdown_table(["start", "seed", "d start", "d final", "d / d start", "d / floor", "RMS g",
                              "RMS g (r ≥ 2.1 R)",
                              "RMS B", "Q6", "p final", "|Δp|", "acceptance", "d0 (R)", "wall (s)", "CPU (s)"],
                             run_rows(runs, f["mean"]))
    summary = markdown_table(["start", "seeds", "d start", "d final", "d / d start", "d / floor", "RMS g",
                              "RMS g (r ≥ 2.1 R)",
                              "RMS B", "Q6", "max |Δp|", "wall (s)", "CPU (s)"], summary_rows(runs, f["mean"]))
    text = "\n".join([
        "# Finney reconstruction: jammed start vs lattice start (the paper's route)", "", machine.line(), "",
        "## Findings", "", *findings(runs, floor, trials), "",
        "## Set-up", "",
        f"Reference: {described['n']} centres of Finney's packing in its fitted ball (radius "
        f"{described['measured_in']['ball_radius']:.3f}), p = {described['density']:.5f}, Q6 = "
        f"{runs['jam'][0]['q6_reference']:.3f}; simulation: a periodic cube of the ball's volume, same count; "
        f"windows {', '.join(dict.fromkeys(s.split(':')[0] for s in described['windows']))} in x, y, z (EMD, "
        f"summed over the six histograms); annealing {trials} trials per sphere, α = 1, for both starts; lattice "
        f"start: {sweeps} Metropolis sweeps first; seeds {seeds[0]} … {seeds[-1]}. Noise floor: the distance of "
        f"{f['n']} independent jammed starts without histogram control (the jam runs' own starts, seeds "
        f"{seeds[0]} … {seeds[-1]}, and {extra} more, seeds {FLOOR_SEED} …): {pm(floor)} (range "
        f"{fmt(f['min'])} … {fmt(f['max'])}); d / floor divides by its mean. RMS g on 0 … {G_RANGE:g} R in "
        f"{G_BINS} bins (minus-sampling in the ball for the reference), and beyond the contact peak, "
        f"r ≥ {2 * CONTACT_END:g} R; RMS B the mean over x, y, z on 0 … 6 R. "
        "Wall and CPU time per run: the whole command (start, annealing, checks, report).", "",
        "## Mean ± standard deviation over the seeds", "", summary, "",
        "## Per seed", "", per_run, "",
        "## Noise floor realisations", "", markdown_table(["seed", "what", "distance"], floor_rows, "llr"), "",
        "Equivalent command of one jam row: `morphopack reconstruct --reference FINNEY --region ball --alpha 1 "
        f"--hmax 6 --steps {trials * reference.n} --seed SEED -o DIR` (`--start auto` picks jam; `--start "
        f"lattice --mc-sweeps {sweeps}` for a lattice row; `--noise-floor` adds one floor realisation, seed + 1), "
        "or `morphopack run finney_dense`.", ""])
    print(text)
    write_text(RESULTS / ("finney_reconstruction_quick.md" if args.quick else "finney_reconstruction.md"), text)


if __name__ == "__main__":
    main()
