"""Two-point control of the annealing (packing.twopoint_control): exact incremental B(h), objective, resume."""

import numpy as np
import pytest

from morphopack.analysis.histograms import WindowCounts, local_number_histograms
from morphopack.analysis.images import VoxelImage
from morphopack.analysis.overlap import check_overlaps
from morphopack.analysis.twopoint import two_point_functions
from morphopack.packing import InputError, Packing
from morphopack.packing import _twopoint_control_kernel as kernel
from morphopack.packing import twopoint_control
from morphopack.packing.annealing import Annealing
from morphopack.packing.lattice import fcc_packing
from morphopack.packing.montecarlo import MonteCarlo, _box_arrays
from morphopack.packing.twopoint_control import TwoPointTarget
from morphopack.workflows.pipelines.window_control import window_control
from morphopack.workflows.runtime.state_codec import decode, encode

WINDOWS = "4x4x8@2"
H_MAX, DH = 6.0, 0.25  # h_max + σ > L/2 = 5.4: pairs reach lags through the second image


@pytest.fixture(scope="module")
def fluid():
    mc = MonteCarlo(fcc_packing(0.35, 3), move="metropolis", seed=5, tune_sweeps=10)
    mc.run(100)
    return mc.packing


@pytest.fixture(scope="module")
def specimen():
    """A closed box of 500 spheres cut to a z-axis cylinder, and the cylinder as a voxel mask (voxel 0.5)."""
    mc = MonteCarlo(fcc_packing(0.35, 5), move="metropolis", seed=6, tune_sweeps=10)
    mc.run(60)
    fluid = mc.packing
    centre, radius = (fluid.lo + fluid.hi) / 2.0, 0.5 * float(np.min(fluid.hi - fluid.lo))
    lateral = np.hypot(*(fluid.centres[:, :2] - centre[:2]).T)
    inside = ((lateral <= radius - fluid.radii) & np.all(fluid.centres[:, 2:] - fluid.radii[:, None] >= fluid.lo[2], 1)
              & np.all(fluid.centres[:, 2:] + fluid.radii[:, None] <= fluid.hi[2], 1))
    packing = Packing(fluid.centres[inside], fluid.radii[inside], fluid.lo, fluid.hi, [False, False, False])
    voxel = 0.5
    shape = np.ceil((fluid.hi - fluid.lo) / voxel).astype(int)[::-1]
    z, y, x = np.indices(shape)
    mask = np.hypot(fluid.lo[0] + (x + 0.5) * voxel - centre[0], fluid.lo[1] + (y + 0.5) * voxel - centre[1]) <= radius
    return packing, VoxelImage(mask, voxel, fluid.lo)


def curves_of(packing, h_max=H_MAX, mask=None):
    tp = two_point_functions(packing, ("x", "y", "z"), h_max=h_max, dh=DH, region=mask)
    return np.stack([tp.B[a] for a in "xyz"]), tp.density


def rows(packing):
    S = np.zeros((packing.n, 8))
    S[:, :3] = packing.centres
    S[:, 3] = packing.radii
    box, _ = _box_arrays(packing.lo, packing.hi, packing.periodic, 2.0 * packing.radii.max(), packing.n)
    return S, box


def closed_slab(packing):
    """The spheres of ``packing`` wholly inside its box, closed along x and z."""
    inside = np.all((packing.centres - packing.radii[:, None] >= packing.lo)
                    & (packing.centres + packing.radii[:, None] <= packing.hi), axis=1)
    return Packing(packing.centres[inside], packing.radii[inside], packing.lo, packing.hi, [False, True, False])


@pytest.mark.parametrize("support, polydisperse", [("periodic", False), ("slab", False), ("periodic", True),
                                                   ("cylinder mask", True)])
def test_incremental_curves_equal_a_recount_and_the_lens_volume_sum(fluid, specimen, support, polydisperse):
    start, mask = {"periodic": (fluid, None), "slab": (closed_slab(fluid), None), "cylinder mask": specimen}[support]
    if polydisperse:  # radii 0.6-1 R: unequal lens volumes
        radii = start.radii * np.random.default_rng(2).uniform(0.6, 1.0, start.n)
        start = Packing(start.centres, radii, start.lo, start.hi, start.periodic)
    h_max = H_MAX if support == "periodic" else 1.5  # minus-sampling: the eroded region must hold centres
    B, p = curves_of(start, h_max, mask)
    S, box = rows(start)
    region = None if mask is None else (mask.data, mask.origin, mask.voxel_size)
    state = twopoint_control.kernel_state(TwoPointTarget(0.9 * B, DH, p, region=region), S, box, start.lo, start.hi,
                                          start.periodic)
    np.testing.assert_allclose(twopoint_control.curves(state), B, rtol=0, atol=1e-9)
    rng = np.random.default_rng(1)
    length = start.hi - start.lo
    for _ in range(300):  # any moves (overlaps too: B is then still the sum of lens volumes)
        k = int(rng.integers(start.n))
        x = S[k, :3] + rng.normal(scale=0.4, size=3)
        x = np.where(start.periodic, start.lo + (x - start.lo) % length, np.clip(x, start.lo, start.hi))
        pending = kernel.trial(k, *x, S, box, *state)
        if rng.random() < 0.5:
            kernel.accept(k, *x, S, box, *state)
            S[k, :3] = x
            assert twopoint_control.distance(state) == pending
    sums, distance = twopoint_control.recount(state, S, box)
    assert np.array_equal(sums, state[8])  # integer quanta: bit for bit
    assert distance == twopoint_control.distance(state)
    moved = Packing(S[:, :3].copy(), S[:, 3].copy(), start.lo, start.hi, start.periodic)
    np.testing.assert_allclose(twopoint_control.curves(state), curves_of(moved, h_max, mask)[0], rtol=0, atol=1e-9)


def annealing(start, reference, weight, steps=3000, **options):
    counts = WindowCounts(start, WINDOWS)
    counts.set_reference(local_number_histograms(reference, WINDOWS))
    B, p = curves_of(reference)
    return Annealing(start, window_control(counts), steps=steps, seed=3, records=steps,
                     two_point=TwoPointTarget(B, DH, p, weight), **options)


def test_two_point_objective_decreases_and_stays_exact(fluid):
    start = fcc_packing(0.35, 3)
    run = annealing(start, fluid, weight=5.0)
    run.run()
    h = run.history
    objective = h["distance"] + 5.0 * h["two_point_distance"]
    assert np.all(np.diff(objective) <= 1e-12)
    assert run.two_point_distance < 0.5 * run.stats()["initial_two_point_distance"]
    final = run.packing
    assert check_overlaps(final).ok
    np.testing.assert_allclose(run.two_point_curves, curves_of(final)[0], rtol=0, atol=1e-9)
    B, p = curves_of(fluid)
    rms = np.sqrt(np.mean((curves_of(final)[0] - B) ** 2, axis=1)).sum() / (p * (1 - p))
    assert run.two_point_distance == pytest.approx(rms, abs=1e-9)
    # the control matters: the histograms alone leave B farther from the reference
    alone = annealing(start, fluid, weight=0.0)
    alone.run()
    assert "two_point_distance" in alone.history
    assert run.two_point_distance < 0.7 * alone.two_point_distance


def test_resume_from_checkpoint_state_is_bit_identical(fluid):
    start = fcc_packing(0.35, 3)
    whole = annealing(start, fluid, weight=2.0, steps=2000)
    whole.run()
    part = annealing(start, fluid, weight=2.0, steps=2000)
    part.run(700)
    tree, arrays = encode({"annealing": part.checkpoint_state()})
    saved = decode(tree, arrays)["annealing"]
    counts = WindowCounts(part.packing, WINDOWS)
    counts.set_reference(local_number_histograms(fluid, WINDOWS))
    resumed = Annealing.restore(saved, window_control(counts))
    resumed.run()
    assert np.array_equal(resumed.packing.centres, whole.packing.centres)
    assert resumed.two_point_distance == whole.two_point_distance
    assert np.array_equal(resumed.history["two_point_distance"], whole.history["two_point_distance"])


def test_refusals(fluid):
    B, p = curves_of(fluid)
    S, box = rows(fluid)
    long = TwoPointTarget(np.zeros((3, 29)), DH, p)  # h_max = 7: h_max + 4 r_max > L = 10.9
    with pytest.raises(InputError, match="periodic side"):
        twopoint_control.kernel_state(long, S, box, fluid.lo, fluid.hi, fluid.periodic)
    for bad in ({"B": np.zeros((2, 5))}, {"dh": 0.0}, {"density": 1.0}, {"weight": -1.0}):
        with pytest.raises(InputError, match="two-point target"):
            TwoPointTarget(**{"B": B, "dh": DH, "density": p, **bad})
    counts = WindowCounts(fluid, WINDOWS)
    counts.set_reference(local_number_histograms(fluid, WINDOWS))
    with pytest.raises(InputError, match="TwoPointTarget"):
        Annealing(fluid, window_control(counts), two_point=B)
