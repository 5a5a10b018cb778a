"""Soft-sphere compression to jamming (packing.jamming), checked independently.

Non-overlap by analysis.overlap.check_overlaps (k-d tree), jamming by the
contact counting of analysis.jamming_certificate; small N only.
"""

import numpy as np
import pytest

from morphopack.analysis.jamming_certificate import certify
from morphopack.analysis.overlap import check_overlaps
from morphopack.packing.errors import InputError
from morphopack.packing.jamming import jam
from morphopack.packing.radii import parse_distribution


pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def mono():
    return jam(np.ones(500), seed=1)


def test_monodisperse_periodic_is_dense_exact_and_jammed(mono):
    report = check_overlaps(mono.packing)
    assert report.ok and report.min_gap >= 0.0
    assert mono.min_gap_ratio >= 1.0
    assert mono.density == pytest.approx(mono.packing.volume_fraction)
    assert mono.density >= 0.62
    assert mono.jammed and mono.decided_by.startswith("jammed")
    assert mono.pressure > 0
    cert = certify(mono.packing, tolerance=mono.contact_tolerance, pressure=mono.pressure, order=False)
    assert cert.jammed
    assert 5.5 < cert.network.z_backbone < 6.5


def test_radii_are_returned_as_given_in_order():
    radii = parse_distribution("uniform:0.8:1.2").sample(300, seed=4)
    result = jam(radii, rate=None, seed=2)
    assert np.array_equal(result.packing.radii, radii)
    assert check_overlaps(result.packing).ok


def test_history_records_the_search(mono):
    runs = mono.history["minimisations"]
    assert runs.shape[1] == 6 and len(runs) >= 2
    assert runs[-1, 1] == 1.0 or runs[:, 1].any()  # a jammed minimisation was found
    thermal = mono.history["thermal"]
    assert thermal.shape[1] == 3 and np.all(np.diff(thermal[:, 1]) > 0)  # φ rises during the compression
    assert mono.steps["md"] > 0 and mono.steps["fire"] > 0 and mono.wall_time > 0


def test_same_seed_same_bits_other_seed_other_packing():
    a = jam(np.ones(150), rate=0.1, seed=7)
    b = jam(np.ones(150), rate=0.1, seed=7)
    c = jam(np.ones(150), rate=0.1, seed=8)
    assert np.array_equal(a.packing.centres, b.packing.centres)
    assert np.array_equal(a.packing.box_size, b.packing.box_size)
    assert a.density == b.density
    assert not np.array_equal(a.packing.centres, c.packing.centres)


@pytest.mark.parametrize("periodic", [(False, False, False), (True, True, False)])
def test_walled_boxes(periodic):
    result = jam(np.ones(300), periodic=periodic, rate=0.1, seed=3)
    report = check_overlaps(result.packing, walls=True)
    assert report.ok and not report.wall_violations
    assert result.jammed
    assert result.density > 0.55  # faces loosen the packing near them
    cert = certify(result.packing, tolerance=result.contact_tolerance, pressure=result.pressure, order=False)
    assert cert.jammed and len(cert.network.walls) > 0


def test_polydisperse_lognormal_is_denser_than_monodisperse():
    radii = parse_distribution("lognormal:0.2").sample(300, seed=1)
    poly = jam(radii, rate=0.1, seed=1)
    mono = jam(np.ones(300), rate=0.1, seed=1)
    assert check_overlaps(poly.packing).ok
    assert poly.density > mono.density + 0.005


def test_target_density_below_jamming_is_reached_exactly():
    result = jam(np.ones(300), target_density=0.55, seed=5)
    assert result.target_reached and not result.jammed
    assert result.density == pytest.approx(0.55, rel=1e-12)
    assert check_overlaps(result.packing).ok


def test_target_density_above_jamming_stops_at_the_jammed_packing():
    result = jam(np.ones(300), target_density=0.72, rate=0.1, seed=5)
    assert result.target_reached is False and result.jammed
    assert result.density < 0.70
    assert check_overlaps(result.packing).ok


@pytest.mark.parametrize("kwargs", [
    {"radii": [1.0]}, {"radii": [1.0, -1.0]}, {"radii": [1.0, np.nan]}, {"radii": [1.0, np.inf]},
    {"radii": np.r_[np.ones(50), 100.0]}, {"periodic": (True, True)}, {"rate": 0}, {"rate": -1e-2},
    {"rate": np.nan}, {"rate": 2.0}, {"rate": "fast"}, {"target_density": 0}, {"target_density": 0.95},
    {"target_density": np.nan}, {"target_density": "x"}, {"seed": -1}, {"seed": 1.5},
])
def test_bad_inputs_are_one_line_input_errors(kwargs):
    args = {"radii": np.ones(50)}
    args.update(kwargs)
    radii = args.pop("radii")
    with pytest.raises(InputError) as error:
        jam(radii, **args)
    assert "\n" not in str(error.value)


def test_too_few_spheres_for_the_periodic_box():
    with pytest.raises(InputError):
        jam(np.ones(5))


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_touching_pairs_pass_the_independent_check(seed):
    # the exact shrink leaves touching pairs; the k-d tree check sums d² in another order and must agree
    result = jam(np.ones(300), rate=None, seed=seed)
    report = check_overlaps(result.packing)
    assert report.ok and report.min_gap >= 0.0
    assert result.min_gap_ratio >= 1.0


def _counting_holds(packing, tolerance):
    """Isostatic counting by brute force: all pairs within (r_i + r_j)(1 + tol) and faces within tol·r_i,
    spheres with < 4 contacts removed until none is left, then N_c ≥ 3·N_nr − t + 1."""
    d = packing.centres[:, None, :] - packing.centres[None, :, :]
    d = np.where(packing.periodic, d - packing.box_size * np.rint(d / packing.box_size), d)
    touch = np.linalg.norm(d, axis=2) <= (packing.radii[:, None] + packing.radii[None, :]) * (1 + tolerance)
    np.fill_diagonal(touch, False)
    low = packing.centres - packing.lo - packing.radii[:, None]
    high = packing.hi - packing.centres - packing.radii[:, None]
    faces = (((low <= tolerance * packing.radii[:, None]).astype(int)
              + (high <= tolerance * packing.radii[:, None])) * ~packing.periodic).sum(axis=1)
    alive = np.ones(packing.n, bool)
    while True:
        degree = (touch & alive[None, :]).sum(axis=1) + faces
        weak = alive & (degree < 4)
        if not weak.any():
            break
        alive &= ~weak
    contacts = touch[np.ix_(alive, alive)].sum() // 2 + faces[alive].sum()
    return alive.any() and contacts >= 3 * alive.sum() - packing.periodic.sum() + 1


@pytest.mark.parametrize("radii, periodic, rate, seed", [
    ("1", True, 0.03, 25),  # its first search ended with 570 backbone contacts < 571
    ("1", False, 0.3, 1), ("1", False, 0.1, 1),
    ("lognormal:0.2", True, None, 5), ("lognormal:0.2", True, None, 18),
])
def test_jammed_is_the_certificate_where_force_balance_was_not_rigid(radii, periodic, rate, seed):
    # force balance ended these searches on hypostatic networks: jam searches again until the counting holds
    values = parse_distribution(radii).sample(200, seed=seed)
    result = jam(values, periodic=(periodic,) * 3, rate=rate, seed=seed)
    cert = certify(result.packing, tolerance=result.contact_tolerance, pressure=result.pressure, order=False)
    assert result.jammed == cert.jammed == _counting_holds(result.packing, result.contact_tolerance)
    assert result.jammed and result.pressure > 0 and "second search" in result.decided_by
    assert check_overlaps(result.packing, walls=not periodic).ok


@pytest.mark.parametrize("radii, target", [("1", 0.6386), ("lognormal:0.2", 0.645)])
def test_target_density_is_met_or_never_exceeded(radii, target):
    reached = []
    for seed in range(4):
        result = jam(parse_distribution(radii).sample(200, seed=seed), target_density=target, seed=seed)
        packing = result.packing
        density = 4.0 / 3.0 * np.pi * np.sum(packing.radii**3) / np.prod(packing.hi - packing.lo)
        assert check_overlaps(packing).ok
        assert result.history["thermal"][-1, 1] <= target  # the compression stops at the target, not past it
        if result.target_reached:
            assert abs(density - target) <= 1e-6 and not result.jammed
            reached.append(seed)
        else:  # jammed below the target in this run's basin
            assert result.jammed and density < target
    assert reached == ([1] if radii == "1" else [0, 2, 3])  # seed 1 of "1" stopped at 0.63896 (10 steps past)
