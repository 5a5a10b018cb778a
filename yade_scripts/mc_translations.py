# -*- encoding=utf-8 -*-
"""Monte Carlo random translations of hard spheres as a YADE engine.

Delarue & Jeulin, step 3: starting from an FCC implantation (or any packing
file), spheres are picked at random and translated at random; a move is kept
only if the sphere overlaps no other, |c_i − c_j| ≥ R_i + R_j. The moves are
made by ``packing.montecarlo.MonteCarlo`` on its own copy of the centres (the
*mirror*); a PyRunner advances it by ``sweeps_per_call`` sweeps (1 sweep = N
trial moves) per YADE iteration. The centres are copied into the bodies'
``state.pos`` in bulk, and only when read: after a call if another engine or
the viewer reads them, before each frame of the recorder, and at the end of
the run (``yade_common.SphereBodies``). YADE holds the scene (periodic cell,
spheres, walls), ready for viewing, saving or a DEM follow-up; the
hard-sphere dynamics is the MC's.

Run (from the repository root, with the project's interpreter so that YADE
imports morphopack; Debian's /usr/bin/python3 lacks numba)::

    .venv/bin/python /usr/bin/yade -nx yade_scripts/mc_translations.py

A parameter table with yade-batch (the jobs must use the same interpreter:
by default yade-batch starts ``/usr/bin/yade-double`` with /usr/bin/python3;
the log folder must exist before the jobs start)::

    mkdir -p out/density_sweep
    yade-batch --executable "$PWD/.venv/bin/python /usr/bin/yade" \\
        --log 'out/density_sweep/@.log' \\
        yade_scripts/density_sweep.table yade_scripts/mc_translations.py

One line of a table without yade-batch: ``YADE_BATCH=<table>:<line>`` in the
environment (what yade-batch sets; the old name PARAM_TABLE is not read).

Parameters (``readParamsFromTable``; in a table every value is a Python
expression, so strings are quoted, and ``=`` repeats the line above):

packing_file      input packing (.txt YADE text or .npz, analysis.formats);
                  '' builds an FCC packing from density, cells and radius
density           FCC volume fraction p, 0 < p ≤ π/√18
cells             FCC cubic cells per edge k (N = 4·k³ spheres)
radius            sphere radius R of the FCC packing (length unit)
sweeps            total MC sweeps; the run makes round(sweeps·N) trial moves
sweeps_per_call   sweeps per PyRunner call (= per YADE iteration); the last
                  call makes the remainder
move              'paper' (translation R/50, repeated up to ``repeats`` times
                  while accepted), 'metropolis' (tuned step) or 'event-chain'
                  (straight event chains; a sweep is N chains)
step              translation length (length unit); None: MonteCarlo's default
                  (must be None for 'event-chain')
chain_length      'event-chain' only: mean chain length in units of the mean
                  radius; None: MonteCarlo's default
schedule          'sequential' or 'checkerboard' (metropolis; whole sweeps, so
                  sweeps and sweeps_per_call whole numbers), as MonteCarlo
repeats           repetitions of an accepted 'paper' translation
seed              seed of the MC random stream (same seed, same result)
target_acceptance acceptance aimed at when tuning the step
tune_sweeps       sweeps spent tuning the step before the run
skin              cell-list skin of the MC (length unit); None: default
record_every      iterations (PyRunner calls) between frames of the recorder
                  engine (body positions and trial moves done); 0: none
out_dir           output folder, created if missing (relative: to the
                  current folder)

Outputs in out_dir, named from ``O.tags['description']`` (a table line) or
``O.tags['id']`` (a stand-alone run):

<name>.txt         final packing, YADE text format (x y z r, box headers)
<name>.stats.json  MonteCarlo.stats(), plus under "yade": version, O.tags,
                   parameters, engine counters and the body/mirror check
<name>.frames.npz  record_every > 0: the recorder's frames (iterations,
                   progress = trial moves done, positions, YADE coordinates)

Packings periodic on all three axes become a periodic ``O.cell`` (box
[0, L) in YADE coordinates = packing coordinates − lo); packings periodic on
no axis become an aperiodic scene with six hard walls at the box faces.
Mixed periodicity is refused (InputError): YADE's cell is periodic on all
axes or none, and a wall in a periodic cell spans the whole cell, on which
the periodic InsertionSortCollider aborts (assertion "body smaller than the
cell", YADE 2023.02a), so such a scene would fail in any DEM follow-up.
"""

import math
import os
import sys
import time

import numpy as np

scriptStarted = time.perf_counter()
sys.path.insert(0, os.path.dirname(os.path.abspath(sys.argv[0])))
import yade_common as common

startup = common.process_age()

with common.morphopack_imports(batch_hint=True):
    from morphopack.analysis.formats import read_packing, write_packing
    from morphopack.packing import InputError
    from morphopack.packing.lattice import fcc_packing
    from morphopack.packing.montecarlo import MonteCarlo

import yade.config

readParamsFromTable(
    noTableOk=True,
    packing_file='',
    density=0.45,
    cells=3,
    radius=1.0,
    sweeps=10.0,
    sweeps_per_call=1.0,
    move='paper',
    step=None,
    repeats=10,
    seed=0,
    target_acceptance=0.4,
    tune_sweeps=0,
    skin=None,
    chain_length=None,
    schedule='sequential',
    record_every=0,
    out_dir='out/mc_translations',
)
from yade.params import table

PARAMETER_NAMES = (
    'packing_file', 'density', 'cells', 'radius', 'sweeps', 'sweeps_per_call', 'move', 'step',
    'repeats', 'seed', 'target_acceptance', 'tune_sweeps', 'skin', 'chain_length', 'schedule', 'record_every',
    'out_dir',
)
parameters = {name: getattr(table, name) for name in PARAMETER_NAMES}

if not (isinstance(table.sweeps, (int, float)) and math.isfinite(table.sweeps) and table.sweeps >= 0):
    raise InputError(f"sweeps must be a finite number >= 0, got {table.sweeps!r}")
if not (isinstance(table.sweeps_per_call, (int, float)) and math.isfinite(table.sweeps_per_call) and table.sweeps_per_call > 0):
    raise InputError(f"sweeps_per_call must be a finite number > 0, got {table.sweeps_per_call!r}")
if not (isinstance(table.record_every, int) and table.record_every >= 0):
    raise InputError(f"record_every must be an integer >= 0, got {table.record_every!r}")

# Output names, fixed (and the folder made) before the run.
tags, name, base = common.output_base(table.out_dir)
packingPath = base + '.txt'
statsPath = base + '.stats.json'
framesPath = base + '.frames.npz'
if table.packing_file and os.path.abspath(table.packing_file) == os.path.abspath(packingPath):
    raise InputError(f"output {packingPath} would overwrite the input packing; choose another out_dir or description")

# ---------------------------------------------------------------- packing
if table.packing_file:
    initial = read_packing(table.packing_file)
    source = os.path.abspath(table.packing_file)
else:
    initial = fcc_packing(table.density, table.cells, table.radius)
    source = f"fcc_packing(density={table.density!r}, cells={table.cells!r}, radius={table.radius!r})"
if initial.n == 0:
    raise InputError(f"{source}: the packing has no sphere to translate")
common.check_uniform_periodicity(initial, f"{source}: ")

mc = MonteCarlo(
    initial,
    move=table.move,
    step=table.step,
    repeats=table.repeats,
    seed=table.seed,
    target_acceptance=table.target_acceptance,
    tune_sweeps=table.tune_sweeps,
    skin=table.skin,
    chain_length=table.chain_length,
    schedule=table.schedule,
)

# ------------------------------------------------------------------ scene
# YADE coordinates are packing coordinates − lo, so that the box is [0, L).
origin = initial.lo.copy()
# Spheres are fixed (all DOFs blocked, not dynamic): only the MC engine moves
# them, by assignment. Body i is sphere i of the packing. Without periodicity,
# hard walls at the box faces: the MC keeps lo + R ≤ x ≤ hi − R itself; the
# walls make the same constraint visible to YADE (viewer, DEM).
sphereIds, wallIds = common.fixed_sphere_scene(mc.centres - origin, initial.radii, initial.box_size, initial.periodic)


class MirrorRunner:
    """Advance the MC by a fixed number of trial moves per call; the bodies follow (common.SphereBodies).

    The schedule is in trial moves, not sweeps, so that the calls add up to
    exactly T = round(sweeps·N) moves whatever sweeps_per_call is: call j
    makes m_j = min(M, T − Σ_{i<j} m_i) moves (MonteCarlo.run_moves), with
    M = max(1, round(sweeps_per_call·N)). The MC is chunk-invariant, so the
    result is that of MonteCarlo.run(sweeps), bit for bit. After a call the
    bodies are marked stale, and copied only if another engine or the viewer
    reads them before the next call; the recorder and the end of the run
    copy them when they read them.
    """

    def __init__(self, mc, bodies, sweeps, sweepsPerCall):
        self.mc, self.bodies = mc, bodies
        self.n = len(bodies.bodies)
        self.totalMoves = int(round(sweeps * self.n))
        self.movesPerCall = max(1, int(round(sweepsPerCall * self.n)))
        self.calls = -(-self.totalMoves // self.movesPerCall)
        self.movesDone = 0
        self.callsDone = 0

    def step(self):
        if self.movesDone >= self.totalMoves:
            O.pause()
            return
        moves = min(self.movesPerCall, self.totalMoves - self.movesDone)
        self.mc.run_moves(moves)
        self.movesDone += moves
        self.callsDone += 1
        self.bodies.moved()
        if self.movesDone >= self.totalMoves:
            O.pause()


bodies = common.SphereBodies(sphereIds, lambda: mc.centres - origin, ('mcRunner', 'recorder'))
mirror = MirrorRunner(mc, bodies, table.sweeps, table.sweeps_per_call)
recorder = common.PositionRecorder(bodies, lambda: mirror.movesDone, framesPath)

# ---------------------------------------------------------------- engines
# The MC engine, and the recorder if record_every > 0. No ForceResetter/
# InteractionLoop: hard spheres have no contact law, the MC rejects
# overlapping moves itself. No collider: the MC keeps its own cell lists,
# and interactions would only cost time. No NewtonIntegrator: positions are
# assigned, not integrated, so O.dt plays no role. initRun=True makes the
# PyRunner act on the first iteration too, so one iteration is one call.
O.engines = [PyRunner(iterPeriod=1, initRun=True, command='mirror.step()', label='mcRunner')]
if table.record_every:
    O.engines += [PyRunner(iterPeriod=table.record_every, initRun=False, command='recorder.record()',
                           label='recorder')]

runStarted = time.perf_counter()
if mirror.calls:
    O.run(mirror.calls, True)
bodies.sync()
runEnded = time.perf_counter()

# ---------------------------------------------------------------- checks
if mirror.movesDone != mirror.totalMoves:
    raise RuntimeError(f"the engine made {mirror.movesDone} of {mirror.totalMoves} trial moves")
positions = bodies.positions()
expected = mc.centres - origin
maxDifference = float(np.max(np.abs(positions - expected)))
if not np.array_equal(positions, expected):
    raise RuntimeError(f"YADE body positions differ from the MC mirror (max |difference| = {maxDifference!r})")
if not np.array_equal(bodies.radii(), initial.radii):
    raise RuntimeError("YADE sphere radii differ from the packing's")

# ---------------------------------------------------------------- outputs
final = mc.packing
write_packing(final, packingPath)

stats = dict(mc.stats())
stats['yade'] = {
    'version': yade.config.version,
    'tags': tags,
    'parameters': parameters,
    'input': source,
    'n': final.n,
    'walls': len(wallIds),
    'volume_fraction': final.volume_fraction,
    'pyrunner_calls': mirror.callsDone,
    'body_copies': bodies.copies,
    'recorded_frames': len(recorder.iterations),
    'iterations': O.iter,
    'trial_moves': mirror.totalMoves,
    'moves_per_call': mirror.movesPerCall,
    'bodies_equal_mirror': True,
    'max_abs_difference': maxDifference,
    'packing': os.path.basename(packingPath),
    # seconds: process start to this script (interpreter, YADE), the script to O.run (imports, numba
    # kernels from their on-disk cache, MC state, scene), O.run with the body copies, the copies alone
    'timings': {'startup': startup, 'setup': runStarted - scriptStarted, 'run': runEnded - runStarted,
                'body_copies': bodies.copy_seconds},
}

common.write_json(statsPath, stats)
recorder.save()

print(f"mc_translations: {final.n} spheres, p = {final.volume_fraction:.6g}, {mirror.totalMoves} trial moves "
      f"in {mirror.callsDone} calls, acceptance {mc.acceptance:.4g}; wrote {packingPath} and {statsPath}")

waitIfBatch()
