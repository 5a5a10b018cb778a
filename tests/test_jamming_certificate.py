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


@pytest.mark.parametrize("radii, periodic", [(np.ones(300), (True, True, True)),
                                             (np.linspace(0.8, 1.2, 300), (False, False, False))])
def test_the_automatic_tolerance_certifies_what_the_generator_jammed(radii, periodic):
    """A jam packing's contacts lie up to ~1e-3 apart: the scan finds them, a fixed 1e-4 does not."""
    from morphopack.packing.jamming import jam

    result = jam(radii, periodic=periodic, seed=3)
    cert = certify(result.packing, order=False)
    record = cert.as_dict()
    assert result.jammed and cert.jammed and record["tolerance_rule"].startswith("auto")
    assert record["tolerance"] == cert.scan.tolerance and 1e-5 < record["tolerance"] < 1e-2
    # isostatic: Z_nr about 2d = 6 in a periodic box, less with faces (a face contact holds one sphere)
    assert 4.5 < record["z_backbone"] < 6.25 and record["rattler_fraction"] < 0.15
    assert len(record["contact_curve"]["z_all"]) == len(record["contact_curve"]["tolerance"])
    assert not certify(result.packing, tolerance=1e-4, order=False).jammed


def test_a_compression_stopped_short_of_jamming_is_not_jammed():
    from morphopack.packing.jamming import jam

    result = jam(np.ones(300), seed=3, target_density=0.60)
    cert = certify(result.packing, order=False)
    assert not result.jammed and not cert.jammed
    assert "not isostatic at any relative gap tolerance up to 1e-02" in cert.decided_by


def test_a_tolerance_word_other_than_auto_is_refused():
    with pytest.raises(InputError, match="number or 'auto'"):
        certify(fcc_packing(MAX_DENSITY, 2), tolerance="loose", order=False)
