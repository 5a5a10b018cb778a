"""Choose a file format by name or extension and read/write packings with it."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from morphopack.packing import InputError

from . import csv_table, liggghts_data, liggghts_dump, npz, vtu, yade_text


@dataclass(frozen=True)
class Format:
    """A file format of packings.

    Attributes
    ----------
    name : str
        Name used by ``format=`` and ``--format-in``/``--format-out``.
    extensions : tuple of str
        File name endings (lower case, with the dot) that select it.
    description : str
        One line for help texts.
    read : callable
        ``read(path, **options) -> Packing``.
    write : callable
        ``write(packing, path, **options)``, atomic.
    """

    name: str
    extensions: tuple
    description: str
    read: Callable
    write: Callable


#: The formats by name, in the order of help texts.
FORMATS = {
    module.NAME: Format(module.NAME, module.EXTENSIONS, module.DESCRIPTION, module.read, module.write)
    for module in (yade_text, npz, vtu, liggghts_data, liggghts_dump, csv_table)
}


def accepted() -> str:
    """``"yade (.txt), npz (.npz), ..."`` for messages."""
    return ", ".join(f"{f.name} ({' '.join(f.extensions)})" for f in FORMATS.values())


def format_for(path, format=None) -> Format:
    """The Format named ``format``, else the one whose extension ``path`` has.

    Raises
    ------
    InputError
        For an unknown name, or an extension no format has (the message lists
        the accepted names and extensions).
    """
    if format is not None:
        if format not in FORMATS:
            raise InputError(f"unknown format {format!r}; accepted: {accepted()}")
        return FORMATS[format]
    suffix = Path(path).suffix.lower()
    for candidate in FORMATS.values():
        if suffix in candidate.extensions:
            return candidate
    what = f"extension {suffix!r}" if suffix else "no extension"
    raise InputError(f"{path}: cannot tell the format from {what}; accepted: {accepted()} (or name the format)")


def read_packing(path, format=None, **options):
    """Read a Packing from ``path``.

    Parameters
    ----------
    path : str or Path
    format : str, optional
        A name in :data:`FORMATS`; default: from the extension of ``path``.
    **options
        Passed to the format's reader: ``snapshot=`` (liggghts-dump: index,
        default −1 = last), ``periodic=`` (liggghts-data: 3 flags).

    Raises
    ------
    InputError
        One line naming the file (and line, for text formats) for anything
        wrong with the file or the format choice.
    """
    chosen = format_for(path, format)
    try:
        return chosen.read(path, **options)
    except (OSError, UnicodeError) as error:
        raise InputError(f"cannot read {path}: {getattr(error, 'strerror', None) or error}") from None


def write_packing(packing, path, format=None, **options):
    """Write ``packing`` to ``path`` atomically (temporary file, then rename).

    Parameters
    ----------
    packing : Packing
    path : str or Path
    format : str, optional
        A name in :data:`FORMATS`; default: from the extension of ``path``.
    **options
        Passed to the format's writer: ``density=`` (liggghts-data, default
        2500), ``timestep=`` (liggghts-dump, default 0), ``comments=`` (yade
        text: extra ``# ...`` lines, e.g. the container of a reconstruction).

    Raises
    ------
    InputError
        For an unknown format or a file that cannot be written (missing
        folder, no permission).
    """
    chosen = format_for(path, format)
    try:
        chosen.write(packing, path, **options)
    except OSError as error:
        raise InputError(f"cannot write {path}: {error.strerror or error}") from None
