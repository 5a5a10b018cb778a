"""YADE text format: one sphere per line, ``x y z r``, read by ``yade.ymport.text``.

Layout written::

    #format x_y_z_r
    # box_lo 0 0 0
    # box_hi 10 10 10
    # periodic 1 1 1
    1.5 2.5 3.5 1
    ...

All numbers as ``%.17g`` (bit-exact float64 round trip), length units of the
packing. ``yade.ymport.text`` (yade 2023.02a) skips every line whose first word
starts with ``#``; a first word ``#format`` sets its column layout, and
``x_y_z_r`` is its default. It fails on blank lines (it indexes the first word
of each line), so none are written.
"""

from __future__ import annotations

from morphopack.analysis.atomic import atomic_write

from ._text import BoxComments, TextFile, box_comment_lines, sphere_lines, spheres_to_packing

NAME = "yade"
EXTENSIONS = (".txt",)
DESCRIPTION = "YADE text, 'x y z r' per line (yade.ymport.text / export.text)"

COLUMNS = ("x", "y", "z", "r")


def read(path):
    """Read a YADE text file ``x y z r`` into a Packing.

    Parameters
    ----------
    path : str or Path
        The file. Blank lines are skipped; lines starting with ``#`` are
        comments, except the box comments ``# box_lo x y z``,
        ``# box_hi x y z`` and ``# periodic px py pz`` (0/1), and YADE's
        ``#format`` line, which must name ``x_y_z_r`` (files from
        ``yade.export.text``).

    Returns
    -------
    Packing
        Without box comments (e.g. a file from ``yade.export.text``) the box is
        the spheres' bounding box [min(c − r), max(c + r)] per axis and no axis
        is periodic.

    Raises
    ------
    InputError
        ``<file>:<line>: ...`` for a line that is not four finite numbers, a
        radius ≤ 0, a centre outside a non-periodic box, a bad box comment.
    """
    source = TextFile(path)
    box = BoxComments(source)
    centres, radii, linenos = [], [], []
    for lineno, line in source.lines():
        tokens = line.split()
        if not tokens:
            continue
        if tokens[0] == "#format":
            if tokens[1:] != ["x_y_z_r"]:
                raise source.error(lineno, f"YADE text layout {' '.join(tokens[1:])!r} not supported (only x_y_z_r)")
        elif tokens[0].startswith("#"):
            box.parse(lineno, line)
        else:
            *centre, radius = source.numbers(lineno, tokens, COLUMNS)
            centres.append(centre)
            radii.append(radius)
            linenos.append(lineno)
    return spheres_to_packing(source, centres, radii, linenos, box.box)


def write(packing, path, comments=()):
    """Write ``packing`` as YADE text (``#format x_y_z_r``, box comments, ``comments`` as ``# ...``, ``x y z r`` lines)."""
    with atomic_write(path) as handle:
        handle.write("#format x_y_z_r\n")
        for line in box_comment_lines(packing):
            handle.write(line + "\n")
        for line in comments:
            handle.write(f"# {line}\n")
        for line in sphere_lines(packing):
            handle.write(line + "\n")
