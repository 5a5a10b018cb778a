"""Goal figures of a reconstruction: g(r) RMS, noise floor, the reached flags and their report section."""

import numpy as np
import pytest

from morphopack.analysis.order import radial_distribution, steinhardt_q6
from morphopack.workflows.pipelines.reconstruct import ReconstructSettings
from morphopack.workflows.pipelines.reconstruction_goals import (DENSITY_GOAL, Q6_GOAL, g_rms, goals, markdown,
                                                                 noise_floor, report_settings, write_goals)
from morphopack.workflows.pipelines.reference import packing_reference


@pytest.fixture(scope="module")
def fluid(equilibrated):
    return equilibrated(0.45, 4)


def test_identical_structures_score_zero(fluid):
    assert g_rms(fluid, fluid, "box")["rms"] == 0.0
    reference = packing_reference(fluid, "4x4x8@2")
    assert noise_floor(reference, fluid, "emd") == 0.0


def test_g_rms_is_the_rms_of_the_difference(fluid, equilibrated):
    other = equilibrated(0.45, 4, seed=2)
    figures = g_rms(fluid, other, "box")
    _, a = radial_distribution(fluid, figures["r_max"], figures["bins"])
    _, b = radial_distribution(other, figures["r_max"], figures["bins"])
    assert figures["rms"] == pytest.approx(np.sqrt(np.mean((a - b) ** 2)))
    assert figures["r_max"] <= 0.45 * fluid.box_size.min()


def test_goals_flags_and_section(fluid, tmp_path):
    reference = packing_reference(fluid, "4x4x8@2")
    record = {"final": {"distance": 0.2, "density": reference.density + 0.5 * DENSITY_GOAL},
              "noise_floor": {"distance": 0.3}, "report": {"two_point_rms": {"simulation": {"mean": 0.01}}}}
    settings = ReconstructSettings(reference="x")
    (tmp_path / "report.md").write_text("# Reconstruction\n")
    figures = write_goals(tmp_path, reference, fluid, record, settings)
    assert figures["reached"] == {"distance_at_or_below_noise_floor": True, "density": True,
                                  "q6": steinhardt_q6(fluid) <= Q6_GOAL}
    assert figures["B_rms"] == 0.01 and figures["g"]["rms"] == 0.0
    text = (tmp_path / "report.md").read_text()
    assert text.startswith("# Reconstruction") and "## Goals" in text and "ratio 0.667" in text
    record["noise_floor"] = {"distance": 0.1}
    assert "not reached" in markdown(goals(reference, fluid, record, settings))


def test_ball_reference_measures_b_in_the_ball():
    assert report_settings(ReconstructSettings(reference="x", region="ball")).twopoint_region == "ball"
    assert report_settings(ReconstructSettings(reference="x")).twopoint_region == "box"
