"""Fuzzing every command from its own parser: any command line ends with status 0 or 2, one line, nothing left over.

Cases come from :func:`morphopack.workflows.runtime.adversarial.command_lines`
(each command's valid base line plus options of every kind with extreme
values, odd paths and free text); each runs in-process in a fresh folder of
inputs; ``compact`` and ``study`` through their real checks up to the launch of
the engine or study (``check_command``). MORPHOPACK_FUZZ_EXAMPLES raises the number of examples (the larger
campaign is ``benchmarks/adversarial.py``).
"""

import os
import tempfile

import pytest
from hypothesis import HealthCheck, given, settings

from morphopack.workflows.runtime.adversarial import BASE, classify, command_lines, make_inputs, run_case

EXAMPLES = int(os.environ.get("MORPHOPACK_FUZZ_EXAMPLES", "25"))
LIMIT = 60  # seconds per case: a clean case takes a few
WARM_UP = 900  # seconds for a command's first run, which compiles its numba kernels on a cold cache


def _outcome(argv, limit=LIMIT):
    with tempfile.TemporaryDirectory(prefix="fuzz-") as folder:
        make_inputs(folder)
        return run_case(argv, folder, limit=limit)


def _property(argv):
    outcome = _outcome(argv)
    assert outcome.kind == "clean", (argv, outcome)


@pytest.mark.parametrize("command", sorted(BASE))
def test_every_command_line_ends_cleanly(command):
    # the base line first, valid and with its kernels compiled: a cold numba cache is not a hang
    outcome = _outcome(BASE[command], limit=WARM_UP)
    assert outcome.kind == "clean" and outcome.status == 0, (command, outcome)

    # derandomized: the same examples on every CI run (the random campaign is benchmarks/adversarial.py)
    @settings(max_examples=EXAMPLES, deadline=None, database=None, derandomize=True,
              suppress_health_check=[HealthCheck.too_slow])
    @given(argv=command_lines(commands=[command]))
    def check(argv):
        _property(argv)

    check()


def test_classify_finds_what_is_wrong():
    argv = ["measure"]
    assert classify(argv, 1, ["morphopack: internal error: X"], "", {}, {}).kind == "internal"
    assert classify(argv, 2, ["morphopack: error: a", "morphopack: error: b"], "", {}, {}).kind == "messy"
    assert classify(argv, 2, ["morphopack: error: a"], "", {}, {"out": None}).kind == "partial"
    assert classify(argv, 0, [], "", {}, {"out/.x.abc.tmp.txt": b""}).kind == "partial"
    assert classify(argv, 0, ["morphopack: warning: w"], "", {}, {"out": None}).kind == "clean"
    # a failed run may keep, inside its output, what its error line names: not the rest, not an empty folder
    failed = ["morphopack: error: LIGGGHTS failed (log: out/run.failed/log.txt)"]
    named = {"out": None, "out/run.failed": None, "out/run.failed/log.txt": b"", "out/run.failed/deck.in": b""}
    assert classify(["compact"], 2, failed, "", {}, named).kind == "clean"
    assert classify(["compact"], 2, failed, "", {}, {**named, "out/table.csv": b""}).kind == "partial"
    assert classify(["compact"], 2, failed, "", {}, {"out": None, "out/sub": None}).kind == "partial"


def test_a_failing_study_names_what_it_keeps_and_nothing_else(tmp_path, monkeypatch):
    """A study that fails after work began (a growth that stalls) keeps its finished work, says so, leaves no more."""
    from morphopack.packing.errors import InputError
    from morphopack.workflows.studies import convergence

    def stalls(settings, out, pool, progress):
        (out / "references").mkdir()
        (out / "references" / "grown.npz").write_bytes(b"a finished fluid")
        raise InputError("reference growth to p = 0.6 stalled")

    monkeypatch.setattr(convergence, "references", stalls)
    make_inputs(tmp_path)
    argv = ["study", "convergence", "--densities", "0.3,0.6", "--cells", "4", "--sweeps", "5", "--no-progress",
            "-o", "out"]
    outcome = run_case(argv, tmp_path, limit=LIMIT, launch=True)
    assert outcome.kind == "clean" and outcome.status == 2, outcome
    assert "stalled; the finished work (" in outcome.stderr[-1] and "is kept: a rerun into" in outcome.stderr[-1]
    assert {p.name for p in (tmp_path / "out").iterdir()} == {"runs", "references", "study.json"}


def test_a_study_with_an_unusable_scheduler_writes_nothing(tmp_path):
    make_inputs(tmp_path)
    outcome = run_case(BASE["study convergence"] + ["--scheduler", "iso"], tmp_path, limit=LIMIT, launch=True)
    assert outcome.kind == "clean" and outcome.status == 2 and "cannot reach the Dask scheduler" in outcome.stderr[-1]
    assert not (tmp_path / "out").exists()
