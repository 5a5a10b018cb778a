"""Monte Carlo translation engine: non-overlap, boundaries, determinism, counters, errors."""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from morphopack.packing import InputError, Packing
from morphopack.packing.lattice import fcc_packing
from morphopack.packing.montecarlo import MonteCarlo

from morphopack.packing import reference_mc as baseline


# ---------------------------------------------------------------- references
def brute_overlaps(packing):
    """Overlapping pairs by an O(N²) minimum-image check (independent of the engine)."""
    c, r = packing.centres, packing.radii
    length = packing.box_size
    d = c[:, None, :] - c[None, :, :]
    for a in np.flatnonzero(packing.periodic):
        x = d[..., a]
        d[..., a] = np.where(x > length[a] / 2, x - length[a], np.where(x < -length[a] / 2, x + length[a], x))
    d2 = d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1] + d[..., 2] * d[..., 2]
    contact = r[:, None] + r[None, :]
    i, j = np.nonzero(np.triu(d2 < contact * contact, 1))
    return list(zip(i.tolist(), j.tolist()))


def wall_violations(packing):
    closed = ~packing.periodic
    c, r = packing.centres[:, closed], packing.radii[:, None]
    return np.flatnonzero(np.any((c < packing.lo[closed] + r) | (c > packing.hi[closed] - r), axis=1))


def assert_valid(packing):
    assert brute_overlaps(packing) == []
    assert wall_violations(packing).size == 0
    per = packing.periodic
    assert np.all(packing.centres[:, per] >= packing.lo[per])
    assert np.all(packing.centres[:, per] < packing.hi[per])


def random_packing(rng, n, lo, hi, periodic, radii, contacts=0):
    """Random sequential addition with a few pairs placed at gap 1e-12 (some across the boundary)."""
    lo, hi, periodic = np.asarray(lo, float), np.asarray(hi, float), np.asarray(periodic, bool)
    centres, kept = [], []
    for k in range(40 * n):
        if len(kept) == n:
            break
        r = radii[len(kept)]
        if contacts and kept and len(kept) % 3 == 0:
            j = int(rng.integers(len(kept)))
            u = rng.normal(size=3)
            u /= np.linalg.norm(u)
            x = centres[j] + u * (kept[j] + r + 1e-12)
        elif contacts and len(kept) % 5 == 1:
            x = rng.uniform(lo + r, hi - r)
            x[0] = lo[0] + 1e-13 if periodic[0] else x[0]
        else:
            x = rng.uniform(lo + r, hi - r)
        x = np.where(periodic, lo + np.mod(x - lo, hi - lo), x)
        if np.any(~periodic & ((x < lo + r) | (x > hi - r))):
            continue
        trial = Packing(np.array(centres + [x]), np.array(kept + [r]), lo, hi, periodic)
        if not brute_overlaps(trial) and wall_violations(trial).size == 0:
            centres.append(trial.centres[-1])
            kept.append(r)
    return Packing(np.array(centres).reshape(-1, 3), np.array(kept), lo, hi, periodic)


def near_contact_pairs(packing, tol=1e-9):
    c, r = packing.centres, packing.radii
    length = packing.box_size
    d = c[:, None, :] - c[None, :, :]
    for a in np.flatnonzero(packing.periodic):
        d[..., a] -= length[a] * np.rint(d[..., a] / length[a])
    gap = np.sqrt(np.einsum("ijk,ijk->ij", d, d)) - (r[:, None] + r[None, :])
    return int(np.triu((gap >= 0) & (gap < tol), 1).sum())


def case_packing(case):
    """The random packing of a BOX case: radii 1 − poly·U(0, 1), a few pairs at gap 1e-12."""
    rng = np.random.default_rng(case["seed"])
    radii = 1.0 - case["poly"] * rng.uniform(0, 1, case["n"])
    return random_packing(rng, case["n"], (-1.0, 0.0, 2.5), np.add((-1.0, 0.0, 2.5), case["side"]),
                          case["periodic"], radii, contacts=1)


# ---------------------------------------------------------------- properties
BOX = {  # a random box and packing (case_packing); each engine test adds its own settings
    "periodic": st.tuples(st.booleans(), st.booleans(), st.booleans()),
    "side": st.tuples(*[st.floats(2.2, 9.0)] * 3),
    "n": st.integers(1, 24),
    "poly": st.floats(0.0, 0.6),
    "seed": st.integers(0, 2**32 - 1),
}
boxes = st.fixed_dictionaries({
    **BOX,
    "move": st.sampled_from(["paper", "metropolis"]),
    "step": st.sampled_from([None, 0.05, 0.3, 2.0]),
    "skin": st.sampled_from([None, 0.0, 0.7]),
    "sweeps": st.integers(1, 60),
})


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(boxes)
def test_random_moves_never_overlap(case):
    packing = case_packing(case)
    if packing.n == 0:
        return
    mc = MonteCarlo(packing, move=case["move"], step=case["step"], seed=case["seed"] % 1000, skin=case["skin"])
    mc.run(case["sweeps"])
    assert_valid(mc.packing)
    assert np.array_equal(mc.packing.radii, packing.radii)
    assert mc.trial_moves == case["sweeps"] * packing.n


@pytest.mark.parametrize("move", ["paper", "metropolis"])
def test_near_contact_chain_across_boundary(move):
    """Spheres at gap 1e-12 along x, the chain closing across the periodic face."""
    gap = 1e-12
    n = 6
    side = n * (2.0 + gap)
    x = np.arange(n) * (2.0 + gap) - 1.0  # first centre at −1 wraps to side − 1
    centres = np.column_stack([x, np.full(n, 1.5), np.full(n, 1.5)])
    packing = Packing(centres, np.ones(n), (0, 0, 0), (side, 3.0, 3.0), (True, False, False))
    assert near_contact_pairs(packing) == n
    accepted = 0
    for step in (1e-13, 1e-3, 0.5):
        mc = MonteCarlo(packing, move=move, step=step, seed=4)
        mc.run(2000)
        assert_valid(mc.packing)
        accepted += mc.accepted
    assert accepted > 0


def test_touching_spheres_are_allowed():
    """Gap exactly 0 is a valid start (touching allowed): densest FCC."""
    packing = fcc_packing(math.pi / math.sqrt(18.0), 2)
    mc = MonteCarlo(packing, move="metropolis", step=0.01, seed=0)
    mc.run(50)
    assert mc.accepted == 0  # jammed: no sphere can move
    assert np.array_equal(mc.centres, packing.centres)


@pytest.mark.parametrize("move", ["paper", "metropolis"])
def test_wrapping_moves_spheres_across_faces(move):
    packing = fcc_packing(0.2, 2)
    mc = MonteCarlo(packing, move=move, step=0.5, seed=1)
    mc.run(400)
    final = mc.packing
    assert_valid(final)
    # some sphere ended nearer the far side than its start could reach without wrapping
    assert np.any(np.abs(final.centres - packing.centres) > 0.5 * packing.box_size)


def test_walls_respected_and_reached():
    rng = np.random.default_rng(0)
    packing = random_packing(rng, 20, (0, 0, 0), (6, 6, 6), (False, False, False), np.full(20, 0.8))
    mc = MonteCarlo(packing, move="metropolis", step=0.4, seed=2)
    mc.run(2000)
    final = mc.packing
    assert_valid(final)
    distance = np.minimum(final.centres - final.lo, final.hi - final.centres) - 0.8
    assert distance.min() < 0.1  # the walls are actually hit


def test_polydisperse_fcc_with_small_spheres():
    packing = fcc_packing(0.45, 3)
    rng = np.random.default_rng(3)
    radii = packing.radii * rng.uniform(0.3, 1.0, packing.n)
    poly = Packing(packing.centres, radii, packing.lo, packing.hi, packing.periodic)
    for move in ("paper", "metropolis"):
        mc = MonteCarlo(poly, move=move, seed=5)
        mc.run(300)
        assert_valid(mc.packing)


@pytest.mark.parametrize("move", ["paper", "metropolis"])
@pytest.mark.parametrize("density", [0.3, 0.6, 0.74])
def test_tiny_box_single_fcc_cell(move, density):
    """4 spheres in one FCC cell, box side < 4R: stencil cells must not repeat."""
    packing = fcc_packing(density, 1)
    assert packing.box_size[0] < 4.0
    mc = MonteCarlo(packing, move=move, seed=6, step=0.2)
    ref = baseline.BaselineMC(packing.subset(mc.order), move=move, seed=6, step=0.2)
    mc.run(3000)
    ref.run_moves(mc.trial_moves)
    assert_valid(mc.packing)
    assert np.array_equal(mc.centres[mc.order], ref.x)
    assert mc.accepted == ref.accepted


def test_tiny_box_two_spheres_just_fit():
    """Box side just above 2R: a sphere touches its own image at most."""
    packing = Packing([[0.0, 0.0, 0.0]], [1.0], (0, 0, 0), (2.0, 2.0, 2.0), (True, True, True))
    mc = MonteCarlo(packing, move="paper", seed=0)
    mc.run(100)
    assert mc.accepted == 100


# ---------------------------------------------------------------- determinism
def engines(move, **kw):
    packing = fcc_packing(0.5, 3)
    return [MonteCarlo(packing, move=move, seed=11, **kw) for _ in range(3)]


def same_state(a, b):
    return (np.array_equal(a.centres, b.centres) and a.trial_moves == b.trial_moves
            and a.accepted == b.accepted and a.step == b.step
            and a._rng.bit_generator.state == b._rng.bit_generator.state)


@pytest.mark.parametrize("move, kw", [("paper", {}), ("paper", {"repeats": 7}),
                                      ("metropolis", {"tune_sweeps": 5})])
def test_chunk_invariance(move, kw):
    whole, parts, odd = engines(move, **kw)
    whole.run(12)
    parts.run(5)
    parts.run(7)
    n = whole.packing.n
    for chunk in (1, 3, 17, n - 1, 2 * n + 5, 1):  # cuts paper sequences and tuning sweeps
        odd.run_moves(chunk)
    odd.run_moves(12 * n - odd.trial_moves)
    assert same_state(whole, parts)
    assert same_state(whole, odd)


def test_pickle_resumes_identically():
    whole, first, _ = engines("paper")
    whole.run(6)
    first.run_moves(301)
    resumed = pickle.loads(pickle.dumps(first))
    resumed.run_moves(6 * whole.packing.n - 301)
    assert same_state(whole, resumed)


def test_seed_determines_result():
    packing = fcc_packing(0.5, 3)
    runs = [MonteCarlo(packing, seed=s) for s in (1, 1, 2)]
    for mc in runs:
        mc.run(5)
    assert np.array_equal(runs[0].centres, runs[1].centres)
    assert not np.array_equal(runs[0].centres, runs[2].centres)


@pytest.mark.parametrize("move", ["paper", "metropolis"])
def test_skin_does_not_change_trajectory(move):
    """The neighbour lists are an optimisation only: any skin, same result."""
    packing = fcc_packing(0.55, 3)
    runs = [MonteCarlo(packing, move=move, seed=3, skin=s) for s in (0.0, None, 0.05, 1.5)]
    for mc in runs:
        mc.run(40)
    for mc in runs[1:]:
        assert np.array_equal(mc.centres, runs[0].centres)
        assert mc.accepted == runs[0].accepted
    assert runs[0].stats()["relists"] > 0


@pytest.mark.parametrize("move", ["paper", "metropolis"])
@pytest.mark.parametrize("periodic", [(True, True, True), (False, True, False)])
def test_matches_independent_baseline(move, periodic):
    """Bit-identical to the textbook linked-list engine fed the same random stream."""
    rng = np.random.default_rng(8)
    packing = random_packing(rng, 60, (0, 0, 0), (9, 8, 10), periodic, 1.0 - 0.4 * rng.uniform(0, 1, 60))
    mc = MonteCarlo(packing, move=move, seed=9, step=0.15)
    ref = baseline.BaselineMC(packing.subset(mc.order), move=move, seed=9, step=0.15)
    mc.run(200)
    ref.run_moves(mc.trial_moves)
    assert mc.accepted == ref.accepted
    assert np.array_equal(mc.centres[mc.order], ref.x)


# ---------------------------------------------------------------- counters
class Progress:
    def __init__(self):
        self.total = 0

    def update(self, n):
        self.total += n


def test_paper_counters_and_progress():
    packing = fcc_packing(0.5, 3)
    mc = MonteCarlo(packing, seed=0)
    progress = Progress()
    mc.run(2.5, progress=progress)
    assert mc.trial_moves == round(2.5 * packing.n) == progress.total
    assert 0 < mc.accepted <= mc.trial_moves
    assert mc.acceptance == mc.accepted / mc.trial_moves
    assert mc.sweeps_done == mc.trial_moves / packing.n
    s = mc.stats()
    for key in ("trial_moves", "accepted", "acceptance", "step", "sweeps_done", "wall_time_s",
                "trial_moves_per_s", "move", "seed"):
        assert key in s
    assert s["move"] == "paper" and s["seed"] == 0 and s["step"] == pytest.approx(1 / 50)
    mc.run(0)
    assert mc.trial_moves == progress.total


def test_paper_repeats_bound_the_accepted_run():
    """One sphere alone accepts everything: every sequence makes exactly `repeats` trials."""
    packing = Packing([[1.0, 1.0, 1.0]], [0.5], (0, 0, 0), (5, 5, 5), (True, True, True))
    mc = MonteCarlo(packing, repeats=4, step=0.1, seed=0)
    mc.run_moves(10)  # two sequences of 4, then a third cut after 2 trials
    assert mc.accepted == 10 and mc._seq[1] == 2
    mc.run_moves(2)  # the cut sequence is finished first
    assert mc.accepted == 12 and mc._seq[1] == 0


def test_metropolis_step_tuned_then_fixed():
    packing = fcc_packing(0.5, 3)
    mc = MonteCarlo(packing, move="metropolis", tune_sweeps=8, target_acceptance=0.3, seed=0)
    assert mc.step == pytest.approx(0.2) and mc.tuning
    steps = []
    for _ in range(8):
        mc.run(1)
        steps.append(mc.step)
    assert not mc.tuning
    assert len(set(steps)) == 8 and steps[0] > 0.2  # FCC start, acceptance > 0.3: the step grows
    mc.run(5)
    assert mc.step == steps[-1]
    before = mc.accepted
    mc.run(5)
    assert 0.15 < (mc.accepted - before) / (5 * packing.n) < 0.5


def test_default_steps():
    packing = Packing([[1, 1, 1], [4, 4, 4]], [0.5, 1.5], (0, 0, 0), (8, 8, 8), (True, True, True))
    assert MonteCarlo(packing).step == pytest.approx(1.0 / 50)
    assert MonteCarlo(packing, move="metropolis").step == pytest.approx(1.0 / 5)


# ---------------------------------------------------------------- errors
def test_overlapping_start_is_rejected():
    centres = np.array([[0, 0, 0], [5, 5, 5], [6.999, 5, 5]], float)
    packing = Packing(centres, np.ones(3), (0, 0, 0), (10, 10, 10), (True, True, True))
    with pytest.raises(InputError, match=r"overlapping spheres 1 and 2 \(gap -0.001\)"):
        MonteCarlo(packing)


def test_overlap_across_the_periodic_face_is_rejected():
    packing = Packing([[0.5, 5, 5], [9.0, 5, 5]], np.ones(2), (0, 0, 0), (10, 10, 10), (True, True, True))
    with pytest.raises(InputError, match="overlapping spheres 0 and 1"):
        MonteCarlo(packing)


@pytest.mark.parametrize("kwargs, message", [
    ({"move": "random"}, "unknown move"),
    ({"step": 0.0}, "step"),
    ({"step": float("nan")}, "step"),
    ({"repeats": 0}, "repeats"),
    ({"repeats": 2.5}, "repeats"),
    ({"seed": -1}, "seed"),
    ({"skin": -0.1}, "skin"),
    ({"tune_sweeps": 3}, "metropolis' only"),
    ({"move": "metropolis", "tune_sweeps": -1}, "tune_sweeps"),
    ({"move": "metropolis", "target_acceptance": 1.0}, "target_acceptance"),
])
def test_bad_parameters(kwargs, message):
    with pytest.raises(InputError, match=message):
        MonteCarlo(fcc_packing(0.5, 1), **kwargs)


def test_bad_boxes_and_runs():
    small = Packing([[0.5, 0.5, 0.5]], [1.0], (0, 0, 0), (1.9, 5, 5), (True, True, True))
    with pytest.raises(InputError, match="smaller than the largest sphere diameter"):
        MonteCarlo(small)
    outside = Packing([[0.5, 2, 2]], [1.0], (0, 0, 0), (5, 5, 5), (False, True, True))
    with pytest.raises(InputError, match="crosses the wall"):
        MonteCarlo(outside)
    with pytest.raises(InputError, match="no spheres"):
        MonteCarlo(Packing(np.zeros((0, 3)), np.zeros(0), (0, 0, 0), (5, 5, 5), (True, True, True)))
    with pytest.raises(InputError, match="Packing"):
        MonteCarlo(np.zeros((3, 3)))
    mc = MonteCarlo(fcc_packing(0.5, 1))
    for bad in (-1, float("inf")):
        with pytest.raises(InputError, match="sweeps"):
            mc.run(bad)
    with pytest.raises(InputError, match="trial_moves"):
        mc.run_moves(-3)


def big_among_small():
    """One sphere of radius 2.5 among small ones (0.3), periodic cube of side 17.4."""
    rng = np.random.default_rng(2)
    side = 17.4
    c = rng.uniform(0, side, (400, 3))
    c[0] = side / 2
    r = np.r_[2.5, np.full(399, 0.3)]
    keep = [0]
    for i in range(1, 400):
        d = c[keep] - c[i]
        d -= side * np.rint(d / side)
        if np.all(np.sqrt((d**2).sum(1)) >= r[keep] + r[i]):
            keep.append(i)
    return Packing(c[keep], r[keep], (0, 0, 0), (side,) * 3, (True,) * 3)


def test_lists_and_cells_grow_mid_run():
    """A big sphere among small ones: lists and cells outgrow their first capacity mid-run;
    the interrupted trial is repeated after growing, so nothing else changes."""
    packing = big_among_small()
    whole = MonteCarlo(packing, move="metropolis", step=0.5, seed=1)
    parts = MonteCarlo(packing, move="metropolis", step=0.5, seed=1)
    widths = whole._nbr.shape[1], whole._cells.shape[1]
    ref = baseline.BaselineMC(packing.subset(whole.order), move="metropolis", step=0.5, seed=1)
    whole.run(300)
    while parts.trial_moves < whole.trial_moves:
        parts.run_moves(min(997, whole.trial_moves - parts.trial_moves))
    ref.run_moves(whole.trial_moves)
    assert whole._nbr.shape[1] > widths[0] and whole._cells.shape[1] > widths[1]
    assert same_state(whole, parts)
    assert np.array_equal(whole.centres[whole.order], ref.x)
    assert_valid(whole.packing)


def test_metropolis_draws_the_generators_own_stream():
    """The kernel draws Metropolis uniforms from the Generator's PCG64 state: after T trial moves the
    Generator stands where numpy's own PCG64(seed) stands after 8 + 4·T random() calls (eight look-ahead
    picks, then a pick and three displacement components per trial), and keeps drawing the same numbers."""
    mc = MonteCarlo(fcc_packing(0.5, 3), move="metropolis", seed=11)
    mc.run_moves(1000)
    mc.run_moves(357)
    reference = np.random.Generator(np.random.PCG64(11))
    reference.random(8 + 4 * 1357)
    assert mc._rng.bit_generator.state == reference.bit_generator.state
    assert np.array_equal(mc._rng.random(5), reference.random(5))
