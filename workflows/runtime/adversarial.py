"""Adversarial command lines: hypothesis strategies drawn from each command's parser, and the property they must keep.

:func:`command_lines` walks the parser of every command (sub-studies
included) and draws, for each option, a value of its kind: one of its
choices or a word that is none; integers and floats including the extremes
(0, −1, 10⁻³²⁰, 10³⁰⁸, 1e999, NaN, ±inf, 2⁶³); file names that exist, are
folders, run through a file, are missing, 300 bytes long or in other
scripts; free text for the specification strings. A case is a valid base
command line for the command, then up to five of those options on top
(argparse keeps the last of a repeated option). Options that set the
amount of work (sweeps, cells, steps, ...) draw from small and absurd values
only, so that a clean run takes seconds: a legitimately long run is not a
hang (options that only set a run's duration, such as ``--sweeps``, stop
short of 10⁹, a valid run of hours).

:func:`run_case` runs one case in-process in a folder of inputs made by
:func:`make_inputs` and classifies it (:class:`Outcome`):

* ``clean``: exit status 0 or 2 (``verify`` 1 for an overlap), at most one
  error line on stderr (warnings aside), no traceback, no temporary, lock or
  snapshot left anywhere and, after a failure, every file as it was and no
  new one (checkpoints aside, and what the error line says it kept inside
  the output: a failed engine run's folder, a study's finished work);
* ``internal``: exit status 1 or an ``internal error`` line;
* ``messy``: more than one error line, a traceback, or another status;
* ``partial``: leftovers (temporaries, locks, snapshots; after a failure a
  new or changed file);
* ``hang``: longer than the time limit (the caller's alarm, or the
  campaign's watchdog; ``crash`` when the process dies).

Commands that start a DEM engine or a study (``compact``, ``study``) run
through :func:`~morphopack.workflows.cli.check_command`: the real parsing,
output checks and settings validation those commands make before they
launch anything (the same functions, nothing replaced), status 0 where the
engine would start; everything else runs whole through ``main``. With
``launch=True`` they too run whole: LIGGGHTS or YADE and the studies'
Monte Carlo for real (a campaign of its own, ``benchmarks/adversarial.py
--launch``: a case then takes seconds to minutes).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import re
import signal
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from hypothesis import strategies as st

from morphopack.analysis.atomic import atomic_write
from morphopack.analysis.formats import write_packing
from morphopack.analysis.images import VoxelImage, write_image
from morphopack.packing.lattice import fcc_packing
from morphopack.workflows.cli import build_parser, check_command, main
from morphopack.workflows.runtime.checkpoint import is_checkpoint_name

#: A valid command line of each command, run from the folder of :func:`make_inputs`.
BASE = {
    "generate": ["generate", "-p", "0.3", "-k", "2", "--sweeps", "5", "--no-progress", "-o", "out"],
    "verify": ["verify", "packing.txt"],
    "convert": ["convert", "packing.txt", "out.npz"],
    "measure": ["measure", "packing.txt", "--two-point", "-o", "out"],
    "image2spheres": ["image2spheres", "image.tif", "-o", "out"],
    "voxelize": ["voxelize", "packing.txt", "--voxel-size", "0.5", "-o", "out.tif"],
    "reconstruct": ["reconstruct", "--reference", "packing.txt", "--steps", "50", "--mc-sweeps", "2", "--no-report",
                    "--no-progress", "-o", "out"],
    "run": ["run", "scene.toml", "--no-progress"],
    "compact": ["compact", "--packing", "packing.txt", "-o", "out"],
    "study convergence": ["study", "convergence", "--densities", "0.3", "--cells", "4", "--sweeps", "5",
                          "--no-progress", "-o", "out"],
    "study pressure": ["study", "pressure", "--densities", "0.3", "--cells", "2", "-o", "out"],
}
NUMBERS = ["0", "-1", "1", "2", "0.5", "-0", "1e-320", "1e-300", "1e308", "1e999", "-1e999", "nan", "inf", "-inf",
           "9223372036854775808", "abc", "", " ", "1,2", "0x10", "1_0"]
PATHS = ["packing.txt", "image.tif", "scene.toml", "notes.txt", "folder", "folder/new", "packing.txt/sub",
         "missing.txt", "out", "out.tif", "out.npz", "out.raw", "out.vti", "a" * 300, "é✓ü.txt", "", ".", "/",
         "/dev/null", "/proc/version"]
TEXTS = ["4x4x8@2", "2x2x4@1,2x2x8@1", "x,y,z", "iso", "1:1:0", "box", "ball", "1,1,1", "0,0,0,5,5,5", "auto",
         "garbage", "x", "w", "-1", "1e999", "nan", "otsu", "uint8", "float32", "complex64", "0.3,0.4", "0.2,0.25,...,0.3"]
#: Options that set the amount of work: small and absurd values only.
WORK = {"sweeps", "cells", "n", "steps", "mc_sweeps", "tune_sweeps", "seeds", "reference_seeds", "reference_samples",
        "reference_equilibration", "reference_spacing", "samples", "equilibration", "spacing", "rsa_attempts",
        "track_every", "track_per_decade", "repeats", "jobs", "np", "max_chunks", "compact_steps", "relax_steps",
        "chunk", "rdf_bins", "neighbours", "steps_per_call", "sweeps_per_call", "blocks_per_seed", "pour", "show"}
WORK_VALUES = ["0", "1", "2", "3", "-1", "0.5", "nan", "inf", "1e999", "1e-320", "1000000000", "abc"]
#: Work options that only set how long a run lasts (1e9 sweeps is a valid run of hours, with its progress bar
#: and checkpoints, not a hang): their values stop short of 1e9.
DURATION = {"sweeps", "steps", "mc_sweeps", "tune_sweeps", "rsa_attempts", "equilibration", "samples", "spacing",
            "compact_steps", "relax_steps", "repeats"}
PATH_DESTS = {"output", "packing", "image", "reference", "start", "labels", "compare", "resume", "input", "scene",
              "radii_from", "mask", "radii"}
_LEFTOVER = re.compile(r"^\.(.+\.tmp.*|previous-\d+.*|discarded-\d+.*|morphopack\.lock|morphopack-probe-.*)$")


def make_inputs(folder) -> None:
    """The inputs every case may name: a packing, an image, a scene, a text file and a folder."""
    folder = Path(folder)
    write_packing(fcc_packing(0.3, 2), folder / "packing.txt")
    grey = np.zeros((10, 10, 10), np.uint8)
    grey[2:5, 2:5, 2:5] = grey[6:9, 6:9, 6:9] = 200  # two grains
    write_image(VoxelImage(grey, 0.5, (0.0, 0.0, 0.0)), folder / "image.tif")
    texts = {"scene.toml": f'[scene]\noutput = "{folder / "scene_out"}"\nsteps = ["verify"]\n'
                           '[verify]\npacking = "../packing.txt"\n', "notes.txt": "not a packing\n"}
    for name, text in texts.items():
        with atomic_write(folder / name) as handle:
            handle.write(text)
    (folder / "folder").mkdir()


# ---------------------------------------------------------------------- strategies
def _commands(parser):
    """{name: parser} of every command, sub-studies as ``study <name>``."""
    found = {}
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                inner = _commands(sub)
                found.update({f"{name} {k}": v for k, v in inner.items()} if inner else {name: sub})
    return found


def _values(action):
    """A strategy of command-line words for the option ``action``: about half plausible, half adversarial."""
    odd = _odd_values(action)
    plausible = [str(action.default)] if action.default is not None and not isinstance(action.default, bool) else []
    if action.choices is None and action.type not in (None, str, Path) and action.dest not in PATH_DESTS:
        plausible += ["1", "2", "0.3", "0.1"]
    return st.one_of(st.sampled_from(plausible), odd) if plausible else odd


def _odd_values(action):
    """Command-line words of the option's kind, at and beyond its edges (see the module docstring)."""
    if action.choices is not None:
        return st.one_of(st.sampled_from([str(c) for c in action.choices]), st.sampled_from(["", "none", "X"]))
    if action.dest in DURATION:
        return st.sampled_from([value for value in WORK_VALUES if value != "1000000000"])
    if action.dest in WORK:
        return st.sampled_from(WORK_VALUES)
    if action.type is Path or action.dest in PATH_DESTS:
        return st.sampled_from(PATHS)
    if action.type is int or getattr(action.type, "__name__", "") == "seed":
        return st.one_of(st.integers(-5, 20).map(str), st.sampled_from(NUMBERS))
    if action.type is not None and getattr(action.type, "__name__", "") in ("float", "positive", "non_negative"):
        return st.one_of(st.floats(allow_nan=True, allow_infinity=True).map(repr), st.sampled_from(NUMBERS))
    return st.one_of(st.sampled_from(TEXTS + NUMBERS), st.text(max_size=12))


def _option(action):
    """A strategy of the words that give ``action`` on a command line (flag alone, or flag and value)."""
    if isinstance(action, argparse.BooleanOptionalAction):
        return st.sampled_from([[s] for s in action.option_strings])
    flag = st.sampled_from(action.option_strings)
    if action.nargs == 0:
        return flag.map(lambda f: [f])
    return st.tuples(flag, _values(action)).map(lambda pair: [f"{pair[0]}={pair[1]}" if pair[1].startswith("-")
                                                                 else pair[0], *([] if pair[1].startswith("-")
                                                                                 else [pair[1]])])


@st.composite
def command_lines(draw, commands=None, most=5):
    """An argv: one command's valid base line (sometimes a positional replaced) and up to ``most`` drawn options."""
    parsers = _commands(build_parser())
    name = draw(st.sampled_from(sorted(commands or BASE)))
    argv = list(BASE[name])
    parser = parsers[name]
    positionals = [a for a in parser._actions if not a.option_strings and not isinstance(a, argparse._SubParsersAction)]
    if positionals and draw(st.booleans()):
        target = draw(st.sampled_from(positionals))
        words = [w for w in argv[len(name.split()):] if not w.startswith("-")]
        index = [a.dest for a in positionals].index(target.dest)
        if index < len(words):
            argv[argv.index(words[index])] = draw(_values(target))
    options = [a for a in parser._actions if a.option_strings and not isinstance(a, argparse._HelpAction)]
    for action in draw(st.lists(st.sampled_from(options), max_size=most)):
        argv += draw(_option(action))
    return argv


# ---------------------------------------------------------------------- one case
@dataclass
class Outcome:
    """How one case ended: ``kind`` (clean, internal, messy, partial, hang), exit status, stderr, what was wrong."""

    kind: str
    status: object
    stderr: list = field(default_factory=list)
    detail: str = ""


class Hang(BaseException):
    """Raised by the alarm when a case runs past its time limit (BaseException: the CLI does not catch it)."""


def _alarm(signum, frame):
    raise Hang


def _snapshot(folder: Path) -> dict:
    return {str(p.relative_to(folder)): (p.read_bytes() if p.is_file() else None)
            for p in sorted(folder.rglob("*")) if not p.is_symlink()}


#: Commands checked up to the launch of their engine or study (:func:`~morphopack.workflows.cli.check_command`).
LAUNCHING = {"compact", "study"}


def run_case(argv, folder, limit=None, launch=False) -> Outcome:
    """Run ``main(argv)`` with ``folder`` as the working folder and classify the result (module docstring).

    ``launch``: also run the engines and studies of :data:`LAUNCHING` (else checked up to their launch).
    """
    folder = Path(folder)
    before = _snapshot(folder)
    err, out = io.StringIO(), io.StringIO()
    here = os.getcwd()
    previous = signal.signal(signal.SIGALRM, _alarm) if limit else None
    try:
        os.chdir(folder)
        if limit:
            signal.alarm(int(limit))
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
            try:
                status = check_command(argv) if argv[0] in LAUNCHING and not launch else main(argv)
            except SystemExit as exit_:  # argparse
                status = exit_.code
    except Hang:
        return Outcome("hang", None, err.getvalue().splitlines(), f"over {limit} s")
    finally:
        if limit:
            signal.alarm(0)
            signal.signal(signal.SIGALRM, previous)
        os.chdir(here)
    return classify(argv, status, err.getvalue().strip().splitlines(), out.getvalue(), before, _snapshot(folder))


def _named(name, text) -> bool:
    """A new path the error names: it, or a folder above it inside the output (below the case folder's top level).

    What a failed command keeps on purpose and says where: a failed engine
    run's folder (``out/liggghts.failed``), a study's finished work.
    """
    parts = Path(name).parts
    return any("/".join(parts[:k]) in text for k in range(2, len(parts) + 1))


def classify(argv, status, lines, stdout, before, after) -> Outcome:
    """The outcome of a finished case from its status, stderr, stdout and the folder before and after."""
    text = "\n".join(lines)
    errors = [line for line in lines if not line.startswith("morphopack: warning:")]
    if status == 1 and argv[0] == "verify" and "overlapping pairs" in stdout and not errors:
        status = 0
    if "internal error" in text or status == 1:
        return Outcome("internal", status, lines, errors[-1] if errors else "")
    if status not in (0, 2) or "Traceback" in text or len(errors) > 1 or (status == 2 and not errors):
        return Outcome("messy", status, lines, f"status {status}, {len(errors)} error lines")
    leftovers = [name for name in after if _LEFTOVER.match(Path(name).name)]
    changed = [name for name, data in before.items() if after.get(name, b"gone") != data]
    fresh = [name for name in after if name not in before]
    kept = {name for name in fresh if is_checkpoint_name(Path(name).name) or _named(name, text)}
    new = [name for name in fresh if name not in kept
           and not (after[name] is None and any(k.startswith(name + "/") for k in kept))]
    if leftovers or (status == 2 and (changed or new)):
        return Outcome("partial", status, lines, f"left {leftovers} changed {changed} new {new}")
    return Outcome("clean", status, lines)
