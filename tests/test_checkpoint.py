"""Checkpoints: a run killed mid-way and resumed ends bit-identical to an uninterrupted run."""

import json
import pickle
import subprocess
import sys
import time
from dataclasses import asdict

import numpy as np
import pytest

from morphopack.analysis.formats import read_packing
from morphopack.packing import InputError
from morphopack.packing.lattice import fcc_packing
from morphopack.packing.montecarlo import MonteCarlo
from morphopack.workflows.runtime import checkpoint as ck
from morphopack.workflows.cli import main
from morphopack.workflows.pipelines.generate import GenerateSettings, generate

TIMING = {"wall_time_s", "cpu_time_s", "trial_moves_per_s", "kernel_trial_moves_per_s", "checkpoints", "settings"}


def _comparable(record):
    """run.json without times and Q6 (freud sums Q6 in float32 on threads, in any order: see _q6)."""
    out = {k: v for k, v in record.items() if k not in TIMING}
    if "history" in out:
        out["history"] = [{k: v for k, v in r.items() if k not in TIMING | {"Q6"}} for r in out["history"]]
    return out


def _q6(record):
    return [r["Q6"] for r in record.get("history", [])]


@pytest.mark.parametrize("move", ["paper", "metropolis"])
def test_engine_pickles_and_continues_identically(move):
    packing = fcc_packing(0.5, 3)
    options = dict(move=move, seed=5, tune_sweeps=4 if move == "metropolis" else 0)
    a = MonteCarlo(packing, **options)
    a.run_moves(1234)
    b = pickle.loads(pickle.dumps(a))
    a.run_moves(5000)
    b.run_moves(5000)
    c = MonteCarlo(packing, **options)
    c.run_moves(6234)
    assert np.array_equal(a.centres, b.centres) and np.array_equal(b.centres, c.centres)
    assert a.stats()["accepted"] == b.stats()["accepted"] == c.stats()["accepted"] and b.step == c.step


class _Killed(BaseException):
    """Stands for SIGKILL after a checkpoint (BaseException: no handler may swallow it)."""


def _interrupt_after(monkeypatch, saves, when=lambda state: True):
    """Make every chance a checkpoint and stop the run right after the ``saves``-th one for which ``when(state)``."""
    real = ck.Checkpointer.save
    count = [0]

    def save(self, state):
        real(self, state)
        count[0] += bool(when(state))
        if count[0] == saves:
            raise _Killed

    monkeypatch.setattr(ck.Checkpointer, "save", save)
    monkeypatch.setattr(ck.Checkpointer, "due", lambda self: self.enabled)


@pytest.mark.parametrize("track", [None, 3.0])
def test_resume_in_process_equals_uninterrupted(tmp_path, monkeypatch, track):
    settings = dict(density=0.45, cells=3, sweeps=40, move="metropolis", seed=2, track_every=track)
    reference = generate(GenerateSettings(**settings), tmp_path / "ref", progress=False, checkpoint_every=None)
    with monkeypatch.context() as patch:
        import morphopack.packing.montecarlo as mc_module

        patch.setattr(mc_module, "_CHUNK", 500)  # several chances per run; results do not depend on it
        _interrupt_after(patch, 3)
        with pytest.raises(_Killed):
            generate(GenerateSettings(**settings), tmp_path / "cut", progress=False, checkpoint_every=1.0)
    assert (tmp_path / "cut" / ck.FILENAME).is_file() and not (tmp_path / "cut" / "packing.txt").exists()
    state = ck.load_checkpoint(tmp_path / "cut", "generate")
    assert 0 < state["engine"].trial_moves < 40 * 108
    resumed = generate(GenerateSettings(**state["settings"]), tmp_path / "cut", progress=False, resume=state)
    assert (tmp_path / "cut" / "packing.txt").read_bytes() == (tmp_path / "ref" / "packing.txt").read_bytes()
    assert _comparable(resumed) == _comparable(reference)
    assert _q6(resumed) == pytest.approx(_q6(reference), rel=1e-5)
    assert not (tmp_path / "cut" / ck.FILENAME).exists()  # removed once the outputs are written


def test_sigkill_mid_run_then_resume_is_bit_identical(tmp_path):
    args = ["generate", "--density", "0.5", "--cells", "5", "--sweeps", "20000", "--seed", "3", "--no-progress"]
    cut, ref = tmp_path / "cut", tmp_path / "ref"
    proc = subprocess.Popen([sys.executable, "-m", "morphopack.workflows.cli", *args, "--checkpoint-every", "0.2", "-o", str(cut)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 60
    while not (cut / ck.FILENAME).exists():
        assert proc.poll() is None, proc.stderr.read().decode()
        assert time.monotonic() < deadline, "no checkpoint within 60 s"
        time.sleep(0.02)
    proc.kill()  # SIGKILL
    proc.wait()
    assert proc.returncode == -9
    assert not (cut / "packing.txt").exists(), "the run ended before it was killed; make it longer"
    # no final output, complete or truncated (a kill during a checkpoint save may leave a hidden temporary)
    assert {p.name for p in cut.iterdir() if not p.name.startswith(".")} == {ck.FILENAME}
    assert main(["generate", "--resume", str(cut), "--no-progress"]) == 0
    assert main([*args, "--no-checkpoint", "-o", str(ref)]) == 0
    assert (cut / "packing.txt").read_bytes() == (ref / "packing.txt").read_bytes()
    a, b = (json.loads((d / "run.json").read_text()) for d in (cut, ref))
    assert _comparable(a) == _comparable(b)
    assert a["checkpoints"]["resumed"] is True
    assert np.array_equal(read_packing(cut / "packing.vtu").centres, read_packing(ref / "packing.vtu").centres)


def test_resume_errors_are_one_line(tmp_path, capsys):
    assert main(["generate", "--resume", str(tmp_path / "none"), "--no-progress"]) == 2
    assert "no such folder" in capsys.readouterr().err
    assert main(["generate", "--density", "0.4", "--cells", "2", "--sweeps", "2", "--no-progress",
                 "-o", str(tmp_path / "done")]) == 0
    assert main(["generate", "--resume", str(tmp_path / "done")]) == 2
    assert "the run finished" in capsys.readouterr().err
    (tmp_path / "done" / ck.FILENAME).write_bytes(b"\x80\x05truncated")
    assert main(["generate", "--resume", str(tmp_path / "done")]) == 2
    err = capsys.readouterr().err
    assert "not a readable checkpoint" in err and len(err.strip().splitlines()) == 1


def test_resume_refuses_other_settings_and_versions(tmp_path, capsys, monkeypatch):
    settings = GenerateSettings(density=0.45, cells=2, sweeps=10, seed=1)
    start = fcc_packing(0.45, 2)
    state = {"settings": asdict(settings), "engine": MonteCarlo(start, move=settings.move, seed=1), "start": start,
             "start_record": {}, "wall": 0.0, "history": None, "track": None}
    ck.Checkpointer(tmp_path, "generate", 1.0).save(state)
    assert main(["generate", "--resume", str(tmp_path), "--sweeps", "20"]) == 2
    assert "--sweeps is 10, not 20.0" in capsys.readouterr().err
    ck.Checkpointer(tmp_path, "reconstruct", 1.0).save({})
    with pytest.raises(InputError, match="not of 'generate'"):
        ck.load_checkpoint(tmp_path, "generate")
    ck.Checkpointer(tmp_path, "generate", 1.0).save(state)
    monkeypatch.setattr(ck, "versions", lambda: {"numpy": "0.0"})
    with pytest.raises(InputError, match="same versions"):
        ck.load_checkpoint(tmp_path, "generate")


def test_checkpointer_interval_and_disable(tmp_path):
    now = [0.0]
    c = ck.Checkpointer(tmp_path, "generate", every=5.0, clock=lambda: now[0])
    assert not c.due()
    now[0] = 5.0
    assert c.maybe_save(lambda: {"x": 1}) and c.saves == 1 and not c.due()
    off = ck.Checkpointer(tmp_path / "off", "generate", every=5.0, enabled=False)
    now[0] = 100.0
    off.save({"x": 1})
    assert not off.due() and not (tmp_path / "off").exists()
    with pytest.raises(InputError, match="positive number of seconds"):
        ck.Checkpointer(tmp_path, "generate", every=0)


def test_scene_continues_an_interrupted_generate_step(tmp_path, monkeypatch, capsys):
    scene = tmp_path / "scene.toml"
    out = tmp_path / "out"
    scene.write_text(f'[scene]\noutput = "{out}"\nsteps = ["generate"]\n'
                     '[generate]\ndensity = 0.45\ncells = 3\nsweeps = 40\nmove = "metropolis"\nseed = 2\n')
    reference = generate(GenerateSettings(density=0.45, cells=3, sweeps=40, move="metropolis", seed=2),
                         tmp_path / "ref", progress=False, checkpoint_every=None)
    with monkeypatch.context() as patch:
        import morphopack.packing.montecarlo as mc_module

        patch.setattr(mc_module, "_CHUNK", 500)
        _interrupt_after(patch, 2)
        with pytest.raises(_Killed):
            main(["run", str(scene), "--no-progress"])
    assert (out / ck.FILENAME).is_file()
    assert main(["run", str(scene), "--no-progress"]) == 0
    assert "[generate] resuming from" in capsys.readouterr().out
    assert (out / "packing.txt").read_bytes() == (tmp_path / "ref" / "packing.txt").read_bytes()
    assert json.loads((out / "run.json").read_text())["trial_moves"] == reference["trial_moves"]
    # a checkpoint of other settings is ignored: the step starts afresh
    ck.Checkpointer(out, "generate", 1.0).save({"settings": {"density": 0.3}})
    assert main(["run", str(scene), "--no-progress"]) == 0
    assert "resuming" not in capsys.readouterr().out and not (out / ck.FILENAME).exists()


def test_clear_removes_the_checkpoint_and_stale_temporaries(tmp_path):
    c = ck.Checkpointer(tmp_path, "generate", 1.0)
    c.save({"x": 1})
    (tmp_path / ".checkpoint.abc123.tmp.pkl").write_bytes(b"half")  # left by a kill during a save
    (tmp_path / "packing.txt").write_text("kept\n")
    c.clear()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["packing.txt"]
