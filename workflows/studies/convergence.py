"""``morphopack study``: the convergence study (paper's Fig. 3) and the pressure check.

``morphopack study convergence``
    For every density p, seed and move rule: FCC (k³ cells, N = 4k³) →
    Monte Carlo, C_c (mean over x, y, z) and Q6 recorded every K sweeps
    and/or at geometric marks; convergence judged against a disordered
    reference at the same p, N and box (definition in
    :mod:`workflows.study_convergence`). Independent runs go to a process
    pool or, with ``--scheduler``, to a Dask cluster
    (:mod:`~morphopack.workflows.runtime.cluster`); every run is determined by
    (p, k, seed, move, settings). Outputs in
    DIR: ``convergence.csv``, ``reference.csv``, ``summary.csv``,
    ``summary.md``, ``convergence.png``, ``q6.png``, ``sweeps_to_converge.png``,
    and the per-run records under ``runs/`` (reused by a later invocation
    with the same settings, so ``--move paper`` then ``--move metropolis``
    into one DIR gives the comparison table).

``morphopack study pressure``
    Z = 1 + 4p·g(2R⁺) against Carnahan–Starling (:mod:`workflows.study_pressure`).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from morphopack.packing.errors import InputError
from morphopack.packing.lattice import check_density, fcc_packing

from morphopack.analysis.atomic import atomic_write

from morphopack.workflows.runtime import checkpoint, cluster, deferred
from morphopack.workflows.studies import verdict as definition
from morphopack.workflows.studies.tables import write_csv


MOVES = ("paper", "metropolis")
CONVERGENCE_DESCRIPTION = (
    "For every density, seed and move rule: FCC (k^3 cells, N = 4k^3) -> Monte Carlo, recording C_c (mean over "
    "x, y, z) and Q6; convergence is judged against disordered reference fluids of the same N and box grown from "
    "RSA (definition in summary.md and workflows/study_convergence.py). Writes convergence.csv, reference.csv, "
    "summary.csv, summary.md, convergence.png, q6.png, sweeps_to_converge.png and runs/*.json (reused by a later "
    "call with the same settings: --move paper then --move metropolis into one folder gives the comparison).")
#: The settings of a study, in its output folder (read by --resume DIR).
SETTINGS_FILE = "study.json"
#: What a failed or interrupted study keeps for the next call to reuse (its output folder is rolled back
#: otherwise): the finished runs' records, the reference fluids and the settings.
REUSABLE = ("runs", "references", SETTINGS_FILE)
#: Seeds of the reference fluids: RSA + growth, then their Monte Carlo.
REFERENCE_GROWTH_SEED = 100_000
REFERENCE_MC_SEED = 200_000


@dataclass
class ConvergenceStudySettings:
    """Parameters of ``morphopack study convergence`` (see its --help)."""

    densities: list
    seeds: int = 3
    first_seed: int = 1
    cells: int = 7
    sweeps: float = 100_000.0
    track_every: float | None = None
    track_per_decade: int | None = 4
    moves: list = field(default_factory=lambda: ["paper"])
    jobs: int = 2
    reference_seeds: int = 3
    reference_samples: int = 8
    reference_equilibration: float = 2000.0
    reference_spacing: float = 1000.0
    early_stop: float = 4.0
    window: int = definition.WINDOW
    radius: float = 1.0
    checkpoint_every: float | None = checkpoint.EVERY  # seconds between checkpoints of a run (None: none)

    def validate(self) -> None:
        if not self.densities:
            raise InputError("--densities: give at least one density")
        for p in self.densities:
            check_density(p)
        for move in self.moves:
            if move not in MOVES:
                raise InputError(f"unknown move {move!r}; choose from {', '.join(MOVES)}")
        for name in ("seeds", "cells", "jobs", "reference_seeds", "window"):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= 1):
                raise InputError(f"--{name.replace('_', '-')} must be a positive integer, got {value!r}")
        if not (isinstance(self.reference_samples, int) and self.reference_samples >= 4):
            raise InputError(f"--reference-samples must be an integer >= 4, got {self.reference_samples!r}")
        if not (self.sweeps > 0 and math.isfinite(self.sweeps)):
            raise InputError(f"--sweeps must be a positive number, got {self.sweeps!r}")
        if self.track_every is None and self.track_per_decade is None:
            raise InputError("give --track-every K and/or --track-per-decade M")
        if self.first_seed < 0:
            raise InputError(f"--first-seed must be >= 0, got {self.first_seed!r}")
        # B(h) of a periodic box dips to 0 at h = L (a sphere's own image is not
        # "another sphere"), so C_c on [2R, 10R] needs L − 2R ≥ 10R
        side = fcc_packing(max(self.densities), self.cells, self.radius).box_size[0]
        if side < 12 * self.radius:
            needed = math.ceil(12 * self.radius * self.cells / side)  # the side grows as the cells
            raise InputError(f"--cells {self.cells} gives a box side {side:.3g} < 12R at p = {max(self.densities)}: "
                             f"C_c on [2R, 10R] would see the spheres' own periodic images; use --cells >= {needed}")

    @property
    def n(self) -> int:
        return 4 * self.cells**3

    def marks(self):
        from morphopack.workflows.studies.tracking import track_marks

        return track_marks(self.sweeps, self.track_every, self.track_per_decade)

    def run_key(self) -> dict:
        """What determines one run (cached runs with the same key are reused)."""
        keys = ("cells", "sweeps", "track_every", "track_per_decade", "early_stop", "window", "radius",
                "reference_seeds", "reference_samples", "reference_equilibration", "reference_spacing")
        return {k: getattr(self, k) for k in keys}


# --------------------------------------------------------------------------- worker tasks


def _init_worker():
    """Pool initializer: one thread for freud, kernels compiled and warm."""
    try:
        import freud

        freud.parallel.set_num_threads(1)
    except Exception:  # pragma: no cover - freud missing is reported by the first metric
        pass
    from morphopack.packing.montecarlo import MonteCarlo

    from morphopack.workflows.studies.tracking import packing_metrics

    warm = fcc_packing(0.3, 2)
    for move in MOVES:
        MonteCarlo(warm, move=move, seed=0).run(1)
    packing_metrics(warm)


def _tag(density, move=None, seed=None):
    tag = f"p{density:.4f}"
    if move is not None:
        tag += f"_{move}"
    if seed is not None:
        tag += f"_s{seed}"
    return tag


def _grow_task(density, cells, ref, radius, path):
    from morphopack.analysis.formats import write_packing

    from morphopack.workflows.studies.reference import grown_fluid

    packing, info = grown_fluid(density, cells, REFERENCE_GROWTH_SEED + ref, radius)
    write_packing(packing, path)
    return info


def _reference_task(density, move, ref, grown_path, equilibration, samples, spacing):
    from morphopack.analysis.formats import read_packing

    from morphopack.workflows.studies.reference import reference_samples
    from morphopack.workflows.studies.tracking import packing_metrics

    rows, info = reference_samples(read_packing(grown_path), move, REFERENCE_MC_SEED + ref, packing_metrics,
                                   equilibration, samples, spacing)
    return {"samples": rows, **info}


def _run_task(density, seed, move, settings_dict, reference_dict, path):
    """One FCC -> MC run, checkpointed into ``runs/<tag>.checkpoint.npz`` and continued from it if present."""
    from morphopack.packing.montecarlo import MonteCarlo

    settings = ConvergenceStudySettings(**settings_dict)
    reference = definition.Reference(**reference_dict)
    path = Path(path)
    name = path.stem + "." + checkpoint.FILENAME
    what = {"density": density, "seed": seed, "move": move, "key": settings.run_key(), "reference": reference_dict}
    saver = checkpoint.Checkpointer(path.parent, "study-run", settings.checkpoint_every,
                                    enabled=settings.checkpoint_every is not None, name=name)
    state = checkpoint.resumable(path.parent, "study-run", what, name)
    if state is None:
        engine = MonteCarlo(fcc_packing(density, settings.cells, settings.radius), move=move, seed=seed,
                            tune_sweeps=20 if move == "metropolis" else 0)
        state = {"settings": what, "engine": engine}
    engine = state["engine"]
    stop = definition.early_stop(reference, settings.early_stop, settings.window)
    history = checkpoint.run_tracked(engine, settings.marks(), state, saver, lambda: state, stop=stop)
    result = definition.converged_at(history, reference, settings.window)
    record = {
        "density": density, "seed": seed, "move": move, "n": engine.packing.n, "key": settings.run_key(),
        "history": history, "convergence": asdict(result), "reference": reference_dict,
        "stats": {k: v for k, v in engine.stats().items() if isinstance(v, (int, float, str))},
        "loadavg": list(os.getloadavg()),
    }
    _write_json(path, record)
    # the record is this run's output: its checkpoint goes now, in this worker (a forked pool worker would
    # otherwise queue the removal on a copy of the parent's transaction that never commits)
    with deferred.collecting() as removal:
        saver.clear()
    for action in removal:
        action()
    return record


def _write_json(path, data):
    with atomic_write(path) as handle:
        json.dump(data, handle, indent=1)
        handle.write("\n")


def read_json(path):
    try:
        return json.loads(Path(path).read_text(encoding="utf-8"))
    except (FileNotFoundError, json.JSONDecodeError):
        return None


# --------------------------------------------------------------------------- orchestration


def _pool_map(pool, tasks, desc, progress):
    """Run (key, function, args) tasks with :func:`runtime.cluster.map`; return {key: result}."""
    results = cluster.map(pool, [(fn, args) for _, fn, args in tasks], desc, progress)
    return {key: result for (key, _, _), result in zip(tasks, results)}


def references(settings: ConvergenceStudySettings, out: Path, pool, progress=True) -> dict:
    """{(density, move): (Reference, extra dict)}; cached under out/references/."""
    from morphopack.analysis.order import q6_random_reference

    folder = out / "references"
    folder.mkdir(parents=True, exist_ok=True)
    ref_key = {k: settings.run_key()[k] for k in ("cells", "radius", "reference_seeds", "reference_samples",
                                                 "reference_equilibration", "reference_spacing")}
    wanted = [(p, m) for p in settings.densities for m in settings.moves]
    done, missing = {}, []
    for p, m in wanted:
        cached = read_json(folder / f"{_tag(p, m)}.json")
        if cached and cached.get("key") == ref_key:
            done[(p, m)] = cached
        else:
            missing.append((p, m))
    grow = []
    for p in sorted({p for p, _ in missing}, reverse=True):
        for r in range(settings.reference_seeds):
            path = folder / f"grown_{_tag(p)}_k{settings.cells}_r{r}.npz"
            if not path.exists():
                grow.append(((p, r), _grow_task, (p, settings.cells, r, settings.radius, path)))
    _pool_map(pool, grow, "grow reference fluids", progress)
    sample_tasks = [
        ((p, m, r), _reference_task,
         (p, m, r, folder / f"grown_{_tag(p)}_k{settings.cells}_r{r}.npz", settings.reference_equilibration,
          settings.reference_samples, settings.reference_spacing))
        for p, m in sorted(missing, reverse=True) for r in range(settings.reference_seeds)
    ]
    sampled = _pool_map(pool, sample_tasks, "sample reference fluids", progress)
    # in a worker too: freud sums Q6 in float32 over its threads, one thread per worker gives the same bits
    poisson, = cluster.map(pool, [(q6_random_reference, (settings.n, 12, 7, 20))]) if missing else [None]
    for p, m in missing:
        groups = [sampled[(p, m, r)]["samples"] for r in range(settings.reference_seeds)]
        cc = [[row["Cc"] for row in g] for g in groups]
        q6 = [[row["Q6"] for row in g] for g in groups]
        ref = definition.reference_from_samples(cc, q6)
        record = {"key": ref_key, "density": p, "move": m, "reference": ref.as_dict(),
                  "poisson_q6_mean": float(poisson.mean()), "poisson_q6_std": float(poisson.std(ddof=1)),
                  "samples": groups,
                  "acceptance": [sampled[(p, m, r)]["acceptance"] for r in range(settings.reference_seeds)]}
        _write_json(folder / f"{_tag(p, m)}.json", record)
        done[(p, m)] = record
    return {k: (definition.Reference(**v["reference"]), v) for k, v in done.items()}


def run_convergence_study(settings: ConvergenceStudySettings, out_dir, progress=True, scheduler=None) -> dict:
    """Run (or reuse) every run and reference, then write the tables and plots.

    The runs go to ``settings.jobs`` local processes, or with ``scheduler``
    (``tcp://HOST:8786``) to the workers of that Dask scheduler, which must
    see ``out_dir`` under the same absolute path (a lost run continues from
    its checkpoint in ``runs/``). The results do not depend on where they ran.

    Returns
    -------
    dict
        {"summary": list of summary rows, "files": list of written paths}.
    """
    settings.validate()
    out = Path(out_dir).absolute()  # the workers' working folder may differ
    with cluster.executor(scheduler, settings.jobs, initializer=_init_worker) as pool:  # a bad address writes nothing
        (out / "runs").mkdir(parents=True, exist_ok=True)
        _write_json(out / SETTINGS_FILE, asdict(settings))  # for --resume DIR
        try:
            refs = references(settings, out, pool, progress)
            _pool_map(pool, _run_tasks(settings, out, refs), "FCC -> MC runs", progress)
        except InputError as error:  # e.g. a growth that stalls: the work finished so far stays for a rerun
            kept = ", ".join(str(out / name) for name in REUSABLE)
            raise InputError(f"{error}; the finished work ({kept}) is kept: a rerun into {out} reuses it") from None
    return write_outputs(settings, out, refs)


def _run_tasks(settings, out, refs) -> list:
    """The FCC → MC runs not yet finished with these settings (a record in ``out/runs`` with the same key)."""
    tasks = []
    for p in sorted(settings.densities, reverse=True):
        for move in settings.moves:
            for seed in range(settings.first_seed, settings.first_seed + settings.seeds):
                path = out / "runs" / f"{_tag(p, move, seed)}_k{settings.cells}.json"
                cached = read_json(path)
                if cached and cached.get("key") == settings.run_key():
                    continue
                tasks.append(((p, move, seed), _run_task,
                              (p, seed, move, asdict(settings), refs[(p, move)][0].as_dict(), path)))
    return tasks


def _load_runs(settings, out):
    runs = []
    for path in sorted((out / "runs").glob(f"*_k{settings.cells}.json")):
        record = read_json(path)
        if record and record.get("key") == settings.run_key():
            runs.append(record)
    return runs


def write_outputs(settings, out, refs) -> dict:
    """convergence.csv, reference.csv, summary.csv/.md and the PNGs from the run records in out/runs."""
    from morphopack.workflows.plotting.convergence import convergence_figure, q6_figure, sweeps_figure

    runs = _load_runs(settings, out)
    # references of other moves/densities present in out/runs (earlier invocations)
    for record in runs:
        key = (record["density"], record["move"])
        if key not in refs:
            cached = read_json(out / "references" / f"{_tag(*key)}.json")
            if cached:
                refs[key] = (definition.Reference(**cached["reference"]), cached)
    for record in runs:
        # recomputed from the history, so the outputs follow the definition in this code
        ref = refs[(record["density"], record["move"])][0]
        record["convergence"] = asdict(definition.converged_at(record["history"], ref, record["key"]["window"]))
    files = []
    rows = []
    for record in runs:
        for h in record["history"]:
            rows.append([record["density"], record["seed"], record["move"], h["sweep"], h["Cc"], h["Q6"],
                         h["wall_time_s"], h.get("cpu_time_s"), h["acceptance"]])
    files.append(write_csv(out / "convergence.csv",
                            ["density", "seed", "move", "sweep", "Cc", "Q6", "wall_time_s", "cpu_time_s", "acceptance"],
                            rows))
    ref_rows = []
    for (p, m), (ref, extra) in sorted(refs.items()):
        ref_rows.append([p, m, ref.plateau, ref.scatter, ref.band, ref.q6_mean, ref.q6_std, ref.q6_threshold,
                         extra["poisson_q6_mean"], extra["poisson_q6_std"], ref.samples, ref.stationary,
                         ref.drift_sigmas])
    files.append(write_csv(out / "reference.csv",
                            ["density", "move", "plateau_Cc", "scatter_Cc", "band_Cc", "q6_mean", "q6_std",
                             "q6_threshold", "poisson_q6_mean", "poisson_q6_std", "samples", "stationary",
                             "drift_sigmas"], ref_rows))
    summary = summary_rows(runs, refs)
    columns = ["density", "move", "n", "seeds", "converged", "median_sweeps", "min_sweeps", "max_sweeps",
               "median_wall_s", "min_wall_s", "max_wall_s", "median_cpu_s", "min_cpu_s", "max_cpu_s", "late_Cc", "plateau_Cc", "band_Cc", "final_Q6",
               "q6_threshold", "never"]
    files.append(write_csv(out / "summary.csv", columns, [[row.get(c) for c in columns] for row in summary]))
    with atomic_write(out / "summary.md") as handle:
        handle.write(summary_markdown(settings, summary, refs))
    files.append(out / "summary.md")
    files.append(convergence_figure(runs, refs, out / "convergence.png"))
    files.append(q6_figure(runs, refs, out / "q6.png"))
    files.append(sweeps_figure(summary, out / "sweeps_to_converge.png"))
    return {"summary": summary, "files": [str(f) for f in files]}


def summary_rows(runs, refs) -> list[dict]:
    """One row per (density, move): :func:`study_convergence.summarize` plus checks."""
    groups = {}
    for record in runs:
        groups.setdefault((record["density"], record["move"]), []).append(record)
    rows = []
    for (p, m), records in sorted(groups.items(), key=lambda kv: (kv[0][1], kv[0][0])):
        ref = refs[(p, m)][0]
        results = [definition.Convergence(**r["convergence"]) for r in records]
        row = {"density": p, "move": m, "n": records[0]["n"]}
        row.update(definition.summarize(results, len(records)))
        late = [h["Cc"] for r, c in zip(records, results) if c.converged
                for h in r["history"][c.index:]]
        row["late_Cc"] = float(np.median(late)) if late else None
        row["final_Q6"] = float(np.median([r["history"][-1]["Q6"] for r in records]))
        row["plateau_Cc"], row["band_Cc"], row["q6_threshold"] = ref.plateau, ref.band, ref.q6_threshold
        row.setdefault("never", "")
        rows.append(row)
    return rows


def _fmt(value, digits=3):
    if value is None:
        return "—"
    if isinstance(value, float):
        if math.isinf(value):
            return "never"
        if value.is_integer() and 1 <= abs(value) < 1e7:
            return str(int(value))
        return f"{value:.{digits}g}"
    return str(value)


def summary_markdown(settings, summary, refs) -> str:
    """The summary.md text: definition, per-move tables, the comparison table."""
    lines = [
        "# Convergence of FCC → Monte Carlo to the disordered state",
        "",
        f"N = {summary[0]['n'] if summary else settings.n} spheres (FCC k = {settings.cells}), R = {settings.radius:g}, "
        f"periodic cube; up to {settings.sweeps:g} sweeps; records at sweep 0"
        + (f", every {settings.track_every:g} sweeps" if settings.track_every else "")
        + (f", {settings.track_per_decade} per decade" if settings.track_per_decade else "")
        + f"; early stop at {settings.early_stop:g}× the convergence sweep.",
        "",
        "## Definition of converged",
        "",
        "Reference: for each density and move rule, "
        f"{settings.reference_seeds} disordered packings of the same N, R and box grown from RSA "
        "(p₀ = min(p, 0.30), radii grown under Metropolis MC), equilibrated "
        f"{settings.reference_equilibration:g} sweeps with the same move rule, then "
        f"{settings.reference_samples} snapshots {settings.reference_spacing:g} sweeps apart.",
        "Plateau P = mean C_c of the snapshots (C_c = mean over x, y, z), σ = std of one snapshot; "
        f"band Δ = max({definition.RELATIVE_BAND:g}·P, {definition.SIGMAS:g}σ) (the fluid plateau is ~1e-4 and one "
        "snapshot scatters by 15–25 %, so the 3σ band applies); Q6* = mean + 3·std of the snapshots' Q6.",
        f"A run is converged at the first record s_c from which {settings.window} consecutive records have "
        "|C_c − P| ≤ Δ **and** Q6 < Q6*. Sweeps = trial moves per sphere; wall s = Monte Carlo kernel wall "
        "time at s_c, CPU s = CPU time of the worker in the Monte Carlo (both exclude the measurements; CPU s "
        "is the wall time of an idle core and does not grow when other processes share the cores). "
        "Median and min–max over seeds; a (density, move) with "
        "half of the seeds or fewer converged is reported as never, with the reason.",
        "",
    ]
    for move in sorted({row["move"] for row in summary}):
        lines += [f"## Move rule `{move}`", "",
                  "| p | converged | sweeps to converge: median [min–max] | wall s: median [min–max] | CPU s: median | late C_c / plateau P ± Δ | final Q6 / Q6* | why never |",
                  "|---|---|---|---|---|---|---|---|"]
        for row in (r for r in summary if r["move"] == move):
            if "median_sweeps" in row:
                sweeps = f"{_fmt(row['median_sweeps'])} [{_fmt(row['min_sweeps'])}–{_fmt(row['max_sweeps'])}]"
                wall = f"{_fmt(row['median_wall_s'])} [{_fmt(row['min_wall_s'])}–{_fmt(row['max_wall_s'])}]"
            else:
                sweeps = wall = "never"
            lines.append(
                f"| {row['density']:.2f} | {row['converged']}/{row['seeds']} | {sweeps} | {wall} | "
                f"{_fmt(row.get('median_cpu_s'))} | "
                f"{_fmt(row['late_Cc'])} / {_fmt(row['plateau_Cc'])} ± {_fmt(row['band_Cc'], 2)} | "
                f"{_fmt(row['final_Q6'])} / {_fmt(row['q6_threshold'])} | {row['never'] or ''} |")
        lines.append("")
    lines += comparison_lines(summary)
    lines += ["## References", "", "| p | move | plateau P | σ (one snapshot) | Q6 mean ± std | Q6* | Poisson Q6 mean ± std | stationary (drift σ) |",
              "|---|---|---|---|---|---|---|---|"]
    for (p, m), (ref, extra) in sorted(refs.items()):
        lines.append(f"| {p:.2f} | {m} | {ref.plateau:.3g} | {ref.scatter:.2g} | {ref.q6_mean:.4f} ± {ref.q6_std:.4f} | "
                     f"{ref.q6_threshold:.4f} | {extra['poisson_q6_mean']:.4f} ± {extra['poisson_q6_std']:.4f} | "
                     f"{'yes' if ref.stationary else 'NO'} ({ref.drift_sigmas:.1f}) |")
    lines.append("")
    return "\n".join(lines)


def comparison_lines(summary) -> list[str]:
    """Markdown comparison of the move rules per density (wall seconds to converge)."""
    moves = sorted({row["move"] for row in summary})
    if len(moves) < 2 or not {"paper", "metropolis"} <= set(moves):
        return []
    by = {(r["density"], r["move"]): r for r in summary}
    lines = ["## Which rule converges faster per second of wall time", "",
             "Seconds of one core in the Monte Carlo (CPU s, equal to wall s on an idle core); wall s as measured "
             "in this run beside it.", "",
             "| p | paper: sweeps / CPU s / wall s | metropolis: sweeps / CPU s / wall s | faster per second | "
             "CPU-time ratio paper/metropolis |",
             "|---|---|---|---|---|"]
    for p in sorted({r["density"] for r in summary}):
        a, b = by.get((p, "paper")), by.get((p, "metropolis"))
        if a is None or b is None:
            continue
        wa, wb = a.get("median_cpu_s", a.get("median_wall_s")), b.get("median_cpu_s", b.get("median_wall_s"))
        if wa is None and wb is None:
            verdict, ratio = "neither converges", "—"
        elif wb is None:
            verdict, ratio = "paper (metropolis never)", "—"
        elif wa is None:
            verdict, ratio = "metropolis (paper never)", "—"
        else:
            verdict = "paper" if wa < wb else "metropolis"
            ratio = f"{wa / wb:.2f}" if wb > 0 else "—"
        lines.append(f"| {p:.2f} | {_fmt(a.get('median_sweeps'))} / {_fmt(wa)} / {_fmt(a.get('median_wall_s'))} | "
                     f"{_fmt(b.get('median_sweeps'))} / {_fmt(wb)} / {_fmt(b.get('median_wall_s'))} | {verdict} | "
                     f"{ratio} |")
    lines.append("")
    return lines


