"""All-or-nothing outputs: a command that fails leaves its output folder and files as they were.

Before a command runs, :func:`output_transaction` checks its outputs
(:mod:`~morphopack.workflows.runtime.outputs`), creates its output folder,
locks it (:mod:`~morphopack.workflows.runtime.lock`) and takes a snapshot of
what is there: every file is hard-linked (no data copied) into a hidden
``.previous-<pid>`` folder. The command then writes in place as usual —
every writer replaces files by a rename (:mod:`morphopack.analysis.atomic`),
so an old file's data stays reachable through its link in the snapshot.

* Success: the snapshot is dropped; work deferred to this moment (removing a
  finished run's checkpoint, :func:`on_commit`) is done.
* Failure (an error, Ctrl-C, SIGTERM): the folder is rolled back to the
  snapshot — new files removed, replaced files restored — so the output is
  the old set of files, and a folder the command created is removed. Kept
  are checkpoints (so ``--resume DIR`` continues an interrupted run), the
  finished work a resumable command reuses (a study's finished runs, its
  reference fluids and settings: the study continues where it stopped) and
  the files the error message names (an engine's log, a packing kept for
  inspection).
* SIGKILL: nothing runs; the next command into the folder finds the dead
  run's snapshot and rolls back first. A snapshot stays whole until it is
  dropped (files are restored by links, and a snapshot is renamed away in
  one step before it is removed), so a kill during a rollback or a commit
  still leaves one consistent set of files.

Checkpoints are never part of a snapshot: they are written atomically and
are meant to outlive a failure. Hidden names (temporaries, the lock, the
snapshot itself) are left alone.
"""

from __future__ import annotations

import contextlib
import os
import re
import shutil
from pathlib import Path

from morphopack.packing.errors import InputError
from morphopack.workflows.runtime import lock
from morphopack.workflows.runtime.checkpoint import is_checkpoint_name
from morphopack.workflows.runtime.deferred import collecting
from morphopack.workflows.runtime.outputs import FOLDER, check_output

PREFIX, DISCARDED = ".previous-", ".discarded-"
#: Entries of a folder that a snapshot may hold before the command is refused (``-o $HOME``, ``-o /``).
#: A snapshot hard-links every file, and a rollback links them back: 0.3 ms a file measured on a loaded
#: 2-core ext4 machine, some 6 s each at the limit. The largest folders the commands write hold one file
#: per image slice (a 4096³ TIFF stack: 4096 files) or per study run (hundreds): far below it.
MAX_ENTRIES = 20_000


def _visible(name) -> bool:
    return not name.startswith(".") and not is_checkpoint_name(name)


def _count(folder: Path) -> None:
    """Refuse a folder with more than MAX_ENTRIES visible entries (counted on its own file system only)."""
    device, todo, seen = os.stat(folder).st_dev, [folder], 0
    while todo:
        for entry in os.scandir(todo.pop()):
            if not _visible(entry.name):
                continue
            seen += 1
            if seen > MAX_ENTRIES:
                raise InputError(f"{folder}: holds more than {MAX_ENTRIES} files (the limit of an output folder: "
                                 f"each is linked into a snapshot so that a failed command can put it back); "
                                 f"write into a folder of its own")
            if entry.is_dir(follow_symlinks=False) and entry.stat(follow_symlinks=False).st_dev == device:
                todo.append(Path(entry.path))


def _link_tree(source: Path, target: Path) -> None:
    """Hard-link ``source`` (file or folder, visible entries only, its own file system only) to ``target``."""
    if source.is_dir() and not source.is_symlink():
        target.mkdir()
        for entry in os.scandir(source):
            if _visible(entry.name) and entry.stat(follow_symlinks=False).st_dev == target.stat().st_dev:
                _link_tree(source / entry.name, target / entry.name)
    else:
        try:
            os.link(source, target, follow_symlinks=False)
        except OSError:
            shutil.copy2(source, target, follow_symlinks=False)


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path)
    else:
        path.unlink(missing_ok=True)


def _same(a: Path, b: Path) -> bool:
    try:
        x, y = os.lstat(a), os.lstat(b)
    except OSError:
        return False
    return (x.st_dev, x.st_ino) == (y.st_dev, y.st_ino)


def _restore(current: Path, backup: Path | None, keep, names=None) -> None:
    """Make ``current`` what ``backup`` holds (None: nothing), entry by entry; ``keep(path)`` spares new files."""
    device = os.stat(current).st_dev if current.is_dir() else None
    here = {e.name for e in os.scandir(current) if _visible(e.name)
            and e.stat(follow_symlinks=False).st_dev == device} if device is not None else set()  # not a mount
    saved = {e.name for e in os.scandir(backup)} if backup is not None and backup.is_dir() else set()
    if names is not None:
        here, saved = here & names, saved & names
    for name in sorted(here | saved):
        path, old = current / name, None if backup is None or name not in saved else backup / name
        if old is not None and old.is_dir() and not old.is_symlink() and path.is_dir() and not path.is_symlink():
            _restore(path, old, keep)
        elif old is not None and old.is_dir() and not old.is_symlink():
            if os.path.lexists(path):
                _remove(path)
            path.mkdir()
            _restore(path, old, keep)
        elif old is not None:
            if not _same(path, old):
                if path.is_dir() and not path.is_symlink():
                    _remove(path)
                restored = path.with_name(f".{path.name}.restore.tmp")
                restored.unlink(missing_ok=True)
                _link_tree(old, restored)  # a link, not a move: the snapshot stays whole until the end
                os.replace(restored, path)
        elif path.is_dir() and not path.is_symlink():
            if keep(path):
                continue  # a folder the error names (an engine's failed run)
            _restore(path, None, keep)
            with contextlib.suppress(OSError):
                path.rmdir()  # left when it holds a kept file or a checkpoint
        elif not keep(path):
            path.unlink(missing_ok=True)


class _Target:
    """One output: a folder (every visible entry), or a file and its ``.json`` sidecar in their folder."""

    def __init__(self, path, kind):
        self.path, self.kind = Path(path), kind
        self.folder = self.path if kind == FOLDER else self.path.parent
        self.names = None if kind == FOLDER else {self.path.name, self.path.name + ".json"}
        tag = "" if kind == FOLDER else f"-{self.path.name}"
        self.backup = self.folder / f"{PREFIX}{os.getpid()}{tag}"
        self.pattern = re.compile(re.escape(PREFIX) + r"(\d+)" + re.escape(tag) + "$")

    def recover(self, locked) -> None:
        """Roll back what a killed run left (its snapshot, whole until it is discarded), before this run's own."""
        for entry in os.scandir(self.folder):
            match = self.pattern.match(entry.name)
            if match and (locked or not _pid_alive(int(match.group(1)))):
                stale = self.folder / entry.name
                _restore(self.folder, stale, keep=lambda path: False, names=self.names)
                _discard(stale)
            elif entry.name.startswith(DISCARDED) and locked:
                shutil.rmtree(self.folder / entry.name, ignore_errors=True)  # a snapshot being dropped at a kill

    def snapshot(self) -> None:
        self.backup.mkdir()
        for entry in os.scandir(self.folder):
            if _visible(entry.name) and (self.names is None or entry.name in self.names):
                _link_tree(self.folder / entry.name, self.backup / entry.name)

    def rollback(self, keep) -> None:
        _restore(self.folder, self.backup, keep, self.names)
        _discard(self.backup)

    def commit(self) -> None:
        _discard(self.backup)


def _discard(backup: Path) -> None:
    """Drop a snapshot: renamed first (one atomic step, after which no run restores it), then removed."""
    if backup.is_dir():
        dropped = backup.with_name(DISCARDED + backup.name[len(PREFIX):])
        os.replace(backup, dropped)
        shutil.rmtree(dropped, ignore_errors=True)


def _pid_alive(pid) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:
        return True
    return True


def _mkdirs(folder: Path) -> list:
    """Create ``folder`` and missing parents; return those created, deepest first."""
    created = []
    for candidate in (folder, *folder.parents):
        if candidate.exists():
            break
        created.append(candidate)
    folder.mkdir(parents=True, exist_ok=True)
    return created


def check_outputs(folders=(), files=(), caches=()) -> list:
    """The checks of :func:`output_transaction` before it changes anything (the parameters are its own).

    Raises
    ------
    InputError
        An output that cannot be written (:func:`~morphopack.workflows.runtime.outputs.check_output`)
        or a folder of more than :data:`MAX_ENTRIES` files.
    """
    targets = [_Target(f, FOLDER) for f in list(folders) + [c for c, _ in caches]] + \
        [_Target(p, kind) for p, kind in files]
    for target in targets:
        check_output(target.path, target.kind)
        if target.kind == FOLDER and target.path.is_dir():
            _count(target.path)
    return targets


@contextlib.contextmanager
def output_transaction(folders=(), files=(), caches=(), command=None):
    """Check, lock and snapshot the outputs for the block; roll them back if it raises.

    Parameters
    ----------
    folders : sequence of Path
        Output folders (created, locked, snapshotted whole).
    files : sequence of (Path, kind)
        Output files (``kind`` "file", or "file or folder" for a folder of slices), snapshotted with
        their ``.json`` sidecar.
    caches : sequence of (Path, names)
        Output folders of a resumable command (a study): created, locked, snapshotted and rolled
        back like ``folders``, except their entries ``names`` (top-level names: a study's finished
        runs, its cached references, its settings file), which a failed or interrupted run keeps
        for the next one to reuse, as it keeps checkpoints.
    command : str, optional
        The command line recorded in the locks.
    """
    reusable = {Path(folder).absolute(): set(names) for folder, names in caches}
    targets = check_outputs(folders, files, caches)
    created = []
    with contextlib.ExitStack() as stack:
        try:
            for target in targets:
                if target.kind == FOLDER:
                    created += _mkdirs(target.folder)
                    stack.enter_context(lock.hold(target.folder, command))
                target.recover(locked=target.kind == FOLDER)
                target.snapshot()
            with collecting() as pending:
                yield
        except BaseException as error:
            message = str(error)

            def keep(path):
                """A file the error names, or a cache's reusable entry (or inside one)."""
                if str(path) in message or os.path.abspath(path) in message:
                    return True
                path = Path(path).absolute()
                return any(folder in path.parents and path.relative_to(folder).parts[0] in names
                           for folder, names in reusable.items())
            for target in reversed(targets):
                if target.backup.is_dir():
                    target.rollback(keep)
            stack.close()  # release the locks
            for folder in created:
                with contextlib.suppress(OSError):
                    folder.rmdir()  # kept when a checkpoint (or a named log) remains
            raise
        for target in targets:
            target.commit()
    for action in pending:
        action()
