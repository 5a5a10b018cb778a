"""Convergence study (paper's Fig. 3) for both move rules, and the pressure check.

Runs ``morphopack study convergence`` with the paper's rule (the baseline)
and with Metropolis moves into one folder, then ``study pressure``
(Z = 1 + 4p·g(2R⁺) vs Carnahan–Starling) for Metropolis, the paper's rule
with repeats 1 and with repeats 10. The comparison per density is the ratio
of CPU seconds to converge, paper / metropolis, measured in the same run.

    python benchmarks/convergence_study.py            # full: p = 0.20 … 0.60, 3 seeds, N = 1372
    python benchmarks/convergence_study.py --quick    # p = 0.30, 0.45, 0.55, 1 seed, N = 256

Runs already in the output folder with the same settings are reused, so an
interrupted study resumes. The markdown report is printed and written to
benchmarks/results/convergence.md (convergence_quick.md with --quick), with
the PNGs beside it.
"""

from __future__ import annotations

import argparse
import datetime
import os
import platform
import shutil
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from morphopack.analysis.atomic import atomic_write
from morphopack.workflows.studies.convergence import ConvergenceStudySettings, run_convergence_study
from morphopack.workflows.studies.pressure import PressureSettings, pressure_check, pressure_markdown
from morphopack.workflows.studies.tables import parse_densities

RESULTS = Path(__file__).resolve().parent / "results"

FULL = dict(densities=[0.20, 0.25, 0.30, 0.35, 0.40, 0.45, 0.50, 0.55, 0.60], seeds=3, cells=7, sweeps=100_000,
            track_per_decade=4, moves=["paper", "metropolis"], reference_seeds=3, reference_samples=6,
            reference_equilibration=2000, reference_spacing=1000)
QUICK = dict(densities=[0.30, 0.45, 0.55], seeds=1, cells=4, sweeps=20_000, track_per_decade=4,
             moves=["paper", "metropolis"], reference_seeds=2, reference_samples=6, reference_equilibration=1000,
             reference_spacing=500)
PRESSURE_FULL = dict(cells=5, seeds=4, equilibration=2000, samples=150, spacing=5, blocks_per_seed=2)
PRESSURE_QUICK = dict(cells=5, seeds=2, equilibration=2000, samples=150, spacing=5, blocks_per_seed=4)


def parse_args(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="3 densities, 1 seed, N = 256 (a few minutes)")
    parser.add_argument("--output", type=Path, default=None,
                        help="study folder (default out/convergence_study[_quick]); reused when settings match")
    parser.add_argument("--jobs", type=int, default=2, help="worker processes")
    parser.add_argument("--no-pressure", action="store_true", help="skip the Carnahan-Starling check")
    parser.add_argument("--paper-factor", type=float, default=100.0,
                        help="pressure check: paper-rule equilibration and spacing multiplied by this")
    parser.add_argument("--cells", type=int, default=None,
                        help="FCC cells per edge (N = 4·cells³; default 7, N = 1372); another size writes "
                             "convergence_nN.md")
    parser.add_argument("--seeds", type=int, default=None, help="seeds per density and move rule (default 3)")
    parser.add_argument("--sweeps", type=int, default=None,
                        help="sweeps (trial moves per sphere) per run at most (default 100000)")
    parser.add_argument("--densities", type=parse_densities, default=None,
                        help="volume fractions, comma separated or 'a,b,...,c' (default 0.20,0.25,...,0.60)")
    parser.add_argument("--moves", type=lambda text: text.split(","), default=None,
                        help="move rules, comma separated (default paper,metropolis)")
    return parser.parse_args(argv)


def _shown(arguments) -> list:
    """The command-line arguments with the study folder written as DIR (no machine path in the results)."""
    shown = list(arguments)
    for k, word in enumerate(shown[:-1]):
        if word == "--output":
            shown[k + 1] = "DIR"
    return [("--output=DIR" if word.startswith("--output=") else word) for word in shown]


def study_settings(args) -> tuple:
    """The study's settings from the preset and the size options, and the results-file suffix."""
    preset = dict(QUICK if args.quick else FULL)
    preset.update({key: value for key, value in (("cells", args.cells), ("seeds", args.seeds),
                                                  ("sweeps", args.sweeps), ("densities", args.densities),
                                                  ("moves", args.moves)) if value is not None})
    suffix = "_quick" if args.quick else ""
    if preset["cells"] != (QUICK if args.quick else FULL)["cells"]:
        suffix += f"_n{4 * preset['cells'] ** 3}"
    return ConvergenceStudySettings(**preset, jobs=args.jobs), suffix


def command_line(settings: ConvergenceStudySettings, out) -> str:
    return (f"morphopack study convergence --densities {','.join(f'{p:.2f}' for p in settings.densities)} "
            f"--seeds {settings.seeds} --cells {settings.cells} --sweeps {settings.sweeps:g} "
            f"--track-per-decade {settings.track_per_decade} --move {','.join(settings.moves)} "
            f"--reference-seeds {settings.reference_seeds} --reference-samples {settings.reference_samples} "
            f"--reference-equilibration {settings.reference_equilibration:g} "
            f"--reference-spacing {settings.reference_spacing:g} --jobs {settings.jobs} -o DIR")


def pressure_rows_for(args, base) -> list:
    """Pressure checks at p = 0.30, 0.45: Metropolis, paper with repeats 1 and 10 (seeds on a pool)."""
    rows = []
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        for move, repeats in (("metropolis", 10), ("paper", 1), ("paper", 10)):
            settings_p = PressureSettings(repeats=repeats, paper_factor=args.paper_factor, **base)
            for p in (0.30, 0.45):
                rows.append(pressure_check(p, move, settings_p, pool))
    return rows


def findings(summary, pressure_rows) -> list:
    """Short conclusions computed from the tables."""
    by = {(r["density"], r["move"]): r for r in summary}
    densities = sorted({r["density"] for r in summary})
    both = [(p, by[(p, "paper")]["median_cpu_s"] / by[(p, "metropolis")]["median_cpu_s"]) for p in densities
            if "median_cpu_s" in by.get((p, "paper"), {}) and "median_cpu_s" in by.get((p, "metropolis"), {})]
    lines = ["## Findings", ""]
    if both:
        ratios = [r for _, r in both]
        lines.append(f"* Where both rules converge (p = {both[0][0]:.2f} … {both[-1][0]:.2f}), Metropolis needs "
                     f"{min(ratios):.1f}–{max(ratios):.1f}× less CPU time than the paper's rule (median over seeds).")
    for move in ("paper", "metropolis"):
        never = [p for p in densities if (p, move) in by and "median_sweeps" not in by[(p, move)]]
        if never:
            q6 = ", ".join(f"{by[(p, move)]['final_Q6']:.2f}" for p in never)
            lines.append(f"* `{move}`: no convergence at p = {', '.join(f'{p:.2f}' for p in never)}; final Q6 = "
                         f"{q6} (FCC 0.575, reference fluid < 0.05): the crystal persists.")
    for p in densities:
        a, b = by.get((p, "paper"), {}), by.get((p, "metropolis"), {})
        if "median_sweeps" in a and b and "median_sweeps" not in b:
            lines.append(f"* p = {p:.2f}: the paper's rule melts the FCC start ({a['converged']}/{a['seeds']} seeds) "
                         f"but Metropolis does not (Q6 = {b['final_Q6']:.2f} after the full run). p = {p:.2f} lies in "
                         "the fluid–solid coexistence range 0.494–0.545, where a defect-free crystal is metastable "
                         "under equilibrium dynamics; the paper's rule (repeats 10) is not an equilibrium sampler "
                         "(see the pressure check), so its melting there says nothing about the equilibrium state.")
    for r in pressure_rows:
        name = r["move"] + (f" (repeats {r['repeats']})" if r["repeats"] else "")
        lines.append(f"* Pressure, {name}, p = {r['density']:.2f}: Z/Z_CS − 1 = {r['relative_deviation']:+.2%} "
                     f"({r['sigmas']:+.1f}σ) — {'passes' if r['passed'] else 'fails'} the 2 % / 3σ check.")
    lines.append("")
    return lines


def main(argv=None) -> int:
    args = parse_args(argv)
    settings, suffix = study_settings(args)
    out = args.output or Path("out") / f"convergence_study{suffix}"
    began = time.perf_counter()
    load_before = os.getloadavg()
    study = run_convergence_study(settings, out, progress=True)
    study_wall = time.perf_counter() - began
    sections = [
        f"# Convergence study and pressure check{' (quick)' if args.quick else ''}",
        "",
        f"Generated by `python benchmarks/{' '.join([Path(sys.argv[0]).name] + _shown(sys.argv[1:]))}` on "
        f"{datetime.date.today().isoformat()}, {platform.machine()}, {os.cpu_count()} cores, Python "
        f"{platform.python_version()}. Timings come from the per-run records in the study folder's `runs/` (made when each run "
        f"ran; this call took {study_wall:.0f} s wall, load average {load_before[0]:.1f} → "
        f"{os.getloadavg()[0]:.1f}). When the cores are shared with other processes (see `loadavg` in the records), "
        f"wall seconds are inflated; CPU seconds are the cost on an idle core and are what the comparison uses.",
        "",
        "Equivalent command:",
        "",
        "```",
        command_line(settings, out),
        "```",
        "",
    ]
    pressure_rows = [] if args.no_pressure else pressure_rows_for(args, PRESSURE_QUICK if args.quick else PRESSURE_FULL)
    sections += findings(study["summary"], pressure_rows)
    summary = (Path(out) / "summary.md").read_text(encoding="utf-8").split("\n", 1)[1]
    sections.append("## Convergence of FCC → Monte Carlo to the disordered state")
    sections.append(summary.replace("\n## ", "\n### ").replace("\n# ", "\n## "))
    for name in ("convergence.png", "q6.png", "sweeps_to_converge.png"):
        target = RESULTS / f"convergence{suffix}_{name}"
        shutil.copyfile(Path(out) / name, target)
        sections.append(f"![{name}]({target.name})")
    sections.append("")
    if pressure_rows:
        base = PRESSURE_QUICK if args.quick else PRESSURE_FULL
        sections.append(pressure_markdown(pressure_rows, PressureSettings(paper_factor=args.paper_factor, **base))
                        .replace("# Pressure", "## Pressure"))
    text = "\n".join(sections) + "\n"
    with atomic_write(RESULTS / f"convergence{suffix}.md") as handle:
        handle.write(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
