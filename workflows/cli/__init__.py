"""The ``morphopack`` command line: one sub-command per module.

Each sub-command module provides ``HELP`` (one line), ``add_arguments(parser)``
and ``run(args) -> int``. A user error (:class:`packing.InputError`) is
printed as ``morphopack: error: <message>`` on one line with exit status 2.
"""

from __future__ import annotations

import argparse
import errno
import os
import re
import signal
import sys
import warnings
from pathlib import Path

from morphopack.packing.errors import InputError
from morphopack.workflows.runtime.checkpoint import is_checkpoint_name
from morphopack.workflows.runtime.interrupts import is_interrupt, signal_name, terminate_as_interrupt
from morphopack.workflows.runtime.outputs import ANY, FILE, check_distinct
from morphopack.workflows.runtime.transaction import check_outputs, output_transaction

from morphopack.workflows.cli import (compact, convert, generate, image2spheres, measure, reconstruct, scene, study,
                                      verify, voxelize)

COMMANDS = {"generate": generate, "verify": verify, "convert": convert, "run": scene, "measure": measure,
            "compact": compact, "image2spheres": image2spheres, "voxelize": voxelize, "reconstruct": reconstruct,
            "study": study}


#: A number or a comma-separated list of numbers whose first character is a minus sign (``-10,-10,-10,10,10,10``,
#: ``-0.5``, ``-1e-3,2``): a value, never an option, so ``--region -10,...`` works as ``--region=-10,...`` does.
NEGATIVE_NUMBERS = re.compile(r"^-(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?(?:,[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)*$")


class _Parser(argparse.ArgumentParser):
    """argparse with the project's one-line error convention, and values that begin with a minus sign."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = NEGATIVE_NUMBERS

    def error(self, message):
        self.exit(2, f"morphopack: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser (also used to render --help)."""
    parser = _Parser(
        prog="morphopack",
        description="Dense non-overlapping sphere structures: FCC implantation, random deletion, RSA, "
        "Monte Carlo random translations (embedded or as a YADE engine), checks and file conversion.",
    )
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser, metavar="COMMAND")
    for name, module in COMMANDS.items():
        command = sub.add_parser(
            name, help=module.HELP, description=module.HELP, formatter_class=argparse.ArgumentDefaultsHelpFormatter
        )
        module.add_arguments(command)
        command.set_defaults(handler=module.run)
    return parser


def main(argv=None) -> int:
    """Entry point of the ``morphopack`` console script.

    Exit status 0 on success, 2 on a user error (one line ``morphopack:
    error: ...``: a bad value, an unusable output path, a full disk, a
    request that does not fit in memory), 130 on Ctrl-C or SIGTERM (one
    line; the checkpoint is kept and named), 1 on an internal error (one
    line; ``MORPHOPACK_DEBUG=1`` shows the traceback), 141 (128 + SIGPIPE, no
    message, outputs left as they were) when the reader of the standard output
    goes away (``morphopack run --list | head -1``).

    A command's outputs are checked, locked and kept safe before it runs
    (:func:`~morphopack.workflows.runtime.transaction.output_transaction`):
    a command that fails leaves them as they were.
    """
    args = build_parser().parse_args(argv)
    folders, caches = [], []
    try:
        with terminate_as_interrupt(), warnings.catch_warnings():
            warnings.showwarning = _one_line_warning
            folders, files, caches = distinct_outputs(args)
            with output_transaction(folders, [(p, kind) for _, p, kind in files], caches=caches,
                                    command=" ".join(["morphopack", *(sys.argv[1:] if argv is None else argv)])):
                return int(args.handler(args) or 0)
    except BaseException as error:  # noqa: BLE001 - every ending gets one line and a defined status
        return _report(error, args, folders + [c for c, _ in caches])


def distinct_outputs(args):
    """(folders, files, caches) of :func:`command_outputs`, refused if two are one or one is an input."""
    folders, files, caches, inputs = command_outputs(args)
    check_distinct([("-o", f) for f in folders + [c for c, _ in caches]] + [(o, p) for o, p, _ in files], inputs)
    return folders, files, caches


def check_command(argv) -> int:
    """Run the checks of a command that starts a DEM engine or a study, and stop before it starts.

    For ``compact`` and ``study``: ``argv`` is parsed, its outputs checked
    (:func:`~morphopack.workflows.runtime.transaction.check_outputs`) and its
    settings validated by the very function the command calls before it
    launches anything (``check(args)`` of its module); nothing is written.
    Returns 0 when the command would start, else the status and one line of
    :func:`main`. Used by the fuzz tests, which cannot afford an engine run
    per case.
    """
    args = build_parser().parse_args(argv)
    try:
        with warnings.catch_warnings():
            warnings.showwarning = _one_line_warning
            folders, files, caches = distinct_outputs(args)
            check_outputs(folders, [(p, kind) for _, p, kind in files], caches)
            COMMANDS[args.command].check(args)
            return 0
    except BaseException as error:  # noqa: BLE001 - as main
        return _report(error, args, [])


#: errno values of a write that fails for a reason outside the program: a user error, not a bug.
DISK_FAULTS = {errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EFBIG, errno.EACCES, errno.EPERM, errno.EIO}


def _report(error, args, folders) -> int:
    """Print the one line of a failed command; return its exit status."""
    if isinstance(error, SystemExit):
        raise error
    if isinstance(error, BrokenPipeError):  # the reader of stdout left (``| head -1``): stop quietly, as SIGPIPE does
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # nothing more to flush at exit
        return 128 + signal.SIGPIPE
    if is_interrupt(error):
        print(f"morphopack: interrupted by {signal_name()}: {_interrupted(args, folders)}", file=sys.stderr)
        return 130
    if isinstance(error, InputError):
        print(f"morphopack: error: {_one_line(error)}", file=sys.stderr)
        return 2
    if isinstance(error, MemoryError):
        print("morphopack: error: out of memory: the request is too large for this machine (reduce its size)",
              file=sys.stderr)
        return 2
    if isinstance(error, OSError) and (error.filename is not None or error.errno in DISK_FAULTS):
        where = f"{error.filename}: " if error.filename is not None else ""
        print(f"morphopack: error: {where}{error.strerror or _one_line(error)}", file=sys.stderr)
        return 2
    if not isinstance(error, Exception):
        raise error
    if os.environ.get("MORPHOPACK_DEBUG"):
        raise error
    print(f"morphopack: internal error: {type(error).__name__}: {_one_line(error) or 'no message'} (a bug: please "
          f"report it; MORPHOPACK_DEBUG=1 shows the traceback)", file=sys.stderr)
    return 1


def _one_line(error) -> str:
    return " ".join(str(error).split())


def _interrupted(args, folders) -> str:
    """What an interrupt left: the outputs as they were, and how to continue from a checkpoint."""
    kept = [f for f in folders if any(is_checkpoint_name(p.name) for p in _files(Path(f)))
            or args.command == "study" and (Path(f) / study.SETTINGS_FILE).is_file()]
    if not kept:
        return "outputs left as they were (nothing to continue from)"
    if args.command == "run":
        return f"outputs left as they were; continue with `morphopack run {args.scene}`"
    if args.command == "study":
        return (f"outputs left as they were but for the finished runs; continue with `morphopack study {args.study} "
                f"--resume {kept[0]}`")
    if getattr(args, "resume", False) is not False:
        return f"outputs left as they were; continue with `morphopack {args.command} --resume {kept[0]}`"
    return "outputs left as they were"


def _files(folder: Path):
    return folder.rglob("*") if folder.is_dir() else ()


def command_outputs(args):
    """(folders, files, caches, inputs) of a parsed command line.

    ``folders``: output folders (locked, rolled back on failure); ``files``:
    (option, path, kind) output files; ``caches``: (folder, names) of a
    study, locked and rolled back but for its entries ``names``, the
    finished work the next call reuses; ``inputs``: (name, path) that no
    output may overwrite.
    """
    command = args.command
    folder = getattr(args, "resume", None) or getattr(args, "output", None)
    if getattr(args, "resume", None) is not None and not Path(args.resume).is_dir():
        folder = None  # nothing to resume: the command says so
    if command in ("generate", "reconstruct", "measure", "image2spheres", "compact"):
        inputs = [(name, getattr(args, key, None)) for name, key in
                  (("PACKING", "packing"), ("IMAGE", "image"), ("--compare", "compare"), ("--start", "start"),
                   ("--reference", "reference"))]
        return ([folder] if folder is not None else []), [], [], inputs
    if command == "study":
        return [], [], ([(folder, study.KEPT_ON_FAILURE[args.study])] if folder is not None else []), []
    if command == "voxelize":
        return [], [("-o", args.output, ANY), ("--labels", args.labels, FILE)] if args.labels else \
            [("-o", args.output, ANY)], [], [("PACKING", args.packing)]
    if command == "convert":
        return [], [("OUT", Path(args.output), FILE)], [], [("IN", args.input)]
    if command == "run" and args.scene is not None and not args.list:
        folder = scene.output_folder(scene.scene_path(args.scene))
        return ([folder] if folder is not None else []), [], [], []
    return [], [], [], []


def _one_line_warning(message, category, filename, lineno, file=None, line=None):
    """Library warnings (e.g. numpy's RuntimeWarning) as one line ``morphopack: warning: ...`` on stderr."""
    print(f"morphopack: warning: {category.__name__}: {' '.join(str(message).split())} "
          f"({os.path.basename(filename)}:{lineno})", file=sys.stderr if file is None else file)


if __name__ == "__main__":
    sys.exit(main())
