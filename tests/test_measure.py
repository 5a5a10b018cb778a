"""``morphopack measure``: outputs, columns, metrics, the scene step and the plugin host."""

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from morphopack.analysis.formats import write_packing
from morphopack.analysis.twopoint import two_point_functions
from morphopack.packing.lattice import fcc_packing
from morphopack.packing.rsa import random_sequential_addition
from morphopack.workflows.pipelines import measure as measure_module
from morphopack.workflows.pipelines.options import StructureInput
from morphopack.workflows.cli import main
from morphopack.workflows.cli.scene import run_scene
from morphopack.workflows.runtime.datasets import finney_packing

DATA = Path(__file__).parent / "data"


@pytest.fixture(scope="module")
def packings(tmp_path_factory):
    folder = tmp_path_factory.mktemp("packings")
    write_packing(fcc_packing(0.3, cells=4), folder / "fcc.txt")
    write_packing(random_sequential_addition(0.3, 256, seed=5).packing, folder / "rsa.npz")
    return folder


def read_table(path):
    with open(path, newline="") as handle:
        rows = list(csv.reader(handle))
    return rows[0], np.array(rows[1:], dtype=float)


def test_two_point_and_order_outputs(packings, tmp_path, capsys):
    out = tmp_path / "m"
    code = main(["measure", str(packings / "rsa.npz"), "--two-point", "--order", "--compare",
                 str(packings / "fcc.txt"), "-o", str(out)])
    assert code == 0
    assert "Cc" in capsys.readouterr().out
    header, table = read_table(out / "twopoint.csv")
    assert header == ["h", "B_x", "B_y", "B_z", "B_iso", "C_x", "C_y", "C_z", "C_iso"]
    assert table.shape == (201, 9) and table[-1, 0] == pytest.approx(10.0)
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["n"] == 256 and metrics["density"] == pytest.approx(0.3)
    assert set(metrics["Cc"]) == {"x", "y", "z", "iso", "mean"}
    assert metrics["compare"]["Cc"]["mean"] > 10 * metrics["Cc"]["mean"]  # FCC start vs random
    assert metrics["Q6"] < 0.1 and metrics["coordination"] >= 0
    assert metrics["two_point"]["edge_correction"].startswith("none")
    assert (out / "twopoint_B.png").stat().st_size > 1000 and (out / "rdf.csv").exists()
    # the table is the library's result
    tp = two_point_functions(StructureInput().load(packings / "rsa.npz"))
    assert np.allclose(table[:, 4], tp.B["iso"], rtol=1e-10)


def test_directions_steps_and_non_periodic(tmp_path):
    out = tmp_path / "f"
    code = main(["measure", str(finney_packing()), "--two-point", "--directions", "z,1:1:0",
                 "--hmax", "5", "--dh", "0.5", "--region", "ball", "-o", str(out)])
    assert code == 0
    header, table = read_table(out / "twopoint.csv")
    assert header == ["h", "B_z", "B_1:1:0", "C_z", "C_1:1:0"] and table.shape == (11, 5)
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["Cc"] is None and "h_max < 10 R" in metrics["two_point"]["note"]
    assert "minus-sampling" in metrics["two_point"]["edge_correction"]
    assert 0.62 < metrics["density"] < 0.66  # inner-region density, not the bounding box's


def test_errors_are_one_line(packings, tmp_path, capsys):
    assert main(["measure", str(packings / "fcc.txt"), "-o", str(tmp_path / "e")]) == 2
    assert "nothing to measure" in capsys.readouterr().err
    assert main(["measure", str(packings / "fcc.txt"), "--two-point", "--directions", "q", "-o",
                 str(tmp_path / "e")]) == 2
    assert "unknown direction" in capsys.readouterr().err
    assert main(["measure", str(packings / "fcc.txt"), "--two-point", "--region", "ball:1,2", "-o",
                 str(tmp_path / "e")]) == 2
    assert "--region ball" in capsys.readouterr().err
    assert not (tmp_path / "e" / "metrics.json").exists()


def test_scene_step(packings, tmp_path):
    out = tmp_path / "scene"
    out.mkdir()
    (out / "packing.txt").write_bytes((packings / "fcc.txt").read_bytes())
    scene = tmp_path / "s.toml"
    scene.write_text(f'[scene]\nname = "t"\noutput = "{out}"\nsteps = ["measure"]\n\n'
                     '[measure]\ntwo_point = true\ndirections = ["x", "iso"]\norder = true\n')
    done = run_scene(scene, progress=False)
    assert done[0][0] == "measure" and "Q6" in done[0][1]
    metrics = json.loads((out / "measure" / "metrics.json").read_text())
    assert set(metrics["Cc"]) == {"x", "iso", "mean"} and metrics["Q6"] > 0.5


def test_plugin_host(packings, tmp_path, monkeypatch):
    """A measurement added to MEASUREMENTS gets the settings, the structure and the folder."""

    class Count:
        name = "count"

        def requested(self, settings):
            return settings.order

        def measure(self, structure, settings, out_dir):
            (out_dir / "count.txt").write_text(str(structure.n))
            return {"count": structure.n}

    monkeypatch.setattr(measure_module, "MEASUREMENTS", measure_module.MEASUREMENTS + [Count()])
    out = tmp_path / "p"
    assert main(["measure", str(packings / "fcc.txt"), "--order", "-o", str(out)]) == 0
    assert json.loads((out / "metrics.json").read_text())["count"] == 256
    assert (out / "count.txt").read_text() == "256"


def test_region_values_beginning_with_a_minus_sign_need_no_equals_sign(tmp_path):
    finney = finney_packing()
    plain, joined = tmp_path / "plain", tmp_path / "joined"
    assert main(["measure", str(finney), "--two-point", "--directions", "x", "--hmax", "4", "--region", "-10,-10,-10,10,10,10",
                 "-o", str(plain)]) == 0
    assert main(["measure", str(finney), "--two-point", "--directions", "x", "--hmax", "4", "--region=box:-10,-10,-10,10,10,10",
                 "-o", str(joined)]) == 0
    assert (plain / "twopoint.csv").read_text() == (joined / "twopoint.csv").read_text()


def test_order_certifies_jamming(tmp_path):
    """measure --order: FCC at pi/sqrt(18) is jammed (isostatic, no rattler), a loose RSA packing is not."""
    from morphopack.packing.lattice import MAX_DENSITY

    dense, loose = tmp_path / "fcc.txt", tmp_path / "rsa.txt"
    write_packing(fcc_packing(MAX_DENSITY, 3), dense)
    write_packing(random_sequential_addition(0.3, 108, seed=2).packing, loose)
    certificates = {}
    for path in (dense, loose):
        assert main(["measure", str(path), "--order", "-o", str(tmp_path / path.stem)]) == 0
        certificates[path.stem] = json.loads((tmp_path / path.stem / "metrics.json").read_text())["certificate"]
    assert certificates["fcc"]["jammed"] and certificates["fcc"]["rattler_fraction"] == 0
    assert certificates["fcc"]["z_backbone"] == pytest.approx(12.0) and certificates["fcc"]["crystalline_fraction"] == 1
    assert not certificates["rsa"]["jammed"]


def test_order_certifies_a_jam_packing_at_its_own_contact_scale(tmp_path):
    """The default tolerance scan certifies a jam packing as its run did; a plot of Z(tol) comes with it."""
    assert main(["generate", "--method", "jam", "--n", "300", "--seed", "4", "--no-progress",
                 "-o", str(tmp_path / "jam")]) == 0
    run = json.loads((tmp_path / "jam" / "run.json").read_text())
    assert main(["measure", str(tmp_path / "jam" / "packing.txt"), "--order", "-o", str(tmp_path / "m")]) == 0
    certificate = json.loads((tmp_path / "m" / "metrics.json").read_text())["certificate"]
    assert run["certificate"]["jammed"] and certificate["jammed"]
    assert certificate["tolerance"] < run["jamming"]["contact_tolerance"] * 10**0.1
    assert (tmp_path / "m" / "contacts.png").stat().st_size > 10_000
