"""The start of a reconstruction: the auto rule, jammed starts at the exact density, their annealing range."""

import json

import numpy as np
import pytest

from morphopack.analysis.formats import read_packing, write_packing
from morphopack.analysis.overlap import check_overlaps
from morphopack.packing.errors import InputError
from morphopack.packing.jamming import jam
from morphopack.packing.model import Packing
from morphopack.workflows.cli import main
from morphopack.workflows.pipelines.reconstruct import ReconstructSettings, reconstruct
from morphopack.workflows.pipelines.reconstruction_start import (JAM_ALPHA, JAM_RANGE, JAM_TRIALS_PER_SPHERE,
                                                                 LATTICE_LIMIT, choose_start, jam_range, jam_schedule,
                                                                 jammed_start)

WINDOWS = "3x3x6@1.5"


@pytest.fixture(scope="module")
def dense_reference(tmp_path_factory):
    """A jammed packing of 200 unit spheres (a fast quench: p = 0.630), periodic."""
    packing = jam(np.ones(200), rate=None, seed=4).packing
    path = tmp_path_factory.mktemp("dense") / "reference.txt"
    write_packing(packing, path)
    return path, packing


@pytest.fixture(scope="module")
def dense_runs(dense_reference, tmp_path_factory):
    """Two reconstructions of the dense reference with the same seed (default start: auto)."""
    path, _ = dense_reference
    runs = []
    for k in range(2):
        out = tmp_path_factory.mktemp(f"run{k}")
        settings = ReconstructSettings(reference=str(path), windows=WINDOWS, steps=8000, seed=1, report=False)
        runs.append((reconstruct(settings, out, progress=False, checkpoint_every=None), out))
    return runs


def test_auto_rule_uses_the_lattice_up_to_the_limit_and_jams_above():
    assert choose_start("auto", 0.45).used == "lattice"
    assert choose_start("auto", LATTICE_LIMIT).used == "lattice"
    above = choose_start("auto", 0.50)
    assert above.used == "jam" and "0.48" in above.reason
    assert choose_start("lattice", 0.64).used == "lattice"
    assert choose_start("jam", 0.30).used == "jam"
    with pytest.raises(InputError):
        choose_start("crystal", 0.5)


def test_dense_reference_starts_jammed_and_keeps_its_density_exactly(dense_reference, dense_runs):
    _, reference = dense_reference
    record, out = dense_runs[0]
    choice = record["start"]["choice"]
    assert choice["requested"] == "auto" and choice["used"] == "jam" and choice["reason"]
    assert record["start"]["target_reached"]
    assert abs(record["final"]["density"] - reference.volume_fraction) < 1e-9
    final = read_packing(out / "packing.txt")
    assert final.n == reference.n
    assert abs(final.volume_fraction - reference.volume_fraction) <= 0.005
    assert check_overlaps(final).ok and check_overlaps(read_packing(out / "start.txt")).ok
    saved = json.loads((out / "run.json").read_text())
    assert saved["start"]["choice"]["used"] == "jam"
    # the annealing range comes from the start's gaps, far below the default R; α of a jammed start
    assert record["annealing"]["d0"] < 0.1 and record["annealing"]["alpha"] == JAM_ALPHA
    # the jam overshoots by JAM_MARGIN and is dilated back: room to move (a start held by its contacts has d0 ~ 1e-9)
    assert record["start"]["dilation"] ** 3 > 1.0 + 1e-4 and record["annealing"]["d0"] > 1e-4
    assert record["annealing"]["acceptance"] > 0.1
    assert record["settings"]["steps"] == 8000 and record["settings"]["alpha"] == JAM_ALPHA


def test_same_seed_same_bits(dense_runs):
    (_, a), (_, b) = dense_runs
    pa, pb = read_packing(a / "packing.txt"), read_packing(b / "packing.txt")
    assert np.array_equal(pa.centres, pb.centres) and np.array_equal(pa.hi, pb.hi)


def test_lattice_start_on_request(dense_reference, tmp_path):
    """Above the limit too (here p = 0.5: 200 spheres at 0.63 do not fit on a lattice of the box)."""
    path, _ = dense_reference
    code = main(["reconstruct", "--reference", str(path), "--windows", WINDOWS, "--start", "lattice",
                 "--density", "0.5", "--mc-sweeps", "2", "--steps", "200", "--no-report", "--no-progress", "-o", str(tmp_path)])
    assert code == 0
    choice = json.loads((tmp_path / "run.json").read_text())["start"]["choice"]
    assert choice == {**choice, "requested": "lattice", "used": "lattice"}


def test_unreachable_target_keeps_hard_spheres_and_says_so(capsys):
    lo, hi = np.zeros(3), np.full(3, 5.0)
    density = 0.70  # above random close packing of equal spheres
    radii = np.full(30, (density * 125.0 / (30 * 4.0 / 3.0 * np.pi)) ** (1.0 / 3.0))
    packing, record = jammed_start(radii, lo, hi, np.ones(3, bool), density, seed=0)
    assert not record["target_reached"] and check_overlaps(packing).ok
    assert packing.volume_fraction < density and np.all(packing.hi > hi)
    assert "below the target" in capsys.readouterr().err


def test_jammed_start_needs_a_cube():
    with pytest.raises(InputError, match="cubic"):
        jammed_start(np.ones(10), np.zeros(3), np.array([10.0, 10.0, 12.0]), np.ones(3, bool), 0.5, seed=0)


def test_jam_range_is_a_multiple_of_the_median_nearest_gap():
    # simple cubic lattice of unit spheres with spacing 2.2: every nearest gap is 0.2
    grid = np.stack(np.meshgrid(*[np.arange(4) * 2.2] * 3, indexing="ij"), -1).reshape(-1, 3) + 1.1
    periodic = Packing(grid, np.ones(len(grid)), np.zeros(3), np.full(3, 8.8), np.ones(3, bool))
    assert jam_range(periodic) == pytest.approx(JAM_RANGE * 0.2, rel=1e-9)
    closed = Packing(grid, np.ones(len(grid)), np.zeros(3), np.full(3, 8.8), np.zeros(3, bool))
    assert jam_range(closed) == pytest.approx(JAM_RANGE * 0.2, rel=1e-9)


def test_jam_schedule_fills_only_what_is_left_at_its_default(dense_reference):
    _, packing = dense_reference
    settings, d0 = jam_schedule(ReconstructSettings(reference="x"), packing, 200)
    assert (settings.steps, settings.alpha, d0) == (JAM_TRIALS_PER_SPHERE * 200, JAM_ALPHA, jam_range(packing))
    settings, d0 = jam_schedule(ReconstructSettings(reference="x", steps=5, alpha=3.0, d0=0.5), packing, 200)
    assert (settings.steps, settings.alpha, d0) == (5, 3.0, 0.5)
