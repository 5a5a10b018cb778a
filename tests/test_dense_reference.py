"""References measured in a ball: the mask of voxels inside it, counts, density, the simulation cube, names."""

import json
import math

import numpy as np
import pytest

from morphopack.analysis.formats import read_packing, write_packing
from morphopack.analysis.histograms import window_specs
from morphopack.analysis.overlap import check_overlaps
from morphopack.analysis.twopoint import auto_ball_region
from morphopack.packing.errors import InputError
from morphopack.packing.model import Packing
from morphopack.workflows.cli import main
from morphopack.workflows.pipelines.dense_reference import (MASK_VOXEL, ball_mask, ball_reference,
                                                            load_ball_reference, reference_path)
from morphopack.workflows.pipelines.reconstruct import ReconstructSettings
from morphopack.workflows.runtime.datasets import finney_packing


@pytest.fixture(scope="module")
def ball_data():
    """Centres uniform in a ball of radius 9 (non-periodic bounding box), radius 0.5."""
    rng = np.random.default_rng(3)
    points = rng.uniform(-9.0, 9.0, (6000, 3))
    points = points[np.linalg.norm(points, axis=1) <= 9.0][:1200]
    return Packing(points, np.full(len(points), 0.5), np.full(3, -9.5), np.full(3, 9.5), np.zeros(3, bool))


def test_mask_holds_only_voxels_wholly_inside_the_ball():
    centre, radius, voxel = (0.3, -0.2, 0.1), 2.0, 0.25
    mask = ball_mask(centre, radius, voxel)
    k, j, i = np.nonzero(mask.data)
    corners = np.array([[a, b, c] for a in (0, 1) for b in (0, 1) for c in (0, 1)], float)
    lower = mask.origin + np.stack([i, j, k], 1) * voxel
    farthest = np.max(np.linalg.norm(lower[:, None, :] + corners[None] * voxel - np.array(centre), axis=2), axis=1)
    assert np.all(farthest <= radius)
    # and every voxel whose centre lies a voxel diagonal inside is kept
    kk, jj, ii = np.indices(mask.data.shape)
    centres = mask.origin + (np.stack([ii, jj, kk], -1) + 0.5) * voxel
    deep = np.linalg.norm(centres - np.array(centre), axis=-1) <= radius - math.sqrt(3.0) * voxel
    assert np.all(mask.data[deep])


def test_ball_reference_counts_density_and_cube(ball_data):
    ball = auto_ball_region(ball_data)
    inside = np.linalg.norm(ball_data.centres - np.array(ball.centre), axis=1) <= ball.radius
    ref = ball_reference(ball_data, "2x2x4@1")
    assert ref.n == int(inside.sum())
    volume = 4.0 / 3.0 * math.pi * ball.radius**3
    assert ref.density == pytest.approx(inside.sum() * 4.0 / 3.0 * math.pi * 0.125 / volume, rel=1e-12)
    assert np.all(ref.periodic) and np.allclose(ref.hi - ref.lo, volume ** (1.0 / 3.0))
    assert np.allclose(0.5 * (ref.lo + ref.hi), ball.centre)
    # every window of the targets lies in the ball: fewer windows than the grid of the bounding cube holds
    side = 2.0 * ball.radius
    for h, spec in zip(ref.targets, window_specs("2x2x4@1", ("x", "y", "z"))):
        assert 0 < h.windows < np.prod([math.floor((side - a) / 1.0) + 1 for a in spec.lengths])
        # and at least those of the ball shrunk by a voxel diagonal (inscribed cube count is a lower bound)
        inner = 2.0 * (ball.radius - math.sqrt(3.0) * MASK_VOXEL * 0.5) / math.sqrt(3.0)
        assert h.windows >= np.prod([max(0, math.floor((inner - a) / 1.0)) for a in spec.lengths])


def test_ball_needs_non_periodic_data(ball_data):
    periodic = Packing(ball_data.centres, ball_data.radii, ball_data.lo, ball_data.hi, np.ones(3, bool))
    with pytest.raises(InputError, match="non-periodic"):
        ball_reference(periodic)


def test_finney_by_name(tmp_path, monkeypatch):
    assert reference_path("FINNEY") == str(finney_packing())
    monkeypatch.chdir(tmp_path)
    (tmp_path / "FINNEY").write_text("x")
    assert reference_path("FINNEY") == "FINNEY"  # an existing file of that name wins
    monkeypatch.chdir(finney_packing().parent)
    ref = load_ball_reference("finney_packing.csv", "4x4x8@2")
    assert 0.63 < ref.density < 0.645 and ref.info["measured_in"]["ball_radius"] > 17


def test_settings_accept_ball_and_refuse_other_words():
    ReconstructSettings(reference="FINNEY", region="ball").validate()
    with pytest.raises(InputError, match="region"):
        ReconstructSettings(reference="FINNEY", region="sphere").validate()
    with pytest.raises(InputError, match="YADE"):
        ReconstructSettings(reference="FINNEY", region="ball", engine="yade").validate()


def test_cli_reconstructs_measured_data_in_their_ball(tmp_path, capsys):
    """Finney's centres within 6 R of the middle (measured, overlapping): jammed start, density kept, hard spheres."""
    finney = read_packing(finney_packing())
    core = finney.subset(np.linalg.norm(finney.centres - finney.centres.mean(axis=0), axis=1) <= 6.0)
    write_packing(core, tmp_path / "core.csv")
    code = main(["reconstruct", "--reference", str(tmp_path / "core.csv"), "--region", "ball", "--windows",
                 "2x2x4@1", "--steps", "2000", "--no-report", "--no-progress", "-o", str(tmp_path / "out")])
    assert code == 0
    assert "overlapping pairs" in capsys.readouterr().err  # the reference is used as measured, with a warning
    record = json.loads((tmp_path / "out" / "run.json").read_text())
    assert record["start"]["choice"]["used"] == "jam" and record["reference"]["measured_in"]["ball_radius"] > 4
    final = read_packing(tmp_path / "out" / "packing.txt")
    assert abs(final.volume_fraction - record["reference"]["density"]) <= 0.005
    assert np.all(final.periodic) and check_overlaps(final).ok
