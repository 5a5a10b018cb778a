"""The command line: outputs, determinism, one-line errors that write nothing."""

import json
import subprocess
import sys

import numpy as np
import pytest

from morphopack.analysis.formats import read_packing
from morphopack.analysis.overlap import check_overlaps
from morphopack.workflows.cli import main

RUN_JSON_KEYS = {
    "n", "density", "box_lo", "box_hi", "periodic", "method", "move", "sweeps", "seed", "engine", "acceptance",
    "trial_moves", "wall_time_s", "trial_moves_per_s", "overlap_check", "versions",
}


def generate(tmp_path, name, *extra):
    out = tmp_path / name
    code = main(["generate", "--density", "0.45", "--cells", "3", "--sweeps", "5", "--seed", "7",
                 "--no-progress", "-o", str(out), *extra])
    return code, out


def test_generate_writes_all_outputs(tmp_path):
    code, out = generate(tmp_path, "a")
    assert code == 0
    record = json.loads((out / "run.json").read_text())
    assert RUN_JSON_KEYS <= set(record)
    assert record["n"] == 108 and record["trial_moves"] == 5 * 108
    assert record["overlap_check"]["ok"] and record["overlap_check"]["pairs"] == 0
    packing = read_packing(out / "packing.txt")
    assert np.array_equal(packing.centres, read_packing(out / "packing.vtu").centres)
    assert check_overlaps(packing).ok
    assert packing.volume_fraction == pytest.approx(0.45, rel=1e-9)


def test_same_seed_same_result(tmp_path):
    a = read_packing(generate(tmp_path, "a")[1] / "packing.txt")
    b = read_packing(generate(tmp_path, "b")[1] / "packing.txt")
    c = read_packing(generate(tmp_path, "c", "--move", "paper")[1] / "packing.txt")
    assert np.array_equal(a.centres, b.centres)
    assert not np.array_equal(a.centres, c.centres)


@pytest.mark.parametrize(
    "args, words",
    [
        (["--density", "0.8", "--cells", "3"], "out of range"),
        (["--density", "0.5", "--cells", "3", "--method", "hexagonal"], "invalid choice"),
        (["--density", "0.5", "--n", "999"], "not possible"),
        (["--density", "0.5", "--cells", "3", "--method", "fcc-delete"], "--from-density"),
        (["--density", "0.38", "--n", "200", "--method", "rsa", "--rsa-attempts", "50"], "RSA jammed"),
        (["--density", "0.5", "--cells", "3", "--radius", "-1"], "radius"),
        (["--density", "abc", "--cells", "3"], "invalid float"),
    ],
)
def test_bad_arguments_one_line_exit_2_nothing_written(tmp_path, args, words):
    out = tmp_path / "never"
    proc = subprocess.run([sys.executable, "-m", "morphopack.workflows.cli", "generate", *args, "-o", str(out)],
                          capture_output=True, text=True)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and words in lines[0] and "Traceback" not in proc.stderr
    assert not out.exists()


def test_verify_exit_status(tmp_path):
    _, out = generate(tmp_path, "a")
    assert main(["verify", str(out / "packing.txt")]) == 0
    bad = tmp_path / "bad.txt"
    bad.write_text("# box_lo 0 0 0\n# box_hi 10 10 10\n# periodic 1 1 1\n1 1 1 1\n2.5 1 1 1\n")
    assert main(["verify", str(bad)]) == 1


def test_scene_runs_only_listed_steps(tmp_path):
    scene = tmp_path / "scene.toml"
    out = tmp_path / "scene-out"
    scene.write_text(f'[scene]\noutput = "{out}"\nsteps = ["generate", "verify"]\n'
                     '[generate]\ndensity = 0.4\ncells = 2\nsweeps = 3\n[slice]\naxis = "z"\n')
    assert main(["run", str(scene), "--no-progress"]) == 0
    assert (out / "packing.txt").exists() and not (out / "slice.png").exists()
    scene.write_text(f'[scene]\noutput = "{out}"\nsteps = ["generate", "dance"]\n')
    assert main(["run", str(scene)]) == 2


def test_help_explains_every_option():
    proc = subprocess.run([sys.executable, "-m", "morphopack.workflows.cli", "generate", "--help"], capture_output=True, text=True)
    assert proc.returncode == 0
    for option in ("--density", "--cells", "--n", "--method", "--from-density", "--sweeps", "--move", "--step",
                   "--radius", "--seed", "--engine", "--output"):
        assert option in proc.stdout
    assert "length units" in proc.stdout


def test_a_closed_pipe_ends_quietly():
    """``morphopack run --list | head -1``: the reader left before the listing; no traceback, status 128 + SIGPIPE."""
    proc = subprocess.Popen([sys.executable, "-m", "morphopack.workflows.cli", "run", "--list"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.close()  # before the interpreter has started: every write fails
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=120) == 141 and err == ""
