# -*- encoding=utf-8 -*-
"""Annealing translations under histogram (and two-point) control as a YADE engine (Delarue & Jeulin, step 7).

The spheres of a start packing are YADE bodies (periodic ``O.cell``, or six
walls for a closed box); a PyRunner advances
``packing.annealing.Annealing`` -- the same numba kernel as
``morphopack reconstruct`` -- by ``steps_per_call`` trials per YADE
iteration and copies the centres into the bodies' ``state.pos``. A trial
(random sphere, displacement uniform in a ball of radius
d(i) = d0·exp(−α·i/N)) is accepted iff it creates no overlap and the
distance between the local-number histograms of the reference and of the
bodies does not increase (``strict``: decreases). The histograms are the
incremental ones of ``analysis.histograms.WindowCounts``, injected into the
kernel (``analysis._histogram_kernel.move``), so with the same start, seed
and parameters the result equals the embedded run bit for bit. With a
``two_point_file`` a trial is judged on Δd_hist + W·Δd_2pt, d_2pt the
distance between the reference and simulated B(h) along x, y, z
(``packing.twopoint_control``, exact neighbourhood sums), as
``morphopack reconstruct --control histograms,two-point`` judges it.

Run (repository root, the project's interpreter so that YADE imports
morphopack)::

    .venv/bin/python /usr/bin/yade -nx yade_scripts/annealing.py

Sweep over α and N with yade-batch (the log folder must exist)::

    mkdir -p out/annealing_sweep
    yade-batch --executable "$PWD/.venv/bin/python /usr/bin/yade" \\
        --log 'out/annealing_sweep/@.log' \\
        yade_scripts/annealing_sweep.table yade_scripts/annealing.py

Parameters (``readParamsFromTable``; Python literals in a table):

reference_file   reference packing (any format of analysis.formats)
region           'x0,y0,z0,x1,y1,z1': use only this box of the reference
                 (windows fully inside); '' for the whole reference box
windows          window shapes and steps 'AxBxC@S,...', each in x, y, z
metric           histogram distance: 'emd', 'l1', 'l2' or 'chi2'
packing_file     start packing; '' builds one: the reference's count and
                 radii on a lattice of the reference box (or region), then
                 mc_sweeps Metropolis sweeps (seed ``seed``)
box              'reference' (the reference box/region and periodicity) or
                 'periodic' (the same box periodic on every axis)
mc_sweeps        random translations of a built start
steps            N, trials of the schedule (None: 100 per sphere)
d0, alpha        schedule d(i) = d0·exp(−α·i/N) (None: the defaults of
                 packing.annealing: R, 2)
strict           accept only decreasing distances
epsilon          stop when the distance is at most epsilon
seed             seed of the trials (and of a built start)
steps_per_call   trials per PyRunner call (None: N/20)
two_point_file   '' or an .npz of the two-point target: B (3, n_h), the
                 reference's B(h) along x, y, z at h_k = k·dh; dh (length
                 units); density p; weight W (``morphopack reconstruct``
                 writes it)
out_dir          output folder (created)

Outputs in out_dir, named from ``O.tags['description']`` (a table line) or
``O.tags['id']``: <name>.txt (final packing, YADE text format) and
<name>.stats.json (Annealing.stats(), "history" of the distance, the
recounted distance, and under "yade": version, tags, parameters, calls).
"""

import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(sys.argv[0])))
import yade_common as common

with common.morphopack_imports():
    from morphopack.analysis import _histogram_kernel
    from morphopack.analysis.formats import read_packing, write_packing
    from morphopack.analysis.histogram_distances import histogram_distance
    from morphopack.analysis.histograms import WindowCounts, local_number_histograms, make_domain
    from morphopack.packing import InputError
    from morphopack.packing.annealing import Annealing, HistogramControl
    from morphopack.packing.montecarlo import MonteCarlo
    from morphopack.packing.polydisperse import implant
    from morphopack.packing.twopoint_control import TwoPointTarget

import yade.config

readParamsFromTable(
    noTableOk=True,
    reference_file='',
    region='',
    windows='4x4x8@2,4x4x16@2',
    metric='emd',
    packing_file='',
    box='reference',
    mc_sweeps=200.0,
    steps=None,
    d0=None,
    alpha=None,
    strict=False,
    epsilon=0.0,
    seed=0,
    steps_per_call=None,
    two_point_file='',
    out_dir='out/annealing',
)
from yade.params import table

NAMES = ('reference_file', 'region', 'windows', 'metric', 'packing_file', 'box', 'mc_sweeps', 'steps', 'd0',
         'alpha', 'strict', 'epsilon', 'seed', 'steps_per_call', 'two_point_file', 'out_dir')
parameters = {name: getattr(table, name) for name in NAMES}
if not table.reference_file:
    raise InputError("reference_file is required (a packing file, e.g. analysis/data/finney_packing.csv)")
if table.box not in ('reference', 'periodic'):
    raise InputError(f"box must be 'reference' or 'periodic', got {table.box!r}")

tags, name, base = common.output_base(table.out_dir)
packingPath = base + '.txt'
statsPath = base + '.stats.json'

# ---------------------------------------------------------------- reference and start
reference = read_packing(table.reference_file)
region = None
if table.region:
    region = [float(v) for v in str(table.region).split(',')]
    if len(region) != 6:
        raise InputError(f"region needs 6 numbers x0,y0,z0,x1,y1,z1, got {table.region!r}")
targets = local_number_histograms(reference, table.windows, region=region)
domain = make_domain(reference, region)
if table.packing_file:
    start = read_packing(table.packing_file)
else:
    inside = domain.inside(reference.centres)
    periodic = domain.periodic if table.box == 'reference' else np.ones(3, bool)
    lattice = implant(reference.radii[inside], domain.lo, domain.hi, periodic, seed=table.seed)
    mc = MonteCarlo(lattice, move='metropolis', seed=table.seed, tune_sweeps=min(20, int(table.mc_sweeps // 5)))
    mc.run(table.mc_sweeps)
    start = mc.packing
common.check_uniform_periodicity(start)

counts = WindowCounts(start, table.windows)
counts.set_reference(targets, metric=table.metric)
# the controller of workflows.window_control, written out (scripts import packing and analysis only)
control = HistogramControl(move=_histogram_kernel.move, update=_histogram_kernel.update,
                           state=lambda: counts.kernel_state, capacity=lambda: counts.capacity_limit,
                           grow=counts.ensure_capacity, distance=counts.distance_to)
two_point = None
if table.two_point_file:
    with np.load(table.two_point_file, allow_pickle=False) as saved:
        two_point = TwoPointTarget(saved['B'], float(saved['dh']), float(saved['density']), float(saved['weight']))
run = Annealing(start, control, steps=table.steps, d0=table.d0, alpha=table.alpha, strict=table.strict,
                epsilon=table.epsilon, seed=table.seed, two_point=two_point)

# ------------------------------------------------------------------ scene
origin = start.lo.copy()
# Fixed spheres (no DOF integrated): only the annealing engine moves them. Body i is sphere i.
sphereIds, wallIds = common.fixed_sphere_scene(start.centres - origin, start.radii, start.box_size, start.periodic)
bodies = common.SphereBodies(sphereIds, lambda: run.packing.centres - origin, ('annealingRunner',))


class AnnealingRunner:
    """Advance the annealing by at most ``per_call`` trials per call; the bodies follow (common.SphereBodies)."""

    def __init__(self, run, per_call):
        self.run = run
        self.per_call = per_call
        self.calls = 0

    def finished(self):
        return self.run.trial_moves >= self.run.steps or self.run.converged

    def step(self):
        if not self.finished():
            self.run.run(self.per_call)
            self.calls += 1
            bodies.moved()
        if self.finished():
            O.pause()


per_call = int(table.steps_per_call) if table.steps_per_call else max(1, run.steps // 20)
runner = AnnealingRunner(run, per_call)
# The only engine (hard spheres: no contact law, no collider, no integrator).
O.engines = [PyRunner(iterPeriod=1, initRun=True, command='runner.step()', label='annealingRunner')]
O.run(-(-run.steps // per_call) + 1, True)
bodies.sync()

# ---------------------------------------------------------------- checks and outputs
final = run.packing
positions = bodies.positions()
if not np.array_equal(positions, final.centres - origin):
    raise RuntimeError("YADE body positions differ from the annealing's centres")
recount = histogram_distance(local_number_histograms(final, table.windows), targets, metric=table.metric)
write_packing(final, packingPath)
stats = dict(run.stats())
stats['history'] = {k: v.tolist() for k, v in run.history.items()}
stats['distance_recount'] = recount
stats['yade'] = {'version': yade.config.version, 'tags': tags, 'parameters': parameters, 'n': final.n,
                 'walls': len(wallIds), 'pyrunner_calls': runner.calls, 'iterations': O.iter,
                 'steps_per_call': per_call, 'bodies_equal_annealing': True,
                 'packing': os.path.basename(packingPath)}
common.write_json(statsPath, stats, indent=1)
print(f"annealing: {final.n} spheres, {run.trial_moves} trials in {runner.calls} calls, acceptance "
      f"{run.acceptance:.4g}, distance {run.initial_distance:.4g} -> {run.distance:.4g} (recount {recount:.4g}); "
      f"wrote {packingPath} and {statsPath}")

waitIfBatch()
