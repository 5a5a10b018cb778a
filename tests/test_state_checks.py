"""Restored states: a genuine checkpoint loads, a crafted one is refused in one line before any kernel runs."""

from dataclasses import asdict

import numpy as np
import pytest

import morphopack.packing.annealing as annealing_module
from morphopack.analysis.formats import write_packing
from morphopack.packing import InputError
from morphopack.packing.lattice import fcc_packing
from morphopack.packing.model import Packing
from morphopack.packing.montecarlo import MonteCarlo
from morphopack.workflows.pipelines.generate import GenerateSettings
from morphopack.workflows.pipelines.reconstruct import ReconstructSettings, reconstruct
from morphopack.workflows.runtime import checkpoint as ck
from test_checkpoint import _interrupt_after, _Killed


def _generate_state(move):
    settings = GenerateSettings(density=0.45, cells=3, sweeps=10, seed=3, move=move)
    start = fcc_packing(0.45, 3)
    engine = MonteCarlo(start, move=move, seed=3, tune_sweeps=4 if move == "metropolis" else 0)
    engine.run_moves(3000 if move != "event-chain" else 300)
    return {"settings": asdict(settings), "engine": engine, "start": start, "start_record": {}, "wall": 1.0,
            "history": None, "track": None}


def _saved(folder, command, state):
    """Save ``state`` as a checkpoint of ``command`` in ``folder`` and load it back (checked)."""
    folder.mkdir(parents=True, exist_ok=True)
    ck.Checkpointer(folder, command, 1.0).save(state)
    return ck.load_checkpoint(folder, command)


def _refused(folder, command, state, fragment):
    folder.mkdir(parents=True, exist_ok=True)
    ck.Checkpointer(folder, command, 1.0).save(state)
    with pytest.raises(InputError) as info:
        ck.load_checkpoint(folder, command)
    message = str(info.value)
    assert "\n" not in message and "not a valid checkpoint" in message and fragment in message, message


@pytest.fixture(scope="module")
def generate_state(tmp_path_factory):
    folder = tmp_path_factory.mktemp("genuine")
    _saved(folder, "generate", _generate_state("metropolis"))
    return lambda: ck.load_checkpoint(folder, "generate")


def _engine(state):
    return vars(state["engine"])


def _move_onto_neighbour(state):
    """Move the sphere of the closest listed pair into its neighbour, staying within skin/2 of its list centre."""
    a = _engine(state)
    S, length, nbr = a["_S"], a["_hi"] - a["_lo"], a["_nbr"]
    pairs = [(i, j) for i in range(a["_n"]) for j in nbr[i, 1:nbr[i, 0] + 1]]
    d = np.array([S[j, :3] - S[i, :3] for i, j in pairs])
    d -= length * np.round(d / length)
    gaps = np.linalg.norm(d, axis=1) - np.array([S[i, 3] + S[j, 3] for i, j in pairs])
    k = int(np.argmin(gaps))
    i = pairs[k][0]
    target = S[i, :3] + d[k] / np.linalg.norm(d[k]) * 1.5 * gaps[k]
    assert np.linalg.norm(target - S[i, 4:7]) < 0.5 * a["_skin"], "no pair close enough in this state"
    S[i, :3] = a["_lo"] + np.mod(target - a["_lo"], length)


def _shift(state, dx):
    """Move sphere 0 along x by dx (wrapped), its list centre staying."""
    a = _engine(state)
    a["_S"][0, 0] = a["_lo"][0] + np.mod(a["_S"][0, 0] + dx - a["_lo"][0], a["_hi"][0] - a["_lo"][0])


def _negative_target(state):
    target = state["reference"].targets.items[0]
    histogram = target.histogram.copy()
    histogram[0] = -5
    object.__setattr__(target, "histogram", histogram)


GENERATE_CASES = {
    "centre outside the box": (lambda s: _engine(s)["_S"].__setitem__((0, 0), _engine(s)["_hi"][0] + 5.0),
                               "outside the box"),
    "far from its list centre": (lambda s: _shift(s, 0.6 * _engine(s)["_skin"]), "skin/2"),
    "overlapping spheres": (_move_onto_neighbour, "overlapping"),
    "missing neighbour": (lambda s: _engine(s)["_nbr"].__setitem__((0, 0), 0), "neighbour lists miss"),
    "wrong cell": (lambda s: _engine(s)["_cell_of"].__setitem__(0, (_engine(s)["_cell_of"][0] + 1)
                                                               % _engine(s)["_ccount"].size), "cell"),
    "list entry beyond N": (lambda s: _engine(s)["_nbr"].__setitem__((0, 1), 10**6), "list entries"),
    "box of two axes": (lambda s: _engine(s).__setitem__("_lo", np.zeros(2)), "not 3 finite numbers"),
    "permutation beyond N": (lambda s: _engine(s)["_perm"].__setitem__(0, 10**6), "permutation"),
    "negative counters": (lambda s: _engine(s)["_counters"].__setitem__(0, -1), "counters"),
    "other seed": (lambda s: s["settings"].__setitem__("seed", 99), "not the run's"),
    "other spheres": (lambda s: s.__setitem__("start", fcc_packing(0.40, 3)), "not the spheres and box"),
    "overlapping start": (lambda s: s.__setitem__("start", Packing(np.zeros((2, 3)) + 2.0, [1.0, 1.0], [0] * 3,
                                                                   [5.0] * 3, [True] * 3)), "overlapping"),
    "tracking ahead of the engine": (lambda s: s.update(history=[], track={"trials": 10**9, "accepted": 0,
                                                                          "cpu": 0.0}), "tracking"),
}


@pytest.mark.parametrize("move", ["paper", "metropolis", "event-chain"])
def test_genuine_states_load(tmp_path, move):
    state = _saved(tmp_path, "generate", _generate_state(move))
    assert state["engine"].trial_moves > 0


@pytest.mark.parametrize("case", sorted(GENERATE_CASES))
def test_crafted_monte_carlo_states_are_refused(tmp_path, generate_state, case):
    state = generate_state()
    tamper, fragment = GENERATE_CASES[case]
    tamper(state)
    _refused(tmp_path / "crafted", "generate", state, fragment)


def test_crafted_event_chain_state_is_refused(tmp_path):
    state = _saved(tmp_path / "genuine", "generate", _generate_state("event-chain"))
    _engine(state)["_max_events"] = 10**18
    _refused(tmp_path / "crafted", "generate", state, "event-chain")


def test_crafted_sequence_is_refused(tmp_path):
    state = _saved(tmp_path / "genuine", "generate", _generate_state("paper"))
    _engine(state)["_seq"][1] = 1
    _engine(state)["_seq_d"][:] = 1e6
    _refused(tmp_path / "crafted", "generate", state, "sequence")


def test_study_run_at_another_density_is_refused(tmp_path):
    engine = MonteCarlo(fcc_packing(0.45, 2), move="metropolis", seed=4)
    what = {"density": 0.45, "seed": 4, "move": "metropolis", "key": {}, "reference": {}}
    assert _saved(tmp_path / "genuine", "study-run", {"settings": what, "engine": engine})
    _refused(tmp_path / "crafted", "study-run", {"settings": {**what, "density": 0.5}, "engine": engine}, "density")


@pytest.fixture(scope="module")
def anneal_state(tmp_path_factory):
    """The checkpoint of a reconstruction cut in its annealing (108 spheres at p = 0.3)."""
    folder = tmp_path_factory.mktemp("anneal")
    mc = MonteCarlo(fcc_packing(0.30, 3), move="metropolis", seed=9)
    mc.run(20)
    write_packing(mc.packing, folder / "reference.txt")
    settings = ReconstructSettings(reference=str(folder / "reference.txt"), mc_sweeps=10, steps=2000, seed=1,
                                   report=False)
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(annealing_module, "_CHUNK", 500)
        _interrupt_after(patch, 2, when=lambda state: state["phase"] == "anneal")
        with pytest.raises(_Killed):
            reconstruct(settings, folder / "cut", progress=False, checkpoint_every=1.0)
    return lambda: ck.load_checkpoint(folder / "cut", "reconstruct")


def _annealing(state):
    return state["annealing"]


ANNEAL_CASES = {
    "pending trial beyond N": (lambda s: _annealing(s)["_trial"].__setitem__(slice(0, 2), (1.0, 1e6)), "pending"),
    "pending trial too long": (lambda s: _annealing(s)["_trial"].__setitem__(slice(0, 5), (1.0, 0, 1e3, 0, 0)),
                               "pending"),
    "records beyond their rows": (lambda s: _annealing(s)["_rec_count"].__setitem__(0, 10**6), "_rec_count"),
    "record arrays resized": (lambda s: _annealing(s).__setitem__("_rec_step", np.zeros(3, np.int64)), "_rec_step"),
    "counters that do not add up": (lambda s: _annealing(s)["_counters"].__setitem__(1, 10**5), "_counters"),
    "other schedule": (lambda s: _annealing(s).__setitem__("_steps", 10**9), "_steps"),
    "missing attribute": (lambda s: _annealing(s).pop("_dist"), "missing"),
    "engine of other spheres": (lambda s: s.__setitem__("current", fcc_packing(0.25, 3)), "not the spheres"),
    "counts not a recount": (lambda s: vars(s["counts"])["_counts"].__setitem__(0, 50), "recount"),
    "too few bins": (lambda s: vars(s["counts"]).__setitem__("_K", 2), "bins"),
    "window offsets": (lambda s: vars(s["counts"])["_offset"].__setitem__(-1, 10**9), "geometry"),
    "negative target histogram": (_negative_target, "histogram of counts"),
    "phase": (lambda s: s.__setitem__("phase", "done"), "phase"),
}


def test_genuine_annealing_state_loads(anneal_state):
    state = anneal_state()
    assert state["phase"] == "anneal" and state["annealing"]["_counters"][0] == 1000


@pytest.mark.parametrize("case", sorted(ANNEAL_CASES))
def test_crafted_annealing_states_are_refused(tmp_path, anneal_state, case):
    state = anneal_state()
    tamper, fragment = ANNEAL_CASES[case]
    tamper(state)
    _refused(tmp_path, "reconstruct", state, fragment)
