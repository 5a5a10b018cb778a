"""The YADE route against the embedded engine: ``generate --engine yade`` vs ``--engine embedded``, same bits.

Each case runs ``morphopack generate`` twice per repeat, once per engine,
from the same settings (FCC at p = 0.45, Metropolis, seed 1), as separate
processes, as a user runs them. Measured per engine (best of ``--repeats``):

- *command*: wall time of the whole command (interpreter, imports, numba
  kernels from their cache, start, run, check, outputs), and its CPU time
  (user + system of the process and of YADE, its child): on a shared
  machine the CPU ratio is the steadier one;
- *run*: ``run.json["wall_time_s"]``, the part after the start is built:
  the MC itself (embedded), or the whole YADE process (yade);
- for YADE, from the script's stats (``yade/mc.stats.json["yade"]["timings"]``):
  *start-up* (interpreter and YADE up to the script), *setup* (imports,
  kernels, MC state, scene), *O.run* (the PyRunner calls, body copies
  included) and the *copies* of centres into ``state.pos`` alone, with their
  count (once at the end unless another engine reads the bodies).

The ratios are yade / embedded of the same repeat's best; *same bits* says
whether the two ``packing.txt`` are identical byte for byte and the centres
equal as arrays. The goal is a run ratio within 1.2 for runs over 10 s.

    flock /tmp/morphopack-bench.lock python benchmarks/yade_route.py            # N = 4000, 20000 sweeps
    flock /tmp/morphopack-bench.lock python benchmarks/yade_route.py --quick    # N = 500, 2000 sweeps

Writes benchmarks/results/yade_route.md (``--quick``: yade_route_quick.md).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _report import RESULTS, Machine, fmt, markdown_table, write_text  # noqa: E402

from morphopack.analysis.formats import read_packing  # noqa: E402

ENGINES = ("embedded", "yade")


def parse_args(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="N = 500, 2000 sweeps (under a minute)")
    parser.add_argument("--cells", type=int, default=None, help="FCC cells per edge (N = 4k³; default 10, quick 5)")
    parser.add_argument("--sweeps", type=float, nargs="+", default=None,
                        help="sweeps of each case (default 20000, quick 2000)")
    parser.add_argument("--sweeps-per-call", type=float, default=10.0, help="--sweeps-per-call of the yade runs")
    parser.add_argument("--repeats", type=int, default=None, help="repeats per engine (default 2, quick 1)")
    return parser.parse_args(argv)


def run_generate(engine, cells, sweeps, per_call, out):
    """(command wall s, command CPU s, run.json, YADE stats or None) of one ``morphopack generate``."""
    command = [sys.executable, "-m", "morphopack.workflows.cli", "generate", "--density", "0.45", "--cells",
               str(cells), "--move", "metropolis", "--sweeps", repr(sweeps), "--seed", "1", "--engine", engine,
               "--sweeps-per-call", repr(per_call), "--no-progress", "--no-checkpoint", "-o", str(out)]
    began, times = time.perf_counter(), os.times()
    subprocess.run(command, check=True, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL)
    wall, after = time.perf_counter() - began, os.times()
    cpu = after.children_user + after.children_system - times.children_user - times.children_system
    record = json.loads((out / "run.json").read_text())
    stats = out / "yade" / "mc.stats.json"
    return wall, cpu, record, json.loads(stats.read_text())["yade"] if engine == "yade" else None


def measure_case(cells, sweeps, per_call, repeats, scratch):
    """Best-of-``repeats`` measurements of both engines and whether their packings are the same bits."""
    best = {}
    for repeat in range(repeats):
        for engine in ENGINES:
            out = scratch / f"{engine}-{cells}-{sweeps:g}-{repeat}"
            wall, cpu, record, yade = run_generate(engine, cells, sweeps, per_call, out)
            if engine not in best or wall < best[engine]["command"]:
                best[engine] = {"command": wall, "cpu": cpu, "run": record["wall_time_s"], "n": record["n"],
                                "rate": record["kernel_trial_moves_per_s"], "yade": yade, "out": out}
    a, b = (best[e]["out"] / "packing.txt" for e in ENGINES)
    same = a.read_bytes() == b.read_bytes() and np.array_equal(read_packing(a).centres, read_packing(b).centres)
    return best, same


def rows_of(sweeps, best, same):
    emb, yade = best["embedded"], best["yade"]
    timings = yade["yade"].get("timings", {})  # (older scripts record none)
    return [
        [f"{sweeps:g}", "embedded", fmt(emb["command"]), fmt(emb["cpu"]), fmt(emb["run"]), fmt(emb["rate"] / 1e6), "",
         "", "", "", "", "", "", "", ""],
        [f"{sweeps:g}", "yade", fmt(yade["command"]), fmt(yade["cpu"]), fmt(yade["run"]), fmt(yade["rate"] / 1e6),
         fmt(timings.get("startup")), fmt(timings.get("setup")), fmt(timings.get("run")),
         fmt(timings.get("body_copies")), str(yade["yade"].get("body_copies", yade["yade"]["pyrunner_calls"])),
         f"{yade['command'] / emb['command']:.2f}", f"{yade['cpu'] / emb['cpu']:.2f}", f"{yade['run'] / emb['run']:.2f}",
         "yes" if same else "NO"],
    ]


def main(argv=None) -> int:
    args = parse_args(argv)
    cells = args.cells or (5 if args.quick else 10)
    sweeps_list = args.sweeps or ([2000.0] if args.quick else [20000.0])
    repeats = args.repeats or (1 if args.quick else 2)
    machine = Machine("python benchmarks/yade_route.py" + " ".join([""] + (argv or sys.argv[1:])))
    rows = []
    with tempfile.TemporaryDirectory(prefix="yade_route.") as scratch:
        for sweeps in sweeps_list:
            best, same = measure_case(cells, sweeps, args.sweeps_per_call, repeats, Path(scratch))
            rows += rows_of(sweeps, best, same)
            n = best["embedded"]["n"]
    header = ["sweeps", "engine", "command (s)", "command CPU (s)", "run (s)", "kernel (10⁶ moves/s)",
              "YADE start-up (s)", "setup (s)", "O.run (s)", "copies (s)", "copies", "ratio command", "ratio CPU",
              "ratio run", "same bits"]
    table = markdown_table(header, rows, align="rl" + "r" * 12 + "c")
    text = (f"# The YADE route against the embedded engine\n\n{machine.line()}\n\n"
            f"`generate --density 0.45 --cells {cells} --move metropolis --seed 1` (N = {n}), "
            f"`--sweeps-per-call {args.sweeps_per_call:g}` for YADE, best of {repeats}; ratios yade / embedded.\n\n"
            f"{table}\n")
    print(text)
    write_text(RESULTS / ("yade_route_quick.md" if args.quick else "yade_route.md"), text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
