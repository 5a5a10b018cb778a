"""Checkpoints of long runs: the state saved atomically into the output folder, resumed bit for bit.

A long run (``generate``, ``reconstruct``, the runs of a study) keeps a
:class:`Checkpointer` and offers it its state between chunks of work; the
state is written to ``DIR/checkpoint.npz`` (under a temporary name, then
renamed: a kill at any moment leaves either the previous checkpoint or the
new one) when at least ``every`` seconds have passed since the last one, and
never more often than 10× the time a save takes (large states cost little).
The engines hold their whole state (arrays and a ``numpy.random.Generator``)
and are chunk-invariant — ``run(a); run(b)`` ≡ ``run(a + b)`` — so a run
resumed from a checkpoint ends bit-identical to an uninterrupted run with
the same settings and seed. The checkpoint is removed once the final
outputs are committed.

File layout: a ``.npz`` archive (``numpy.savez``, read with
``allow_pickle=False``: no object arrays, nothing to unpickle) holding the
state's arrays and ``meta``, UTF-8 JSON ``{"format": "morphopack-checkpoint",
"version": 2, "command": ..., "versions": {python, numpy, numba,
morphopack}, "saved": unix time, "state": <tree>, "digest": sha256}``. The
tree follows the closed grammar of :mod:`~morphopack.workflows.runtime.state_codec`
(engines and packings are rebuilt from their attributes, checked against
their class's schema, then the whole state against itself and the run's
settings: indices, shapes, positions, non-overlap, window counts against a
recount; :mod:`~morphopack.workflows.runtime.state_checks`).
The digest covers the JSON and every array's bytes: a truncated, corrupt or
edited file is refused in one line before anything is rebuilt. Resuming
needs the same versions (another numpy may draw other random numbers) and
refuses otherwise.
"""

from __future__ import annotations

import hashlib
import json
import platform
import sys
import time
from importlib import metadata
from pathlib import Path

import numpy as np

from morphopack.analysis.atomic import atomic_write
from morphopack.packing.errors import InputError
from morphopack.workflows.runtime.deferred import on_commit
from morphopack.workflows.runtime.state_checks import check_restored
from morphopack.workflows.runtime.state_codec import CorruptState, decode, encode

FILENAME = "checkpoint.npz"
FORMAT, VERSION = "morphopack-checkpoint", 2
#: Default seconds between checkpoints.
EVERY = 5.0


def is_checkpoint_name(name) -> bool:
    """Whether a file name is a checkpoint (``checkpoint.*``, ``<run>.checkpoint.*``) or its temporary."""
    stem = FILENAME.split(".")[0]
    return name == FILENAME or name.endswith("." + FILENAME) or (name.startswith(".") and f"{stem}." in name
                                                                 and ".tmp" in name)


def versions() -> dict:
    """The versions a checkpoint must be resumed with."""
    found = {"python": platform.python_version()}
    for name in ("numpy", "numba", "morphopack"):
        try:
            found[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            found[name] = None
    return found


class Checkpointer:
    """Writes ``folder/checkpoint.npz`` when due.

    Parameters
    ----------
    folder : Path
        Output folder of the run (must exist when the first save is due).
    command : str
        Name of the run kind (``"generate"``, ``"reconstruct"``), checked on resume.
    every : float or None
        Seconds between checkpoints (> 0); None or ``enabled=False``: never.
    enabled : bool
        False turns every call into a no-op (``--no-checkpoint``).
    clock : callable
        Monotonic clock (seconds), for tests.
    name : str
        File name in ``folder`` (several runs may share a folder).
    """

    def __init__(self, folder, command, every=EVERY, enabled=True, clock=time.monotonic, name=FILENAME):
        if every is not None and not (isinstance(every, (int, float)) and every > 0):
            raise InputError(f"--checkpoint-every must be a positive number of seconds, got {every!r}")
        self.path = Path(folder) / name
        self.command = command
        self.every = float(every) if every is not None else None
        self.enabled = bool(enabled) and every is not None
        self._clock = clock
        self._last = clock()
        self._interval = self.every
        self.saves = 0

    def due(self) -> bool:
        """True when a checkpoint should be written now."""
        return self.enabled and self._clock() - self._last >= self._interval

    def save(self, state) -> None:
        """Write ``state`` atomically into the checkpoint file (always, if enabled)."""
        if not self.enabled:
            return
        began = self._clock()
        tree, arrays = encode(state)
        meta = {"format": FORMAT, "version": VERSION, "command": self.command, "versions": versions(),
                "saved": time.time(), "state": tree}
        meta["digest"] = _digest(meta, arrays)
        blob = np.frombuffer(json.dumps(meta, allow_nan=False).encode("utf-8"), dtype=np.uint8)
        with atomic_write(self.path, "wb") as handle:
            np.savez(handle, meta=blob, **arrays)
        now = self._clock()
        self._last = now
        self._interval = max(self.every, 10.0 * (now - began))
        self.saves += 1

    def maybe_save(self, make_state) -> bool:
        """``save(make_state())`` if :meth:`due`; return whether it saved."""
        if self.due():
            self.save(make_state())
            return True
        return False

    def clear(self) -> None:
        """Remove the checkpoint (the run finished and wrote its outputs), and temporaries left by a kill.

        Within a command, this happens when its outputs are committed
        (:func:`~morphopack.workflows.runtime.deferred.on_commit`): a command
        that fails after its last step keeps its checkpoint.
        """
        if self.enabled:
            on_commit(self._remove)

    def _remove(self) -> None:
        self.path.unlink(missing_ok=True)
        for stale in self.path.parent.glob(f".{self.path.stem}.*.tmp*"):
            stale.unlink(missing_ok=True)


class CheckpointProgress:
    """A tqdm-like ``update(k)`` that forwards to ``bar`` and then offers a checkpoint.

    Engines call ``progress.update(k)`` between chunks of work, where their
    state is complete; ``make_state()`` builds what is saved.
    """

    def __init__(self, bar, checkpointer: Checkpointer, make_state):
        self.bar = bar
        self.checkpointer = checkpointer
        self.make_state = make_state

    def update(self, k=1):
        if self.bar is not None:
            self.bar.update(k)
        self.checkpointer.maybe_save(self.make_state)


def load_checkpoint(folder, command, name=FILENAME) -> dict:
    """The saved state of ``folder/checkpoint.npz`` (or ``folder/name``) for a ``command`` run.

    Raises
    ------
    InputError
        No checkpoint (the run finished, or never saved one), an unreadable
        or truncated file, another command's checkpoint, or other versions.
    """
    folder = Path(folder)
    path = folder / name
    if not folder.is_dir():
        raise InputError(f"--resume {folder}: no such folder")
    if not path.is_file():
        finished = " (the run finished: run.json is there)" if (folder / "run.json").is_file() else ""
        raise InputError(f"--resume {folder}: no checkpoint {name} in it{finished}")
    meta, arrays = _read(path)
    if meta.get("command") != command:
        raise InputError(f"{path}: a checkpoint of '{meta.get('command')}', not of '{command}'")
    saved = meta.get("versions") if isinstance(meta.get("versions"), dict) else {}
    mismatch = {k: (v, saved.get(k)) for k, v in versions().items() if saved.get(k) != v}
    if mismatch:
        text = ", ".join(f"{k} {old} (now {new})" for k, (new, old) in mismatch.items())
        raise InputError(f"{path}: written with {text}; resume with the same versions for a bit-identical result")
    try:
        state = _Saved.wrap(decode(meta["state"], arrays), path)
        check_restored(command, state)
    except (CorruptState, InputError) as error:
        text = " ".join(str(error).split()).removeprefix(f"{path}: not a valid checkpoint: ")
        raise InputError(f"{path}: not a valid checkpoint: {text}") from None
    return state


class _Saved(dict):
    """A table of a checkpoint's state: a key the run needs and the file lacks is a one-line InputError."""

    path = None

    @classmethod
    def wrap(cls, value, path):
        if isinstance(value, dict):
            table = cls((k, cls.wrap(v, path)) for k, v in value.items())
            table.path = path
            return table
        if isinstance(value, list):
            return [cls.wrap(v, path) for v in value]
        return value

    def __missing__(self, key):
        raise InputError(f"{self.path}: not a valid checkpoint: its state has no {key!r}")


def _read(path):
    """(meta, arrays) of a checkpoint file whose format, version and digest check out."""
    try:
        with np.load(path, allow_pickle=False) as archive:
            names = archive.files
            meta = json.loads(archive["meta"].tobytes().decode("utf-8")) if "meta" in names else None
            arrays = {name: archive[name] for name in names if name != "meta"}
    except Exception as error:  # noqa: BLE001 - any failure to read the archive is a damaged file
        raise InputError(f"{path}: not a readable checkpoint ({type(error).__name__}: "
                         f"{' '.join(str(error).split())})") from None
    if not (isinstance(meta, dict) and meta.get("format") == FORMAT and "state" in meta):
        raise InputError(f"{path}: not a morphopack checkpoint")
    if meta.get("version") != VERSION:
        raise InputError(f"{path}: a checkpoint of format version {meta.get('version')!r}; this morphopack reads "
                         f"version {VERSION}")
    if meta.get("digest") != _digest(meta, arrays):
        raise InputError(f"{path}: not a valid checkpoint: its digest does not match its contents (truncated, "
                         f"corrupt or edited)")
    return meta, arrays


def _digest(meta, arrays) -> str:
    """SHA-256 of the JSON (without the digest, keys sorted) and of every array's type, shape and bytes."""
    digest = hashlib.sha256(json.dumps({k: v for k, v in meta.items() if k != "digest"}, sort_keys=True,
                                       allow_nan=False).encode("utf-8"))
    for name in sorted(arrays):
        array = np.ascontiguousarray(arrays[name])
        digest.update(f"{name}:{array.dtype.str}:{array.shape}".encode("ascii"))
        digest.update(memoryview(array).cast("B"))
    return digest.hexdigest()


def run_tracked(engine, marks, state, checkpointer, snapshot, bar=None, stop=None) -> list:
    """:func:`workflows.study_tracking.run_tracked` that a checkpoint can interrupt and resume at any chunk.

    Parameters
    ----------
    engine : packing.montecarlo.MonteCarlo
        At sweep 0, or as restored from ``state``.
    marks : sequence of float
        Record sweeps (from :func:`workflows.study_tracking.track_marks`).
    state : dict
        The checkpointed dict: ``state["history"]`` (records so far) and
        ``state["track"]`` (trial moves, accepted and CPU time at the last
        record) are created and kept up to date here.
    checkpointer : Checkpointer
        Offered a checkpoint after every chunk of moves and every record.
    snapshot : callable
        ``snapshot() -> state`` (e.g. also storing the elapsed time).
    bar : tqdm-like, optional
    stop : callable, optional
        As for run_tracked (``stop(history) -> bool``).

    Returns
    -------
    list of dict
        The records; a resumed run gives the same records as an
        uninterrupted one (the acceptance of the first record after a resume
        counts from the previous record; CPU times add up the segments).
    """
    from morphopack.workflows.studies.tracking import run_tracked as tracked

    n = engine.stats()["n"]
    if state.get("history") is None:
        state["history"], state["track"] = [], {"trials": -1, "accepted": 0, "cpu": 0.0}
    records, track = state["history"], state["track"]
    # resumed between two records: the next record's acceptance counts from the last record, not from here
    fix_first = [bool(records) and engine.trial_moves > track["trials"]]
    todo = [m for m in marks if round(float(m) * n) > track["trials"]]
    cpu0 = track["cpu"]

    def on_record(record):
        if fix_first[0]:
            fix_first[0] = False
            done = engine.trial_moves - track["trials"]
            record["acceptance"] = (engine.accepted - track["accepted"]) / done if done else None
        record["cpu_time_s"] += cpu0
        records.append(record)
        track.update(trials=engine.trial_moves, accepted=engine.accepted, cpu=record["cpu_time_s"])
        checkpointer.maybe_save(snapshot)

    whole = None if stop is None else (lambda history: stop(records))
    if todo and not (stop is not None and records and stop(records)):
        tracked(engine, todo, progress=CheckpointProgress(bar, checkpointer, snapshot), on_record=on_record,
                stop=whole)
    return records


def resumable(folder, command, settings, name=FILENAME) -> dict | None:
    """The state of ``folder``'s checkpoint if it is a ``command`` run with exactly these ``settings``, else None.

    Used by scene steps: re-running an interrupted scene continues its
    runs (bit-identical), and a checkpoint of other settings is ignored
    (the run starts afresh and replaces it).
    """
    if not (Path(folder) / name).is_file():
        return None
    try:
        state = load_checkpoint(folder, command, name)
    except InputError as error:
        print(f"morphopack: warning: ignoring {Path(folder) / name}: {error}", file=sys.stderr)
        return None
    return state if state.get("settings") == settings else None
