"""The convex geometry of the self-collision limit: the URDF's collision geometry as hulls, their
vertices in their joints' frames, bounding boxes and the boxes' distance bound, and PAL's
collision pairs and padding (:mod:`mobman_pin.control.self_collision` holds the limit itself)."""

from __future__ import annotations

import re
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pinocchio as pin

__all__ = [
    "Body",
    "box_gap",
    "convex_hull",
    "geometry_vertices",
    "joint_frame_vertices",
    "link_of",
    "oriented_box",
    "pal_collision_parameters",
]


def pal_collision_parameters(path: str | Path) -> tuple[float, set[str], set[frozenset[str]]]:
    """``(padding, links_with_padding, blacklisted link pairs)`` of PAL's collision_parameters.yaml
    (its ``default`` blacklist), read without a YAML library (the file's plain layout)."""
    text = Path(path).read_text(encoding="utf-8")
    padding = float(re.search(r"^\s*padding:\s*([0-9.eE+-]+)", text, re.M).group(1))
    padded = set(
        re.findall(r"[A-Za-z0-9_]+", re.search(r"links_with_padding:\s*\[([^\]]*)\]", text).group(1))
    )
    pairs = re.findall(r"-\s*first:\s*([A-Za-z0-9_]+)[^\n]*\n\s*second:\s*([A-Za-z0-9_]+)", text)
    return padding, padded, {frozenset(p) for p in pairs}


def link_of(geometry_name: str) -> str:
    """The URDF link of a collision geometry (Pinocchio names them ``<link>_<k>``)."""
    return geometry_name.rsplit("_", 1)[0]


def joint_frame_vertices(go: pin.GeometryObject) -> np.ndarray:
    """A geometry's vertices (its hull's, for a mesh) in its joint's frame, (k, 3)."""
    g = go.geometry
    if hasattr(g, "buildConvexRepresentation"):
        g.buildConvexRepresentation(False)
        g = g.convex
    pts = geometry_vertices(g)
    R, t = go.placement.rotation, go.placement.translation
    return pts @ R.T + t


def convex_hull(points: np.ndarray):
    import coal

    v = coal.StdVec_Vec3s()
    for p in points:
        v.append(np.asarray(p, dtype=float))
    return coal.Convex.convexHull(v, False, "")


class Body(NamedTuple):
    """One convex object of the limit: the hull of some of the URDF's collision geometries that
    move with one joint.

    Attributes:
        name: A name for reports (the link, or the joint's link for a merged group).
        joint: The Pinocchio joint it moves with.
        links: The URDF links it covers.
        points: Its vertices in the joint's frame (k, 3).
    """

    name: str
    joint: int
    links: frozenset[str]
    points: np.ndarray


def oriented_box(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A box containing ``points`` (k, 3), on their principal axes: its centre, axes (3 × 3, the
    columns) and half extents."""
    c0 = points.mean(axis=0)
    axes = np.linalg.svd(points - c0, full_matrices=False)[2].T
    proj = (points - c0) @ axes
    lo, hi = proj.min(axis=0), proj.max(axis=0)
    return c0 + axes @ (0.5 * (lo + hi)), axes, 0.5 * (hi - lo)


def box_gap(ca, Ra, ha, cb, Rb, hb) -> float:
    """A lower bound on the distance between two oriented boxes (centre, axes as columns, half
    extents; world frame) [m]: the largest gap between their projections on the separating
    axis test's 15 axes (each box's 3 and the 9 unit cross products), negative if they overlap
    on all; in the first box's axes, ``C = AᵀB``, ``T = Aᵀ(c_b − c_a)`` (Gottschalk, Lin and
    Manocha 1996). csrc/collision.c computes it the same way, as the compiled loop's second
    bound."""
    C, T = Ra.T @ Rb, Ra.T @ (cb - ca)
    aC = np.abs(C)
    gaps = [np.abs(T) - ha - aC @ hb, np.abs(T @ C) - hb - ha @ aC]  # A's axes, B's axes
    for i in range(3):
        i1, i2 = (i + 1) % 3, (i + 2) % 3
        for j in range(3):
            j1, j2 = (j + 1) % 3, (j + 2) % 3
            norm2 = 1.0 - C[i, j] ** 2
            if norm2 > 1e-12:  # A_i × B_j (parallel axes: the face axes cover them)
                t = T[i2] * C[i1, j] - T[i1] * C[i2, j]
                r = ha[i1] * aC[i2, j] + ha[i2] * aC[i1, j] + hb[j1] * aC[i, j2] + hb[j2] * aC[i, j1]
                gaps.append(np.array([(abs(t) - r) / np.sqrt(norm2)]))
    return float(np.concatenate(gaps).max())


def geometry_vertices(geometry) -> np.ndarray:
    """Vertices of a convex geometry, or the corners of a primitive's bounding box."""
    pts = getattr(geometry, "points", None)
    if callable(pts):
        return np.asarray(pts(), dtype=float)
    name = type(geometry).__name__
    if name in ("Cylinder", "Capsule"):
        r, hl = float(geometry.radius), float(geometry.halfLength)
        hl += r if name == "Capsule" else 0.0
        return np.array([[x, y, z] for x in (-r, r) for y in (-r, r) for z in (-hl, hl)])
    if name == "Sphere":
        r = float(geometry.radius)
        return np.array([[x, y, z] for x in (-r, r) for y in (-r, r) for z in (-r, r)])
    if name == "Box":
        s = np.asarray(geometry.halfSide, dtype=float)
        return np.array([[x, y, z] for x in (-s[0], s[0]) for y in (-s[1], s[1]) for z in (-s[2], s[2])])
    raise TypeError(f"no vertices for a collision geometry of type {name}")
