"""Certification of jammed packings (analysis.jamming_certificate): contacts, rattlers, counting, order."""

import numpy as np
import pytest

from morphopack.analysis.jamming_certificate import certify, order_metrics, second_peak
from morphopack.analysis.order import FCC_Q6
from morphopack.packing.errors import InputError
from morphopack.packing.lattice import MAX_DENSITY, fcc_packing
from morphopack.packing.model import Packing
from morphopack.packing.rsa import random_sequential_addition


def test_fcc_at_close_packing_is_jammed_and_crystalline():
    packing = fcc_packing(MAX_DENSITY, 4)
    cert = certify(packing)
    record = cert.as_dict()
    assert cert.jammed and record["isostatic"]
    assert record["z_backbone"] == 12.0 and record["rattler_fraction"] == 0.0
    assert record["backbone_contacts"] == 6 * packing.n
    assert record["q6"] == pytest.approx(FCC_Q6, abs=1e-5)
    assert record["crystalline_fraction"] == 1.0


def test_fcc_below_close_packing_is_not_jammed():
    cert = certify(fcc_packing(0.7, 3), order=False)
    assert not cert.jammed and cert.network.rattler.all()


def test_loose_rsa_is_not_jammed():
    packing = random_sequential_addition(0.3, 800, seed=2).packing
    cert = certify(packing)
    assert not cert.jammed
    assert cert.as_dict()["rattler_fraction"] == 1.0
    assert cert.as_dict()["crystalline_fraction"] < 0.01


def test_pressure_must_be_positive():
    packing = fcc_packing(MAX_DENSITY, 3)
    assert certify(packing, pressure=1e-6, order=False).jammed
    assert not certify(packing, pressure=0.0, order=False).jammed


def test_split_second_peak_of_fcc_and_its_absence_in_a_fluid():
    fcc = second_peak(fcc_packing(MAX_DENSITY, 5))
    assert fcc["split"] and fcc["g_dip"] == 0.0
    fluid = second_peak(random_sequential_addition(0.1, 1000, seed=1).packing)
    assert fluid["g_sqrt3"] == pytest.approx(1.0, abs=0.25) and fluid["g_2"] == pytest.approx(1.0, abs=0.25)


def test_order_metrics_of_a_random_packing():
    record = order_metrics(random_sequential_addition(0.35, 800, seed=3).packing)
    assert record["q6"] < 0.08
    assert sum(record["local_q6_histogram"]["counts"]) == 800


def test_bad_inputs():
    with pytest.raises(InputError):
        order_metrics(Packing(np.zeros((1, 3)), [1.0], [-5] * 3, [5] * 3, [True] * 3))
