"""Order metrics: Steinhardt Q6 (freud), g(r) (freud), coordination number."""

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import cKDTree
from scipy.special import sph_harm

from morphopack.analysis.formats import read_packing
from morphopack.analysis.order import (
    FCC_Q6,
    contact_pairs,
    coordination_number,
    freud_system,
    local_q6_mean,
    q6_random_reference,
    radial_distribution,
    steinhardt_q6,
)
from morphopack.packing import InputError, Packing
from morphopack.packing.lattice import MAX_DENSITY, fcc_packing, hard_core_radius
from morphopack.packing.rsa import random_sequential_addition
from morphopack.workflows.runtime.datasets import finney_packing

DATA = Path(__file__).parent / "data"


def global_q6_by_hand(packing, k=12):
    """Q6 = √(4π/13 Σ_m |mean over all bonds of Y_6m|²), bonds to the k nearest neighbours (scipy only)."""
    side = packing.box_size
    tree = cKDTree(packing.centres - packing.lo, boxsize=side)
    _, neighbours = tree.query(packing.centres - packing.lo, k=k + 1)
    bonds = packing.centres[neighbours[:, 1:]] - packing.centres[:, None, :]
    bonds -= side * np.rint(bonds / side)
    bonds = bonds.reshape(-1, 3)
    r = np.linalg.norm(bonds, axis=1)
    polar = np.arccos(np.clip(bonds[:, 2] / r, -1, 1))
    azimuth = np.mod(np.arctan2(bonds[:, 1], bonds[:, 0]), 2 * np.pi)
    qlm = np.array([sph_harm(m, 6, azimuth, polar).mean() for m in range(-6, 7)])
    return math.sqrt(4 * math.pi / 13 * np.sum(np.abs(qlm) ** 2))


def test_q6_fcc():
    for density in (0.5, MAX_DENSITY):
        packing = fcc_packing(density, cells=3)
        assert steinhardt_q6(packing) == pytest.approx(FCC_Q6, abs=1e-5)
        assert local_q6_mean(packing) == pytest.approx(FCC_Q6, abs=1e-5)
    assert global_q6_by_hand(fcc_packing(0.5, cells=3)) == pytest.approx(FCC_Q6, abs=1e-9)


def test_q6_disordered_matches_definition_and_is_small():
    packing = random_sequential_addition(0.35, 1000, seed=3).packing
    q6 = steinhardt_q6(packing)
    assert q6 == pytest.approx(global_q6_by_hand(packing), abs=1e-5)  # freud float32
    assert q6 < 0.05
    assert 0.3 < local_q6_mean(packing) < 0.5  # local environments stay anisotropic
    # ideal-gas reference falls like N^(-1/2): mean over samples, loose bounds
    small, large = q6_random_reference(250, samples=6, seed=1), q6_random_reference(4000, samples=6, seed=1)
    assert 2.0 < small.mean() / large.mean() < 6.5


def test_q6_non_periodic_and_finney():
    crystal = fcc_packing(0.6, cells=5)
    closed = Packing(crystal.centres, crystal.radii, crystal.lo, crystal.hi, [False] * 3)
    assert 0.3 < steinhardt_q6(closed) < FCC_Q6  # surface spheres reach further neighbours
    box, points = freud_system(closed)
    assert not any(box.periodic) and np.all(np.abs(points) < box.L / 2)
    finney = read_packing(finney_packing())
    assert steinhardt_q6(finney) < 0.05  # data README: about 0.02
    with pytest.raises(InputError, match="neighbours"):
        steinhardt_q6(fcc_packing(0.5, cells=1), neighbours=12)


def test_coordination_number_fcc_and_tolerance():
    assert coordination_number(fcc_packing(MAX_DENSITY, cells=3)) == 12.0
    loose = fcc_packing(0.5, cells=3)
    assert coordination_number(loose) == 0.0
    gap = hard_core_radius(0.5) / 1.0 - 1.0  # neighbours at 2·R_c = 2R·(1 + gap)
    assert coordination_number(loose, tolerance=gap * 1.001) == 12.0
    assert coordination_number(loose, tolerance=gap * 0.999) == 0.0
    finney = read_packing(finney_packing())
    pairs = contact_pairs(finney, tolerance=0.0)
    assert len(pairs) > 0  # measurement overlaps count as contacts
    assert 5.0 < coordination_number(finney, tolerance=0.02) < 8.0
    with pytest.raises(InputError, match="tolerance"):
        coordination_number(loose, tolerance=-1)


def test_radial_distribution():
    packing = random_sequential_addition(0.3, 2000, seed=4).packing
    r, g = radial_distribution(packing, r_max=6.0, bins=120)
    assert np.all(g[r < 1.95] == 0)
    assert np.mean(g[(r > 4.5) & (r < 6)]) == pytest.approx(1.0, abs=0.03)
    # FCC: the first shell holds 12 neighbours at 2·R_c
    crystal = fcc_packing(0.5, cells=4)
    r, g = radial_distribution(crystal, r_max=2.6, bins=260)
    dr = r[1] - r[0]
    density = crystal.n / crystal.volume
    assert np.sum(density * 4 * np.pi * r**2 * g * dr) == pytest.approx(12, rel=0.01)
    # measured data, minus-sampling in the ball
    finney = read_packing(finney_packing())
    r, g = radial_distribution(finney, r_max=6.0, bins=60, region="ball")
    assert np.all(g[r < 1.9] == 0)
    assert np.mean(g[(r > 4) & (r < 6)]) == pytest.approx(1.0, abs=0.08)
    with pytest.raises(InputError, match="half"):
        radial_distribution(crystal, r_max=crystal.box_size[0])


def test_q6_and_rdf_same_bits_every_call():
    """freud's float32 sums over threads would change the last bits from call to call: one thread keeps them."""
    rng = np.random.default_rng(3)
    packing = Packing(rng.uniform(0.0, 30.0, (8000, 3)), np.full(8000, 0.3), np.zeros(3), np.full(3, 30.0),
                      np.ones(3, bool))
    assert len({steinhardt_q6(packing).hex() for _ in range(6)}) == 1
    assert len({radial_distribution(packing, 4.0)[1].tobytes() for _ in range(3)}) == 1
