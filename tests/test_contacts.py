"""Contact networks (packing.contacts): pairs and faces against brute force, iterative rattlers, counting."""

import itertools

import numpy as np
import pytest

from morphopack.packing.contacts import SCAN_TOLERANCES, contact_network, isostatic_tolerance
from morphopack.packing.errors import InputError
from morphopack.packing.lattice import fcc_packing
from morphopack.packing.model import Packing
from morphopack.packing.rsa import random_sequential_addition


def _brute_contacts(packing, tolerance):
    """Pairs within (r_i + r_j)(1 + tol), minimum image, by brute force."""
    found = []
    length = packing.box_size
    for i, j in itertools.combinations(range(packing.n), 2):
        d = packing.centres[j] - packing.centres[i]
        d = np.where(packing.periodic, d - length * np.rint(d / length), d)
        if np.linalg.norm(d) <= (packing.radii[i] + packing.radii[j]) * (1 + tolerance):
            found.append((i, j))
    return found


def test_contacts_match_brute_force_in_a_mixed_box():
    rng = np.random.default_rng(4)
    n = 60
    centres = rng.uniform([0, 0, 1], [6, 6, 5], (n, 3))
    packing = Packing(centres, np.full(n, 0.5), [0, 0, 0], [6, 6, 6], [True, True, False])
    for tolerance in (0.0, 0.05, 0.3):
        net = contact_network(packing, tolerance)
        assert sorted(map(tuple, net.pairs.tolist())) == _brute_contacts(packing, tolerance)


def test_rattlers_are_removed_iteratively():
    # sphere 0 has 4 contacts, but each of them only one (with 0): they go first, then 0
    centres = [[5, 5, 5], [7, 5, 5], [3, 5, 5], [5, 7, 5], [5, 3, 5]]
    packing = Packing(centres, np.ones(5), [0, 0, 0], [10, 10, 10], [True] * 3)
    net = contact_network(packing, 1e-9)
    assert net.contacts.tolist() == [4, 1, 1, 1, 1]
    assert net.rattler.all() and net.n_backbone == 0


def test_face_contacts_count_for_a_walled_sphere():
    # one sphere wedged between the six faces of its own box: 6 contacts, not a rattler
    packing = Packing([[1, 1, 1]], [1.0], [0, 0, 0], [2, 2, 2], [False] * 3)
    net = contact_network(packing, 1e-9)
    assert net.contacts.tolist() == [6] and not net.rattler[0]
    assert net.backbone_contact_count == 6 and net.required_contacts == 4 and net.isostatic


def test_counting_line_says_whether_the_bound_holds():
    packing = Packing([[1, 1, 1]], [1.0], [0, 0, 0], [2, 2, 2], [False] * 3)
    assert contact_network(packing, 1e-9).counting() == "6 backbone contacts >= 3*N_nr - t + 1 = 4"
    loose = contact_network(fcc_packing(0.5, 2), 1e-9)
    assert loose.counting() == "every sphere is a rattler (no backbone)" and not loose.isostatic


def test_bad_inputs():
    with pytest.raises(InputError):
        contact_network(fcc_packing(0.5, 2), tolerance=-1)
    with pytest.raises(InputError):
        contact_network("not a packing")


def _walled_jam():
    from morphopack.packing.jamming import jam

    return jam(np.ones(200), periodic=(False, True, False), seed=5)


def test_isostatic_scan_finds_the_smallest_isostatic_tolerance_of_a_jam_packing():
    result = _walled_jam()
    scan = isostatic_tolerance(result.packing)
    assert result.jammed and scan.tolerance is not None
    # the generator's own contact scale (1.5 x its largest overlap) is at or above the packing's,
    # to within one step of the scan (10 per decade)
    assert scan.tolerance <= result.contact_tolerance * 10**0.1
    k = int(np.flatnonzero(SCAN_TOLERANCES == scan.tolerance)[0])
    assert contact_network(result.packing, scan.tolerance).isostatic
    assert k == 0 or not contact_network(result.packing, SCAN_TOLERANCES[k - 1]).isostatic
    # the network it returns is the one a fresh search at that tolerance gives
    fresh = contact_network(result.packing, scan.tolerance)
    assert np.array_equal(scan.network.pairs, fresh.pairs) and np.array_equal(scan.network.walls, fresh.walls)
    assert np.array_equal(scan.network.rattler, fresh.rattler)


def test_the_contact_curve_counts_pairs_and_faces_as_brute_force_does():
    packing = _walled_jam().packing
    for tolerance, z in zip(SCAN_TOLERANCES[::7], isostatic_tolerance(packing).z[::7]):
        faces = sum(int(np.sum(gap <= tolerance * packing.radii)) for axis in (0, 2)
                    for gap in (packing.centres[:, axis] - packing.lo[axis] - packing.radii,
                                packing.hi[axis] - packing.centres[:, axis] - packing.radii))
        assert z == pytest.approx((2 * len(_brute_contacts(packing, tolerance)) + faces) / packing.n, abs=1e-12)


def test_isostatic_scan_of_a_crystal_and_of_a_loose_packing():
    assert isostatic_tolerance(fcc_packing(0.7404804896930609, 2)).tolerance == SCAN_TOLERANCES[0]
    loose = random_sequential_addition(0.30, 300, seed=2).packing
    scan = isostatic_tolerance(loose)
    assert scan.tolerance is None and scan.network.tolerance == SCAN_TOLERANCES[-1] and scan.z[-1] < 2
