"""DEM at scale: ``morphopack compact`` (LIGGGHTS) at N = 10⁴ and 10⁵ spheres, serial and ``mpirun -np 2``.

Scene: a Monte Carlo hard-sphere fluid (FCC at p = 0.55, 4·k³ spheres, 20
Metropolis sweeps) compressed isotropically in its periodic box by
``morphopack compact --packing FILE --density 0.66`` (deck
``liggghts_inputs/compress_packing.in``, density mode: a fixed number of
steps, ``--compact-steps`` then ``--relax-steps`` at rest, so that every run
makes the same steps whatever the process count), with the defaults of
``compact`` otherwise (Hertz contacts with tangential history, E = 1e8 Pa,
R = 1 mm, dt = 0.1 t_R). The run is short on purpose: what is measured is
the speed of a step, not a converged state.

Figures, per (N, processes): the LIGGGHTS loop time (the sum of the
``Loop time of T on P procs for S steps`` lines of the log: the time stepping
only, without start-up, reading the data file or writing the dump), steps/s,
atom-steps/s and ns per atom-step (loop time · processes / (N · steps): CPU
cost of a sphere-step, equal for every process count when MPI costs
nothing), the wall time of the whole ``compact`` call (start-up, files and
the final measurements included), and the parallel speed-up
T(serial)/T(np) with its efficiency speed-up/np. The load average is
recorded before and after every run: the machine is shared and has two
cores, so a second MPI process competes with the other jobs and the
speed-up is a lower bound of what two idle cores give.

    python benchmarks/dem_scale.py                 # N = 2048, 10976, 97556; np 1 and 2 (25 min on 2 loaded cores)
    python benchmarks/dem_scale.py --quick         # N = 2048 and 10976, fewer steps (< 1 min)
    python benchmarks/dem_scale.py --cells 29 --np 1,2,4 --hostfile hosts   # on a cluster
"""

from __future__ import annotations

import argparse
import os
import re
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _report import RESULTS, Machine, fmt, markdown_table, write_text  # noqa: E402

START_DENSITY, TARGET_DENSITY = 0.55, 0.66
_LOOP = re.compile(r"^Loop time of ([0-9.eE+-]+) on (\d+) procs? for (\d+) steps with (\d+) atoms")


def parse_args(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], epilog=__doc__.split("\n\n", 1)[1],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="N = 2048 and 10976, 300 + 150 steps (< 1 min)")
    parser.add_argument("--cells", default=None,
                        help="comma-separated FCC cells k per edge (N = 4k³); default 8,14,29 (2048, 10976, 97556)")
    parser.add_argument("--np", default="1,2", help="comma-separated MPI process counts (default 1,2)")
    parser.add_argument("--compact-steps", type=int, default=None, help="steps of the compression (default 600)")
    parser.add_argument("--relax-steps", type=int, default=None, help="steps at rest after it (default 300)")
    parser.add_argument("--hostfile", default=None,
                        help="an MPI hostfile: sets OMPI_MCA_orte_default_hostfile for the runs (cluster use)")
    parser.add_argument("--out", type=Path, default=None,
                        help="markdown file (default benchmarks/results/dem_scale[_quick].md)")
    args = parser.parse_args(argv)
    args.cells = [int(c) for c in (args.cells or ("8,14" if args.quick else "8,14,29")).split(",")]
    args.np = [int(p) for p in args.np.split(",")]
    args.compact_steps = args.compact_steps or (300 if args.quick else 600)
    args.relax_steps = args.relax_steps or (150 if args.quick else 300)
    if args.compact_steps % 10 or args.relax_steps % 10:
        parser.error("--compact-steps and --relax-steps must be multiples of 10")
    args.out = args.out or RESULTS / ("dem_scale_quick.md" if args.quick else "dem_scale.md")
    return args


def start_file(cells, folder) -> Path:
    """A periodic hard-sphere fluid of 4·cells³ spheres at p = 0.55 (FCC melted by 20 Metropolis sweeps)."""
    from morphopack.analysis.formats import write_packing
    from morphopack.packing.lattice import fcc_packing
    from morphopack.packing.montecarlo import MonteCarlo

    mc = MonteCarlo(fcc_packing(START_DENSITY, cells), move="metropolis", seed=1, tune_sweeps=10)
    mc.run(20)
    path = Path(folder) / f"start{cells}.txt"
    write_packing(mc.packing, path)
    return path


def loop_time(log) -> tuple[float, int, int]:
    """(seconds, steps, atoms) summed over the ``Loop time of ...`` lines of a LIGGGHTS log."""
    seconds, steps, atoms = 0.0, 0, 0
    for line in Path(log).read_text(encoding="utf-8", errors="replace").splitlines():
        match = _LOOP.match(line.strip())
        if match:
            seconds += float(match.group(1))
            steps += int(match.group(3))
            atoms = int(match.group(4))
    return seconds, steps, atoms


def measure(path, nproc, args, folder) -> dict:
    """One ``compact`` run: its loop time, steps, atoms, wall time and the load around it."""
    from morphopack.workflows.pipelines.compact import CompactSettings, compact

    settings = CompactSettings(packing=str(path), density=TARGET_DENSITY, np=nproc,
                               compact_steps=args.compact_steps, relax_steps=args.relax_steps,
                               chunk=min(1000, args.compact_steps), timeout=3600)
    out = Path(folder) / f"{path.stem}-np{nproc}"
    load = os.getloadavg()[0]
    began = time.perf_counter()
    record = compact(settings, out)
    wall = time.perf_counter() - began
    seconds, steps, atoms = loop_time(out / "liggghts" / "liggghts.log")
    return {"n": atoms or record["n"], "np": nproc, "steps": steps, "loop": seconds, "wall": wall,
            "engine_wall": record["wall_time_s"], "load_before": load, "load_after": os.getloadavg()[0],
            "density": record["final_density"], "contacts": record["contacts"]}


def table(rows) -> str:
    serial = {r["n"]: r for r in rows if r["np"] == 1}
    body = []
    for r in rows:
        base = serial.get(r["n"])
        speedup = base["loop"] / r["loop"] if base else None
        body.append([f"{r['n']:,}", r["np"], f"{r['steps']:,}", f"{r['loop']:.1f}", fmt(r["steps"] / r["loop"]),
                     fmt(r["n"] * r["steps"] / r["loop"]), f"{1e9 * r['loop'] * r['np'] / (r['n'] * r['steps']):.0f}",
                     f"{r['wall']:.1f}", "–" if speedup is None else f"{speedup:.2f}×",
                     "–" if speedup is None else f"{speedup / r['np']:.0%}",
                     f"{r['load_before']:.1f} → {r['load_after']:.1f}", f"{r['density']:.3f}", f"{r['contacts']:,}"])
    return markdown_table(["N", "processes", "steps", "loop (s)", "steps/s", "atom-steps/s", "ns per atom-step × np",
                           "compact wall (s)", "speed-up", "efficiency", "load before → after", "final p",
                           "contacts"], body)


def reading(rows) -> str:
    """One sentence: the speed-up at each N, and the smallest N at which the extra processes pay."""
    serial = {r["n"]: r for r in rows if r["np"] == 1}
    parts, pays = [], None
    for r in rows:
        if r["np"] > 1 and r["n"] in serial:
            gain = serial[r["n"]]["loop"] / r["loop"]
            parts.append(f"N = {r['n']:,}: {gain:.2f}× with {r['np']} processes")
            if gain > 1.0 and pays is None:
                pays = r["n"]
    where = (f"MPI starts to pay at N = {pays:,} on this machine" if pays is not None
             else "MPI did not pay at any N measured on this machine")
    return f"Reading: {'; '.join(parts)}; {where} (with its load: an idle cluster node pays earlier)."


def main(argv=None):
    args = parse_args(argv)
    machine = Machine("python benchmarks/dem_scale.py " + " ".join(sys.argv[1:] if argv is None else argv))
    if args.hostfile:
        os.environ["OMPI_MCA_orte_default_hostfile"] = str(Path(args.hostfile).resolve())
    rows = []
    with tempfile.TemporaryDirectory(prefix="dem-scale.") as tmp:
        for cells in args.cells:
            path = start_file(cells, tmp)
            for nproc in args.np:
                rows.append(measure(path, nproc, args, tmp))
                print(f"  N = {rows[-1]['n']:,}, np {nproc}: {rows[-1]}", flush=True)
    text = "\n".join([
        "# DEM at scale: `morphopack compact` with LIGGGHTS, serial and MPI",
        "",
        machine.line(),
        "",
        f"Periodic hard-sphere fluid at p = {START_DENSITY} compressed to p = {TARGET_DENSITY} "
        f"(`compact --packing FILE --density {TARGET_DENSITY} --compact-steps {args.compact_steps} "
        f"--relax-steps {args.relax_steps} --np P`), LIGGGHTS defaults of `compact`. Loop time: the time "
        "stepping of the LIGGGHTS log (`Loop time of ...`); ns per atom-step × np: the CPU cost of one "
        "sphere-step (constant across process counts when MPI costs nothing); speed-up: serial loop time over "
        "this one; compact wall: the whole command (start-up, data file, dump, final measurements).",
        "",
        table(rows),
        "",
        reading(rows),
        "",
    ])
    print()
    print(text)
    write_text(args.out, text)


if __name__ == "__main__":
    main()
