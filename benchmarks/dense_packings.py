"""Dense random packings: morphopack's jamming generator against PackingGeneration and YADE.

For each generator and protocol: N, wall and CPU time (CPU of this process,
or of the peer's child process: the machine is shared, so the CPU ratio to
PackingGeneration is the comparison to read), volume fraction φ, global Q6,
Z among non-rattlers and rattler fraction (analysis.jamming_certificate
with its automatic tolerance, the one rule for every generator: contacts
within the smallest relative gap, 1e-7 … 1e-2, at which the rattler-free
network is isostatic, given in the table; none: not jammed, Z at 1e-2),
Z of all spheres at that tolerance, crystalline fraction (ten Wolde) and
the smallest gap / mean diameter (analysis.overlap.check_overlaps; negative:
overlap). All packings periodic, monodisperse unless said.

Generators:

* morphopack ``packing.jamming.jam`` at several Lubachevsky–Stillinger rates
  of its thermal compression (None: the instant quench), lognormal radii
  (σ/⟨R⟩ = 0.2), and a large N for time and memory (extrapolated to 10⁶
  by the measured growth of the time with N).
* PackingGeneration (Baranau & Tallarek 2014, Soft Matter 10, 3826): the
  force-biased algorithm, then Lubachevsky–Stillinger at rate 1e-2. Its source
  tarball is given by ``--packing-generation TARBALL`` or the environment
  variable MORPHOPACK_PACKING_GENERATION; it is built once, by the build
  script shipped beside the tarball, into ``--cache`` (default
  ~/.cache/morphopack), outside the repository. Without it the table says so.
* YADE ``pack.randomPeriPack`` (frictional periodic compression), run by
  ``.venv/bin/python /usr/bin/yade -nx``; its spheres overlap a little.
* ``morphopack compact`` with LIGGGHTS (workflows.pipelines.compact, deck
  compress_packing.in): frictionless (μ = 0) isotropic compression of a
  periodic random sequential addition at φ = 0.30 to the default mean
  stress, at a small N (``--liggghts-n``, default 4000: a DEM run is slow);
  its soft Hertz spheres overlap a little.

Outputs benchmarks/results/dense_packings[_quick].md with φ against the rate
(…_phi_rate.png) and g(r) (…_gr.png).

    python benchmarks/dense_packings.py [--quick] [--packing-generation TARBALL]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _report import RESULTS, Machine, markdown_table, reset_peak_rss, rss_mb, saved_figure, write_text  # noqa: E402

from morphopack.analysis.jamming_certificate import certify  # noqa: E402
from morphopack.analysis.order import radial_distribution  # noqa: E402
from morphopack.analysis.formats import read_packing, write_packing  # noqa: E402
from morphopack.analysis.overlap import check_overlaps  # noqa: E402
from morphopack.packing.jamming import DEFAULT_RATE, jam  # noqa: E402
from morphopack.packing.model import Packing  # noqa: E402
from morphopack.packing.errors import InputError  # noqa: E402
from morphopack.packing.radii import parse_distribution  # noqa: E402
from morphopack.packing.rsa import random_sequential_addition  # noqa: E402
from morphopack.workflows.pipelines.compact import CompactSettings, compact  # noqa: E402

ENV_TARBALL = "MORPHOPACK_PACKING_GENERATION"
YADE_SCRIPT = """
import json, sys
from yade import pack
side, seed, out = float(sys.argv[1]), int(sys.argv[2]), sys.argv[3]
sp = pack.randomPeriPack(1.0, Vector3(side, side, side), seed=seed, noPrint=True)
json.dump({"cell": list(sp.cellSize), "spheres": [list(c) + [r] for c, r in sp.toList()]}, open(out, "w"))
"""


def children_cpu() -> float:
    """CPU seconds (user + system) of the finished child processes so far."""
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def measure(name, protocol, packing, wall, cpu, extra=None):
    """One table row (dict) of a packing, certified at its own contact scale (the automatic tolerance)."""
    cert = certify(packing).as_dict()
    report = check_overlaps(packing)
    row = {"generator": name, "protocol": protocol, "n": packing.n, "wall": wall, "cpu": cpu,
           "phi": packing.volume_fraction, "tolerance": cert["tolerance"], "z_all": cert["z_all"],
           "q6": cert["q6"], "z_nr": cert["z_backbone"], "rattlers": cert["rattler_fraction"],
           "crystalline": cert["crystalline_fraction"], "jammed": cert["jammed"],
           "min_gap": report.min_gap / (2.0 * float(packing.radii.mean()))}
    row.update(extra or {})
    return row


def run_jam(n, rate, seed, radii="1"):
    radii_values = parse_distribution(radii).sample(n, seed=seed)
    reset_peak_rss()
    cpu = time.process_time()
    result = jam(radii_values, rate=rate, seed=seed)
    cpu = time.process_time() - cpu
    label = f"rate {rate:g}" if rate is not None else "quench (rate None)"
    if radii != "1":
        label += f", radii {radii}"
    extra = {"rate": rate, "peak_mb": rss_mb()[1], "steps": result.steps["md"] + result.steps["fire"]}
    extra["jam_jammed"] = result.jammed
    return result, measure("morphopack jam", label, result.packing, result.wall_time, cpu, extra)


def packing_generation_binary(tarball, cache):
    """Build PackingGeneration with the script beside its tarball; None (and why) if not possible."""
    if not tarball:
        return None, f"PackingGeneration not measured: no tarball (--packing-generation or ${ENV_TARBALL})"
    script = Path(tarball).resolve().parent / "build-packing-generation.sh"
    if not script.is_file():
        return None, f"PackingGeneration not measured: no build script beside {tarball}"
    done = subprocess.run(["bash", str(script), str(cache)], capture_output=True, text=True)
    if done.returncode != 0:
        return None, f"PackingGeneration build failed: {done.stderr.strip()[-200:]}"
    return done.stdout.strip().splitlines()[-1], None


def run_packing_generation(binary, n, seed, ls_rate):
    """fba from a Poisson start, then ls, both with contraction rate ``ls_rate`` (diameter 1, nominal φ 0.5).

    Returns (packing, [fba wall, ls wall], CPU s); the diameters of packing.xyzd are scaled by
    ((1 − final porosity)/(1 − theoretical porosity))^(1/3) from packing.nfo.
    """
    side = (n * math.pi / 6.0 / 0.5) ** (1.0 / 3.0)
    with tempfile.TemporaryDirectory() as folder:
        stages, cpu = [], children_cpu()
        for flag, start, rate in (("-fba", 1, ls_rate), ("-ls", 0, ls_rate)):
            conf = (f"Particles count: {n}\nPacking size: {side!r} {side!r} {side!r}\nGeneration start: {start}\n"
                    f"Seed: {seed}\nSteps to write: 100000\nBoundaries mode: 1\nContraction rate: {rate:g}\n"
                    "Generation mode: 1\n")
            Path(folder, "generation.conf").write_text(conf)
            began = time.perf_counter()
            subprocess.run([binary, flag], cwd=folder, capture_output=True, check=True)
            stages.append(time.perf_counter() - began)
            info = Path(folder, "packing.nfo").read_text().splitlines()
            Path(folder, "packing.nfo").unlink()  # a folder with packing.nfo counts as done for the next stage
        data = np.fromfile(Path(folder, "packing.xyzd"), dtype="<f8").reshape(-1, 4)
        theoretical = float(info[2].split()[2])
        final = float(info[3].split()[2])
    diameter = data[:, 3] * ((1.0 - final) / (1.0 - theoretical)) ** (1.0 / 3.0)
    packing = Packing(data[:, :3], diameter / 2.0, np.zeros(3), np.full(3, side), np.ones(3, bool))
    return packing, stages, children_cpu() - cpu


def run_yade(n, seed):
    """pack.randomPeriPack(R = 1) in a cube holding about n spheres; (packing, wall, CPU s) or (None, why, None)."""
    yade = shutil.which("yade")
    if yade is None:
        return None, "YADE not installed", None
    side = (n * 4.0 / 3.0 * math.pi / 0.3) ** (1.0 / 3.0)  # makeCloud fills about 0.3 of the cell
    with tempfile.TemporaryDirectory() as folder:
        script = Path(folder, "peri.py")
        script.write_text(YADE_SCRIPT)
        out = Path(folder, "out.json")
        began, cpu = time.perf_counter(), children_cpu()
        done = subprocess.run([sys.executable, yade, "-nx", str(script), repr(side), str(seed), str(out)],
                              capture_output=True, text=True, cwd=folder)
        wall, cpu = time.perf_counter() - began, children_cpu() - cpu
        if done.returncode != 0 or not out.exists():
            return None, f"YADE failed: {done.stderr.strip()[-200:]}", None
        data = json.loads(out.read_text())
    spheres = np.array(data["spheres"])
    cell = np.array(data["cell"])
    return Packing(np.mod(spheres[:, :3], cell), spheres[:, 3], np.zeros(3), cell, np.ones(3, bool)), wall, cpu


def run_liggghts(n, seed):
    """``morphopack compact`` (LIGGGHTS, μ = 0) of an RSA start at φ = 0.30; (packing, wall, CPU s) or (None, why, None)."""
    if shutil.which("liggghts") is None:
        return None, "LIGGGHTS not installed", None
    rsa = random_sequential_addition(0.30, n, seed=seed).packing
    with tempfile.TemporaryDirectory() as folder:
        start = Path(folder, "start.txt")
        write_packing(rsa, start)
        began, cpu = time.perf_counter(), children_cpu()
        try:
            compact(CompactSettings(packing=str(start), friction=0.0, seed=seed), Path(folder, "out"))
        except InputError as error:
            return None, f"LIGGGHTS compact failed: {str(error).splitlines()[0][:200]}", None
        wall, cpu = time.perf_counter() - began, children_cpu() - cpu
        packing = read_packing(Path(folder, "out", "packing.txt"))
    return packing, wall, cpu


def table(rows):
    header = ["generator", "protocol", "N", "wall (s)", "CPU (s)", "CPU × PG", "φ", "Q6", "contact tolerance",
              "Z (all)", "Z_nr", "rattlers", "crystalline", "min gap / d", "jammed"]
    peer = next((r for r in rows if r["generator"].startswith("PackingGeneration")), None)
    body = []
    for r in rows:
        ratio = f"{r['cpu'] / peer['cpu']:.2f}" if peer and r["n"] == peer["n"] else "–"
        body.append([r["generator"], r["protocol"], f"{r['n']:,}", f"{r['wall']:.1f}", f"{r['cpu']:.1f}", ratio,
                     f"{r['phi']:.4f}", f"{r['q6']:.3f}",
                     f"{r['tolerance']:.1e}" if r["jammed"] else f"none ≤ {r['tolerance']:.0e}", f"{r['z_all']:.2f}",
                     "– (no backbone)" if math.isnan(r["z_nr"]) else f"{r['z_nr']:.2f}", f"{r['rattlers']:.3f}",
                     f"{r['crystalline']:.3f}", f"{r['min_gap']:.1e}", "yes" if r["jammed"] else "no"])
    return markdown_table(header, body, align="ll" + "r" * 12 + "l")


def remarks(rows):
    """Notes on rows a reader would question: a jam run the certificate disagrees with, a packing not jammed."""
    notes = []
    for r in rows:
        if "jam_jammed" in r and r["jam_jammed"] != r["jammed"]:
            notes.append(f"{r['generator']}, {r['protocol']}: jam said jammed = {r['jam_jammed']} at its own "
                         f"tolerance, the certificate {r['jammed']} at {r['tolerance']:.1e}")
        if not r["jammed"]:
            backbone = ("no backbone" if math.isnan(r["z_nr"])
                        else f"Z_nr {r['z_nr']:.2f} among the {1 - r['rattlers']:.1%} non-rattlers")
            why = (" A frictional packing holds with fewer contacts (down to d + 1 = 4 at infinite friction): "
                   "frictionless counting rightly finds it not jammed." if "friction" in r["protocol"] else "")
            notes.append(f"{r['generator']} ({r['n']:,} spheres): isostatic at no contact tolerance up to "
                         f"{r['tolerance']:.0e}; there {backbone}, short of the 3·N_nr − 2 contacts a frictionless "
                         f"backbone needs (Z_nr ≈ 2d = 6).{why}")
    return notes


def plots(stem, rate_rows, packings):
    with saved_figure(RESULTS / f"{stem}_phi_rate.png") as (fig, axes):
        ax = axes[0]
        rated = [r for r in rate_rows if r["rate"] is not None]
        ax.semilogx([r["rate"] for r in rated], [r["phi"] for r in rated], "o-", label="morphopack jam")
        quench = [r for r in rate_rows if r["rate"] is None]
        if quench:
            ax.axhline(quench[0]["phi"], ls=":", color="grey", label="instant quench")
        ax.set_xlabel("Lubachevsky–Stillinger rate of the thermal compression")
        ax.set_ylabel("φ")
        ax.legend()
    with saved_figure(RESULTS / f"{stem}_gr.png", size=(7.0, 4.0)) as (fig, axes):
        ax = axes[0]
        for label, packing in packings:
            d = 2.0 * float(packing.radii.mean())
            r, g = radial_distribution(packing, min(3.0 * d, 0.49 * float(packing.box_size.min())), bins=300)
            ax.plot(r / d, g, lw=1, label=label)
        for x in (math.sqrt(3.0), 2.0):
            ax.axvline(x, ls=":", color="grey")
        ax.set_xlim(0.8, 3.0)
        ax.set_ylim(0, 6)
        ax.set_xlabel("r / d")
        ax.set_ylabel("g(r)")
        ax.legend(fontsize=7)


def scaling(a, b):
    """Peak memory and steps of two default-rate rows, CPU time ∝ N^k, at (or extrapolated to) N = 10⁶."""
    exponent = math.log(b["cpu"] / a["cpu"]) / math.log(b["n"] / a["n"])
    t6 = b["cpu"] * (1e6 / b["n"]) ** exponent
    m6 = b["peak_mb"] * 1e6 / b["n"]
    head = (f"Peak RSS {a['peak_mb']:.0f} MB at N = {a['n']:,}, {b['peak_mb']:.0f} MB at N = {b['n']:,}; FIRE + MD "
            f"steps {a['steps']:,} and {b['steps']:,}. CPU time ∝ N^{exponent:.2f}")
    if b["n"] >= 1e6:
        return f"{head}: N = {b['n']:,} measured, {b['cpu'] / 60:.1f} CPU min and {b['peak_mb'] / 1024:.2f} GB."
    return (f"{head}: N = 10⁶ would take about {t6 / 60:.0f} CPU min and {m6 / 1024:.1f} GB (extrapolated from "
            "these two points; `--only-large --large 1000000` measures it: dense_packings_large.md).")


def large_only(machine, n, args):
    """Time and peak memory at N = n and N = --large (default rate), extrapolated to 10⁶."""
    jam(np.ones(200), rate=0.1, seed=0)
    a = run_jam(n, DEFAULT_RATE, args.seed)[1]
    print(a, flush=True)
    b = run_jam(args.large, DEFAULT_RATE, args.seed)[1]
    print(b, flush=True)
    text = [f"# Dense random packings: time and memory against N (rate {DEFAULT_RATE:g})", "", machine.line(), "",
            table([a, b]), "", scaling(a, b)]
    write_text(RESULTS / "dense_packings_large.md", "\n".join(text))
    print("\n".join(text))


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="N = 1000, three rates")
    parser.add_argument("--n", type=int, default=None, help="N of the comparison (default 10000, quick 2000)")
    parser.add_argument("--large", type=int, default=100_000, help="N of the time/memory run (full mode; 0: none)")
    parser.add_argument("--only-large", action="store_true",
                        help="only the time/memory run at --large and at --n (results/dense_packings_large.md)")
    parser.add_argument("--packing-generation", default=os.environ.get(ENV_TARBALL),
                        help=f"PackingGeneration source tarball (default: ${ENV_TARBALL})")
    parser.add_argument("--cache", default=str(Path.home() / ".cache" / "morphopack"),
                        help="folder PackingGeneration is built into (outside the repository)")
    parser.add_argument("--poly-n", type=int, default=None,
                        help="N of the lognormal (σ/⟨R⟩ = 0.2) run (default 2000, quick 500; 0: none)")
    parser.add_argument("--poly-rate", type=float, default=1e-3,
                        help="the slower rate of the lognormal runs (besides the default rate)")
    parser.add_argument("--no-yade", action="store_true", help="skip YADE")
    parser.add_argument("--liggghts-n", type=int, default=None,
                        help="N of the LIGGGHTS compaction (default 4000, quick 500; 0: none)")
    parser.add_argument("--rates", type=int, default=4, help="full mode: how many of the rates 3e-2 (default), 1e-2, "
                        "3e-3, None to run, in that order")
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args(argv)
    machine = Machine("python " + " ".join([Path(sys.argv[0]).name] + sys.argv[1:]))
    n = args.n or (1000 if args.quick else 10_000)
    if args.only_large:
        return large_only(machine, n, args)
    rates = [DEFAULT_RATE, 1e-2, None] if args.quick else [DEFAULT_RATE, 1e-2, 3e-3, None][:args.rates]
    jam(np.ones(200), rate=0.1, seed=0)  # compile outside the timings
    rows, notes, packings = [], [], []
    for rate in rates:
        result, row = run_jam(n, rate, args.seed)
        rows.append(row)
        print(row, flush=True)
        if rate == DEFAULT_RATE:
            packings.append((f"morphopack rate {rate:g}", result.packing))
    rate_rows = list(rows)
    stem = "dense_packings_quick" if args.quick else "dense_packings"
    large = None

    def report(final=False):
        """Write the table so far (each stage rewrites it: a stopped run keeps what it measured)."""
        text = [f"# Dense random packings (N = {n:,}, periodic)", "", machine.line(), "", table(rows), ""]
        text += [f"- {note}" for note in notes + remarks(rows)]
        if large is not None:
            text += ["", scaling(next(r for r in rate_rows if r["rate"] == DEFAULT_RATE), large)]
        if final:
            plots(stem, rate_rows, packings)
            text += ["", f"Figures: {stem}_phi_rate.png (φ against the rate), {stem}_gr.png (g(r); dotted: √3·d, "
                     "2·d)."]
        else:
            text += ["", "(partial: the run goes on)"]
        write_text(RESULTS / f"{stem}.md", "\n".join(text))
        return text

    binary, why = packing_generation_binary(args.packing_generation, args.cache)
    if binary:
        packing, stages, cpu = run_packing_generation(binary, n, args.seed, 1e-2)
        rows.append(measure("PackingGeneration", f"fba {stages[0]:.1f} s, then ls rate 1e-2", packing, sum(stages),
                            cpu))
        packings.append(("PackingGeneration fba + ls 1e-2", packing))
        print(rows[-1], flush=True)
    else:
        notes.append(why)
    report()
    poly_n = args.poly_n if args.poly_n is not None else (500 if args.quick else 2000)
    for rate in dict.fromkeys([DEFAULT_RATE, args.poly_rate]) if poly_n else ():
        rows.append(run_jam(poly_n, rate, args.seed, radii="lognormal:0.2")[1])
        print(rows[-1], flush=True)
    report()
    if not args.no_yade:
        packing, wall, cpu = run_yade(n, args.seed)
        if packing is None:
            notes.append(wall)
        else:
            rows.append(measure("YADE randomPeriPack", "frictional periodic compression", packing, wall, cpu))
            packings.append(("YADE randomPeriPack", packing))
            print(rows[-1], flush=True)
        report()
    if not args.quick and args.large:
        large = run_jam(args.large, DEFAULT_RATE, args.seed)[1]
        rows.append(large)
        print(large, flush=True)
        report()
    liggghts_n = args.liggghts_n if args.liggghts_n is not None else (500 if args.quick else 4000)
    if liggghts_n:
        packing, wall, cpu = run_liggghts(liggghts_n, args.seed)
        if packing is None:
            notes.append(wall)
        else:
            rows.append(measure("morphopack compact (LIGGGHTS)", "μ = 0, periodic, from RSA φ 0.30", packing, wall,
                                cpu))
            print(rows[-1], flush=True)
    print("\n".join(report(final=True)))

if __name__ == "__main__":
    main()
