"""Consistency of a state restored from a checkpoint, checked before any kernel reads it.

:mod:`~morphopack.workflows.runtime.state_codec` rebuilds a checkpoint's
objects against their classes' schema (attribute names, kinds, dtypes). A
file can still hold arrays of the right kind that disagree with each other
or with the run: an index beyond its array, a position outside the box, two
overlapping spheres, histogram counts that are not those of the positions.
The numba kernels trust such invariants (they do not bound-check), so every
restored state is checked here in full, and refused in one line
(:class:`~morphopack.packing.errors.InputError`) when one fails:

* before an object is rebuilt (:func:`check_fields`): the shapes, dtypes,
  sizes and finiteness that the object's own checks rely on (a Monte Carlo
  engine's box, radii and permutations; the fields of a packing);
* after the whole state is decoded (:func:`check_restored`), per object:

  - a :class:`~morphopack.packing.model.Packing` is rebuilt by its
    constructor (finite, radii > 0, centres inside the box on closed axes);
  - a :class:`~morphopack.packing.montecarlo.MonteCarlo` passes its own
    index checks (``check_state``), then: positions and reference centres
    inside the box (wrapped on periodic axes, within the walls and the
    container on closed ones), every sphere within skin/2 of its reference
    centre, the Verlet lists hold every pair closer than r_i + r_j + skin
    (a k-d tree recount), each sphere in exactly the cell of its reference
    centre, counters and the current sequence in range, and no two spheres
    overlapping (:func:`~morphopack.analysis.overlap.check_overlaps`, the
    independent check);
  - :class:`~morphopack.analysis.histograms.WindowCounts` equal a recount:
    a fresh instance built from the positions they describe, the same
    window specs and reference, must have the same geometry, counts,
    histograms and reference frequencies bit for bit;

* and per command, against the run's settings (seed, move, schedule) and
  each other: ``generate`` (engine, start packing, tracking records),
  ``reconstruct`` (the random translations, the window counts, the
  annealing: every array of a live :class:`~morphopack.packing.annealing.Annealing`
  built from the run's settings, with the same shapes and dtypes, its
  pending trial, counters and records in range), ``study-run``.

The cost is that of one neighbour search and one window count, that of
starting the run afresh.
"""

from __future__ import annotations

import math
from dataclasses import fields

import numpy as np
from scipy.spatial import cKDTree

from morphopack.analysis.histograms import WindowCounts, WindowSpec, window_specs
from morphopack.analysis.overlap import check_overlaps
from morphopack.analysis.resources import check_memory, grid_voxels
from morphopack.packing import _annealing_kernel as anneal_kernel
from morphopack.packing import _eventchain_kernel as chains
from morphopack.packing import _mc_kernel as mc_kernel
from morphopack.packing.annealing import Annealing, HistogramControl
from morphopack.packing.errors import InputError
from morphopack.packing.model import Packing
from morphopack.packing.montecarlo import _MOVES, EVENT_CHAIN, MonteCarlo, _max_events

_ANNEALING_STATUSES = (anneal_kernel.DONE, mc_kernel.GROW_LISTS, mc_kernel.GROW_CELLS,
                       anneal_kernel.GROW_HISTOGRAMS, anneal_kernel.BELOW_EPSILON)


def need(ok, what) -> None:
    """InputError(``what``) unless ``ok``."""
    if not ok:
        raise InputError(what)


def _finite(value, low=-math.inf, high=math.inf) -> bool:
    """A real number (not a bool), finite, in [low, high]."""
    return (isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))
            and math.isfinite(value) and low <= value <= high)


def _integer(value, low=0, high=math.inf) -> bool:
    return (isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))
            and low <= value <= high)


def _array(value, dtype, shape) -> bool:
    """An ndarray of exactly ``dtype`` and ``shape`` (None entries: any length)."""
    return (isinstance(value, np.ndarray) and value.dtype == np.dtype(dtype) and value.ndim == len(shape)
            and all(s is None or s == t for s, t in zip(shape, value.shape)))


# ---------------------------------------------------------------------- before rebuilding
def check_fields(name, values, where) -> None:
    """InputError if the attributes ``values`` of a class ``name`` would make its own checks fail or crash.

    Called by the decoder after the schema check and before the object is
    rebuilt (a Monte Carlo engine checks its indices as it is restored).
    """
    if name == "MonteCarlo":
        _monte_carlo_fields(values, where)
    elif name == "Packing":
        need(all(isinstance(values[k], np.ndarray) and values[k].dtype.kind in "biuf"
                 for k in ("centres", "radii", "lo", "hi", "periodic")),
             f"{where}: a packing's centres, radii, box and periodicity must be numeric arrays")


def _monte_carlo_fields(v, where):
    n = v["_n"]
    need(_integer(n, 1), f"{where}: a Monte Carlo state needs a sphere count >= 1, not {n!r}")
    need(v["_move"] in _MOVES, f"{where}: unknown move rule {v['_move']!r}")
    for key in ("_lo", "_hi"):
        need(_array(v[key], np.float64, (3,)) and np.all(np.isfinite(v[key])), f"{where}.{key}: not 3 finite numbers")
    need(np.all(v["_hi"] > v["_lo"]), f"{where}: box with hi <= lo")
    need(_array(v["_periodic"], bool, (3,)), f"{where}._periodic: not 3 flags")
    radii = v["_radii"]
    need(_array(radii, np.float64, (n,)) and np.all(np.isfinite(radii)) and np.all(radii > 0),
         f"{where}._radii: not {n} finite radii > 0")
    for key in ("_perm", "_inv"):
        need(isinstance(v[key], np.ndarray) and v[key].dtype.kind in "iu" and v[key].shape == (n,)
             and np.all((v[key] >= 0) & (v[key] < n)), f"{where}.{key}: not a permutation of {n} spheres")
    need(_finite(v["_skin"], 0.0) and v["_skin"] > 0 and _finite(v["_margin"], 0.0),
         f"{where}: skin and margin must be finite, skin > 0")
    if "_container" in v:
        row = np.asarray(v["_container"], dtype=np.float64) if isinstance(v["_container"], (np.ndarray, tuple, list)) \
            else np.full(1, np.nan)
        need(row.shape == (3,) and np.all(np.isfinite(row[:2])) and not np.isnan(row[2]) and row[2] > 0,
             f"{where}._container: not a container (c_x, c_y, R_c)")


# ---------------------------------------------------------------------- after decoding
def check_restored(command, state) -> None:
    """InputError (one line, naming the place) unless the decoded ``state`` of a ``command`` run is consistent."""
    need(isinstance(state, dict), "its state is not a table")
    _walk(state, "state")
    settings = state["settings"]
    need(isinstance(settings, dict), "its settings are not a table")
    check = {"generate": _generate, "reconstruct": _reconstruct, "study-run": _study_run}.get(command)
    if check is not None:
        check(state, settings)


def _walk(value, where):
    """Every packing and Monte Carlo engine of the tree checked on its own."""
    if isinstance(value, Packing):
        check_packing(value, where, hard=False)
    elif isinstance(value, MonteCarlo):
        check_monte_carlo(value, where)
    elif isinstance(value, dict):
        for key, item in value.items():
            _walk(item, f"{where}.{key}")
    elif isinstance(value, (list, tuple)):
        for k, item in enumerate(value):
            _walk(item, f"{where}[{k}]")


def check_packing(packing, where, hard=True) -> Packing:
    """The packing rebuilt by its constructor; with ``hard``, also free of overlaps and inside its walls."""
    need(isinstance(packing, Packing), f"{where}: not a packing")
    try:
        fresh = Packing(packing.centres, packing.radii, packing.lo, packing.hi, packing.periodic)
    except InputError as error:
        raise InputError(f"{where}: {error}") from None
    same = all(np.array_equal(getattr(fresh, f.name), getattr(packing, f.name))
               and getattr(fresh, f.name).dtype == getattr(packing, f.name).dtype for f in fields(Packing))
    need(same, f"{where}: a packing whose arrays are not those its constructor makes (dtype, wrapping)")
    if hard:
        report = check_overlaps(fresh)
        need(report.ok, f"{where}: {len(report.overlaps)} overlapping pairs and {len(report.wall_violations)} "
                        "spheres across a wall")
    return fresh


def check_monte_carlo(mc, where) -> None:
    """The invariants of a restored Monte Carlo engine beyond its indices (see the module docstring)."""
    a = vars(mc)
    try:
        mc.check_state()
    except InputError as error:
        raise InputError(f"{where}: {error}") from None
    S, box = a["_S"], a["_box"]
    radii = S[:, 3]
    lo, hi, periodic = a["_lo"], a["_hi"], a["_periodic"]
    length = hi - lo
    for name, cols in (("centres", slice(0, 3)), ("reference centres", slice(mc_kernel.REF, mc_kernel.REF + 3))):
        x = S[:, cols]
        wrapped = np.all((x >= lo) & (x < hi) | ~periodic, axis=1)
        need(np.all(wrapped) and np.all(_inside_walls(x, radii, box)), f"{where}: {name} outside the box")
    d = S[:, :3] - S[:, mc_kernel.REF:mc_kernel.REF + 3]
    d = np.where(periodic, np.where(d > 0.5 * length, d - length, np.where(d < -0.5 * length, d + length, d)), d)
    need(np.all(np.einsum("ij,ij->i", d, d) <= 0.25 * a["_skin"] ** 2 * (1.0 + 1e-12)),
         f"{where}: a sphere farther than skin/2 from the centre its neighbour list was made at")
    _check_lists(a, where)
    _check_cells(a, where)
    need(_finite(a["_step"], 0.0) and a["_step"] > 0 and _integer(a["_repeats"], 1) and _integer(a["_seed"])
         and _integer(a["_tune_sweeps"]) and _integer(a["_tuned"], 0, a["_tune_sweeps"])
         and _integer(a["_tune_accepted0"], 0, mc.accepted) and _finite(a["_wall_time"], 0.0)
         and _finite(a["_target"], 0.0, 1.0), f"{where}: step, repeats, seed, tuning or timing out of range")
    counters = a["_counters"]
    if a["_move"] == EVENT_CHAIN:
        length_l = a["_chain_length"]
        need(_finite(length_l) and length_l > 0 and a["_max_events"] == _max_events(length_l)
             and a["_tie"] == chains.tie_distance(lo, hi, float(a["_radii"].max()))
             and _array(a["_sums"], np.float64, (None,)) and np.all(np.isfinite(a["_sums"]))
             and counters.shape == (chains.N_COUNTERS,), f"{where}: event-chain length, limits or sums out of range")
    else:
        seq, seq_d = a["_seq"], a["_seq_d"]
        k = mc_kernel
        need(counters.shape == (4,) and counters[k.ACCEPTED] <= counters[k.TRIALS]
             and counters[k.RELISTS] <= counters[k.SLOW] <= counters[k.TRIALS],
             f"{where}: counters out of order (accepted, slow-path and re-listed trials above the trials)")
        # a sequence under way moves by its displacement, drawn with a step at most twice this one (tuning)
        need(seq[1] <= a["_repeats"] and _array(seq_d, np.float64, (3,)) and np.all(np.isfinite(seq_d))
             and (seq[1] == 0 or float(np.max(np.abs(seq_d))) <= 2.0 * a["_step"] * (1.0 + 1e-12)),
             f"{where}: the current sequence is out of range")
    report = check_overlaps(mc.packing)
    need(report.ok, f"{where}: {len(report.overlaps)} overlapping pairs and {len(report.wall_violations)} spheres "
                    "across a wall")


def _inside_walls(x, r, box) -> np.ndarray:
    """The kernel's wall (and container) test of packing._mc_kernel, for every sphere."""
    ok = np.all((x >= box[4] + r[:, None]) & (x <= box[5] - r[:, None]), axis=1)
    if box.shape[0] > 8:
        reach = box[8, 2] - r
        ok &= (reach >= 0) & ((x[:, 0] - box[8, 0]) ** 2 + (x[:, 1] - box[8, 1]) ** 2 <= reach**2)
    return ok


def _check_lists(a, where):
    """Every pair closer than r_i + r_j + skin (reference centres) is in both Verlet lists."""
    S, nbr, n = a["_S"], a["_nbr"], a["_n"]
    ref, r = S[:, mc_kernel.REF:mc_kernel.REF + 3] - a["_lo"], S[:, 3]
    length = a["_hi"] - a["_lo"]
    cut = 2.0 * float(r.max()) + a["_skin"]
    size = np.where(a["_periodic"], length, 2.0 * (length + cut))  # closed axes: a period no pair reaches across
    tree = cKDTree(np.mod(ref, size), boxsize=size)
    pairs = tree.query_pairs(cut, output_type="ndarray").astype(np.int64)
    if pairs.size:
        delta = ref[pairs[:, 0]] - ref[pairs[:, 1]]
        delta -= np.where(a["_periodic"], length * np.round(delta / length), 0.0)
        close = np.einsum("ij,ij->i", delta, delta) < (r[pairs[:, 0]] + r[pairs[:, 1]] + a["_skin"]) ** 2
        pairs = pairs[close]
    lengths = nbr[:, 0].astype(np.int64)
    used = np.arange(1, nbr.shape[1]) <= lengths[:, None]
    rows = np.repeat(np.arange(n, dtype=np.int64), lengths)
    listed = np.unique(rows * n + nbr[:, 1:][used].astype(np.int64))
    wanted = np.concatenate([pairs[:, 0] * n + pairs[:, 1], pairs[:, 1] * n + pairs[:, 0]])
    need(np.all(np.isin(wanted, listed, assume_unique=False)),
         f"{where}: neighbour lists miss pairs of spheres closer than r_i + r_j + skin")


def _check_cells(a, where):
    """Each sphere listed once, in the cell of its reference centre; occupancies equal a recount."""
    S, box, ncell = a["_S"], a["_box"], a["_ncell"]
    cells, ccount, cell_of = a["_cells"], a["_ccount"], a["_cell_of"]
    ref = S[:, mc_kernel.REF:mc_kernel.REF + 3]
    c = np.clip(((ref - box[6]) * box[7]).astype(np.int64), 0, ncell - 1)
    where_ref = c[:, 0] + ncell[0] * (c[:, 1] + ncell[1] * c[:, 2])
    need(np.array_equal(where_ref, cell_of), f"{where}: a sphere's cell is not that of its reference centre")
    need(np.array_equal(np.bincount(cell_of, minlength=ccount.size), ccount), f"{where}: cell occupancies")
    members = np.arange(cells.shape[1]) < ccount[:, None]
    owner = np.broadcast_to(np.arange(cells.shape[0])[:, None], cells.shape)[members]
    listed = cells[members]
    need(np.array_equal(np.sort(listed), np.arange(a["_n"])) and np.array_equal(cell_of[listed], owner),
         f"{where}: cell members are not the spheres of that cell, each once")


# ---------------------------------------------------------------------- per command
def _same_spheres(mc, packing, where):
    """The engine moves the spheres of ``packing``: same count, radii (original order) and box."""
    a = vars(mc)
    need(a["_n"] == packing.n and np.array_equal(a["_radii"], packing.radii) and np.array_equal(a["_lo"], packing.lo)
         and np.array_equal(a["_hi"], packing.hi) and np.array_equal(a["_periodic"], packing.periodic),
         f"{where}: not the spheres and box of the run's packing")


def _run_engine(mc, settings, where, move_key="move"):
    need(isinstance(mc, MonteCarlo), f"{where}: not a Monte Carlo engine")
    a = vars(mc)
    need(a["_seed"] == settings.get("seed") and a["_move"] == settings.get(move_key),
         f"{where}: seed {a['_seed']!r} and move {a['_move']!r} are not the run's "
         f"({settings.get('seed')!r}, {settings.get(move_key)!r})")


def _tracking(state, mc, where):
    """``history`` (records) and ``track`` (the counters at the last record) of a tracked run."""
    history, track = state.get("history"), state.get("track")
    if history is None and track is None:
        return
    need(isinstance(history, list) and all(isinstance(r, dict) for r in history) and isinstance(track, dict),
         f"{where}: tracking records that are not a list of tables")
    need(_integer(track.get("trials"), -1, mc.trial_moves) and _integer(track.get("accepted"), 0, mc.accepted)
         and _finite(track.get("cpu"), 0.0) and (track["trials"] >= 0) == bool(history),
         f"{where}: tracking counters beyond the engine's")


def _generate(state, settings):
    start, engine = state["start"], state["engine"]
    check_packing(start, "state.start")
    _run_engine(engine, settings, "state.engine")
    _same_spheres(engine, start, "state.engine")
    need(_finite(state["wall"], 0.0) and isinstance(state["start_record"], dict), "state: wall time or start record")
    _tracking(state, engine, "state")


def _study_run(state, settings):
    engine = state["engine"]
    _run_engine(engine, settings, "state.engine")
    need(abs(engine.packing.volume_fraction - float(settings.get("density", math.nan))) <= 1e-9,
         f"state.engine: not at the run's density {settings.get('density')!r}")
    _tracking(state, engine, "state")


def _reconstruct(state, settings):
    phase = state["phase"]
    need(phase in ("start", "anneal"), f"state.phase: {phase!r} is not a phase of the run")
    check_reference(state["reference"], "state.reference")
    if phase == "start":
        if "mc" in state:
            _run_engine(state["mc"], settings, "state.mc", move_key="mc_move")
            need(_finite(state.get("mc_wall", 0.0), 0.0), "state.mc_wall: not a time")
        return
    start, current, counts = state["start"], state["current"], state["counts"]
    check_packing(start, "state.start")
    current = check_packing(current, "state.current")
    need(_finite(state["wall"], 0.0) and isinstance(state["record"], dict), "state: wall time or run record")
    saved = state["annealing"]
    need((saved is None) == (settings.get("engine") != "embedded"),
         "state.annealing: present for the embedded engine only")
    positions = current
    if saved is not None:
        run = check_annealing(saved, current, settings, "state.annealing")
        positions = run
    check_counts(counts, positions, state["reference"], settings.get("metric"), "state.counts")


def check_annealing(saved, current, settings, where) -> Packing:
    """The saved attributes of an Annealing against a live one built from ``current`` and the settings.

    Returns the annealing's current packing (its engine's positions).
    """
    need(isinstance(saved, dict), f"{where}: not a table")
    mc = saved.get("_mc")
    need(isinstance(mc, MonteCarlo), f"{where}._mc: not a Monte Carlo engine")
    _same_spheres(mc, current, f"{where}._mc")
    options = {k: settings.get(k) for k in ("steps", "d0", "alpha", "strict", "epsilon", "seed")}
    if not (options["steps"] is None or _integer(options["steps"], 1)) or not _integer(options["seed"]):
        raise InputError(f"{where}: the run's steps and seed are not counts")
    fresh = vars(Annealing(current, _NO_CONTROL, skin=vars(mc)["_skin"], **options))
    fresh = {k: v for k, v in fresh.items() if k != "_control"}
    missing, extra = set(fresh) - set(saved), set(saved) - set(fresh)
    need(not missing and not extra, f"{where}: missing {sorted(missing)} or unknown {sorted(extra)} attributes")
    for key, value in fresh.items():
        got = saved[key]
        if isinstance(value, np.ndarray):
            need(isinstance(got, np.ndarray) and got.dtype == value.dtype and got.shape == value.shape,
                 f"{where}.{key}: an array of {getattr(got, 'dtype', type(got).__name__)} "
                 f"{getattr(got, 'shape', '')}, the run has {value.dtype} {value.shape}")
        elif isinstance(value, (bool, int, float, np.generic)):
            need(type(got) is type(value), f"{where}.{key}: a {type(got).__name__}, the run has a {type(value).__name__}")
        else:
            need(type(got) is type(value) or got is None or value is None, f"{where}.{key}: a {type(got).__name__}")
    for key in ("_steps", "_d0", "_alpha", "_strict", "_epsilon", "_tol", "_seed", "_every"):
        need(saved[key] == fresh[key], f"{where}.{key}: {saved[key]!r}, the run's settings give {fresh[key]!r}")
    _annealing_progress(saved, mc, where)
    return mc.packing


def _annealing_progress(s, mc, where):
    """Pending trial, counters, records and status of a saved annealing in range of each other."""
    trial, c, n = s["_trial"], s["_counters"], mc.n
    pending = trial[anneal_kernel.PENDING]
    need(pending in (0.0, 1.0) and np.all(np.isfinite(trial)), f"{where}._trial: not a trial")
    if pending:
        k = trial[anneal_kernel.SPHERE]
        dx = trial[anneal_kernel.DX:anneal_kernel.DX + 3]
        need(k == int(k) and 0 <= k < n and float(np.sqrt(dx @ dx)) <= s["_d0"] * (1.0 + 1e-9),
             f"{where}._trial: a pending trial of sphere {k:g} by {float(np.sqrt(dx @ dx)):g} (N = {n}, "
             f"d0 = {s['_d0']:g})")
    k = anneal_kernel
    trials = int(c[k.TRIALS])
    need(np.all(c >= 0) and trials <= s["_steps"] and c[k.ACCEPTED] + c[k.OVERLAP] + c[k.HISTOGRAM] == trials
         and c[k.RELISTS] <= min(c[k.SLOW], c[k.ACCEPTED]) and c[k.SLOW] <= trials,
         f"{where}._counters: trials, accepted and rejected do not add up")
    rows = s["_rec_step"].shape[0]
    made = int(s["_rec_count"][0])
    need(made == min(trials // s["_every"], rows), f"{where}._rec_count: {made} records after {trials} trials")
    need(np.array_equal(s["_rec_step"][:made], s["_every"] * np.arange(1, made + 1))
         and np.all(np.diff(s["_rec_acc"][:made]) >= 0) and np.all(s["_rec_acc"][:made] <= c[k.ACCEPTED])
         and np.all(np.isfinite(s["_rec_dist"][:made])), f"{where}: distance records out of order")
    need(np.all(np.isfinite(s["_dist"])) and _finite(s["_initial"]) and s["_status"] in _ANNEALING_STATUSES
         and _finite(s["_wall"], 0.0) and _integer(s["_grown"]), f"{where}: distance, status or timing out of range")


def check_reference(reference, where) -> None:
    """The reference's window specs as :func:`~morphopack.analysis.histograms.window_specs` makes them, and one
    target histogram of counts ≥ 0 (not all zero) per spec."""
    specs = getattr(reference, "specs", None)
    need(isinstance(specs, list) and specs and all(isinstance(s, WindowSpec) for s in specs),
         f"{where}.specs: not a list of window specs")
    for k, spec in enumerate(specs):
        need(isinstance(spec.shape, tuple) and len(spec.shape) == 3 and isinstance(spec.orientation, str),
             f"{where}.specs[{k}]: not a window spec")
        rotated = spec.rotation is not None
        try:
            made = window_specs([(spec.shape, spec.step)], [np.array(spec.rotation) if rotated else spec.orientation])
        except (InputError, TypeError, ValueError) as error:
            raise InputError(f"{where}.specs[{k}]: {error}") from None
        same = made[0] == spec if not rotated else (made[0].lengths == spec.lengths and made[0].rotation == spec.rotation
                                                    and spec.orientation[:1] == "r")
        need(same, f"{where}.specs[{k}]: its lengths, orientation or rotation are not those of its shape")
    items = getattr(getattr(reference, "targets", None), "items", None)
    need(isinstance(items, tuple) and len(items) == len(specs), f"{where}.targets: not one histogram per spec")
    for k, target in enumerate(items):
        h = getattr(target, "histogram", None)
        need(getattr(target, "spec", None) in specs and isinstance(h, np.ndarray) and h.dtype.kind in "iu"
             and h.ndim == 1 and np.all(h >= 0) and h.sum() > 0, f"{where}.targets[{k}]: not a histogram of counts")


def _no_distance():
    return 0.0


#: A controller for the live Annealing that gives the expected shapes (its functions are never called).
_NO_CONTROL = HistogramControl(move=None, update=None, state=tuple, capacity=int, grow=None, distance=_no_distance)


def check_counts(counts, packing, reference, metric, where) -> None:
    """``counts`` equal a recount: WindowCounts of ``packing`` with the same specs and reference."""
    need(isinstance(counts, WindowCounts), f"{where}: not window counts")
    a = vars(counts)
    specs = a["_specs"]
    need(isinstance(specs, list) and specs == list(reference.specs), f"{where}: not the reference's window specs")
    box = a["_box"]
    need(isinstance(box, tuple) and len(box) == 3 and all(np.array_equal(x, y) for x, y in
                                                          zip(box, (packing.lo, packing.hi, packing.periodic))),
         f"{where}: not the box of the run")
    windows = sum(grid_voxels(packing.hi - packing.lo, spec.step) for spec in specs)
    check_memory(16.0 * windows, f"{where}: a recount of {windows:.3g} windows")
    fresh = WindowCounts(packing, specs, mask=reference.mask)
    fresh.set_reference(reference.targets, metric=metric)
    b = vars(fresh)
    for key in ("_geom", "_ints", "_rot", "_kind", "_offset", "_nwin", "_windows", "_weight", "_metric", "_counts"):
        need(_array(a[key], b[key].dtype, b[key].shape) and np.array_equal(a[key], b[key]),
             f"{where}.{key}: not a recount of the positions" if key == "_counts" else f"{where}.{key}: geometry")
    need(a["_margin"] == b["_margin"] and _array(a["_buf"], b["_buf"].dtype, b["_buf"].shape),
         f"{where}: margin or scratch space")
    K = a["_K"]
    top = int(b["_counts"].max()) if b["_counts"].size else 0
    need(_integer(K, 1) and top <= K - 1 - a["_margin"] and np.all(b["_hist"][:, K:] == 0), f"{where}: bins {K!r}")
    for key, fill in (("_hist", 0), ("_ref_f", 0.0), ("_ref_F", 1.0)):
        expected = np.full((len(specs), K), fill, dtype=b[key].dtype)
        m = min(K, b[key].shape[1])
        expected[:, :m] = b[key][:, :m]
        need(_array(a[key], b[key].dtype, expected.shape) and np.array_equal(a[key], expected), f"{where}.{key}")
    need(_array(a["_cum"], np.int64, (len(specs), K)) and np.array_equal(a["_cum"], np.cumsum(a["_hist"], axis=1)),
         f"{where}._cum: not the cumulative histograms")
    need(_finite(a["_distance"]), f"{where}._distance: not a number")
