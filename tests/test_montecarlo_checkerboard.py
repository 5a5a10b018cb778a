"""Checkerboard schedule of the Monte Carlo: same bits on any thread count, domains apart, hard spheres kept."""

from __future__ import annotations

import pickle

import numba
import numpy as np
import pytest
from scipy import stats

from morphopack.analysis.overlap import check_overlaps
from morphopack.analysis.pressure import carnahan_starling, contact_value
from morphopack.packing import InputError, Packing
from morphopack.packing import _mc_parallel_kernel as parallel
from morphopack.packing.lattice import fcc_packing
from morphopack.packing.montecarlo import MonteCarlo
from morphopack.workflows.runtime import state_codec

# N = 1372 at p = 0.5 (box 22.6 R); skin 0.4 R makes domains of 5.2 R or more: 4 per axis, 8 per colour
SKIN = 0.4


def engine(packing, threads=1, **options):
    return MonteCarlo(packing, move="metropolis", seed=5, schedule="checkerboard", threads=threads, skin=SKIN,
                      **options)


def walled(packing):
    """The packing in a box closed along z (the FCC sheets are kept clear of the walls by shrinking z)."""
    lo, hi = packing.lo.copy(), packing.hi.copy()
    centres = packing.centres.copy()
    r = packing.radii.max()
    lo[2], hi[2] = centres[:, 2].min() - r, centres[:, 2].max() + r
    return Packing(centres, packing.radii, lo, hi, (True, True, False))


@pytest.fixture(scope="module")
def dense():
    return fcc_packing(0.5, 7)


@pytest.mark.parametrize("box", ["periodic", "walls"])
def test_thread_count_does_not_change_the_bits(dense, box):
    """T = 1, 2 and numba's maximum give the same centres and counters; the result is hard-sphere."""
    start = dense if box == "periodic" else walled(dense)
    results = []
    for threads in sorted({1, 2, numba.config.NUMBA_NUM_THREADS}):
        mc = engine(start, threads=threads)
        mc.run(6)
        results.append((mc.centres, mc.stats()))
    first, stats_first = results[0]
    assert stats_first["domains"][0] == 4 and stats_first["outside_domain"] > 0
    for centres, st in results[1:]:
        assert np.array_equal(centres, first)
        assert {k: v for k, v in st.items() if k not in ("threads", "wall_time_s", "trial_moves_per_s")} == \
            {k: v for k, v in stats_first.items() if k not in ("threads", "wall_time_s", "trial_moves_per_s")}
    assert check_overlaps(mc.packing).ok
    assert not np.array_equal(first, start.centres[mc.order.argsort()])


def test_lists_and_cells_grown_mid_phase_keep_the_bits():
    """A dilute FCC (p = 0.1, skin 3 R) melting: Verlet lists and cells overflow during the phases; the
    stopped domains resume at the same trial, so T = 1 and T = 2 still agree."""
    start = fcc_packing(0.1, 10)
    runs = []
    for threads in (1, 2):
        mc = MonteCarlo(start, move="metropolis", seed=5, schedule="checkerboard", threads=threads, skin=3.0,
                        step=1.5)
        width, depth = mc._nbr.shape[1], mc._cells.shape[1]
        mc.run(10)
        assert mc._nbr.shape[1] > width and mc._cells.shape[1] > depth and mc.stats()["domains"] == [4, 4, 4]
        runs.append(mc.centres)
    assert np.array_equal(runs[0], runs[1]) and check_overlaps(mc.packing).ok


def test_runs_add_up_and_resume_from_a_checkpoint_state(dense):
    """run(2); run(3) equals run(5); a state saved after 2 sweeps (state codec) resumes to the same bits."""
    whole = engine(dense, tune_sweeps=3)
    whole.run(5)
    split = engine(dense, tune_sweeps=3)
    split.run(2)
    tree, arrays = state_codec.encode({"engine": split})
    resumed = state_codec.decode(tree, arrays)["engine"]
    copied = pickle.loads(pickle.dumps(split))
    for other in (split, resumed, copied):
        other.run(3)
        assert np.array_equal(other.centres, whole.centres)
        assert other.step == whole.step and other.accepted == whole.accepted


def test_seed_and_schedule_change_the_trajectory(dense):
    runs = [engine(dense), engine(dense), MonteCarlo(dense, move="metropolis", seed=5, skin=SKIN),
            MonteCarlo(dense, move="metropolis", seed=6, schedule="checkerboard", skin=SKIN)]
    for mc in runs:
        mc.run(2)
    assert np.array_equal(runs[0].centres, runs[1].centres)
    for other in runs[2:]:
        assert not np.array_equal(runs[0].centres, other.centres)


@pytest.mark.parametrize("x_length, target, counts", [(20.0, 0.0, [4, 4, 2]), (60.0, 10.0, [6, 4, 2]),
                                                      (60.0, 40.0, [4, 4, 2])])
def test_same_colour_domains_are_a_domain_apart(x_length, target, counts):
    """Brute force: points of two different domains of one colour are at least D_min apart (minimum image);
    a target width gives the fewest domains near it, four per axis where they fit."""
    lo, hi, periodic = np.zeros(3), np.array([x_length, 13.0, 9.0]), np.array([True, False, True])
    width = 4.2
    grid = parallel.domain_grid(lo, hi, periodic, width, target)
    assert list(grid[parallel.COUNT]) == counts and np.all(grid[parallel.WIDTH] >= width)
    rng = np.random.default_rng(1)
    points = rng.uniform(lo, hi, size=(800, 3))
    box = np.stack([lo, hi, hi - lo])
    for shift in rng.random((3, 3)):
        geo = grid.copy()
        geo[parallel.ORIGIN] = lo - shift * grid[parallel.WIDTH]
        dom = domain_of(points, geo, box)
        colour = colour_of(dom, geo)
        d = points[:, None, :] - points[None, :, :]
        length = hi - lo
        d = np.where(periodic, d - length * np.rint(d / length), d)
        far = np.sqrt((d**2).sum(-1)) >= width
        same = (colour[:, None] == colour[None, :]) & (dom[:, None] != dom[None, :])
        assert np.all(far[same]) and same.sum() > 500


@pytest.mark.parametrize("blocks", [1, 2, 3])
def test_sort_by_domain_is_a_stable_counting_sort(blocks):
    """The spheres grouped by domain, in increasing index within each, as numpy's stable argsort of the
    domain indices; the same for any number of blocks, parallel or not."""
    lo, hi, periodic = np.zeros(3), np.array([20.0, 13.0, 9.0]), np.array([True, False, True])
    grid = parallel.domain_grid(lo, hi, periodic, 4.2)
    geo = grid.copy()
    geo[parallel.ORIGIN] = lo - 0.37 * grid[parallel.WIDTH]
    box = np.stack([lo, hi, hi - lo])
    rng = np.random.default_rng(2)
    S = np.zeros((5000, 8))
    S[:, :3] = rng.uniform(lo, hi, size=(5000, 3))
    m = int(np.prod(geo[parallel.COUNT]))
    expected = domain_of(S[:, :3], geo, box)
    for run_parallel in (False, True):
        dom, counts = np.empty(len(S), np.int32), np.empty((blocks, m), np.int64)
        start, members = np.empty(m + 1, np.int64), np.empty(len(S), np.int32)
        parallel.sort_by_domain(S, geo, box, dom, counts, start, members, run_parallel)
        assert np.array_equal(dom, expected)
        assert np.array_equal(members, np.argsort(expected, kind="stable"))
        assert np.array_equal(np.diff(start), np.bincount(expected, minlength=m)) and start[0] == 0


def domain_of(points, geo, box):
    """Linear domain index of every point (numpy, after the kernel's rule: u = x − origin, wrapped, ⌊u/D⌋)."""
    count = geo[parallel.COUNT].astype(int)
    u = points - geo[parallel.ORIGIN]
    u = np.where((geo[parallel.PERIODIC] != 0) & (u >= box[2]), u - box[2], u)
    g = np.clip((u * geo[parallel.INVERSE]).astype(int), 0, count - 1)
    return g[:, 0] + count[0] * (g[:, 1] + count[1] * g[:, 2])


def colour_of(dom, geo):
    nx, ny = int(geo[parallel.COUNT, 0]), int(geo[parallel.COUNT, 1])
    return dom % nx % 2 + 2 * (dom // nx % ny % 2) + 4 * (dom // (nx * ny) % 2)


def test_one_sphere_in_a_closed_box_is_uniform():
    """A sphere alone in walls: each centre coordinate uniform on [lo + r, hi − r] (KS), across the
    shifting domain boundaries (3 domains along x and z, 2 along y)."""
    box = Packing([[2.0, 1.5, 2.5]], [0.5], (0, 0, 0), (6.0, 4.4, 6.0), (False, False, False))
    mc = MonteCarlo(box, move="metropolis", step=1.0, seed=2, schedule="checkerboard", skin=0.1)
    assert mc.stats()["domains"] == [3, 2, 3]
    samples = np.empty((3000, 3))
    for k in range(len(samples)):
        mc.run(40)  # some 17 accepted moves of up to R·√3: nearly independent samples
        samples[k] = mc.centres[0]
    for a, hi in enumerate((6.0, 4.4, 6.0)):
        assert stats.kstest(samples[:, a], stats.uniform(0.5, hi - 1.0).cdf).pvalue > 1e-3
    assert mc.stats()["outside_domain"] > 500


def test_whole_sweeps_and_metropolis_only(dense):
    mc = engine(dense)
    with pytest.raises(InputError, match="whole sweeps"):
        mc.run(0.5)
    with pytest.raises(InputError, match="metropolis"):
        MonteCarlo(dense, move="paper", schedule="checkerboard")
    with pytest.raises(InputError, match="unknown schedule"):
        MonteCarlo(dense, move="metropolis", schedule="diagonal")
    with pytest.raises(InputError, match="threads"):
        MonteCarlo(dense, move="metropolis", schedule="checkerboard", threads=0)
    assert engine(dense, threads=10**6).threads == numba.config.NUMBA_NUM_THREADS


@pytest.mark.slow
def test_equation_of_state_matches_carnahan_starling():
    """Z = 1 + 4p·g(2R⁺) at p = 0.45 (N = 864, 2 domains per axis: every move confined to half the box
    along each axis) within 2 % and 3σ of Carnahan–Starling (Z_CS = 6.53), 3 seeds × 2 blocks, as the
    Metropolis check of the sequential schedule."""
    blocks = []
    for seed in range(3):
        mc = MonteCarlo(fcc_packing(0.45, 6), move="metropolis", seed=seed, schedule="checkerboard",
                        tune_sweeps=20)
        assert mc.stats()["domains"] == [2, 2, 2]
        mc.run(1200)  # melts the lattice
        for _ in range(2):
            block = []
            for _ in range(50):
                mc.run(5)
                block.append(mc.packing)
            blocks.append(block)
        assert check_overlaps(mc.packing).ok and mc.stats()["outside_domain"] > 0
    cv = contact_value(blocks)
    z_cs = carnahan_starling(0.45)
    assert abs(cv.z / z_cs - 1) < 0.02, (cv.z, cv.z_error, z_cs)
    assert abs(cv.z - z_cs) < 3 * cv.z_error + 0.002 * z_cs, (cv.z, cv.z_error, z_cs)


@pytest.mark.yade
def test_yade_engine_runs_the_same_checkerboard_sweeps(tmp_path):
    """generate --engine yade with the checkerboard schedule: the PyRunner engine gives the embedded bits."""
    from morphopack.workflows.engines.yade_mc import run_mc_in_yade

    start = fcc_packing(0.45, 5)
    options = dict(move="metropolis", step=None, repeats=10, seed=3, tune_sweeps=2, schedule="checkerboard")
    final, stats = run_mc_in_yade(start, sweeps=6, sweeps_per_call=2, workdir=tmp_path, skin=SKIN, **options)
    mc = MonteCarlo(start, skin=SKIN, **options)
    mc.run(6)
    assert stats["schedule"] == "checkerboard" and stats["domains"] == mc.stats()["domains"] == [2, 2, 2]
    assert np.max(np.abs(final.centres - mc.packing.centres)) <= 1e-12 and stats["accepted"] == mc.accepted
