"""Structure simulation under histogram control: annealing translations (method step 7).

Hard-sphere random translations whose range decays like a cooling schedule
and which are accepted only when they do not take the simulated local-number
histograms away from the reference ones (Delarue & Jeulin 2001):

* trial i of N (i = 0 … N − 1) picks a sphere uniformly at random and a
  displacement uniform in the ball of radius
  **d(i) = d0·exp(−α·i/N)** (length units);
* it is accepted iff the sphere overlaps no other (``|c_i − c_j|`` ≥ r_i + r_j,
  touching allowed) and stays inside the walls of closed axes, **and** the
  distance d between the reference and simulated histograms does not
  increase, Δd ≤ τ (default), or, with ``strict=True`` (the paper's
  wording), decreases, Δd < −τ; τ = 10⁻¹² absorbs the rounding of Δd;
* the run stops after N trials or as soon as d ≤ ε.

So d is non-increasing along the run (up to τ per accepted trial).

Defaults, from the measurements of ``benchmarks/annealing_speed.py``
(``benchmarks/results/annealing_speed.md``: final distance over initial
distance for an isotropic 40 % and a flat-aggregate 35 % reference, about
1000 spheres, d0 ∈ {0.5, 1, 2, 4}·R̄, α ∈ {0, 1, 2, 4.6, 8}, 25 or 100
trials per sphere):

* **d0 = R̄** (the mean radius) and **α = 2**, so that the range ends at
  d(N) = e⁻²·R̄ ≈ 0.14·R̄, about the gap between neighbours at p = 0.35–0.45.
  The rule is a descent without temperature: long moves are wasted on
  overlaps (d0 = 2·R̄ is refused 99 % of the time at p = 0.4 in the first
  fifth of the run), and moves much shorter than the gaps cannot carry a
  sphere to another window, so cooling down to the paper's Monte Carlo step
  R̄/50 (α = ln(d0·50/R̄)) only slows the descent: for the aggregates at
  100 trials per sphere it ends at 0.20–0.22·d_0 against 0.07·d_0 here.
* **N = 100 trials per sphere**: for the aggregates the distance falls to
  0.52·d_0 after the paper's 25 trials per sphere (N = 25000 for about 1000
  spheres) and to 0.07·d_0 after 100, which take about a second.
* **Rule "does not increase"**: the paper's strict "decreases" refuses the
  neutral moves (which leave every window count unchanged), so spheres stop
  diffusing; it accepts < 1 % of the trials instead of ~30 % and ends
  higher (0.32·d_0 against 0.07·d_0 for the aggregates, 0.17 against 0.13
  for the isotropic reference, default schedule).

The histograms are not computed here: the caller injects a
:class:`HistogramControl` (numba-jitted update functions and their state
arrays, e.g. from ``analysis.histograms.WindowCounts``), so that this module
depends on numpy, scipy and numba only. Every trial costs two incremental
histogram updates (four if rejected), never a recount.

Examples
--------
>>> control = window_control(window_counts)            # doctest: +SKIP  (workflows glue)
>>> run = Annealing(start, control, seed=1)       # N = 100·n, d0 = R̄, α = 2
>>> run.run()
>>> run.packing, run.distance, run.history
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from numbers import Integral
from typing import Callable

import numba
import numpy as np
from numba import types

from . import _annealing_kernel as kernel
from .errors import InputError
from .model import Packing
from .montecarlo import MonteCarlo, TrialCounts
from . import twopoint_control
from .twopoint_control import TwoPointTarget

#: Rounding tolerance τ of the acceptance rule (distance units).
TOLERANCE = 1e-12
#: Default trials per sphere (Delarue & Jeulin used 25: N = 25000 for about 1000 spheres).
STEPS_PER_SPHERE = 100
#: Default decay rate α of the range.
ALPHA = 2.0
# trials per kernel call (progress bars, Ctrl-C); results do not depend on it
_CHUNK = 1 << 18
# rows of the distance history by default
_RECORDS = 1000


@dataclass(frozen=True)
class HistogramControl:
    """A histogram controller, injected into the annealing and deletion kernels.

    Attributes
    ----------
    move : numba dispatcher
        ``move(x_old, x_new, *state()) -> (Δd, top)``: move a centre (both
        positions wrapped into the box) and return the change of distance and
        the largest window count reached.
    update : numba dispatcher
        ``update(x, sign, *state()) -> (Δd, top)``: add (+1) or remove (−1) a centre.
    state : callable
        Returns the tuple of state arrays of ``move``/``update`` (fetched
        again after ``grow``).
    capacity : callable
        Returns the largest count the state can hold before ``grow``.
    grow : callable
        ``grow(top)`` enlarges the state so that counts up to ``top`` fit
        (it may replace the arrays).
    distance : callable
        Returns the distance recomputed from the current state (exact; used
        at the start and for checks).
    """

    move: object
    update: object
    state: Callable[[], tuple]
    capacity: Callable[[], int]
    grow: Callable[[int], None]
    distance: Callable[[], float]


def default_d0(radii) -> float:
    """d0 = R̄ (length units), R̄ the mean radius."""
    return float(np.mean(radii))


class Annealing(TrialCounts):
    """Annealing translations of a hard-sphere packing under histogram control.

    Parameters
    ----------
    packing : Packing
        Initial structure: overlap-free, inside the walls (its centres must be
        those the controller counts).
    control : HistogramControl
        Histogram controller holding the reference and the counts of
        ``packing``.
    steps : int, optional
        N, the number of trials of the schedule (default 100·n).
    d0 : float, optional
        Initial range (length units), default R̄.
    alpha : float, optional
        Decay rate α ≥ 0 of d(i) = d0·exp(−α·i/N), default 2.
    strict : bool
        Accept only trials that decrease the distance (the paper's rule);
        default: trials that do not increase it.
    epsilon : float
        Stop when the distance is ≤ ε (default 0: run all N trials, unless the
        distance reaches 0).
    seed : int
        Seed of ``np.random.Generator(np.random.PCG64(seed))``, which draws
        every trial: it determines the whole run.
    skin : float, optional
        Verlet skin of the overlap test (length units), default 0.8·R̄;
        affects speed only.
    records : int
        Rows of the distance history (one every ⌈N/records⌉ trials, plus the
        start).
    tolerance : float
        τ of the acceptance rule (distance units).
    container : Container, optional
        Region every sphere must stay wholly inside (:mod:`packing.container`,
        e.g. the cylinder of a specimen); a move leaving it is rejected.
        Default: the box.
    two_point : TwoPointTarget, optional
        Two-point control (:mod:`packing.twopoint_control`): trials are judged
        on Δd + W·Δd_2pt, d_2pt the distance between the reference and the
        simulated B(h) along x, y, z (incremental, exact); W = 0 records d_2pt
        without controlling by it. Default: histogram control alone.

    Notes
    -----
    The hard-sphere state (rows, Verlet lists, cells) is built by
    :class:`packing.montecarlo.MonteCarlo` (``kernel_state``/``adopt_lists``)
    and the overlap test and re-listing are those of :mod:`packing._mc_kernel`. The whole state lives
    in the object: ``run(a); run(b)`` equals ``run(a + b)``.
    """

    _TRIALS, _ACCEPTED = kernel.TRIALS, kernel.ACCEPTED

    def __init__(self, packing: Packing, control: HistogramControl, *, steps=None, d0=None, alpha=None,
                 strict=False, epsilon=0.0, seed=0, skin=None, records=_RECORDS, tolerance=TOLERANCE,
                 container=None, two_point=None):
        if not isinstance(packing, Packing):
            raise InputError(f"Annealing needs a Packing, got {type(packing).__name__}")
        if not isinstance(control, HistogramControl):
            raise InputError(f"Annealing needs a HistogramControl, got {type(control).__name__}")
        if two_point is not None and not isinstance(two_point, TwoPointTarget):
            raise InputError(f"two_point must be a TwoPointTarget, got {type(two_point).__name__}")
        if packing.n == 0:
            raise InputError("packing has no spheres to move")
        radii = packing.radii
        self._steps = STEPS_PER_SPHERE * packing.n if steps is None else _count("steps", steps, 1)
        self._d0 = default_d0(radii) if d0 is None else _non_negative("d0", d0)
        self._alpha = ALPHA if alpha is None else _non_negative("alpha", alpha)
        self._strict = bool(strict)
        self._epsilon = _non_negative("epsilon", epsilon)
        self._tol = _non_negative("tolerance", tolerance)
        self._seed = _count("seed", seed, 0)
        skin = 0.8 * float(radii.mean()) if skin is None else skin
        # MonteCarlo validates the packing (overlaps, walls, box) and builds the
        # hard-sphere state in its internal order; its own generator is not used.
        self._mc = MonteCarlo(packing, seed=self._seed, skin=skin, container=container)
        self._control = control
        self._rng = np.random.Generator(np.random.PCG64(self._seed))
        self._trial = np.zeros(5)
        self._counters = np.zeros(kernel.N_COUNTERS, np.int64)
        self._two_point = None if two_point is None else (two_point.B, two_point.dh, two_point.density,
                                                          two_point.weight, two_point.region)
        self._tp = self._two_point_state()
        self._dist = np.array([float(control.distance()), self._tp_distance()])
        self._initial = float(self._dist[0])
        self._initial_2pt = float(self._dist[1])
        records = _count("records", records, 1)
        self._every = max(1, -(-self._steps // records))
        rows = self._steps // self._every + 1
        self._rec_step = np.zeros(rows, np.int64)
        self._rec_dist = np.zeros(rows)
        self._rec_dist2 = np.zeros(rows)
        self._rec_acc = np.zeros(rows, np.int64)
        self._rec_count = np.zeros(1, np.int64)
        self._status = kernel.DONE
        self._wall = 0.0
        self._grown = 0

    # ------------------------------------------------------------------ running
    def run(self, steps=None, progress=None) -> None:
        """Make the remaining trials of the schedule (or at most ``steps`` of them).

        Stops early when the distance reaches ε. ``progress`` (tqdm-like) gets
        ``update(k)`` after each chunk.
        """
        left = self._steps - self.trial_moves
        if steps is not None:
            left = min(left, _count("steps", steps, 0))
        while left > 0 and not self.converged:
            chunk = min(left, _CHUNK)
            done = self._advance(chunk)
            left -= done
            if progress is not None:
                progress.update(done)

    def _advance(self, n_moves):
        mc = self._mc
        done_total = 0
        while done_total < n_moves:
            control = self._control
            args = (*mc.kernel_state(), control.move, control.state(), self._rng, n_moves - done_total, self._steps,
                    self._d0, self._alpha, self._strict, self._tol, self._epsilon, int(control.capacity()),
                    self._trial, self._counters, self._dist, self._every, self._rec_step, self._rec_dist,
                    self._rec_acc, self._rec_count, self._two_point is not None, self._weight, self._tp,
                    self._rec_dist2)
            entry = typed_entry(kernel.anneal, args, {9: (control.move, _POINT, _POINT)}, state_at=10)
            start = time.perf_counter()
            done, status, nbr, cells = entry(*args)
            self._wall += time.perf_counter() - start
            mc.adopt_lists(nbr, cells)
            done_total += done
            self._status = status
            if status == kernel.GROW_HISTOGRAMS:
                control.grow(int(control.capacity()) + 1)
                self._grown += 1
            elif status == kernel.BELOW_EPSILON:
                break
        return done_total

    # ------------------------------------------------------------------ two-point state
    @property
    def _weight(self) -> float:
        return 0.0 if self._two_point is None else float(self._two_point[3])

    def _two_point_state(self):
        """The kernel state of the two-point control, counted from the current positions (or an empty one)."""
        if self._two_point is None:
            return twopoint_control.empty_state()
        S, *_, box = self._mc.kernel_state()[:6]
        p = self._mc.packing
        return twopoint_control.kernel_state(self.two_point_target, S, box, p.lo, p.hi, p.periodic)

    def _tp_distance(self) -> float:
        return 0.0 if self._two_point is None else twopoint_control.distance(self._tp)

    def checkpoint_state(self) -> dict:
        """The attributes to save (arrays, numbers, the generator): all but the controller; the two-point sums as None."""
        return {**{k: v for k, v in vars(self).items() if k != "_control"}, "_tp": None}

    @classmethod
    def restore(cls, saved: dict, control: HistogramControl) -> "Annealing":
        """The run of :meth:`checkpoint_state` driven by ``control`` (rebuilt on the same counts).

        The two-point sums are recounted from the positions: integer quanta,
        so they equal those of the uninterrupted run bit for bit.
        """
        run = cls.__new__(cls)
        run.__dict__.update(saved)
        run._control = control
        run._tp = run._two_point_state()
        return run

    # ------------------------------------------------------------------ results
    @property
    def packing(self) -> Packing:
        """Current structure (original sphere order, same radii and box)."""
        return self._mc.packing

    @property
    def steps(self) -> int:
        """N, the trials of the schedule."""
        return self._steps

    def range_at(self, i) -> float:
        """d(i) = d0·exp(−α·i/N) (length units)."""
        return self._d0 * math.exp(-self._alpha * float(i) / self._steps)

    @property
    def distance(self) -> float:
        """Current distance (accumulated Δd of the accepted trials from the initial distance)."""
        return float(self._dist[0])

    @property
    def two_point_distance(self) -> float:
        """Current two-point distance d_2pt (0 without two-point control)."""
        return float(self._dist[1])

    @property
    def two_point_target(self):
        """The :class:`TwoPointTarget` of the run (None without two-point control)."""
        return None if self._two_point is None else TwoPointTarget(*self._two_point)

    @property
    def two_point_curves(self):
        """Current B along x, y, z at the target's lags, shape (3, n_h) (None without two-point control)."""
        return None if self._two_point is None else twopoint_control.curves(self._tp)

    @property
    def initial_distance(self) -> float:
        """Distance at construction (from ``control.distance()``)."""
        return self._initial

    @property
    def converged(self) -> bool:
        """True once the distance is ≤ ε."""
        return self.distance <= self._epsilon

    @property
    def history(self) -> dict:
        """Distance along the run: ``step`` (trials made), ``distance``, ``accepted`` arrays.

        Row 0 is the start; then one row every ⌈N/records⌉ trials; the last
        row is the current state. With two-point control also
        ``two_point_distance``.
        """
        r = int(self._rec_count[0])
        step = np.concatenate([[0], self._rec_step[:r]])
        dist = np.concatenate([[self._initial], self._rec_dist[:r]])
        dist2 = np.concatenate([[self._initial_2pt], self._rec_dist2[:r]])
        acc = np.concatenate([[0], self._rec_acc[:r]])
        if step[-1] != self.trial_moves:
            step = np.append(step, self.trial_moves)
            dist = np.append(dist, self.distance)
            dist2 = np.append(dist2, self.two_point_distance)
            acc = np.append(acc, self.accepted)
        history = {"step": step, "distance": dist, "accepted": acc}
        if self._two_point is not None:
            history["two_point_distance"] = dist2
        return history

    def stats(self) -> dict:
        """Settings, counters and speed (JSON-friendly)."""
        c = self._counters
        wall = self._wall
        return {
            "steps": self._steps,
            "d0": self._d0,
            "alpha": self._alpha,
            "d_final": self.range_at(self._steps),
            "strict": self._strict,
            "epsilon": self._epsilon,
            "tolerance": self._tol,
            "seed": self._seed,
            "trial_moves": int(c[kernel.TRIALS]),
            "accepted": int(c[kernel.ACCEPTED]),
            "acceptance": self.acceptance,
            "rejected_overlap": int(c[kernel.OVERLAP]),
            "rejected_histogram": int(c[kernel.HISTOGRAM]),
            "slow_path_trials": int(c[kernel.SLOW]),
            "relists": int(c[kernel.RELISTS]),
            "histogram_growths": self._grown,
            "initial_distance": self._initial,
            "distance": self.distance,
            "stopped_below_epsilon": bool(self.converged and self.trial_moves < self._steps),
            "wall_time_s": wall,  # in the kernel, compilation excluded
            "trial_moves_per_s": c[kernel.TRIALS] / wall if wall > 0 else 0.0,
            "control": "histograms" if self._two_point is None else "histograms,two-point",
            **({} if self._two_point is None else {
                "two_point_weight": self._weight, "two_point_dh": float(self._two_point[1]),
                "two_point_lags": int(self._two_point[0].shape[1]),
                "initial_two_point_distance": self._initial_2pt, "two_point_distance": self.two_point_distance}),
        }

    def __repr__(self):
        return (f"Annealing(n={self._mc.n}, steps={self._steps}, done={self.trial_moves}, "
                f"distance={self.distance:.6g}, acceptance={self.acceptance:.4f})")


def anneal(packing, control, **options):
    """Run a whole :class:`Annealing` and return it (keyword options as for the class)."""
    run = Annealing(packing, control, **options)
    run.run()
    return run


# ---------------------------------------------------------------------- helpers
_POINT = types.Array(types.float64, 1, "C")


def typed_entry(kernel_fn, args, functions, state_at):
    """Compiled entry point of ``kernel_fn`` for ``args``, the injected functions typed by signature.

    A jitted function passed to a jitted function is typed by default as
    that very dispatcher, whose name holds a memory address: the on-disk cache
    of ``kernel_fn`` would then miss in every new process (and recompile for
    seconds). Here each injected function ``args[p]`` (``functions[p] =
    (dispatcher, leading argument types...)``, called as
    ``f(*leading, *args[state_at])``) is compiled for its call and typed as
    ``numba.types.FunctionType(signature)``, a type that does not depend on
    the process, so ``kernel_fn`` compiles once and is cached. The call goes
    through a function pointer (no inlining), as it would anyway.
    """
    state_types = tuple(numba.typeof(a) for a in args[state_at])
    argtys = [numba.typeof(a) for a in args]
    for p, (fn, *leading) in functions.items():
        call = tuple(leading) + state_types
        fn.compile(call)
        argtys[p] = types.FunctionType(fn.overloads[call].signature)
    return kernel_fn.compile(tuple(argtys))


def _count(name, value, minimum):
    if isinstance(value, bool) or not isinstance(value, (Integral, float)) or value != value // 1 \
            or value < minimum:
        raise InputError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def _non_negative(name, value):
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a number >= 0, got {value!r}") from None
    if not (math.isfinite(v) and v >= 0.0):
        raise InputError(f"{name} must be a finite number >= 0, got {value!r}")
    return v
