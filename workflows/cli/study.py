"""``morphopack study``: the command line and scene step of the studies (convergence, pressure)."""

from __future__ import annotations

import argparse
from pathlib import Path

from morphopack.packing.errors import InputError
from morphopack.workflows.cli.arguments import add_checkpoint_arguments, checkpoint_interval
from morphopack.workflows.cli.arguments import settings_from_args as settings_from
from morphopack.workflows.studies import verdict as definition
from morphopack.workflows.studies.convergence import (CONVERGENCE_DESCRIPTION, REUSABLE, SETTINGS_FILE,
                                                      ConvergenceStudySettings, read_json, run_convergence_study)
from morphopack.workflows.studies.pressure import PressureSettings, pressure_checks, pressure_study
from morphopack.workflows.studies.tables import parse_densities

HELP = ("Studies: convergence of FCC -> Monte Carlo to the disordered state (paper's Fig. 3); pressure vs "
        "Carnahan-Starling.")
CONVERGENCE = ConvergenceStudySettings(densities=[0.5])
#: Entries of each study's output folder kept when it fails (the rest is rolled back): its finished work.
KEPT_ON_FAILURE = {"convergence": REUSABLE, "pressure": ()}
PRESSURE = PressureSettings()


def add_arguments(parser) -> None:
    """Sub-studies of ``morphopack study``."""
    sub = parser.add_subparsers(dest="study", required=True, metavar="STUDY")
    conv = sub.add_parser("convergence", help="FCC -> MC convergence to the disordered state vs sweeps (Fig. 3)",
                          description=CONVERGENCE_DESCRIPTION, formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    conv.add_argument("--densities", default="0.20,0.25,...,0.60",
                      help="volume fractions p, comma separated; 'a,b,...,c' counts from a to c in steps b - a")
    conv.add_argument("--seeds", type=int, default=CONVERGENCE.seeds, help="seeds per (density, move): first-seed, first-seed + 1, ...")
    conv.add_argument("--first-seed", type=int, default=CONVERGENCE.first_seed, help="first Monte Carlo seed")
    conv.add_argument("--cells", "-k", type=int, default=CONVERGENCE.cells, help="FCC cells per edge k, N = 4 k^3 (7 -> 1372, 10 -> 4000)")
    conv.add_argument("--sweeps", type=float, default=CONVERGENCE.sweeps, help="largest number of sweeps per run (1 sweep = N trial moves)")
    conv.add_argument("--track-every", type=float, default=CONVERGENCE.track_every, metavar="K", help="record C_c and Q6 every K sweeps")
    conv.add_argument("--track-per-decade", type=int, default=CONVERGENCE.track_per_decade, metavar="M",
                      help="also record at M geometric marks per decade of sweeps (0: none)")
    conv.add_argument("--move", default="paper", help="move rule(s): paper, metropolis, or paper,metropolis")
    conv.add_argument("--jobs", "-j", type=int, default=CONVERGENCE.jobs, help="worker processes (independent runs in parallel)")
    add_scheduler_argument(conv)
    conv.add_argument("--reference-seeds", type=int, default=CONVERGENCE.reference_seeds, help="independent disordered reference fluids per density")
    conv.add_argument("--reference-samples", type=int, default=CONVERGENCE.reference_samples, help="snapshots per reference fluid")
    conv.add_argument("--reference-equilibration", type=float, default=CONVERGENCE.reference_equilibration,
                      help="sweeps of the reference fluid (studied move rule) before its first snapshot")
    conv.add_argument("--reference-spacing", type=float, default=CONVERGENCE.reference_spacing, help="sweeps between reference snapshots")
    conv.add_argument("--early-stop", type=float, default=CONVERGENCE.early_stop,
                      help="stop a run at F x its convergence sweep (0: always run --sweeps)")
    conv.add_argument("--window", type=int, default=definition.WINDOW,
                      help="consecutive qualifying records that define convergence")
    conv.add_argument("--no-progress", action="store_true", help="no progress bars on stderr")
    conv.add_argument("-o", "--output", type=Path, default=None, help="output folder (required unless --resume)")
    add_checkpoint_arguments(conv, "each run (runs/<run>.checkpoint.npz); finished runs are reused anyway")
    conv.set_defaults(study_handler=_run_convergence, study_check=_check_convergence)

    pres = sub.add_parser("pressure", help="Z = 1 + 4 p g(2R+) from the embedded engine vs Carnahan-Starling",
                          formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    add_pressure_arguments(pres)
    pres.set_defaults(study_handler=run_pressure, study_check=_check_pressure)


def settings_from_args(args) -> ConvergenceStudySettings:
    moves = [m.strip() for m in args.move.split(",") if m.strip()]
    return ConvergenceStudySettings(
        densities=parse_densities(args.densities), seeds=args.seeds, first_seed=args.first_seed, cells=args.cells,
        sweeps=args.sweeps, track_every=args.track_every, track_per_decade=args.track_per_decade or None,
        moves=moves, jobs=args.jobs, reference_seeds=args.reference_seeds, reference_samples=args.reference_samples,
        reference_equilibration=args.reference_equilibration, reference_spacing=args.reference_spacing,
        early_stop=args.early_stop, window=args.window, checkpoint_every=checkpoint_interval(args),
    )


def _check_convergence(args) -> ConvergenceStudySettings:
    """The study's settings (from the command line, or those of --resume DIR), validated before anything runs."""
    if args.resume is not None:
        saved = read_json(Path(args.resume) / SETTINGS_FILE)
        if not isinstance(saved, dict):
            raise InputError(f"--resume {args.resume}: no study settings {SETTINGS_FILE} in it")
        try:
            settings = ConvergenceStudySettings(**{**saved, "checkpoint_every": checkpoint_interval(args)})
        except TypeError as error:
            raise InputError(f"--resume {args.resume}: {SETTINGS_FILE} is not a study's settings ({error})") from None
        args.output = args.resume
    elif args.output is None:
        raise InputError("the following arguments are required: -o/--output (or --resume DIR)")
    else:
        settings = settings_from_args(args)
    settings.validate()
    return settings


def _run_convergence(args) -> int:
    settings = _check_convergence(args)
    run_convergence_study(settings, args.output, progress=not args.no_progress, scheduler=args.scheduler)
    print((Path(args.output) / "summary.md").read_text(encoding="utf-8"))
    return 0


def run(args) -> int:
    """Command-line handler: dispatch to the chosen study."""
    return args.study_handler(args)


def scene_settings(options, out) -> ConvergenceStudySettings:
    """The validated settings of a ``[study]`` table (checked before any step of the scene runs)."""
    options = dict(options)
    densities = options.pop("densities", None)
    if densities is None:
        raise InputError("[study] needs densities = [...]")
    if isinstance(densities, str):
        densities = parse_densities(densities)
    moves = options.pop("move", options.pop("moves", ["paper"]))
    moves = [moves] if isinstance(moves, str) else list(moves)
    settings = ConvergenceStudySettings(densities=[float(p) for p in densities], moves=moves, **options)
    settings.validate()
    return settings


def scene_step(options, out, progress):
    """Scene step ``study``: the keys of ``morphopack study convergence`` (lists for densities and moves)."""
    result = run_convergence_study(scene_settings(options, out), out, progress=progress)
    converged = sum(1 for row in result["summary"] if "median_sweeps" in row)
    return f"convergence study: {converged}/{len(result['summary'])} (density, move) converged -> {out / 'summary.md'}"


def scene_keys() -> set:
    """Keys allowed in a scene's [study] table."""
    return ({f for f in ConvergenceStudySettings.__dataclass_fields__} - {"moves"}) | {"move", "moves"}


def add_scheduler_argument(parser) -> None:
    """``--scheduler ADDRESS``: the independent runs on a Dask cluster instead of --jobs local processes."""
    parser.add_argument("--scheduler", default=None, metavar="ADDRESS",
                        help="run on the workers of this Dask scheduler (tcp://HOST:8786) instead of --jobs local "
                        "processes; the output folder must be on a file system every worker sees at the same path")


def add_pressure_arguments(parser) -> None:
    """Options of ``morphopack study pressure``."""
    parser.add_argument("--densities", default="0.30,0.45", help="volume fractions p, comma separated")
    parser.add_argument("--move", default="metropolis",
                        help="move rule(s): metropolis, paper, paper1 (paper with repeats 1), comma separated")
    parser.add_argument("--cells", "-k", type=int, default=PRESSURE.cells, help="FCC cells per edge k (N = 4 k^3)")
    parser.add_argument("--seeds", type=int, default=PRESSURE.seeds, help="independent runs per (density, move)")
    parser.add_argument("--first-seed", type=int, default=PRESSURE.first_seed, help="first seed")
    parser.add_argument("--equilibration", type=float, default=PRESSURE.equilibration, help="sweeps before the first snapshot")
    parser.add_argument("--samples", type=int, default=PRESSURE.samples, help="snapshots per run")
    parser.add_argument("--spacing", type=float, default=PRESSURE.spacing, help="sweeps between snapshots")
    parser.add_argument("--blocks-per-seed", type=int, default=PRESSURE.blocks_per_seed, help="consecutive blocks per run for the error bar")
    parser.add_argument("--repeats", type=int, default=PRESSURE.repeats, help="paper rule: trials per random pick")
    parser.add_argument("--width", type=float, default=PRESSURE.width, help="fit window in gap r - 2R (units of R)")
    parser.add_argument("--paper-factor", type=float, default=PRESSURE.paper_factor,
                        help="paper rule: equilibration and spacing multiplied by this (its steps are R/50)")
    parser.add_argument("--jobs", "-j", type=int, default=2, help="worker processes")
    add_scheduler_argument(parser)
    parser.add_argument("-o", "--output", required=True, type=Path, help="output folder: pressure.csv, pressure.md")


def _pressure_inputs(args):
    return (parse_densities(args.densities), [m.strip() for m in args.move.split(",") if m.strip()],
            settings_from(PressureSettings, args))


def _check_pressure(args) -> list:
    """The checks of ``morphopack study pressure``, validated before anything runs."""
    return pressure_checks(*_pressure_inputs(args))


def run_pressure(args) -> int:
    """Command-line handler of ``morphopack study pressure``."""
    print(pressure_study(*_pressure_inputs(args), args.output, jobs=args.jobs, scheduler=args.scheduler))
    return 0


def check(args):
    """What the chosen study checks before it runs anything (its settings), for tests of the command line."""
    return args.study_check(args)
