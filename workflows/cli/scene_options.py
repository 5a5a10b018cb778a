"""Type checks of scene-file options, before any step runs.

A scene table passes TOML values straight to a step (a settings dataclass or
the ``argparse`` namespace of a command), so a wrong type — ``hmax = "abc"``,
``cells = [2]``, ``region = 3`` — would fail deep inside the step. Here each
option is checked against what the step declares:

* dataclass settings (``generate``, ``compact``, ``reconstruct``, ``study``):
  the field annotation (``float``, ``int``, ``str``, ``bool``, ``list``,
  ``dict``, ``X | None``); ``float`` accepts integers, ``int`` only integers,
  never booleans;
* command-line steps (``measure``, ``voxelize``, ``image2spheres``): the
  option of the command's parser, whose ``type`` function and ``choices``
  are applied to the value exactly as on the command line; flags need
  booleans, paths and other text options strings;
* the small built-in steps (``verify``, ``slice``, ``histograms``): a table here.

A mismatch is an :class:`~packing.errors.InputError`
``<scene>: [step] key: expected ..., got ...``.
"""

from __future__ import annotations

import argparse
import importlib
import math
from pathlib import Path

from morphopack.packing.errors import InputError
from morphopack.workflows.pipelines.options import flat_annotations

_NAMES = {"float": (int, float), "int": (int,), "str": (str,), "bool": (bool,), "list": (list, tuple),
          "dict": (dict,), "tuple": (list, tuple), "None": (type(None),)}
#: steps whose options are the fields of a settings dataclass: step -> (module, class)
DATACLASS_STEPS = {"generate": ("morphopack.workflows.pipelines.generate", "GenerateSettings"),
                   "compact": ("morphopack.workflows.pipelines.compact", "CompactSettings"),
                   "reconstruct": ("morphopack.workflows.pipelines.reconstruct", "ReconstructSettings"),
                   "study": ("morphopack.workflows.studies.convergence", "ConvergenceStudySettings")}
#: steps whose options are the dests of a command's parser: step -> module with ``parser()``
PARSER_STEPS = {"measure": "morphopack.workflows.cli.measure", "voxelize": "morphopack.workflows.cli.voxelize",
                "image2spheres": "morphopack.workflows.cli.image2spheres"}
#: keys of those steps that name files (strings) or take lists, handled by the step itself
PATH_KEYS = {"packing", "output", "image", "compare", "labels", "picture", "reference", "radii_from", "start"}


def _strings(value):
    ok = isinstance(value, str) and value.strip() or (isinstance(value, list) and value
                                                      and all(isinstance(v, str) and v.strip() for v in value))
    return None if ok else f"expected a non-empty string or list of strings, got {value!r}"


def _numbers(count=None, integers=False, text=False, none=False):
    def check(value):
        if value is None and none or isinstance(value, str) and text:
            return None
        kinds = (int,) if integers else (int, float)
        good = isinstance(value, list) and all(isinstance(v, kinds) and not isinstance(v, bool) for v in value)
        if good and (count is None or len(value) == count) and value:
            return None
        what = f"{count} " if count else ""
        return f"expected a list of {what}{'integers' if integers else 'numbers'}, got {value!r}"
    return check


def _tables(value):
    ok = isinstance(value, list) and all(isinstance(v, dict) for v in value)
    return None if ok else f"expected a list of tables, got {value!r}"


#: options given as lists (or tables), converted by the step itself: (step, key) -> check
LIST_KEYS = {("measure", "directions"): _strings, ("image2spheres", "raw_shape"): _numbers(3, integers=True),
             ("voxelize", "levels"): _numbers(2), ("study", "densities"): _numbers(text=True),
             ("study", "move"): _strings, ("study", "moves"): _strings, ("histograms", "orientations"): _strings,
             ("reconstruct", "region"): _numbers(6, text=True, none=True), ("reconstruct", "runs"): _tables,
             ("reconstruct", "aggregates"): lambda v: None if isinstance(v, dict) else f"expected a table, got {v!r}"}
SMALL_STEPS = {
    "verify": {"packing": "str"},
    "verdict": {"packing": "str", "move": "str", "seed": "int", "samples": "int"},
    "slice": {"packing": "str", "axis": "str", "position": "float | None", "picture": "str"},
    "histograms": {"windows": "str", "region": "str | list", "packing": "str", "output": "str"},
}


def check_options(scene, step, options) -> None:
    """Raise InputError if an option of ``[step]`` in the scene file ``scene`` has a wrong type or value."""
    for key, value in options.items():
        problem = _problem(step, key, value)
        if problem:
            raise InputError(f"{scene}: [{step}] {key}: {problem}")
    if step == "reconstruct":
        for k, run in enumerate(options.get("runs") or []):
            if not isinstance(run, dict):
                raise InputError(f"{scene}: [reconstruct] runs[{k}]: expected a table {{ output = ... }}, got {run!r}")
            for key, value in run.items():
                problem = None if key == "output" else _problem(step, key, value)
                if key == "output" and not isinstance(value, str):
                    problem = f"expected a folder name (string), got {value!r}"
                if problem:
                    raise InputError(f"{scene}: [reconstruct] runs[{k}].{key}: {problem}")


def _problem(step, key, value):
    if key in PATH_KEYS and not isinstance(value, str) and (step, key) not in LIST_KEYS:
        return f"expected a file or folder name (string), got {value!r}"
    if (step, key) in LIST_KEYS:
        return LIST_KEYS[step, key](value)
    if step in SMALL_STEPS:
        declared = SMALL_STEPS[step].get(key)
        return None if declared is None else _annotation_problem(declared, value)
    if step in DATACLASS_STEPS:
        module, name = DATACLASS_STEPS[step]
        fields = flat_annotations(getattr(importlib.import_module(module), name))
        return None if key not in fields else _annotation_problem(fields[key], value)
    if step in PARSER_STEPS:
        action = _actions(step).get(key)
        return None if action is None else _action_problem(action, value)
    return None


def _annotation_problem(annotation, value):
    """Problem of ``value`` for a type annotation string such as ``"float | None"`` (None if it fits)."""
    if not isinstance(annotation, str):
        annotation = getattr(annotation, "__name__", str(annotation))
    names = [part.strip() for part in annotation.split("|")]
    if any(n not in _NAMES for n in names):
        return None  # an annotation not understood here: left to the step
    if isinstance(value, bool) and "bool" not in names:
        return f"expected {_describe(names)}, got {value!r}"
    if any(isinstance(value, _NAMES[n]) for n in names):
        return None
    return f"expected {_describe(names)}, got {value!r}"


def _describe(names):
    words = {"float": "a number", "int": "an integer", "str": "a string", "bool": "true or false",
             "list": "a list", "tuple": "a list", "dict": "a table", "None": None}
    return " or ".join(w for w in (words[n] for n in names) if w)


def _actions(step) -> dict:
    parser = importlib.import_module(PARSER_STEPS[step]).parser()
    return {a.dest: a for a in parser._actions if a.dest != "help"}


def _action_problem(action, value):
    """Problem of ``value`` for a parser option: flags need booleans; others go through its type and choices."""
    if action.nargs == 0 or isinstance(action, argparse.BooleanOptionalAction):
        return None if isinstance(value, bool) else f"expected true or false, got {value!r}"
    if isinstance(value, (bool, list, tuple, dict)):
        return f"expected {'a string' if action.type in (None, str, Path) else 'a number'}, got {value!r}"
    if action.type in (None, str, Path):
        if not isinstance(value, str):
            return f"expected a string, got {value!r}"
    else:
        if isinstance(value, float) and not math.isfinite(value):
            text = repr(value)
        else:
            text = str(value)
        try:
            converted = action.type(text)
        except (argparse.ArgumentTypeError, ValueError, TypeError) as error:
            return f"{error} (got {value!r})"
        if isinstance(converted, (int, float)) and isinstance(value, str):
            return f"expected a number, not the string {value!r}"
        if isinstance(converted, (int, float)) and not isinstance(converted, bool) \
                and isinstance(value, float) and isinstance(converted, int) and value != converted:
            return f"expected an integer, got {value!r}"
        if isinstance(converted, tuple) and isinstance(value, str):
            return None
    if action.choices is not None and value not in action.choices:
        return f"expected one of {', '.join(map(str, action.choices))}, got {value!r}"
    return None
