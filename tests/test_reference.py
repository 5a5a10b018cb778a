"""JSON histogram specifications: a specimen's mask and container survive the round trip, and a run from the file equals one from the image."""

import base64
import json
import zlib

import numpy as np
import pytest
from scipy import ndimage

from morphopack.analysis.formats import read_packing
from morphopack.analysis.histograms import local_number_histograms
from morphopack.analysis.images import VoxelImage, write_image
from morphopack.analysis.masks import cylinder_mask
from morphopack.packing.container import Container, check_contained
from morphopack.packing.errors import InputError
from morphopack.packing.lattice import fcc_packing
from morphopack.workflows.cli import main
from morphopack.workflows.pipelines.options import SegmentationOptions, StructureInput
from morphopack.workflows.pipelines.reference import (load_reference, packing_reference, specimen_reference,
                                                      write_histogram_spec)

SHAPE = (48, 64, 64)
WINDOWS = "12x12x24@6"
SEGMENTATION = dict(mask="auto", phase="dark", separate="watershed", min_volume=30)
OPTIONS = ["--mask", "auto", "--phase", "dark", "--separate", "watershed", "--min-volume", "30"]


def specimen(folder):
    """A tomogram of a cylindrical specimen: 36 dark balls (grey 50, radius 4) on a jittered lattice in a bright
    cylinder of paste (150, radius 26 about the image's axis), a dark outside (10); blur and noise. Its path."""
    rng = np.random.default_rng(4)
    data = np.where(cylinder_mask(SHAPE, 32.0, 32.0, 26.0), 150.0, 10.0)
    k, j, i = np.indices(SHAPE) + 0.5
    lattice = [(z, 32.0 + dy, 32.0 + dx) for z in (8.5, 19.5, 30.5, 41.5) for dy in (-11, 0, 11) for dx in (-11, 0, 11)]
    for c in np.array(lattice) + rng.uniform(-0.5, 0.5, (len(lattice), 3)):
        data[(k - c[0]) ** 2 + (j - c[1]) ** 2 + (i - c[2]) ** 2 <= 16.0] = 50.0
    data = np.clip(ndimage.gaussian_filter(data, 0.8) + rng.normal(0, 5, SHAPE), 0, 255).astype(np.uint8)
    path = folder / "specimen.tif"
    write_image(VoxelImage(data, np.ones(3), np.zeros(3)), path)
    return path


def same_reference(a, b):
    """Every field a reconstruction reads, equal bit for bit (the spheres themselves aside)."""
    assert [h.spec for h in a.targets] == [h.spec for h in b.targets] == list(a.specs) == list(b.specs)
    for x, y in zip(a.targets, b.targets):
        assert np.array_equal(x.histogram, y.histogram)
    for name in ("lo", "hi", "periodic", "radii"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert (a.n, a.density, a.container, a.volume) == (b.n, b.density, b.container, b.volume)
    assert (a.mask is None) == (b.mask is None)
    if a.mask is not None:
        assert np.array_equal(a.mask.data, b.mask.data) and a.mask.data.dtype == b.mask.data.dtype == bool
        assert np.array_equal(a.mask.voxel_size, b.mask.voxel_size) and np.array_equal(a.mask.origin, b.mask.origin)


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    """(specimen reference, its JSON file) of the synthetic cylindrical specimen."""
    folder = tmp_path_factory.mktemp("specimen")
    path = specimen(folder)
    reference = specimen_reference(path, WINDOWS, StructureInput(segmentation=SegmentationOptions(**SEGMENTATION)))
    spec = folder / "reference.json"
    write_histogram_spec(reference, spec)
    return reference, spec


def test_a_specimen_reference_reads_back_with_its_mask_and_container(written):
    reference, spec = written
    assert reference.mask is not None and not reference.container.is_box  # a specimen, not a box
    back = load_reference(spec)
    same_reference(reference, back)
    assert back.kind == "histograms" and back.packing is None
    # the file's histograms are those of the windows wholly inside the decoded mask (an independent recount)
    recount = local_number_histograms(reference.packing, back.specs, mask=back.mask)
    for h, target in zip(recount, back.targets):
        assert np.array_equal(h.histogram[:target.histogram.size], target.histogram)
        assert not np.any(h.histogram[target.histogram.size:])
    # the documented decoding (standard library and numpy only) gives the mask
    entry = json.loads(spec.read_text())["mask"]
    bits = zlib.decompress(base64.b64decode(entry["data"]))
    shape = entry["shape"]
    mask = np.unpackbits(np.frombuffer(bits, np.uint8), count=int(np.prod(shape))).reshape(shape)
    assert np.array_equal(mask.astype(bool), reference.mask.data) and entry["voxels"] == mask.sum()
    assert Container.from_dict(json.loads(spec.read_text())["container"]) == reference.container
    # written again, the same file
    write_histogram_spec(back, spec.with_name("again.json"))
    again, first = json.loads(spec.with_name("again.json").read_text()), json.loads(spec.read_text())
    assert {k: v for k, v in again.items() if k != "source"} == {k: v for k, v in first.items() if k != "source"}


def test_a_reconstruction_from_the_json_file_equals_the_one_from_the_image(tmp_path):
    path = specimen(tmp_path)
    run = ["--windows", WINDOWS, "--steps", "1500", "--mc-sweeps", "10", "--seed", "3", "--no-report", "--no-progress"]
    assert main(["reconstruct", "--reference", str(path), *OPTIONS, *run, "-o", str(tmp_path / "image")]) == 0
    spec = tmp_path / "image" / "reference_histograms.json"
    assert main(["reconstruct", "--reference", str(spec), *run, "-o", str(tmp_path / "json")]) == 0
    for name in ("packing.txt", "start.txt"):
        assert (tmp_path / "json" / name).read_bytes() == (tmp_path / "image" / name).read_bytes(), name
    image, from_json = (json.loads((tmp_path / d / "run.json").read_text()) for d in ("image", "json"))
    assert from_json["container"] == image["container"] and image["container"]["kind"] == "cylinder"
    assert from_json["reference"]["mask_voxels"] == image["reference"]["mask_voxels"] > 0
    assert from_json["final"]["distance"] == image["final"]["distance"] < image["start"]["distance"]
    final = read_packing(tmp_path / "json" / "packing.txt")
    check_contained(final, Container.from_dict(from_json["container"]))


def test_a_box_reference_writes_the_box_container_and_no_mask(tmp_path):
    reference = packing_reference(fcc_packing(0.4, cells=3), "2x2x4@1")
    write_histogram_spec(reference, tmp_path / "box.json")
    doc = json.loads((tmp_path / "box.json").read_text())
    assert doc["version"] == 2 and doc["container"] == {"kind": "box"} and "mask" not in doc
    same_reference(reference, load_reference(tmp_path / "box.json"))
    del doc["container"]
    doc["version"] = 1  # a file of the first version: the box
    (tmp_path / "v1.json").write_text(json.dumps(doc))
    same_reference(reference, load_reference(tmp_path / "v1.json"))


def _edited(written, tmp_path, edit):
    doc = json.loads(written[1].read_text())
    edit(doc)
    path = tmp_path / "edited.json"
    path.write_text(json.dumps(doc))
    return path


@pytest.mark.parametrize("edit, message", [
    (lambda d: d.update(version=3), "version 3"),
    (lambda d: d["mask"].update(encoding="raw"), "encoding"),
    (lambda d: d["mask"].update(voxels=d["mask"]["voxels"] + 1), "voxels inside"),
    (lambda d: d["mask"].update(data=base64.b64encode(zlib.compress(b"\xff" * 10)).decode()), "does not hold"),
    (lambda d: d["mask"].update(data="not base64!"), "mask needs"),
    (lambda d: d["mask"].update(data=base64.b64encode(b"plain").decode()), "not zlib"),
    (lambda d: d["mask"].update(shape=[0, 4, 4]), "shape of 3 positive"),
    (lambda d: d["mask"].update(origin=[1e6, 1e6, 1e6]), "outside the box"),
    (lambda d: d["box"].update(periodic=[False, False, True]), "no periodic axis"),
    (lambda d: d["container"].update(radius=1e6), "leaves the box"),
    (lambda d: d.update(container="cylinder"), "container must be an object"),
])
def test_a_damaged_mask_or_container_is_refused_in_one_line(written, tmp_path, edit, message):
    with pytest.raises(InputError, match=message):
        load_reference(_edited(written, tmp_path, edit))


@pytest.mark.slow
def test_the_concrete_tomogram_reference_round_trips(concrete, tmp_path):
    """The neutron tomogram as the README reconstructs it: the JSON keeps its mask (small) and cylinder."""
    structure = StructureInput(segmentation=SegmentationOptions(mask="auto", phase="dark", detrend=True,
                                                                separate="watershed", min_volume=8))
    reference = specimen_reference(concrete["neutron"], WINDOWS, structure)
    write_histogram_spec(reference, tmp_path / "concrete.json")
    same_reference(reference, load_reference(tmp_path / "concrete.json"))
    assert (tmp_path / "concrete.json").stat().st_size < 1e5  # 10⁶ mask voxels in about 1 kB of text
