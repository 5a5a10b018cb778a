"""``morphopack generate --method jam``: dense random packings through the command line, certified in run.json."""

import json

import numpy as np
import pytest

from morphopack.analysis.formats import read_packing
from morphopack.analysis.overlap import check_overlaps
from morphopack.workflows.cli import main


@pytest.fixture(scope="module")
def jammed(tmp_path_factory):
    out = tmp_path_factory.mktemp("jam") / "a"
    assert main(["generate", "--method", "jam", "--n", "200", "--seed", "3", "--no-progress", "-o", str(out)]) == 0
    return out


def test_jammed_packing_is_hard_random_and_certified(jammed):
    record = json.loads((jammed / "run.json").read_text())
    packing = read_packing(jammed / "packing.txt")
    assert check_overlaps(packing).ok and packing.n == 200 and packing.periodic.all()
    assert record["density"] == pytest.approx(packing.volume_fraction) and record["density"] > 0.62
    assert record["trial_moves"] == 0  # no Monte Carlo after a jammed start unless --sweeps is given
    certificate = record["certificate"]
    assert certificate["jammed"] and certificate["isostatic"] and record["jamming"]["jammed"]
    assert certificate["z_backbone"] == pytest.approx(6.0, abs=0.3) and certificate["rattler_fraction"] < 0.1
    # the global Q6 of 200 random spheres scatters about 0.1 from seed to seed (FCC: 0.57)
    assert certificate["q6"] < 0.2 and "decided_by" in certificate


def test_same_seed_same_bits(jammed, tmp_path):
    again = tmp_path / "b"
    assert main(["generate", "--method", "jam", "--n", "200", "--seed", "3", "--no-progress", "-o", str(again)]) == 0
    a, b = read_packing(jammed / "packing.txt"), read_packing(again / "packing.txt")
    assert np.array_equal(a.centres, b.centres) and np.array_equal(a.hi, b.hi)


def test_unreachable_density_warns_or_fails_with_strict(tmp_path, capsys):
    args = ["generate", "--method", "jam", "--n", "100", "--density", "0.9", "--seed", "1", "--no-progress"]
    assert main([*args, "-o", str(tmp_path / "warned")]) == 0
    err = capsys.readouterr().err
    assert "jammed at p = 0.6" in err and len(err.strip().splitlines()) == 1
    assert main([*args, "--strict", "-o", str(tmp_path / "strict")]) == 2
    assert "--strict" in capsys.readouterr().err and not (tmp_path / "strict").exists()


@pytest.mark.parametrize("extra", [["--radii", "lognormal:-1"], ["--radii", "discrete:1:0"], ["--radii", "0"],
                                   ["--radii", ""], ["--compression-rate", "nan"]])
def test_bad_radii_or_rate_is_one_line_error(tmp_path, capsys, extra):
    out = tmp_path / "bad"
    assert main(["generate", "--method", "jam", "--n", "50", *extra, "-o", str(out)]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1 and not out.exists()


def test_jam_options_belong_to_the_jam_method(tmp_path, capsys):
    assert main(["generate", "--density", "0.3", "--cells", "2", "--walls", "-o", str(tmp_path / "x")]) == 2
    assert "--method jam" in capsys.readouterr().err


def test_monte_carlo_after_the_jam_is_certified_at_its_own_contact_scale(tmp_path):
    """Sweeps after the jam (at a density below it) move spheres off their contacts: not jammed any more."""
    out = tmp_path / "melted"
    assert main(["generate", "--method", "jam", "--n", "200", "--density", "0.55", "--sweeps", "20", "--seed", "3",
                 "--no-progress", "-o", str(out)]) == 0
    certificate = json.loads((out / "run.json").read_text())["certificate"]
    assert certificate["tolerance_rule"].startswith("auto") and not certificate["jammed"]
