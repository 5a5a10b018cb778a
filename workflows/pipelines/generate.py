"""``morphopack generate``: implantation, Monte Carlo translations, check, outputs.

The pipeline: build the starting packing (FCC at p, FCC at p0 with random
deletion down to p, RSA, or a given packing file with ``--start FILE``,
whose overlaps ``--resolve-overlaps`` removes first: :mod:`packing.resolve`),
run the random translations with the embedded kernel or inside YADE, check
non-overlap independently (cKDTree), and write ``packing.txt`` (YADE text),
``packing.vtu`` (ParaView) and ``run.json`` into the output folder. Every
input is validated before anything is written.

The embedded run writes ``DIR/checkpoint.npz`` every few seconds
(:mod:`workflows.checkpoint`; ``--checkpoint-every``, ``--no-checkpoint``);
``--resume DIR`` continues it and ends bit-identical to an uninterrupted run.
"""

from __future__ import annotations

import json
import math
import platform
import time
import warnings
from dataclasses import asdict, dataclass
from importlib import metadata
from pathlib import Path

from morphopack.analysis.jamming_certificate import AUTO, certify
from morphopack.packing.errors import InputError
from morphopack.packing.jamming import DEFAULT_RATE, jam
from morphopack.packing.lattice import cells_for_count, check_density, fcc_packing, fcc_with_deletion
from morphopack.packing.model import Packing
from morphopack.packing.montecarlo import CHECKERBOARD, SCHEDULES, SEQUENTIAL, MonteCarlo
from morphopack.packing.radii import parse_distribution
from morphopack.packing.rsa import random_sequential_addition

from morphopack.analysis.atomic import atomic_write
from morphopack.analysis.formats import read_packing, write_packing
from morphopack.analysis.overlap import check_overlaps
from morphopack.analysis.resources import check_memory, sphere_bytes

from morphopack.workflows.engines.launch import find_binary
from morphopack.workflows.runtime import checkpoint
from morphopack.workflows.runtime.checkpoint import EVERY, Checkpointer, CheckpointProgress
from morphopack.workflows.studies.tracking import track_marks


METHODS = ("fcc", "fcc-delete", "rsa", "jam")
MOVES = ("paper", "metropolis", "event-chain")
#: Event-chain statistics recorded in run.json (see MonteCarlo.stats): one sweep is N chains.
EVENT_CHAIN_STATS = ("chain_length", "chains", "lifts", "lifts_per_chain", "wall_hits", "cut_chains",
                     "compressibility_factor")
#: Monte Carlo sweeps after a lattice or RSA start (enough to melt FCC up to p = 0.45 with metropolis).
DEFAULT_SWEEPS = 2000.0
ENGINES = ("embedded", "yade")


@dataclass
class GenerateSettings:
    """Parameters of one generation (see ``morphopack generate --help``)."""

    density: float | None = None
    cells: int | None = None
    n: int | None = None
    method: str = "fcc"
    from_density: float | None = None
    sweeps: float | None = None
    move: str = "metropolis"
    #: None: checkerboard for metropolis (parallel, the same result on any thread count), else sequential
    schedule: str | None = None
    #: threads of the checkerboard schedule; None: all cores (numba's threads). Speed only, never the result
    threads: int | None = None
    step: float | None = None
    chain_length: float | None = None
    repeats: int = 10
    tune_sweeps: int | None = None
    target_acceptance: float = 0.4
    radius: float = 1.0
    seed: int = 0
    engine: str = "embedded"
    sweeps_per_call: float = 10.0
    rsa_attempts: int = 2000
    track_every: float | None = None
    start: str | None = None
    resolve_overlaps: bool = False
    radii: str | None = None
    compression_rate: float = DEFAULT_RATE
    walls: bool = False
    strict: bool = False

    def validate(self) -> None:
        """Raise InputError on the first out-of-range or inconsistent value."""
        _choice("method", self.method, METHODS)
        _choice("move", self.move, MOVES)
        _choice("engine", self.engine, ENGINES)
        if self.schedule is not None:
            _choice("schedule", self.schedule, SCHEDULES)
        if self.threads is not None and not (isinstance(self.threads, int) and self.threads >= 1):
            raise InputError(f"--threads must be an integer >= 1, got {self.threads!r}")
        if self.start is not None:
            given = [f"--{name.replace('_', '-')}" for name in ("density", "cells", "n", "from_density")
                     if getattr(self, name) is not None]
            if given or self.method != "fcc":
                raise InputError(f"--start FILE takes the spheres, box and density from FILE; do not give "
                                 f"{', '.join(given) or '--method'}")
        elif self.resolve_overlaps:
            raise InputError("--resolve-overlaps applies to a --start FILE")
        jam = self.method == "jam"
        if self.start is None and self.density is None and not jam:
            raise InputError("the following arguments are required: --density/-p (or --start FILE, or --method jam)")
        if self.start is None and self.density is not None and jam:
            _fraction("density", self.density)
        elif self.start is None and self.density is not None:
            check_density(self.density)
        if self.start is None and (self.cells is None) == (self.n is None):
            raise InputError("give exactly one of --cells K or --n N")
        if jam and self.n is None:
            raise InputError("--method jam needs --n N (the box follows from N and the density reached)")
        if not jam:
            for name, given in (("radii", self.radii is not None), ("walls", self.walls), ("strict", self.strict),
                                ("compression-rate", self.compression_rate != DEFAULT_RATE)):
                if given:
                    raise InputError(f"--{name} applies to --method jam")
        elif self.radii is not None:
            parse_distribution(self.radii)
        if not (math.isfinite(self.compression_rate) and self.compression_rate >= 0):
            raise InputError(f"--compression-rate must be a finite number >= 0 (0: quench), got "
                             f"{self.compression_rate!r}")
        if self.method == "rsa" and self.n is None:
            raise InputError("--method rsa needs --n N (the box follows from N and the density)")
        if self.method == "fcc-delete" and self.from_density is None:
            raise InputError("--method fcc-delete needs --from-density P0 (implantation density, > --density)")
        if self.method != "fcc-delete" and self.from_density is not None:
            raise InputError("--from-density only applies to --method fcc-delete")
        if self.chain_length is not None:
            if self.move != "event-chain":
                raise InputError("--chain-length applies to --move event-chain")
            _positive("chain-length", self.chain_length)
        if self.move == "event-chain" and self.step is not None:
            raise InputError("--step applies to --move metropolis or paper; event chains take --chain-length")
        _positive("radius", self.radius)
        if self.sweeps is not None:
            _non_negative("sweeps", self.sweeps)
        _positive("sweeps-per-call", self.sweeps_per_call)
        if self.step is not None:
            _positive("step", self.step)
        if self.tune_sweeps is not None and not (isinstance(self.tune_sweeps, int) and self.tune_sweeps >= 0):
            raise InputError(f"--tune-sweeps must be a non-negative integer, got {self.tune_sweeps!r}")
        if not (0.0 < self.target_acceptance < 1.0):
            raise InputError(f"--target-acceptance must lie in (0, 1), got {self.target_acceptance!r}")
        if self.repeats < 1:
            raise InputError(f"--repeats must be at least 1, got {self.repeats!r}")
        if self.seed < 0:
            raise InputError(f"--seed must be a non-negative integer, got {self.seed!r}")
        if self.track_every is not None:
            _positive("track-every", self.track_every)
            if self.engine != "embedded":
                raise InputError("--track-every needs --engine embedded")
        if self.track_every is not None:
            track_marks(mc_sweeps(self), self.track_every)  # its own limits first
        if mc_schedule(self) == CHECKERBOARD:
            if self.move != "metropolis":
                raise InputError(f"--schedule {CHECKERBOARD} applies to --move metropolis")
            for name, value in (("sweeps", self.sweeps), ("track-every", self.track_every),
                                ("sweeps-per-call", self.sweeps_per_call if self.engine == "yade" else None)):
                if value is not None and not (math.isfinite(value) and value == int(value)):
                    raise InputError(f"--{name} must be a whole number of sweeps with --schedule {CHECKERBOARD} "
                                     f"(got {value!r}; --schedule {SEQUENTIAL} takes fractions)")


def initial_packing(settings: GenerateSettings) -> Packing:
    """The starting structure named by ``settings.method`` or ``settings.start`` (before translations)."""
    if settings.start is not None:
        return read_packing(settings.start)
    if settings.method == "rsa":
        result = random_sequential_addition(settings.density, settings.n, settings.radius, settings.seed, settings.rsa_attempts)
        if not result.complete:
            raise InputError(
                f"RSA jammed: placed {result.packing.n} of {result.requested} spheres (p = {result.reached_density:.4f} "
                f"of {settings.density}) in {result.attempts} attempts; RSA saturates near p = 0.38, "
                f"use --method fcc for dense packings"
            )
        return result.packing
    if settings.method == "fcc":
        cells = settings.cells if settings.cells is not None else cells_for_count(settings.n)
        return fcc_packing(settings.density, cells, settings.radius)
    cells = settings.cells if settings.cells is not None else _deletion_cells(settings)
    return fcc_with_deletion(settings.density, cells, settings.from_density, settings.seed, settings.radius)


def hard_sphere_start(settings: GenerateSettings, workdir=None):
    """(start packing, its record for run.json): :func:`initial_packing` or :func:`jammed_start`.

    A ``--start`` file whose spheres overlap (or cross the walls) is refused
    unless ``resolve_overlaps`` is set; then :func:`packing.resolve.resolve_overlaps`
    pushes them apart (radii kept) and its record goes into run.json
    (``resolve_overlaps``); a jammed start records ``jamming``. ``workdir``:
    the folder of the YADE run of a jammed start with ``engine`` yade.
    """
    if settings.method == "jam" and settings.start is None:
        return jammed_start(settings, workdir)
    start = initial_packing(settings)
    if settings.start is None:
        return start, {}
    check_memory(sphere_bytes(start.n), f"the Monte Carlo of {start.n} spheres")
    report = check_overlaps(start)
    if report.ok:
        return start, {}
    if not settings.resolve_overlaps:
        depth = -min([report.min_gap] + [g for *_, g in report.wall_violations])
        raise InputError(
            f"{settings.start}: {len(report.overlaps)} overlapping pairs and {len(report.wall_violations)} wall "
            f"violations (deepest {depth:.3g}); the Monte Carlo needs a hard-sphere start: add --resolve-overlaps "
            f"(pushes the spheres apart, radii kept)")
    from morphopack.packing.resolve import resolve_overlaps

    resolution = resolve_overlaps(start, seed=settings.seed)
    return resolution.packing, {"resolve_overlaps": resolution.as_dict()}


def jammed_start(settings: GenerateSettings, workdir=None):
    """(packing, {"jamming": record}): N spheres compressed to jamming (:func:`morphopack.packing.jamming.jam`).

    The radii are ``settings.radii`` (a distribution, :mod:`morphopack.packing.radii`) times
    ``settings.radius``, or all ``settings.radius``; ``settings.density`` is a target that stops the
    compression when it is reached below jamming. A target above the jamming point gives the jammed
    packing and a one-line warning with the density reached (an InputError with ``strict``). With
    ``engine`` yade the same compression runs as a YADE engine in ``workdir``
    (:func:`morphopack.workflows.engines.yade_mc.run_jam_in_yade`, the same bits).
    """
    distribution = parse_distribution(settings.radii if settings.radii is not None else "1")
    radii = distribution.sample(settings.n, seed=settings.seed, scale=settings.radius)
    options = dict(rate=settings.compression_rate or None, target_density=settings.density, seed=settings.seed)
    if settings.engine == "yade":
        from morphopack.workflows.engines.yade_mc import run_jam_in_yade

        packing, stats = run_jam_in_yade(radii, periodic=not settings.walls, workdir=workdir, **options)
        summary = stats["jamming"]
    else:
        result = jam(radii, periodic=(not settings.walls,) * 3, **options)
        packing, summary = result.packing, result.summary()
    if summary["target_reached"] is False:
        message = (f"--density {settings.density:g} is above what these radii reach randomly: jammed at "
                   f"p = {summary['density']:.4f}")
        if settings.strict:
            raise InputError(message + " (--strict)")
        warnings.warn(message, UserWarning, stacklevel=2)
    return packing, {"jamming": summary}


def expected_spheres(settings: GenerateSettings) -> int:
    """Spheres the implantation makes (before deletion), for the memory estimate; 0 for a --start file."""
    if settings.start is not None:
        return 0
    if settings.cells is not None:
        return 4 * int(settings.cells) ** 3
    if settings.method == "fcc-delete" and settings.from_density:
        return round(settings.n * settings.from_density / settings.density)
    return int(settings.n)


def _deletion_cells(settings) -> int:
    """Cells k whose random deletion from p0 to p keeps exactly N spheres."""
    check_density(settings.from_density)
    ratio = settings.density / settings.from_density
    k = max(1, round((settings.n / (4.0 * ratio)) ** (1.0 / 3.0)))
    for cells in (k - 1, k, k + 1):
        if cells >= 1 and fcc_with_deletion_count(cells, ratio) == settings.n:
            return cells
    options = sorted({fcc_with_deletion_count(c, ratio) for c in (k - 1, k, k + 1) if c >= 1})
    raise InputError(
        f"random deletion from p0 = {settings.from_density} to p = {settings.density} keeps round(4*k^3*p/p0) "
        f"spheres; {settings.n} is not possible (nearest: {', '.join(map(str, options))})"
    )


def fcc_with_deletion_count(cells, ratio) -> int:
    """Spheres kept by random deletion of a k³ FCC at p0 to p: round(4·k³·p/p0)."""
    return round(4 * cells**3 * ratio)


def mc_sweeps(settings: GenerateSettings) -> float:
    """Sweeps of Monte Carlo after the start: as given, else 2000 (0 after --method jam, already random)."""
    if settings.sweeps is not None:
        return settings.sweeps
    return 0.0 if settings.method == "jam" else DEFAULT_SWEEPS


def tune_sweeps(settings: GenerateSettings) -> int:
    """Sweeps of step tuning: as given, else min(20, ⌊sweeps/5⌋) for metropolis, 0 for paper."""
    if settings.tune_sweeps is not None:
        return settings.tune_sweeps
    return min(20, int(mc_sweeps(settings) // 5)) if settings.move == "metropolis" else 0


def mc_schedule(settings: GenerateSettings) -> str:
    """Move schedule: as given, else checkerboard for metropolis and sequential for the other moves."""
    if settings.schedule is not None:
        return settings.schedule
    return CHECKERBOARD if settings.move == "metropolis" else SEQUENTIAL


def mc_options(settings: GenerateSettings) -> dict:
    """Keyword arguments of :class:`packing.montecarlo.MonteCarlo` for ``settings`` (threads aside)."""
    options = dict(
        move=settings.move,
        schedule=mc_schedule(settings),
        step=settings.step,
        repeats=settings.repeats,
        seed=settings.seed,
        target_acceptance=settings.target_acceptance,
        tune_sweeps=tune_sweeps(settings),
    )
    if settings.move == "event-chain":
        options["chain_length"] = settings.chain_length
    return options


def generate(settings: GenerateSettings, out_dir, progress=True, checkpoint_every=EVERY, resume=None) -> dict:
    """Run the whole pipeline and write its outputs into ``out_dir``.

    Parameters
    ----------
    settings : GenerateSettings
    out_dir : Path
        Output folder (created).
    progress : bool
        Progress bar on stderr.
    checkpoint_every : float or None
        Seconds between checkpoints ``out_dir/checkpoint.npz`` of the
        embedded Monte Carlo (None: none). The checkpoint is removed at the end.
    resume : dict, optional
        The state of a checkpoint (:func:`workflows.checkpoint.load_checkpoint`):
        the run continues from it; the result equals that of an uninterrupted run.

    Returns
    -------
    dict
        The run record written to ``run.json``.

    Raises
    ------
    InputError
        Bad settings (nothing written), or an overlap found by the final check
        (the offending packing is kept as ``overlapping.txt`` for inspection).
    """
    settings.validate()
    check_memory(sphere_bytes(expected_spheres(settings)), f"generate: {expected_spheres(settings)} spheres")
    if settings.engine == "yade":
        find_binary("yade")  # before anything is written
    if resume is None:
        start, start_record = hard_sphere_start(settings, workdir=Path(out_dir) / "yade" / "jam")
        engine = MonteCarlo(start, **mc_options(settings), threads=settings.threads)  # validates the start
        state = {"settings": asdict(settings), "engine": engine, "start": start, "start_record": start_record,
                 "wall": 0.0, "history": None, "track": None}
    else:
        state = resume
        start, start_record, engine = state["start"], state["start_record"], state["engine"]
        engine.threads = settings.threads  # this machine's choice: the result does not depend on it
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    checkpointer = Checkpointer(out, "generate", checkpoint_every,
                                enabled=checkpoint_every is not None and settings.engine == "embedded")
    began = time.perf_counter() - state["wall"]

    def snapshot():
        state["wall"] = time.perf_counter() - began
        return state

    history = None
    if settings.track_every is not None:
        history = _run_tracked(engine, settings, state, checkpointer, snapshot, progress)
        final, stats = engine.packing, engine.stats()
    elif settings.engine == "embedded" or (settings.method == "jam" and mc_sweeps(settings) == 0):
        # (a jammed start made in YADE and no sweeps: nothing to run in a second YADE process)
        final, stats = _run_embedded(engine, mc_sweeps(settings), progress, checkpointer, snapshot)
    else:
        from morphopack.workflows.engines.yade_mc import run_mc_in_yade

        final, stats = run_mc_in_yade(
            start, sweeps=mc_sweeps(settings), sweeps_per_call=settings.sweeps_per_call, workdir=out / "yade",
            **mc_options(settings),
        )
    wall = time.perf_counter() - began
    report = check_overlaps(final)
    if not report.ok:
        write_packing(final, out / "overlapping.txt")
        worst = report.overlaps[0] if report.overlaps else report.wall_violations[0]
        raise InputError(
            f"overlap check failed: {len(report.overlaps)} overlapping pairs, {len(report.wall_violations)} wall "
            f"violations (worst {worst}); packing kept in {out / 'overlapping.txt'}"
        )
    record = run_record(settings, start, final, stats, wall, report)
    if history is not None:
        record["history"] = history
    record.update(start_record)
    if settings.method == "jam" and settings.start is None:
        # Monte Carlo after the jam moves the spheres off their contacts: the certificate then finds its own scale
        tolerance = record["jamming"]["contact_tolerance"] if mc_sweeps(settings) == 0 else AUTO
        pressure = record["jamming"]["pressure"] if mc_sweeps(settings) == 0 else None
        record["certificate"] = certify(final, tolerance=tolerance, pressure=pressure).as_dict()
    if checkpointer.saves or resume is not None:
        record["checkpoints"] = {"saved": checkpointer.saves, "resumed": resume is not None}
    write_packing(final, out / "packing.txt")
    write_packing(final, out / "packing.vtu")
    with atomic_write(out / "run.json") as handle:
        json.dump(record, handle, indent=2)
        handle.write("\n")
    checkpointer.clear()
    return record


def _run_embedded(engine: MonteCarlo, sweeps, progress, checkpointer=None, snapshot=None):
    """Run the embedded kernel up to round(sweeps·N) trial moves in all under a tqdm bar, offering checkpoints."""
    from tqdm import tqdm

    n = engine.stats()["n"]
    total = round(sweeps * n)
    with tqdm(total=total, initial=engine.trial_moves, unit="move", unit_scale=True, disable=not progress,
              desc="MC", leave=False) as bar:
        hook = bar if checkpointer is None else CheckpointProgress(bar, checkpointer, snapshot)
        engine.run_moves(total - engine.trial_moves, progress=hook)
    return engine.packing, engine.stats()


def _run_tracked(engine: MonteCarlo, settings, state, checkpointer, snapshot, progress):
    """``--track-every``: C_c and Q6 records, resumable at any chunk (:func:`workflows.checkpoint.run_tracked`)."""
    from tqdm import tqdm

    marks = track_marks(mc_sweeps(settings), settings.track_every)
    total = round(float(marks[-1]) * engine.stats()["n"])
    with tqdm(total=total, initial=engine.trial_moves, unit="move", unit_scale=True, disable=not progress,
              desc="MC+track", leave=False) as bar:
        return checkpoint.run_tracked(engine, marks, state, checkpointer, snapshot, bar)


def run_record(settings, start, final, stats, wall, report) -> dict:
    """The ``run.json`` contents: settings, state, MC statistics, check, versions."""
    return {
        "n": final.n,
        "density": final.volume_fraction,
        "target_density": settings.density,
        "box_lo": final.lo.tolist(),
        "box_hi": final.hi.tolist(),
        "periodic": final.periodic.tolist(),
        "radius": settings.radius,
        "method": "start" if settings.start is not None else settings.method,
        "start": settings.start,
        "from_density": settings.from_density,
        "initial_n": start.n,
        "move": settings.move,
        "schedule": mc_schedule(settings),
        "sweeps": mc_sweeps(settings),
        "step": stats.get("step"),
        "seed": settings.seed,
        "engine": settings.engine,
        "acceptance": stats.get("acceptance"),
        "trial_moves": stats.get("trial_moves"),
        "accepted": stats.get("accepted"),
        "wall_time_s": wall,
        "trial_moves_per_s": stats.get("trial_moves", 0) / wall if wall > 0 else None,
        "kernel_trial_moves_per_s": stats.get("trial_moves_per_s"),
        "overlap_check": report.as_dict(),
        **({"event_chain": {key: stats.get(key) for key in EVENT_CHAIN_STATS}} if settings.move == "event-chain"
           else {}),
        "settings": asdict(settings),
        "versions": versions(settings.engine),
    }


def versions(engine="embedded") -> dict:
    """Versions of the packages that determine the result."""
    found = {"python": platform.python_version()}
    for name in ("morphopack", "numpy", "scipy", "numba", "meshio"):
        try:
            found[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            found[name] = None
    if engine == "yade":
        from morphopack.workflows.engines.yade import yade_version

        found["yade"] = yade_version()
    return found


def _choice(name, value, allowed):
    if value not in allowed:
        raise InputError(f"unknown {name} {value!r}; choose one of {', '.join(allowed)}")


def _fraction(name, value):
    if not (isinstance(value, (int, float)) and 0.0 < value < 1.0):
        raise InputError(f"--{name} must lie in (0, 1), got {value!r}")


def _positive(name, value):
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise InputError(f"--{name} must be a positive number, got {value!r}")


def _non_negative(name, value):
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
        raise InputError(f"--{name} must be a non-negative number, got {value!r}")
