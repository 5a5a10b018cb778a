"""``reconstruct --control histograms,two-point``: run record, report, refusals, resume bit for bit."""

import json
import shutil

import pytest

import morphopack.packing.annealing as annealing_module
import morphopack.packing.montecarlo as mc_module
from morphopack.packing import InputError
from morphopack.workflows.cli import main
from morphopack.workflows.pipelines.reconstruct import ReconstructSettings, reconstruct
from morphopack.workflows.runtime import checkpoint as ck
from test_checkpoint import _interrupt_after, _Killed
from test_checkpoint_reconstruct import RESULTS, reference  # noqa: F401 -- the 108-sphere reference fixture


def _settings(reference, report=False, **options):
    options = {"hmax": 4.0, "two_point_weight": 2.0, **options}
    return ReconstructSettings(reference=reference, mc_sweeps=30, steps=3000, seed=1, report=report,
                               control="histograms,two-point", **options)


def test_run_records_the_two_point_distance_and_the_report_the_excess_integrals(tmp_path, reference):
    record = reconstruct(_settings(reference, report=True), tmp_path, progress=False, checkpoint_every=None)
    a, final = record["annealing"], record["final"]
    assert a["control"] == "histograms,two-point" and a["two_point_weight"] == 2.0 and a["two_point_lags"] == 41
    history = a["history"]
    assert len(history["two_point_distance"]) == len(history["step"])
    assert history["two_point_distance"][-1] < history["two_point_distance"][0]
    assert final["two_point_distance"] == pytest.approx(final["two_point_distance_incremental"], abs=1e-8)
    excess = json.loads((tmp_path / "metrics.json").read_text())["two_point"]["excess_integral"]
    assert excess["range_R"] == [3.0, 4.0]
    assert set(excess["integral"]) == {"reference", "start", "simulation"} and set(excess["recovered"]) == {
        "start", "simulation"}
    assert "Excess integral" in (tmp_path / "report.md").read_text()


def test_refusals(tmp_path, reference):
    with pytest.raises(InputError, match="two-point-weight"):
        _settings(reference, two_point_weight=-1.0).validate()
    with pytest.raises(InputError, match="unknown control"):
        ReconstructSettings(reference=reference, control="two-point").validate()
    with pytest.raises(InputError, match="periodic side"):  # default h_max = 10 R in a side of 11.5
        reconstruct(_settings(reference, hmax=None), tmp_path / "long", progress=False, checkpoint_every=None)


@pytest.mark.yade
@pytest.mark.skipif(shutil.which("yade") is None, reason="no yade on PATH")
def test_yade_engine_gives_the_embedded_result_under_two_point_control(tmp_path, reference):
    records = {engine: reconstruct(_settings(reference, engine=engine, steps_per_call=700), tmp_path / engine,
                                   progress=False, checkpoint_every=None) for engine in ("embedded", "yade")}
    assert (tmp_path / "embedded" / "packing.txt").read_bytes() == (tmp_path / "yade" / "packing.txt").read_bytes()
    a, b = records["embedded"], records["yade"]
    assert a["annealing"]["two_point_distance"] == b["annealing"]["two_point_distance"]
    assert a["annealing"]["history"] == b["annealing"]["history"]
    assert b["final"]["two_point_distance"] == pytest.approx(b["final"]["two_point_distance_incremental"], abs=1e-8)


def test_interrupted_two_point_annealing_resumes_bit_identical(tmp_path, monkeypatch, reference):
    full = reconstruct(_settings(reference), tmp_path / "ref", progress=False, checkpoint_every=None)
    with monkeypatch.context() as patch:
        patch.setattr(mc_module, "_CHUNK", 500)
        patch.setattr(annealing_module, "_CHUNK", 500)
        _interrupt_after(patch, 3, when=lambda state: state["phase"] == "anneal")
        with pytest.raises(_Killed):
            reconstruct(_settings(reference), tmp_path / "cut", progress=False, checkpoint_every=1.0)
    state = ck.load_checkpoint(tmp_path / "cut", "reconstruct")
    assert state["annealing"]["_counters"][0] == 1500 and state["annealing"]["_tp"] is None  # sums recounted
    assert main(["reconstruct", "--resume", str(tmp_path / "cut"), "--no-progress"]) == 0
    for name in RESULTS:
        assert (tmp_path / "cut" / name).read_bytes() == (tmp_path / "ref" / name).read_bytes(), name
    resumed = json.loads((tmp_path / "cut" / "run.json").read_text())
    assert resumed["annealing"]["history"] == json.loads(json.dumps(full["annealing"]["history"]))
    assert resumed["final"]["two_point_distance_incremental"] == full["final"]["two_point_distance_incremental"]
