"""Throughput of the Monte Carlo translation engine against a textbook baseline.

For every size N, volume fraction p and move rule: an FCC packing
(packing.lattice.fcc_packing, N = 4·k³ with k = round((N/4)^(1/3))) is
translated for ``--warmup`` sweeps (not timed), then timed for ``--sweeps``
sweeps (kernel time only, JIT compilation excluded by a warm-up run on a tiny
packing). The baseline (packing/reference_mc.py: 27-cell linked-list MC,
same move rule and random stream) starts from the same warmed-up state and is
timed for ``--baseline-sweeps`` sweeps. Single thread.

Checkerboard table (``--threads``): Metropolis with the domain-decomposed
schedule (packing/_mc_parallel_kernel.py) at ``--parallel-sizes`` and
``--parallel-density``, timed on 1, 2, … threads from one warmed-up state
(same trajectory on every thread count), beside the sequential Metropolis
schedule timed in the same run from the same start: trial moves/s, per core
(divided by the threads), speed-up over one thread and over the sequential
schedule.

Two runs at once (``--concurrent``, at the checkerboard sizes): the
sequential Metropolis schedule timed alone in one process, then in two
processes started together (synchronised by a barrier), each on its own core.
Each one's rate over the solo rate says what the second core adds to work of
that kind on this machine: 1 for independent cores; less when the two share a
physical core's execution units (virtual CPUs that are hyperthreads of one
core) or the memory bandwidth. It bounds any speed-up from 1 to 2 threads.

Peak memory is the tracemalloc peak while the engine is built and run (the
numpy arrays of its state and temporaries; the FCC packing itself excluded).

    python benchmarks/mc_throughput.py            # full table (a few minutes)
    python benchmarks/mc_throughput.py --quick    # N = 1e4 and 1e5, p = 0.5
    python benchmarks/mc_throughput.py --moves --parallel-sizes 1e4 1e6   # the checkerboard table only

The markdown table is printed and written to benchmarks/results/mc_throughput.md.
"""

from __future__ import annotations

import argparse
import copy
import datetime
import math
import os
import pickle
import sys
import time
import tracemalloc
from pathlib import Path

import numba
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from morphopack.packing.reference_mc import BaselineMC  # noqa: E402
from _report import cpu_name, markdown_table, write_text  # noqa: E402

from morphopack.packing.lattice import fcc_packing  # noqa: E402
from morphopack.packing.montecarlo import MonteCarlo  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results" / "mc_throughput.md"
QUICK_RESULTS = RESULTS.with_name("mc_throughput_quick.md")
CHECKERBOARD_RESULTS = RESULTS.with_name("mc_throughput_checkerboard.md")


def parse_args(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="small run: N = 1e4, 1e5 and p = 0.5, fewer sweeps")
    parser.add_argument("--sizes", type=float, nargs="+", default=[1e4, 1e5, 1e6], help="numbers of spheres N")
    parser.add_argument("--densities", type=float, nargs="+", default=[0.30, 0.50, 0.55], help="volume fractions p")
    parser.add_argument("--moves", nargs="*", default=["paper", "metropolis"], choices=["paper", "metropolis"],
                        help="move rules of the sequential table (none: skip it)")
    parser.add_argument("--threads", type=int, nargs="*", default=[1, 2],
                        help="thread counts of the checkerboard table (none: skip it; default 1 2)")
    parser.add_argument("--parallel-sizes", type=float, nargs="+", default=[1e4, 1e6],
                        help="numbers of spheres N of the checkerboard table (default 1e4 1e6)")
    parser.add_argument("--parallel-density", type=float, default=0.50, help="volume fraction of that table")
    parser.add_argument("--parallel-sweeps", type=int, default=5, help="timed sweeps per case of that table")
    parser.add_argument("--sweeps", type=float, default=10.0, help="timed engine sweeps per case (default 10)")
    parser.add_argument("--warmup", type=float, default=10.0, help="untimed sweeps from FCC first (default 10)")
    parser.add_argument("--baseline-sweeps", type=float, default=2.0, help="timed baseline sweeps (default 2)")
    parser.add_argument("--repeats", type=int, default=3,
                        help="timings per case, each from the same warmed-up state; the fastest counts (default 3)")
    parser.add_argument("--min-moves", type=float, default=4e6,
                        help="small N: repeat the timing until this many trial moves are timed (default 4e6; "
                             "a quarter of it for the baseline)")
    parser.add_argument("--concurrent", action=argparse.BooleanOptionalAction, default=True,
                        help="time two single-thread runs at once against one alone (default: yes)")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--out", type=Path, default=None,
                        help=f"markdown output (default {RESULTS}; with --quick {QUICK_RESULTS}; the checkerboard "
                        f"table alone, --moves with no rule, {CHECKERBOARD_RESULTS})")
    args = parser.parse_args(argv)
    if args.out is None:
        args.out = QUICK_RESULTS if args.quick else RESULTS if args.moves else CHECKERBOARD_RESULTS
    if args.quick:
        args.sizes, args.densities = [1e4, 1e5], [0.50]
        args.sweeps, args.warmup, args.baseline_sweeps = 5.0, 3.0, 1.0
        args.parallel_sizes, args.parallel_sweeps = [1e4, 1e5], 3
    return args


def warm_up_jit():
    """Compile (or load) every kernel on a tiny packing, outside the timings."""
    tiny = fcc_packing(0.5, 2)
    for move in ("paper", "metropolis"):
        MonteCarlo(tiny, move=move, tune_sweeps=1 if move == "metropolis" else 0).run(2)
        BaselineMC(tiny, move=move).run_moves(100)
    for threads in (1, 2):
        MonteCarlo(fcc_packing(0.5, 10), move="metropolis", schedule="checkerboard", skin=0.4, threads=threads).run(2)


def _timed_process(n_target, density, args, barrier, results):
    """One sequential Metropolis run in this process: warm up, wait at ``barrier``, time; put moves/s on ``results``."""
    mc = MonteCarlo(fcc_packing(density, round((n_target / 4) ** (1 / 3))), move="metropolis", seed=args.seed)
    mc.run(args.warmup)
    moves = int(max(args.parallel_sweeps * mc.n, args.min_moves))
    barrier.wait()
    began = time.process_time()
    mc.run_moves(moves)
    results.put(moves / (time.process_time() - began))


def concurrent_rates(n_target, density, args):
    """(solo rate, [rates of two runs at once]) of the sequential Metropolis schedule, best of ``args.repeats``."""
    import multiprocessing

    context = multiprocessing.get_context("fork")
    best = {1: [0.0], 2: [0.0, 0.0]}
    for _ in range(args.repeats):
        for count in (1, 2):
            barrier, results = context.Barrier(count), context.Queue()
            workers = [context.Process(target=_timed_process, args=(n_target, density, args, barrier, results))
                       for _ in range(count)]
            for worker in workers:
                worker.start()
            rates = sorted(results.get() for _ in workers)
            for worker in workers:
                worker.join()
            best[count] = [max(a, b) for a, b in zip(best[count], rates)]
    return best[1][0], best[2]


def concurrent_table(rows):
    body = [[f"{r['n']:,}", f"{r['p']:.2f}", f"{r['solo']:.3g}", " / ".join(f"{x:.3g}" for x in r["pair"]),
             f"{min(r['pair']) / r['solo']:.2f}–{max(r['pair']) / r['solo']:.2f}",
             f"{sum(r['pair']) / r['solo']:.2f}×"] for r in rows]
    return markdown_table(["N", "p", "one run alone (trial moves/CPU s)", "each of two at once", "each / alone",
                           "two together / alone"], body, align="r" * 6)


def best_rate(make, moves, repeats, threads=None, settle=0):
    """Fastest of ``repeats`` timings of ``moves`` trial moves, each on a fresh copy of the same
    state (``make()`` returns an object with ``run_moves``), so that every timing does exactly the
    same work (on ``threads`` threads if given); returns (moves/s, moves per CPU second of the
    process, all its threads, the last copy). ``settle`` untimed trial moves run on each copy
    first: a copy's first sweep also pays for the page faults of its new memory (some 75 ms at
    N = 1e6), a cost a long run does not have."""
    best = best_cpu = 0.0
    for _ in range(repeats):
        engine = make()
        if threads is not None:
            engine.threads = threads
        engine.run_moves(settle)
        began, began_cpu = time.perf_counter(), time.process_time()
        engine.run_moves(moves)
        best = max(best, moves / (time.perf_counter() - began))
        best_cpu = max(best_cpu, moves / max(time.process_time() - began_cpu, 1e-9))
    return best, best_cpu, engine


def measure(n_target, density, move, args):
    cells = max(1, round((n_target / 4) ** (1 / 3)))
    start = fcc_packing(density, cells)
    n = start.n
    tracemalloc.start()
    mc = MonteCarlo(start, move=move, seed=args.seed)
    mc.run(args.warmup)
    mc.run(args.sweeps)  # the timed window once, for the peak memory and the statistics
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    state_mb = mc.memory_bytes() / 1e6
    del mc

    warm = MonteCarlo(start, move=move, seed=args.seed)
    warm.run(args.warmup)
    snapshot = pickle.dumps(warm)
    moves = round(args.sweeps * n)
    repeats = min(50, max(args.repeats, math.ceil(args.min_moves / moves)))
    rate, _, timed = best_rate(lambda: pickle.loads(snapshot), moves, repeats, settle=n)
    done = timed.trial_moves - warm.trial_moves  # the settling sweep and the timed ones
    acceptance = (timed.accepted - warm.accepted) / done
    relists = (timed.stats()["relists"] - warm.stats()["relists"]) / done
    del snapshot, timed

    base = BaselineMC(warm.packing.subset(warm.order), move=move, seed=args.seed)
    base_moves = round(args.baseline_sweeps * n)
    repeats = min(50, max(args.repeats, math.ceil(args.min_moves / 4 / base_moves)))
    base_rate, *_ = best_rate(lambda: copy.deepcopy(base), base_moves, repeats)
    return dict(n=n, p=density, move=move, acceptance=acceptance, rate=rate, base_rate=base_rate,
                peak_mb=peak / 1e6, state_mb=state_mb, relists=relists)


def measure_checkerboard(n_target, density, args):
    """Rows of the checkerboard table at one N: the sequential Metropolis rate, then one row per thread count.

    The schedules and thread counts are timed in turn, round after round
    (at least ``args.repeats`` rounds), and each keeps its fastest round: a
    slow spell of a shared machine then falls on every configuration alike
    instead of on one of them, which keeps the speed-ups meaningful.
    """
    cells = max(1, round((n_target / 4) ** (1 / 3)))
    start = fcc_packing(density, cells)
    n = start.n
    moves = args.parallel_sweeps * n
    repeats = min(20, max(args.repeats, math.ceil(args.min_moves / moves)))
    snapshots, warm_stats = {}, {}
    for schedule in ("sequential", "checkerboard"):
        warm = MonteCarlo(start, move="metropolis", seed=args.seed, schedule=schedule)
        warm.run(args.warmup)
        snapshots[schedule], warm_stats[schedule] = pickle.dumps(warm), warm.stats()
    before = warm_stats["checkerboard"]
    configs = [("sequential", 1)] + [("checkerboard", t) for t in args.threads]
    best = {c: [0.0, 0.0, None] for c in configs}  # moves/s, moves per CPU s, last timed engine
    for _ in range(repeats):
        for config in configs:
            rate, cpu, best[config][2] = best_rate(lambda: pickle.loads(snapshots[config[0]]), moves, 1,
                                                   config[1], settle=n)
            best[config][:2] = max(best[config][0], rate), max(best[config][1], cpu)
    seq_rate, seq_cpu, _ = best[configs[0]]
    rows, results = [], []
    for config in configs[1:]:
        rate, cpu, timed = best[config]
        results.append(timed.centres)
        st = timed.stats()
        done = st["trial_moves"] - before["trial_moves"]  # the settling sweep and the timed ones
        rows.append(dict(n=n, p=density, threads=config[1], rate=rate, seq_rate=seq_rate, cpu=cpu, seq_cpu=seq_cpu,
                         acceptance=(st["accepted"] - before["accepted"]) / done,
                         outside=(st["outside_domain"] - before["outside_domain"]) / done,
                         domains="×".join(map(str, st["domains"])), width=st["domain_width"][0]))
    same = all(np.array_equal(c, results[0]) for c in results[1:])
    for row in rows:
        row["rate1"], row["same"] = rows[0]["rate"] if args.threads[0] == 1 else math.nan, same
    return rows


def checkerboard_table(rows):
    head = ["N", "p", "threads", "trial moves/s", "per core", "per CPU second", "speed-up vs 1 thread",
            "sequential (1 thread): /s, /CPU s", "vs sequential", "acceptance", "left domain", "domains (width R)",
            "same bits"]
    body = [[f"{r['n']:,}", f"{r['p']:.2f}", str(r["threads"]), f"{r['rate']:.3g}",
             f"{r['rate'] / r['threads']:.3g}", f"{r['cpu']:.3g}", f"{r['rate'] / r['rate1']:.2f}×",
             f"{r['seq_rate']:.3g}, {r['seq_cpu']:.3g}", f"{r['rate'] / r['seq_rate']:.2f}×", f"{r['acceptance']:.3f}",
             f"{100 * r['outside']:.1f} %", f"{r['domains']} ({r['width']:.1f})", "yes" if r["same"] else "NO"]
            for r in rows]
    return markdown_table(head, body, align="rrrrrrrrrrrrl")


def table(rows):
    head = ("| N | p | move | acceptance | engine (trial moves/s) | ns / move | baseline (trial moves/s) "
            "| speed-up | re-listed moves | peak MB (state MB) |")
    lines = [head, "|---:|---:|---|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        lines.append(
            f"| {r['n']:,} | {r['p']:.2f} | {r['move']} | {r['acceptance']:.3f} | {r['rate']:.3g} | "
            f"{1e9 / r['rate']:.0f} | {r['base_rate']:.3g} | {r['rate'] / r['base_rate']:.1f}× | "
            f"{100 * r['relists']:.2f} % | {r['peak_mb']:.0f} ({r['state_mb']:.0f}) |")
    return "\n".join(lines)


def scaling(rows):
    """Cost per trial move at the largest N relative to the smallest, per (p, move)."""
    out = []
    for p in sorted({r["p"] for r in rows}):
        for move in sorted({r["move"] for r in rows}):
            group = sorted((r for r in rows if r["p"] == p and r["move"] == move), key=lambda r: r["n"])
            if len(group) > 1:
                ratio = group[0]["rate"] / group[-1]["rate"]
                out.append(f"- p = {p:.2f}, {move}: cost per trial move at N = {group[-1]['n']:,} is "
                           f"{ratio:.2f}× that at N = {group[0]['n']:,}")
    return "\n".join(out)


def main(argv=None):
    args = parse_args(argv)
    command = "python benchmarks/mc_throughput.py " + " ".join(sys.argv[1:] if argv is None else argv)
    warm_up_jit()
    load_before = os.getloadavg()[0]
    rows, parallel_rows = [], []
    for n in args.sizes if args.moves else []:
        for p in args.densities:
            for move in args.moves:
                row = measure(n, p, move, args)
                rows.append(row)
                print(f"N={row['n']:>9,} p={p:.2f} {move:<10} {row['rate']:.3g} moves/s "
                      f"(baseline {row['base_rate']:.3g}), acceptance {row['acceptance']:.3f}", flush=True)
    for n in args.parallel_sizes if args.threads else []:
        for row in measure_checkerboard(n, args.parallel_density, args):
            parallel_rows.append(row)
            print(f"N={row['n']:>9,} p={row['p']:.2f} checkerboard T={row['threads']} {row['rate']:.3g} moves/s "
                  f"(sequential {row['seq_rate']:.3g}), acceptance {row['acceptance']:.3f}", flush=True)
    concurrent_rows = []
    for n in args.parallel_sizes if args.concurrent else []:
        solo, pair = concurrent_rates(n, args.parallel_density, args)
        k = round((n / 4) ** (1 / 3))
        concurrent_rows.append({"n": 4 * k**3, "p": args.parallel_density, "solo": solo, "pair": pair})
        print(f"N={4 * k**3:>9,} alone {solo:.3g}, two at once {pair[0]:.3g} / {pair[1]:.3g}", flush=True)
    cpu = cpu_name()
    text = "\n".join([
        "# MC translation throughput",
        "",
        f"`{command.strip()}` — {datetime.datetime.now().isoformat(timespec='seconds')}, {cpu}, "
        f"numba {numba.__version__} ({numba.threading_layer()} threads), numpy {np.__version__}; load average "
        f"{load_before:.1f} before and {os.getloadavg()[0]:.1f} after the run on {os.cpu_count()} cores "
        "(other jobs share the machine: read the numbers as lower bounds).",
        "",
        *([f"FCC start, {args.warmup:g} untimed sweeps, then {args.sweeps:g} timed sweeps (engine) and "
           f"{args.baseline_sweeps:g} (baseline), both from the same warmed-up state (the engine's copy first "
           "makes one untimed sweep: a fresh copy's first sweep also pays for the page faults of its new "
           f"memory). Each timing is repeated from that state (at least {args.repeats} times, more for small "
           f"N, up to {args.min_moves:.3g} timed trial moves) and the fastest is reported, the machine being "
           "shared. Default steps: paper R/50 (10 repeats), metropolis R/5; default skin. Acceptance is that "
           "of the settling and timed sweeps; re-listed moves are the share of trial moves that took the cell-search path and refreshed a "
           "neighbour list. Peak MB: tracemalloc peak while the engine is built and run (state MB: its arrays).", "",
           table(rows), "", scaling(rows), ""] if rows else []),
        *(["## Checkerboard schedule (Metropolis, parallel)", "",
           f"FCC start, {args.warmup:g} untimed sweeps of each schedule, then on a fresh copy of that state one "
           f"untimed sweep and {args.parallel_sweeps} timed sweeps; the sequential schedule and every thread "
           f"count are timed in turn, round after round (at least {args.repeats} rounds, up to "
           f"{args.min_moves:.3g} timed trial moves), and each keeps its fastest round, so that a slow spell of "
           "the machine falls on all of them alike. Default step R/5 and skin. Per core: trial moves/s divided "
           "by the threads; per CPU second: trial moves per second of process CPU time (all threads), the "
           "steadier figure on a loaded machine. Sequential: the sequential Metropolis schedule (one thread) timed in the same run from "
           "its own warm-up. Left domain: share of trial moves rejected for leaving their domain. Same bits: the "
           "final centres of every thread count are identical.", "",
           checkerboard_table(parallel_rows), ""] if parallel_rows else []),
        *(["## Two runs at once (what the second core adds)", "",
           f"Sequential Metropolis, FCC start, {args.warmup:g} untimed sweeps, then at least "
           f"{args.parallel_sweeps} sweeps timed in CPU seconds: one process alone, then two processes started "
           f"together, best of {args.repeats}. Each of two at once / alone = 1: independent cores; below 1: the "
           "two share a core's execution units or the memory bandwidth, which bounds the speed-up from 1 to 2 "
           "threads of work of that kind.", "", concurrent_table(concurrent_rows), ""] if concurrent_rows else []),
    ])
    print()
    print(text)
    write_text(args.out, text)


if __name__ == "__main__":
    main()
