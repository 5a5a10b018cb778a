"""Chunked (out-of-core, Dask) segmentation against the in-memory pipeline, grain for grain."""

from __future__ import annotations

import json

import numpy as np
import pytest

from morphopack.analysis import chunked_segmentation
from morphopack.analysis.chunked_segmentation import chunked_bytes, segment_chunked
from morphopack.analysis.formats import read_packing
from morphopack.analysis.grain_shapes import sphericity
from morphopack.analysis.images import VoxelImage, read_image, write_image
from morphopack.analysis.resources import image_bytes
from morphopack.analysis.segmentation import label_moments, segment
from morphopack.analysis.voxelize import voxelize
from morphopack.packing.errors import InputError
from morphopack.packing.lattice import fcc_packing
from morphopack.packing.montecarlo import MonteCarlo
from morphopack.workflows.cli import main
from morphopack.workflows.pipelines.options import ImageOptions, SegmentationOptions, StructureInput
from morphopack.workflows.runtime.guards import check_image


def grey_image(path, n, cells, fraction=0.5, seed=3, sweeps=10):
    """A blurred, noisy uint8 image (n³ voxels, closed faces) of an FCC packing moved by Monte Carlo."""
    mc = MonteCarlo(fcc_packing(fraction, cells), seed=seed)
    mc.run(sweeps)
    packing = mc.packing
    image = voxelize(packing, packing.box_size[0] / n, partial_volume=True, blur=1.0, noise=0.1, levels=(64, 192),
                     dtype="uint8", seed=seed)
    write_image(VoxelImage(image.data, image.voxel_size, image.origin, True, (False, False, False)), path)
    return path


def first_voxel_order(labels, n):
    """In-memory labels renumbered 1…n in the raster order of each grain's first voxel, and that order."""
    values, first = np.unique(labels.ravel(), return_index=True)
    order = values[1:][np.argsort(first[1:], kind="stable")]
    renumber = np.zeros(n + 1, dtype=np.int32)
    renumber[order] = np.arange(1, n + 1)
    return renumber[labels], order


def assert_same_grains(seg, chunked, labels_path=None, shapes=True):
    """The chunked result holds the in-memory grains: same voxels, same centroids and sphericity bit for bit."""
    relabelled, order = first_voxel_order(seg.labels, seg.n)
    assert chunked.n == seg.n
    assert chunked.threshold == seg.threshold and chunked.mask_voxels == seg.mask_voxels
    counts, centroids = label_moments(seg.labels, seg.n)
    np.testing.assert_array_equal(chunked.voxels, counts[order])
    np.testing.assert_array_equal(chunked.centroids, centroids[order])
    if shapes:
        np.testing.assert_array_equal(chunked.sphericity, sphericity(seg.labels, seg.n)[order - 1])
    np.testing.assert_array_equal(chunked.middle, relabelled[seg.labels.shape[0] // 2])
    if labels_path is not None:
        np.testing.assert_array_equal(np.load(labels_path), relabelled)


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    return grey_image(tmp_path_factory.mktemp("chunked") / "small.npy", 56, 4)


@pytest.mark.parametrize("method", ["none", "erode", "watershed"])
def test_chunks_equal_in_memory(small, tmp_path, method):
    """Chunks of 28³ with a halo of 6 (grown where a grain needs more) give the in-memory grains and labels."""
    image = read_image(small)
    seg = segment(image, "otsu", smooth=1.0, separate=method, min_volume=3)
    chunked = segment_chunked(small, 28, smooth=1.0, separate=method, min_volume=3, halo=6,
                              labels_path=tmp_path / "labels.npy")
    assert chunked.parameters["chunks"] == 8
    assert chunked.parameters["largest_halo_voxels"] > 6  # some chunk needed a wider halo
    assert_same_grains(seg, chunked, tmp_path / "labels.npy")
    assert chunked.border.sum() > 0 and (~chunked.border).sum() > 0


def test_chunked_options_are_checked(small, tmp_path):
    """Periodic images, unknown methods and tiny chunks are one-line errors."""
    with pytest.raises(InputError, match="periodic"):
        segment_chunked(small, 24, periodic=True)
    with pytest.raises(InputError, match="separation"):
        segment_chunked(small, 24, separate="magic")
    with pytest.raises(InputError, match="at least 8"):
        segment_chunked(small, 4)
    with pytest.raises(InputError, match="all matrix"):
        segment_chunked(small, 24, threshold=255.0, separate="none")


def test_chunked_memory_estimate_scales_with_blocks():
    """The estimate grows with the block (chunk + 2 halo), far below the in-memory one for large images."""
    small_blocks = chunked_bytes((1024,) * 3, "uint16", 128, 32, workers=2)
    large_blocks = chunked_bytes((1024,) * 3, "uint16", 256, 32, workers=2)
    assert small_blocks < large_blocks < image_bytes((1024,) * 3, "uint16") / 4
    assert chunked_bytes((2048,) * 3, "uint8", 128, 40, workers=2) < 24 * 2**30 < image_bytes((2048,) * 3, "uint8")


def touching_spheres(path, n, radius, seed=5):
    """A noisy uint8 image (n³) of overlapping spheres on a jittered cubic lattice of spacing 1.9·radius."""
    rng = np.random.Generator(np.random.PCG64(seed))
    axis = np.arange(radius, n - radius / 2, 1.9 * radius)
    centres = np.stack(np.meshgrid(axis, axis, axis, indexing="ij"), -1).reshape(-1, 3)
    centres += rng.uniform(-0.3 * radius, 0.3 * radius, centres.shape)
    data = rng.integers(40, 90, (n, n, n), dtype=np.uint8)
    reach = int(np.ceil(radius))
    for centre in centres:
        lo = np.maximum(centre.astype(int) - reach, 0)
        hi = np.minimum(centre.astype(int) + reach + 2, n)
        z, y, x = np.ogrid[lo[0]:hi[0], lo[1]:hi[1], lo[2]:hi[2]]
        inside = (z - centre[0]) ** 2 + (y - centre[1]) ** 2 + (x - centre[2]) ** 2 <= radius**2
        box = data[lo[0]:hi[0], lo[1]:hi[1], lo[2]:hi[2]]
        box[inside] = 150 + box[inside]
    np.save(path, data)
    return path


@pytest.mark.slow
def test_distributed_cluster_equals_in_memory(tmp_path):
    """256³ in chunks of 128³ on a LocalCluster of 2 workers: the in-memory watershed grains, label for label."""
    distributed = pytest.importorskip("distributed")
    path = touching_spheres(tmp_path / "image.npy", 256, 6.0)
    seg = segment(read_image(path), "otsu", separate="watershed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        chunked = segment_chunked(path, 128, separate="watershed", client=client, labels_path=tmp_path / "labels.npy",
                                  shapes=False)
    assert chunked.parameters["scheduler"] == "distributed" and chunked.parameters["chunks"] == 8
    assert seg.n > 1000
    assert_same_grains(seg, chunked, tmp_path / "labels.npy", shapes=False)


@pytest.mark.slow
def test_image2spheres_chunks_writes_the_in_memory_results(small, tmp_path):
    """``image2spheres --chunks``: the same packing and granulometry rows as in memory, labels.npy = labels.tif."""
    common = [str(small), "--separate", "watershed", "--smooth", "1", "--labels"]
    assert main(["image2spheres", *common, "-o", str(tmp_path / "memory")]) == 0
    assert main(["image2spheres", *common, "-o", str(tmp_path / "chunks"), "--chunks", "28", "--halo", "6"]) == 0
    memory, chunks = tmp_path / "memory", tmp_path / "chunks"
    packings = [read_packing(folder / "packing.txt") for folder in (memory, chunks)]
    order = [np.lexsort(p.centres.T) for p in packings]
    np.testing.assert_array_equal(packings[0].centres[order[0]], packings[1].centres[order[1]])
    np.testing.assert_array_equal(packings[0].radii[order[0]], packings[1].radii[order[1]])
    rows = [sorted(line.split(",", 1)[1] for line in (folder / "granulometry.csv").read_text().splitlines()[1:])
            for folder in (memory, chunks)]
    assert rows[0] == rows[1]
    labels = read_image(memory / "labels.tif").data
    np.testing.assert_array_equal(read_image(chunks / "labels.npy").data, first_voxel_order(labels, labels.max())[0])
    metrics = [json.loads((folder / "metrics.json").read_text()) for folder in (memory, chunks)]
    assert metrics[0]["sphericity"] == metrics[1]["sphericity"]
    assert metrics[1]["segmentation"]["chunk_voxels"] == 28


def test_structure_input_chunks_equal_in_memory(small):
    """An image as a structure input (measure, reconstruct --reference) gives the same spheres with --chunks."""
    packings = [StructureInput(segmentation=SegmentationOptions(chunks=chunks, halo=6)).load(small)
                for chunks in (None, 28)]
    order = [np.lexsort(p.centres.T) for p in packings]
    np.testing.assert_array_equal(packings[0].centres[order[0]], packings[1].centres[order[1]])
    with pytest.raises(InputError, match="in memory"):
        StructureInput(segmentation=SegmentationOptions(chunks=28, mask="auto")).load(small)


def test_memory_guard_uses_the_chunked_estimate(monkeypatch, tmp_path):
    """A 2048³ uint8 image is refused in memory within 24 GiB and accepted in chunks of 128³ (2 threads)."""
    monkeypatch.setenv("MORPHOPACK_MEMORY", "24G")
    monkeypatch.setattr(chunked_segmentation.os, "cpu_count", lambda: 2)
    reading = ImageOptions(raw_shape=(2048, 2048, 2048), raw_dtype="uint8")
    with pytest.raises(InputError, match="needs about"):
        check_image(tmp_path / "big.raw", reading, "segmenting", SegmentationOptions())
    check_image(tmp_path / "big.raw", reading, "segmenting", SegmentationOptions(chunks=128))
    with pytest.raises(InputError, match=r"chunks of 1024\^3"):
        check_image(tmp_path / "big.raw", reading, "segmenting", SegmentationOptions(chunks=1024))
