"""The MC translations as a YADE engine: same result as the embedded run, no overlap, clear errors."""

import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import cKDTree

from morphopack.analysis.formats import read_packing
from morphopack.packing import InputError, Packing
from morphopack.packing.lattice import fcc_packing
from morphopack.packing.montecarlo import MonteCarlo
from morphopack.workflows.cli import main
from morphopack.workflows.engines.yade import last_error_line, yade_version
from morphopack.workflows.engines.yade_mc import SCRIPT, run_mc_in_yade

needs_yade = pytest.mark.skipif(shutil.which("yade") is None, reason="no yade on PATH")
TABLE = SCRIPT.parent / "density_sweep.table"


def overlapping_pairs(packing: Packing):
    """Pairs with |c_i − c_j| < R_i + R_j, minimum image on periodic axes (k-d tree, not the MC's cell lists)."""
    lengths = packing.box_size
    local = packing.centres - packing.lo
    if packing.periodic.all():
        local = np.mod(local, lengths)
        local[local >= lengths] = 0.0
        tree = cKDTree(local, boxsize=lengths)
    else:
        tree = cKDTree(local)
    pairs = tree.query_pairs(2.0 * packing.radii.max(), output_type="ndarray")
    delta = local[pairs[:, 0]] - local[pairs[:, 1]]
    delta = np.where(packing.periodic, delta - lengths * np.rint(delta / lengths), delta)
    contact = packing.radii[pairs[:, 0]] + packing.radii[pairs[:, 1]]
    return pairs[np.einsum("ij,ij->i", delta, delta) < contact**2]


# Every MC option of run_mc_in_yade, as the tests pass them (also to MonteCarlo).
OPTIONS = dict(move="paper", step=None, repeats=10, seed=0, tune_sweeps=0)


def in_yade(packing, sweeps, per_call, workdir, **options):
    return run_mc_in_yade(packing, sweeps=sweeps, sweeps_per_call=per_call, workdir=workdir, **{**OPTIONS, **options})


def embedded(packing, sweeps, **options):
    mc = MonteCarlo(packing, **{**OPTIONS, **options})
    mc.run(sweeps)
    return mc


@needs_yade
@pytest.mark.yade
@pytest.mark.parametrize(
    "options, sweeps, per_call, calls",
    [
        (dict(move="paper", seed=3), 2.0, 0.5, 4),
        # 64 moves in calls of round(0.7·32) = 22: 22 + 22 + 20.
        (dict(move="metropolis", seed=5, tune_sweeps=1), 2.0, 0.7, 3),
    ],
    ids=["paper", "metropolis"],
)
def test_yade_run_equals_embedded_run(tmp_path, options, sweeps, per_call, calls):
    start = fcc_packing(0.45, 2)
    final, stats = in_yade(start, sweeps, per_call, tmp_path, **options)
    reference = embedded(start, sweeps, **options)
    assert final.n == start.n == 32
    assert np.max(np.abs(final.centres - reference.centres)) <= 1e-12
    assert np.array_equal(final.radii, start.radii)
    assert np.array_equal(final.lo, start.lo) and np.array_equal(final.hi, start.hi)
    assert final.periodic.all()
    assert not np.array_equal(final.centres, start.centres)  # the spheres did move
    assert len(overlapping_pairs(final)) == 0
    assert stats["trial_moves"] == reference.trial_moves
    assert stats["accepted"] == reference.accepted
    assert stats["yade"]["trial_moves"] == round(sweeps * start.n)
    assert stats["yade"]["pyrunner_calls"] == calls == stats["yade"]["iterations"]
    assert stats["yade"]["bodies_equal_mirror"] and stats["yade"]["max_abs_difference"] == 0.0
    assert stats["yade"]["body_copies"] == 1  # nothing read the bodies during the run: one copy, at the end
    assert stats["yade"]["version"] == yade_version()
    assert stats["yade"]["tags"]["description"] == "mc"
    assert (tmp_path / "yade.log").is_file()


@needs_yade
@pytest.mark.yade
def test_recorder_reads_the_positions_of_its_iteration(tmp_path):
    # 6 calls of 16 moves; the recorder engine reads the bodies every 2nd iteration, so the bodies are
    # copied for it (and at the end), and each frame holds the state after the moves it records.
    start = fcc_packing(0.45, 2)
    final, stats = in_yade(start, 3.0, 0.5, tmp_path, move="metropolis", seed=4, record_every=2)
    frames = np.load(tmp_path / "mc.frames.npz")
    assert len(frames["iterations"]) == stats["yade"]["recorded_frames"] >= 2
    assert stats["yade"]["body_copies"] <= stats["yade"]["recorded_frames"] + 1
    for moves, positions in zip(frames["progress"], frames["positions"]):
        reference = MonteCarlo(start, **{**OPTIONS, "move": "metropolis", "seed": 4})
        reference.run_moves(int(moves))
        assert 0 < moves <= 96 and np.array_equal(positions, reference.centres - start.lo)
    assert np.array_equal(final.centres, embedded(start, 3.0, move="metropolis", seed=4).centres)


@needs_yade
@pytest.mark.yade
def test_closed_box_gets_walls_and_stays_inside(tmp_path):
    lattice = fcc_packing(0.3, 2)
    # The FCC box enlarged by R on each side, no axis periodic: hard walls;
    # lo ≠ 0 exercises the shift to YADE coordinates (box [0, L)).
    shift = np.array([-5.0, 0.25, 3.0])
    start = Packing(lattice.centres + 1.0 + shift, lattice.radii, lattice.lo + shift, lattice.hi + 2.0 + shift, [False] * 3)
    final, stats = in_yade(start, 2, 1, tmp_path, seed=1)
    reference = embedded(start, 2, seed=1)
    assert np.max(np.abs(final.centres - reference.centres)) <= 1e-12
    assert not final.periodic.any()
    assert stats["yade"]["walls"] == 6
    assert len(overlapping_pairs(final)) == 0
    assert np.all(final.centres - final.radii[:, None] >= final.lo)
    assert np.all(final.centres + final.radii[:, None] <= final.hi)


@needs_yade
@pytest.mark.yade
def test_yade_batch_runs_the_density_table(tmp_path):
    first = first_data_line(TABLE)
    (tmp_path / "logs").mkdir()
    result = subprocess.run(
        [shutil.which("yade-batch"), "--executable", f"{sys.executable} {shutil.which('yade')}", "--disable-pynotify",
         "-j", "1", "--lines", str(first), "--log", str(tmp_path / "logs" / "@.log"), str(TABLE), str(SCRIPT)],
        cwd=tmp_path, capture_output=True, text=True, timeout=300, stdin=subprocess.DEVNULL,
    )
    assert result.returncode == 0, result.stdout + result.stderr
    assert "(p030) done" in result.stdout, result.stdout + (tmp_path / "logs" / "p030.log").read_text()
    final = read_packing(tmp_path / "out" / "density_sweep" / "p030.txt")
    stats = json.loads((tmp_path / "out" / "density_sweep" / "p030.stats.json").read_text())
    assert final.n == 108 and final.volume_fraction == pytest.approx(0.30, rel=1e-8)
    assert stats["trial_moves"] == 20 * 108 and stats["yade"]["tags"]["description"] == "p030"
    assert len(overlapping_pairs(final)) == 0


def first_data_line(path: Path) -> int:
    """Line number (1-based) of the first parameter line of a yade-batch table."""
    usable = [i for i, line in enumerate(path.read_text().splitlines(), start=1) if re.sub(r"#.*", "", line).strip()]
    return usable[1]


@needs_yade
@pytest.mark.yade
def test_script_error_is_one_line_input_error(tmp_path):
    mixed = Packing(fcc_packing(0.3, 2).centres, np.ones(32), [0, 0, 0], [6.0, 6.0, 9.0], [True, True, False])
    with pytest.raises(InputError) as caught:
        in_yade(mixed, 1, 1, tmp_path)
    message = str(caught.value)
    assert "\n" not in message
    assert message.startswith("YADE run failed")
    assert "periodic on all three axes or on none" in message
    assert str(tmp_path / "yade.log") in message


def test_missing_yade_is_input_error(tmp_path):
    with pytest.raises(InputError, match="YADE not found"):
        in_yade(fcc_packing(0.3, 1), 1, 1, tmp_path, yade="no-such-yade-binary")
    assert not (tmp_path / "yade.log").exists()


def test_last_error_line_reads_through_colours_and_chatter(tmp_path):
    log = tmp_path / "yade.log"
    log.write_text(
        "Welcome to Yade 2023.02a\n"
        "\x1b[0;31mValueError\x1b[0m: first\n"
        "  File \"x.py\", line 2\n"
        "packing.errors.InputError: sweeps must be a finite number >= 0, got -1\n"
        "TCP python prompt on localhost:9000, auth cookie `abcdef'\n"
    )
    assert last_error_line(log) == "sweeps must be a finite number >= 0, got -1"
    log.write_text("Welcome to Yade 2023.02a\nSegmentation fault\n")
    assert last_error_line(log) == "Segmentation fault"


@pytest.mark.yade
def test_event_chains_in_yade_equal_the_embedded_engine(tmp_path):
    runs = {}
    for engine in ("embedded", "yade"):
        out = tmp_path / engine
        assert main(["generate", "--density", "0.45", "--cells", "2", "--move", "event-chain", "--sweeps", "20",
                     "--engine", engine, "--no-progress", "-o", str(out)]) == 0
        runs[engine] = read_packing(out / "packing.txt")
    assert np.array_equal(runs["embedded"].centres, runs["yade"].centres)
