"""The meshcat side of the HTML export: an in-process recorder of meshcat's commands (no server),
the robot's visuals, the drawn paths, the animation's keyframe tracks and the scene's framing
(camera, ground grid)."""

from __future__ import annotations

import math
import re
import warnings
from typing import Any

import numpy as np

from ..errors import MobmanError
from .meshes import shrink_mesh_geometries

__all__ = [
    "PacketRecorder",
    "animation_packet",
    "camera_for",
    "draw_obstacles",
    "draw_paths",
    "frame_indices",
    "ground_grid",
    "load_robot_visuals",
]

#: Root of the scene tree of ``meshcat.Visualizer`` (every command path starts with it).
_MESHCAT_ROOT = "/meshcat"
#: Node (under the meshcat root) that holds the robot; pinocchio puts ``visuals`` under it.
_ROBOT_NODE = "robot"
#: Node (under the meshcat root) that holds the drawn paths.
_PATHS_NODE = "paths"
#: msgpack extension code of a little-endian Float32Array (msgpack-lite, used by meshcat).
_EXT_FLOAT32 = 0x17
#: A version-1 UUID, as meshcat's scene elements get from ``uuid.uuid1()``.
_UUID1 = re.compile(r"[0-9a-f]{8}-[0-9a-f]{4}-1[0-9a-f]{3}-[89ab][0-9a-f]{3}-[0-9a-f]{12}")
#: Vertical field of view of meshcat's default camera [deg] and the aspect ratio the default
#: view is framed for (a wider window shows more).
_CAMERA_FOV_DEG = 75.0
_CAMERA_ASPECT = 4.0 / 3.0


# ----------------------------------------------------------------------------- recorder
class PacketRecorder:
    """In-process stand-in for ``meshcat.visualizer.ViewerWindow`` that records packets.

    ``meshcat.Visualizer(window=PacketRecorder())`` is a complete visualizer
    (``__getitem__``, ``set_object``, ``set_transform``, ``set_property``,
    ``set_animation``, ``delete``) whose commands end up here: each is lowered and
    msgpack-encoded as ``ViewerWindow.send`` does, and appended to :attr:`packets`.

    While :attr:`capture` is a dict, ``set_transform`` commands are not recorded but stored
    in it (path → 4×4 matrix): this is how the animation frames are sampled from
    ``MeshcatVisualizer.display``. With ``mesh_triangles``, each STL mesh an object carries is
    simplified to that many triangles (:mod:`~mobman_pin.viz.meshes`).
    """

    def __init__(self, mesh_triangles: int | None = None) -> None:
        import umsgpack

        self._packb = umsgpack.packb
        self._mesh_triangles = mesh_triangles
        #: Recorded commands: (type, path, msgpack bytes), in order.
        self.packets: list[tuple[str, str, bytes]] = []
        #: When not None, set_transform commands go here instead of :attr:`packets`.
        self.capture: dict[str, np.ndarray] | None = None
        self._ids: dict[str, str] = {}

    def send(self, command: Any) -> None:
        """Record one meshcat command (an object with ``lower()``, or an already lowered dict)."""
        data = self._renumber(command if isinstance(command, dict) else command.lower())
        ctype, path = str(data["type"]), str(data.get("path", ""))
        if self.capture is not None and ctype == "set_transform":
            self.capture[path] = np.asarray(data["matrix"], dtype=float).reshape(4, 4).T  # column-major
            return
        if ctype == "set_object" and self._mesh_triangles is not None:
            data = shrink_mesh_geometries(data, self._mesh_triangles)
        self.packets.append((ctype, path, self._packb(data)))

    def _renumber(self, value: Any) -> Any:
        """Replace meshcat's ``uuid1`` ids (time + the host's MAC address) by sequential ones.

        The ids only link an object to its geometry and material; sequential ones keep the
        links, do not leak the host into a file meant to be shared, and make the output
        reproducible.
        """
        if isinstance(value, str):
            if len(value) == 36 and _UUID1.fullmatch(value):
                if value not in self._ids:
                    self._ids[value] = f"00000000-0000-4000-8000-{len(self._ids) + 1:012x}"
                return self._ids[value]
            return value
        if isinstance(value, dict):
            return {k: self._renumber(v) for k, v in value.items()}
        if isinstance(value, list):
            return [self._renumber(v) for v in value]
        return value

    # ViewerWindow's other methods: there is no server to talk to.
    def get_scene(self) -> str:  # pragma: no cover - only reached through misuse
        raise MobmanError("the packet recorder has no server; use mobman_pin.viz.export_html")

    def get_image(self, *args: Any, **kwargs: Any) -> None:  # pragma: no cover
        raise MobmanError("the packet recorder has no browser to capture an image from")

    def wait(self) -> str:  # pragma: no cover
        return "no server"

    def close(self) -> None:
        return None


def _float32_ext(a: np.ndarray) -> Any:
    import umsgpack

    return umsgpack.Ext(_EXT_FLOAT32, np.ascontiguousarray(a, dtype="<f4").tobytes())


def frame_indices(t: np.ndarray, fps: float, speed: float) -> np.ndarray:
    """Indices of the samples shown as keyframes: the nearest sample every 1/fps of clip time."""
    n = t.size
    if n == 1:
        return np.zeros(1, dtype=int)
    clip_duration = (t[-1] - t[0]) / speed
    k = math.floor(clip_duration * fps + 1e-9)
    want = t[0] + np.arange(k + 1) * (speed / fps)
    hi = np.clip(np.searchsorted(t, want), 1, n - 1)
    lo = hi - 1
    idx = np.where(np.abs(t[hi] - want) < np.abs(want - t[lo]), hi, lo)
    idx = np.unique(np.concatenate([[0], idx, [n - 1]]))
    return idx


def _decompose(mats: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Positions (K, 3) and quaternions (K, 4, x y z w, sign-continuous) of (K, 4, 4) transforms.

    Scale is removed as three.js' ``Matrix4.decompose`` does (column norms, x negated for a
    reflection); it is constant and set by the initial ``set_transform``.
    """
    from scipy.spatial.transform import Rotation

    pos = mats[:, :3, 3].copy()
    lin = mats[:, :3, :3]
    scale = np.linalg.norm(lin, axis=1)  # norms of the columns, (K, 3)
    det = np.linalg.det(lin)
    scale[:, 0] = np.where(det < 0, -scale[:, 0], scale[:, 0])
    rot = lin / scale[:, None, :]
    quat = Rotation.from_matrix(rot).as_quat()  # x, y, z, w
    if quat.shape[0] > 1:
        flips = np.einsum("ij,ij->i", quat[1:], quat[:-1]) < 0
        sign = np.concatenate([[1.0], np.where(np.cumprod(np.where(flips, -1.0, 1.0)) < 0, -1.0, 1.0)])
        quat *= sign[:, None]
    return pos, quat


def _dashes(points: np.ndarray, dash: float) -> np.ndarray:
    """Segment end points (2D, 3) of a dashed version of a polyline (dash = gap = ``dash`` m)."""
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    total = s[-1]
    if total <= 0:
        return points[[0, -1]]
    n = max(int(total / dash), 1)
    marks = np.linspace(0.0, total, 2 * n + 1 if n > 1 else 2)
    if marks.size % 2:
        marks = marks[:-1]
    s_u, keep = np.unique(s, return_index=True)
    pts = points[keep]
    return np.column_stack([np.interp(marks, s_u, pts[:, i]) for i in range(3)])


def _subsample(points: np.ndarray, max_points: int) -> np.ndarray:
    if points.shape[0] <= max_points:
        return points
    idx = np.unique(np.linspace(0, points.shape[0] - 1, max_points).round().astype(int))
    return points[idx]


def _node_name(label: str, taken: set[str]) -> str:
    base = re.sub(r"[^A-Za-z0-9_.-]+", "_", label.strip()).strip("_") or "path"
    name, k = base, 2
    while name in taken:
        name, k = f"{base}_{k}", k + 1
    taken.add(name)
    return name


def camera_for(lo: np.ndarray, hi: np.ndarray) -> dict[str, Any]:
    """A camera (world frame, z up) that sees the box [lo, hi] from the side and above.

    It looks across the longer horizontal side of the box, from 30° above the horizon and
    25° off the perpendicular, far enough for the 8 corners to fit a 75° × (4:3) view.
    """
    center = 0.5 * (lo + hi)
    ext = hi - lo
    azimuth, elevation = math.radians(25.0), math.radians(30.0)
    if ext[0] >= ext[1]:  # motion mostly along x: look from the -y side
        horiz = np.array([-math.sin(azimuth), -math.cos(azimuth)])
    else:  # mostly along y: look from the +x side
        horiz = np.array([math.cos(azimuth), -math.sin(azimuth)])
    d = np.array([horiz[0] * math.cos(elevation), horiz[1] * math.cos(elevation), math.sin(elevation)])
    right = np.cross(d, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, d)
    tan_v = math.tan(math.radians(_CAMERA_FOV_DEG) / 2)
    tan_h = tan_v * _CAMERA_ASPECT
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    o = corners - center
    dist = float(np.max(np.maximum(o @ d + np.abs(o @ right) / tan_h, o @ d + np.abs(o @ up) / tan_v)))
    dist = max(1.12 * dist, 0.5)
    position = center + dist * d
    far = max(100.0, 4.0 * (dist + float(np.linalg.norm(ext))))
    return {"position": position.tolist(), "target": center.tolist(), "far": far}


def ground_grid(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Ground grid under the motion: segment end points (2L, 3) and vertex colours (2L, 3).

    It replaces meshcat's fixed 20 m grid around the origin: it covers the motion's extent
    plus one cell (so the default camera, outside the box, sees every line whole), with
    0.5 m cells (coarser, 1-2-5 steps, for large motions) and darker lines every metre.
    """
    extent = float(np.max(hi[:2] - lo[:2]))
    cell = 0.5
    for step in (0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0, 100.0):
        cell = step
        if extent / step <= 40:
            break
    x = np.arange(math.floor(lo[0] / cell) - 1, math.ceil(hi[0] / cell) + 2) * cell
    y = np.arange(math.floor(lo[1] / cell) - 1, math.ceil(hi[1] / cell) + 2) * cell
    major = max(1.0, cell)
    seg, col = [], []
    for xv in x:
        seg += [(xv, y[0], 0.0), (xv, y[-1], 0.0)]
        col += [0.45 if abs(xv / major - round(xv / major)) < 1e-9 else 0.7] * 2
    for yv in y:
        seg += [(x[0], yv, 0.0), (x[-1], yv, 0.0)]
        col += [0.45 if abs(yv / major - round(yv / major)) < 1e-9 else 0.7] * 2
    return np.array(seg, dtype=float), np.repeat(np.array(col, dtype=float)[:, None], 3, axis=1)


def load_robot_visuals(pviz: Any, rec: PacketRecorder, robot: Any) -> None:
    """``loadViewerModel``; warn (once, with pinocchio's reasons) about visuals it could not convert."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        pviz.loadViewerModel(rootNodeName=_ROBOT_NODE)
    names = [g.name for g in robot.visual_model.geometryObjects]
    loaded = {p for ctype, p, _ in rec.packets if ctype == "set_object"}
    missing = [n for n in names if f"{_MESHCAT_ROOT}/{pviz.viewerVisualGroupName}/{n}" not in loaded]
    if missing:
        why = "; ".join(sorted({str(w.message).splitlines()[0] for w in caught})) or "no reason given"
        warnings.warn(
            f"{len(missing)} of {len(names)} visuals of {getattr(robot, 'name', 'the robot')!r} "
            f"could not be converted and are not shown: {missing} ({why})",
            UserWarning,
            stacklevel=3,
        )


def draw_obstacles(vis: Any, obstacles: tuple) -> None:
    """The world's obstacles (:mod:`mobman_pin.model.world`) under ``obstacles``, as
    their own shapes, translucent."""
    import meshcat.geometry as mg
    import meshcat.transformations as tf

    material = mg.MeshLambertMaterial(color=0x8C6E55, opacity=0.55, transparent=True)
    for k, o in enumerate(obstacles):
        if o.kind == "box":
            shape = mg.Box(list(o.size))
        elif o.kind == "cylinder":  # meshcat's cylinder stands along y; the obstacle's along z
            shape = mg.Cylinder(o.length, o.radius)
        else:
            shape = mg.Sphere(o.radius)
        pose = np.eye(4)
        pose[:3, :3], pose[:3, 3] = o.rotation, o.pos
        if o.kind == "cylinder":
            pose = pose @ tf.rotation_matrix(np.pi / 2, [1.0, 0.0, 0.0])
        node = vis[f"obstacles/{o.kind}_{k}"]
        node.set_object(shape, material)
        node.set_transform(pose)


def draw_paths(
    vis: Any, lines: dict[str, np.ndarray], styles: dict[str, dict[str, Any]], max_points: int
) -> list[tuple[str, int, bool]]:
    """One line object per path under ``/meshcat/paths``; returns the legend entries."""
    import meshcat.geometry as mg

    taken: set[str] = set()
    legend: list[tuple[str, int, bool]] = []
    for label, points in lines.items():
        style = styles[label]
        p = _subsample(points, max_points)
        material = mg.LineBasicMaterial(color=style["color"], linewidth=2)  # WebGL draws 1 px anyway
        if style["dashed"]:
            length = float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1)))
            dash = max(length / 250.0, 0.01)  # about 125 dashes, whatever the scale
            obj = mg.LineSegments(mg.PointsGeometry(_dashes(p, dash).T.astype(np.float32)), material)
        else:
            obj = mg.Line(mg.PointsGeometry(p.T.astype(np.float32)), material)
        vis[f"{_PATHS_NODE}/{_node_name(label, taken)}"].set_object(obj)
        legend.append((label, style["color"], style["dashed"]))
    return legend


def animation_packet(
    mats: dict[str, list[np.ndarray]], times: np.ndarray, fps: float, *, play: bool, loop: bool
) -> bytes:
    """The ``set_animation`` command: per visual node, a position and a quaternion track.

    Tracks use three.js' own JSON form (``times`` and flat ``values``, as Float32Arrays),
    which ``THREE.AnimationClip.parse`` in meshcat's viewer reads directly; meshcat's
    ``Animation`` objects would lower every key as a dict, about three times larger.
    """
    import umsgpack

    clips = []
    for path, ms in mats.items():
        pos, quat = _decompose(np.stack(ms))
        tracks = [
            {
                "name": ".position",
                "type": "vector3",
                "times": _float32_ext(times),
                "values": _float32_ext(pos),
            },
            {
                "name": ".quaternion",
                "type": "quaternion",
                "times": _float32_ext(times),
                "values": _float32_ext(quat),
            },
        ]
        clips.append({"path": path, "clip": {"fps": fps, "name": "default", "tracks": tracks}})
    return umsgpack.packb(
        {
            "type": "set_animation",
            "path": "",
            "animations": clips,
            "options": {"play": play, "repetitions": math.inf if loop else 1},
        }
    )
