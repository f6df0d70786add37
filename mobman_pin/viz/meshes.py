"""The robot's meshes sized for a page: each STL at most ``max_triangles`` triangles.

A robot's CAD meshes are far finer than a page's viewer shows: TIAGo's 44 STL files hold 110 k
triangles (5.5 MB of its page's packets), TIAGo Pro's 260 k. Each mesh over the budget is
simplified by quadric edge collapse (``fast-simplification``, Fast-Quadric-Mesh-Simplification)
after its duplicate vertices are welded, and written back as a binary STL with its faces'
normals, so the viewer reads it as before. The same file is simplified once per process.
"""

from __future__ import annotations

import functools
import hashlib
import re
from typing import Any

import numpy as np

__all__ = ["MESH_TRIANGLES", "read_stl", "shrink_mesh_geometries", "simplified_stl", "stl_bytes"]

#: Default triangle budget of one mesh on a page.
MESH_TRIANGLES = 2500

_STL_RECORD = np.dtype([("normal", "<f4", 3), ("v", "<f4", (3, 3)), ("attr", "<u2")])
_ASCII_VERTEX = re.compile(rb"vertex\s+(\S+)\s+(\S+)\s+(\S+)")


def read_stl(data: bytes) -> np.ndarray:
    """The triangles (T, 3, 3) of an STL file's bytes, binary or ASCII."""
    if len(data) >= 84:
        count = int(np.frombuffer(data, "<u4", 1, 80)[0])
        if 84 + 50 * count == len(data):
            return np.frombuffer(data, _STL_RECORD, count, 84)["v"].astype(np.float64)
    v = np.array(_ASCII_VERTEX.findall(data), dtype=np.float64)
    return v[: v.shape[0] // 3 * 3].reshape(-1, 3, 3)


def stl_bytes(tris: np.ndarray) -> bytes:
    """A binary STL of the triangles (T, 3, 3), each with its unit normal."""
    rec = np.zeros(tris.shape[0], _STL_RECORD)
    n = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
    length = np.linalg.norm(n, axis=1, keepdims=True)
    rec["normal"] = np.divide(n, length, out=np.zeros_like(n), where=length > 0)
    rec["v"] = tris
    header = b"mobman_pin: simplified".ljust(80, b" ")
    return header + np.uint32(tris.shape[0]).tobytes() + rec.tobytes()


def _simplified(tris: np.ndarray, max_triangles: int) -> np.ndarray:
    import fast_simplification

    points, faces = np.unique(tris.reshape(-1, 3), axis=0, return_inverse=True)
    faces = faces.reshape(-1, 3)
    faces = faces[(faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2]) & (faces[:, 0] != faces[:, 2])]
    if faces.shape[0] <= max_triangles:
        return points[faces]
    p, f = fast_simplification.simplify(points, faces.astype(np.int32), target_count=max_triangles)
    return p[f]


@functools.lru_cache(maxsize=256)
def _simplified_cached(digest: str, data: bytes, max_triangles: int) -> bytes:
    tris = read_stl(data)
    if tris.shape[0] <= max_triangles:
        return data
    return stl_bytes(_simplified(tris, max_triangles))


def simplified_stl(data: bytes, max_triangles: int) -> bytes:
    """The STL ``data`` with at most about ``max_triangles`` triangles (``data`` if it has fewer)."""
    return _simplified_cached(hashlib.sha1(data).hexdigest(), data, int(max_triangles))


def shrink_mesh_geometries(command: dict[str, Any], max_triangles: int) -> dict[str, Any]:
    """A lowered meshcat ``set_object`` command with each STL geometry simplified (in place)."""
    import umsgpack

    obj = command.get("object")
    for g in obj.get("geometries", ()) if isinstance(obj, dict) else ():
        data = g.get("data")
        if g.get("type") == "_meshfile" and g.get("format") == "stl" and isinstance(data, umsgpack.Ext):
            g["data"] = umsgpack.Ext(data.type, simplified_stl(data.data, max_triangles))
    return command
