"""References of a reconstruction: a packing, a 3D image, or a JSON histogram specification.

:func:`load_reference` turns any of them into a :class:`Reference`: target
local-number histograms (every shape × orientation), the box and
periodicity the simulation keeps by default, the number of spheres, the
density and the granulometry (radius sample).

* **Packing** (any format of :mod:`analysis.formats`): histograms of its
  centres in its box (periodic axes wrap), or in ``region`` (windows fully
  inside, no wrapping; e.g. the interior of the Finney ball). Count, density
  (Σ (4/3)πr³ of the centres in the domain / its volume) and radii are
  those of the domain.
* **3D image** (:func:`workflows.image2spheres.load_image_or_packing`):
  segmented into grains (centres and equivalent radii), then as a packing.
* **3D image of a specimen** (a ``mask`` or a ``phase`` in the segmentation
  options, :func:`specimen_reference`): the grains inside the field of view
  (cut ones included), histograms of the windows wholly inside the mask,
  density Σ (4/3)πr³ / mask volume (the aggregate fraction), and the
  *container* of the reconstruction (:mod:`packing.container`): the cylinder
  of the mask (``auto``: the fitted field of view less its margin;
  ``cylinder:CX,CY,R[,Z0,Z1]``: that one; a mask file: the largest z-axis
  cylinder about its mean slice centroid that stays in it), in length
  units, with the box: the image's x, y extent and the cylinder's z ends.
* **JSON histogram specification** (``*.json``, :data:`FORMAT`; written by
  :func:`write_histogram_spec`, e.g. ``reference_histograms.json`` of every
  reconstruction): target histograms, box, count, density and radii, and for
  a specimen the mask the histograms were measured in and the container of
  the reconstruction, so that reading the file back gives the reference it
  was written from (the same histograms, box, mask and container; only the
  spheres themselves are not kept). Example::

      {"format": "morphopack.histograms", "version": 2,
       "box": {"lo": [0, 0, 0], "hi": [20, 20, 20], "periodic": [true, true, true]},
       "n": 764, "density": 0.4,
       "radii": {"value": 1.0},            # or {"sample": [...]} or {"edges": [...], "weights": [...]}
       "container": {"kind": "box"},       # or {"kind": "cylinder", "axis": "z", "cx": ..., "cy": ..., "radius": ...}
       "windows": [{"shape": [4, 4, 8], "step": 2, "orientation": "x",
                    "histogram": [0, 3, 17, ...]}, ...]}

  ``histogram[c]`` is the number of windows holding c centres (or any
  weights proportional to it). ``container`` (default the box) is
  :meth:`packing.container.Container.as_dict`. A specimen's file adds
  ``"mask"``: the bool image (z, y, x) whose windows wholly inside were
  counted (:mod:`analysis.histograms`), in the reference's coordinates::

      "mask": {"shape": [nz, ny, nx], "voxel_size": [vx, vy, vz], "origin": [ox, oy, oz],
               "voxels": 1234, "encoding": "packbits-zlib-base64", "data": "eNrt..."}

  ``data`` is the base64 text of the zlib-compressed bits of the array in C
  order, eight voxels a byte, the first in the highest bit (``numpy.packbits``);
  ``voxels`` (the number of voxels inside) checks it. Decoding needs only the
  standard library and numpy::

      bits = zlib.decompress(base64.b64decode(entry["data"]))
      mask = np.unpackbits(np.frombuffer(bits, np.uint8), count=nz * ny * nx).reshape(nz, ny, nx)

  Version 1 files (no container, no mask) read as before.
"""

from __future__ import annotations

import base64
import json
import math
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from morphopack.analysis.atomic import atomic_write
from morphopack.analysis.granulometry import grains_to_packing, measure_grains
from morphopack.analysis.histograms import HistogramSet, WindowSpec, local_number_histograms, make_domain, window_specs
from morphopack.analysis.images import VoxelImage
from morphopack.analysis.masks import Cylinder, fit_cylinder, mask_for, parse_mask
from morphopack.analysis.resources import check_memory
from morphopack.packing.container import Container
from morphopack.packing.errors import InputError
from morphopack.packing.model import Packing
from morphopack.packing.polydisperse import draw_radii
from morphopack.workflows.pipelines.options import StructureInput

FORMAT = "morphopack.histograms"
VERSION = 2
#: Encoding of a specimen's mask in a histogram specification (module docstring).
MASK_ENCODING = "packbits-zlib-base64"


# ---------------------------------------------------------------- target histograms (duck type of Histograms)
@dataclass(frozen=True, eq=False)
class TargetHistogram:
    """A target histogram h_c of one window spec (the fields the distances use)."""

    spec: WindowSpec
    histogram: np.ndarray

    @property
    def windows(self) -> int:
        """W = Σ h_c."""
        return int(self.histogram.sum())

    @property
    def frequencies(self) -> np.ndarray:
        """f_c = h_c / W."""
        return self.histogram / self.windows

    @property
    def mean(self) -> float:
        """Σ c·f_c."""
        return float(np.dot(np.arange(self.histogram.size), self.frequencies))

    @property
    def variance(self) -> float:
        """Σ (c − mean)²·f_c."""
        c = np.arange(self.histogram.size)
        return float(np.dot((c - self.mean) ** 2, self.frequencies))


@dataclass(frozen=True, eq=False)
class TargetHistograms(HistogramSet):
    """Target histograms by shape label and orientation (what ``WindowCounts.set_reference`` reads)."""

    items: tuple


def as_targets(histograms) -> TargetHistograms:
    """TargetHistograms of an ``analysis.histograms.Histograms`` (or of targets)."""
    return TargetHistograms(tuple(TargetHistogram(h.spec, np.asarray(h.histogram, np.int64)) for h in histograms))


# ---------------------------------------------------------------- the reference
@dataclass(frozen=True, eq=False)
class Reference:
    """What a reconstruction needs from its reference.

    Attributes
    ----------
    source : str
        Path it came from.
    kind : str
        ``"packing"``, ``"image"`` or ``"histograms"``.
    targets : TargetHistograms
        One histogram per window spec.
    specs : list of WindowSpec
        The window specs, shape-major (every orientation of a shape together).
    lo, hi, periodic : ndarray
        Box of the domain of the histograms (the region, if any).
    n : int
        Sphere centres in the domain.
    density : float
        Volume fraction in the domain (dimensionless).
    radii : ndarray
        Radius sample (granulometry) of the spheres in the domain.
    packing : Packing or None
        The reference spheres (None for a histogram specification).
    region : tuple or None
        (x0, y0, z0, x1, y1, z1) when the histograms were taken in a region.
    info : dict
        JSON-ready extras (segmentation record of a specimen, aggregates).
    mask : VoxelImage or None
        Field of view of a specimen (bool, the packing's coordinates): the
        histograms are those of the windows wholly inside it.
    container : Container
        Where the reconstructed spheres must lie wholly (default: the box).
    """

    source: str
    kind: str
    targets: TargetHistograms
    specs: list
    lo: np.ndarray
    hi: np.ndarray
    periodic: np.ndarray
    n: int
    density: float
    radii: np.ndarray
    packing: Packing | None = None
    region: tuple | None = None
    info: dict = field(default_factory=dict)
    mask: object = None
    container: Container = field(default_factory=Container)

    @property
    def volume(self) -> float:
        """Volume of the domain: the mask's for a specimen, else the box's (length units cubed)."""
        if self.mask is not None:
            return float(np.count_nonzero(self.mask.data) * np.prod(self.mask.voxel_size))
        return float(np.prod(self.hi - self.lo))

    def describe(self) -> dict:
        """JSON-friendly summary."""
        return {
            "source": self.source, "kind": self.kind, "n": self.n, "density": self.density,
            "box_lo": self.lo.tolist(), "box_hi": self.hi.tolist(), "periodic": self.periodic.tolist(),
            "region": None if self.region is None else list(self.region),
            "radius_mean": float(self.radii.mean()), "radius_min": float(self.radii.min()),
            "radius_max": float(self.radii.max()),
            "windows": [f"{s.label}@{s.step:g}:{s.orientation}" for s in self.specs],
            "container": self.container.as_dict(),
            "mask_voxels": None if self.mask is None else int(np.count_nonzero(self.mask.data)), **self.info,
        }


def default_windows(radius) -> str:
    """``4Rx4Rx8R@2R,4Rx4Rx16R@2R`` for the mean radius R: two elongated shapes, step 2R.

    With R = 1 at p = 0.35–0.64 a 4×4×8 window holds 10–20 centres and the
    4×4×16 one twice as many; the longer one is the more sensitive to
    aggregates elongated along its axis (Figs. 4–5 of the paper).
    """
    r = float(f"{float(radius):.4g}")
    return f"{4 * r:g}x{4 * r:g}x{8 * r:g}@{2 * r:g},{4 * r:g}x{4 * r:g}x{16 * r:g}@{2 * r:g}"


def packing_reference(packing: Packing, windows=None, region=None, source="packing", kind="packing",
                      info=None) -> Reference:
    """Reference from spheres (histograms of every shape in x, y and z; see the module docstring)."""
    domain = make_domain(packing, region)
    inside = domain.inside(packing.centres)
    n = int(np.count_nonzero(inside))
    if n == 0:
        raise InputError(f"{source}: no sphere centre in the {'region' if region is not None else 'box'}")
    radii = packing.radii[inside]
    density = float(np.sum(4.0 / 3.0 * math.pi * radii**3) / domain.volume)
    windows = windows or default_windows(radii.mean())
    specs = window_specs(windows, ("x", "y", "z"))
    hists = local_number_histograms(packing, specs, region=region)
    for h in hists:
        if h.windows == 0:
            raise InputError(f"{source}: window {h.spec.label} ({h.spec.orientation}) does not fit in the "
                             f"{'region' if region is not None else 'box'} {(domain.hi - domain.lo).tolist()}")
    return Reference(str(source), kind, as_targets(hists), specs, domain.lo.copy(), domain.hi.copy(),
                     domain.periodic.copy(), n, density, radii.copy(), packing,
                     None if region is None else tuple(float(v) for v in region), dict(info or {}))


def load_reference(path, windows=None, region=None, structure=None) -> Reference:
    """Reference from a packing file, a 3D image or a JSON histogram specification.

    ``windows`` (e.g. ``"4x4x8@2,4x4x16@2"``) defaults to :func:`default_windows`
    of the mean radius for spheres; a specification brings its own windows
    (``windows``, if given, selects among them). ``structure`` (a
    :class:`~morphopack.workflows.pipelines.options.StructureInput`) says how
    a packing or image file is read and segmented (default: its defaults).
    """
    path = Path(path)
    if path.suffix.lower() == ".json":
        if region is not None:
            raise InputError(f"{path}: a histogram specification has no spheres to cut a region from")
        return read_histogram_spec(path, windows)
    if not path.exists():
        raise InputError(f"{path}: no such reference file")
    structure = StructureInput() if structure is None else structure
    seg = structure.segmentation
    if structure.is_image(path) and (seg.mask is not None or seg.phase is not None):
        if region is not None:
            raise InputError(f"{path}: a specimen reference is taken in its mask; --region does not apply")
        return specimen_reference(path, windows, structure)
    packing = structure.load(path)
    kind = "image" if structure.is_image(path) else "packing"
    return packing_reference(packing, windows, region, str(path), kind)


# ---------------------------------------------------------------- specimen (image with a field of view)
def mask_cylinder(image, spec, margin) -> Cylinder:
    """The z-axis cylinder of a mask option (voxel units; module docstring)."""
    parsed = parse_mask(spec)
    if isinstance(parsed, Cylinder):
        return parsed
    if parsed == "auto":
        return fit_cylinder(image.data).shrunk(margin)
    return inscribed_cylinder(mask_for(image, parsed))


def inscribed_cylinder(mask) -> Cylinder:
    """The largest z-axis cylinder about the mean centroid of the nonempty slices whose voxel centres stay in ``mask``.

    Radius: the distance from the axis to the nearest voxel centre outside
    the mask, among the slices from the first to the last nonempty one, less
    half a voxel; ends: the faces of those slices (voxel units).
    """
    mask = np.asarray(mask, bool)
    slices = np.flatnonzero(mask.any(axis=(1, 2)))
    k0, k1 = int(slices[0]), int(slices[-1])
    part = mask[k0:k1 + 1]
    k, j, i = np.nonzero(part)
    cx, cy = float(np.mean(i)) + 0.5, float(np.mean(j)) + 0.5
    _, jo, io = np.nonzero(~part)
    if io.size == 0:
        radius = min(cx, cy, mask.shape[2] - cx, mask.shape[1] - cy)
    else:
        radius = float(np.sqrt(np.min((io + 0.5 - cx) ** 2 + (jo + 0.5 - cy) ** 2))) - 0.5
    if radius <= 0:
        raise InputError("the mask holds no z-axis cylinder about its centroid: give cylinder:CX,CY,R")
    return Cylinder(cx, cy, radius, float(k0), float(k1 + 1))


def specimen_container(image, cylinder: Cylinder):
    """(Container, lo, hi) in length units: the cylinder, the image's x, y extent and the cylinder's z ends."""
    v, o = image.voxel_size, image.origin
    if not math.isclose(float(v[0]), float(v[1]), rel_tol=1e-12):
        raise InputError(f"a cylinder container needs equal voxel sizes in x and y, got {v[:2].tolist()}")
    lo, hi = image.lo.copy(), image.hi.copy()
    if cylinder.z0 is not None:
        lo[2] = max(lo[2], o[2] + cylinder.z0 * v[2])
    if cylinder.z1 is not None:
        hi[2] = min(hi[2], o[2] + cylinder.z1 * v[2])
    container = Container.cylinder(o[0] + cylinder.cx * v[0], o[1] + cylinder.cy * v[0], cylinder.r * v[0])
    container.check_box(lo, hi, (False, False, False))
    if not hi[2] > lo[2]:
        raise InputError(f"the field of view {cylinder.describe()} has no height inside the image")
    return container, lo, hi


def specimen_reference(path, windows=None, structure=None) -> Reference:
    """Reference from the image of a specimen with a field of view (module docstring).

    ``structure`` gives the reading and segmentation options (its mask
    defaults to ``auto``). The spheres are the grains (cut ones included, as
    segmented); the histograms those of the windows wholly inside the mask.
    """
    structure = StructureInput() if structure is None else structure
    image = structure.image.read(path)
    segmentation, fov = structure.segmentation.segment_field(image)
    grains = fov.apply(measure_grains(segmentation, image))
    packing = grains_to_packing(grains, include_border=True)
    if packing.n == 0:
        raise InputError(f"{path}: no grain in the field of view")
    cylinder = mask_cylinder(image, structure.segmentation.mask or "auto", structure.segmentation.mask_margin)
    container, lo, hi = specimen_container(image, cylinder)
    info = {"specimen": {**fov.record, "cylinder_voxels": cylinder.as_dict(), "grains": int(grains.n),
                         "cut_grains_kept": int(np.count_nonzero(grains.border))}}
    return masked_reference(packing, image.with_data(fov.mask), container, lo, hi, windows, str(path), "image", info)


def masked_reference(packing: Packing, mask, container: Container, lo, hi, windows=None, source="packing",
                     kind="packing", info=None) -> Reference:
    """Reference from spheres observed in ``mask`` (a bool VoxelImage in their coordinates), to be rebuilt in ``container``.

    Every sphere counts (n, radii); density Σ (4/3)πr³ / mask volume;
    histograms of the windows wholly inside the mask; the simulation box is
    [lo, hi] with no periodic axis.
    """
    radii = packing.radii
    volume = float(np.count_nonzero(mask.data) * np.prod(mask.voxel_size))
    density = float(np.sum(4.0 / 3.0 * math.pi * radii**3) / volume)
    specs = window_specs(windows or default_windows(radii.mean()), ("x", "y", "z"))
    hists = local_number_histograms(packing, specs, mask=mask)
    for h in hists:
        if h.windows == 0:
            raise InputError(f"{source}: window {h.spec.label} ({h.spec.orientation}) does not fit in the mask")
    lo = np.asarray(lo, float).copy()
    hi = np.asarray(hi, float).copy()
    container.check_box(lo, hi, (False, False, False))
    return Reference(str(source), kind, as_targets(hists), specs, lo, hi, np.zeros(3, bool), packing.n, density,
                     radii.copy(), packing, None, dict(info or {}), mask, container)


# ---------------------------------------------------------------- JSON specification
def write_histogram_spec(reference: Reference, path) -> None:
    """Write ``reference`` as a JSON histogram specification (module docstring), atomically."""
    r = reference.radii
    radii = {"value": float(r[0])} if np.all(r == r[0]) else {"sample": [float(v) for v in r]}
    doc = {
        "format": FORMAT, "version": VERSION, "source": reference.source,
        "box": {"lo": reference.lo.tolist(), "hi": reference.hi.tolist(), "periodic": reference.periodic.tolist()},
        "n": reference.n, "density": reference.density, "radii": radii, "container": reference.container.as_dict(),
        "windows": [{"shape": list(h.spec.shape), "step": h.spec.step, "orientation": h.spec.orientation,
                     "histogram": [int(v) for v in h.histogram]} for h in reference.targets],
    }
    if reference.mask is not None:
        doc["mask"] = mask_entry(reference.mask)
    with atomic_write(path) as handle:
        json.dump(doc, handle, indent=1)
        handle.write("\n")


def _field(doc, key, path):
    if key not in doc:
        raise InputError(f"{path}: missing key {key!r} in the histogram specification")
    return doc[key]


def read_histogram_spec(path, windows=None) -> Reference:
    """Read a JSON histogram specification (module docstring) as a Reference."""
    path = Path(path)
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(f"{path}: no such histogram specification") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise InputError(f"{path}: not valid JSON ({error})") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise InputError(f"{path}: not a histogram specification (expected \"format\": \"{FORMAT}\")")
    if doc.get("version", 1) not in range(1, VERSION + 1):
        raise InputError(f"{path}: histogram specification version {doc.get('version')!r}; this morphopack reads "
                         f"versions 1 … {VERSION}")
    box = _field(doc, "box", path)
    try:
        lo = np.array(box["lo"], float)
        hi = np.array(box["hi"], float)
        periodic = np.array(box.get("periodic", [True] * 3), bool)
        n = int(_field(doc, "n", path))
        density = float(_field(doc, "density", path))
    except (KeyError, TypeError, ValueError) as error:
        raise InputError(f"{path}: bad box, n or density ({error})") from None
    if lo.shape != (3,) or hi.shape != (3,) or periodic.shape != (3,) or np.any(hi <= lo):
        raise InputError(f"{path}: box needs 3 values lo < hi and 3 periodic flags")
    if n < 1 or not (0 < density < 1):
        raise InputError(f"{path}: needs n >= 1 and 0 < density < 1, got n = {n}, density = {density}")
    radii = _spec_radii(doc.get("radii", {"value": 1.0}), n, path)
    container, mask = _spec_field_of_view(doc, lo, hi, periodic, path)
    items = []
    for k, entry in enumerate(_field(doc, "windows", path)):
        try:
            spec = window_specs([(tuple(entry["shape"]), float(entry["step"]))], (entry["orientation"],))[0]
            h = np.asarray(entry["histogram"], dtype=np.float64)
        except (KeyError, TypeError, ValueError) as error:
            raise InputError(f"{path}: window entry {k} needs shape, step, orientation, histogram ({error})") from None
        if h.ndim != 1 or h.size == 0 or not np.all(np.isfinite(h)) or np.any(h < 0) or h.sum() <= 0:
            raise InputError(f"{path}: window entry {k}: histogram must be non-negative numbers, not all 0")
        if not np.all(h == np.round(h)):
            h = np.round(h / h.sum() * 1e9)  # frequencies: integer weights with 1e-9 resolution
        items.append(TargetHistogram(spec, h.astype(np.int64)))
    if not items:
        raise InputError(f"{path}: no window histogram in the specification")
    if windows:
        wanted = window_specs(windows, ("x", "y", "z"))
        keys = {(h.spec.label, h.spec.step, h.spec.orientation): h for h in items}
        missing = [f"{s.label}@{s.step:g}:{s.orientation}" for s in wanted if (s.label, s.step, s.orientation) not in keys]
        if missing:
            raise InputError(f"{path}: the specification has no histogram for {', '.join(missing)}")
        items = [keys[(s.label, s.step, s.orientation)] for s in wanted]
    specs = [h.spec for h in items]
    return Reference(str(path), "histograms", TargetHistograms(tuple(items)), specs, lo, hi, periodic, n, density,
                     radii, None, None, {"description": doc.get("source")}, mask, container)


def mask_entry(mask: VoxelImage) -> dict:
    """The ``"mask"`` entry of a histogram specification (module docstring) of a bool VoxelImage."""
    data = np.asarray(mask.data, bool)
    bits = zlib.compress(np.packbits(data, axis=None).tobytes(), 9)
    return {"shape": list(data.shape), "voxel_size": mask.voxel_size.tolist(), "origin": mask.origin.tolist(),
            "voxels": int(np.count_nonzero(data)), "encoding": MASK_ENCODING,
            "data": base64.b64encode(bits).decode("ascii")}


def read_mask_entry(entry, path) -> VoxelImage:
    """The bool VoxelImage of a ``"mask"`` entry (module docstring); InputError naming ``path`` if it is not one."""
    if not isinstance(entry, dict) or entry.get("encoding") != MASK_ENCODING:
        raise InputError(f"{path}: mask must be an object with \"encoding\": \"{MASK_ENCODING}\"")
    try:
        shape = tuple(int(v) for v in entry["shape"])
        voxel_size, origin = np.array(entry["voxel_size"], float), np.array(entry["origin"], float)
        voxels = int(entry["voxels"])
        packed = base64.b64decode(entry["data"], validate=True)
    except (KeyError, TypeError, ValueError) as error:
        raise InputError(f"{path}: mask needs shape, voxel_size, origin, voxels and data ({error})") from None
    if len(shape) != 3 or min(shape) < 1 or voxel_size.shape != (3,) or origin.shape != (3,):
        raise InputError(f"{path}: mask needs a shape of 3 positive counts, 3 voxel sizes and 3 origin values")
    size = math.prod(shape)
    check_memory(2.0 * size, f"{path}: a mask of {shape} voxels")
    expected = (size + 7) // 8
    inflate = zlib.decompressobj()
    try:
        bits = inflate.decompress(packed, expected + 1)
    except zlib.error as error:
        raise InputError(f"{path}: mask data is not zlib-compressed ({error})") from None
    if len(bits) != expected or not inflate.eof:
        raise InputError(f"{path}: mask data does not hold the {size} voxels of its shape {list(shape)}")
    data = np.unpackbits(np.frombuffer(bits, np.uint8), count=size).reshape(shape).astype(bool)
    if int(np.count_nonzero(data)) != voxels or voxels == 0:
        raise InputError(f"{path}: mask data holds {np.count_nonzero(data)} voxels inside, the file says {voxels} "
                         "(and a mask needs at least one)")
    return VoxelImage(data, voxel_size, origin)


def _spec_field_of_view(doc, lo, hi, periodic, path):
    """(Container, mask VoxelImage or None) of a histogram specification, checked against its box."""
    entry = doc.get("container")
    if entry is not None and not isinstance(entry, dict):
        raise InputError(f"{path}: container must be an object (kind box or cylinder)")
    container = Container.from_dict(entry)
    container.check_box(lo, hi, periodic)
    if doc.get("mask") is None:
        return container, None
    mask = read_mask_entry(doc["mask"], path)
    if np.any(periodic):
        raise InputError(f"{path}: a reference measured in a mask has no periodic axis")
    if np.any(mask.hi <= lo) or np.any(mask.lo >= hi):
        raise InputError(f"{path}: the mask [{mask.lo.tolist()}, {mask.hi.tolist()}] lies outside the box")
    return container, mask


def _spec_radii(entry, n, path):
    if not isinstance(entry, dict):
        raise InputError(f"{path}: radii must be an object: value, sample, or edges and weights")
    if "value" in entry:
        r = float(entry["value"])
        if not (r > 0 and math.isfinite(r)):
            raise InputError(f"{path}: radius value must be > 0")
        return np.full(n, r)
    if "sample" in entry:
        sample = np.asarray(entry["sample"], float)
        return sample if sample.size == n else draw_radii(n, sample)
    if "edges" in entry and "weights" in entry:
        return draw_radii(n, edges=entry["edges"], weights=entry["weights"])
    raise InputError(f"{path}: radii must give value, sample, or edges and weights")
