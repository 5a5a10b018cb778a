"""Physics validation: the embedded Monte Carlo against Carnahan–Starling.

For each density p and move rule: ``seeds`` independent runs of the embedded
engine from FCC (k³ cells, N = 4k³, periodic), ``equilibration`` sweeps,
then ``samples`` snapshots ``spacing`` sweeps apart (both × ``paper_factor``,
default 10, for the paper rule, whose translations are only R/50 long). The contact value
g(2R⁺) is extrapolated from the pair gaps of all snapshots
(:func:`analysis.pressure.contact_value`, polynomial fit of degree 2 on
gaps < 0.2R), Z = 1 + 4p·g(2R⁺) is compared with
Z_CS = (1 + p + p² − p³)/(1 − p)³.

Statistical error: every seed's snapshots are cut into ``blocks_per_seed``
consecutive blocks; the blocks (seeds × blocks_per_seed of them) are the
independent estimates, σ_g = std/√B, σ_Z = 4p·σ_g. The check passes when
abs(Z/Z_CS − 1) < 2 % and abs(Z − Z_CS) < 3σ_Z.

Finding (see benchmarks/results/convergence.md): the paper's rule with
repeats > 1 (a sphere keeps translating in one direction until the first
rejection) does *not* sample the hard-sphere equilibrium: it piles pairs up
within one step of contact (g(2R⁺) about 2.5× too high at p = 0.30), so its
"pressure" fails the check; with repeats = 1 (a plain symmetric move) and
with Metropolis moves it passes.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from morphopack.packing.errors import InputError
from morphopack.packing.lattice import check_density, fcc_packing

from morphopack.analysis.atomic import atomic_write
from morphopack.analysis.pressure import carnahan_starling, contact_value
from morphopack.workflows.runtime import cluster
from morphopack.workflows.studies.tables import write_csv

#: Tolerance of the check on Z/Z_CS.
RELATIVE_TOLERANCE = 0.02


@dataclass
class PressureSettings:
    """Parameters of one validation (see ``morphopack study pressure --help``)."""

    cells: int = 5
    seeds: int = 4
    first_seed: int = 1
    equilibration: float = 2000.0
    samples: int = 150
    spacing: float = 5.0
    blocks_per_seed: int = 2
    repeats: int = 10
    width: float = 0.2
    bins: int = 40
    degree: int = 2
    paper_factor: float = 10.0

    def validate(self):
        for name in ("cells", "seeds", "samples", "blocks_per_seed", "repeats", "bins"):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= 1):
                raise InputError(f"--{name.replace('_', '-')} must be a positive integer, got {value!r}")
        if self.samples < self.blocks_per_seed:
            raise InputError(f"--samples ({self.samples}) must be at least --blocks-per-seed ({self.blocks_per_seed})")
        if self.seeds * self.blocks_per_seed < 2:
            raise InputError("need at least 2 blocks in all (seeds x blocks-per-seed) for an error bar")
        for name in ("equilibration", "spacing"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise InputError(f"--{name} must be a number >= 0, got {value!r}")


def sample_configurations(density, move, seed, settings: PressureSettings) -> list:
    """Snapshots of one run of the embedded engine (module docstring)."""
    from morphopack.packing.montecarlo import MonteCarlo

    engine = MonteCarlo(fcc_packing(density, settings.cells), move=move, seed=seed, repeats=settings.repeats,
                        tune_sweeps=20 if move == "metropolis" else 0)
    factor = settings.paper_factor if move == "paper" else 1.0
    engine.run(settings.equilibration * factor)
    snapshots = []
    for k in range(settings.samples):
        if k:
            engine.run(settings.spacing * factor)
        snapshots.append(engine.packing)
    return snapshots


def _seed_task(density, move, seed, settings):
    return sample_configurations(density, move, seed, settings)


def pressure_check(density, move="metropolis", settings=None, pool=None) -> dict:
    """Z from the contact value vs Carnahan–Starling at one density.

    Returns
    -------
    dict
        density, move, repeats, n, configurations, blocks, g_contact,
        g_error, Z, Z_error, Z_CS, relative_deviation (Z/Z_CS − 1),
        sigmas ((Z − Z_CS)/σ_Z), passed.
    """
    settings = settings or PressureSettings()
    settings.validate()
    p = check_density(density)
    if pool is None:
        runs = [sample_configurations(*args) for _, args in _seed_tasks(p, move, settings)]
    else:
        runs = cluster.map(pool, _seed_tasks(p, move, settings))
    return _check_from_runs(move, settings, runs)


def _seed_tasks(density, move, settings) -> list:
    """The (function, args) tasks of one check: one run per seed."""
    seeds = range(settings.first_seed, settings.first_seed + settings.seeds)
    return [(_seed_task, (density, move, seed, settings)) for seed in seeds]


def _check_from_runs(move, settings, runs) -> dict:
    """:func:`pressure_check` of the snapshots ``runs`` (one list per seed)."""
    blocks = [list(block) for run in runs
              for block in np.array_split(np.array(run, dtype=object), settings.blocks_per_seed)]
    cv = contact_value(blocks, width=settings.width, bins=settings.bins, degree=settings.degree)
    z_cs = carnahan_starling(cv.density)
    deviation = cv.z / z_cs - 1.0
    sigmas = (cv.z - z_cs) / cv.z_error if cv.z_error > 0 else math.inf
    return {
        "density": cv.density, "move": move, "repeats": settings.repeats if move == "paper" else None,
        "n": runs[0][0].n, "configurations": cv.configurations, "blocks": len(blocks),
        "g_contact": cv.g_contact, "g_error": cv.error, "Z": cv.z, "Z_error": cv.z_error, "Z_CS": z_cs,
        "relative_deviation": deviation, "sigmas": sigmas,
        "passed": bool(abs(deviation) < RELATIVE_TOLERANCE and abs(sigmas) < 3.0),
    }


def pressure_markdown(rows, settings: PressureSettings) -> str:
    """Markdown table of :func:`pressure_check` rows."""
    lines = [
        "# Pressure from the contact value vs Carnahan–Starling",
        "",
        f"Embedded engine, FCC start k = {settings.cells} (N = {4 * settings.cells ** 3}), {settings.seeds} seeds, "
        f"{settings.equilibration:g} sweeps of equilibration, {settings.samples} snapshots {settings.spacing:g} sweeps "
        f"apart per seed (× {settings.paper_factor:g} for the paper rule). g(2R⁺): weighted least-squares fit of a degree-{settings.degree} polynomial to the "
        f"pair-gap histogram on [0, {settings.width:g}R) ({settings.bins} bins), extrapolated to contact. "
        f"Error: std/√B over B = seeds × {settings.blocks_per_seed} consecutive blocks. "
        f"Pass: |Z/Z_CS − 1| < {RELATIVE_TOLERANCE:.0%} and within 3σ.",
        "",
        "| p | move | N | g(2R⁺) ± σ | Z ± σ | Z_CS | Z/Z_CS − 1 | (Z − Z_CS)/σ | pass |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        move = r["move"] + (f" (repeats {r['repeats']})" if r["repeats"] else "")
        lines.append(
            f"| {r['density']:.3f} | {move} | {r['n']} | {r['g_contact']:.4f} ± {r['g_error']:.4f} | "
            f"{r['Z']:.4f} ± {r['Z_error']:.4f} | {r['Z_CS']:.4f} | {r['relative_deviation']:+.2%} | "
            f"{r['sigmas']:+.1f} | {'yes' if r['passed'] else 'NO'} |")
    lines.append("")
    return "\n".join(lines)


def pressure_checks(densities, moves, settings: PressureSettings) -> list:
    """The (move rule, density, settings) of every check of a study, validated; InputError before anything runs."""
    for move in moves:
        if move not in ("metropolis", "paper", "paper1"):
            raise InputError(f"unknown move {move!r}; choose metropolis, paper or paper1")
    settings.validate()
    return [("paper" if move == "paper1" else move, check_density(p),
             dataclasses.replace(settings, repeats=1) if move == "paper1" else settings)
            for move in moves for p in densities]


def pressure_study(densities, moves, settings: PressureSettings, out_dir, jobs=2, scheduler=None) -> str:
    """Pressure checks of every (move, density) in ``jobs`` processes, or on the workers of the Dask
    ``scheduler`` (``tcp://HOST:8786``; :mod:`~morphopack.workflows.runtime.cluster`); writes
    ``pressure.csv`` and ``pressure.md`` into ``out_dir`` and returns the markdown.

    ``moves`` among ``metropolis``, ``paper`` and ``paper1`` (the paper's rule with one trial per pick).
    """
    checks = pressure_checks(densities, moves, settings)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    with cluster.executor(scheduler, jobs) as pool:  # every run of every check at once
        runs = cluster.map(pool, [task for move, p, run_settings in checks
                                  for task in _seed_tasks(p, move, run_settings)])
    rows = [_check_from_runs(move, run_settings, runs[k * settings.seeds:(k + 1) * settings.seeds])
            for k, (move, _, run_settings) in enumerate(checks)]
    columns = list(rows[0])
    write_csv(out / "pressure.csv", columns, [[r[c] for c in columns] for r in rows])
    text = pressure_markdown(rows, settings)
    with atomic_write(out / "pressure.md") as handle:
        handle.write(text)
    return text
