"""Run the hard-sphere generators inside real YADE: Monte Carlo translations, compression to jamming.

``yade_scripts/mc_translations.py`` (:func:`run_mc_in_yade`) and
``yade_scripts/jamming.py`` (:func:`run_jam_in_yade`) step the same numba
kernels as the embedded engines in a PyRunner. The input goes to YADE as a
file (the packing, or the radii), the parameters as a one-line
``readParamsFromTable`` table (:func:`morphopack.workflows.engines.yade.run_yade_script`),
and the result comes back as files: the final packing (YADE text, ``%.17g``:
the same bits) and a stats JSON.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from morphopack.analysis.atomic import atomic_path
from morphopack.analysis.formats import read_packing, write_packing
from morphopack.packing import Packing
from morphopack.workflows.engines.yade import run_yade_script
from morphopack.workflows.runtime.package_data import YADE_SCRIPTS

#: The YADE script run by :func:`run_mc_in_yade`.
SCRIPT = YADE_SCRIPTS / "mc_translations.py"
#: The YADE script run by :func:`run_jam_in_yade`.
JAM_SCRIPT = YADE_SCRIPTS / "jamming.py"

#: Names of the files written into ``workdir``.
INPUT_NAME = "input.txt"
RADII_NAME = "radii.npy"
RUN_NAME = "mc"  # the table's description column: outputs mc.txt, mc.stats.json
JAM_NAME = "jam"  # outputs jam.txt, jam.stats.json


def run_mc_in_yade(
    packing: Packing,
    *,
    sweeps,
    move,
    step,
    repeats,
    seed,
    tune_sweeps,
    sweeps_per_call,
    workdir,
    target_acceptance=None,
    skin=None,
    chain_length=None,
    schedule=None,
    record_every=None,
    yade="yade",
    timeout=None,
) -> tuple[Packing, dict]:
    """Monte Carlo translations of ``packing``, run as a PyRunner engine in YADE.

    Same parameters and same result as
    ``MonteCarlo(packing, move=..., step=..., repeats=..., seed=...,
    target_acceptance=..., tune_sweeps=..., skin=...).run(sweeps)``: the
    engine makes round(sweeps·N) trial moves in calls of
    round(sweeps_per_call·N) moves and MonteCarlo.run is chunk-invariant.

    Parameters
    ----------
    packing : Packing
        Initial packing, periodic on all three axes or on none.
    sweeps : float
        Sweeps to run (1 sweep = N trial moves), ≥ 0.
    move, step, repeats, seed, tune_sweeps, target_acceptance, skin, chain_length, schedule
        As for :class:`packing.montecarlo.MonteCarlo`. A parameter given as
        None is left out of the table and keeps the script's default (those
        of MonteCarlo: step and skin automatic, target_acceptance 0.4).
    sweeps_per_call : float
        Sweeps made by each PyRunner call (one call per YADE iteration), > 0.
    record_every : int, optional
        Iterations between frames of the script's recorder engine (body
        positions and trial moves done, written to ``workdir/mc.frames.npz``);
        None: no recorder, the bodies are copied once, at the end.
    workdir : str or Path
        Folder (created if missing) for input.txt, mc.table, yade.log and the
        outputs mc.txt and mc.stats.json.
    yade : str
        Name or path of the YADE launcher, looked up with :func:`shutil.which`;
        it is run by this interpreter (``sys.executable``) so that YADE imports
        the same morphopack.
    timeout : float, optional
        Seconds before the YADE process is killed.

    Returns
    -------
    (Packing, dict)
        Final packing, and the stats: ``MonteCarlo.stats()`` plus a ``"yade"``
        entry (version, O.tags, parameters, engine counters).

    Raises
    ------
    InputError
        YADE not found, or the run failed (the message quotes the last error
        line of ``workdir/yade.log``).
    """
    workdir = Path(workdir)
    workdir.mkdir(parents=True, exist_ok=True)
    given = {
        "description": RUN_NAME,
        "packing_file": INPUT_NAME,
        "sweeps": sweeps,
        "sweeps_per_call": sweeps_per_call,
        "move": move,
        "step": step,
        "repeats": repeats,
        "seed": seed,
        "target_acceptance": target_acceptance,
        "tune_sweeps": tune_sweeps,
        "skin": skin,
        "chain_length": chain_length,
        "schedule": schedule,
        "record_every": record_every,
        "out_dir": ".",
    }
    params = {name: value for name, value in given.items() if value is not None}
    write_packing(packing, workdir / INPUT_NAME)
    (workdir / f"{RUN_NAME}.frames.npz").unlink(missing_ok=True)
    return _run_packing_script(SCRIPT, RUN_NAME, params, workdir, yade, timeout)


def run_jam_in_yade(radii, *, periodic, rate, target_density, seed, workdir, yade="yade", timeout=None):
    """Compression of spheres of ``radii`` to jamming, run as a PyRunner engine in YADE.

    Same parameters and same packing as :func:`morphopack.packing.jamming.jam`
    ``(radii, periodic=..., rate=..., target_density=..., seed=...)``, bit for
    bit: the script calls it on the same radii (passed as ``.npy``).

    Parameters
    ----------
    radii : array_like (N,)
        Sphere radii (length units).
    periodic : bool
        All axes periodic (True) or six flat walls (False): a YADE scene is
        periodic on all axes or none.
    rate : float or None
        Compression rate (None: the instant quench).
    target_density : float or None
    seed : int
    workdir, yade, timeout
        As for :func:`run_mc_in_yade` (outputs jam.txt and jam.stats.json).

    Returns
    -------
    (Packing, dict)
        The packing and the stats: ``jamming`` (``JammingResult.summary()``),
        ``certificate`` (:func:`analysis.jamming_certificate.certify` of the
        packing) and ``yade`` (version, tags, engine counters).
    """
    workdir = Path(workdir)
    workdir.mkdir(parents=True, exist_ok=True)
    with atomic_path(workdir / RADII_NAME) as tmp, open(tmp, "wb") as handle:
        np.save(handle, np.asarray(radii, dtype=np.float64), allow_pickle=False)
    params = {"description": JAM_NAME, "radii_file": RADII_NAME, "compression_rate": 0.0 if rate is None else rate,
              "density": target_density, "walls": not periodic, "seed": seed, "out_dir": "."}
    return _run_packing_script(JAM_SCRIPT, JAM_NAME, params, workdir, yade, timeout)


def _run_packing_script(script, name, params, workdir, yade, timeout) -> tuple[Packing, dict]:
    """Run ``script`` with ``params`` in ``workdir``; (its packing ``name``.txt, its stats ``name``.stats.json)."""
    outputs = workdir / f"{name}.txt", workdir / f"{name}.stats.json"
    run_yade_script(script, workdir, params, name=name, outputs=outputs, yade=yade, timeout=timeout)
    final = read_packing(outputs[0])
    with open(outputs[1], encoding="utf-8") as handle:
        stats = json.load(handle)
    return final, stats
