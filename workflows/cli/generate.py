"""``morphopack generate``: the command line of the generation pipeline (implantation, Monte Carlo, check)."""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

from morphopack.analysis.resources import check_memory, sphere_bytes
from morphopack.packing.errors import InputError
from morphopack.packing.lattice import MAX_DENSITY
from morphopack.workflows.cli.arguments import add_checkpoint_arguments, checkpoint_interval, settings_from_args
from morphopack.workflows.pipelines.generate import (ENGINES, METHODS, MOVES, SCHEDULES, GenerateSettings,
                                                    expected_spheres, generate)
from morphopack.workflows.pipelines.options import from_dict
from morphopack.workflows.runtime import checkpoint
from morphopack.workflows.runtime.package_data import expand_data

HELP = "Generate a dense hard-sphere packing: implantation (fcc, fcc-delete, rsa) then Monte Carlo translations."
DEFAULTS = GenerateSettings()


def add_arguments(parser) -> None:
    """Options of ``morphopack generate`` (units: sphere radius R unless stated)."""
    parser.add_argument("--density", "-p", type=float, default=DEFAULTS.density,
                        help=f"target volume fraction p (dimensionless), 0 < p <= pi/sqrt(18) = {MAX_DENSITY:.5f}; "
                        "required unless --start or --resume")
    size = parser.add_mutually_exclusive_group()
    size.add_argument("--cells", "-k", type=int, help="FCC cubic cells per box edge k (N = 4*k^3 spheres for fcc)")
    size.add_argument("--n", type=int, help="number of spheres N (fcc: must be 4*k^3; rsa: any)")
    parser.add_argument("--method", default=DEFAULTS.method, choices=METHODS,
                        help="implantation: FCC lattice at p, FCC at --from-density then random deletion to p, "
                        "random sequential addition (jams near p = 0.38), or jam: N spheres from a random start "
                        "compressed to jamming (random close packing, p = 0.64 for equal spheres; --density is then "
                        "an optional target)")
    parser.add_argument("--from-density", type=float, default=DEFAULTS.from_density,
                        help="fcc-delete: implantation volume fraction p0 > p (dimensionless)")
    parser.add_argument("--sweeps", type=float, default=DEFAULTS.sweeps,
                        help="Monte Carlo sweeps (1 sweep = N trial moves; paper repeats count as trial moves); "
                        "default 2000 (melts the FCC start up to p = 0.45 with metropolis, "
                        "benchmarks/results/convergence.md), 0 after --method jam")
    parser.add_argument("--move", default=DEFAULTS.move, choices=MOVES,
                        help="metropolis: uniform displacement in [-step, step]^3, step tuned during --tune-sweeps "
                        "(samples hard-sphere equilibrium); paper: random direction, fixed step, repeated up to "
                        "--repeats times while accepted (Delarue & Jeulin; biased toward contacts, Z +90%% off "
                        "Carnahan-Starling); event-chain: rejection-free chains along x, y, z (Bernard, Krauth & "
                        "Wilson 2009; samples hard-sphere equilibrium, fastest in dense fluids)")
    parser.add_argument("--schedule", default=DEFAULTS.schedule, choices=SCHEDULES,
                        help="order of the trial moves: checkerboard (metropolis only; the default for it): every "
                        "sweep the box is cut into domains of eight colours, shifted at random, and the domains of "
                        "a colour move in parallel, a move leaving its domain rejected; the result depends on the "
                        "seed only, not on --threads; whole sweeps only. sequential (the default for paper and "
                        "event-chain): one random sphere of the whole box after another, on one thread")
    parser.add_argument("--threads", type=int, default=DEFAULTS.threads, metavar="T",
                        help="threads of the checkerboard schedule (default: all cores); changes the speed, never "
                        "the result (a resumed run may take another value)")
    parser.add_argument("--chain-length", type=float, default=DEFAULTS.chain_length, metavar="L",
                        help="event-chain: mean chain length in units of the mean radius (uniform in [0, 2L); "
                        "default 4; decorrelation per CPU second is flat from 1 to 30 R at p = 0.50, benchmarks/event_chain.py); "
                        "one sweep is N chains")
    parser.add_argument("--step", type=float, default=DEFAULTS.step,
                        help="translation length (length units; default R/50 for paper, tuned start for metropolis)")
    parser.add_argument("--repeats", type=int, default=DEFAULTS.repeats, help="paper: maximal number of times a move is applied")
    parser.add_argument("--tune-sweeps", type=int, default=DEFAULTS.tune_sweeps,
                        help="metropolis: first sweeps during which the step is tuned once per sweep "
                        "(default min(20, sweeps/5)); they count in --sweeps")
    parser.add_argument("--target-acceptance", type=float, default=DEFAULTS.target_acceptance,
                        help="metropolis: acceptance ratio the tuning aims at (dimensionless)")
    parser.add_argument("--radius", "-r", type=float, default=DEFAULTS.radius, help="sphere radius R (length units)")
    parser.add_argument("--seed", type=int, default=DEFAULTS.seed, help="seed of every random choice (same seed, same result)")
    parser.add_argument("--engine", default=DEFAULTS.engine, choices=ENGINES,
                        help="embedded numba kernel, or the same kernel as a PyRunner engine inside real YADE")
    parser.add_argument("--sweeps-per-call", type=float, default=DEFAULTS.sweeps_per_call,
                        help="yade engine: sweeps done per PyRunner call (the YADE bodies get the positions once, "
                        "at the end, unless another YADE engine reads them after each call)")
    parser.add_argument("--rsa-attempts", type=int, default=DEFAULTS.rsa_attempts,
                        help="rsa: attempts per requested sphere before giving up as jammed")
    parser.add_argument("--track-every", type=float, default=DEFAULTS.track_every, metavar="K",
                        help="record C_c (mean over x, y, z) and Q6 at sweep 0 and every K sweeps into "
                        "run.json['history'] (embedded engine; see workflows/study_tracking.py)")
    parser.add_argument("--start", default=DEFAULTS.start, metavar="FILE",
                        help="start the Monte Carlo from this packing file (any format; its spheres, radii, box and "
                        "periodicity) instead of an implantation; refused if spheres overlap, see --resolve-overlaps")
    parser.add_argument("--resolve-overlaps", action="store_true",
                        help="with --start: first push overlapping spheres apart until none overlaps (Jacobi "
                        "overlap relaxation, radii kept; packing/resolve.py), e.g. for measured data")
    jam = parser.add_argument_group("--method jam")
    jam.add_argument("--radii", default=DEFAULTS.radii, metavar="DIST",
                     help="radius distribution, times --radius: a number, lognormal:S (mean 1, relative standard "
                     "deviation S), discrete:R1:W1,R2:W2 (weights by number), uniform:RMIN:RMAX, or a granulometry "
                     "CSV as image2spheres writes it (default: all --radius)")
    jam.add_argument("--compression-rate", type=float, default=DEFAULTS.compression_rate, metavar="RATE",
                     help="Lubachevsky-Stillinger rate of the thermal compression (dimensionless): slower is denser, "
                     "until equal spheres crystallise below about 3e-3; 0: an instant quench (fastest, loosest)")
    jam.add_argument("--walls", action="store_true", default=DEFAULTS.walls,
                     help="a box closed by flat walls instead of a periodic one")
    jam.add_argument("--strict", action="store_true", default=DEFAULTS.strict,
                     help="a --density above what the radii reach randomly is an error (exit 2) instead of a "
                     "warning with the density reached")
    add_checkpoint_arguments(parser, "the embedded Monte Carlo")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    parser.add_argument("-o", "--output", type=Path, default=None,
                        help="output folder: packing.txt (YADE text), packing.vtu (ParaView), run.json "
                        "(required unless --resume)")


def resume_settings(args, state) -> GenerateSettings:
    """The checkpoint's settings; InputError if an option given on the command line differs from them."""
    saved = from_dict(GenerateSettings, state["settings"])
    defaults = GenerateSettings()
    for name in GenerateSettings.__dataclass_fields__:
        if name == "threads":  # speed only: this run's own choice
            saved.threads = args.threads
            continue
        value = getattr(args, name, None)
        if value is not None and value != getattr(defaults, name) and value != getattr(saved, name):
            raise InputError(f"--resume {args.resume}: the run's --{name.replace('_', '-')} is "
                             f"{getattr(saved, name)!r}, not {value!r} (a resumed run keeps its settings)")
    if args.output is not None and Path(args.output).resolve() != Path(args.resume).resolve():
        raise InputError(f"--resume {args.resume} writes into that folder; drop -o {args.output}")
    return saved


def run(args) -> int:
    """Command-line handler: generate (or resume) and print a one-line summary."""
    every = checkpoint_interval(args)
    if args.resume is not None:
        state = checkpoint.load_checkpoint(args.resume, "generate")
        settings, args.output = resume_settings(args, state), args.resume
    else:
        if args.output is None:
            raise InputError("the following arguments are required: -o/--output (or --resume DIR)")
        settings, state = settings_from_args(GenerateSettings, args), None
    record = generate(settings, args.output, progress=not args.no_progress, checkpoint_every=every, resume=state)
    parts = [f"{record['n']} spheres, p = {record['density']:.6g}"]
    if "certificate" in record:
        c = record["certificate"]
        parts.append(f"{'jammed' if c['jammed'] else 'NOT jammed'} in {record['jamming']['wall_time']:.1f} s "
                     f"(Z among non-rattlers {c['z_backbone']:.3f}, rattlers {100 * c['rattler_fraction']:.1f} %, "
                     f"Q6 {c['q6']:.3f}, crystalline {100 * c['crystalline_fraction']:.1f} %)")
    if record["trial_moves"]:
        parts.append(f"acceptance {record['acceptance']:.3f}, {record['trial_moves']} trial moves in "
                     f"{record['wall_time_s']:.2f} s")
    parts.append(f"min gap {record['overlap_check']['min_gap']:.3g} -> {args.output}")
    print(", ".join(parts))
    return 0


def scene_keys() -> set:
    """Keys of a ``[generate]`` scene table: the settings' fields."""
    return set(GenerateSettings.__dataclass_fields__)


def scene_settings(options, out) -> GenerateSettings:
    """The checked settings of a ``[generate]`` table (checked before any step of the scene runs)."""
    if options.get("start") is not None:
        options = {**options, "start": expand_data(options["start"])}
    return checked(GenerateSettings(**options))


def checked(settings: GenerateSettings) -> GenerateSettings:
    """``settings``, once validated and accepted by the memory guard (the spheres the implantation makes)."""
    settings.validate()
    check_memory(sphere_bytes(expected_spheres(settings)), f"generate: {expected_spheres(settings)} spheres")
    return settings


def scene_step(options, out, progress):
    """Scene step ``generate``: the settings' fields (``{data}`` in ``start``: the bundled data folder); an
    interrupted run of the step continues from its checkpoint."""
    settings = scene_settings(options, out)
    resume = checkpoint.resumable(out, "generate", asdict(settings))
    if resume is not None:
        print(f"[generate] resuming from {out / checkpoint.FILENAME}")
    record = generate(settings, out, progress=progress, resume=resume)
    return f"{record['n']} spheres at p = {record['density']:.4f}, {record['trial_moves']} trial moves"
