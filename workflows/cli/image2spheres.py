"""``morphopack image2spheres IMAGE -o DIR``: the command line and scene step of the image -> spheres pipeline."""

from __future__ import annotations

from pathlib import Path

from morphopack.workflows.cli.arguments import add_image_arguments, add_segmentation_arguments, settings_from_args
from morphopack.workflows.cli.command_scene import command_parser, option_keys
from morphopack.workflows.pipelines.image2spheres import Image2SpheresSettings, image2spheres
from morphopack.workflows.pipelines.options import from_mapping
from morphopack.workflows.runtime.datasets import expand_datasets
from morphopack.workflows.runtime.guards import check_image

HELP = ("Segment a 3D image (tomography) into grains: threshold, label, separate touching grains; write "
        "centres as a packing, granulometry CSV/PNG and metrics.json.")
DEFAULTS = Image2SpheresSettings(image=Path("image.tif"), output=Path("image2spheres"))


def add_arguments(parser) -> None:
    """Options of ``morphopack image2spheres``."""
    parser.add_argument("image", type=Path, help="3D image: .tif/.tiff stack, folder of .tif slices, .raw, .npy or .vti")
    parser.add_argument("-o", "--output", type=Path, required=True, help="output folder (created if missing)")
    add_image_arguments(parser)
    add_segmentation_arguments(parser)
    group = parser.add_argument_group("outputs")
    group.add_argument("--drop-border", action="store_true", default=DEFAULTS.drop_border,
                       help="leave grains cut by the image border out of packing.txt too (they always count for the "
                       "volume fraction and never for the size distribution)")
    group.add_argument("--bins", default=DEFAULTS.bins,
                       help="radius bins of the size distribution: a count or a numpy rule (auto, fd, sturges)")
    group.add_argument("--labels", action="store_true", default=DEFAULTS.labels,
                       help="also write the label image DIR/labels.tif (int32; with --chunks DIR/labels.npy, "
                       "memory-mapped, written chunk by chunk)")


def checked(settings: Image2SpheresSettings) -> Image2SpheresSettings:
    """``settings``, once the memory guard has accepted the image (header only)."""
    check_image(settings.image, settings.reading, "segmenting an image", settings.segmentation)
    return settings


def run(args) -> int:
    """Command-line handler: print one summary line."""
    metrics = image2spheres(checked(settings_from_args(Image2SpheresSettings, args)), progress=True)
    r = metrics["equivalent_radius"]
    size = f", mean equivalent radius {r['mean']:.4g} (std {r['std']:.3g})" if r else ""
    print(f"{args.output}: {metrics['grains']} grains ({metrics['border_grains']} on the border), "
          f"p = {metrics['volume_fraction']:.4f}{size}, separation {metrics['segmentation']['method']}")
    return 0


def parser():
    """The parser of this command alone (scene files are checked against it)."""
    return command_parser("morphopack image2spheres", add_arguments)


def scene_keys():
    """Keys of an ``[image2spheres]`` scene table: the option dest names, ``image`` and ``output``."""
    return option_keys(parser())


def scene_step(options, out, progress):
    """Scene step ``image2spheres``: ``image`` (default image.tif; ``{dataset:NAME/FILE}`` names a fetched
    data set, e.g. ``{dataset:concrete/neutron}``) and ``output`` (default
    image2spheres) relative to the scene's output folder; other keys are option dest names
    (``separate = "watershed"``, ``smooth = 1.0``, ``periodic = true``…)."""
    settings = scene_settings(options, out)
    metrics = image2spheres(settings)
    return f"{metrics['grains']} grains, p = {metrics['volume_fraction']:.4f} -> {settings.output}"


def scene_settings(options, out) -> Image2SpheresSettings:
    """The checked settings of an ``[image2spheres]`` table (checked before any step of the scene runs)."""
    values = {**options, "image": out / expand_datasets(options.get("image", DEFAULTS.image)),
              "output": out / options.get("output", DEFAULTS.output)}
    if values.get("raw_shape") is not None:
        values["raw_shape"] = tuple(values["raw_shape"])
    return checked(from_mapping(Image2SpheresSettings, values))
