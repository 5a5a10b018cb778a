"""A command that fails leaves its outputs as they were: all old files, no new one, no folder it created."""

import os

import pytest

from morphopack.analysis.formats import write_packing
from morphopack.packing import InputError
from morphopack.packing.lattice import fcc_packing
from morphopack.workflows.cli import main
from morphopack.workflows.runtime import checkpoint as ck
from morphopack.workflows.runtime.deferred import on_commit
from morphopack.workflows.runtime.transaction import output_transaction


def _tree(folder, hidden=True):
    """{relative path: bytes} of every file below ``folder`` (hidden ones too unless ``hidden=False``)."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file() and (hidden or not any(part.startswith(".") for part in p.relative_to(folder).parts))}


def _write(path, text):
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)  # as every writer does: a rename, never in place


class Boom(Exception):
    pass


def test_failure_restores_the_old_files_and_removes_the_new(tmp_path):
    out = tmp_path / "out"
    _write(out / "a.txt", "old a")
    _write(out / "sub" / "b.txt", "old b")
    before = _tree(out)
    with pytest.raises(Boom):
        with output_transaction([out]):
            _write(out / "a.txt", "new a")
            _write(out / "c.txt", "new c")
            _write(out / "new" / "d.txt", "new d")
            (out / "sub" / "b.txt").unlink()
            _write(out / ck.FILENAME, "checkpoint")  # kept: the run can be resumed
            raise Boom
    after = _tree(out)
    assert after.pop(ck.FILENAME) == b"checkpoint"
    assert after == before


def test_success_commits_and_runs_the_deferred_work(tmp_path):
    out, done = tmp_path / "out", []
    with output_transaction([out]):
        _write(out / "a.txt", "new")
        on_commit(lambda: done.append(True))
        assert not done
    assert done == [True] and _tree(out) == {"a.txt": b"new"}


def test_failure_removes_the_folders_it_created_and_keeps_named_files(tmp_path):
    out = tmp_path / "x" / "y"
    with pytest.raises(Boom):
        with output_transaction([out]):
            _write(out / "result.txt", "partial")
            raise Boom
    assert not (tmp_path / "x").exists()
    with pytest.raises(InputError):
        with output_transaction([out]):
            _write(out / "engine.log", "why it failed")
            raise InputError(f"the engine failed (log: {out / 'engine.log'})")
    assert _tree(tmp_path / "x") == {"y/engine.log": b"why it failed"}


def test_file_outputs_and_sidecars_roll_back_together(tmp_path):
    image = tmp_path / "img.raw"
    _write(image, "old image")
    _write(tmp_path / "img.raw.json", "old sidecar")
    with pytest.raises(Boom):
        with output_transaction(files=[(image, "file"), (tmp_path / "labels.tif", "file")]):
            _write(image, "new image")
            _write(tmp_path / "img.raw.json", "new sidecar")
            _write(tmp_path / "labels.tif", "new labels")
            raise Boom
    assert _tree(tmp_path) == {"img.raw": b"old image", "img.raw.json": b"old sidecar"}


def test_a_killed_runs_snapshot_is_rolled_back_by_the_next_run(tmp_path):
    out = tmp_path / "out"
    _write(out / "a.txt", "old")
    (out / ".previous-999999999").mkdir()
    os.link(out / "a.txt", out / ".previous-999999999" / "a.txt")
    _write(out / "a.txt", "half-done new")  # what the killed run wrote
    _write(out / "b.txt", "half-done new")
    with output_transaction([out]):
        assert _tree(out, hidden=False) == {"a.txt": b"old"}
    assert _tree(out) == {"a.txt": b"old"}


def test_failing_command_leaves_its_folder_as_it_was(tmp_path, capsys):
    out = tmp_path / "m"
    good = tmp_path / "p.txt"
    write_packing(fcc_packing(0.3, 2), good)
    assert main(["measure", str(good), "--two-point", "-o", str(out)]) == 0
    before = _tree(out)
    # the order metrics fail after the two-point files are rewritten: nothing of the failed run remains
    assert main(["measure", str(good), "--two-point", "--order", "--neighbours", "40", "-o", str(out)]) == 2
    assert "needs more than 40 spheres" in capsys.readouterr().err
    assert _tree(out) == before


def test_a_snapshot_dropped_at_a_kill_is_not_restored(tmp_path):
    out = tmp_path / "out"
    _write(out / "a.txt", "new, committed")
    (out / ".discarded-999999999").mkdir()  # the commit renamed the snapshot away, then the run was killed
    _write(out / ".discarded-999999999" / "a.txt", "old")
    with output_transaction([out]):
        pass
    assert _tree(out) == {"a.txt": b"new, committed"}


def test_rollback_keeps_the_snapshot_whole_until_the_end(tmp_path, monkeypatch):
    """A kill in the middle of a rollback leaves a whole snapshot: the next run restores every old file."""
    import morphopack.workflows.runtime.transaction as transaction

    out = tmp_path / "out"
    for name in "abc":
        _write(out / f"{name}.txt", f"old {name}")
    calls = [0]
    real = transaction._link_tree

    def link_then_die(source, target):
        real(source, target)
        calls[0] += 1
        if calls[0] == 5:  # three links of the snapshot, then two restored files
            raise SystemExit("killed")

    monkeypatch.setattr(transaction, "_link_tree", link_then_die)
    with pytest.raises(SystemExit):
        with output_transaction([out]):
            for name in "abc":
                _write(out / f"{name}.txt", f"new {name}")
            _write(out / "d.txt", "new d")
            raise Boom
    monkeypatch.setattr(transaction, "_link_tree", real)
    (out / ".morphopack.lock").unlink(missing_ok=True)
    snapshot = next(out.glob(".previous-*"))
    snapshot.rename(out / ".previous-999999999")  # as a dead run's
    with output_transaction([out]):
        pass
    assert _tree(out) == {f"{n}.txt": f"old {n}".encode() for n in "abc"}


def test_a_failed_study_rolls_back_all_but_its_finished_work(tmp_path):
    out = tmp_path / "study"
    _write(out / "summary.md", "old summary")
    _write(out / "runs" / "a.json", "old run a")
    before = _tree(out)
    with pytest.raises(KeyboardInterrupt):
        with output_transaction(caches=[(out, ("runs", "references", "study.json"))]):
            _write(out / "summary.md", "new summary")
            _write(out / "convergence.csv", "partial table")
            _write(out / "study.json", "settings")
            _write(out / "runs" / "b.json", "finished run b")
            _write(out / "runs" / f"c.{ck.FILENAME}", "run c under way")
            _write(out / "references" / "r.json", "reference fluid")
            raise KeyboardInterrupt
    after = _tree(out)
    assert {k: after.pop(k) for k in ("study.json", "runs/b.json", f"runs/c.{ck.FILENAME}", "references/r.json")} \
        == {"study.json": b"settings", "runs/b.json": b"finished run b", f"runs/c.{ck.FILENAME}": b"run c under way",
            "references/r.json": b"reference fluid"}
    assert after == before  # the summary restored, the partial table gone


def test_an_interrupted_study_names_how_to_resume(tmp_path, monkeypatch, capsys):
    import morphopack.workflows.cli.study as study_cli

    def interrupted(settings, out, **_):
        _write(out / "study.json", "{}")
        _write(out / "summary.md", "partial")
        raise KeyboardInterrupt

    monkeypatch.setattr(study_cli, "run_convergence_study", interrupted)
    assert main(["study", "convergence", "--densities", "0.3", "-o", str(tmp_path / "s")]) == 130
    err = capsys.readouterr().err
    assert "--resume" in err and len(err.strip().splitlines()) == 1
    assert sorted(p.name for p in (tmp_path / "s").iterdir()) == ["study.json"]
