"""The collision shapes of one leg, in the frames of its links (spec 2.3 extents).

One definition serves the URDF builder, which turns each shape into a visual and a
collision element, and the identifier's contact scoring, which needs the lowest point of
each shape in the world. Boxes are (centre, half extents); the foot is a sphere.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from morphid.schemas.constants import (
    FOOT_OFFSET_M,
    FOOT_RADIUS_M,
    LEG_BAR_WIDTH_M,
    LEG_EXTENT_M,
    MODULE_EXTENT_M,
    MOUNT_EXTENT_M,
)

LEG_LINKS = ("mount", "module1", "module2", "link")  # chain order; each shape names its link


@dataclass(frozen=True)
class Box:
    centre: tuple[float, float, float]  # m, in the link frame
    half_extent: tuple[float, float, float]  # m


@dataclass(frozen=True)
class Sphere:
    centre: tuple[float, float, float]  # m, in the link frame
    radius: float  # m


Shape = Box | Sphere


def box_from_extent(extent: tuple[tuple[float, float], ...]) -> Box:
    lo, hi = np.array([e[0] for e in extent]), np.array([e[1] for e in extent])
    return Box(tuple(((lo + hi) / 2).tolist()), tuple(((hi - lo) / 2).tolist()))


def _leg_link_shapes() -> tuple[Shape, ...]:
    """The L-shaped distal link: a bar along x, a bar down along -y, a sphere foot."""
    (x0, x1), (y0, y1), z = LEG_EXTENT_M
    w = LEG_BAR_WIDTH_M
    along = box_from_extent(((x0, x1), (y1 - w, y1), z))
    down = box_from_extent(((x1 - w, x1), (y0 + FOOT_RADIUS_M, y1 - w), z))
    return along, down, Sphere(FOOT_OFFSET_M, FOOT_RADIUS_M)


LEG_SHAPES: dict[str, tuple[Shape, ...]] = {
    "mount": (box_from_extent(MOUNT_EXTENT_M),),
    "module1": (box_from_extent(MODULE_EXTENT_M),),
    "module2": (box_from_extent(MODULE_EXTENT_M),),
    "link": _leg_link_shapes(),
}


def lowest_height(rows: tuple[np.ndarray, ...], shape: Shape) -> np.ndarray:
    """World height of a shape's lowest point. rows are the four entries (arrays of one
    shape) of the third row of its link's world transform: z = r0 x + r1 y + r2 z + r3 for
    a point (x, y, z) of the link frame.

    A box's lowest point is its centre less the half extents along |r|; a sphere's is its
    centre less the radius, because (r0, r1, r2) is a unit vector.
    """
    r0, r1, r2, r3 = rows
    (c0, c1, c2) = (np.float32(c) for c in shape.centre)
    centre = r0 * c0 + r1 * c1 + r2 * c2 + r3
    if isinstance(shape, Sphere):
        return centre - np.float32(shape.radius)
    e0, e1, e2 = (np.float32(e) for e in shape.half_extent)
    return centre - (np.abs(r0) * e0 + np.abs(r1) * e1 + np.abs(r2) * e2)
