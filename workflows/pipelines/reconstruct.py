"""Structure simulation under histogram control (``morphopack reconstruct``; method steps 7–9).

From a reference (a packing, a 3D image through the image pipeline, or a
JSON histogram specification; see :mod:`workflows.reference`) to a
hard-sphere structure whose local-number histograms match the reference's:

1. **ordered implantation** of the spheres on a lattice of the simulation
   box (:func:`packing.polydisperse.implant`), at the reference density, or
   at the denser D_sim given by ``--gap-from`` (gap generation); unequal
   radii that do not fit on a lattice are placed by random sequential
   addition, largest first, and a dense start in a cylinder is grown
   (:func:`packing.starts.start_packing`);
   a specimen's spheres go wholly inside its container (the cylinder of its
   field of view, :mod:`packing.container`), where every later move stays;
2. **random translations** (:class:`packing.montecarlo.MonteCarlo`,
   ``--mc-sweeps``) to remove the order: the homogeneous *start*; a
   reference denser than translations from a lattice can randomise (p > 0.48,
   ``--start auto``) starts instead from a random packing of the jamming
   generator at its density (``--start jam``,
   :mod:`workflows.pipelines.reconstruction_start`), and ``--region ball``
   measures measured data in their ball (:mod:`workflows.pipelines.dense_reference`);
3. with ``--gap-from``: **controlled deletion** down to the reference count
   (:func:`packing.gaps.controlled_deletion`);
4. **annealing translations** under histogram control
   (:class:`packing.annealing.Annealing`; ``--steps``, ``--d0``, ``--alpha``,
   ``--strict``, ``--epsilon``), embedded or as a YADE engine
   (``--engine yade``, ``yade_scripts/annealing.py``, same kernel, same
   result); with ``--control histograms,two-point`` the distance between
   the reference and simulated B(h) along x, y, z, weighted by
   ``--two-point-weight``, is added to the histogram distance
   (:mod:`packing.twopoint_control`; in YADE too, for a box);

then an independent overlap check (k-d tree), a recount of the final
histograms (the incremental distance must equal it), and the outputs in
``-o DIR``: ``packing.txt`` (YADE text) and ``packing.vtu``, ``start.txt``
(the homogeneous start), ``reference_histograms.json`` (the targets, with a
specimen's mask and container: usable as a reference that rebuilds the same
specimen; :mod:`workflows.pipelines.reference`), ``run.json`` (settings,
reference, every phase with its distance history, acceptance and time) and
the validation report
(``report.md``, PNGs, ``metrics.json``; :mod:`workflows.reconstruction_report`).

Defaults keep the reference's box, periodicity, number of spheres and radii
(``--box periodic`` makes every axis periodic, e.g. for a region cut out of
measured data), and use every orientation x, y, z of each window shape.

A reference whose spheres overlap (measured data) is used as it is, with a
warning on stderr. The embedded run writes ``DIR/checkpoint.npz`` every few
seconds during the random translations and the annealing (and after the
deletion); ``--resume DIR`` continues it, bit-identical to an uninterrupted
run (:mod:`workflows.checkpoint`).
"""

from __future__ import annotations

import json
import math
import sys
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from morphopack.analysis.atomic import atomic_path, atomic_write
from morphopack.analysis.formats import read_packing, write_packing
from morphopack.analysis.histogram_distances import METRICS, histogram_distance
from morphopack.analysis.histograms import WindowCounts, local_number_histograms
from morphopack.analysis.overlap import check_overlaps
from morphopack.analysis.resources import check_memory, grid_voxels, sphere_bytes
from morphopack.packing.annealing import Annealing
from morphopack.packing.errors import InputError
from morphopack.packing.gaps import controlled_deletion, dense_count
from morphopack.packing.model import Packing
from morphopack.packing.montecarlo import MonteCarlo
from morphopack.packing.container import container_violations
from morphopack.packing.polydisperse import count_for_density, draw_radii
from morphopack.packing.starts import start_packing
from morphopack.packing.twopoint_control import check_box

from morphopack.workflows.runtime.checkpoint import EVERY, Checkpointer, CheckpointProgress
from morphopack.workflows.runtime.overlaps import warn_if_overlapping
from morphopack.workflows.engines.yade import run_yade_script
from morphopack.workflows.runtime.package_data import YADE_SCRIPTS
from morphopack.workflows.pipelines.options import StructureInput
from morphopack.workflows.pipelines.reference import Reference, load_reference, packing_reference, write_histogram_spec
from morphopack.workflows.pipelines.dense_reference import BALL, load_ball_reference, reference_path
from morphopack.workflows.pipelines.reconstruction_goals import noise_floor, report_settings, write_goals
from morphopack.workflows.pipelines.reconstruction_start import (STARTS, choose_start, jam_schedule, jammed_start,
                                                                 start_density)
from morphopack.workflows.pipelines.two_point_control import CONTROLS, measured_distance, two_point_target
from morphopack.workflows.pipelines.window_control import window_control

BOXES = ("reference", "periodic")
RADII = ("reference", "mean")
MC_MOVES = ("metropolis", "paper")
ENGINES = ("embedded", "yade")
YADE_SCRIPT = YADE_SCRIPTS / "annealing.py"


@dataclass
class ReconstructSettings:
    """Parameters of one reconstruction (see ``morphopack reconstruct --help``)."""

    reference: str
    windows: str | None = None
    region: list | str | None = None
    box: str = "reference"
    density: float | None = None
    n: int | None = None
    radii: str = "reference"
    radii_from: str | None = None
    gap_from: float | None = None
    metric: str = "emd"
    steps: int | None = None
    d0: float | None = None
    alpha: float | None = None
    strict: bool = False
    epsilon: float = 0.0
    deletion_strict: bool = True
    mc_sweeps: float = 1000.0
    mc_move: str = "metropolis"
    start: str = "auto"
    noise_floor: bool = False
    seed: int = 0
    engine: str = "embedded"
    steps_per_call: int | None = None
    report: bool = True
    twopoint_region: str = "box"
    hmax: float | None = None
    control: str = CONTROLS[0]
    two_point_weight: float = 1.0
    two_point_stride: int = 1
    structure: StructureInput = field(default_factory=StructureInput)

    def validate(self) -> None:
        """Raise InputError on the first bad value (before anything runs)."""
        _choice("box", self.box, BOXES)
        _choice("radii", self.radii, RADII)
        _choice("metric", self.metric, METRICS)
        _choice("mc-move", self.mc_move, MC_MOVES)
        _choice("start", self.start, STARTS)
        _choice("engine", self.engine, ENGINES)
        _choice("twopoint-region", self.twopoint_region, ("box", "ball"))
        _choice("control", self.control, CONTROLS)
        if not (isinstance(self.two_point_weight, (int, float)) and math.isfinite(self.two_point_weight)
                and self.two_point_weight >= 0):
            raise InputError(f"--two-point-weight must be a finite number >= 0, got {self.two_point_weight!r}")
        if not (isinstance(self.two_point_stride, int) and 1 <= self.two_point_stride <= 1000):
            raise InputError(f"--two-point-stride must be an integer in 1 … 1000, got {self.two_point_stride!r}")
        if self.density is not None and not (0.0 < self.density < 1.0):
            raise InputError(f"--density must lie in (0, 1), got {self.density!r}")
        if self.n is not None and not (isinstance(self.n, int) and self.n >= 1):
            raise InputError(f"--n must be a positive integer, got {self.n!r}")
        if self.gap_from is not None and not (0.0 < self.gap_from < 1.0):
            raise InputError(f"--gap-from must lie in (0, 1), got {self.gap_from!r}")
        if self.steps is not None and not (isinstance(self.steps, int) and self.steps >= 1):
            raise InputError(f"--steps must be a positive integer, got {self.steps!r}")
        for name in ("d0", "alpha", "hmax"):
            value = getattr(self, name)
            if value is not None and not (math.isfinite(value) and value >= 0):
                raise InputError(f"--{name} must be a finite number >= 0, got {value!r}")
        if not (math.isfinite(self.epsilon) and self.epsilon >= 0):
            raise InputError(f"--epsilon must be a finite number >= 0, got {self.epsilon!r}")
        if not (math.isfinite(self.mc_sweeps) and self.mc_sweeps >= 0):
            raise InputError(f"--mc-sweeps must be a finite number >= 0, got {self.mc_sweeps!r}")
        if not (isinstance(self.seed, int) and self.seed >= 0):
            raise InputError(f"--seed must be a non-negative integer, got {self.seed!r}")
        if self.region is not None and self.region != BALL and (isinstance(self.region, str) or len(self.region) != 6):
            raise InputError(f"--region needs 6 numbers x0,y0,z0,x1,y1,z1 or {BALL!r}, got {self.region!r}")
        if self.region == BALL and self.engine == "yade":
            raise InputError("--region ball: the YADE engine measures histograms in a box; use --engine embedded")


# ---------------------------------------------------------------------- the pipeline
def simulation_box(reference: Reference, settings: ReconstructSettings):
    """(lo, hi, periodic) of the simulation: the reference domain, periodic on every axis with ``box=periodic``."""
    if settings.box == "periodic" and not reference.container.is_box:
        raise InputError(f"--box periodic does not apply to a reference in a {reference.container.kind} container")
    periodic = reference.periodic.copy() if settings.box == "reference" else np.ones(3, bool)
    return reference.lo.copy(), reference.hi.copy(), periodic


def radius_sample(reference: Reference, settings: ReconstructSettings) -> np.ndarray:
    """The granulometry the radii are drawn from: ``--radii-from`` file, the reference's, or its mean radius."""
    if settings.radii_from is not None:
        return read_radii(settings.radii_from)
    if settings.radii == "mean":
        return np.full(1, float(reference.radii.mean()))
    return reference.radii


def read_radii(path) -> np.ndarray:
    """Radii from a packing file (its spheres' radii) or a text file of numbers (one radius per line, # comments)."""
    from morphopack.analysis.formats.dispatch import FORMATS

    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such radius file")
    if any(path.suffix.lower() in f.extensions for f in FORMATS.values()) and path.suffix.lower() != ".txt":
        return read_packing(path).radii.copy()
    try:
        values = np.loadtxt(path, comments="#", dtype=np.float64, ndmin=1)
    except ValueError:
        return read_packing(path).radii.copy()  # a YADE text packing (x y z r)
    if values.ndim == 2:
        values = values[:, -1]  # x y z r rows: the last column
    if values.size == 0 or not np.all(np.isfinite(values)) or np.any(values <= 0):
        raise InputError(f"{path}: radii must be finite numbers > 0")
    return values


def simulation_radii(reference: Reference, settings: ReconstructSettings, volume, seed):
    """Radii of the simulated structure: N from --n, --density or the reference; sizes from the granulometry."""
    sample = radius_sample(reference, settings)
    if settings.n is not None:
        n = settings.n
    elif settings.density is not None:
        n = count_for_density(settings.density, volume, sample)
    else:
        n = reference.n
    check_memory(sphere_bytes(n), f"reconstruct: {n} spheres")
    return _radii(n, sample, seed)


def _radii(n, sample, seed):
    if np.all(sample == sample[0]):
        return np.full(n, float(sample[0]))
    return draw_radii(n, sample, seed=seed)


def homogeneous_start(radii, lo, hi, periodic, settings, progress=False, checkpointer=None, state=None,
                      container=None):
    """Steps 1–2: lattice (or random) implantation, then random translations; returns (packing, record).

    ``container`` (:class:`packing.container.Container`, default the box)
    holds every sphere wholly, at the implantation and in every move.

    With a ``checkpointer``, ``state["mc"]`` holds the Monte Carlo engine
    (offered for a checkpoint between chunks; a resumed state continues it).
    """
    began = time.perf_counter() - (state or {}).get("mc_wall", 0.0)
    sweeps = settings.mc_sweeps
    if state is not None and "mc" in state:
        mc = state["mc"]
    else:
        lattice, implantation = start_packing(radii, lo, hi, periodic, seed=settings.seed, container=container)
        tune = min(20, int(sweeps // 5)) if settings.mc_move == "metropolis" else 0
        mc = MonteCarlo(lattice, move=settings.mc_move, seed=settings.seed, tune_sweeps=tune, container=container)
        if state is not None:
            state["mc"] = mc
            state["implantation"] = implantation
    total = round(sweeps * radii.size)

    def work(bar):
        hook = bar
        if checkpointer is not None:
            def snapshot():
                state["mc_wall"] = time.perf_counter() - began
                return state
            hook = CheckpointProgress(bar, checkpointer, snapshot)
        mc.run_moves(total - mc.trial_moves, progress=hook)

    _with_bar(work, total, "random translations", progress, initial=mc.trial_moves)
    start = mc.packing
    stats = mc.stats()
    record = {"n": start.n, "density": volume_fraction(start, container),
              "implantation": (state or {}).get("implantation"), "mc_move": settings.mc_move, "mc_sweeps": sweeps,
              "mc_acceptance": stats["acceptance"], "mc_step": stats["step"], "mc_trial_moves": stats["trial_moves"],
              "wall_time_s": time.perf_counter() - began}
    return start, record


def reconstruct(settings: ReconstructSettings, out_dir, progress=True, reference=None, checkpoint_every=EVERY,
                resume=None) -> dict:
    """Run the whole reconstruction and write its outputs into ``out_dir``; return the run record.

    ``reference`` (a :class:`workflows.reference.Reference`) replaces
    ``settings.reference`` when given (e.g. a synthetic one).
    ``checkpoint_every`` (seconds, None: never) and ``resume`` (a
    checkpoint's state) as for :func:`workflows.generate.generate`.
    """
    settings.validate()
    began = time.perf_counter() - (resume or {}).get("wall", 0.0)
    if reference is None and resume is not None:
        reference = resume["reference"]
    if reference is None:
        reference = (load_ball_reference(settings.reference, settings.windows, settings.structure)
                     if settings.region == BALL else
                     load_reference(reference_path(settings.reference), settings.windows, settings.region,
                                    settings.structure))
    if resume is None:
        warn_overlapping(reference)
    if settings.engine == "yade" and reference.packing is None:
        raise InputError("--engine yade needs a reference with spheres (a packing or an image), "
                         "not a histogram specification")
    lo, hi, periodic = simulation_box(reference, settings)
    container = reference.container
    if settings.engine == "yade" and not container.is_box:
        raise InputError(f"--engine yade anneals in the box only, not in a {container.kind} container")
    volume = container.volume(lo, hi)
    radii = simulation_radii(reference, settings, volume, settings.seed)
    target_density = float(np.sum(4.0 / 3.0 * math.pi * radii**3) / volume)
    dense_radii = None
    if settings.gap_from is not None:
        n_dense = dense_count(radii.size, target_density, settings.gap_from)
        dense_radii = _radii(n_dense, radius_sample(reference, settings), settings.seed + 1)
    n_max = radii.size if dense_radii is None else dense_radii.size
    windows = sum(grid_voxels(hi - lo, spec.step) for spec in reference.specs)
    check_memory(sphere_bytes(n_max) + 16.0 * windows,
                 f"reconstruct: {n_max} spheres and {windows:.3g} histogram windows")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    checkpointer = Checkpointer(out, "reconstruct", checkpoint_every, enabled=checkpoint_every is not None)
    state = resume if resume is not None else {"settings": asdict(settings), "phase": "start",
                                               "reference": reference}
    options = dict(steps=settings.steps, d0=settings.d0, alpha=settings.alpha, strict=settings.strict,
                   epsilon=settings.epsilon, seed=settings.seed)
    if settings.control != CONTROLS[0] and not container.is_box and reference.mask is None:
        raise InputError(f"--control two-point measures B(h) in the box or a specimen's mask, not in a "
                         f"{container.kind} container without one")
    # a resumed embedded annealing restores its own target; YADE is always handed it
    fresh = state["phase"] == "start" or settings.engine == "yade"
    two_point = two_point_target(reference, settings) if fresh else None
    if two_point is not None:
        check_box(two_point, lo, hi, periodic, float(radii.max() if dense_radii is None else dense_radii.max()))

    if state["phase"] == "start":
        start_radii = radii if dense_radii is None else dense_radii
        choice = choose_start(settings.start, start_density(start_radii, volume))
        if choice.used == "jam" and container.is_box:  # in a cylinder start_packing grows the dense start
            start, start_record = jammed_start(start_radii, lo, hi, periodic, choice.density, settings.seed)
            settings, options["d0"] = jam_schedule(settings, start, radii.size)
            options.update(steps=settings.steps, alpha=settings.alpha)
            state["settings"] = asdict(settings)
        else:
            start, start_record = homogeneous_start(start_radii, lo, hi, periodic,
                                                    settings, progress, checkpointer, state, container)
        start_record["choice"] = choice.describe()
        if choice.used == "jam" and not container.is_box:
            start_record["choice"].update(used="grown", reason=f"{start_record['choice']['reason']}; in a "
                                          f"{container.kind} container the dense start is grown (packing.starts)")
        counts = WindowCounts(start, reference.specs, mask=reference.mask)
        counts.set_reference(reference.targets, metric=settings.metric)
        control = window_control(counts)
        record = {"reference": reference.describe(), "box": {"lo": lo.tolist(), "hi": hi.tolist(),
                                                              "periodic": periodic.tolist()},
                  "container": container.as_dict(),
                  "target_n": int(radii.size), "target_density": target_density, "start": start_record}
        start_record["distance"] = control.distance()
        if settings.noise_floor:
            twin = (jammed_start(start_radii, lo, hi, periodic, choice.density, settings.seed + 1)[0]
                    if choice.used == "jam" else
                    homogeneous_start(start_radii, lo, hi, periodic, replace(settings, seed=settings.seed + 1))[0])
            record["noise_floor"] = {"distance": noise_floor(reference, twin, settings.metric),
                                     "seed": settings.seed + 1, "start": choice.used}

        current = start
        if dense_radii is not None:
            deletion = controlled_deletion(start, control, radii.size, seed=settings.seed,
                                           strict=settings.deletion_strict)
            current = deletion.packing
            record["deletion"] = {**deletion.stats(), "D_sim": settings.gap_from, "strict": settings.deletion_strict,
                                  "distance_history": deletion.distance.tolist(),
                                  "forced": np.flatnonzero(deletion.forced).tolist()}
        run = Annealing(current, control, container=container, two_point=two_point,
                        **options) if settings.engine == "embedded" else None
        state = {"settings": state["settings"], "reference": reference, "phase": "anneal",
                 "start": start, "record": record, "current": current, "counts": counts}
        if dense_radii is not None:
            checkpointer.save(_anneal_state(state, run, began))  # the deletion is one kernel call: keep it
    else:
        start, record, current, counts = state["start"], state["record"], state["current"], state["counts"]
        control = window_control(counts)
        run = _restore_annealing(state["annealing"], control) if settings.engine == "embedded" else None
    if settings.engine == "embedded":
        hook = lambda bar: CheckpointProgress(bar, checkpointer, lambda: _anneal_state(state, run, began))  # noqa: E731
        _with_bar(lambda bar: run.run(progress=hook(bar)), run.steps, "annealing", progress,
                  initial=run.trial_moves)
        final, stats, history = run.packing, run.stats(), run.history
    else:
        final, stats, history = run_annealing_in_yade(current, reference, options, out / "yade",
                                                      settings.steps_per_call, two_point=two_point)
    record["annealing"] = {**stats, "history": {k: np.asarray(v).tolist() for k, v in history.items()}}

    report = check_overlaps(final)
    if not report.ok:
        write_packing(final, out / "overlapping.txt")
        raise InputError(f"overlap check failed: {len(report.overlaps)} overlapping pairs, "
                         f"{len(report.wall_violations)} wall violations; packing kept in {out / 'overlapping.txt'}")
    outside = container_violations(final, container)
    if outside.size:
        write_packing(final, out / "overlapping.txt")
        raise InputError(f"containment check failed: {outside.size} spheres not wholly inside the "
                         f"{container.describe()} container; packing kept in {out / 'overlapping.txt'}")
    final_hists = local_number_histograms(final, reference.specs, mask=reference.mask)
    recount = histogram_distance(final_hists, reference.targets, metric=settings.metric)
    record["final"] = {"n": final.n, "density": volume_fraction(final, container),
                       "distance": recount, "container_check": {"container": container.as_dict(), "outside": 0},
                       "distance_incremental": stats["distance"],
                       "distance_drift": abs(stats["distance"] - recount), "overlap_check": report.as_dict()}
    target = run.two_point_target if run is not None else two_point
    if target is not None:
        record["final"]["two_point_distance"] = measured_distance(target, final)
        record["final"]["two_point_distance_incremental"] = stats["two_point_distance"]
    record["wall_time_s"] = time.perf_counter() - began
    record["settings"] = asdict(settings)
    from morphopack.workflows.pipelines.generate import versions

    record["versions"] = versions(settings.engine)

    comments = [] if container.is_box else [f"container {container.describe()}"]
    write_packing(final, out / "packing.txt", comments=comments)
    write_packing(final, out / "packing.vtu")
    write_packing(start, out / "start.txt", comments=comments)
    write_histogram_spec(reference, out / "reference_histograms.json")
    if settings.report:
        from morphopack.workflows.pipelines.reconstruction_report import write_report

        record["report"] = write_report(out, reference, start, final, record, report_settings(settings))
        record["goals"] = write_goals(out, reference, final, record, report_settings(settings))
    if checkpointer.saves or resume is not None:
        record["checkpoints"] = {"saved": checkpointer.saves, "resumed": resume is not None}
    with atomic_write(out / "run.json") as handle:
        json.dump(record, handle, indent=1, default=_jsonable)
        handle.write("\n")
    checkpointer.clear()
    return record


def volume_fraction(packing: Packing, container=None) -> float:
    """Σ (4/3)·π·r³ over the volume of the container (default and box: the packing's box volume fraction)."""
    if container is None or container.is_box:
        return packing.volume_fraction
    return float(np.sum(4.0 / 3.0 * math.pi * packing.radii**3) / container.volume(packing.lo, packing.hi))


def warn_overlapping(reference: Reference) -> None:
    """Print a one-line warning on stderr if the reference spheres overlap (they are used as they are)."""
    if reference.packing is not None:
        warn_if_overlapping(reference.packing, f"reference {reference.source}",
                            "its histograms are measured as given (centres)")


def _anneal_state(state, run, began):
    """The checkpoint of the annealing phase: the Annealing without its controller (rebuilt from the counts)."""
    state["wall"] = time.perf_counter() - began
    state["annealing"] = None if run is None else run.checkpoint_state()
    return state


def _restore_annealing(saved, control) -> Annealing:
    """An Annealing from :func:`_anneal_state`'s dict, driven by ``control`` (rebuilt on the same counts)."""
    return Annealing.restore(saved, control)


def _with_bar(work, total, desc, progress, initial=0):
    from tqdm import tqdm

    with tqdm(total=total, initial=initial, unit="move", unit_scale=True, disable=not progress, desc=desc,
              leave=False) as bar:
        work(bar)


def _jsonable(value):
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"{type(value).__name__} is not JSON serialisable")


# ---------------------------------------------------------------------- YADE engine
def run_annealing_in_yade(start: Packing, reference: Reference, options, workdir, steps_per_call=None,
                          yade="yade", timeout=None, two_point=None):
    """The annealing of ``start`` as a PyRunner engine in YADE (``yade_scripts/annealing.py``).

    The reference spheres, their window specs (region included) and metric
    go to YADE as files and a one-line table, and the two-point target
    (``two_point``, a box one) as ``two_point.npz``; the script runs
    :class:`packing.annealing.Annealing` with the same controllers, so the
    result equals the embedded run bit for bit. Returns (final packing, stats, history).
    """
    workdir = Path(workdir)
    workdir.mkdir(parents=True, exist_ok=True)
    write_packing(start, workdir / "start.txt")
    write_packing(reference.packing, workdir / "reference.txt")
    windows = ",".join(dict.fromkeys(f"{'x'.join(f'{v:g}' for v in s.shape)}@{s.step:g}" for s in reference.specs))
    region = "" if reference.region is None else ",".join(f"{v!r}" for v in reference.region)
    params = {"description": "anneal", "packing_file": "start.txt", "reference_file": "reference.txt",
              "windows": windows, "region": region, "metric": "emd", "out_dir": "."}
    for key in ("steps", "d0", "alpha", "epsilon", "seed"):
        if options.get(key) is not None:
            params[key] = options[key]
    params["strict"] = bool(options.get("strict", False))
    if two_point is not None:
        with atomic_path(workdir / "two_point.npz") as tmp:
            np.savez(tmp, B=two_point.B, dh=two_point.dh, density=two_point.density, weight=two_point.weight)
        params["two_point_file"] = "two_point.npz"
    if steps_per_call is not None:
        params["steps_per_call"] = int(steps_per_call)
    run_yade_script(YADE_SCRIPT, workdir, params, name="anneal", yade=yade, timeout=timeout,
                    outputs=(workdir / "anneal.txt", workdir / "anneal.stats.json"))
    final = read_packing(workdir / "anneal.txt")
    stats = json.loads((workdir / "anneal.stats.json").read_text(encoding="utf-8"))
    history = stats.pop("history")
    return final, stats, history


def aggregate_reference(settings, options, folder) -> Reference:
    """Synthetic aggregated reference carved from the matrix ``settings.reference`` (see :func:`scene_step`)."""
    from morphopack.packing.aggregates import aggregate_packing

    allowed = {"density", "semi_axes", "aggregate_fraction", "shape", "axis", "seed"}
    unknown = set(options) - allowed
    if unknown:
        raise InputError(f"[reconstruct.aggregates] unknown keys {sorted(unknown)}; allowed: {sorted(allowed)}")
    matrix = read_packing(settings.reference)
    result = aggregate_packing(matrix, options["density"], options["semi_axes"], options["aggregate_fraction"],
                               shape=options.get("shape", "ellipsoid"), axis=options.get("axis", 2),
                               seed=options.get("seed", 0))
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "reference.txt"
    write_packing(result.packing, path)
    info = {"aggregates": {"matrix": settings.reference, "aggregate_fraction": result.aggregate_fraction,
                           "inside_density": result.inside_density, "outside_density": result.outside_density,
                           "aggregates": int(len(result.aggregate_centres)),
                           "semi_axes": result.semi_axes.tolist(), "shape": options.get("shape", "ellipsoid")}}
    return packing_reference(result.packing, settings.windows, settings.region, str(path), "packing", info)


def _choice(name, value, allowed):
    if value not in allowed:
        raise InputError(f"unknown {name} {value!r}; choose one of {', '.join(allowed)}")
