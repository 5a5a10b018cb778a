# -*- encoding=utf-8 -*-
"""Pieces shared by every YADE script (mc_translations.py, annealing.py, and dem_common.py for the DEM ones).

Imported by the scripts from their own folder, which they put first on
``sys.path``; it needs a running YADE (``from yade import *``). It imports
no morphopack module at load time, so that :func:`morphopack_imports` can
guard the scripts' own imports of ``packing`` and ``analysis``.

Coordinates: YADE coordinates are packing coordinates − lo, so that the box
is [0, L) (periodic ``O.cell``) or [0, L] between six walls.
"""

import contextlib
import json
import os
import re
import time

import numpy as np

from yade import *  # noqa: F401,F403  (O)
from yade.minieigenHP import Vector3
from yade import utils


@contextlib.contextmanager
def morphopack_imports(batch_hint=False):
    """Turn an ImportError of the block into one that says how to run YADE with the project's interpreter.

    ``batch_hint`` adds the yade-batch form of the command to the message.
    """
    try:
        yield
    except ImportError as error:
        hint = (", or yade-batch --executable \"$PWD/.venv/bin/python /usr/bin/yade\" <table> <script>"
                if batch_hint else "")
        raise ImportError(
            f"cannot import morphopack ({error}); run YADE with the project's interpreter: "
            ".venv/bin/python /usr/bin/yade -nx <script>" + hint
        ) from None


def output_base(out_dir):
    """(tags, name, base path) of the outputs, from O.tags (a table line's 'description', else 'id').

    ``tags`` is O.tags without the pickled entries, ``name`` the description
    (or id) with every character outside ``[\\w.,=+-]`` replaced by '_', and
    ``base`` = out_dir/name; the folder ``out_dir`` is created.
    """
    tags = {key: O.tags[key] for key in O.tags.keys() if not key.startswith('pickled')}
    name = re.sub(r'[^\w.,=+-]', '_', tags['description'] if 'description' in tags else tags['id'])
    os.makedirs(out_dir, exist_ok=True)
    return tags, name, os.path.join(out_dir, name)


def check_uniform_periodicity(packing, prefix=''):
    """Raise InputError if ``packing`` is periodic on some axes only (``prefix`` starts the message)."""
    from morphopack.packing import InputError

    if packing.periodic.any() and not packing.periodic.all():
        raise InputError(
            f"{prefix}periodic = {packing.periodic.tolist()} mixes periodic and closed axes; "
            "a YADE scene is periodic on all three axes or on none"
        )


def fixed_sphere_scene(centres, radii, box, periodic):
    """Fixed spheres at ``centres`` (YADE coordinates, N×3) in a periodic cell or a six-walled box.

    :func:`fixed_spheres`, then :func:`box_scene`. Body ``sphere_ids[i]`` is sphere i.

    Returns
    -------
    (sphere_ids, wall_ids)
    """
    sphere_ids = fixed_spheres(centres, radii)
    return sphere_ids, box_scene(box, periodic)


def fixed_spheres(centres, radii):
    """Append fixed spheres (no DOF integrated: only the script's engine moves them, by assignment); their ids."""
    return O.bodies.append([utils.sphere(Vector3(*c), float(r), fixed=True)
                            for c, r in zip(centres.tolist(), radii.tolist())])


def box_scene(box, periodic):
    """The box (L_x, L_y, L_z): O.cell if periodic on every axis, else six hard walls at the faces 0 and L_k.

    Returns the wall ids (none for a periodic cell).
    """
    if periodic.all():
        O.periodic = True
        O.cell.setBox(Vector3(*box.tolist()))
    wall_ids = []
    if not periodic.any():
        for axis in range(3):
            wall_ids.append(O.bodies.append(utils.wall(0.0, axis, sense=1)))
            wall_ids.append(O.bodies.append(utils.wall(float(box[axis]), axis, sense=-1)))
    return wall_ids


class SphereBodies:
    """The scene's sphere bodies as a copy of an engine's centres, refreshed in bulk and only when read.

    An engine that moves the spheres by assignment (a PyRunner stepping a
    numba kernel on its own arrays) need not copy every centre into
    ``state.pos`` after each call: a copy costs microseconds per body (one
    Python → C++ conversion each; 5.2 µs through a ``Vector3``, 1.8 µs from
    a list, measured on a loaded 2-core machine), as much as tens of trial
    moves of the kernel. :meth:`moved` marks the bodies stale and copies at
    once only if something else reads them during the run — another engine in
    ``O.engines`` (a recorder, a DEM engine) or the viewer; an engine of the
    script that reads them calls :meth:`sync` first, and so does the end of
    the run. The copy assigns each ``state.pos`` from a list of three floats
    (exact: YADE's Real is a double).

    Parameters
    ----------
    ids : sequence of int
        Body ids; body ``ids[k]`` is sphere k (row k of the centres).
    centres : callable
        Returns the engine's current centres in YADE coordinates (N×3 array).
    own_labels : iterable of str
        Labels of the script's engines that do not read the bodies (the
        stepping PyRunner) or call :meth:`sync` themselves (its recorder).
    """

    def __init__(self, ids, centres, own_labels):
        self.bodies = [O.bodies[i] for i in ids]
        self.states = [b.state for b in self.bodies]
        self.centres = centres
        self.own_labels = frozenset(own_labels)
        self.stale = False
        self.copies = 0
        self.copy_seconds = 0.0

    def read_during_run(self):
        """Whether body positions are read between calls: by the viewer or by an engine not in ``own_labels``."""
        import yade.runtime

        return yade.runtime.hasDisplay or any(e.label not in self.own_labels and not e.dead for e in O.engines)

    def moved(self):
        """The engine moved the spheres: copy now if something reads the bodies during the run, else later."""
        self.stale = True
        if self.read_during_run():
            self.sync()

    def sync(self):
        """Copy the engine's centres into the bodies if they changed since the last copy."""
        if self.stale:
            began = time.perf_counter()
            for state, centre in zip(self.states, self.centres().tolist()):
                state.pos = centre
            self.stale = False
            self.copies += 1
            self.copy_seconds += time.perf_counter() - began

    def positions(self):
        """state.pos of the bodies, N×3 (what YADE holds, whether or not in sync)."""
        return np.array([[p[0], p[1], p[2]] for p in (state.pos for state in self.states)])

    def radii(self):
        """Radii of the bodies' spheres, (N,)."""
        return np.array([b.shape.radius for b in self.bodies])


class PositionRecorder:
    """A recorder engine's work: every call, the bodies' positions (synced first) and the engine's progress.

    ``record()`` is the command of a PyRunner placed after the stepping one;
    :meth:`save` writes the frames, if any, to ``path`` (.npz, atomically):
    ``iterations`` (O.iter of each frame), ``progress`` (``progress()`` then,
    e.g. the trial moves done) and ``positions`` (frames × N × 3, YADE
    coordinates).
    """

    def __init__(self, bodies, progress, path):
        self.bodies, self.progress, self.path = bodies, progress, path
        self.iterations, self.counts, self.frames = [], [], []

    def record(self):
        self.bodies.sync()
        self.iterations.append(O.iter)
        self.counts.append(self.progress())
        self.frames.append(self.bodies.positions())

    def save(self):
        if not self.frames:
            return
        from morphopack.analysis.atomic import atomic_path

        with atomic_path(self.path) as temporary:
            np.savez(temporary, iterations=np.array(self.iterations, dtype=np.int64),
                     progress=np.array(self.counts, dtype=np.int64), positions=np.array(self.frames))


def process_age():
    """Seconds since this process started (Linux ``/proc``; 10 ms resolution), None where unknown.

    Read at the top of a script, it is the start-up of the interpreter and YADE.
    """
    try:
        with open('/proc/self/stat', encoding='ascii') as handle:
            started = int(handle.read().rsplit(')', 1)[1].split()[19])  # field 22, starttime (clock ticks)
        with open('/proc/uptime', encoding='ascii') as handle:
            uptime = float(handle.read().split()[0])
    except (OSError, ValueError, IndexError):
        return None
    return max(0.0, uptime - started / os.sysconf('SC_CLK_TCK'))


def write_json(path, data, indent=2):
    """``data`` as JSON (sorted keys, numpy scalars and arrays as numbers and lists), written atomically."""
    from morphopack.analysis.atomic import atomic_write

    with atomic_write(path) as handle:
        json.dump(data, handle, indent=indent, sort_keys=True, default=_jsonable)
        handle.write('\n')


def _jsonable(value):
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"{type(value).__name__} is not JSON serialisable")
