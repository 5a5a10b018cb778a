r"""Dense random packings of hard spheres by soft-sphere compression to jamming.

Protocol (:func:`jam`)
    1. **Random start.** N centres uniform in the box (a Poisson start, on
       closed axes at least one radius from the faces) with the radii scaled
       to a start fraction φ₀; the spheres overlap.
    2. **Thermal compression** (``rate`` finite). Soft spheres of harmonic
       pair energy U = ½·Σ (σ_ij − d_ij)², σ_ij = r_i + r_j (stiffness 1,
       unit masses; closed faces repel alike), are first relaxed by FIRE at
       φ₀ = 0.5 (no overlap left), then run by velocity-Verlet molecular
       dynamics (time step 0.3, collision half-period π/√2)
       at a constant kinetic temperature T while every diameter grows
       at the rate ``rate``·v_T in units of the mean diameter σ̄ per time
       σ̄/v_T (v_T = √(T/m)): the Lubachevsky–Stillinger growth rate
       (Lubachevsky & Stillinger 1990; Skoge, Donev, Stillinger & Torquato
       2006) in its usual dimensionless units. T is set so that a collision
       overlaps by about 1 % of σ̄ (hard spheres up to that softness). The run
       stops when the compressibility factor Z = P·V/(N·k_B·T) reaches 100:
       the fluid has fallen out of equilibrium and is near its jamming basin.
       A slower rate gives the fluid time to rearrange and a denser packing,
       until monodisperse spheres crystallise (measured at N = 10⁴: φ =
       0.643, 0.6455, 0.648 at 3·10⁻², 10⁻², 3·10⁻³, Q6 ≤ 0.021; lognormal
       radii of σ/⟨R⟩ = 0.2 at N = 2000: 0.654 and 0.661 at 3·10⁻², 10⁻³).
       ``rate=None`` skips this step: an infinitely fast quench from the
       Poisson start at φ₀ = 0.64 (O'Hern, Silbert, Liu & Nagel 2003).
    3. **Jamming point.** Energy minimisation by FIRE (Bitzek, Koskinen,
       Gähler, Moseler & Gumbsch 2006, PRL 97, 170201, in the FIRE 2.0 form of
       Guénolé et al. 2020, Comput. Mater. Sci. 175, 109584) at fixed radii
       decides each φ: *unjammed* when the energy per sphere falls below
       10⁻²⁰·σ̄² or the mean overlap drains below p*/10 (no force network),
       *jammed* when the forces balance (rms force below 10⁻² of the mean
       contact force) with a finite energy. The mean relative overlap of a
       jammed state, p = ⟨(σ_ij − d_ij)⟩/σ̄, grows linearly above the
       jamming point φ_J (harmonic spheres; O'Hern, Silbert, Liu & Nagel
       2003, PRE 68, 011306), so the search is a secant on p(φ) from the
       jammed side, p* = 3·10⁻⁴, bracketed by bisection with the unjammed
       states (O'Hern's protocol). Each trial aims at max(p*/2, p/4) from
       the least compressed jammed state (pressure p) and starts from it, so
       all of them stay in one basin: a decompression by factors of at most
       4 in pressure keeps most contacts closed, and each minimisation short
       (one jump to p*/2 opens nearly every contact and FIRE must rebuild the
       network from a few overlaps, several times slower). It stops at the
       first jammed state with p ≤ p*.
    4. **Exact hard spheres.** The radii of that state are shrunk by 2p
       (relative; about its distance to φ_J) and FIRE drains the overlaps
       left until the largest is below p·σ̄/10 (at most 5000 steps); the
       drained state, or the jammed one if it is denser once exact, is then
       shrunk by the smallest ratio d_ij/σ_ij (and distance to a face / r_i):
       the largest overlap becomes a contact and every other pair a gap ≥ 0,
       decided on the exact rule d² ≥ (r_i + r_j)² of the API. The result
       is a hard-sphere packing about 2·10⁻⁴ below the φ of the jammed soft
       state (a uniform shrink of the jammed state by its largest overlap,
       about 7·p, would lose 10⁻³ more), its former contacts within
       ``contact_tolerance`` (1.5 times the largest relative overlap of the
       jammed state) of touching.
    5. **Certificate.** The packing returned is ``jammed`` only if its
       contact network at ``contact_tolerance``, rattlers removed, is
       isostatic (:func:`packing.contacts.contact_network`, the rule of
       :func:`analysis.jamming_certificate.certify`, which therefore agrees
       with ``jammed`` given ``contact_tolerance`` and ``pressure``). Force
       balance to 10⁻² is not rigidity: at small N a balanced network is
       sometimes still hypostatic, its soft modes relaxing slowly (N = 200,
       20 seeds at each of the rates 1, 0.3, 0.1 and the quench, for equal
       spheres, lognormal σ/⟨R⟩ = 0.2 and walled boxes: 7 of 240 runs;
       equal spheres, 100 seeds at each of six rates from 1 to 0.03: 1 of
       600, rate 0.03 seed 25 with 570 contacts < 571). Steps 3–4
       then run again from the same jammed state, each balanced state of a
       hypostatic network minimised on at force tolerances 10 times
       smaller (to 10⁻⁶) until its overlapping network is isostatic, or
       else counted as unjammed; a packing that still fails is returned
       with ``jammed`` False and ``decided_by`` saying so.

With ``target_density`` the compression stops at that fraction (the thermal
run at or just below it, then a rescale): FIRE removes every overlap there
(unjammed: the radii are then set to give φ exactly, or short of it by
3·δ/σ_ij relative, δ ≤ √(8·10⁻²⁰·N)·R̄ the largest overlap FIRE leaves
below its zero-energy threshold: φ within 10⁻⁶ of the target for
N ≤ 10⁵ and radii above 0.3·R̄), or, if the target lies above this
packing's jamming point, the search of step 3 returns the jammed packing
below it (``target_reached`` False). The result never exceeds the target.

Units: internally the mean radius is 1 and the box is fixed; the packing is
returned scaled so that its radii are the given ones (box and centres
scaled, the radii untouched), then checked on the exact rule in those
coordinates (a rounding overlap enlarges the box by a few ulps).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from . import _jamming_kernel as kernel
from .contacts import contact_network
from .errors import InputError
from .model import Packing, wrap_into_box

#: Default Lubachevsky–Stillinger rate of the thermal compression (step 2).
DEFAULT_RATE = 3e-2
#: Volume fraction of the Poisson start (rate None: the quench; else before the thermal run).
QUENCH_START = 0.64
THERMAL_START = 0.5
#: Mean relative overlap at which the jamming search stops (step 3).
TARGET_OVERLAP = 3e-4
#: Energy per sphere (units of σ̄²) below which a state is unjammed.
ENERGY_ZERO = 1e-20
#: rms force / mean contact force below which a jammed state is balanced.
FORCE_TOLERANCE = 1e-2
#: Compressibility factor at which the thermal compression stops.
PRESSURE_STOP = 100.0
#: Collision overlap of the thermal run as a fraction of the mean diameter: T = (THERMAL_OVERLAP·σ̄)².
THERMAL_OVERLAP = 0.01
_SKIN = 0.3          # Verlet skin of FIRE (units of the mean radius)
_SKIN_MD = 0.5       # of the thermal run: its fastest spheres cross a skin in a few steps, a list build costs ~10 steps
_MD_DT = 0.3          # MD time step (unit mass and stiffness: collision half-period π/√2 ≈ 2.2)
_FIRE_DT = 0.1
_FIRE_DT_MAX = 0.5
_FIRE_STEPS = 200_000  # per minimisation
_SEARCH_LIMIT = 80
_RIGID_DECADES = 4    # a balanced hypostatic network is minimised on at force tolerances down to 1e-4 of FORCE_TOLERANCE
_SETTLE_SHRINK = 2.0  # step 4: relative radius shrink, in units of the mean relative overlap p
_SETTLE_LEFT = 0.1    # step 4: FIRE drains until the largest overlap is below this times p·σ̄
_SETTLE_STEPS = 5000
_DECOMPRESSION = 4.0  # each trial of the search aims at no less than 1/4 of the pressure it starts from
_SAMPLE_EVERY = 200


@dataclass(frozen=True, eq=False)
class JammingResult:
    """Outcome of :func:`jam`.

    Attributes
    ----------
    packing : Packing
        Hard spheres (no overlap on the exact rule), radii as given.
    density : float
        Volume fraction reached.
    jammed : bool
        The packing is at its jamming point: a jammed soft state and the
        isostatic counting on the returned packing's contact network at
        ``contact_tolerance`` (module docstring, step 5).
    decided_by : str
        How ``jammed`` was decided (one line).
    target_density : float or None
    target_reached : bool or None
        Whether ``target_density`` was reached (None without a target).
    pressure : float
        Mean relative overlap p of the soft-sphere state the packing was made
        from (0 when unjammed).
    history : dict of ndarray
        ``thermal``: rows (MD step, φ, Z) of the thermal compression;
        ``minimisations``: rows (φ, jammed 0/1, p, energy per sphere, FIRE
        steps) of every minimisation, in order.
    min_gap_ratio : float
        Smallest d_ij/(r_i + r_j) and distance to a face / r_i of the result
        (≥ 1), from the kernel.
    contact_tolerance : float
        Relative gap within which the force network of the soft state lies
        after the overlap removal: 1.5·(largest relative overlap of the
        jammed soft state, or removed by the final shrink), at least 1e-9. Give it to :func:`analysis.jamming_certificate.certify`.
    steps : dict
        MD and FIRE steps, and the neighbour list builds of both.
    wall_time : float
        Seconds.
    rate : float or None
        Compression rate used.
    seed : int
    """

    packing: Packing
    density: float
    jammed: bool
    decided_by: str
    target_density: float | None
    target_reached: bool | None
    pressure: float
    history: dict = field(repr=False)
    min_gap_ratio: float
    contact_tolerance: float
    steps: dict
    wall_time: float
    rate: float | None
    seed: int

    def summary(self) -> dict:
        """JSON-ready record (no arrays)."""
        return {
            "density": self.density, "jammed": self.jammed, "decided_by": self.decided_by,
            "target_density": self.target_density, "target_reached": self.target_reached,
            "pressure": self.pressure, "min_gap_ratio": self.min_gap_ratio,
            "contact_tolerance": self.contact_tolerance, "steps": dict(self.steps),
            "minimisations": int(len(self.history["minimisations"])), "wall_time": self.wall_time,
            "rate": self.rate, "seed": self.seed, "n": self.packing.n,
        }


class _SoftSpheres:
    """Arrays of the kernel and the calls on them (internal order, box corner at the origin)."""

    def __init__(self, x, r0, box, periodic, r_scale_max):
        self.x = np.ascontiguousarray(x, dtype=np.float64)
        self.r0 = np.ascontiguousarray(r0, dtype=np.float64)
        self.box = kernel.box_rows(box, periodic)
        self.scale = 1.0
        self.r = self.r0.copy()
        n = len(self.r0)
        self.skin = _SKIN * float(self.r0.mean())
        self.skin_md = _SKIN_MD * float(self.r0.mean())
        cut = 2.0 * float(self.r0.max()) * r_scale_max + self.skin_md
        edges = self.box[0]
        if np.any(np.asarray(periodic) & (edges < 2.0 * cut)):
            raise InputError(f"the periodic box {edges.min():.4g} is shorter than twice the interaction range "
                             f"{cut:.4g}: use more spheres")
        self.nbr = np.zeros((n, 16), np.int32)
        self.cnt = np.zeros(n, np.int32)
        self.x_ref = np.zeros((n, 3))
        self.sums = np.zeros(8)
        self.md_steps = 0
        self.fire_steps = 0
        self.list_builds = 0
        self.overlap_floor = 0.0
        self.largest_stop = 0.0
        self.force_tolerance = FORCE_TOLERANCE
        self.rigid = False  # jammed states must have an isostatic force network (step 3's second search)

    @property
    def volume(self) -> float:
        return float(np.prod(self.box[0]))

    @property
    def density(self) -> float:
        return float(4.0 / 3.0 * math.pi * np.sum(self.r**3) / self.volume)

    def set_scale(self, scale):
        self.scale = float(scale)
        self.r = self.r0 * self.scale

    def _grow_lists(self, skin=None):
        """Build the lists (skin: default that of FIRE), widening them until none is cut."""
        while True:
            longest = kernel.build_lists(self.x, self.r, self.box, self.skin if skin is None else skin, self.nbr,
                                         self.cnt, self.x_ref)
            if longest <= self.nbr.shape[1]:
                return
            self.nbr = np.zeros((len(self.r), int(16 * math.ceil((longest + 4) / 16))), np.int32)

    def minimise(self, max_steps=_FIRE_STEPS):
        """FIRE at the current radii; returns (status, steps)."""
        total = 0
        while True:
            status, steps = kernel.fire_minimise(self.x, self.r, self.box, self.skin, self.nbr, self.cnt,
                                                 self.x_ref, max_steps - total, ENERGY_ZERO * 4.0,
                                                 self.overlap_floor, self.largest_stop, self.force_tolerance,
                                                 _FIRE_DT, _FIRE_DT_MAX, self.sums)
            total += steps
            self.list_builds += int(self.sums[6])
            if status != kernel.LIST_OVERFLOW:
                self.fire_steps += total
                return status, total
            self._grow_lists()

    def compress(self, rate, density_stop, seed):
        """Thermal compression (module docstring, step 2); returns samples (step, φ, Z)."""
        n = len(self.r)
        temperature = (THERMAL_OVERLAP * 2.0) ** 2
        rng = np.random.Generator(np.random.PCG64(seed))
        v = rng.standard_normal((n, 3)) * math.sqrt(temperature)
        v -= v.mean(axis=0)
        growth = rate * math.sqrt(temperature) / 2.0
        steps_needed = math.log(density_stop / self.density) / (3.0 * math.log1p(growth * _MD_DT))
        max_steps = int(steps_needed)  # stops at or just below density_stop (a target is then met by a rescale)
        samples = np.zeros((max_steps // _SAMPLE_EVERY + 3, 3))
        written = 0
        taken = 0
        while True:
            status, steps, count = kernel.compress_md(
                self.x, v, self.r, self.box, self.skin_md, self.nbr, self.cnt, self.x_ref, temperature,
                growth, _MD_DT, max_steps - taken, density_stop, PRESSURE_STOP, _SAMPLE_EVERY, samples[written:],
                self.sums)
            taken += steps
            written += count
            self.list_builds += int(self.sums[6])
            if status != kernel.LIST_OVERFLOW:
                break
            self._grow_lists(self.skin_md)
        self.md_steps += taken
        self.set_scale(float(np.mean(self.r / self.r0)))
        return samples[:written]

    def mean_overlap(self) -> float:
        """p = mean over contacts of the overlap / σ̄ (σ̄ = 2·mean radius), from the last kernel call."""
        contacts = self.sums[2]
        return float(self.sums[3] / contacts / (2.0 * self.r.mean())) if contacts > 0 else 0.0

    def energy_per_sphere(self) -> float:
        """U/N in units of σ̄² (last kernel call)."""
        return float(self.sums[0] / len(self.r) / (2.0 * self.r.mean()) ** 2)

    def network(self):
        """Force network of the current state: its overlapping pairs and faces, rattlers removed."""
        periodic = self.box[1] > 0.0
        centres = np.where(periodic, self.x, np.clip(self.x, 0.0, self.box[0]))
        return contact_network(Packing(centres, self.r, np.zeros(3), self.box[0], periodic), 0.0)

    def gap_ratio(self) -> float:
        """min d_ij/σ_ij (and face distance / r_i) of the current state (fresh lists)."""
        self._grow_lists()
        return float(kernel.gap_ratio(self.x, self.r, self.box, self.nbr, self.cnt))


def _bounded(name, value, lo, hi):
    """float(value) with lo < value ≤ hi, else a one-line InputError."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a number, got {value!r}") from None
    if not (math.isfinite(x) and lo < x <= hi):
        raise InputError(f"{name} must be in ({lo:g}, {hi:g}], got {value!r}")
    return x


def _validate(radii, periodic, rate, target_density, seed):
    r = np.asarray(radii, dtype=np.float64).reshape(-1)
    if r.size < 2:
        raise InputError(f"jamming needs at least 2 spheres, got {r.size}")
    if not np.all(np.isfinite(r)) or np.any(r <= 0):
        raise InputError("jamming radii must be finite and > 0")
    if float(r.max()) > 20.0 * float(r.mean()):
        raise InputError(f"largest radius {r.max():g} exceeds 20 times the mean {r.mean():g}: cell lists would "
                         "be too coarse for the small spheres")
    per = np.array(periodic, dtype=bool).reshape(-1)
    if per.shape != (3,):
        raise InputError(f"periodic must have 3 flags, got {per.size}")
    if rate is not None:
        rate = _bounded("compression rate", rate, 0.0, 1.0)
    if target_density is not None:
        target_density = _bounded("target density", target_density, 0.0, 0.9)
    if isinstance(seed, bool) or int(seed) != seed or seed < 0:
        raise InputError(f"seed must be an integer >= 0, got {seed!r}")
    return r, per, rate, target_density, int(seed)


def _start(r0, periodic, rng):
    """Box for φ = 1 at radii r0 (cube), Poisson centres (closed axes: r_i from the faces), spatial order."""
    n = len(r0)
    side = (4.0 / 3.0 * math.pi * float(np.sum(r0**3))) ** (1.0 / 3.0)
    box = np.full(3, side)
    u = rng.random((n, 3))
    x = np.where(periodic, u * side, r0[:, None] + u * np.maximum(side - 2.0 * r0[:, None], 0.0))
    cell = np.floor(x / (2.5 * float(r0.max()))).astype(np.int64)
    order = np.lexsort((cell[:, 2], cell[:, 1], cell[:, 0]))
    return box, x[order], order


def jam(radii, *, periodic=(True, True, True), rate=DEFAULT_RATE, target_density=None, seed=0) -> JammingResult:
    """Compress N soft spheres from a random start to jamming and return exact hard spheres.

    Parameters
    ----------
    radii : array_like (N,)
        Sphere radii (length units), N ≥ 2, e.g. from
        :func:`packing.radii.parse_distribution` ``(...).sample(n, seed)``.
        The returned packing has exactly these radii (in this order); the box
        is a cube, its side set by the density reached.
    periodic : 3 bools
        Periodic axes; the others are closed by flat faces.
    rate : float or None
        Lubachevsky–Stillinger compression rate of the thermal run (module
        docstring): default 3·10⁻² (random close packing, φ ≈ 0.643 for
        equal spheres); slower is denser and costs time ∝ 1/rate; None
        quenches the Poisson start at once (loosest).
    target_density : float, optional
        Stop at this volume fraction if the packing is not jammed below it
        (module docstring: never above it, equal to it within 10⁻⁶ when reached).
    seed : int
        Seed of ``np.random.Generator(np.random.PCG64(seed))`` (start and
        velocities): same seed, same bits.

    Returns
    -------
    JammingResult
    """
    began = time.perf_counter()
    radii, per, rate, target, seed = _validate(radii, periodic, rate, target_density, seed)
    mean = float(radii.mean())
    rng = np.random.Generator(np.random.PCG64(seed))
    r0 = radii / mean
    box, x, order = _start(r0, per, rng)
    start = QUENCH_START if rate is None else THERMAL_START
    if target is not None:
        start = min(start, target)
    # radius scale bound: φ ≤ 0.9 → scale³·φ(1) ≤ 0.9 with φ(1) = 1 at scale 1
    system = _SoftSpheres(x, r0[order], box, per, r_scale_max=0.9 ** (1.0 / 3.0))
    system.set_scale(start ** (1.0 / 3.0))
    runs = []
    thermal = np.zeros((0, 3))

    def minimise(max_steps=_FIRE_STEPS, decide=True):
        """FIRE at the current radii: jammed (forces balanced, finite energy; isostatic if ``system.rigid``)."""
        for decade in range(_RIGID_DECADES + 1):
            system.force_tolerance = FORCE_TOLERANCE * 0.1**decade
            status, steps = system.minimise(max_steps)
            jammed = status == kernel.BALANCED or (status == kernel.STEP_LIMIT and system.sums[0] > 0)
            floppy = jammed and decide and system.rigid and not system.network().isostatic
            runs.append((system.density, float(jammed and not floppy), system.mean_overlap() if jammed and not floppy
                         else 0.0, system.energy_per_sphere(), steps, status))
            if not floppy or status != kernel.BALANCED:
                break
        system.force_tolerance = FORCE_TOLERANCE
        return jammed and not floppy

    def until_jammed():
        """From an unjammed state: None with the system jammed above it, or the packing at the target."""
        if target is None:
            _compress_until_jammed(system, minimise)
            return None
        system.set_scale(system.scale * (target / system.density) ** (1.0 / 3.0) * (1.0 + 1e-9))
        if minimise():
            return None
        return _finish(system, order, radii, per, began, runs, thermal, rate, seed, target, reached=True,
                       exact_target=True)

    def at_jamming(note=""):
        p, how = _search(system, minimise)
        opened = _settle(system, p, minimise)
        return _finish(system, order, radii, per, began, runs, thermal, rate, seed, target,
                       reached=None if target is None else False, pressure=p, how=how + note, opened=opened)

    jammed = minimise()
    if rate is not None and not jammed and (target is None or target > start):
        stop = 0.9 if target is None else target
        thermal = system.compress(rate, stop, seed + 1)
        jammed = minimise()
    if not jammed and (reached := until_jammed()) is not None:
        return reached
    x_jammed, s_jammed = system.x.copy(), system.scale
    result = at_jamming()
    if result.jammed:
        return result
    # step 3 again from the same state, each balanced state minimised on until its force network is isostatic
    system.x[:] = x_jammed
    system.set_scale(s_jammed)
    system.rigid = True
    if not minimise() and (reached := until_jammed()) is not None:
        return reached
    return at_jamming(note=" (second search, every jammed state isostatic: the first ended hypostatic)")


def _compress_until_jammed(system, minimise):
    """Raise φ by growing steps (0.2 %, ×1.5 each) until a minimisation ends jammed."""
    step = 2e-3
    while True:
        system.set_scale(system.scale * (1.0 + step) ** (1.0 / 3.0))
        if minimise():
            return
        if system.density > 0.9:
            raise InputError("no jamming below φ = 0.9: the radii cannot be packed by this generator")
        step *= 1.5


def _search(system, minimise):
    """Secant on p(scale) towards p* from the jammed side, bisection with the unjammed states (step 3)."""
    jammed = [(system.scale, system.mean_overlap(), system.x.copy())]
    lower = None
    system.overlap_floor = 0.1 * TARGET_OVERLAP * 2.0 * float(system.r.mean())
    for _ in range(_SEARCH_LIMIT):
        jammed.sort(key=lambda item: item[0])
        s_a, p_a, x_a = jammed[0]
        if p_a <= TARGET_OVERLAP:
            break
        if len(jammed) >= 2 and jammed[1][1] > p_a:
            s_b, p_b = jammed[1][0], jammed[1][1]
            slope = (p_b - p_a) / (s_b - s_a)
        else:
            slope = 1.0 / s_a  # p ≈ (s − s_J)/s_J for a uniform dilation of one contact network
        trial = s_a - (p_a - max(0.5 * TARGET_OVERLAP, p_a / _DECOMPRESSION)) / slope
        if lower is not None and trial <= lower:
            trial = 0.5 * (lower + s_a)
        if lower is not None and (s_a - lower) <= 1e-13 * s_a:
            break
        system.x[:] = x_a
        system.set_scale(trial)
        if minimise():
            jammed.append((system.scale, system.mean_overlap(), system.x.copy()))
        else:
            lower = trial
    s_a, p_a, x_a = min(jammed, key=lambda item: item[0])
    system.x[:] = x_a
    system.set_scale(s_a)
    system.overlap_floor = 0.0
    how = (f"jammed: forces balanced with mean relative overlap {p_a:.2g} at phi = {system.density:.7f}"
           + ("" if lower is None else f", no contact left at phi = {system.density * (lower / s_a) ** 3:.7f}"))
    return p_a, how


def _settle(system, p, minimise):
    """Step 4: shrink the jammed state by 2p and drain its overlaps; keep it if denser once exact.

    Returns the largest relative overlap of the jammed state when the
    drained one is kept (its former contacts lie within that gap), else 0.
    """
    x_jammed, s_jammed = system.x.copy(), system.scale
    ratio = min(system.gap_ratio(), 1.0)
    dense_jammed = s_jammed * ratio
    shrink = _SETTLE_SHRINK * p
    system.set_scale(s_jammed * (1.0 - shrink))
    system.largest_stop = _SETTLE_LEFT * p * 2.0 * float(system.r.mean())
    minimise(_SETTLE_STEPS, decide=False)
    system.largest_stop = 0.0
    if system.scale * min(system.gap_ratio(), 1.0) > dense_jammed:
        return 1.0 / ratio - 1.0
    system.x[:] = x_jammed
    system.set_scale(s_jammed)
    return 0.0


def _finish(system, order, radii, per, began, runs, thermal, rate, seed, target, reached, pressure=0.0, how=None,
            exact_target=False, opened=0.0):
    """Exact hard spheres (step 4), output units, result."""
    ratio = system.gap_ratio()
    tolerance = max(1e-9, 1.5 * max(opened, 1.0 / min(ratio, 1.0) - 1.0))
    if exact_target and ratio * (target / system.density) ** (-1.0 / 3.0) >= 1.0:
        system.set_scale(system.scale * (target / system.density) ** (1.0 / 3.0))
    elif ratio < 1.0:
        system.set_scale(system.scale * ratio)
    ratio = system.gap_ratio()
    while ratio < 1.0:
        system.set_scale(system.scale * ratio * (1.0 - 2e-16))
        ratio = system.gap_ratio()
    # output: radii as given, lengths scaled by c = (given radius)/(internal radius)
    n = len(radii)
    inverse = np.empty(n, np.int64)
    inverse[order] = np.arange(n)
    c = float(radii.mean()) / system.scale
    while True:
        box = system.box[0] * c
        centres = wrap_into_box(system.x[inverse] * c, np.zeros(3), box, per)
        centres[:, ~per] = np.clip(centres[:, ~per], 0.0, box[~per])
        check = _SoftSpheres(centres, radii, box, per, r_scale_max=1.0)
        ratio = check.gap_ratio()
        if ratio >= 1.0:
            break
        c *= (1.0 + 2e-16) / ratio
    packing = Packing(centres, radii, np.zeros(3), box, per)
    if how is None:
        how = "unjammed: no contact left after minimisation at the target density"
    else:  # the certificate's rule (analysis.jamming_certificate.certify) on the packing returned
        network = contact_network(packing, tolerance)
        counted = f"{network.counting()} at the contact tolerance {tolerance:.2g}"
        how = f"{how}; {counted}" if network.isostatic else f"not jammed: {counted} ({how})"
    return JammingResult(
        packing=packing, density=packing.volume_fraction, jammed=how.startswith("jammed"), decided_by=how,
        target_density=target, target_reached=reached, pressure=float(pressure),
        history={"thermal": thermal, "minimisations": np.array(runs, dtype=np.float64).reshape(-1, 6)},
        min_gap_ratio=float(ratio), contact_tolerance=float(tolerance),
        steps={"md": int(system.md_steps), "fire": int(system.fire_steps), "list_builds": int(system.list_builds)},
        wall_time=time.perf_counter() - began, rate=rate, seed=seed)
