"""Contact networks (packing.contacts): pairs and faces against brute force, iterative rattlers, counting."""

import itertools

import numpy as np
import pytest

from morphopack.packing.contacts import contact_network
from morphopack.packing.errors import InputError
from morphopack.packing.lattice import fcc_packing
from morphopack.packing.model import Packing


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
