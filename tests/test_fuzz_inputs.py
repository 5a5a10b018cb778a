"""Input fuzzing through the command line: malformed packing files (every format), dumps, yade-batch
tables, scene files and images give a one-line ``morphopack: error: ...`` and exit status 2 — never a
traceback, an internal error or a hang.

Each example mutates a valid file (truncation, a token replaced by an odd one, lines inserted, deleted
or duplicated, bytes flipped) and runs ``workflows.cli.main`` in-process. Mutations that happen to stay
valid may exit 0 (or 1 for ``verify`` of an overlapping packing). Geometry that is valid but extreme
(boxes 10³⁰⁰ wide, radii 10⁻³²⁰) is the subject of the extremes tests; here the commands are the
parsing ones (``verify``, ``convert``, ``image2spheres``, scene loading), so every example is short.
"""

import contextlib
import io
import json
import os
import signal
import tempfile
import zipfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from morphopack.analysis.formats import DumpSnapshot, write_dump_snapshots, write_packing
from morphopack.analysis.images import VoxelImage, write_image
from morphopack.packing.lattice import fcc_packing
from morphopack.workflows.cli import scene as run_scene
from morphopack.workflows.studies import batch as batch_collect
from morphopack.workflows.cli import main

#: examples per test; MORPHOPACK_FUZZ_EXAMPLES=2000 for a deeper search (minutes)
EXAMPLES = int(os.environ.get("MORPHOPACK_FUZZ_EXAMPLES", "40"))
FUZZ = settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                        HealthCheck.function_scoped_fixture])
#: images that stay valid are segmented and plotted (0.2 s each): fewer examples
FUZZ_IMAGES = settings(FUZZ, max_examples=max(1, EXAMPLES // 2))
ODD = ["nan", "inf", "-inf", "1e999", "-1", "0", "-0", "1e-320", "abc", "#", "", " ", "\t", ",", ";", "\x00",
       "é", "1_0", "0x10", "ITEM:", "ITEM: ATOMS id type x y z radius", "ITEM: NUMBER OF ATOMS", "atoms",
       "0 1 xlo xhi", "Atoms", "# box_lo", "# box_hi 1 1", "# periodic 1 1 1", "x,y,z,r", "<", "</DataArray>",
       "99999999999999999999", "1e308", "=", "'", '"', "[", "{", "1.5.2", "'abc'", "[1]", "None", "True", "(1,2)"]


class Hang(Exception):
    """Raised by SIGALRM when an example runs too long."""


def _alarm(signum, frame):
    raise Hang("the command did not finish within the time limit")


def cli(argv, limit=30):
    """``main(argv)`` in-process: (status, stderr lines); an exception or a hang fails the test."""
    err, out = io.StringIO(), io.StringIO()
    previous = signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(limit)
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
            try:
                status = main(argv)
            except SystemExit as exit_:  # argparse errors
                status = exit_.code
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
    return status, err.getvalue().strip().splitlines()


def assert_clean(status, lines, allowed=(0, 1, 2)):
    """Exit status allowed; stderr: warnings then, for status 2, one error line; no traceback/internal error."""
    text = "\n".join(lines)
    assert "Traceback" not in text and "internal error" not in text, text
    assert status in allowed, (status, text)
    errors = [line for line in lines if not line.startswith("morphopack: warning:")]
    if status == 2:
        assert len(errors) == 1 and errors[0].startswith("morphopack: error: "), text
    else:
        assert not errors, text


# ---------------------------------------------------------------------- mutations
@st.composite
def mutated_text(draw, text):
    """``text`` with 1–4 mutations."""
    lines = text.splitlines(keepends=True) or [""]
    for _ in range(draw(st.integers(1, 4))):
        op = draw(st.sampled_from(["truncate", "token", "insert", "delete", "duplicate", "chars"]))
        k = draw(st.integers(0, max(0, len(lines) - 1)))
        if op == "truncate":
            joined = "".join(lines)
            cut = draw(st.integers(0, len(joined)))
            lines = joined[:cut].splitlines(keepends=True) or [""]
        elif op == "token":
            tokens = lines[k].split(" ")
            j = draw(st.integers(0, len(tokens) - 1))
            tokens[j] = draw(st.sampled_from(ODD))
            lines[k] = " ".join(tokens)
        elif op == "insert":
            junk = " ".join(draw(st.lists(st.sampled_from(ODD), min_size=1, max_size=7)))
            lines.insert(k, junk + "\n")
        elif op == "delete" and len(lines) > 1:
            del lines[k]
        elif op == "duplicate":
            lines.insert(k, lines[k])
        else:
            chars = draw(st.text(min_size=1, max_size=8))
            pos = draw(st.integers(0, len(lines[k])))
            lines[k] = lines[k][:pos] + chars + lines[k][pos:]
    return "".join(lines)


@st.composite
def mutated_bytes(draw, blob):
    """``blob`` truncated and/or with a few bytes changed."""
    data = bytearray(blob)
    for _ in range(draw(st.integers(1, 4))):
        if draw(st.booleans()) and len(data) > 1:
            del data[draw(st.integers(1, len(data) - 1)):]
        else:
            pos = draw(st.integers(0, len(data) - 1))
            data[pos] = draw(st.integers(0, 255))
    return bytes(data)


def _seed_files():
    """A small valid packing in every format, and a 3-snapshot LIGGGHTS dump."""
    folder = Path(tempfile.mkdtemp(prefix="fuzz-seed-"))
    packing = fcc_packing(0.3, 1)
    files = {}
    for name in ("p.txt", "p.csv", "p.data", "p.dump", "p.vtu", "p.npz"):
        write_packing(packing, folder / name)
        files[name] = (folder / name).read_bytes()
    snapshots = [DumpSnapshot(step, packing) for step in (0, 100, 200)]
    write_dump_snapshots(folder / "multi.dump", snapshots)
    files["multi.dump"] = (folder / "multi.dump").read_bytes()
    return files


SEEDS = _seed_files()
TEXT_FORMATS = ["p.txt", "p.csv", "p.data", "p.dump", "p.vtu", "multi.dump"]


def _check_packing_file(folder, name, data):
    path = folder / name
    path.write_bytes(data)
    assert_clean(*cli(["verify", str(path)]))
    target = folder / "out.npz"
    status, lines = cli(["convert", str(path), str(target)])
    assert_clean(status, lines, allowed=(0, 2))
    if status == 2:
        assert not target.exists(), "a failed conversion left an output"
    target.unlink(missing_ok=True)


@pytest.mark.parametrize("name", TEXT_FORMATS)
@FUZZ
@given(data=st.data())
def test_malformed_text_packing_files(tmp_path, name, data):
    text = data.draw(mutated_text(SEEDS[name].decode()))
    _check_packing_file(tmp_path, name, text.encode("utf-8", "surrogatepass"))


@pytest.mark.parametrize("name", ["p.npz", "p.vtu"])
@FUZZ
@given(data=st.data())
def test_malformed_binary_packing_files(tmp_path, name, data):
    _check_packing_file(tmp_path, name, data.draw(mutated_bytes(SEEDS[name])))


ARRAYS = st.one_of(st.none(), st.just(np.zeros((2, 3))), st.just(np.ones(2)), st.just(np.array([np.nan] * 3)),
                   st.just(np.array(["a", "b"])), st.just(np.zeros((0, 3))), st.just(np.array([True, False, True])),
                   st.just(np.full((2, 3), np.inf)), st.just(np.array(5)))


@FUZZ
@given(arrays=st.fixed_dictionaries({}, optional={k: ARRAYS for k in
                                                  ("format_version", "centres", "radii", "lo", "hi", "periodic")}))
def test_npz_with_wrong_arrays(tmp_path, arrays):
    path = tmp_path / "p.npz"
    np.savez(path, **{k: v for k, v in arrays.items() if v is not None})
    _check_packing_file(tmp_path, "p.npz", path.read_bytes())


@FUZZ
@given(snapshot=st.sampled_from(["0", "2", "-1", "-3", "3", "-4", "99", "x"]), data=st.data())
def test_dump_snapshot_selection(tmp_path, snapshot, data):
    text = data.draw(st.one_of(st.just(SEEDS["multi.dump"].decode()), mutated_text(SEEDS["multi.dump"].decode())))
    path = tmp_path / "multi.dump"
    path.write_text(text)
    status, lines = cli(["convert", str(path), str(tmp_path / "out.csv"), "--snapshot", snapshot])
    assert_clean(status, lines, allowed=(0, 2))


# ---------------------------------------------------------------------- images
def _seed_images():
    folder = Path(tempfile.mkdtemp(prefix="fuzz-images-"))
    data = np.zeros((8, 8, 8), np.uint8)
    data[2:6, 2:6, 2:6] = 200
    image = VoxelImage(data, 0.5, (0.0, 0.0, 0.0))
    blobs = {}
    for name in ("i.tif", "i.npy", "i.vti", "i.raw"):
        write_image(image, folder / name)
        blobs[name] = (folder / name).read_bytes()
    blobs["i.raw.json"] = (folder / "i.raw.json").read_bytes()
    return blobs


IMAGES = _seed_images()


@pytest.mark.parametrize("name", ["i.tif", "i.npy", "i.vti", "i.raw"])
@FUZZ_IMAGES
@given(data=st.data())
def test_malformed_images(tmp_path, monkeypatch, name, data):
    monkeypatch.setenv("MORPHOPACK_MEMORY", "64M")  # a header claiming a large image is refused, not read
    path = tmp_path / name
    path.write_bytes(data.draw(mutated_bytes(IMAGES[name])))
    if name == "i.raw":
        side = IMAGES["i.raw.json"].decode()
        (tmp_path / "i.raw.json").write_text(data.draw(st.one_of(st.just(side), mutated_text(side))))
    status, lines = cli(["image2spheres", str(path), "-o", str(tmp_path / "grains")])
    assert_clean(status, lines, allowed=(0, 2))


@FUZZ
@given(shape=st.lists(st.sampled_from(["0", "-1", "8", "x", "1e3", "8.5", ""]), min_size=1, max_size=4),
       dtype=st.sampled_from(["uint8", "uint16", "float32", "complex64", "object", "int3", "", "U4"]),
       offset=st.sampled_from(["0", "-5", "7", "1000000", "x"]), order=st.sampled_from(["little", "big", "middle"]))
def test_raw_image_options(tmp_path, shape, dtype, offset, order):
    path = tmp_path / "scan.raw"
    path.write_bytes(bytes(512))
    status, lines = cli(["image2spheres", str(path), "--raw-shape", ",".join(shape), "--raw-dtype", dtype,
                         "--raw-offset", offset, "--byte-order", order, "-o", str(tmp_path / "grains")])
    assert_clean(status, lines, allowed=(0, 2))


def test_empty_and_missing_image_folders(tmp_path):
    (tmp_path / "empty").mkdir()
    (tmp_path / "junk").mkdir()
    (tmp_path / "junk" / "a.tif").write_bytes(b"not a tiff")
    for path in (tmp_path / "empty", tmp_path / "junk", tmp_path / "missing.tif"):
        assert_clean(*cli(["image2spheres", str(path), "-o", str(tmp_path / "grains")]), allowed=(2,))


# ---------------------------------------------------------------------- yade-batch tables
TABLE = (Path(__file__).resolve().parent.parent / "yade_scripts" / "dem_sweep.table").read_text()


class _Stop(Exception):
    """Where compact would start the engine: the table and settings passed its checks."""


@FUZZ
@given(data=st.data())
def test_malformed_yade_batch_tables(tmp_path, monkeypatch, data):
    import morphopack.packing.rsa as rsa
    from morphopack.workflows.pipelines.compact import CompactSettings, prepare

    def compact(settings, job):
        assert isinstance(settings, CompactSettings)
        prepare(settings)  # what compact checks before it starts the engine
        raise _Stop

    real = rsa.random_sequential_addition

    def rsa_stub(density, n, radius, seed, attempts):  # the real RSA, but at most 20 spheres
        return real(density, min(n, 20), radius, seed, attempts)

    monkeypatch.setattr(batch_collect, "compact", compact)
    monkeypatch.setattr(rsa, "random_sequential_addition", rsa_stub)
    path = tmp_path / "sweep.table"
    path.write_text(data.draw(mutated_text(TABLE)))
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            status = batch_collect.main(["sweep", str(path), "-o", str(tmp_path / "jobs")])
        except _Stop:
            status = 0
        except (TypeError, ValueError) as error:  # a table value of the wrong type reaching the settings
            status = f"{type(error).__name__}: {error}"
    assert_clean(status, err.getvalue().strip().splitlines(), allowed=(0, 2))


# ---------------------------------------------------------------------- scene files
VALUES = st.one_of(st.sampled_from(["abc", "", "x,y,z", "4x4x8@2", "packing.txt", "z", "1.5"]),
                   st.sampled_from([-1, 0, 1, 2, 3]), st.sampled_from([-1.0, 0.0, 0.5, 3.0, float("nan"),
                                                                        float("inf")]),
                   st.booleans(), st.lists(st.sampled_from([1, "x", 2.5]), max_size=3),
                   st.just({"a": 1}))
STEP_NAMES = st.sampled_from(list(run_scene.STEPS) + ["dance", ""])


def _toml_value(value):
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return "nan" if value != value else ("inf" if value == float("inf") else repr(value))
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{k} = {_toml_value(v)}" for k, v in value.items()) + " }"
    return str(value)


@st.composite
def scene_files(draw, folder):
    steps = draw(st.lists(STEP_NAMES, min_size=0, max_size=3))
    header = {"output": str(folder), "steps": steps}
    for key in draw(st.lists(st.sampled_from(["output", "steps", "name", "description"]), max_size=2)):
        header[key] = draw(VALUES)
    lines = ["[scene]"] + [f"{k} = {_toml_value(v)}" for k, v in header.items()]
    for step in steps:
        keys = sorted(run_scene.STEPS.get(step, (None, {"junk"}))[1]) + ["junk"]
        lines.append(f"[{step}]" if step else '[""]')
        for key in draw(st.lists(st.sampled_from(keys), unique=True, max_size=3)):
            lines.append(f"{key} = {_toml_value(draw(VALUES))}")
    text = "\n".join(lines) + "\n"
    return draw(st.one_of(st.just(text), mutated_text(text)))


def _stub(name):
    """A scene step that runs its checks up to the simulation (compact and study: all they check before a launch)."""
    from morphopack.workflows.cli import compact as compact_cli
    from morphopack.workflows.cli import study as study_cli
    from morphopack.workflows.pipelines.compact import prepare
    from morphopack.workflows.pipelines.reconstruct import ReconstructSettings

    def step(options, out, progress):
        if name == "compact":
            prepare(compact_cli.scene_settings(options, out))
        elif name == "study":
            study_cli.scene_settings(options, out)
        elif name == "reconstruct":  # as its scene_step: the reference defaults to the scene's packing
            settings = {k: v for k, v in options.items() if k not in ("output", "runs", "aggregates")}
            ReconstructSettings(**{"reference": "{output}/packing.txt", **settings}).validate()
        return "stub"
    return step


CHEAP = {"verify", "slice", "measure"}


@FUZZ
@given(data=st.data())
def test_malformed_scene_files(tmp_path, monkeypatch, data):
    out = Path(tempfile.mkdtemp(dir=tmp_path)) / "out"
    out.mkdir()
    write_packing(fcc_packing(0.3, 3), out / "packing.txt")
    steps = {name: (entry if name in CHEAP else (_stub(name), entry[1])) for name, entry in run_scene.STEPS.items()}
    monkeypatch.setattr(run_scene, "STEPS", steps)
    scene = out.parent / "scene.toml"
    scene.write_text(data.draw(scene_files(out)), encoding="utf-8", errors="surrogatepass")
    assert_clean(*cli(["run", "--list", str(scene)]), allowed=(0, 2))
    status, lines = cli(["run", str(scene), "--no-progress"])
    if status == 1 and lines and "TypeError" in lines[-1] and "unexpected keyword" in lines[-1]:
        pytest.fail(lines[-1])
    assert_clean(status, lines, allowed=(0, 2))


def test_scene_file_not_utf8_nor_toml(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_bytes(b"[scene]\xff\xfe\n")
    assert_clean(*cli(["run", str(bad)]), allowed=(2,))
    bad.write_text("[scene\noutput = 1\n")
    assert_clean(*cli(["run", str(bad)]), allowed=(2,))
    (tmp_path / "dir.toml").mkdir()
    assert_clean(*cli(["run", str(tmp_path / "dir.toml")]), allowed=(2,))


def test_npz_that_is_a_zip_of_junk(tmp_path):
    path = tmp_path / "p.npz"
    with zipfile.ZipFile(path, "w") as archive:
        archive.writestr("centres.npy", b"junk")
    _check_packing_file(tmp_path, "p.npz", path.read_bytes())


# ---------------------------------------------------------------------- checkpoints, histogram specs, radii
def _seed_run_files():
    """A checkpoint of a real generate run, a histogram specification (reconstruct's reference), a radius list."""
    from unittest import mock

    from morphopack.workflows.pipelines.generate import GenerateSettings, generate
    from morphopack.workflows.pipelines.reference import packing_reference, write_histogram_spec
    from morphopack.workflows.runtime import checkpoint as ck

    folder = Path(tempfile.mkdtemp(prefix="fuzz-runs-"))
    with mock.patch.object(ck.Checkpointer, "due", lambda self: self.enabled), \
            mock.patch.object(ck.Checkpointer, "_remove", lambda self: None):  # the last checkpoint stays
        generate(GenerateSettings(density=0.3, cells=2, sweeps=4), folder, progress=False, checkpoint_every=1.0)
    packing = fcc_packing(0.3, 2)
    write_histogram_spec(packing_reference(packing, "2x2x4@1"), folder / "spec.json")
    (folder / "radii.txt").write_text("# radii\n1.0\n1.2\n0.8\n")
    return {"checkpoint": (folder / ck.FILENAME).read_bytes(), "spec": (folder / "spec.json").read_text(),
            "radii": (folder / "radii.txt").read_text()}


RUN_FILES = _seed_run_files()


@FUZZ
@given(data=st.data())
def test_corrupt_checkpoints(tmp_path, data):
    from morphopack.workflows.runtime import checkpoint as ck

    run = Path(tempfile.mkdtemp(dir=tmp_path)) / "run"
    run.mkdir()
    (run / ck.FILENAME).write_bytes(data.draw(mutated_bytes(RUN_FILES["checkpoint"])))
    assert_clean(*cli(["generate", "--resume", str(run), "--no-progress"]), allowed=(0, 2))
    assert not any(p.name.startswith(".") for p in run.iterdir())


@FUZZ
@given(data=st.data())
def test_malformed_histogram_specifications(tmp_path, data):
    tmp_path = Path(tempfile.mkdtemp(dir=tmp_path))
    path = tmp_path / "spec.json"
    path.write_text(data.draw(mutated_text(RUN_FILES["spec"])), encoding="utf-8", errors="surrogatepass")
    status, lines = cli(["reconstruct", "--reference", str(path), "--steps", "20", "--mc-sweeps", "1", "--no-report",
                         "--no-progress", "-o", str(tmp_path / "out")])
    assert_clean(status, lines, allowed=(0, 2))
    if status == 2:
        assert not (tmp_path / "out").exists()


@FUZZ
@given(data=st.data())
def test_malformed_radius_files(tmp_path, data):
    tmp_path = Path(tempfile.mkdtemp(dir=tmp_path))
    (tmp_path / "ref.txt").write_bytes(SEEDS["p.txt"])
    path = tmp_path / "radii.txt"
    path.write_text(data.draw(mutated_text(RUN_FILES["radii"])), encoding="utf-8", errors="surrogatepass")
    status, lines = cli(["reconstruct", "--reference", str(tmp_path / "ref.txt"), "--radii-from", str(path),
                         "--steps", "20", "--mc-sweeps", "1", "--no-report", "--no-progress", "-o",
                         str(tmp_path / "out")])
    assert_clean(status, lines, allowed=(0, 2))
