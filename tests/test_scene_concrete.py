"""The concrete scene end to end on the real neutron tomogram (fetched like ``make data``), shortened."""

import json
import math

import numpy as np
import pytest

from morphopack.analysis.formats import read_packing
from morphopack.analysis.masks import fit_cylinder
from morphopack.analysis.overlap import check_overlaps
from morphopack.analysis.images import read_image
from morphopack.workflows.cli import main
from morphopack.workflows.cli.scene import list_scenes, scene_path


def short_scene(tmp_path):
    """The packaged scene with few moves, annealing alone and under two-point control, writing into ``tmp_path/out``."""
    text = scene_path("concrete").read_text(encoding="utf-8")
    for old, new in (('output = "out/concrete"', f'output = "{(tmp_path / "out").as_posix()}"'),
                     ("mc_sweeps = 200", "mc_sweeps = 5"), ("steps = 100000", "steps = 3000"),
                     ('    { output = "gaps", gap_from = 0.45 },\n', ""),
                     ('control = "histograms,two-point" }', 'control = "histograms,two-point", steps = 15000 }')):
        assert old in text
        text = text.replace(old, new)
    path = tmp_path / "concrete.toml"
    path.write_text(text, encoding="utf-8")
    return path


def test_concrete_scene_is_listed():
    assert any(line.split()[0] == "concrete" for line in list_scenes())


@pytest.fixture(scope="module")
def scene_out(tmp_path_factory, concrete):
    """The outputs of the shortened scene, run once for the tests of this module."""
    folder = tmp_path_factory.mktemp("concrete")
    assert main(["run", str(short_scene(folder)), "--no-progress"]) == 0
    return folder / "out"


def test_concrete_pipeline_end_to_end(scene_out, concrete):
    out = scene_out
    assert (out / "segmentation").is_dir()
    run = out / "annealing"
    record = json.loads((run / "run.json").read_text())
    # the container is the fitted field of view less the 2-voxel margin (unit voxels, origin 0)
    fitted = fit_cylinder(read_image(concrete["neutron"]).data).shrunk(2.0)
    c = record["container"]
    assert c["kind"] == "cylinder" and c["radius"] == pytest.approx(fitted.r)
    assert (c["cx"], c["cy"]) == pytest.approx((fitted.cx, fitted.cy))
    final = read_packing(run / "packing.txt")
    assert "# container cylinder:" in (run / "packing.txt").read_text()
    # independent checks: wholly inside the cylinder and between the flat ends, no overlap
    axis = np.hypot(final.centres[:, 0] - c["cx"], final.centres[:, 1] - c["cy"])
    assert np.all(axis + final.radii <= c["radius"] * (1 + 1e-12))
    assert np.all(final.centres[:, 2] - final.radii >= fitted.z0 - 1e-9)
    assert np.all(final.centres[:, 2] + final.radii <= fitted.z1 + 1e-9)
    assert check_overlaps(final).ok
    # the specimen's aggregate fraction, its granulometry, a smaller histogram distance
    reference = record["reference"]
    assert reference["kind"] == "image" and reference["n"] == final.n > 1000
    assert 0.3 < reference["density"] < 0.45
    volume = math.pi * c["radius"] ** 2 * (fitted.z1 - fitted.z0)
    density = float(np.sum(4 / 3 * math.pi * final.radii**3) / volume)
    assert record["final"]["density"] == pytest.approx(density)
    assert density == pytest.approx(reference["density"], rel=0.02)
    assert record["final"]["distance"] < record["start"]["distance"]
    metrics = json.loads((run / "metrics.json").read_text())
    assert metrics["granulometry"]["ks"]["simulation"] < 0.05
    assert set(metrics["two_point"]["anisotropy"]) == {"reference", "start", "simulation"}
    for name in ("report.md", "slices.png", "twopoint_B.png", "granulometry.png", "histograms_12x12x24.png"):
        assert (run / name).is_file()


def test_concrete_two_point_control_in_the_mask(scene_out):
    """B(h) measured in the specimen's mask drives the annealing: exact sums, closer to the reference's B."""
    out = scene_out
    alone = json.loads((out / "annealing" / "metrics.json").read_text())["two_point"]
    record = json.loads((out / "two-point" / "run.json").read_text())
    metrics = json.loads((out / "two-point" / "metrics.json").read_text())["two_point"]
    assert record["annealing"]["control"] == "histograms,two-point"
    final = record["final"]
    assert final["two_point_distance"] == pytest.approx(final["two_point_distance_incremental"], abs=1e-8)
    assert metrics["rms"]["simulation"]["mean"] < 0.5 * metrics["rms"]["start"]["mean"]
    assert metrics["rms"]["simulation"]["mean"] < alone["rms"]["simulation"]["mean"]
    assert "in the mask of" in json.dumps(metrics["edge_correction"]["simulation"])
    assert check_overlaps(read_packing(out / "two-point" / "packing.txt")).ok
