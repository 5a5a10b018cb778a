"""``morphopack compact``: physical (DEM) compaction with LIGGGHTS or YADE.

Two starting points, two engines, two targets:

* ``--pour N --radius R``: N spheres poured under gravity into a box, then
  compacted along z by a piston (LIGGGHTS deck ``pour_compact.in``: box
  periodic in x and y; YADE script ``dem_deposit.py``: box closed by walls);
* ``--packing FILE``: a packing periodic on x, y and z (e.g. a Monte Carlo
  one) compressed isotropically in its periodic box (LIGGGHTS deck
  ``compress_packing.in``; YADE script ``dem_compress.py``);
* ``--stress S`` (Pa, default 1000): until the piston stress or the mean
  pressure reaches S; ``--density P``: until the volume fraction is P.

Units. The packing's lengths (sphere radius R = 1 by default) become metres
through ``--scale`` (metres per length unit, default 1e-3: R = 1 is a 1 mm
sphere); the engines work in SI (Pa, kg/m³, s) and the outputs are in the
packing's length units again. Defaults are glass-like beads made soft
(E = 1e8 Pa) so that runs are short; at S = 1000 Pa the contact overlaps
stay below ~0.5 % of a diameter.

Outputs in ``-o DIR`` (each written atomically, and none unless the run
succeeded): ``packing.txt`` (final state, YADE text format), ``history.csv``
and ``history.png`` (volume fraction and stress against time), ``run.json``
(settings, final bulk density away from walls, coordination, largest
overlap, steps, wall time, engine version), and the engine's own files in
``DIR/liggghts/`` or ``DIR/yade/`` (deck or table, log, dumps). A failed run
leaves only ``DIR/<engine>.failed/`` with its log, named in the error.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import tempfile
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from morphopack.analysis.atomic import atomic_write
from morphopack.analysis.formats import read_packing, write_packing
from morphopack.analysis.overlap import check_overlaps
from morphopack.packing import InputError, Packing
from morphopack.packing.dem import DEFAULTS as DEM_DEFAULTS, timestep

from morphopack.workflows.engines import liggghts as liggghts_runner
from morphopack.workflows.engines.launch import find_binary
from morphopack.workflows.engines.yade import run_yade_script, yade_version
from morphopack.workflows.runtime.overlaps import hard_spheres
from morphopack.workflows.runtime.package_data import LIGGGHTS_INPUTS, YADE_SCRIPTS

ENGINES = ("liggghts", "yade")
DEFAULT_STRESS = DEM_DEFAULTS["stress"]
HISTORY_COLUMNS = ("step", "time_s", "volume_fraction", "stress_Pa", "kinetic_energy_J", "height")


@dataclass
class CompactSettings:
    """Parameters of one compaction (see ``morphopack compact --help`` for units)."""

    packing: str | None = None
    pour: int | None = None
    radius: float = 1.0
    engine: str = "liggghts"
    stress: float | None = None
    density: float | None = None
    friction: float = DEM_DEFAULTS["friction"]
    np: int = 1
    scale: float = DEM_DEFAULTS["scale"]
    young: float = DEM_DEFAULTS["young"]
    poisson: float = DEM_DEFAULTS["poisson"]
    restitution: float = DEM_DEFAULTS["restitution"]
    particle_density: float = DEM_DEFAULTS["particle_density"]
    timestep: float | None = None
    timestep_fraction: float = DEM_DEFAULTS["timestep_fraction"]
    rayleigh_limit: float = DEM_DEFAULTS["rayleigh_limit"]
    width: float | None = None
    gravity: float = DEM_DEFAULTS["gravity"]
    strain_rate: float = DEM_DEFAULTS["strain_rate"]
    piston_speed: float = DEM_DEFAULTS["piston_speed"]
    chunk: int = 1000
    max_chunks: int = 200
    compact_steps: int = 20000
    relax_steps: int = 5000
    wall_margin: float = 2.0
    seed: int = 0
    timeout: float | None = None
    resolve_overlaps: bool = False

    def validate(self) -> None:
        """Raise InputError on the first bad or inconsistent value (nothing is written before)."""
        if (self.packing is None) == (self.pour is None):
            raise InputError("give exactly one of --packing FILE or --pour N")
        if self.engine not in ENGINES:
            raise InputError(f"unknown engine {self.engine!r}; choose one of {', '.join(ENGINES)}")
        if self.stress is not None and self.density is not None:
            raise InputError("give at most one of --stress S and --density P")
        if self.pour is not None and not (isinstance(self.pour, int) and self.pour >= 1):
            raise InputError(f"--pour must be a positive number of spheres, got {self.pour!r}")
        if self.density is not None and not 0.0 < self.density < 0.75:
            raise InputError(f"--density must lie in (0, 0.75), got {self.density!r}")
        for name in ("radius", "scale", "young", "particle_density", "timestep_fraction", "rayleigh_limit",
                     "strain_rate", "piston_speed", "gravity"):
            _positive(name, getattr(self, name))
        for name in ("stress", "timestep", "width", "timeout"):
            if getattr(self, name) is not None:
                _positive(name, getattr(self, name))
        if not 0.0 <= self.friction < 10.0:
            raise InputError(f"--friction must lie in [0, 10), got {self.friction!r}")
        if not 0.0 < self.restitution <= 1.0:
            raise InputError(f"--restitution must lie in (0, 1], got {self.restitution!r}")
        if not 0.0 <= self.poisson < 0.5:
            raise InputError(f"--poisson must lie in [0, 0.5), got {self.poisson!r}")
        for name in ("np", "chunk", "max_chunks", "compact_steps", "relax_steps"):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= 1):
                raise InputError(f"--{name.replace('_', '-')} must be a positive integer, got {value!r}")
        if self.chunk % 10:
            raise InputError(f"--chunk must be a multiple of 10 steps, got {self.chunk}")
        if not 0.0 <= self.wall_margin < 100.0:
            raise InputError(f"--wall-margin must lie in [0, 100) diameters, got {self.wall_margin!r}")
        if self.seed < 0:
            raise InputError(f"--seed must be a non-negative integer, got {self.seed!r}")

    @property
    def target_stress(self) -> float | None:
        """The stress aimed at (Pa): --stress, or the default when neither target is given."""
        if self.density is not None:
            return None
        return DEFAULT_STRESS if self.stress is None else self.stress


@dataclass
class EngineResult:
    """What an engine adapter hands back (packing in length units, history in SI)."""

    packing: Packing
    history: dict
    steps: int
    wall_time_s: float
    version: str | None
    converged: bool
    warnings: list
    timestep: float
    rayleigh_time: float


# ------------------------------------------------------------------ physics helpers


#: Smallest particle volume LIGGGHTS' ``fix particletemplate/sphere`` accepts (its ``volume_limit``, m³).
LIGGGHTS_VOLUME_LIMIT = 1e-12


def check_engine_limits(settings: CompactSettings, r_min) -> None:
    """Refuse, before the engine starts, settings that LIGGGHTS or YADE would refuse deep inside a run.

    Parameters
    ----------
    settings : CompactSettings
    r_min : float
        Smallest sphere radius (length units; metres = ``r_min · scale``).

    Raises
    ------
    InputError
        The timestep is above ``rayleigh_limit`` times the Rayleigh time of
        the smallest sphere (both engines check it and stop), or a poured
        sphere is below the particle volume LIGGGHTS can insert: one line
        naming the options to change.
    """
    dt, t_r = timestep_for(settings, r_min * settings.scale)
    if dt > settings.rayleigh_limit * t_r:
        given = (f"--timestep {settings.timestep:g} s" if settings.timestep is not None
                 else f"--timestep-fraction {settings.timestep_fraction:g}")
        raise InputError(f"{given} gives a timestep of {dt / t_r:.3g} Rayleigh times of the smallest sphere "
                         f"(t_R = {t_r:.3g} s), above --rayleigh-limit {settings.rayleigh_limit:g}: the engine would "
                         "stop; lower the timestep or raise --rayleigh-limit")
    with np.errstate(over="ignore", under="ignore"):
        volume = float(4.0 / 3.0 * np.pi * np.float64(r_min * settings.scale) ** 3)
    if not (math.isfinite(volume) and volume > 0):
        raise InputError(f"--scale {settings.scale:g}: spheres of radius {r_min:g} x {settings.scale:g} m have a "
                         f"volume outside the range of float64; use a --scale in metres per length unit")
    if settings.engine == "liggghts" and settings.pour is not None and volume < LIGGGHTS_VOLUME_LIMIT:
        smallest = (3.0 * LIGGGHTS_VOLUME_LIMIT / (4.0 * math.pi)) ** (1.0 / 3.0)
        raise InputError(f"--pour: spheres of radius {r_min:g} length units x --scale {settings.scale:g} m = "
                         f"{r_min * settings.scale:.3g} m are below the smallest LIGGGHTS inserts "
                         f"({smallest * 1e6:.1f} um, volume {LIGGGHTS_VOLUME_LIMIT:g} m^3); --radius is in units of "
                         "--scale metres: raise --radius or --scale")


def timestep_for(settings: CompactSettings, r_min_m) -> tuple[float, float]:
    """(dt, t_R) in s: --timestep, else timestep_fraction·t_R for the smallest sphere."""
    return timestep(r_min_m, settings.young, settings.poisson, settings.particle_density, settings.timestep or 0.0,
                    settings.timestep_fraction)


def pour_width(n, radius, density=0.6) -> float:
    """Box edge L = (n·(4/3)πR³/p)^(1/3): a bed at p as high as it is wide (length units)."""
    return (n * 4.0 / 3.0 * math.pi * radius**3 / density) ** (1.0 / 3.0)


def primes_for(seed, count=3) -> list:
    """``count`` distinct primes > 10000 determined by ``seed`` (LIGGGHTS insertion seeds)."""
    found, candidate = [], 15485863 + 1000 * int(seed)
    while len(found) < count:
        if all(candidate % d for d in range(2, int(candidate**0.5) + 1)):
            found.append(candidate)
        candidate += 1
    return found


# ------------------------------------------------------------------ measurements


def bulk_region(packing: Packing, margin) -> tuple[np.ndarray, np.ndarray]:
    """Box shrunk by ``margin`` (length units) on every non-periodic axis: (lo, hi)."""
    closed = ~packing.periodic
    lo = np.where(closed, packing.lo + margin, packing.lo)
    hi = np.where(closed, packing.hi - margin, packing.hi)
    return lo, hi


def slab_fraction(packing: Packing, axis, a, b) -> float:
    """Solid fraction of the slab a ≤ x_axis ≤ b of a box periodic on the two other axes.

    Exact sphere-slab intersection volumes: with u = clip(t − c_i, −r_i, r_i),
    V_i = F(u(b)) − F(u(a)), F(u) = π·(r_i²·u − u³/3); fraction
    Σ V_i / (A·(b − a)), A the cross-section of the box (length units).
    """
    c = packing.centres[:, axis]
    r = packing.radii

    def primitive(t):
        u = np.clip(t - c, -r, r)
        return np.pi * (r**2 * u - u**3 / 3.0)

    others = [k for k in range(3) if k != axis]
    area = float(np.prod(packing.box_size[others]))
    return float((primitive(b) - primitive(a)).sum() / (area * (b - a)))


def measure(packing: Packing, wall_margin=2.0) -> dict:
    """Bulk density, coordination and overlaps of a DEM packing.

    Parameters
    ----------
    packing : Packing
        Final state (length units); spheres may overlap (soft contacts).
    wall_margin : float
        Thickness excluded next to each wall, in mean sphere diameters.

    Returns
    -------
    dict
        ``final_density``: solid fraction of the bulk region (the box minus
        ``wall_margin`` on the closed axes): exact sphere-slab volumes when
        one axis is closed (:func:`slab_fraction`), else Σ (4/3)π r_i³ over
        the spheres whose centre lies in the region divided by its volume
        (the whole-box fraction on a periodic box); ``final_density_global``: Σ v_i / V over the box;
        ``coordination``: mean number of contacts (d_ij < r_i + r_j) of the
        bulk spheres; ``coordination_non_rattlers`` and ``rattler_fraction``:
        the same without, and the share of, bulk spheres with fewer than 4
        contacts; ``contacts``; ``max_overlap`` = max(r_i + r_j − d_ij)
        (length units) and ``max_overlap_relative`` (per mean diameter).
    """
    diameter = 2.0 * float(np.mean(packing.radii))
    margin = wall_margin * diameter
    lo, hi = bulk_region(packing, margin)
    if np.any(hi <= lo):
        lo, hi, margin = packing.lo, packing.hi, 0.0
    inside = np.all((packing.centres >= lo) & (packing.centres <= hi), axis=1)
    volume = float(np.prod(hi - lo))
    closed = np.flatnonzero(~packing.periodic)
    if closed.size == 1 and margin > 0:
        density = slab_fraction(packing, closed[0], lo[closed[0]], hi[closed[0]])
    else:
        density = float((4.0 / 3.0 * np.pi * packing.radii[inside] ** 3).sum() / volume)
    report = check_overlaps(packing, walls=False)
    counts = np.zeros(packing.n, dtype=int)
    depth = 0.0
    for i, j, gap in report.overlaps:
        counts[i] += 1
        counts[j] += 1
        depth = max(depth, -gap)
    bulk_counts = counts[inside]
    stable = bulk_counts[bulk_counts >= 4]
    return {
        "final_density": density,
        "final_density_global": packing.volume_fraction,
        "bulk_lo": lo.tolist(),
        "bulk_hi": hi.tolist(),
        "bulk_spheres": int(inside.sum()),
        "wall_margin": margin,
        "coordination": float(bulk_counts.mean()) if bulk_counts.size else None,
        "coordination_non_rattlers": float(stable.mean()) if stable.size else None,
        "rattler_fraction": float(1.0 - stable.size / bulk_counts.size) if bulk_counts.size else None,
        "contacts": len(report.overlaps),
        "max_overlap": depth,
        "max_overlap_relative": depth / diameter,
    }


# ------------------------------------------------------------------ engine adapters


def _scaled(packing: Packing, factor) -> Packing:
    """The packing with every length multiplied by ``factor``."""
    return Packing(packing.centres * factor, packing.radii * factor, packing.lo * factor, packing.hi * factor,
                   packing.periodic)


def _read_table(path) -> dict:
    """A whitespace table whose first line is ``# name name ...``: {name: column array}."""
    with open(path, encoding="utf-8") as handle:
        names = handle.readline().lstrip("#").split()
        rows = np.loadtxt(handle, ndmin=2)
    if rows.size == 0:
        raise InputError(f"{path}: the engine wrote no history rows")
    return {name: rows[:, k] for k, name in enumerate(names)}


def _history(step, time_s, vf, stress, ke, height) -> dict:
    return dict(zip(HISTORY_COLUMNS, (np.asarray(c, dtype=float) for c in (step, time_s, vf, stress, ke, height))))


def _liggghts_packing(settings, start: Packing, work: Path) -> EngineResult:
    if not start.periodic.all():
        raise InputError(f"{settings.packing}: periodic = {start.periodic.tolist()}; --packing compresses the "
                         "periodic box isotropically and needs a packing periodic on x, y and z")
    scale = settings.scale
    dt, t_r = timestep_for(settings, float(start.radii.min()) * scale)
    deck = work / "compress_packing.in"
    shutil.copyfile(LIGGGHTS_INPUTS / deck.name, deck)
    write_packing(_scaled(start, scale), work / "input.data", density=settings.particle_density)
    variables = {
        **_material_variables(settings, dt),
        "datafile": "input.data", "skin": repr(0.1 * float(start.radii.min()) * scale),
        "strain_rate": repr(settings.strain_rate), "chunk": settings.chunk, "max_chunks": settings.max_chunks,
        "compact_steps": settings.compact_steps, "relax_steps": settings.relax_steps,
        "stress": repr(settings.target_stress or DEFAULT_STRESS), "density": repr(settings.density or 0),
        "dump_every": 10 * settings.compact_steps, "hist_every": max(10, settings.chunk // 10),
    }
    run = liggghts_runner.run_liggghts(deck, work, variables, settings.np, settings.timeout)
    final = _scaled(_dumped(work / "final.dump", run.reports), 1.0 / scale)
    table = _read_table(work / "history.txt")
    history = _history(table["step"], table["time"], table["vf"], table["pressure"], table["ke"],
                       np.full(table["step"].shape, np.nan))
    converged = not any("not within tol" in w for w in run.warnings)
    return EngineResult(final, history, int(table["step"][-1]), run.wall_time_s, run.version, converged,
                        run.warnings, dt, t_r)


def _liggghts_pour(settings, work: Path) -> EngineResult:
    scale = settings.scale
    radius = settings.radius * scale
    width = (settings.width or pour_width(settings.pour, settings.radius)) * scale
    dt, t_r = timestep_for(settings, radius)
    deck = work / "pour_compact.in"
    shutil.copyfile(LIGGGHTS_INPUTS / deck.name, deck)
    shutil.copyfile(LIGGGHTS_INPUTS / "meshes" / "plate.stl", work / "plate.stl")
    seeds = primes_for(settings.seed)
    variables = {
        **_material_variables(settings, dt),
        "n": settings.pour, "radius": repr(radius), "particle_density": repr(settings.particle_density),
        "L": repr(width), "gravity": repr(settings.gravity), "skin": repr(0.2 * radius),
        "piston_speed": repr(settings.piston_speed),
        "settle_chunk": settings.chunk, "settle_chunks": settings.max_chunks, "chunk": settings.chunk,
        "max_chunks": settings.max_chunks, "relax_steps": settings.relax_steps,
        "stress": repr(settings.target_stress or DEFAULT_STRESS), "density": repr(settings.density or 0),
        "dump_every": 10 * settings.compact_steps, "hist_every": max(10, settings.chunk // 10),
        "seed_tpl": seeds[0], "seed_pdd": seeds[1], "seed_ins": seeds[2], "plate": "plate.stl",
    }
    run = liggghts_runner.run_liggghts(deck, work, variables, settings.np, settings.timeout)
    dumped = _dumped(work / "final.dump", run.reports)
    table = _read_table(work / "history.txt")
    top = run.reports.get("plate", [float(table["zpiston"][-1])])[0]
    lo, hi = np.zeros(3), np.array([width, width, max(top, float(dumped.centres[:, 2].max()))])
    final = _scaled(Packing(dumped.centres, dumped.radii, lo, hi, dumped.periodic), 1.0 / scale)
    history = _history(table["step"], table["time"], table["vf"], table["fz"] / width**2, table["ke"],
                       table["zpiston"] / scale)
    converged = not any("not settled" in w or "not within tol" in w for w in run.warnings)
    return EngineResult(final, history, int(table["step"][-1]), run.wall_time_s, run.version, converged,
                        run.warnings, dt, t_r)


def _dumped(path, reports) -> Packing:
    """The final dump, with the box the deck printed at full precision (dumps write it with %g)."""
    dumped = read_packing(path, format="liggghts-dump")
    box = reports.get("box")
    if box is None or len(box) != 6:
        return dumped
    return Packing(dumped.centres, dumped.radii, box[0::2], box[1::2], dumped.periodic)


def _material_variables(settings, dt) -> dict:
    return {
        "young": repr(settings.young), "poisson": repr(settings.poisson), "restitution": repr(settings.restitution),
        "friction": repr(settings.friction), "timestep": repr(dt), "rayleigh_limit": repr(settings.rayleigh_limit),
    }


def _yade(settings, start: Packing | None, work: Path) -> EngineResult:
    params = {
        "description": "dem", "out_dir": ".", "scale": settings.scale, "young": settings.young,
        "poisson": settings.poisson, "friction": settings.friction, "restitution": settings.restitution,
        "particle_density": settings.particle_density, "stress": settings.target_stress or DEFAULT_STRESS,
        "density": settings.density or 0.0, "timestep": settings.timestep or 0.0,
        "timestep_fraction": settings.timestep_fraction, "rayleigh_limit": settings.rayleigh_limit,
        "history_every": max(10, settings.chunk // 5),
    }
    if start is not None:
        if not start.periodic.all():
            raise InputError(f"{settings.packing}: periodic = {start.periodic.tolist()}; --packing compresses the "
                             "periodic cell isotropically and needs a packing periodic on x, y and z")
        write_packing(start, work / "input.txt")
        script = YADE_SCRIPTS / "dem_compress.py"
        params.update(packing_file="input.txt", strain_rate=settings.strain_rate,
                      max_iters=settings.max_chunks * settings.chunk)
    else:
        script = YADE_SCRIPTS / "dem_deposit.py"
        params.update(n=settings.pour, radius=settings.radius, seed=settings.seed + 1, width=settings.width or 0.0,
                      gravity=settings.gravity, piston_speed=settings.piston_speed,
                      settle_iters=settings.max_chunks * settings.chunk,
                      max_iters=settings.compact_steps + settings.relax_steps)
    wall = run_yade_script(script, work, params, name="dem", threads=settings.np, timeout=settings.timeout,
                           outputs=(work / "dem.json", work / "dem.txt"))
    stats = json.loads((work / "dem.json").read_text(encoding="utf-8"))
    final = read_packing(work / "dem.txt")
    table = _read_table(work / "dem.history.txt")
    history = _history(table["step"], table["time"], table["vf"], table["stress"], table["ke"],
                       table["height"] / settings.scale)
    warnings = [] if stats.get("settled", True) else ["not settled before the piston was placed"]
    dt, t_r = stats["timestep"], stats["rayleigh_time"]
    return EngineResult(final, history, int(stats["steps"]), wall, stats.get("yade_version") or yade_version(),
                        bool(stats["converged"]), warnings, dt, t_r)


# ------------------------------------------------------------------ outputs


def write_history(history: dict, csv_path, png_path) -> None:
    """history.csv (columns HISTORY_COLUMNS) and history.png (volume fraction and stress against time)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from morphopack.analysis.atomic import atomic_path

    columns = [history[name] for name in HISTORY_COLUMNS]
    with atomic_write(csv_path) as handle:
        handle.write(",".join(HISTORY_COLUMNS) + "\n")
        for row in zip(*columns):
            handle.write(",".join("" if not np.isfinite(v) else repr(float(v)) for v in row) + "\n")
    fig, (top, bottom) = plt.subplots(2, 1, sharex=True, figsize=(6, 5))
    top.plot(history["time_s"], history["volume_fraction"], color="#1d3557")
    top.set_ylabel("volume fraction")
    bottom.plot(history["time_s"], history["stress_Pa"], color="#b7414a")
    bottom.set_ylabel("stress (Pa)")
    bottom.set_xlabel("time (s)")
    fig.tight_layout()
    with atomic_path(png_path) as tmp:
        fig.savefig(tmp, dpi=100)
    plt.close(fig)


def prepare(settings: CompactSettings) -> tuple[Packing | None, dict | None]:
    """Everything :func:`compact` checks before it writes anything or starts the engine.

    Returns ``(start, resolution)``: the ``--packing`` read and made
    overlap-free (None for ``--pour``) and the record of ``--resolve-overlaps``.

    Raises
    ------
    InputError
        Bad or inconsistent settings, an unreadable or empty packing,
        overlapping spheres (without ``--resolve-overlaps``), settings the
        engine would refuse (:func:`check_engine_limits`), a missing
        ``liggghts``/``yade``/``mpirun``.
    """
    settings.validate()
    start = read_packing(settings.packing) if settings.packing is not None else None
    if start is not None and start.n == 0:
        raise InputError(f"{settings.packing}: the packing has no sphere")
    if settings.resolve_overlaps and start is None:
        raise InputError("--resolve-overlaps applies to a --packing FILE")
    resolution = None
    if start is not None:
        start, resolution = hard_spheres(start, settings.packing, settings.resolve_overlaps, settings.seed)
    check_engine_limits(settings, float(start.radii.min()) if start is not None else settings.radius)
    find_binary(settings.engine)
    if settings.engine == "liggghts" and settings.np > 1:
        find_binary("mpirun", needed_for=f"--np {settings.np}")
    return start, resolution


def compact(settings: CompactSettings, out_dir) -> dict:
    """Run one compaction and write its outputs into ``out_dir``; return the run record.

    Raises
    ------
    InputError
        Bad settings or input packing (nothing written: :func:`prepare`), or
        a failed run (only ``out_dir/<engine>.failed/`` written, with the
        engine's log).
    """
    start, resolution = prepare(settings)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix=f".{settings.engine}-", dir=out))
    try:
        if settings.engine == "liggghts":
            result = _liggghts_packing(settings, start, work) if start is not None else _liggghts_pour(settings, work)
        else:
            result = _yade(settings, start, work)
    except InputError as error:
        failed = out / f"{settings.engine}.failed"
        shutil.rmtree(failed, ignore_errors=True)
        os.replace(work, failed)
        raise InputError(str(error).replace(str(work), str(failed))) from None
    except BaseException:
        shutil.rmtree(work, ignore_errors=True)
        raise
    try:
        record = run_record(settings, start, result)
        if resolution is not None:
            record["resolve_overlaps"] = resolution
        text = json.dumps(record, indent=2) + "\n"  # fails here, before any output, if something is not JSON
    except BaseException:
        shutil.rmtree(work, ignore_errors=True)
        raise
    kept = out / settings.engine
    shutil.rmtree(kept, ignore_errors=True)
    shutil.rmtree(out / f"{settings.engine}.failed", ignore_errors=True)
    os.replace(work, kept)
    write_packing(result.packing, out / "packing.txt")
    write_history(result.history, out / "history.csv", out / "history.png")
    with atomic_write(out / "run.json") as handle:
        handle.write(text)
    return record


def run_record(settings, start, result: EngineResult) -> dict:
    """The ``run.json`` contents."""
    from morphopack.workflows.pipelines.generate import versions

    final = result.packing
    stress = result.history["stress_Pa"]
    found = versions()
    found[settings.engine] = result.version
    return {
        "engine": settings.engine,
        "mode": "packing" if start is not None else "pour",
        "target": "density" if settings.density is not None else "stress",
        "target_stress_Pa": settings.target_stress,
        "target_density": settings.density,
        "friction": settings.friction,
        "n": final.n,
        "initial_density": start.volume_fraction if start is not None else None,
        **measure(final, settings.wall_margin),
        "final_stress_Pa": float(stress[-1]),
        "box_lo": final.lo.tolist(),
        "box_hi": final.hi.tolist(),
        "periodic": final.periodic.tolist(),
        "steps": result.steps,
        "wall_time_s": result.wall_time_s,
        "timestep_s": result.timestep,
        "rayleigh_time_s": result.rayleigh_time,
        "timestep_over_rayleigh": result.timestep / result.rayleigh_time,
        "converged": result.converged,
        "warnings": result.warnings,
        "settings": asdict(settings),
        "versions": found,
    }


# ------------------------------------------------------------------ command line


def _positive(name, value):
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise InputError(f"--{name.replace('_', '-')} must be a positive number, got {value!r}")
