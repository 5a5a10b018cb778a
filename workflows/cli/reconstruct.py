"""``morphopack reconstruct``: the command line and scene step of the reconstruction under histogram control."""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

from morphopack.analysis.histogram_distances import METRICS
from morphopack.packing.errors import InputError
from morphopack.workflows.cli.arguments import (add_checkpoint_arguments, add_image_arguments,
                                                add_segmentation_arguments, checkpoint_interval)
from morphopack.workflows.cli.arguments import settings_from_args as settings_from
from morphopack.workflows.pipelines.options import field_names, from_dict, from_mapping
from morphopack.workflows.pipelines.two_point_control import CONTROLS
from morphopack.workflows.pipelines.reconstruct import (BOXES, ENGINES, MC_MOVES, RADII, ReconstructSettings,
                                                        aggregate_reference, reconstruct)
from morphopack.workflows.pipelines.reconstruction_start import LATTICE_LIMIT, STARTS
from morphopack.workflows.runtime import checkpoint
from morphopack.workflows.runtime.datasets import expand_datasets
from morphopack.workflows.runtime.guards import check_reference
from morphopack.workflows.runtime.package_data import expand_data

HELP = ("Reconstruct a hard-sphere structure from a reference (packing, 3D image or histogram JSON) under "
        "histogram control: implantation, random translations, optional gap generation, annealing; report.")
DEFAULTS = ReconstructSettings(reference="")


def add_arguments(parser) -> None:
    """Options of ``morphopack reconstruct`` (lengths in the reference's units)."""
    parser.add_argument("--reference", default=None,
                        help="reference: packing file (.txt .npz .vtu .data .dump .csv), 3D image (.tif, folder, "
                        ".raw, .npy, .vti; segmented into grains), histogram specification (.json), or FINNEY (the "
                        "bundled Finney packing)")
    parser.add_argument("-o", "--output", type=Path, default=None,
                        help="output folder: packing.txt, packing.vtu, start.txt, run.json, report.md, PNGs, "
                        "metrics.json, reference_histograms.json (--reference and -o are required unless --resume)")
    add_checkpoint_arguments(parser, "the random translations and the annealing")
    g = parser.add_argument_group("reference and size")
    g.add_argument("--windows", default=DEFAULTS.windows, metavar="SPEC",
                   help="window shapes and grid steps AxBxC@S,...; each in orientations x, y, z "
                   "(default 4Rx4Rx8R@2R,4Rx4Rx16R@2R, R the mean radius)")
    g.add_argument("--region", default=None, metavar="X0,Y0,Z0,X1,Y1,Z1|ball",
                   help="use only this box of the reference (windows fully inside, no wrapping), e.g. the interior "
                   "of measured data; it becomes the simulation box. ball: the ball the data fill (fitted; windows "
                   "wholly inside it); the simulation box is then a periodic cube of the ball's volume")
    g.add_argument("--box", default=DEFAULTS.box, choices=BOXES,
                   help="simulation box: the reference box (or region) with its periodicity, or the same box "
                   "periodic on every axis")
    g.add_argument("--density", type=float, default=DEFAULTS.density,
                   help="target volume fraction (default: the reference's; sets N from the mean sphere volume)")
    g.add_argument("--n", type=int, default=DEFAULTS.n, help="number of spheres (default: the reference's, or from --density)")
    g.add_argument("--radii", default=DEFAULTS.radii, choices=RADII,
                   help="radii: drawn from the reference granulometry (stratified quantiles), or all equal to "
                   "its mean")
    g.add_argument("--radii-from", default=DEFAULTS.radii_from, metavar="FILE",
                   help="draw the radii from this granulometry instead: a packing file (its radii) or a text file "
                   "of radii, one per line")
    g.add_argument("--metric", default=DEFAULTS.metric, choices=METRICS,
                   help="histogram distance, summed over shapes and orientations (emd: earth mover's)")
    g = parser.add_argument_group("start and gap generation")
    g.add_argument("--start", default=DEFAULTS.start, choices=STARTS,
                   help=f"start: lattice + random translations, a random packing of the jamming generator at the "
                   f"start density, or auto: jam above p = {LATTICE_LIMIT:g} (where translations from a lattice "
                   f"keep the crystal), else lattice")
    g.add_argument("--noise-floor", action="store_true",
                   help="also measure the noise floor: the histogram distance of an independent start (seed + 1) "
                   "to the reference (run.json and report.md, goals)")
    g.add_argument("--mc-sweeps", type=float, default=DEFAULTS.mc_sweeps,
                   help="random translations after the lattice implantation (sweeps of N trial moves; 1000 melt "
                   "the lattice up to p = 0.46)")
    g.add_argument("--mc-move", default=DEFAULTS.mc_move, choices=MC_MOVES,
                   help="move rule of those translations (metropolis samples the hard-sphere fluid)")
    g.add_argument("--gap-from", type=float, default=DEFAULTS.gap_from, metavar="D_SIM",
                   help="gap generation: start at the volume fraction D_SIM > the reference's, then delete spheres "
                   "while the histogram distance decreases until the reference count")
    g.add_argument("--deletion-rule", default="decrease", choices=("decrease", "not-increase"),
                   help="gap generation: delete when the distance decreases (paper) or does not increase")
    g = parser.add_argument_group("annealing: d(i) = d0 exp(-alpha i / N)")
    g.add_argument("--steps", type=int, default=DEFAULTS.steps, help="N, trials of the schedule (default 100 per sphere; the paper used 25)")
    g.add_argument("--d0", type=float, default=DEFAULTS.d0, help="initial range (default R, the mean radius)")
    g.add_argument("--alpha", type=float, default=DEFAULTS.alpha, help="decay rate (default 2: the range ends at d0 exp(-2) = 0.14 R)")
    g.add_argument("--strict", action="store_true",
                   help="accept a move only if the distance decreases (paper); default: if it does not increase")
    g.add_argument("--epsilon", type=float, default=DEFAULTS.epsilon, help="stop when the distance is at most this")
    g.add_argument("--control", default=DEFAULTS.control, choices=CONTROLS,
                   help="what judges a move: the histogram distance (paper), or that plus W times the distance "
                   "between the reference and simulated B(h) along x, y, z on the report's lags (embedded engine)")
    g.add_argument("--two-point-weight", type=float, default=DEFAULTS.two_point_weight, metavar="W",
                   help="weight W of the two-point distance (RMS of B - B_ref per axis, summed, in units of "
                   "p(1-p)) against the histogram distance")
    g.add_argument("--two-point-stride", type=int, default=DEFAULTS.two_point_stride, metavar="S",
                   help="two-point control at every S-th lag of the report (step S R/10): fewer lens volumes per "
                   "trial, the same neighbour search")
    g.add_argument("--engine", default=DEFAULTS.engine, choices=ENGINES,
                   help="annealing in this process, or as a PyRunner engine inside YADE (same kernel, same result)")
    g.add_argument("--steps-per-call", type=int, default=DEFAULTS.steps_per_call, help="yade: trials per PyRunner call")
    g = parser.add_argument_group("report")
    g.add_argument("--no-report", action="store_true", help="skip the validation report")
    g.add_argument("--twopoint-region", default=DEFAULTS.twopoint_region, choices=("box", "ball"),
                   help="non-periodic reference: region of the minus-sampling for B(h) (ball for data in a ball)")
    g.add_argument("--hmax", type=float, default=DEFAULTS.hmax, help="largest lag of B(h) (default 10 R)")
    parser.add_argument("--seed", type=int, default=DEFAULTS.seed, help="seed of every random choice (same seed, same result)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars on stderr")
    add_image_arguments(parser)
    add_segmentation_arguments(parser)


def settings_from_args(args) -> ReconstructSettings:
    """ReconstructSettings from parsed arguments."""
    region = None
    if args.region == "ball":
        region = "ball"
    elif args.region is not None:
        try:
            region = [float(v) for v in args.region.split(",")]
        except ValueError:
            region = None
        if region is None or len(region) != 6:
            raise InputError(f"--region needs 6 comma-separated numbers x0,y0,z0,x1,y1,z1 or ball, "
                             f"got {args.region!r}")
    return settings_from(ReconstructSettings, args, region=region, deletion_strict=args.deletion_rule == "decrease",
                         report=not args.no_report)


def summary_line(record, out) -> str:
    """One line: count, density, distances, acceptance, time."""
    a = record["annealing"]
    parts = [f"{record['final']['n']} spheres, p = {record['final']['density']:.4f}",
             f"distance {record['start']['distance']:.4g}"]
    if "deletion" in record:
        parts[-1] += f" -> {record['deletion']['distance']:.4g} (deletion)"
    parts[-1] += f" -> {record['final']['distance']:.4g}"
    parts.append(f"acceptance {a['acceptance']:.3f}, {a['trial_moves']} trials in {a['wall_time_s']:.2f} s")
    return ", ".join(parts) + f" -> {out}"


def run(args) -> int:
    """Command-line handler."""
    every = checkpoint_interval(args)
    if args.resume is not None:
        if args.reference is not None or (args.output is not None and args.output.resolve() != args.resume.resolve()):
            raise InputError(f"--resume {args.resume} continues that run with its own settings; drop --reference/-o")
        state = checkpoint.load_checkpoint(args.resume, "reconstruct")
        settings = from_dict(ReconstructSettings, state["settings"])
        record = reconstruct(settings, args.resume, progress=not args.no_progress, checkpoint_every=every,
                             resume=state)
        print(summary_line(record, args.resume))
        return 0
    if args.reference is None or args.output is None:
        raise InputError("the following arguments are required: --reference, -o/--output (or --resume DIR)")
    settings = settings_from_args(args)
    check_reference(settings.reference, settings.structure)
    record = reconstruct(settings, args.output, progress=not args.no_progress, checkpoint_every=every)
    print(summary_line(record, args.output))
    return 0


# ---------------------------------------------------------------------- scene step
def scene_keys() -> set:
    """Keys of a ``[reconstruct]`` scene table: the settings, ``output``, ``runs``, ``aggregates``."""
    return field_names(ReconstructSettings) | {"output", "runs", "aggregates"}


def scene_settings(options, out):
    """(base options, [(settings, output folder)] of each run) of a ``[reconstruct]`` table, validated.

    Checked before any step of the scene runs; the reference's memory guard
    runs when the step does (its reference may be made by an earlier step).
    """
    base = dict(options)
    runs = base.pop("runs", None) or [{}]
    aggregates = base.pop("aggregates", None)
    sub = base.pop("output", "reconstruct")
    base["reference"] = expand_datasets(expand_data(str(base.get("reference", "{output}/packing.txt"))
                                                    .replace("{output}", str(out))))
    planned = []
    for extra in runs:
        opts = {**base, **extra}
        target = out / opts.pop("output", sub)
        bad = set(opts) - field_names(ReconstructSettings)
        if bad:
            raise InputError(f"[reconstruct] runs: unknown keys {sorted(bad)}")
        if aggregates is not None and ({"reference", "windows", "region"} & set(extra)):
            raise InputError("[reconstruct] runs may not change reference, windows or region of an aggregates reference")
        opts["reference"] = expand_datasets(expand_data(str(opts["reference"]).replace("{output}", str(out))))
        settings = from_mapping(ReconstructSettings, opts)
        settings.validate()
        planned.append((settings, target))
    return base, planned


def scene_step(options, out, progress):
    """Scene step ``reconstruct``.

    Keys are the settings (``reference`` may contain ``{output}``, the
    scene's output folder, ``{data}``, the bundled data, and
    ``{dataset:NAME/FILE}``, a fetched data set such as
    ``{dataset:concrete/neutron}``; relative paths
    are relative to the current folder), ``output`` (subfolder of the scene's output, default
    ``reconstruct``), and optionally:

    * ``aggregates``: a table building a synthetic aggregated reference with
      :func:`packing.aggregates.aggregate_packing` from the matrix packing
      ``reference`` (keys ``density``, ``semi_axes``, ``aggregate_fraction``,
      ``shape``, ``axis``, ``seed``); written to ``OUTPUT/reference.txt``;
    * ``runs``: a list of tables, each overriding settings for one run with
      its own ``output`` (e.g. annealing alone, then gap generation).
    """
    base, runs = scene_settings(options, out)
    reference = None
    if options.get("aggregates") is not None:
        reference = aggregate_reference(from_mapping(ReconstructSettings, base), options["aggregates"],
                                        out / options.get("output", "reconstruct"))
    lines = []
    for settings, target in runs:
        check_reference(settings.reference, settings.structure)
        resume = checkpoint.resumable(target, "reconstruct", asdict(settings))  # interrupted earlier: continue
        if resume is not None:
            print(f"[reconstruct] resuming from {target / checkpoint.FILENAME}")
        record = reconstruct(settings, target, progress=progress, reference=reference, resume=resume)
        lines.append(summary_line(record, target))
    return "; ".join(lines)
