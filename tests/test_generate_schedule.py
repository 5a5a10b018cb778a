"""``generate --threads`` and ``--schedule``: the checkerboard default gives the same bits on any thread count."""

from __future__ import annotations

import json
from argparse import Namespace

import pytest

from morphopack.analysis.formats import read_packing
from morphopack.analysis.overlap import check_overlaps
from morphopack.packing.errors import InputError
from morphopack.workflows.cli import main
from morphopack.workflows.cli.generate import resume_settings
from morphopack.workflows.pipelines.generate import GenerateSettings, mc_schedule

# N = 2048 at p = 0.45: 2 domains per axis
BASE = ["generate", "--density", "0.45", "--cells", "8", "--sweeps", "6", "--seed", "4", "--no-progress"]


def test_threads_do_not_change_the_packing(tmp_path):
    outputs = {}
    for threads in ("1", "2"):
        out = tmp_path / f"t{threads}"
        assert main([*BASE, "--threads", threads, "-o", str(out)]) == 0
        outputs[threads] = (out / "packing.txt").read_bytes()
        record = json.loads((out / "run.json").read_text())
        assert record["schedule"] == "checkerboard" and record["settings"]["threads"] == int(threads)
        assert record["trial_moves"] == 6 * 2048 and check_overlaps(read_packing(out / "packing.txt")).ok
    assert outputs["1"] == outputs["2"]
    sequential = tmp_path / "sequential"
    assert main([*BASE, "--schedule", "sequential", "-o", str(sequential)]) == 0
    assert (sequential / "packing.txt").read_bytes() != outputs["1"]


def test_schedule_defaults_and_refusals(tmp_path, capsys):
    assert mc_schedule(GenerateSettings(move="metropolis")) == "checkerboard"
    assert mc_schedule(GenerateSettings(move="paper")) == mc_schedule(GenerateSettings(move="event-chain")) \
        == "sequential"
    for extra, words in ((["--sweeps", "2.5"], "whole number"), (["--move", "paper", "--schedule", "checkerboard"],
                                                                  "metropolis"), (["--threads", "0"], "--threads")):
        argv = [*BASE[:5], "--seed", "1", "--no-progress", *extra, "-o", str(tmp_path / "x")]
        assert main(argv) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and words in err[0], err
        assert not (tmp_path / "x" / "packing.txt").exists()
    assert main([*BASE[:5], "--sweeps", "2.5", "--schedule", "sequential", "--no-progress",
                 "-o", str(tmp_path / "y")]) == 0


def test_resume_may_take_other_threads(tmp_path):
    saved = {"settings": {**vars(GenerateSettings(density=0.45, cells=8, sweeps=6, threads=2))}}
    args = Namespace(**{name: None for name in GenerateSettings.__dataclass_fields__}, resume=tmp_path, output=None)
    args.threads = 1
    assert resume_settings(args, saved).threads == 1
    args.threads, args.seed = 1, 9
    with pytest.raises(InputError, match="seed"):
        resume_settings(args, saved)
