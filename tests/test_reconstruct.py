"""The reconstruct pipeline: outputs, references (packing, JSON), anisotropy, CLI, scene step, YADE engine."""

import json
import shutil

import numpy as np
import pytest

from morphopack.analysis.formats import read_packing, write_packing
from morphopack.analysis.histograms import local_number_histograms
from morphopack.analysis.jamming_certificate import certify
from morphopack.analysis.overlap import check_overlaps
from morphopack.packing.lattice import fcc_packing
from morphopack.workflows.cli import main
from morphopack.workflows.pipelines.reconstruct import ReconstructSettings, reconstruct
from morphopack.workflows.pipelines.reconstruction_report import CERTIFICATE_KEYS, orientation_contrast
from morphopack.workflows.pipelines.reference import load_reference, packing_reference

WINDOWS = "4x4x8@2"


@pytest.fixture(scope="module")
def matrix(equilibrated):
    return equilibrated(0.45, 5)


@pytest.fixture(scope="module")
def layered(matrix, thinned):
    """Flat aggregates orthogonal to z: dense slabs z mod L/2 < L/4, a quarter of the spheres elsewhere (p = 0.27)."""
    return thinned(matrix, (matrix.centres[:, 2] % (0.5 * matrix.hi[2])) < 0.25 * matrix.hi[2], 0.25)


@pytest.fixture(scope="module")
def reference_file(tmp_path_factory, layered):
    path = tmp_path_factory.mktemp("ref") / "reference.txt"
    write_packing(layered, path)
    return path


def test_gap_generation_run_writes_everything(tmp_path, reference_file, layered):
    settings = ReconstructSettings(reference=str(reference_file), windows=WINDOWS, gap_from=0.4, steps=3000,
                                   mc_sweeps=50, seed=2)
    reconstruct(settings, tmp_path, progress=False)
    for name in ("packing.txt", "packing.vtu", "start.txt", "run.json", "reference_histograms.json", "report.md",
                 "metrics.json", "slices.png", "twopoint_B.png", "distance.png", "histograms_4x4x8.png"):
        assert (tmp_path / name).is_file(), name
    final = read_packing(tmp_path / "packing.txt")
    assert final.n == layered.n  # deletion reached exactly the reference count
    assert check_overlaps(final).ok
    run = json.loads((tmp_path / "run.json").read_text())
    assert run["deletion"]["final_count"] == layered.n
    assert run["start"]["n"] == run["deletion"]["initial_count"] > layered.n
    assert run["final"]["distance_drift"] < 1e-9
    assert run["final"]["distance"] < run["deletion"]["distance"] < run["start"]["distance"]
    distances = run["annealing"]["history"]["distance"]
    assert np.all(np.diff(distances) <= 1e-12)
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert set(metrics["two_point"]["rms"]["simulation"]) == {"x", "y", "z", "mean"}
    assert metrics["Q6"]["simulation"] is not None
    assert "| 4x4x8@2 | z |" in (tmp_path / "report.md").read_text()
    # the report's certificate is the one certify gives the final packing (a loose fluid: not jammed)
    expected = certify(final).as_dict()
    assert metrics["certificate"]["simulation"] == {k: expected[k] for k in CERTIFICATE_KEYS if k != "z_backbone"} | {
        "z_backbone": None}  # no backbone: NaN, written as null
    assert not metrics["certificate"]["simulation"]["jammed"]
    assert "| jammed (at its contact tolerance) | no | no | no |" in (tmp_path / "report.md").read_text()


def test_annealing_recovers_the_anisotropy(tmp_path, layered):
    reference = packing_reference(layered, WINDOWS)
    settings = ReconstructSettings(reference="layered", windows=WINDOWS, steps=100 * layered.n, mc_sweeps=100,
                                   seed=3, report=False)
    record = reconstruct(settings, tmp_path, progress=False, reference=reference)
    contrast = {name: orientation_contrast(local_number_histograms(p, WINDOWS))["4x4x8"]
                for name, p in (("reference", layered), ("start", read_packing(tmp_path / "start.txt")),
                                ("simulation", read_packing(tmp_path / "packing.txt")))}
    ref, start, sim = contrast["reference"], contrast["start"], contrast["simulation"]
    assert ref["z-x"] > 5 * ref["x-y"]  # the reference is anisotropic along z
    assert start["z-x"] < 0.3 * ref["z-x"]  # the homogeneous start is not
    assert sim["z-x"] > 0.6 * ref["z-x"] and sim["z-y"] > 0.6 * ref["z-y"]
    assert sim["x-y"] < 0.3 * sim["z-x"]
    assert record["final"]["distance"] < 0.2 * record["start"]["distance"]


def test_histogram_specification_round_trip(tmp_path, reference_file):
    first = tmp_path / "first"
    reconstruct(ReconstructSettings(reference=str(reference_file), windows=WINDOWS, steps=500, mc_sweeps=10,
                                    report=False), first, progress=False)
    spec = first / "reference_histograms.json"
    again = load_reference(spec)
    original = load_reference(reference_file, WINDOWS)
    assert again.n == original.n and again.density == pytest.approx(original.density)
    for a, b in zip(again.targets, original.targets):
        assert a.spec == b.spec and np.array_equal(a.histogram, b.histogram)
    second = tmp_path / "second"
    record = reconstruct(ReconstructSettings(reference=str(spec), steps=500, mc_sweeps=10, report=False), second,
                         progress=False)
    assert record["final"]["n"] == original.n
    assert record["start"]["distance"] == pytest.approx(json.loads((first / "run.json").read_text())["start"]["distance"])


def test_command_line(tmp_path, reference_file, capsys):
    out = tmp_path / "cli"
    status = main(["reconstruct", "--reference", str(reference_file), "--windows", WINDOWS, "--steps", "300",
                   "--mc-sweeps", "5", "--no-report", "--no-progress", "--strict", "--seed", "4", "-o", str(out)])
    assert status == 0
    assert "spheres, p = 0.27" in capsys.readouterr().out
    assert json.loads((out / "run.json").read_text())["annealing"]["strict"] is True
    for argv, message in (
        (["--reference", str(tmp_path / "missing.txt")], "no such reference"),
        (["--reference", str(reference_file), "--gap-from", "1.5"], "--gap-from"),
        (["--reference", str(reference_file), "--gap-from", "0.2"], "denser"),
        (["--reference", str(reference_file), "--windows", "4x4@2"], "bad window"),
    ):
        assert main(["reconstruct", *argv, "--no-progress", "-o", str(tmp_path / "bad")]) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("morphopack: error:") and message in err and "\n" not in err


def test_scene_step_with_two_runs(tmp_path, reference_file, monkeypatch):
    from morphopack.workflows.cli.scene import run_scene

    shutil.copy(reference_file, tmp_path / "packing.txt")
    scene = tmp_path / "scene.toml"
    scene.write_text(f"""
[scene]
output = "{tmp_path}"
steps = ["reconstruct"]

[reconstruct]
reference = "{{output}}/packing.txt"
windows = "{WINDOWS}"
steps = 400
mc_sweeps = 5
report = false
runs = [{{ output = "annealing" }}, {{ output = "gaps", gap_from = 0.35 }}]
""")
    done = run_scene(scene, progress=False)
    assert done[0][0] == "reconstruct"
    for name in ("annealing", "gaps"):
        assert (tmp_path / name / "packing.txt").is_file()
    assert "deletion" in json.loads((tmp_path / "gaps" / "run.json").read_text())


@pytest.mark.yade
@pytest.mark.skipif(shutil.which("yade") is None, reason="no yade on PATH")
def test_yade_engine_gives_the_embedded_result(tmp_path, reference_file):
    results = {}
    for engine in ("embedded", "yade"):
        settings = ReconstructSettings(reference=str(reference_file), windows=WINDOWS, gap_from=0.35, steps=1500,
                                       mc_sweeps=10, seed=5, engine=engine, steps_per_call=200, report=False)
        record = reconstruct(settings, tmp_path / engine, progress=False)
        results[engine] = (read_packing(tmp_path / engine / "packing.txt"), record)
    (a, ra), (b, rb) = results["embedded"], results["yade"]
    assert np.array_equal(a.centres, b.centres)
    assert ra["annealing"]["distance"] == rb["annealing"]["distance"]
    assert rb["annealing"]["trial_moves"] == 1500
    stats = json.loads((tmp_path / "yade" / "yade" / "anneal.stats.json").read_text())
    assert stats["yade"]["pyrunner_calls"] == 8 and stats["yade"]["bodies_equal_annealing"]


def test_image_reference_goes_through_the_image_pipeline(tmp_path):
    from morphopack.analysis.images import write_image
    from morphopack.analysis.voxelize import voxelize

    spheres = fcc_packing(0.3, 3)  # 108 spheres apart from each other: segmentation finds them all
    path = tmp_path / "reference.tif"
    write_image(voxelize(spheres, 0.25, dtype="uint8", levels=(0, 200)), path)
    reference = load_reference(path, "3x3x6@1.5")
    assert reference.kind == "image" and reference.n == spheres.n
    assert reference.periodic.tolist() == spheres.periodic.tolist()
    assert abs(reference.radii.mean() - 1.0) < 0.05  # equivalent radii of the grains
    record = reconstruct(ReconstructSettings(reference=str(path), windows="3x3x6@1.5", steps=1000, mc_sweeps=10,
                                             report=False), tmp_path / "out", progress=False)
    assert record["reference"]["kind"] == "image" and record["final"]["n"] == spheres.n


def test_radii_from_a_given_granulometry(tmp_path, reference_file, layered):
    sample = np.random.default_rng(2).uniform(0.8, 1.1, 50)
    (tmp_path / "radii.txt").write_text("# radii\n" + "\n".join(f"{r!r}" for r in sample) + "\n")
    record = reconstruct(ReconstructSettings(reference=str(reference_file), windows=WINDOWS, steps=500, mc_sweeps=10,
                                             radii_from=str(tmp_path / "radii.txt"), report=False),
                         tmp_path / "out", progress=False)
    final = read_packing(tmp_path / "out" / "packing.txt")
    assert final.n == layered.n and check_overlaps(final).ok
    assert np.quantile(final.radii, [0.1, 0.5, 0.9]) == pytest.approx(np.quantile(sample, [0.1, 0.5, 0.9]), abs=0.01)
    assert record["final"]["density"] != pytest.approx(layered.volume_fraction, abs=1e-3)  # same N, other sizes
