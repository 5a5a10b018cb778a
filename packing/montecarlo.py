"""Monte Carlo random translations of hard spheres (method step 3).

Three move rules:

``paper`` (Delarue & Jeulin 2001)
    Pick a sphere uniformly at random and a direction uniform on the unit
    sphere; translate by ``step`` (default R_mean/50). If accepted, repeat the
    same translation, up to ``repeats`` trials in all (default 10), stopping
    at the first rejection.
``metropolis``
    Pick a sphere uniformly at random and displace it by d uniform in the
    cube [−step, step]³ (one trial). Default step R_mean/5, optionally tuned
    towards a target acceptance during the first ``tune_sweeps`` sweeps.
    R_mean/5 is the measured best fixed step for sampling (mean-square
    displacement per trial move after 100 sweeps, equilibrated fluid of 2048
    spheres): relative to R_mean/10 it is 2.6× at p = 0.30, 1.4× at 0.50,
    1.2× at 0.55 (acceptance 0.65, 0.29, 0.20); larger steps only pay below
    p ≈ 0.4.
``event-chain`` (Bernard, Krauth & Wilson 2009)
    Straight event chains: pick a sphere uniformly at random, an axis
    (x, y or z, probability 1/3 each; on a non-periodic axis also a sign,
    1/2 each) and a length ℓ_c uniform in [0, 2ℓ), ℓ = ``chain_length``·R_mean,
    and move the sphere along the axis until it touches another sphere,
    which carries on the rest of the chain (a *lift*), or a wall, which
    reverses the direction; the chain ends when the displacements add up to
    ℓ_c. Rejection-free and irreversible, with the
    uniform hard-sphere measure stationary (global balance); see
    :mod:`packing._eventchain_kernel`. It also measures the pressure
    (:meth:`MonteCarlo.compressibility_factor`).

Every trial (first attempt or repeat) is one trial move; a sweep is N trial
moves. A trial is accepted iff the moved sphere i stays inside the walls
(lo + r_i ≤ x ≤ hi − r_i on every non-periodic axis) and
``|c_i − c_j|²`` ≥ (r_i + r_j)² for every j ≠ i (touching allowed), computed in
float64 on wrapped coordinates with the minimum image on periodic axes.
For ``event-chain`` one chain counts as one trial move (accepted, so the
acceptance is 1): a sweep is N chains of mean length ℓ, N·ℓ of displacement
in all on average. The chains obey the same overlap test at every step.

Examples
--------
>>> from packing.lattice import fcc_packing
>>> mc = MonteCarlo(fcc_packing(0.5, 3), move="paper", seed=1)
>>> mc.run(100)          # 100 sweeps = 100·N trial moves
>>> mc.trial_moves, mc.packing.n
(10800, 108)
"""

from __future__ import annotations

import math
import time
from numbers import Integral

import numba
import numpy as np

from . import _eventchain_kernel as chains
from . import _mc_kernel as kernel
from . import _mc_parallel_kernel as parallel
from .container import Container, check_contained
from .errors import InputError
from .model import Packing

EVENT_CHAIN = "event-chain"
_MOVES = {"paper": kernel.PAPER, "metropolis": kernel.METROPOLIS, EVENT_CHAIN: None}
#: Move schedules: one sphere after another over the whole box, or the domain-decomposed sweep of
#: :mod:`packing._mc_parallel_kernel` (metropolis only), parallel and the same for any thread count.
SEQUENTIAL, CHECKERBOARD = "sequential", "checkerboard"
SCHEDULES = (SEQUENTIAL, CHECKERBOARD)
#: Mean spheres per checkerboard domain where the box is large enough. A domain's rows, lists and
#: the shell of neighbours its moves read then stay in a core's L2 cache for the domain's n_g trials
#: and fewer trials leave their domain: at N = 1e6, p = 0.50 one thread runs some 25 % more trial
#: moves/s than with the smallest domains (7.8 R, 57 spheres), and two threads likewise
#: (benchmarks/mc_throughput.py; 500-4000 measured alike).
DOMAIN_SPHERES = 1000
#: Default mean event-chain length ℓ/R_mean. At p = 0.50 (N = 2048) the CPU time for the
#: self-intermediate scattering function to decay and for the mean-square displacement to reach
#: (2R)² is flat within the noise for ℓ = 1–30 R and worse at 100 R (benchmarks/event_chain.py,
#: benchmarks/results/event_chain.md); 4 R makes some 25–50 lifts per chain at p = 0.45–0.55.
DEFAULT_CHAIN_LENGTH = 4.0
_AXES = "xyz"
# Trial moves per kernel call: keeps progress reports and Ctrl-C responsive
# (a fraction of a second); results do not depend on it.
_CHUNK = 1 << 22
# Event chains per kernel call times chain_length (a chain makes some 10
# events per R_mean of length in a dense fluid)
_CHAIN_CHUNK = 1 << 15
# side of the cells (in units of r_max) that fix the internal sphere order
_SORT_CELL = 2.5


class TrialCounts:
    """``trial_moves``, ``accepted`` and ``acceptance`` from the kernel counters ``self._counters`` (int64).

    A base of :class:`MonteCarlo` and of ``packing.annealing.Annealing``;
    ``_TRIALS`` and ``_ACCEPTED`` are the indices of the two counters in the
    subclass's kernel.
    """

    _TRIALS, _ACCEPTED = kernel.TRIALS, kernel.ACCEPTED

    @property
    def trial_moves(self) -> int:
        """Trial moves made (every attempt; for the paper rule, repeats included)."""
        return int(self._counters[self._TRIALS])

    @property
    def accepted(self) -> int:
        """Accepted trial moves."""
        return int(self._counters[self._ACCEPTED])

    @property
    def acceptance(self) -> float:
        """accepted / trial_moves (0.0 before the first trial move)."""
        trials = self.trial_moves
        return self.accepted / trials if trials else 0.0


class MonteCarlo(TrialCounts):
    """Hard-sphere Monte Carlo translations of a packing.

    Parameters
    ----------
    packing : Packing
        Initial state: overlap-free and inside the walls. Periodic box sides
        must be at least the largest sphere diameter 2·r_max.
    move : {"paper", "metropolis", "event-chain"}
        Move rule (see the module docstring).
    step : float, optional
        Translation length (paper; length units) or half-width of the
        displacement cube (metropolis). Default R_mean/50 (paper) or
        R_mean/5 (metropolis), R_mean the mean radius. Not for event chains.
    chain_length : float, optional
        Event chains only: mean displacement ℓ of one chain in units of the
        mean radius R_mean (ℓ = chain_length·R_mean length units), > 0;
        default :data:`DEFAULT_CHAIN_LENGTH`.
    repeats : int
        Paper rule: trials per random pick (the first plus repeats − 1
        repetitions of the same translation), default 10.
    seed : int
        Seed of the ``np.random.Generator(np.random.PCG64(seed))`` that draws
        every random number; it determines the whole trajectory.
    target_acceptance : float
        Metropolis tuning target a*, in (0, 1).
    tune_sweeps : float
        Metropolis only: after each of the first ⌊tune_sweeps⌋ sweeps (trial
        moves counted from the start) the step is multiplied by
        clip(√(a / a*), 0.5, 2), a the acceptance of that sweep, and capped
        at half the smallest box side; it is fixed after that. (The square
        root damps the overshoot of a plain a/a*: acceptance falls faster
        than 1/step.)
    skin : float, optional
        Verlet skin (length units): a sphere keeps its neighbour list while it
        stays within skin/2 of where the list was made. Affects speed only,
        never the trajectory. Default: :func:`default_skin`. Event chains
        need skin ≥ R_mean/1000 (a flight goes on by skin/2 per re-listing).
    container : Container, optional
        Region every sphere must stay wholly inside (:mod:`packing.container`,
        e.g. a cylinder); a move leaving it is rejected. Default: the box.
        Not for event chains.
    schedule : {"sequential", "checkerboard"}
        Order of the trial moves. ``sequential`` (default): each trial picks
        a sphere of the whole packing (Notes). ``checkerboard`` (metropolis
        only): sweeps decomposed into domains of eight colours, the domains
        of a colour run in parallel, a trial leaving its domain is rejected,
        random numbers per (seed, sweep, domain) so that the result does not
        depend on ``threads`` (:mod:`packing._mc_parallel_kernel`); it runs
        whole sweeps only. The two schedules give different trajectories of
        the same equilibrium.
    threads : int, optional
        Threads of the checkerboard schedule (numba), ≥ 1; default all of
        numba's (``numba.config.NUMBA_NUM_THREADS``, the cores), at most
        those. Speed only, never the result; the sequential schedule runs
        on one thread.

    Notes
    -----
    Spheres are drawn as k = ⌊u·N⌋ from u = rng.random() (bias < N·2⁻⁵³) in
    the internal order (sorted by cells of side 2.5·r_max, a function of the
    input only), eight sequences ahead of use (prefetching); directions as
    g/``|g|`` from three ``rng.standard_normal()``, cube displacements as
    step·(2u − 1) per axis (see ``packing._mc_kernel.advance``; Metropolis
    draws its uniforms in the kernel from the Generator's PCG64 state, the
    same numbers). The whole
    state (arrays, the Generator, a paper sequence cut by the budget, the
    look-ahead picks, tuning progress) lives in the object, so
    ``run(a); run(b)`` is bit-identical to ``run(a + b)`` and the object
    pickles (checkpoints resume bit for bit).

    The paper's repeats make the chain irreversible: a sphere keeps moving
    until it hits a neighbour, so contacts are over-represented (at p = 0.3,
    g(2R⁺) ≈ 4.5 with step R/50 instead of the equilibrium 2.4, see
    tests/test_montecarlo_stats.py). Metropolis (or ``repeats=1``) samples
    the hard-sphere equilibrium.

    Design: Verlet lists with skin (cut r_i + r_j + skin) refreshed per
    sphere: a trial within skin/2 of the sphere's reference centre is tested
    against its list only; a farther trial is tested by a cell search (cells
    of side ≥ 2·r_max + skin binned by reference centres, 27 cells or fewer,
    never one twice) and, if accepted, only that sphere is re-listed. No
    global rebuild, so the cost per trial does not depend on N. Spheres are
    stored sorted by cell (memory locality) with a permutation to the
    original order. Memory: 64 bytes per sphere for centres and references
    plus 4·K for the lists, K the longest list rounded up to 16 (32 at
    p = 0.5: about 230 MB for N = 10⁶); a very polydisperse packing
    (r_max ≫ R_mean) gives every sphere the list width of the largest.

    Internal positions are authoritative; :attr:`packing` re-wraps them with
    :func:`packing.wrap_into_box`, which is exact for lo = 0 and may move a
    coordinate by one rounding unit otherwise.
    """

    def __init__(self, packing: Packing, *, move="paper", step=None, repeats=10, seed=0,
                 target_acceptance=0.4, tune_sweeps=0, skin=None, chain_length=None, container=None,
                 schedule=SEQUENTIAL, threads=None):
        if not isinstance(packing, Packing):
            raise InputError(f"MonteCarlo needs a Packing, got {type(packing).__name__}")
        if move not in _MOVES:
            raise InputError(f"unknown move {move!r}: choose one of {sorted(_MOVES)}")
        n = packing.n
        if n == 0:
            raise InputError("packing has no spheres to move")
        radii = packing.radii
        r_mean = float(radii.mean())
        r_max = float(radii.max())
        event_chain = move == EVENT_CHAIN
        if event_chain:
            if step is not None:
                raise InputError("step applies to move='paper' or 'metropolis'; event chains take chain_length "
                                 "(units of the mean radius)")
            chain_length = _positive_float(
                "chain_length", DEFAULT_CHAIN_LENGTH if chain_length is None else chain_length)
            step = chain_length * r_mean
        elif chain_length is not None:
            raise InputError(f"chain_length applies to move='{EVENT_CHAIN}' only")
        if step is None:
            step = r_mean / 50.0 if move == "paper" else r_mean / 5.0
        step = _positive_float("step", step)
        repeats = _count("repeats", repeats, minimum=1)
        tune_sweeps = _tuning_sweeps(tune_sweeps)
        if move != "metropolis" and tune_sweeps:
            why = "the paper's step is fixed" if move == "paper" else "event chains have no step to tune"
            raise InputError(f"tune_sweeps applies to move='metropolis' only ({why})")
        target_acceptance = float(target_acceptance)
        if not 0.0 < target_acceptance < 1.0:
            raise InputError(f"target_acceptance must be in (0, 1), got {target_acceptance:g}")
        seed = _count("seed", seed, minimum=0)
        if schedule not in SCHEDULES:
            raise InputError(f"unknown schedule {schedule!r}: choose one of {', '.join(SCHEDULES)}")
        if schedule == CHECKERBOARD and move != "metropolis":
            raise InputError(f"schedule '{CHECKERBOARD}' applies to move='metropolis' only, not {move!r}")
        if skin is None:
            skin = default_skin(move, step, r_mean, n / packing.volume)
        skin = float(skin)
        if not (math.isfinite(skin) and skin >= 0.0):
            raise InputError(f"skin must be a finite length >= 0, got {skin:g}")
        if event_chain and not skin >= 1e-3 * r_mean:
            raise InputError(f"skin must be >= R_mean/1000 = {1e-3 * r_mean:g} for event chains, got {skin:g}")

        lo, hi, periodic = packing.lo, packing.hi, packing.periodic
        length = hi - lo
        _check_box(packing, r_max)
        container = Container() if container is None else container
        if not isinstance(container, Container):
            raise InputError(f"container must be a Container, got {type(container).__name__}")
        if event_chain and not container.is_box:
            raise InputError("event chains run in the box only, not in a cylinder container")
        check_contained(packing, container, "initial packing")
        # list cut r_i + r_j + skin (+ margin against rounding); cells one cut wide
        margin = 1e-9 * (2.0 * r_max + skin + float(np.max(length)))
        box, ncell = _box_arrays(lo, hi, periodic, 2.0 * r_max + skin + 2.0 * margin, n, container.kernel_row())

        # internal order: sorted by cell of the initial centres on a grid that
        # does not depend on skin or move, so neither changes the trajectory
        centres = packing.centres
        sort_box, sort_ncell = _box_arrays(lo, hi, periodic, _SORT_CELL * r_max, n)
        cid = _cell_ids(centres, sort_box, sort_ncell)
        perm = np.argsort(cid, kind="stable").astype(np.int32)
        inv = np.empty(n, np.int32)
        inv[perm] = np.arange(n, dtype=np.int32)
        S = _aligned_empty((n, 8), np.float64)
        S[:, :3] = centres[perm]
        S[:, 3] = radii[perm]
        S[:, kernel.REF:kernel.REF + 3] = S[:, :3]
        S[:, 7] = 0.0
        cells, ccount, cell_of = kernel.bin_cells(S, box, ncell)
        width, nbr = kernel.LIST_GRANULE, None
        while True:
            nbr = None  # free a too-narrow first try before allocating the next
            nbr = _aligned_empty((n, width), np.int32)
            nbr[:] = -1
            oi, oj, gap = kernel.build_lists(S, nbr, cells, ccount, box, ncell, skin, margin)
            if oi >= 0:
                a, b = sorted((int(perm[oi]), int(perm[oj])))
                raise InputError(f"initial packing has overlapping spheres {a} and {b} (gap {gap:.3g})")
            longest = int(-nbr[:, 0].min())
            if longest <= 0:
                break
            width = -(-(longest + 1) // kernel.LIST_GRANULE) * kernel.LIST_GRANULE

        self._n = n
        self._move = move
        self._seed = int(seed)
        self._step = step
        self._repeats = repeats
        self._target = target_acceptance
        self._tune_sweeps = tune_sweeps
        self._tuned = 0  # tuning sweeps completed
        self._tune_accepted0 = 0  # accepted count at the start of the current tuning sweep
        self._skin = skin
        self._margin = margin
        self._lo, self._hi, self._periodic = lo, hi, periodic
        self._radii = radii
        self._box, self._ncell = box, ncell
        self._container = container.kernel_row()
        self._perm, self._inv = perm, inv
        self._S = S
        self._nbr = nbr
        self._cells, self._ccount, self._cell_of = cells, ccount, cell_of
        self._rng = np.random.Generator(np.random.PCG64(self._seed))
        self._seq = np.zeros(3, np.int64)  # [internal index, trials left, ring position]
        self._seq_d = np.zeros(3)  # displacement of the current sequence
        self._ring = np.empty(kernel.AHEAD, np.int64)  # look-ahead picks (internal indices)
        if event_chain:
            self._chain_length = chain_length
            self._codes = chains.direction_codes(periodic)
            self._max_events = _max_events(chain_length)
            self._tie = chains.tie_distance(lo, hi, r_max)
            # chains, chains, re-listings (twice), lifts, wall hits, cut chains, chains along periodic axes
            self._counters = np.zeros(chains.N_COUNTERS, np.int64)
            self._sums = np.zeros(chains.N_SUMS)  # of periodic chains: lifts' projected distances, displacements
        else:
            kernel.fill_ring(self._rng, self._ring, n)
            self._counters = np.zeros(4, np.int64)  # trials, accepted, slow-path trials, re-listings
        self._schedule = schedule
        self._grid = _domain_grid(lo, hi, periodic, n, r_max, skin, margin, box)
        self._sweeps = 0  # checkerboard sweeps done (the sweep index of the random streams)
        self._outside = np.zeros(1, np.int64)  # checkerboard trials rejected for leaving their domain
        self._threads = 1
        self.threads = threads
        self._wall_time = 0.0

    # ------------------------------------------------------------------ running
    def run(self, sweeps: float, progress=None) -> None:
        """Advance by round(sweeps·N) trial moves.

        Parameters
        ----------
        sweeps : float
            Number of sweeps (N trial moves each), ≥ 0.
        progress : object, optional
            tqdm-like; ``progress.update(k)`` is called with the trial moves
            done after each chunk of work.
        """
        sweeps = float(sweeps)
        if not (math.isfinite(sweeps) and sweeps >= 0.0):
            raise InputError(f"sweeps must be a finite number >= 0, got {sweeps:g}")
        self.run_moves(round(sweeps * self._n), progress)

    def run_moves(self, trial_moves: int, progress=None) -> None:
        """Advance by exactly ``trial_moves`` trial moves (see :meth:`run`); a multiple of N for the checkerboard."""
        remaining = _count("trial_moves", trial_moves, minimum=0)
        per_call = _CHUNK if self._move != EVENT_CHAIN else max(1, int(_CHAIN_CHUNK / self._chain_length))
        if self._schedule == CHECKERBOARD:
            if remaining % self._n:
                raise InputError(f"the checkerboard schedule runs whole sweeps: {remaining} trial moves are not "
                                 f"a multiple of N = {self._n}")
            per_call = max(1, _CHUNK // self._n) * self._n
        while remaining > 0:
            chunk = min(remaining, per_call)
            tuning = self._tuned < self._tune_sweeps
            if tuning:
                boundary = (self._tuned + 1) * self._n
                chunk = min(chunk, boundary - self.trial_moves)
            self._advance(chunk)
            remaining -= chunk
            if tuning and self.trial_moves == boundary:
                self._tune()
            if progress is not None:
                progress.update(chunk)

    def _advance(self, n_moves):
        start = time.perf_counter()
        if self._schedule == CHECKERBOARD:
            count = n_moves // self._n
            pool = numba.config.NUMBA_NUM_THREADS
            threads = min(self._threads, pool)
            before = numba.get_num_threads()
            numba.set_num_threads(threads)
            chunk = numba.set_parallel_chunksize(1)  # domains handed out one at a time: no idle thread at a phase's end
            try:
                nbr, cells = parallel.sweeps(
                    self._S, self._nbr, self._cells, self._ccount, self._cell_of, self._box, self._ncell,
                    self._grid, self._seed, self._sweeps, count, self._step, self._skin, self._margin,
                    self._counters, self._outside, threads, pool)
            finally:
                numba.set_parallel_chunksize(chunk)
                numba.set_num_threads(before)
            self._sweeps += count
        elif self._move == EVENT_CHAIN:
            nbr, cells = chains.advance(
                self._S, self._nbr, self._cells, self._ccount, self._cell_of, self._box, self._ncell, self._rng,
                n_moves, self._step, self._codes, self._skin, self._margin, self._tie, self._max_events,
                self._counters, self._sums)
        else:
            pcg = _pcg_state(self._rng) if self._move == "metropolis" else _NO_PCG
            try:
                nbr, cells = kernel.advance(
                    self._S, self._nbr, self._cells, self._ccount, self._cell_of,
                    self._box, self._ncell, self._rng, pcg, n_moves, _MOVES[self._move], self._step,
                    self._repeats, self._skin, self._margin, self._seq, self._seq_d, self._ring, self._counters)
            finally:
                _set_pcg_state(self._rng, pcg)
        self.adopt_lists(nbr, cells)
        self._wall_time += time.perf_counter() - start

    def kernel_state(self) -> tuple:
        """``(S, nbr, cells, ccount, cell_of, box, ncell, skin, margin)``, the hard-sphere state of the kernels.

        The engine's own arrays (internal sphere order; rows of ``S`` are
        x, y, z, r and the reference position of the Verlet list), for
        kernels that move the spheres with the overlap test and re-listing
        of :mod:`packing._mc_kernel` (``packing.annealing``). Such a kernel
        changes them in place and hands back the neighbour lists and cells,
        re-allocated when they ran out of room: pass those to
        :meth:`adopt_lists`.
        """
        return (self._S, self._nbr, self._cells, self._ccount, self._cell_of, self._box, self._ncell,
                self._skin, self._margin)

    def adopt_lists(self, nbr, cells) -> None:
        """Take the neighbour lists ``nbr`` and cells ``cells`` returned by a kernel (possibly widened)."""
        self._cells = cells
        if nbr is not self._nbr:  # widened by the kernel (whose large arrays are 64-byte aligned)
            self._nbr = None
            self._nbr = nbr if nbr.ctypes.data % 64 == 0 else _aligned_copy(nbr)

    def _tune(self):
        """End of a tuning sweep: step ← step·clip(√(a/a*), 0.5, 2), capped at min(L)/2."""
        accepted = self.accepted
        rate = (accepted - self._tune_accepted0) / self._n
        factor = min(max(math.sqrt(rate / self._target), 0.5), 2.0)
        self._step = min(self._step * factor, 0.5 * float(np.min(self._hi - self._lo)))
        self._tune_accepted0 = accepted
        self._tuned += 1

    # ------------------------------------------------------------------ results
    @property
    def centres(self) -> np.ndarray:
        """Current centres, shape (N, 3), original sphere order (a copy)."""
        return self._S[self._inv, :3]

    @property
    def packing(self) -> Packing:
        """Current state as a Packing (original order, same radii and box)."""
        return Packing(self.centres, self._radii, self._lo, self._hi, self._periodic)

    @property
    def order(self) -> np.ndarray:
        """Original index of each sphere in the internal order (a copy).

        ``packing.subset(mc.order)`` lists the spheres in the order in which
        the random picks index them (used to compare with other engines).
        """
        return self._perm.copy()

    @property
    def n(self) -> int:
        """Number of spheres N."""
        return self._n

    @property
    def step(self) -> float:
        """Current step (length units); fixed once tuning is over. Event chains: the chain length ℓ."""
        return self._step

    @property
    def sweeps_done(self) -> float:
        """trial_moves / N."""
        return self.trial_moves / self._n

    @property
    def tuning(self) -> bool:
        """True while the Metropolis step is still being tuned."""
        return self._tuned < self._tune_sweeps

    @property
    def schedule(self) -> str:
        """Move schedule, ``sequential`` or ``checkerboard``."""
        return self._schedule

    @property
    def threads(self) -> int:
        """Threads of the checkerboard schedule (speed only; settable, at most numba's)."""
        return self._threads

    @threads.setter
    def threads(self, value) -> None:
        pool = numba.config.NUMBA_NUM_THREADS
        self._threads = pool if value is None else min(_count("threads", value, minimum=1), pool)

    def stats(self) -> dict:
        """Counters and speed: trial_moves, accepted, acceptance, step, sweeps_done,
        wall_time_s (time spent in the kernel), trial_moves_per_s, move, seed, and
        n, repeats, skin, relists (accepted far trials that refreshed a list).

        Event chains (trial_moves = accepted = chains, step = mean chain
        length ℓ in length units) add: chains, chain_length (ℓ/R_mean),
        lifts, lifts_per_chain, wall_hits (reversals at walls), cut_chains
        (stopped by the event limit), periodic_chains (chains along periodic
        axes), periodic_length (their displacement, length units), lift_sum
        (Σ of the projected contact distances of their lifts, length units)
        and compressibility_factor (βP/ρ from all of them, None without
        periodic chains); relists counts the re-listings at the skin
        boundary.
        """
        wall = self._wall_time
        out = {
            "trial_moves": self.trial_moves,
            "accepted": self.accepted,
            "acceptance": self.acceptance,
            "step": self._step,
            "sweeps_done": self.sweeps_done,
            "wall_time_s": wall,
            "trial_moves_per_s": self.trial_moves / wall if wall > 0 else 0.0,
            "move": self._move,
            "seed": self._seed,
            "n": self._n,
            "repeats": self._repeats,
            "skin": self._skin,
            "relists": int(self._counters[kernel.RELISTS]),
            "schedule": self._schedule,
        }
        if self._schedule == CHECKERBOARD:
            out.update({"threads": self._threads, "domains": [int(c) for c in self._grid[parallel.COUNT]],
                        "domain_width": [float(w) for w in self._grid[parallel.WIDTH]],
                        "outside_domain": int(self._outside[0])})
        if self._move == EVENT_CHAIN:
            c = self._counters
            out.update({
                "chains": int(c[kernel.TRIALS]),
                "chain_length": self._chain_length,
                "lifts": int(c[chains.LIFTS]),
                "lifts_per_chain": int(c[chains.LIFTS]) / int(c[kernel.TRIALS]) if c[kernel.TRIALS] else 0.0,
                "wall_hits": int(c[chains.WALL_HITS]),
                "cut_chains": int(c[chains.CUT]),
                "periodic_chains": int(c[chains.PERIODIC_CHAINS]),
                "periodic_length": float(self._sums[chains.LENGTH_SUM]),
                "lift_sum": float(self._sums[chains.LIFT_SUM]),
                "compressibility_factor": self.compressibility_factor(),
            })
        return out

    def compressibility_factor(self, since=None):
        r"""Event-chain pressure estimate Z = βP/ρ (dimensionless) from the lifts of the chains so far.

        .. math::

            Z = \frac{\beta P}{\rho} = 1 + \frac{\sum_{\mathrm{lifts}} e\cdot(c_j - c_i)}{\sum_c \ell_c},

        over the chains c made along a periodic axis e: the sum over their
        lifts of the projected distance between the two centres at contact
        (length units) divided by their total displacement Σ ℓ_c (length
        units; C·ℓ on average for C chains); ρ = N/V is the number density,
        β = 1/kT. Michel, Kapfer & Krauth, J. Chem. Phys. 140,
        054116 (2014), doi:10.1063/1.4863991, the pressure from the lifting
        events: βP/ρ = ⟨x_final − x_initial⟩/ℓ with x_final − x_initial =
        ℓ + Σ e·(c_j − c_i) the chain's displacement with every lift's jump
        from one centre to the next.

        Derivation (hard spheres, any radii): the virial gives
        Z = 1 + (2π/3)·ρ·Σ_ab x_a x_b σ_ab³ g_ab(σ_ab⁺) (x_a number fractions,
        σ_ab = r_a + r_b). A sphere of kind a moved by ds along e meets the
        contact surfaces of kind b at ρ_b g_ab(σ_ab⁺)·σ_ab²·∫cosθ dΩ·ds =
        π σ_ab² ρ_b g_ab ds (front hemisphere, θ from e), and the projected
        distance at a lift is σ_ab cosθ with mean ∫cos²θ dΩ/∫cosθ dΩ =
        (2/3)σ_ab; the active sphere is uniform over the spheres (the lifted
        measure is uniform), so Σ e·(c_j − c_i)/ℓ → (2π/3)·ρ·Σ x_a x_b σ_ab³
        g_ab = Z − 1. For equal spheres Z = 1 + 4·p·g(2R⁺), as
        :mod:`analysis.pressure`. Chains along a closed axis (walls) are left
        out: that is not the bulk pressure.

        Parameters
        ----------
        since : dict, optional
            An earlier :meth:`stats` of this engine: Z from the chains made
            after it only (e.g. after the burn-in).

        Returns
        -------
        float or None
            Z, or None when no chain along a periodic axis was made (in that
            interval) or the move rule is not ``event-chain``.
        """
        if self._move != EVENT_CHAIN:
            return None
        count = int(self._counters[chains.PERIODIC_CHAINS])
        lifts, length = float(self._sums[chains.LIFT_SUM]), float(self._sums[chains.LENGTH_SUM])
        if since is not None:
            count -= since["periodic_chains"]
            lifts -= since["lift_sum"]
            length -= since["periodic_length"]
        return 1.0 + lifts / length if count > 0 and length > 0 else None

    def memory_bytes(self) -> int:
        """Bytes held by the state arrays."""
        arrays = (self._S, self._nbr, self._cells, self._ccount,
                  self._cell_of, self._perm, self._inv, self._radii)
        return int(sum(a.nbytes for a in arrays))

    def __setstate__(self, state):
        """Restore a saved state (unpickling, a checkpoint): checked, then the 64-byte alignment of the rows.

        Raises
        ------
        InputError
            A state the kernels could not run safely (see :meth:`check_state`).
        """
        self.__dict__.update(state)
        self.check_state()
        self._S = _aligned_copy(self._S)
        self._nbr = _aligned_copy(self._nbr)

    def check_state(self) -> None:
        """Raise InputError unless every index the kernels follow stays inside its array.

        The state of a saved engine comes from a file: before a kernel reads
        it, the rows ``S`` (N×8, finite), the Verlet lists (lengths and
        entries), the cells (counts, members, each sphere's cell), the box and
        cell grid (recomputed from the box, radii and skin), the look-ahead
        picks, the current sequence and the permutations are checked against
        the number of spheres N; a state that fails is refused whole.
        """
        def need(ok, what):
            if not ok:
                raise InputError(f"saved Monte Carlo state: {what}")

        n = self._n
        need(isinstance(n, int) and n > 0, "no spheres")
        S, nbr, cells, ccount, cell_of = self._S, self._nbr, self._cells, self._ccount, self._cell_of
        need(S.dtype == np.float64 and S.shape == (n, 8) and np.all(np.isfinite(S[:, :7])), "rows S")
        need(self._radii.shape == (n,) and np.array_equal(S[:, 3], self._radii[self._perm]), "radii")
        need(np.array_equal(np.sort(self._perm), np.arange(n)) and np.array_equal(self._inv[self._perm],
                                                                                  np.arange(n)), "permutations")
        need(nbr.dtype == np.int32 and nbr.ndim == 2 and nbr.shape[0] == n and nbr.shape[1] >= 2, "list shape")
        lengths = nbr[:, 0]
        need(np.all((lengths >= 0) & (lengths < nbr.shape[1])), "list lengths")
        used = np.arange(1, nbr.shape[1]) <= lengths[:, None]
        need(np.all((nbr[:, 1:] >= 0) & (nbr[:, 1:] < n) | ~used), "list entries")
        box, ncell = _box_arrays(self._lo, self._hi, self._periodic, 2.0 * float(self._radii.max()) + self._skin
                                 + 2.0 * self._margin, n, self._container)
        need(np.array_equal(box, self._box) and np.array_equal(ncell, self._ncell), "box and cells")
        m = int(np.prod(ncell))
        need(cells.dtype == ccount.dtype == cell_of.dtype == np.int32 and cells.shape[0] == m == ccount.shape[0]
             and cell_of.shape == (n,), "cell arrays")
        need(np.all((ccount >= 0) & (ccount <= cells.shape[1])) and np.all((cell_of >= 0) & (cell_of < m)),
             "cell counts")
        members = np.arange(cells.shape[1]) < ccount[:, None]
        need(np.all((cells >= 0) & (cells < n) | ~members), "cell members")
        seq, ring = self._seq, self._ring
        need(seq.shape == (3,) and ring.shape == (kernel.AHEAD,) and 0 <= seq[0] < n and seq[1] >= 0
             and 0 <= seq[2] < kernel.AHEAD, "current sequence")
        if self._move == EVENT_CHAIN:
            need(np.array_equal(self._codes, chains.direction_codes(self._periodic)), "chain directions")
        else:
            need(np.all((ring >= 0) & (ring < n)), "look-ahead picks")
        need(self._counters.dtype == np.int64 and np.all(self._counters >= 0), "counters")
        need(self._schedule == SEQUENTIAL or (self._schedule == CHECKERBOARD and self._move == "metropolis"),
             "schedule")
        need(np.array_equal(self._grid, _domain_grid(self._lo, self._hi, self._periodic, n, float(self._radii.max()),
                                                     self._skin, self._margin, self._box)), "domains")
        need(isinstance(self._sweeps, int) and 0 <= self._sweeps <= self.trial_moves // n
             and isinstance(self._threads, int) and self._threads >= 1 and self._outside.shape == (1,)
             and self._outside.dtype == np.int64 and 0 <= self._outside[0] <= self.trial_moves,
             "sweeps, threads and domain counts")

    def __repr__(self):
        return (f"MonteCarlo(n={self._n}, move={self._move!r}, step={self._step:.6g}, "
                f"sweeps_done={self.sweeps_done:.6g}, acceptance={self.acceptance:.4f})")


# ---------------------------------------------------------------------- helpers
def default_skin(move, step, r_mean, number_density):
    """Verlet skin that minimised the cost per trial move in benchmarks/mc_throughput.py.

    A re-listing (slow path) costs some 30 list checks or more, so the skin
    must keep it rare: its rate falls like a·step²/skin² (a the acceptance)
    while the lists grow like (2R + skin)³. Measured best (N = 1e4,
    p = 0.3–0.55, FCC start, a shared machine):

    paper: max(R, 4·step); a sequence moves ≤ repeats·step in a line.
    metropolis: max(s₁₂, 2.7·√(step·R)), at most 3·R (1.2·R at step R/5,
    0.85·R at R/10), where s₁₂ makes the lists of a fluid hold about 12
    spheres, (4/3)·π·ρ·(2R + s₁₂)³ = 12 (ρ the number density): at low
    density spheres travel far between contacts.
    (R = R_mean; length units.)
    """
    if move == "paper":
        return max(r_mean, 4.0 * step)
    if move == EVENT_CHAIN:
        return r_mean
    twelve = (12.0 / (4.0 / 3.0 * math.pi * number_density)) ** (1.0 / 3.0) - 2.0 * r_mean
    return min(max(twelve, 2.7 * math.sqrt(step * r_mean)), 3.0 * r_mean)


_NO_PCG = np.zeros(0, np.uint64)
_WORD = (1 << 64) - 1


def _pcg_state(rng):
    """rng's PCG64 state as the kernel's uint64 [s_lo, s_hi, inc_lo, inc_hi] (empty for another bit generator)."""
    state = rng.bit_generator.state
    if state["bit_generator"] != "PCG64":
        return _NO_PCG
    s, inc = state["state"]["state"], state["state"]["inc"]
    return np.array([s & _WORD, s >> 64, inc & _WORD, inc >> 64], np.uint64)


def _set_pcg_state(rng, pcg):
    """Hand the state advanced by the kernel back to rng (nothing for an empty ``pcg``)."""
    if pcg.size:
        state = rng.bit_generator.state
        state["state"]["state"] = int(pcg[0]) | int(pcg[1]) << 64
        rng.bit_generator.state = state


def _domain_grid(lo, hi, periodic, n, r_max, skin, margin, box):
    """Checkerboard domains (:func:`packing._mc_parallel_kernel.domain_grid`) at least
    max(4·r_max + 3·skin, 2·h + skin/2) wide, h the largest Verlet cell side (plus margins), and
    near D_t = (K·V/N)^(1/3) wide, K = ``DOMAIN_SPHERES`` spheres in a domain on average (V the box
    volume, N the spheres)."""
    cell = float(np.max(1.0 / box[7]))
    width = max(4.0 * r_max + 3.0 * skin, 2.0 * cell + 0.5 * skin) + 4.0 * margin
    target = (DOMAIN_SPHERES * float(np.prod(np.asarray(hi, float) - np.asarray(lo, float))) / n) ** (1.0 / 3.0)
    return parallel.domain_grid(lo, hi, periodic, width * (1.0 + 1e-9), target)


def _max_events(chain_length):
    """Lifts and reflections after which a chain is cut: 10⁴ + 10³ per R_mean of chain length.

    Fluids make some 3·p·g(2R⁺) lifts per R of chain (2.2 at p = 0.3, 24 at
    0.55, about 45 at 0.6): the limit is over 20 times that; it only stops
    chains that make no headway (jammed columns).
    """
    return int(min(1e4 + 1e3 * chain_length, 2.0**62))


def _positive_float(name, value):
    value = float(value)
    if not (math.isfinite(value) and value > 0.0):
        raise InputError(f"{name} must be a finite length > 0, got {value:g}")
    return value


def _count(name, value, minimum):
    """An integer ≥ minimum (integral floats accepted, e.g. from a YADE table)."""
    if isinstance(value, bool) or not isinstance(value, (Integral, float)) \
            or value != value // 1 or value < minimum:
        raise InputError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def _tuning_sweeps(value):
    """⌊tune_sweeps⌋ for a finite real tune_sweeps ≥ 0."""
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise InputError(f"tune_sweeps must be a number >= 0, got {value!r}") from None
    if not (math.isfinite(value) and value >= 0.0):
        raise InputError(f"tune_sweeps must be a finite number >= 0, got {value:g}")
    return int(math.floor(value))


def _check_box(packing, r_max):
    """Periodic sides ≥ 2·r_max; on closed axes lo + r ≤ x ≤ hi − r."""
    lo, hi = packing.lo, packing.hi
    for a in range(3):
        if packing.periodic[a]:
            if hi[a] - lo[a] < 2.0 * r_max:
                raise InputError(
                    f"periodic box side {hi[a] - lo[a]:g} along {_AXES[a]} is smaller than the largest "
                    f"sphere diameter {2.0 * r_max:g} (a sphere would overlap its own image)")
            continue
        x, r = packing.centres[:, a], packing.radii
        bad = np.flatnonzero((x < lo[a] + r) | (x > hi[a] - r))
        if bad.size:
            i = int(bad[0])
            raise InputError(
                f"sphere {i} (centre {_AXES[a]} = {x[i]:g}, radius {r[i]:g}) crosses the wall of the "
                f"non-periodic axis {_AXES[a]} (box [{lo[a]:g}, {hi[a]:g}])")


def _aligned_empty(shape, dtype, align=64):
    """Uninitialised C array whose data start on an ``align``-byte boundary."""
    dtype = np.dtype(dtype)
    nbytes = int(np.prod(shape)) * dtype.itemsize
    raw = np.empty(nbytes + align, np.uint8)
    offset = (-raw.ctypes.data) % align
    return raw[offset:offset + nbytes].view(dtype).reshape(shape)


def _aligned_copy(array):
    out = _aligned_empty(array.shape, array.dtype)
    out[...] = array
    return out


_MIN_CELL_LIMIT = 4096


def _box_arrays(lo, hi, periodic, min_cell, n, container=(0.0, 0.0, np.inf)):
    """The kernel's box rows (see packing._mc_kernel; row 8 the container's (c_x, c_y, R_c)) and cells per axis.

    Cells are at least ``min_cell`` wide, and widened uniformly when needed so
    that there are at most max(4096, 16·N) of them: memory stays O(N) in
    dilute boxes (a cell may hold several spheres).
    """
    length = hi - lo
    inf = np.inf
    box = np.empty((9, 3))
    limit = max(_MIN_CELL_LIMIT, 16 * n)
    min_cell = max(min_cell, float(np.prod(length) / limit) ** (1.0 / 3.0))
    ncell = np.maximum(1, np.floor(length / min_cell)).astype(np.int64)
    for a in range(3):
        if periodic[a]:
            box[:8, a] = (lo[a], hi[a], length[a], 0.5 * length[a], -inf, inf, lo[a], 0.0)
        else:
            box[:8, a] = (-inf, inf, length[a], inf, lo[a], hi[a], lo[a], 0.0)
    box[7] = ncell / length
    box[8] = container
    return box, ncell


def _cell_ids(centres, box, ncell):
    """Linear cell index (x fastest) of each centre, as kernel.cell_index."""
    c = ((centres - box[6]) * box[7]).astype(np.int64)
    c = np.clip(c, 0, ncell - 1)
    return c[:, 0] + ncell[0] * (c[:, 1] + ncell[1] * c[:, 2])
