"""A run's state as JSON plus arrays, and back, with nothing in the file able to run code.

Checkpoints hold engines (:class:`~morphopack.packing.montecarlo.MonteCarlo`,
the annealing's arrays, window counts, packings) and their random generators.
:func:`encode` turns such a state into a JSON tree and a dict of numpy arrays
(saved with ``numpy.savez``, read back with ``allow_pickle=False``);
:func:`decode` rebuilds it. The tree has a closed grammar:

* JSON scalars, lists, ``{"$dict": {...}}`` (string keys), ``{"$tuple": [...]}``,
  ``{"$float": "nan" | "inf" | "-inf"}``, ``{"$scalar": [dtype, value]}`` (numpy
  scalars), ``{"$path": "..."}``;
* ``{"$array": name, "writeable": bool}``: an array of bools, integers or
  floats (never objects), kept bit for bit;
* ``{"$rng": {...}}``: a ``numpy.random.Generator`` over PCG64, its
  bit-generator state (two 128-bit integers and the buffered word) restored
  exactly, so the random stream continues where it stopped;
* ``{"$object": name, "fields": {...}}``: an instance of one of the classes
  of :data:`CLASSES` only, rebuilt without calling anything of the file's
  choosing (``object.__new__``, then the class's own ``__setstate__`` or its
  ``__dict__``).

Anything else — an unknown tag or class, a missing or extra attribute, an
attribute of another kind (an array where the class has a number, another
dtype or dimension: the classes' schema, :func:`schema`), a missing array —
is refused with :class:`CorruptState`, one line. Shapes and ranges the
classes' own checks rely on are checked before an object is rebuilt, and the
consistency of the whole state afterwards
(:mod:`~morphopack.workflows.runtime.state_checks`).
"""

from __future__ import annotations

import importlib
import math
from dataclasses import fields, is_dataclass
from pathlib import Path, PurePath

import numpy as np

from morphopack.analysis.histograms import WindowCounts, local_number_histograms
from morphopack.packing.lattice import fcc_packing
from morphopack.packing.montecarlo import MonteCarlo
from morphopack.workflows.runtime.state_checks import check_fields

#: Classes a state may hold: name in the file -> (module, attribute).
CLASSES = {
    "Packing": ("morphopack.packing.model", "Packing"),
    "MonteCarlo": ("morphopack.packing.montecarlo", "MonteCarlo"),
    "WindowCounts": ("morphopack.analysis.histograms", "WindowCounts"),
    "WindowSpec": ("morphopack.analysis.histograms", "WindowSpec"),
    "Domain": ("morphopack.analysis.histograms", "Domain"),
    "Grid": ("morphopack.analysis.histograms", "_Grid"),
    "Reference": ("morphopack.workflows.pipelines.reference", "Reference"),
    "TargetHistogram": ("morphopack.workflows.pipelines.reference", "TargetHistogram"),
    "TargetHistograms": ("morphopack.workflows.pipelines.reference", "TargetHistograms"),
    "Container": ("morphopack.packing.container", "Container"),
    "VoxelImage": ("morphopack.analysis.images", "VoxelImage"),
}
_DTYPE_KINDS = "biuf"
_RNG_KEYS = {"bit_generator", "state", "has_uint32", "uinteger"}


class CorruptState(ValueError):
    """The file's state does not follow the grammar or a class's schema (the message says where)."""


def _class(name):
    module, attribute = CLASSES[name]
    return getattr(importlib.import_module(module), attribute)


def _name_of(value):
    for name, (module, attribute) in CLASSES.items():
        if type(value).__module__ == module and type(value).__qualname__ == attribute:
            return name
    return None


# ---------------------------------------------------------------------- encode
def encode(state):
    """(JSON tree, {name: ndarray}) of ``state``; TypeError for a value outside the grammar (a bug)."""
    arrays = {}

    def enc(value):
        if value is None or isinstance(value, (bool, str)):
            return value
        if isinstance(value, np.generic):
            if value.dtype.kind not in _DTYPE_KINDS:
                raise TypeError(f"cannot store a numpy {value.dtype} scalar")
            return {"$scalar": [value.dtype.str, enc(value.item())]}
        if isinstance(value, int):
            return value
        if isinstance(value, float):
            return value if math.isfinite(value) else {"$float": repr(value)}
        if isinstance(value, np.ndarray):
            if value.dtype.kind not in _DTYPE_KINDS:
                raise TypeError(f"cannot store an array of {value.dtype}")
            name = f"a{len(arrays)}"
            arrays[name] = value
            return {"$array": name, "writeable": bool(value.flags.writeable)}
        if isinstance(value, np.random.Generator):
            return {"$rng": value.bit_generator.state}
        if isinstance(value, PurePath):
            return {"$path": str(value)}
        if isinstance(value, tuple):
            return {"$tuple": [enc(v) for v in value]}
        if isinstance(value, list):
            return [enc(v) for v in value]
        if isinstance(value, dict):
            if not all(isinstance(k, str) for k in value):
                raise TypeError("cannot store a dict with keys other than strings")
            return {"$dict": {k: enc(v) for k, v in value.items()}}
        name = _name_of(value)
        if name is None:
            raise TypeError(f"cannot store a {type(value).__qualname__} in a checkpoint")
        return {"$object": name, "fields": {k: enc(v) for k, v in _attributes(value).items()}}

    return enc(state), arrays


def _attributes(value) -> dict:
    if is_dataclass(value):
        return {f.name: getattr(value, f.name) for f in fields(value)}
    return dict(vars(value))


# ---------------------------------------------------------------------- decode
def decode(tree, arrays):
    """The state of :func:`encode`'s ``(tree, arrays)``; CorruptState naming the first offending place."""

    def dec(node, where):
        if node is None or isinstance(node, (bool, int, float, str)):
            return node
        if isinstance(node, list):
            return [dec(v, f"{where}[{k}]") for k, v in enumerate(node)]
        if not isinstance(node, dict) or len(node) not in (1, 2):
            raise CorruptState(f"{where}: not a state node")
        tag = next(iter(node))
        body = node[tag]
        if tag == "$dict" and isinstance(body, dict):
            return {k: dec(v, f"{where}.{k}") for k, v in body.items()}
        if tag == "$tuple" and isinstance(body, list):
            return tuple(dec(v, f"{where}[{k}]") for k, v in enumerate(body))
        if tag == "$float" and body in ("nan", "inf", "-inf"):
            return float(body)
        if tag == "$path" and isinstance(body, str):
            return Path(body)
        if tag == "$scalar":
            return _scalar(body, where)
        if tag == "$array":
            return _array(node, arrays, where)
        if tag == "$rng":
            return _generator(body, where)
        if tag == "$object" and body in CLASSES and isinstance(node.get("fields"), dict):
            values = {k: dec(v, f"{where}.{k}") for k, v in node["fields"].items()}
            return _instance(body, values, where)
        raise CorruptState(f"{where}: unknown node {tag!r}")

    return dec(tree, "state")


def _scalar(body, where):
    if not (isinstance(body, list) and len(body) == 2 and isinstance(body[0], str)):
        raise CorruptState(f"{where}: bad numpy scalar")
    try:
        dtype = np.dtype(body[0])
    except TypeError:
        raise CorruptState(f"{where}: bad numpy scalar type {body[0]!r}") from None
    value = float(body[1]["$float"]) if isinstance(body[1], dict) and "$float" in body[1] else body[1]
    if dtype.kind not in _DTYPE_KINDS or not isinstance(value, (bool, int, float)):
        raise CorruptState(f"{where}: bad numpy scalar")
    return dtype.type(value)


def _array(node, arrays, where):
    name, writeable = node["$array"], node.get("writeable", True)
    if not isinstance(name, str) or name not in arrays or not isinstance(writeable, bool):
        raise CorruptState(f"{where}: missing array {name!r}")
    array = arrays[name]
    if array.dtype.kind not in _DTYPE_KINDS:
        raise CorruptState(f"{where}: array of {array.dtype}")
    array = np.array(array)  # own, writable memory
    array.setflags(write=writeable)
    return array


def _generator(state, where):
    if not (isinstance(state, dict) and set(state) == _RNG_KEYS and state["bit_generator"] == "PCG64"
            and isinstance(state["state"], dict) and set(state["state"]) == {"state", "inc"}
            and all(isinstance(v, int) and not isinstance(v, bool) for v in state["state"].values())):
        raise CorruptState(f"{where}: not the state of a PCG64 generator")
    generator = np.random.Generator(np.random.PCG64())
    try:
        generator.bit_generator.state = state
    except (TypeError, ValueError, OverflowError) as error:
        raise CorruptState(f"{where}: bad PCG64 state ({error})") from None
    return generator


def _instance(name, values, where):
    cls = _class(name)
    check_schema(name, values, where)
    check_fields(name, values, where)
    instance = object.__new__(cls)
    if hasattr(cls, "__setstate__") and not is_dataclass(cls):
        instance.__setstate__(values)
    else:
        instance.__dict__.update(values)
    return instance


# ---------------------------------------------------------------------- schema
def _kind(value):
    """What a value is, for the schema: ("array", dtype, ndim), a class name or a Python type name."""
    if isinstance(value, np.ndarray):
        return ("array", value.dtype.str, value.ndim)
    if isinstance(value, np.random.Generator):
        return "rng"
    name = _name_of(value)
    if name is not None:
        return name
    if isinstance(value, bool):
        return "bool"
    if isinstance(value, (int, float, np.generic)):
        return "number"
    return type(value).__name__


def _templates(name) -> list:
    """Small live instances of a non-dataclass class, made by this very code (their attributes are the schema)."""
    packing = fcc_packing(0.3, 1)
    if name == "MonteCarlo":
        return [MonteCarlo(packing, move=move) for move in ("metropolis", "event-chain")]
    if name == "WindowCounts":
        plain, targeted = WindowCounts(packing, "1x1x2@1"), WindowCounts(packing, "1x1x2@1")
        targeted.set_reference(local_number_histograms(packing, "1x1x2@1"))
        return [plain, targeted]
    return []


_SCHEMAS: dict = {}


def schema(name):
    """(required attributes, {attribute: allowed kinds}) of class ``name`` (dataclass fields, or its templates)."""
    if name not in _SCHEMAS:
        cls = _class(name)
        if is_dataclass(cls):
            names = {f.name for f in fields(cls)}
            _SCHEMAS[name] = (names, {n: None for n in names})
        else:
            templates = [vars(t) for t in _templates(name)]
            required = set.intersection(*(set(t) for t in templates))
            kinds = {}
            for attributes in templates:
                for key, value in attributes.items():
                    kinds.setdefault(key, set()).add(_kind(value))
            _SCHEMAS[name] = (required, kinds)
    return _SCHEMAS[name]


def check_schema(name, values, where) -> None:
    """CorruptState if the attributes ``values`` of a ``name`` do not match the class's schema."""
    required, kinds = schema(name)
    missing, extra = required - set(values), set(values) - set(kinds)
    if missing or extra:
        raise CorruptState(f"{where}: a {name} with missing {sorted(missing)} or unknown {sorted(extra)} attributes")
    for key, value in values.items():
        allowed = kinds[key]
        if allowed is not None and value is not None and "NoneType" not in allowed and _kind(value) not in allowed:
            raise CorruptState(f"{where}.{key}: a {name} holds {sorted(map(str, allowed))} there, not {_kind(value)}")
