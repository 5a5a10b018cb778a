"""Benchmark: out-of-core segmentation (chunks on Dask) against the in-memory one, time and peak memory.

The images: separated spheres of radius R on a cubic lattice of spacing
a = 2.6·R with centres jittered by up to ±0.15·R per axis (no two touch),
matrix level 1/4 and sphere level 3/4 of the type's range plus uniform
noise of ±1/16 of it, written slab by slab into a memory-mapped ``.npy``
file on the disk (in a temporary folder next to the repository, not in a
RAM-backed /tmp). Cases: 1024³ uint16 (R = 12 voxels) and 2048³ uint8
(R = 12); ``--quick``: 256³ uint16.

Each run is a fresh process (peak resident memory ``ru_maxrss`` of the
process, the pages of the memory-mapped image included) that segments the
image with Otsu's threshold and ``--separate`` (default ``none``: plain
6-connected labelling, the grains do not touch; ``watershed`` also works):

* out of core: :func:`morphopack.analysis.chunked_segmentation.segment_chunked`
  in chunks of ``--chunks`` voxels (default 256 at 1024³, 512 at 2048³) with a halo of 32 voxels
  (more than the largest grain diameter) on Dask's local threaded scheduler,
  grain sphericity left out (the marching cubes cost the same per grain in
  both runs);
* in memory: :func:`morphopack.analysis.segmentation.segment` and
  :func:`morphopack.analysis.segmentation.label_moments`, on the sizes given
  by ``--in-memory`` (default 1024: 2048³ would need ~9 bytes per voxel,
  80 GB).

Agreement: the grains of both runs are matched by their first voxel (the
chunked labels number grains in that order): same count, voxel counts and
centroids equal bit for bit. Ratios: chunked / in-memory wall time and peak
memory.

    flock /tmp/morphopack-bench.lock .venv/bin/python benchmarks/image_out_of_core.py
    .venv/bin/python benchmarks/image_out_of_core.py --quick
    .venv/bin/python benchmarks/image_out_of_core.py --sizes 1024 --separate watershed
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

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from _report import Machine, markdown_table, write_text  # noqa: E402

#: voxels per edge → (voxel type, default chunk edge) of the case
CASES = {256: ("uint16", 128), 1024: ("uint16", 256), 2048: ("uint8", 512)}
RADIUS = 12.0
HALO = 32
SLAB = 64


def lattice(n, radius=RADIUS, seed=1):
    """Sphere centres (z, y, x voxels): a cubic lattice of spacing 2.6 R inside the image, jittered by ±0.15 R."""
    spacing = 2.6 * radius
    axis = np.arange(spacing / 2, n - radius / 2, spacing)
    grid = np.stack(np.meshgrid(axis, axis, axis, indexing="ij"), axis=-1).reshape(-1, 3)
    rng = np.random.Generator(np.random.PCG64(seed))
    return grid + rng.uniform(-0.15 * radius, 0.15 * radius, grid.shape)


def prepare(path, n, dtype, radius=RADIUS, seed=1):
    """Write the n³ image into ``path`` (.npy, memory-mapped, slab by slab); return (spheres, seconds)."""
    start = time.perf_counter()
    top = np.iinfo(dtype).max
    low, high, noise = top // 4, 3 * (top // 4), top // 16
    centres = lattice(n, radius, seed)
    image = np.lib.format.open_memmap(path, mode="w+", dtype=dtype, shape=(n, n, n))
    rng = np.random.Generator(np.random.PCG64(seed + 1))
    reach = int(math.ceil(radius))
    for z0 in range(0, n, SLAB):
        z1 = min(n, z0 + SLAB)
        slab = np.full((z1 - z0, n, n), low, dtype=np.int32)
        near = centres[(centres[:, 0] > z0 - radius) & (centres[:, 0] < z1 + radius)]
        for cz, cy, cx in near:
            lo = [max(int(c) - reach, 0) for c in (cz, cy, cx)]
            hi = [min(int(c) + reach + 2, n) for c in (cz, cy, cx)]
            lo[0], hi[0] = max(lo[0], z0), min(hi[0], z1)
            if lo[0] >= hi[0]:
                continue
            z, y, x = np.ogrid[lo[0]:hi[0], lo[1]:hi[1], lo[2]:hi[2]]
            inside = (z + 0.5 - cz) ** 2 + (y + 0.5 - cy) ** 2 + (x + 0.5 - cx) ** 2 <= radius**2
            box = slab[lo[0] - z0:hi[0] - z0, lo[1]:hi[1], lo[2]:hi[2]]
            box[inside] = high
        slab += rng.integers(-noise, noise + 1, slab.shape, dtype=np.int32)
        image[z0:z1] = slab.astype(dtype)
    image.flush()
    del image
    return len(centres), time.perf_counter() - start


def stage(path, mode, separate, chunks, out):
    """One run in this process: segment, write the grains (first-voxel order) to ``out`` (.npz); print JSON."""
    from morphopack.analysis.images import read_image

    start = time.perf_counter()
    if mode == "chunked":
        from morphopack.analysis.chunked_segmentation import segment_chunked

        result = segment_chunked(path, chunks, separate=separate, halo=HALO, shapes=False, progress=True)
        voxels, centroids, n = result.voxels, result.centroids, result.n
        extra = {"halo": result.parameters["largest_halo_voxels"], "chunks": result.parameters["chunks"],
                 "steps": result.seconds, "threshold": result.threshold}
    else:
        from morphopack.analysis.segmentation import label_moments, segment

        image = read_image(path)
        seg = segment(image, "otsu", separate=separate)
        counts, moments = label_moments(seg.labels, seg.n)
        order = _first_voxel_order(seg.labels, seg.n)
        voxels, centroids, n = counts[order], moments[order], seg.n
        extra = {"steps": seg.seconds, "threshold": seg.threshold}
    seconds = time.perf_counter() - start
    np.savez(out, voxels=voxels, centroids=centroids)
    print(json.dumps({"seconds": seconds, "grains": int(n), "cpu": time.process_time(),
                      "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, **extra}))


def _first_voxel_order(labels, n):
    """Labels 1…n ordered by the raster index of their first voxel (streamed over slabs)."""
    first = np.full(n + 1, np.iinfo(np.int64).max, dtype=np.int64)
    plane = labels.shape[1] * labels.shape[2]
    for z0 in range(0, labels.shape[0], SLAB):
        flat = labels[z0:z0 + SLAB].reshape(-1)
        values, where = np.unique(flat, return_index=True)
        np.minimum.at(first, values, where + z0 * plane)
    return np.argsort(first[1:], kind="stable") + 1


def run_stage(path, mode, separate, chunks, out):
    """Run :func:`stage` in a fresh process; its JSON line plus the process wall time."""
    start = time.perf_counter()
    done = subprocess.run([sys.executable, __file__, "--stage", mode, "--image", str(path), "--separate", separate,
                           "--chunks", str(chunks), "--out", str(out)], capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"{mode} run failed:\n{done.stderr[-3000:]}")
    record = json.loads(done.stdout.strip().splitlines()[-1])
    record["wall"] = time.perf_counter() - start
    return record


def scratch_folder():
    """A temporary folder on the repository's disk (never a RAM-backed /tmp)."""
    return Path(tempfile.mkdtemp(prefix="ooc-", dir=ROOT.parent))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="256³ uint16 only")
    parser.add_argument("--sizes", default=None, help="comma-separated edges among 256, 1024, 2048 (default 1024,2048)")
    parser.add_argument("--in-memory", default="256,1024", help="sizes also segmented in memory")
    parser.add_argument("--separate", default="none", choices=("none", "erode", "watershed"))
    parser.add_argument("--chunks", type=int, default=None,
                        help="chunk edge, voxels (default 128 at 256³, 256 at 1024³, 512 at 2048³)")
    parser.add_argument("--output", type=Path, default=None)
    parser.add_argument("--stage", choices=("chunked", "memory"), help=argparse.SUPPRESS)
    parser.add_argument("--image", type=Path, help=argparse.SUPPRESS)
    parser.add_argument("--out", type=Path, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.stage:
        stage(args.image, args.stage, args.separate, args.chunks or 256, args.out)
        return 0
    sizes = [256] if args.quick else [int(s) for s in (args.sizes or "1024,2048").split(",")]
    in_memory = {int(s) for s in args.in_memory.split(",") if s}
    name = "image_out_of_core" + ("_quick" if args.quick else "")
    output = args.output or ROOT / "benchmarks" / "results" / f"{name}.md"
    command = "python benchmarks/image_out_of_core.py" + (" " + " ".join(argv if argv is not None else sys.argv[1:]))
    machine = Machine(command)
    rows = []
    folder = scratch_folder()
    try:
        for n in sizes:
            dtype, chunks = CASES[n]
            chunks = args.chunks or chunks
            path = folder / f"image{n}.npy"
            spheres, made = prepare(path, n, dtype)
            load = os.getloadavg()[0]
            chunked = run_stage(path, "chunked", args.separate, chunks, folder / "chunked.npz")
            memory = run_stage(path, "memory", args.separate, chunks, folder / "memory.npz") if n in in_memory else None
            agree = "–"
            if memory is not None:
                a, b = np.load(folder / "chunked.npz"), np.load(folder / "memory.npz")
                same = (a["voxels"].shape == b["voxels"].shape and np.array_equal(a["voxels"], b["voxels"])
                        and np.array_equal(a["centroids"], b["centroids"]))
                agree = f"{'equal' if same else 'DIFFERENT'} ({memory['grains']} grains)"
            ratio = (f"{chunked['wall'] / memory['wall']:.2f} / {chunked['peak_mb'] / memory['peak_mb']:.2f}"
                     if memory else "–")
            rows.append([f"{n}³ {dtype}, {spheres} spheres, load {load:.1f}", f"{chunks}³ + halo {HALO}",
                         f"{chunked['wall']:.1f}", f"{chunked['cpu']:.1f}", f"{chunked['peak_mb']:.0f}",
                         chunked["grains"], f"{memory['wall']:.1f}" if memory else "–",
                         f"{memory['peak_mb']:.0f}" if memory else "–", ratio, agree, f"{made:.0f}"])
            path.unlink()
            report(output, machine, args.separate, rows)  # after every case: a long run keeps what it measured
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    return 0


def report(output, machine, separate, rows):
    """Write and print the results so far."""
    table = markdown_table(["image", "chunks", "chunked wall (s)", "chunked CPU (s)", "chunked peak (MB)",
                            "grains found", "in-memory wall (s)", "in-memory peak (MB)",
                            "chunked / in memory, wall / peak", "agreement", "image written (s)"], rows,
                           align="llrrrrrrrlr")
    text = "\n".join([f"# Out-of-core segmentation ({separate}): chunks on Dask against in memory", "",
                      machine.line(), "", __doc__.split("\n\n")[1].replace("\n", " "), "", table, "",
                      "Peak = ru_maxrss of the run's process (MB), the resident pages of the memory-mapped image "
                      "included; CPU = the run's process CPU time. Targets: 1024³ uint16 at most 6 GB; 2048³ within "
                      "the machine's 24 GiB.", ""])
    write_text(output, text)
    print(text, flush=True)


if __name__ == "__main__":
    sys.exit(main())
