"""Containers: the region every sphere must lie in wholly (the box, or a cylinder in it).

A packing lives in an axis-aligned box with walls on its closed axes
(:class:`packing.model.Packing`). A real specimen is often a cylinder: a
tomogram's field of view is the cylinder of the core (axis along z), and a
structure reconstructed from it must fill that cylinder, not the box around
it. A :class:`Container` adds that constraint:

* ``box``: the box alone (walls on closed axes, the existing rule);
* ``cylinder``: the axis x = c_x, y = c_y along z, radius R_c, inside the
  box's closed x and y walls, with the box's z faces as flat ends. A sphere
  (c, r) is *wholly inside* iff r ≤ R_c and

  .. math::

     (c_x' − c_x)^2 + (c_y' − c_y)^2 \\le (R_c − r)^2

  (c' the sphere centre), evaluated in float64 exactly as written; the z
  ends are the box walls lo_z + r ≤ z ≤ hi_z − r.

Moves of the Monte Carlo and annealing kernels test the same rule
(``packing._mc_kernel``, row 8 of the box array, :meth:`Container.kernel_row`:
(c_x, c_y, R_c), R_c = ∞ for the box), so a move that would take a sphere out
of the container is rejected. :func:`container_violations` is the check run
on a whole packing (independent of the kernels: numpy, on the same formula).

Units: the packing's length units (for an image reference, voxels times the
voxel size).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from .errors import InputError
from .model import Packing

KINDS = ("box", "cylinder")
_NUMBER = r"[-+]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][-+]?\d+)?"
_CYLINDER = re.compile(rf"^cylinder:\s*({_NUMBER})\s*,\s*({_NUMBER})\s*,\s*({_NUMBER})\s*$", re.IGNORECASE)


@dataclass(frozen=True)
class Container:
    """Where the spheres must lie wholly (module docstring).

    Attributes
    ----------
    kind : {"box", "cylinder"}
    cx, cy : float
        Cylinder axis (length units); 0 for the box.
    radius : float
        Cylinder radius R_c (length units); ∞ for the box.
    """

    kind: str = "box"
    cx: float = 0.0
    cy: float = 0.0
    radius: float = math.inf

    def __post_init__(self):
        if self.kind not in KINDS:
            raise InputError(f"unknown container {self.kind!r}: choose one of {', '.join(KINDS)}")
        if self.kind == "box":
            if (self.cx, self.cy, self.radius) != (0.0, 0.0, math.inf):
                raise InputError("a box container has no axis or radius")
            return
        if not all(math.isfinite(float(v)) for v in (self.cx, self.cy, self.radius)):
            raise InputError(f"cylinder container values must be finite, got {self.describe()}")
        if not self.radius > 0:
            raise InputError(f"cylinder container radius must be > 0, got {self.radius:g}")

    @classmethod
    def cylinder(cls, cx, cy, radius) -> "Container":
        """The cylinder of axis (cx, cy) along z and radius ``radius`` (length units)."""
        return cls("cylinder", float(cx), float(cy), float(radius))

    @classmethod
    def parse(cls, text) -> "Container":
        """``"box"`` or ``"cylinder:CX,CY,R"`` (length units)."""
        text = str(text).strip()
        if text.lower() == "box":
            return cls()
        m = _CYLINDER.match(text)
        if m is None:
            raise InputError(f"container must be 'box' or 'cylinder:CX,CY,R', got {text!r}")
        return cls.cylinder(*(float(v) for v in m.groups()))

    @classmethod
    def from_dict(cls, values) -> "Container":
        """The container of :meth:`as_dict` (None: the box)."""
        if values is None or values.get("kind", "box") == "box":
            return cls()
        try:
            return cls.cylinder(values["cx"], values["cy"], values["radius"])
        except (KeyError, TypeError, ValueError) as error:
            raise InputError(f"bad cylinder container {values!r} ({error})") from None

    @property
    def is_box(self) -> bool:
        return self.kind == "box"

    def as_dict(self) -> dict:
        """JSON-ready: ``{"kind": "box"}`` or ``{"kind": "cylinder", "cx", "cy", "radius", "axis": "z"}``."""
        if self.is_box:
            return {"kind": "box"}
        return {"kind": "cylinder", "axis": "z", "cx": self.cx, "cy": self.cy, "radius": self.radius}

    def describe(self) -> str:
        if self.is_box:
            return "box"
        return f"cylinder:{self.cx!r},{self.cy!r},{self.radius!r}"

    def kernel_row(self) -> np.ndarray:
        """(c_x, c_y, R_c) as the kernels read it (R_c = ∞: no constraint beyond the box walls)."""
        return np.array([self.cx, self.cy, self.radius], dtype=np.float64)

    def check_box(self, lo, hi, periodic) -> None:
        """InputError unless the container fits the box: a cylinder needs closed x, y axes and lies within them."""
        if self.is_box:
            return
        lo = np.asarray(lo, float)
        hi = np.asarray(hi, float)
        if bool(periodic[0]) or bool(periodic[1]):
            raise InputError("a cylinder container needs closed (non-periodic) x and y axes")
        if (self.cx - self.radius < lo[0] or self.cx + self.radius > hi[0]
                or self.cy - self.radius < lo[1] or self.cy + self.radius > hi[1]):
            raise InputError(f"the {self.describe()} container leaves the box x [{lo[0]:g}, {hi[0]:g}], "
                             f"y [{lo[1]:g}, {hi[1]:g}]")

    def volume(self, lo, hi) -> float:
        """Volume of the container in the box [lo, hi): π·R_c²·(hi_z − lo_z), or the box volume."""
        lo = np.asarray(lo, float)
        hi = np.asarray(hi, float)
        if self.is_box:
            return float(np.prod(hi - lo))
        return math.pi * self.radius**2 * float(hi[2] - lo[2])

    def inside(self, centres, radii) -> np.ndarray:
        """Bool (N,): spheres wholly inside the cylinder (module docstring); all True for the box."""
        c = np.asarray(centres, dtype=np.float64).reshape(-1, 3)
        r = np.asarray(radii, dtype=np.float64).reshape(-1)
        if self.is_box:
            return np.ones(r.size, bool)
        dx = c[:, 0] - self.cx
        dy = c[:, 1] - self.cy
        return (r <= self.radius) & (dx * dx + dy * dy <= (self.radius - r) * (self.radius - r))


def container_violations(packing: Packing, container: Container) -> np.ndarray:
    """Indices of the spheres not wholly inside ``container`` and the box walls of closed axes (sorted)."""
    r = packing.radii
    c = packing.centres
    bad = ~container.inside(c, r)
    for d in range(3):
        if not packing.periodic[d]:
            bad |= (c[:, d] < packing.lo[d] + r) | (c[:, d] > packing.hi[d] - r)
    return np.flatnonzero(bad)


def check_contained(packing: Packing, container: Container, what="packing") -> None:
    """InputError naming the first sphere outside ``container`` (or a box wall), if any."""
    container.check_box(packing.lo, packing.hi, packing.periodic)
    bad = container_violations(packing, container)
    if bad.size:
        i = int(bad[0])
        raise InputError(f"{what}: sphere {i} (centre {packing.centres[i].tolist()}, radius {packing.radii[i]:g}) "
                         f"is not wholly inside the {container.describe()} container ({bad.size} spheres outside)")
