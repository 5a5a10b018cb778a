"""Cylinder containers: implantation, Monte Carlo, annealing and a whole reconstruction keep every sphere wholly inside."""

import math

import numpy as np
import pytest
from scipy.spatial.distance import pdist

from morphopack.analysis.formats import read_packing
from morphopack.analysis.histograms import WindowCounts, local_number_histograms
from morphopack.analysis.images import VoxelImage
from morphopack.analysis.masks import cylinder_mask
from morphopack.analysis.overlap import check_overlaps
from morphopack.packing.annealing import Annealing
from morphopack.packing.container import Container, check_contained, container_violations
from morphopack.packing.errors import InputError
from morphopack.packing.model import Packing
from morphopack.packing.montecarlo import MonteCarlo
from morphopack.packing.polydisperse import implant, random_implant
from morphopack.packing.starts import grown_implant, start_packing
from morphopack.workflows.pipelines.reconstruct import ReconstructSettings, reconstruct
from morphopack.workflows.pipelines.reference import masked_reference
from morphopack.workflows.pipelines.window_control import window_control

LO, HI = np.zeros(3), np.array([24.0, 24.0, 20.0])
CLOSED = np.zeros(3, bool)
CYLINDER = Container.cylinder(12.0, 12.0, 10.0)


def wholly_inside(packing, cx, cy, radius):
    """Independent check: distance of each centre to the axis plus its radius within R, z inside the faces."""
    c, r = packing.centres, packing.radii
    axis = np.hypot(c[:, 0] - cx, c[:, 1] - cy)
    tol = 1e-12 * radius
    return bool(np.all(axis + r <= radius + tol) and np.all(c[:, 2] - r >= packing.lo[2] - tol)
                and np.all(c[:, 2] + r <= packing.hi[2] + tol))


def no_overlap(packing):
    """Brute force: every pair at least r_i + r_j apart (a tolerance of rounding units)."""
    d = pdist(packing.centres)
    i, j = np.triu_indices(packing.n, 1)
    return bool(np.all(d >= (packing.radii[i] + packing.radii[j]) * (1 - 1e-12)))


def unequal_radii(n, seed=0):
    rng = np.random.default_rng(seed)
    return np.exp(rng.normal(0.0, 0.4, n))


def test_container_values_and_rule():
    assert Container.parse("box").is_box
    c = Container.parse("cylinder:1.5, 2, 3")
    assert (c.cx, c.cy, c.radius) == (1.5, 2.0, 3.0)
    assert Container.from_dict(c.as_dict()) == c
    assert Container.from_dict(Container().as_dict()).is_box
    inside = c.inside([[1.5, 2.0, 0.0], [3.5, 2.0, 0.0], [3.6, 2.0, 0.0], [1.5, 2.0, 0.0]], [1.0, 1.0, 1.0, 3.5])
    assert inside.tolist() == [True, True, False, False]  # touching the wall is inside
    assert math.isclose(c.volume([0, 0, 0], [10, 10, 4]), math.pi * 9 * 4)
    for bad in ("cylinder:1,2", "sphere:1,2,3", "cylinder:0,0,-1"):
        with pytest.raises(InputError):
            Container.parse(bad)
    with pytest.raises(InputError, match="closed"):
        c.check_box([-5, -5, 0], [10, 10, 4], (True, False, False))
    with pytest.raises(InputError, match="leaves the box"):
        c.check_box([0, 0, 0], [10, 10, 4], CLOSED)


@pytest.mark.parametrize("method", ["lattice", "random"])
def test_implantations_put_every_sphere_inside_the_cylinder(method):
    radii = np.ones(300) if method == "lattice" else unequal_radii(300)
    place = implant if method == "lattice" else random_implant
    p = place(radii, LO, HI, CLOSED, seed=3, container=CYLINDER)
    assert p.n == 300 and np.array_equal(np.sort(p.radii), np.sort(radii))
    assert wholly_inside(p, 12.0, 12.0, 10.0) and no_overlap(p)
    assert container_violations(p, CYLINDER).size == 0


def test_start_falls_back_to_random_implantation_for_very_unequal_radii():
    radii = np.concatenate([np.full(2, 4.0), np.full(400, 0.6)])
    p, method = start_packing(radii, LO, HI, CLOSED, seed=1, container=CYLINDER)
    assert method == "random" and wholly_inside(p, 12.0, 12.0, 10.0) and no_overlap(p)
    with pytest.raises(InputError, match="fill 1.33 times"):
        start_packing(np.full(2000, 1.0), LO, HI, CLOSED, container=CYLINDER)  # p = 1.33 in the cylinder


@pytest.mark.slow
def test_a_dense_start_in_the_cylinder_is_grown_to_the_exact_radii():
    radii = unequal_radii(200, 5)
    radii *= (0.47 * CYLINDER.volume(LO, HI) / np.sum(4 / 3 * math.pi * radii**3)) ** (1 / 3)
    p = grown_implant(radii, LO, HI, CLOSED, seed=2, container=CYLINDER)
    assert np.array_equal(p.radii, radii)
    assert wholly_inside(p, 12.0, 12.0, 10.0) and no_overlap(p)


def test_monte_carlo_and_annealing_moves_stay_in_the_cylinder():
    start = random_implant(unequal_radii(250, 2), LO, HI, CLOSED, seed=2, container=CYLINDER)
    mc = MonteCarlo(start, move="metropolis", seed=4, tune_sweeps=5, container=CYLINDER)
    for _ in range(4):
        mc.run(25)
        assert wholly_inside(mc.packing, 12.0, 12.0, 10.0) and no_overlap(mc.packing)
    assert mc.acceptance > 0.2
    # the same moves without the container leave it
    free = MonteCarlo(start, move="metropolis", seed=4, tune_sweeps=5)
    free.run(100)
    assert not wholly_inside(free.packing, 12.0, 12.0, 10.0)
    mask = VoxelImage(cylinder_mask((40, 48, 48), 24.0, 24.0, 20.0), 0.5, 0.0)
    reference = local_number_histograms(mc.packing, "4x4x8@2", mask=mask)
    counts = WindowCounts(start, "4x4x8@2", mask=mask)
    counts.set_reference(reference)
    run = Annealing(start, window_control(counts), steps=4000, seed=5, container=CYLINDER)
    run.run()
    final = run.packing
    assert wholly_inside(final, 12.0, 12.0, 10.0) and no_overlap(final)
    assert run.stats()["distance"] <= run.stats()["initial_distance"]
    with pytest.raises(InputError, match="not wholly inside"):
        MonteCarlo(free.packing, container=CYLINDER)
    with pytest.raises(InputError, match="event chains"):
        MonteCarlo(start, move="event-chain", container=CYLINDER)


def test_masked_window_counts_follow_moves_like_a_recount():
    rng = np.random.default_rng(1)
    mask = VoxelImage(cylinder_mask((30, 30, 30), 15.0, 15.0, 13.0), 1.0, 0.0)
    box = (np.zeros(3), np.full(3, 30.0), CLOSED)
    a = Packing(rng.random((400, 3)) * 30, np.full(400, 0.5), *box)
    b = Packing(rng.random((400, 3)) * 30, np.full(400, 0.5), *box)
    reference = local_number_histograms(a, "4x4x8@2", mask=mask)
    counts = WindowCounts(b, "4x4x8@2", mask=mask)
    counts.set_reference(reference)
    for _ in range(300):
        i, x = int(rng.integers(400)), rng.random(3) * 30
        if counts.trial_move(i, x) <= 0:
            counts.move(i, x)
    recount = local_number_histograms(counts.packing, "4x4x8@2", mask=mask)
    for mine, theirs in zip(counts.histograms, recount):
        assert np.array_equal(mine.histogram, theirs.histogram) and mine.windows == theirs.windows
    assert counts.distance == pytest.approx(counts.distance_to(), abs=1e-12)


def test_cylinder_reconstruction_keeps_every_sphere_wholly_inside(tmp_path):
    """A whole reconstruction (random start, translations, annealing) in a cylinder: independent checks."""
    specimen = random_implant(unequal_radii(350, 7), LO, HI, CLOSED, seed=7, container=CYLINDER)
    mask = VoxelImage(cylinder_mask((40, 48, 48), 24.0, 24.0, 20.0), 0.5, 0.0)
    reference = masked_reference(specimen, mask, CYLINDER, LO, HI, windows="4x4x8@2", source="specimen")
    settings = ReconstructSettings(reference="specimen", steps=3000, mc_sweeps=20, seed=1, report=False)
    record = reconstruct(settings, tmp_path, progress=False, reference=reference, checkpoint_every=None)
    final = read_packing(tmp_path / "packing.txt")
    assert final.n == 350 and wholly_inside(final, 12.0, 12.0, 10.0) and no_overlap(final)
    assert check_overlaps(final).ok
    check_contained(final, CYLINDER)
    assert record["container"] == CYLINDER.as_dict() == record["final"]["container_check"]["container"]
    assert record["final"]["distance"] < record["start"]["distance"]
    volume = math.pi * 100.0 * 20.0
    assert record["final"]["density"] == pytest.approx(np.sum(4 / 3 * math.pi * final.radii**3) / volume)
    assert "# container cylinder:12.0,12.0,10.0" in (tmp_path / "packing.txt").read_text()


def test_interrupted_cylinder_reconstruction_resumes_bit_identical(tmp_path, monkeypatch):
    """The checkpoint keeps the mask and the container: a resumed run equals the uninterrupted one."""
    import morphopack.packing.annealing as annealing_module
    from morphopack.workflows.runtime import checkpoint as ck
    from test_checkpoint import _interrupt_after, _Killed

    specimen = random_implant(unequal_radii(200, 8), LO, HI, CLOSED, seed=8, container=CYLINDER)
    mask = VoxelImage(cylinder_mask((40, 48, 48), 24.0, 24.0, 20.0), 0.5, 0.0)
    reference = masked_reference(specimen, mask, CYLINDER, LO, HI, windows="4x4x8@2", source="specimen")
    settings = ReconstructSettings(reference="specimen", steps=3000, mc_sweeps=10, seed=2, report=False)
    reconstruct(settings, tmp_path / "full", progress=False, reference=reference, checkpoint_every=None)
    with monkeypatch.context() as patch:
        patch.setattr(annealing_module, "_CHUNK", 500)
        _interrupt_after(patch, 2, when=lambda state: state["phase"] == "anneal")
        with pytest.raises(_Killed):
            reconstruct(settings, tmp_path / "cut", progress=False, reference=reference, checkpoint_every=1.0)
    state = ck.load_checkpoint(tmp_path / "cut", "reconstruct")
    assert state["reference"].container == CYLINDER and np.array_equal(state["reference"].mask.data, mask.data)
    reconstruct(settings, tmp_path / "cut", progress=False, resume=state, checkpoint_every=None)
    for name in ("packing.txt", "start.txt"):
        assert (tmp_path / "cut" / name).read_bytes() == (tmp_path / "full" / name).read_bytes()


@pytest.mark.slow
def test_gap_generation_from_a_dense_fraction_grows_its_start_in_the_cylinder(tmp_path):
    specimen = random_implant(unequal_radii(250, 7), LO, HI, CLOSED, seed=7, container=CYLINDER)
    mask = VoxelImage(cylinder_mask((40, 48, 48), 24.0, 24.0, 20.0), 0.5, 0.0)
    reference = masked_reference(specimen, mask, CYLINDER, LO, HI, windows="4x4x8@2", source="specimen")
    settings = ReconstructSettings(reference="specimen", steps=2000, mc_sweeps=10, seed=1, report=False, gap_from=0.5)
    record = reconstruct(settings, tmp_path, progress=False, reference=reference, checkpoint_every=None)
    assert record["start"]["implantation"] == "grown" and record["start"]["choice"]["used"] == "grown"
    assert record["start"]["density"] == pytest.approx(0.5, abs=0.01)
    final = read_packing(tmp_path / "packing.txt")
    assert final.n == 250 and wholly_inside(final, 12.0, 12.0, 10.0) and no_overlap(final)
