"""Reconstruction of a dense real reference: Finney's packing from a jammed start against the lattice route.

The reference is Finney's measured random close packing (bundled data) in its
fitted ball (``--region ball``: 3444 centres, p = 0.6386); the simulation is
a periodic cube of the ball's volume with the same count. Two starts, the
same annealing (translations under histogram control, the same trials):

* ``jam`` (what ``--start auto`` picks above p = 0.48): a random packing of
  the jamming generator brought exactly to p; annealing range from its gaps;
* ``lattice`` (the old route, the baseline of the time ratio): lattice
  implantation and Metropolis translations, which keep the crystal at this
  density.

Figures (``workflows.pipelines.reconstruction_goals``): histogram distance
(EMD summed over 4x4x8@2 and 4x4x16@2 in x, y, z) against the noise floor
(an independent start of the same kind, seed + 1), RMS of g − g_ref on
0 … 5 R, RMS of B − B_ref along x, y, z (mean) on 0 … 6 R, Q6, density.

    flock /tmp/morphopack-bench.lock python benchmarks/finney_reconstruction.py [--quick]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _report import RESULTS, Machine, fmt, markdown_table, write_text  # noqa: E402

from morphopack.workflows.pipelines.dense_reference import load_ball_reference  # noqa: E402
from morphopack.workflows.pipelines.reconstruct import ReconstructSettings, reconstruct  # noqa: E402
from morphopack.workflows.runtime.datasets import finney_packing  # noqa: E402


def run(reference, start, trials, sweeps, seed, folder):
    """One reconstruction of the Finney ball (``trials`` annealing trials per sphere); its run record."""
    settings = ReconstructSettings(reference=str(finney_packing()), region="ball", start=start, noise_floor=True,
                                   steps=trials * reference.n, alpha=1.0, hmax=6.0, seed=seed, mc_sweeps=sweeps)
    return reconstruct(settings, folder, progress=False, reference=reference, checkpoint_every=None)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="200 annealing trials and 100 lattice sweeps per sphere")
    parser.add_argument("--seed", type=int, default=1, help="seed of both runs")
    args = parser.parse_args(argv)
    trials, sweeps = (200, 100) if args.quick else (2000, 1000)
    command = "python benchmarks/finney_reconstruction.py" + (" --quick" if args.quick else "")
    machine = Machine(command)
    reference = load_ball_reference(finney_packing())
    records = {}
    with tempfile.TemporaryDirectory() as tmp:
        for start in ("lattice", "jam"):
            records[start] = run(reference, start, trials, sweeps, args.seed, Path(tmp) / start)
    base = records["lattice"]["wall_time_s"]
    rows = []
    for start, r in records.items():
        g = r["goals"]
        floor = g["noise_floor"]
        rows.append([start, fmt(r["start"]["density"], 5), fmt(r["start"]["distance"]), fmt(g["distance"]),
                     fmt(floor), fmt(g["distance"] / floor if floor else None), fmt(g["g"]["rms"]),
                     fmt(g["B_rms"]), fmt(g["q6"]), fmt(g["density_simulation"], 5),
                     fmt(g["density_difference"], 2), fmt(r["annealing"]["acceptance"]),
                     fmt(r["annealing"]["d0"]), f"{r['wall_time_s']:.0f}", f"{r['wall_time_s'] / base:.2f}"])
    jam = records["jam"]["goals"]
    described = records["jam"]["reference"]
    table = markdown_table(["start", "p start", "d start", "d final", "noise floor", "d / floor", "RMS g",
                            "RMS B", "Q6", "p final", "|Δp|", "acceptance", "d0 (R)", "wall (s)",
                            "wall / lattice"], rows)
    verdict = [f"- histogram distance {jam['distance']:.3f} against the noise floor {jam['noise_floor']:.3f} "
               f"({'at or below' if jam['reached']['distance_at_or_below_noise_floor'] else 'above'} it)",
               f"- Q6 = {jam['q6']:.3f} (goal ≤ 0.05; the lattice route {records['lattice']['goals']['q6']:.3f})",
               f"- density {jam['density_simulation']:.5f} against the reference's {jam['density_reference']:.5f} "
               f"(|Δp| = {jam['density_difference']:.1e}, goal ≤ 0.005)",
               f"- RMS(g − g_ref) = {jam['g']['rms']:.3f} on 0 … {jam['g']['r_max']:.3g} R (lattice route "
               f"{records['lattice']['goals']['g']['rms']:.3f}); RMS(B − B_ref) = {jam['B_rms']:.4f} (lattice "
               f"route {records['lattice']['goals']['B_rms']:.4f})"]
    text = "\n".join([
        "# Finney reconstruction: jammed start vs lattice start", "", machine.line(), "",
        f"Reference: {described['n']} centres of Finney's packing in its fitted ball (radius "
        f"{described['measured_in']['ball_radius']:.3f}), p = {described['density']:.5f}; simulation: a periodic "
        f"cube of the ball's volume, same count; windows {', '.join(dict.fromkeys(described['windows']))} "
        f"in x, y, z (EMD); annealing {trials} trials per sphere, α = 1; lattice start: {sweeps} Metropolis sweeps; "
        f"seed {args.seed}; noise floor: an independent start of the same kind (seed {args.seed + 1}).", "",
        table, "", "Jammed start:", "", *verdict, "",
        "Equivalent command: `morphopack reconstruct --reference FINNEY --region ball --noise-floor --alpha 1 "
        f"--hmax 6 --steps {trials * reference.n} --seed {args.seed} -o DIR` (`--start auto` picks jam), or "
        "`morphopack run finney_dense`.", ""])
    print(text)
    write_text(RESULTS / ("finney_reconstruction_quick.md" if args.quick else "finney_reconstruction.md"), text)


if __name__ == "__main__":
    main()
