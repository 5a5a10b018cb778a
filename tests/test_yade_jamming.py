"""The jamming generator as a YADE engine (yade_scripts/jamming.py): the embedded engine's bits, and the rate sweep table."""

import json
import shutil
import subprocess
import sys

import numpy as np
import pytest

from morphopack.analysis.formats import read_packing
from morphopack.analysis.jamming_certificate import certify
from morphopack.analysis.overlap import check_overlaps
from morphopack.packing.jamming import jam
from morphopack.workflows.cli import main
from morphopack.workflows.runtime.package_data import YADE_SCRIPTS
from morphopack.workflows.studies import batch

needs_yade = pytest.mark.skipif(shutil.which("yade") is None or shutil.which("yade-batch") is None,
                                reason="no yade / yade-batch on PATH")
TABLE = YADE_SCRIPTS / "jamming_sweep.table"
SCRIPT = YADE_SCRIPTS / "jamming.py"


@needs_yade
@pytest.mark.yade
@pytest.mark.parametrize("extra", [[], ["--walls", "--radii", "lognormal:0.1", "--compression-rate", "0"]],
                         ids=["periodic", "walls-polydisperse-quench"])
def test_generate_jam_in_yade_equals_embedded(tmp_path, extra):
    records, packings = {}, {}
    for engine in ("embedded", "yade"):
        out = tmp_path / engine
        assert main(["generate", "--method", "jam", "--n", "64", "--seed", "2", *extra, "--engine", engine,
                     "--no-progress", "-o", str(out)]) == 0
        records[engine] = json.loads((out / "run.json").read_text())
        packings[engine] = (out / "packing.txt").read_bytes()
    assert packings["yade"] == packings["embedded"]
    yade, embedded = records["yade"], records["embedded"]
    # the same certificate to the last bit: contact network and freud's order metrics (run on one thread)
    assert yade["certificate"] == embedded["certificate"]
    assert yade["certificate"]["jammed"]
    drop = {"wall_time"}
    assert {k: v for k, v in yade["jamming"].items() if k not in drop} == \
        {k: v for k, v in embedded["jamming"].items() if k not in drop}
    stats = json.loads((tmp_path / "yade" / "yade" / "jam" / "jam.stats.json").read_text())
    assert stats["yade"]["bodies_equal_packing"] and stats["yade"]["body_copies"] == 1
    assert stats["yade"]["walls"] == (6 if extra else 0)
    assert not (tmp_path / "yade" / "yade" / "mc.table").exists()  # no Monte Carlo run after the jam


def test_rate_table_lines_are_jamming_parameters():
    rows = batch.read_table(TABLE)
    assert [row["compression_rate"] for row in rows] == sorted((row["compression_rate"] for row in rows),
                                                               key=lambda rate: -rate if rate else np.inf)
    text = SCRIPT.read_text()
    for name in rows[0]:
        assert name == "description" or f"    {name}=" in text  # a parameter of the script's table block


def test_collect_reads_jamming_stats_into_one_table(tmp_path, capsys):
    for name, rate, density in (("b", 0.01, 0.65), ("a", 0.1, 0.64)):
        (tmp_path / f"{name}.stats.json").write_text(json.dumps(dict(
            script="jamming", packing=f"{name}.txt", parameters=dict(compression_rate=rate, density=None),
            jamming=dict(n=200, density=density, jammed=True, wall_time=1.5),
            certificate=dict(jammed=True, q6=0.1, z_backbone=6.01, rattler_fraction=0.03, crystalline_fraction=0.0))))
    (tmp_path / "other.stats.json").write_text(json.dumps(dict(script="mc_translations")))
    assert batch.main(["collect", str(tmp_path), "-o", str(tmp_path / "sweep")]) == 0
    lines = (tmp_path / "sweep.csv").read_text().splitlines()
    assert lines[0] == ",".join(batch.JAM_COLUMNS)
    assert [line.split(",")[2] for line in lines[1:]] == ["0.1", "0.01"]  # sorted by job: a, b
    assert lines[1].split(",")[4:8] == ["0.64", "True", "True", "0.1"]


@needs_yade
@pytest.mark.yade
@pytest.mark.slow
def test_yade_batch_runs_two_rates_and_collects_one_table(tmp_path):
    usable = [i for i, line in enumerate(TABLE.read_text().splitlines(), start=1)
              if line.split("#", 1)[0].strip()]
    lines = f"{usable[1]}-{usable[2]}"  # the first two jobs (the fastest rates)
    (tmp_path / "logs").mkdir()
    result = subprocess.run(
        [shutil.which("yade-batch"), "--executable", f"{sys.executable} {shutil.which('yade')}", "--disable-pynotify",
         "-j", "2", "--job-threads", "1", "--lines", lines, "--log", str(tmp_path / "logs" / "@.log"), str(TABLE),
         str(SCRIPT)],
        cwd=tmp_path, capture_output=True, text=True, timeout=300, stdin=subprocess.DEVNULL)
    assert result.returncode == 0, result.stdout + result.stderr
    jobs = tmp_path / "out" / "jamming_sweep"
    assert batch.main(["collect", str(jobs), "-o", str(tmp_path / "sweep")]) == 0
    table = (tmp_path / "sweep.csv").read_text().splitlines()
    assert table[0] == ",".join(batch.JAM_COLUMNS) and len(table) == 3
    rows = {row["job"].rsplit("/", 1)[-1]: row for row in batch.collect_jamming([jobs])}
    first = batch.read_table(TABLE)[0]
    reference = jam(np.ones(first["n"]), rate=first["compression_rate"], seed=first["seed"])
    packing = read_packing(jobs / f"{first['description']}.txt")
    assert np.array_equal(packing.centres, reference.packing.centres) and np.array_equal(packing.hi, reference.packing.hi)
    assert check_overlaps(packing).ok
    certificate = certify(reference.packing, tolerance=reference.contact_tolerance, pressure=reference.pressure)
    row = rows[first["description"]]
    assert (row["density"], row["generator_jammed"], row["jammed"], row["z_backbone"]) == \
        (reference.density, reference.jammed, certificate.jammed, certificate.network.z_backbone)
    for row in rows.values():
        assert row["n"] == 200 and 0.6 < row["density"] < 0.7 and row["generator_jammed"]
        assert row["z_backbone"] == pytest.approx(6.0, abs=0.3) and 0.0 <= row["q6"] < 0.3
