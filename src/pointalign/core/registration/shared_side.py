"""Which side of the ground two scans share each of them stands on (numpy only).

A scanner sees the ground from above, and what else it sees stands on it: a street's facades and cars, a
room's furniture. Two scans that truly share their ground saw it from the same side, so at a right pose their
points off it lie on the same side. A pose that lays one scan's ground on the other's with the first one's
street below it (issue #22's walk: a tile matched to its mirror copy upside down; a mirror image and a half
turn about a horizontal axis make a mirror in height) puts the two scans' rests on opposite sides.

Only a ground is judged: a plane horizontal in both scans' own frames (its normal within ``UP_DEG`` of their z
axes, the up of a LiDAR sweep or a survey) that holds a fifth of each. A vertical plane with the scans on either
side of it is not a contradiction: two crops cut across a wall at their right pose look so (the car park of
libpointmatcher, cut across its longest axis), as does a facade matched from behind.
docs/verification.md, "The shared ground".
"""

from __future__ import annotations

import math

import numpy as np

from ..geometry.transform import FloatArray

UP_DEG = 30.0  # a ground's normal lies within this of the scans' z axis (in each scan's own frame)
PLANE_NORMALS_DEG = 30.0  # a pair lies on the plane when within the inlier distance and its normal within this
OFF_PLANE = 3.0  # points farther than this many inlier distances from the plane are off it (not on the surface)
MIN_OFF_POINTS = 30  # fewer points off the plane on either side of the comparison say nothing
# The ground is judged only when it holds this share of each scan (within the inlier distance): a street's ground
# holds about half of a LiDAR sweep, the car park's a quarter; the flat patches of the bunny crops at most 0.19.
MIN_PLANE_SHARE = 0.2
_HYPOTHESES = 256  # overlap pairs (strided) whose point and normal are tried as the plane


def dominant_plane(
    points: FloatArray, normals: FloatArray, distance: float, hypotheses: int = _HYPOTHESES
) -> tuple[FloatArray, FloatArray, FloatArray] | None:
    """The plane through most of ``points`` (the overlap's target points, their unit ``normals``): each of up to
    ``hypotheses`` strided points with its own normal is a candidate (deterministic, no sampling), scored by the
    points within ``distance`` of it whose normals agree within ``PLANE_NORMALS_DEG``. Returns (unit normal, a
    point on it, the boolean mask of the points on it), or None for fewer than 3 points."""
    if points.shape[0] < 3:
        return None
    step = max(1, -(-points.shape[0] // hypotheses))
    anchors, axes = points[::step], normals[::step]
    heights = _products(axes, np.ascontiguousarray(points.T))
    heights -= np.einsum("hk,hk->h", axes, anchors)[:, None]
    on = np.abs(heights, out=heights) <= distance
    on &= np.abs(axes @ normals.T) >= math.cos(math.radians(PLANE_NORMALS_DEG))
    best = int(np.argmax(on.sum(axis=1)))  # the first of equals: deterministic
    return axes[best], anchors[best], on[best]


def _products(axes: FloatArray, columns: FloatArray) -> FloatArray:
    """``np.einsum("hk,nk->hn", axes, points)`` of (H, 3) axes and the points as (3, N) columns, added as its
    loop adds them (x and z first, then y): the same values but the sign of a zero (einsum's sum starts from
    +0.0), which the absolute heights do not keep. Two thirds of the time (no 3-long inner loop)."""
    out = axes[:, 0, None] * columns[0]
    out += axes[:, 2, None] * columns[2]
    out += axes[:, 1, None] * columns[1]
    return out


def side_agreement(
    points: FloatArray,
    normals: FloatArray,
    distance: float,
    source: FloatArray,
    target: FloatArray,
    source_up: FloatArray,
) -> tuple[float | None, float]:
    """(1 - |a - b|, the smaller share of either scan on the plane), where a and b are the shares of the moved
    ``source``'s and the ``target``'s points off the overlap's dominant plane (``dominant_plane``: farther than
    ``OFF_PLANE`` inlier distances) that lie on its positive side. Only the points whose projection falls within
    the plane's own extent count (the overlap's part of it, from its centroid out to its farthest point on the
    plane): an infinite plane would cut through other streets and rooms. 1 when both scans' rests lie on the
    same side (a right pose: one scene, seen twice), 0 when on opposite sides.

    None (not judged) unless the plane is a ground of both scans: horizontal in each one's own frame (its normal
    within ``UP_DEG`` of the target's z axis and of ``source_up``, the source's z axis moved into the target's
    frame) and holding at least ``MIN_PLANE_SHARE`` of each one's points within the inlier distance (a street's
    ground, a room's floor; a flat patch of an object is not a side of anything). None too when either scan has
    fewer than ``MIN_OFF_POINTS`` points off the plane there."""
    plane = dominant_plane(points, normals, distance)
    if plane is None:
        return None, 0.0
    normal, anchor, on = plane
    level = math.cos(math.radians(UP_DEG))
    if abs(normal[-1]) < level or abs(float(normal @ source_up)) < level:
        return None, 0.0  # not a ground in both frames
    heights = [(cloud - anchor) @ normal for cloud in (source, target)]
    share = min(float(np.mean(np.abs(h) <= distance)) for h in heights)
    if share < MIN_PLANE_SHARE:
        return None, share
    centre = points[on].mean(axis=0)

    def in_plane_radius(p: FloatArray) -> FloatArray:
        offset = p - centre
        along = offset - np.outer(offset @ normal, normal)
        return np.sqrt(np.einsum("ij,ij->i", along, along))

    reach = float(in_plane_radius(points[on]).max())
    sides = []
    for cloud, height in zip((source, target), heights, strict=True):
        off = (np.abs(height) > OFF_PLANE * distance) & (in_plane_radius(cloud) <= reach)
        if int(off.sum()) < MIN_OFF_POINTS:
            return None, share
        sides.append(float(np.mean(height[off] > 0)))
    return 1.0 - abs(sides[0] - sides[1]), share
