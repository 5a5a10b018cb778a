# -*- encoding=utf-8 -*-
"""Dense random packings by compression to jamming, as a YADE engine.

The generator of ``morphopack generate --method jam`` (``packing.jamming.jam``:
a Poisson start of soft spheres, Lubachevsky–Stillinger growth at the
``compression_rate`` under molecular dynamics, then FIRE minimisations that
find the jamming point, and exact hard spheres just below it) runs in a
PyRunner engine: the same numba kernels on their own arrays, with the same
seed the same bits as the embedded engine. The YADE scene holds the
spheres from the start (fixed bodies with the final radii); their positions
are copied in bulk at the end, and the box becomes the periodic ``O.cell``
(or six walls with ``walls=True``) once the density reached fixes its side.
The result is certified (``analysis.jamming_certificate.certify``: isostatic
counting on the rattler-free network, the pressure of the soft state, Q6).

Run (from the repository root, with the project's interpreter so that YADE
imports morphopack)::

    .venv/bin/python /usr/bin/yade -nx yade_scripts/jamming.py

The compression-rate sweep (yade_scripts/jamming_sweep.table), then its
results in one table::

    mkdir -p out/jamming_sweep
    yade-batch --job-threads 1 --executable "$PWD/.venv/bin/python /usr/bin/yade" \\
        --log 'out/jamming_sweep/@.log' yade_scripts/jamming_sweep.table yade_scripts/jamming.py
    .venv/bin/python -m morphopack.workflows.studies.batch collect out/jamming_sweep -o out/jamming_sweep/sweep

Parameters (``readParamsFromTable``; values are Python expressions):

n                 number of spheres, ≥ 2
radii             radius distribution (``packing.radii.parse_distribution``:
                  '1', 'lognormal:0.1', 'discrete:1:1,1.4:1', ...), times radius
radius            radius scale (length unit)
radii_file        '' or a .npy file of the N radii (then n, radii and radius
                  are not used)
compression_rate  Lubachevsky–Stillinger rate of the thermal compression; 0:
                  an instant quench
density           None, or a target volume fraction that stops the compression
walls             False: periodic box; True: six flat walls
seed              seed of the radii, the start and the velocities
out_dir           output folder, created if missing

Outputs in out_dir, named from ``O.tags['description']`` (a table line) or
``O.tags['id']``:

<name>.txt         the packing, YADE text format (x y z r, box headers)
<name>.stats.json  ``script`` 'jamming', ``jamming`` (JammingResult.summary()),
                   ``certificate`` (JammingCertificate.as_dict()),
                   ``parameters``, and under "yade": version, O.tags, engine
                   counters and the body check
"""

import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(sys.argv[0])))
import yade_common as common

with common.morphopack_imports(batch_hint=True):
    from morphopack.analysis.formats import write_packing
    from morphopack.analysis.jamming_certificate import certify
    from morphopack.packing import InputError
    from morphopack.packing.jamming import DEFAULT_RATE, jam
    from morphopack.packing.radii import parse_distribution

import yade.config

readParamsFromTable(
    noTableOk=True,
    n=200,
    radii='1',
    radius=1.0,
    radii_file='',
    compression_rate=DEFAULT_RATE,
    density=None,
    walls=False,
    seed=0,
    out_dir='out/jamming',
)
from yade.params import table

PARAMETER_NAMES = ('n', 'radii', 'radius', 'radii_file', 'compression_rate', 'density', 'walls', 'seed', 'out_dir')
parameters = {name: getattr(table, name) for name in PARAMETER_NAMES}
if not isinstance(table.walls, bool):
    raise InputError(f"walls must be True or False, got {table.walls!r}")
if not isinstance(table.compression_rate, (int, float)) or isinstance(table.compression_rate, bool):
    raise InputError(f"compression_rate must be a number (0: quench), got {table.compression_rate!r}")

tags, name, base = common.output_base(table.out_dir)
packingPath = base + '.txt'
statsPath = base + '.stats.json'

# ---------------------------------------------------------------- radii
if table.radii_file:
    radii = np.load(table.radii_file, allow_pickle=False)
else:
    if not (isinstance(table.n, int) and table.n >= 2):
        raise InputError(f"n must be an integer >= 2, got {table.n!r}")
    radii = parse_distribution(table.radii).sample(table.n, seed=table.seed, scale=table.radius)
periodic = np.full(3, not table.walls)

# ------------------------------------------------------------------ scene
# The spheres, fixed (only the engine moves them, by assignment), with their
# radii; body i is sphere i. Their positions are the engine's, copied when read.
sphereIds = common.fixed_spheres(np.zeros((len(radii), 3)), radii)


class JammingRunner:
    """One call: ``jam`` of the radii (its kernels step the soft spheres to jamming); the bodies follow."""

    def __init__(self):
        self.result = None
        self.calls = 0

    def centres(self):
        return self.result.packing.centres - self.result.packing.lo

    def step(self):
        if self.result is None:
            self.result = jam(radii, periodic=tuple(periodic.tolist()), rate=table.compression_rate or None,
                              target_density=table.density, seed=table.seed)
            self.calls += 1
            bodies.moved()
        O.pause()


runner = JammingRunner()
bodies = common.SphereBodies(sphereIds, runner.centres, ('jamRunner',))

# ---------------------------------------------------------------- engines
# The jamming engine alone: hard spheres at the end, no contact law, no
# collider, no integrator (the kernels integrate their own soft spheres).
O.engines = [PyRunner(iterPeriod=1, initRun=True, command='runner.step()', label='jamRunner')]
O.run(1, True)

result = runner.result
final = result.packing
wallIds = common.box_scene(final.box_size, final.periodic)
bodies.sync()

# ---------------------------------------------------------------- checks
if not np.array_equal(bodies.positions(), final.centres - final.lo):
    raise RuntimeError("YADE body positions differ from the jammed packing's centres")
if not np.array_equal(bodies.radii(), final.radii):
    raise RuntimeError("YADE sphere radii differ from the packing's")

# ---------------------------------------------------------------- outputs
certificate = certify(final, tolerance=result.contact_tolerance, pressure=result.pressure)
write_packing(final, packingPath)
stats = {
    'script': 'jamming',
    'packing': os.path.basename(packingPath),
    'parameters': parameters,
    'jamming': result.summary(),
    'certificate': certificate.as_dict(),
    'yade': {'version': yade.config.version, 'tags': tags, 'n': final.n, 'walls': len(wallIds),
             'pyrunner_calls': runner.calls, 'iterations': O.iter, 'body_copies': bodies.copies,
             'bodies_equal_packing': True},
}
common.write_json(statsPath, stats)
print(f"jamming: {final.n} spheres, p = {result.density:.6g}, {'jammed' if certificate.jammed else 'NOT jammed'} "
      f"(Z among non-rattlers {certificate.network.z_backbone:.3f}); wrote {packingPath} and {statsPath}")

waitIfBatch()
