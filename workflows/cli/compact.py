"""``morphopack compact``: the command line and scene step of DEM compaction (LIGGGHTS or YADE)."""

from __future__ import annotations

from pathlib import Path

from morphopack.workflows.cli.arguments import settings_from_args as settings_from
from morphopack.workflows.pipelines.compact import DEFAULT_STRESS, ENGINES, CompactSettings, compact, prepare

HELP = ("DEM compaction (LIGGGHTS or YADE): pour N spheres and press them with a piston, or compress a periodic "
        "packing isotropically, to a stress or a density; writes packing, history (CSV, PNG) and run.json.")
DEFAULTS = CompactSettings()


def add_arguments(parser) -> None:
    """Options of ``morphopack compact``."""
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--packing", help="packing file periodic on x, y, z (any format of analysis.formats): "
                        "compressed isotropically in its periodic box")
    source.add_argument("--pour", type=int, metavar="N", help="pour N spheres under gravity, then press with a piston")
    parser.add_argument("--radius", type=float, default=DEFAULTS.radius, help="--pour: sphere radius R (length units)")
    parser.add_argument("--engine", choices=ENGINES, default=DEFAULTS.engine, help="DEM engine")
    target = parser.add_mutually_exclusive_group()
    target.add_argument("--stress", type=float, default=None,
                        help=f"target piston stress or mean pressure (Pa); default {DEFAULT_STRESS:g} Pa")
    target.add_argument("--density", type=float, default=None, help="target volume fraction (dimensionless)")
    parser.add_argument("--friction", type=float, default=DEFAULTS.friction, help="friction coefficient mu (0: frictionless)")
    parser.add_argument("--np", type=int, default=DEFAULTS.np,
                        help="processes: mpirun -np NPROC for LIGGGHTS, OpenMP threads (-j) for YADE")
    parser.add_argument("--scale", type=float, default=DEFAULTS.scale,
                        help="metres per length unit of the packing (1e-3: R = 1 is a 1 mm sphere)")
    parser.add_argument("--young", type=float, default=DEFAULTS.young, help="Young's modulus E of spheres and walls (Pa)")
    parser.add_argument("--poisson", type=float, default=DEFAULTS.poisson, help="Poisson's ratio (dimensionless)")
    parser.add_argument("--restitution", type=float, default=DEFAULTS.restitution, help="coefficient of restitution (dimensionless)")
    parser.add_argument("--particle-density", type=float, default=DEFAULTS.particle_density, help="particle density (kg/m^3)")
    parser.add_argument("--timestep", type=float, default=None,
                        help="DEM timestep (s); default --timestep-fraction of the Rayleigh time")
    parser.add_argument("--timestep-fraction", type=float, default=DEFAULTS.timestep_fraction,
                        help="default timestep as a fraction of the Rayleigh time t_R (dimensionless)")
    parser.add_argument("--rayleigh-limit", type=float, default=DEFAULTS.rayleigh_limit,
                        help="the run fails if the timestep exceeds this fraction of the Rayleigh (or Hertz) time")
    parser.add_argument("--width", type=float, default=None,
                        help="--pour: box edge along x and y (length units); default: bed about as high as wide")
    parser.add_argument("--gravity", type=float, default=DEFAULTS.gravity, help="--pour: gravity (m/s^2)")
    parser.add_argument("--strain-rate", "--rate", type=float, default=DEFAULTS.strain_rate, help="--packing: largest isotropic strain rate (1/s)")
    parser.add_argument("--piston-speed", type=float, default=DEFAULTS.piston_speed, help="--pour: largest piston speed (m/s)")
    parser.add_argument("--chunk", type=int, default=DEFAULTS.chunk,
                        help="steps per control chunk (pressure or piston-force control, settling test); "
                        "multiple of 10")
    parser.add_argument("--max-chunks", type=int, default=DEFAULTS.max_chunks,
                        help="control chunks at most, for settling and for the stress control (LIGGGHTS); "
                        "YADE: iterations at most = max-chunks * chunk")
    parser.add_argument("--compact-steps", type=int, default=DEFAULTS.compact_steps,
                        help="--packing --density: steps of the compression (YADE --pour: iterations of "
                        "compaction at most)")
    parser.add_argument("--relax-steps", type=int, default=DEFAULTS.relax_steps, help="steps at rest after the compaction")
    parser.add_argument("--wall-margin", type=float, default=DEFAULTS.wall_margin,
                        help="layer next to each wall left out of final_density and coordination (diameters)")
    parser.add_argument("--seed", type=int, default=DEFAULTS.seed, help="seed of the random insertion (--pour)")
    parser.add_argument("--timeout", type=float, default=None, help="seconds before the engine is killed")
    parser.add_argument("--resolve-overlaps", action="store_true",
                        help="--packing: first push overlapping spheres apart until none overlaps (radii kept; "
                        "packing/resolve.py); without it a packing with overlapping spheres is refused")
    parser.add_argument("-o", "--output", required=True, type=Path,
                        help="output folder: packing.txt, history.csv, history.png, run.json, engine files")


#: Keys of the ``[compact]`` table of a scene file: the fields of CompactSettings.
def scene_keys() -> set:
    """Keys of a ``[compact]`` scene table: the settings' fields."""
    return set(CompactSettings.__dataclass_fields__)


def scene_settings(options, out) -> CompactSettings:
    """The validated settings of a ``[compact]`` table (checked before any step of the scene runs)."""
    options = dict(options)
    if options.get("packing") is not None:
        options["packing"] = str(Path(out) / options["packing"])
    settings = CompactSettings(**options)
    settings.validate()
    return settings


def scene_step(options, out, progress):
    """The ``compact`` step of ``morphopack run``: compact into the scene's output folder.

    A relative ``packing`` is taken relative to that folder (e.g. the
    ``packing.txt`` of an earlier ``generate`` step would be overwritten, so
    name another one).
    """
    record = compact(scene_settings(options, out), Path(out) / "compact")
    return (f"{record['engine']}: bulk density {record['final_density']:.4f}, coordination "
            f"{record['coordination'] or 0:.2f}, {record['steps']} steps -> {Path(out) / 'compact'}")


def check(args) -> CompactSettings:
    """The settings of a command line, checked as the command checks them before the engine starts."""
    settings = settings_from(CompactSettings, args)
    prepare(settings)
    return settings


def run(args) -> int:
    """Command-line handler: compact and print a one-line summary."""
    record = compact(settings_from(CompactSettings, args), args.output)
    print(f"{record['engine']}: {record['n']} spheres, bulk density {record['final_density']:.4f} "
          f"(global {record['final_density_global']:.4f}), stress {record['final_stress_Pa']:.4g} Pa, "
          f"coordination {record['coordination'] or 0:.2f}, max overlap {record['max_overlap_relative']:.2e} d, "
          f"{record['steps']} steps in {record['wall_time_s']:.1f} s -> {args.output}")
    return 0
