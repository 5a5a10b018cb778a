"""``morphopack measure PACKING -o DIR``: the command line and scene steps (``measure``, ``histograms``)."""

from __future__ import annotations

from pathlib import Path

from morphopack.packing.errors import InputError
from morphopack.workflows.cli.arguments import (add_image_arguments, add_segmentation_arguments, non_negative, positive,
                                                settings_from_args, tolerance_or_auto)
from morphopack.workflows.cli.command_scene import command_parser, option_keys
from morphopack.workflows.pipelines.measure import MeasureSettings, measure
from morphopack.workflows.pipelines.options import from_mapping
from morphopack.workflows.runtime.guards import check_measure

HELP = "Measure a packing: two-point functions B(h), C(h) and C_c (--two-point), order metrics (--order)."
DEFAULTS = MeasureSettings(packing=Path("packing.txt"), output=Path("measure"))


def add_arguments(parser) -> None:
    """Options of ``morphopack measure`` (those of every measurement included)."""
    parser.add_argument("packing", type=Path, help="structure to measure (any packing format, or a 3D image)")
    parser.add_argument("-o", "--output", type=Path, required=True, help="output folder (created if missing)")
    parser.add_argument("--format", default=DEFAULTS.structure.format,
                        help="input format when the extension does not say it")
    add_image_arguments(parser)
    add_segmentation_arguments(parser)  # images are measured through their grain centres

    group = parser.add_argument_group("two-point functions")
    group.add_argument("--two-point", action="store_true", help="compute B(h), C(h) and C_c")
    group.add_argument("--directions", default=DEFAULTS.directions,
                       help="comma-separated: x, y, z, iso (orientation average) or vectors a:b:c")
    group.add_argument("--hmax", type=positive, default=DEFAULTS.hmax,
                       help="largest lag, length units (default 10 R, R mean radius)")
    group.add_argument("--dh", type=positive, default=DEFAULTS.dh, help="lag step, length units (default R/20)")
    group.add_argument("--region", default=DEFAULTS.region,
                       help="non-periodic data: where centres are complete, for minus-sampling: box (default), "
                       "ball, [ball:]X,Y,Z,R, [box:]X0,Y0,Z0,X1,Y1,Z1 (length units)")
    group.add_argument("--compare", type=Path, default=DEFAULTS.compare, metavar="OTHER",
                       help="another packing whose B(h) is overlaid on the plot (e.g. the FCC start)")

    group = parser.add_argument_group("order metrics")
    group.add_argument("--order", action="store_true",
                       help="compute Q6, coordination number, g(r) and the jamming certificate (rattlers, Z among "
                       "non-rattlers, local q6 and crystalline fraction, split second peak)")
    group.add_argument("--neighbours", type=int, default=DEFAULTS.neighbours,
                       help="nearest neighbours for Steinhardt q6")
    group.add_argument("--contact-tolerance", type=non_negative, default=DEFAULTS.contact_tolerance,
                       help="contact if d <= (r_i + r_j)(1 + tolerance): relative tolerance")
    group.add_argument("--rdf-rmax", type=positive, default=DEFAULTS.rdf_rmax,
                       help="g(r) range, length units (default 5 R, at most L/2)")
    group.add_argument("--rdf-bins", type=int, default=DEFAULTS.rdf_bins, help="g(r) bins")
    group.add_argument("--certificate-tolerance", type=tolerance_or_auto, default=DEFAULTS.certificate_tolerance,
                       help="jamming certificate: contact if the gap is below this fraction of r_i + r_j "
                       "(rattlers, Z among non-rattlers, isostatic counting); auto (default): the smallest of "
                       "1e-7 ... 1e-2 (10 per decade) at which the network is isostatic, its Z(tol) curve in "
                       "contacts.png; none of them: not jammed")

    group = parser.add_argument_group("local-number histograms")
    group.add_argument("--histograms", default=DEFAULTS.histograms, metavar="AxBxC@S,...",
                       help="window shapes and grid steps (packing length units, decimals allowed), "
                       "e.g. 64x64x128@32,64x64x256@32; each shape in the orientations x, y, z; "
                       "non-periodic data: windows fully inside --region (default: the box)")
    group.add_argument("--histogram-orientations", default=DEFAULTS.histogram_orientations,
                       help="orientations (axis of the longest window side), comma-separated among x, y, z")


def checked(settings: MeasureSettings) -> MeasureSettings:
    """``settings``, once the memory guard has accepted them (input headers only)."""
    check_measure(settings)
    return settings


def run(args) -> int:
    """Command-line handler: print one summary line."""
    metrics = measure(checked(settings_from_args(MeasureSettings, args)))
    parts = [f"{metrics['n']} spheres", f"p = {metrics['density']:.6f}"]
    if metrics.get("Cc"):
        parts.append("Cc " + " ".join(f"{k}={v:.4g}" for k, v in metrics["Cc"].items()))
    if "Q6" in metrics:
        parts.append(f"Q6 = {metrics['Q6']:.4f}, coordination {metrics['coordination']:.3f}")
        certificate = metrics["certificate"]
        if "jammed" in certificate:
            verdict = "jammed" if certificate["jammed"] else "not jammed"
            parts.append(f"{verdict} at contact tolerance {certificate['tolerance']:.2g}")
    print(f"{args.output}: " + ", ".join(parts))
    return 0


def parser():
    """The parser of this command alone (scene files are checked against it)."""
    return command_parser("morphopack measure", add_arguments)


def scene_keys():
    """Keys a ``[measure]`` scene table may have: every option dest, ``packing`` and ``output``."""
    return option_keys(parser())


def _scene_settings(options, out, **values) -> MeasureSettings:
    """MeasureSettings of a scene step: paths relative to the scene's output folder."""
    merged = {**options, **values}
    merged["packing"] = out / merged.get("packing", DEFAULTS.packing)
    merged["output"] = out / merged.get("output", DEFAULTS.output)
    if merged.get("compare") is not None:
        merged["compare"] = out / merged["compare"]
    return checked(from_mapping(MeasureSettings, merged))


def scene_settings(options, out) -> MeasureSettings:
    """The checked settings of a ``[measure]`` table (checked before any step of the scene runs)."""
    directions = options.get("directions", DEFAULTS.directions)
    return _scene_settings(options, out, directions=",".join(map(str, directions))
                           if isinstance(directions, list) else directions)


def scene_step(options, out, progress):
    """Scene step ``measure``: ``packing`` (default packing.txt) and ``output`` (default measure)
    are relative to the scene's output folder; other keys are the options (dest names, e.g.
    ``two_point = true``, ``directions = "x,y,z"``, ``order = true``)."""
    settings = scene_settings(options, out)
    metrics = measure(settings)
    parts = [f"p = {metrics['density']:.4f}"]
    if metrics.get("Cc"):
        parts.append(f"Cc mean = {metrics['Cc']['mean']:.4g}")
    if "Q6" in metrics:
        parts.append(f"Q6 = {metrics['Q6']:.4f}")
    return f"{', '.join(parts)} -> {settings.output}"


#: Keys of a ``[histograms]`` scene step.
HISTOGRAM_SCENE_KEYS = {"windows", "orientations", "region", "packing", "output"}


def histograms_scene_settings(options, out) -> MeasureSettings:
    """The checked settings of a ``[histograms]`` table (checked before any step of the scene runs)."""
    if "windows" not in options:
        raise InputError("[histograms] needs 'windows', e.g. windows = \"64x64x128@32,64x64x256@32\"")
    orientations = options.get("orientations", DEFAULTS.histogram_orientations)
    region = options.get("region")
    return _scene_settings(
        {}, out, packing=options.get("packing", DEFAULTS.packing), output=options.get("output", "histograms"),
        histograms=options["windows"],
        histogram_orientations=",".join(orientations) if isinstance(orientations, list) else orientations,
        region=",".join(str(v) for v in region) if isinstance(region, list) else region)


def histograms_scene_step(options, out, progress):
    """Scene step ``histograms``: ``windows`` (e.g. ``"64x64x128@32"``), optional ``orientations``
    (``"x,y,z"``), ``region`` (6 numbers or a string), ``packing`` (default packing.txt) and
    ``output`` (default ``histograms``), both relative to the scene's output folder."""
    settings = histograms_scene_settings(options, out)
    metrics = measure(settings)
    shapes = ", ".join(f"{label} A={entry['anisotropy']:.3g}" if entry["anisotropy"] is not None else label
                       for label, entry in metrics["histograms"].items())
    return f"histograms {shapes} -> {settings.output}"
