"""Batch DEM runs: drive a yade-batch table through the workflow, merge every job's results into one table.

Two sub-commands (``python -m morphopack.workflows.studies.batch --help``)::

    sweep TABLE --engine liggghts|yade -o DIR   one `morphopack compact` per table line
    collect DIR... -o PREFIX                    PREFIX.csv + PREFIX.md from every job in DIR

``sweep`` reads a ``readParamsFromTable`` table (yade_scripts/dem_sweep.table,
the one yade-batch runs with dem_compress.py): for each line it makes a
random starting packing of ``n`` spheres at ``init_density`` (random
sequential addition with ``seed``; YADE's makeCloud plays that part in the
yade-batch jobs) and compacts it with :func:`workflows.compact.compact`
into ``DIR/<description>/``.

``collect`` merges every job found below the folders: ``run.json`` of
``morphopack compact`` runs and the ``<name>.json`` stats of dem_compress.py /
dem_deposit.py jobs (yade-batch), whose packing is measured here with the
same :func:`workflows.compact.measure`, so that every row has the same
columns (:data:`COLUMNS`). Folders holding no DEM job but the
``<name>.stats.json`` of jamming.py jobs (yade_scripts/jamming_sweep.table)
give the jamming table instead (:func:`collect_jamming`, :data:`JAM_COLUMNS`:
φ, Q6, Z among non-rattlers, jammed by the certificate's counting and by
the generator's force balance).
"""

from __future__ import annotations

import argparse
import ast
import csv
import io
import json
import sys
from pathlib import Path

from morphopack.analysis.atomic import atomic_write
from morphopack.analysis.formats import read_packing, write_packing
from morphopack.packing import InputError

from morphopack.workflows.pipelines.compact import CompactSettings, compact, measure

#: Columns of the merged table, in order.
COLUMNS = (
    "job", "engine", "mode", "friction", "target_stress_Pa", "target_density", "n", "final_density",
    "final_density_global", "final_stress_Pa", "coordination", "coordination_non_rattlers", "rattler_fraction",
    "max_overlap_relative", "steps", "wall_time_s", "converged",
)

#: Columns of the jamming table (jamming.py jobs).
JAM_COLUMNS = (
    "job", "n", "compression_rate", "target_density", "density", "jammed", "generator_jammed", "q6", "z_backbone",
    "rattler_fraction", "crystalline_fraction", "wall_time_s",
)

#: Table columns that are CompactSettings fields: the DEM vocabulary of morphopack.packing.dem, shared by the
#: settings, the YADE scripts' tables and the LIGGGHTS decks.
TABLE_TO_SETTINGS = {name: name for name in (
    "friction", "stress", "density", "young", "poisson", "restitution", "particle_density", "scale", "strain_rate",
    "timestep", "timestep_fraction", "rayleigh_limit")}
#: Table columns used to make the starting packing, or ignored by the workflow.
TABLE_OTHERS = {"description", "n", "radius", "init_density", "seed", "out_dir", "packing_file", "max_iters",
                "max_unbalanced", "rel_stress_tol", "damping", "history_every"}


def read_table(path) -> list:
    """The lines of a ``readParamsFromTable`` table as dicts (values evaluated, ``=`` repeats the line above).

    Raises
    ------
    InputError
        ``<file>:<line>: ...`` for a line with the wrong number of values, a
        value that is not a Python literal, or ``=`` on the first line.
    """
    path = Path(path)
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except OSError as error:
        raise InputError(f"cannot read {path}: {error.strerror or error}") from None
    header, rows = None, []
    for lineno, line in enumerate(lines, start=1):
        tokens = line.split("#", 1)[0].split()
        if not tokens:
            continue
        if header is None:
            header = tokens
            continue
        if len(tokens) != len(header):
            raise InputError(f"{path}:{lineno}: {len(tokens)} values for the {len(header)} columns {' '.join(header)}")
        row = {}
        for name, token in zip(header, tokens):
            if token == "=":
                if not rows:
                    raise InputError(f"{path}:{lineno}: '=' on the first line has no value above to repeat")
                row[name] = rows[-1][name]
            elif name == "description":
                row[name] = token
            else:
                try:
                    row[name] = ast.literal_eval(token)
                except (ValueError, SyntaxError):
                    raise InputError(f"{path}:{lineno}: {name} = {token!r} is not a Python literal") from None
        rows.append(row)
    if not rows:
        raise InputError(f"{path}: no job lines")
    return rows


def sweep(table, engine, out_dir, nproc=1, **overrides) -> list:
    """Run ``morphopack compact`` once per table line; return the run records.

    Parameters
    ----------
    table : str or Path
        A yade-batch table of dem_compress.py parameters.
    engine : {"liggghts", "yade"}
    out_dir : str or Path
        Jobs go to ``out_dir/<description>/``.
    nproc : int
        ``--np`` of every job.
    **overrides
        CompactSettings fields applied to every job (e.g. ``chunk=500``).
    """
    from morphopack.packing.rsa import random_sequential_addition

    rows = read_table(table)
    unknown = set().union(*rows) - set(TABLE_TO_SETTINGS) - TABLE_OTHERS
    if unknown:
        raise InputError(f"{table}: columns {sorted(unknown)} have no counterpart in morphopack compact")
    out = Path(out_dir)
    records = []
    for row in rows:
        job = out / str(row.get("description", f"job{len(records)}"))
        try:
            job.mkdir(parents=True, exist_ok=True)
            start = random_sequential_addition(row.get("init_density", 0.3), int(row.get("n", 200)),
                                               row.get("radius", 1.0), int(row.get("seed", 1)), 2000)
        except InputError:
            raise
        except (OSError, TypeError, ValueError, OverflowError) as error:
            raise InputError(f"{table}: job {job.name}: n, init_density, radius, seed must be numbers and the "
                             f"description a folder name ({type(error).__name__}: {error})") from None
        if not start.complete:
            raise InputError(f"{table}: job {job.name}: RSA placed {start.packing.n} of {start.requested} spheres")
        write_packing(start.packing, job / "start.txt")
        options = {field: row[name] for name, field in TABLE_TO_SETTINGS.items() if name in row}
        if options.get("density") == 0:
            options.pop("density")
        if options.get("timestep") == 0:
            options.pop("timestep")
        settings = CompactSettings(packing=str(job / "start.txt"), engine=engine, np=nproc, **{**options, **overrides})
        try:
            settings.validate()
        except InputError as error:
            raise InputError(f"{table}: job {job.name}: {error}") from None
        except (TypeError, ValueError) as error:  # e.g. friction = 'abc'
            raise InputError(f"{table}: job {job.name}: a value of the wrong type ({error})") from None
        record = compact(settings, job)
        print(f"[{job.name}] {engine}: bulk density {record['final_density']:.4f}, "
              f"coordination {record['coordination'] or 0:.2f}")
        records.append(record)
    return records


def collect(folders) -> list:
    """Rows (dicts with :data:`COLUMNS`) of every job found below ``folders``, sorted by job."""
    rows = []
    for path, data in _json_records(folders, "*.json"):
        if path.name == "run.json" and "engine" in data and "final_density" in data:
            rows.append(_row_from_run(path, data))
        elif data.get("script") in ("dem_compress", "dem_deposit") and "packing" in data:
            rows.append(_row_from_stats(path, data))
    return sorted(rows, key=lambda row: row["job"])


def collect_jamming(folders) -> list:
    """Rows (dicts with :data:`JAM_COLUMNS`) of every jamming.py job below ``folders``, sorted by job."""
    rows = []
    for path, data in _json_records(folders, "*.stats.json"):
        if data.get("script") == "jamming" and "certificate" in data:
            jam, certificate, params = data["jamming"], data["certificate"], data.get("parameters", {})
            rows.append({
                "job": str(path.parent / Path(data["packing"]).stem), "n": jam["n"],
                "compression_rate": params.get("compression_rate"), "target_density": params.get("density"),
                "density": jam["density"], "jammed": certificate["jammed"], "generator_jammed": jam["jammed"],
                "q6": certificate.get("q6"), "z_backbone": certificate["z_backbone"],
                "rattler_fraction": certificate["rattler_fraction"],
                "crystalline_fraction": certificate.get("crystalline_fraction"), "wall_time_s": jam["wall_time"],
            })
    return sorted(rows, key=lambda row: row["job"])


def _json_records(folders, pattern):
    """(path, dict) of every readable JSON object in a file matching ``pattern`` below ``folders``."""
    for folder in map(Path, folders):
        for path in sorted(folder.rglob(pattern)):
            try:
                data = json.loads(path.read_text(encoding="utf-8"))
            except (OSError, ValueError):
                continue
            if isinstance(data, dict):
                yield path, data


def _row_from_run(path, data) -> dict:
    row = {name: data.get(name) for name in COLUMNS}
    row["job"] = str(path.parent)
    return row


def _row_from_stats(path, data) -> dict:
    packing = read_packing(path.parent / data["packing"])
    params = data.get("parameters", {})
    row = {name: data.get(name) for name in COLUMNS}
    row.update(measure(packing))
    density = params.get("density") or None
    row.update(
        job=str(path.with_suffix("")), engine="yade", mode="packing" if data["script"] == "dem_compress" else "pour",
        friction=params.get("friction"), target_stress_Pa=None if density else params.get("stress"),
        target_density=density, n=packing.n, final_stress_Pa=data.get("final_stress"),
    )
    return {name: row.get(name) for name in COLUMNS}


def write_tables(rows, prefix, columns=COLUMNS) -> tuple[Path, Path]:
    """PREFIX.csv and PREFIX.md (markdown table) of ``rows`` (``columns``); returns both paths."""
    prefix = Path(prefix)
    prefix.parent.mkdir(parents=True, exist_ok=True)
    csv_path, md_path = prefix.with_name(prefix.name + ".csv"), prefix.with_name(prefix.name + ".md")
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=columns, lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    with atomic_write(csv_path) as handle:
        handle.write(buffer.getvalue())
    with atomic_write(md_path) as handle:
        handle.write("| " + " | ".join(columns) + " |\n|" + "---|" * len(columns) + "\n")
        for row in rows:
            handle.write("| " + " | ".join(_cell(row.get(name)) for name in columns) + " |\n")
    return csv_path, md_path


def _cell(value) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


def main(argv=None) -> int:
    """``python -m morphopack.workflows.studies.batch sweep|collect ...``."""
    parser = argparse.ArgumentParser(prog="python -m morphopack.workflows.studies.batch", description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("sweep", help="one morphopack compact per line of a yade-batch table, then collect")
    run.add_argument("table", type=Path)
    run.add_argument("--engine", choices=("liggghts", "yade"), default="liggghts")
    run.add_argument("--np", type=int, default=1)
    run.add_argument("-o", "--output", type=Path, required=True, help="folder of the jobs (DIR/<description>/)")
    merge = sub.add_parser("collect", help="merge run.json / dem stats (or jamming stats) of every job below the folders")
    merge.add_argument("folders", type=Path, nargs="+")
    merge.add_argument("-o", "--output", type=Path, required=True, help="PREFIX: writes PREFIX.csv and PREFIX.md")
    args = parser.parse_args(argv)
    try:
        if args.command == "sweep":
            sweep(args.table, args.engine, args.output, args.np)
            folders, prefix = [args.output], args.output / "sweep"
        else:
            folders, prefix = args.folders, args.output
        rows, columns = collect(folders), COLUMNS
        if not rows:
            rows, columns = collect_jamming(folders), JAM_COLUMNS
        if not rows:
            raise InputError(f"no job results (run.json, dem or jamming stats) below {', '.join(map(str, folders))}")
        paths = write_tables(rows, prefix, columns)
    except InputError as error:
        print(f"morphopack: error: {error}", file=sys.stderr)
        return 2
    print(f"{len(rows)} jobs -> {paths[0]}, {paths[1]}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
