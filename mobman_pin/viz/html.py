"""Self-contained HTML animations of a mobile manipulator (meshcat viewer, no server).

:func:`export_html` writes ONE static HTML file that plays a trajectory in any browser,
offline, from ``file://``:

- the robot is converted from its URDF visuals by ``pinocchio.visualize.MeshcatVisualizer``
  (``loadViewerModel`` / ``display``), so primitive shapes and meshes (TIAGo's STL files)
  take the same code path;
- the visualizer talks to an in-process *recorder* (:class:`_PacketRecorder`) instead of
  meshcat's ZMQ server: every command is lowered (``command.lower()``) and msgpack-encoded
  exactly as ``meshcat.Visualizer`` would send it, and kept as a packet. No server process
  and no socket is ever created;
- the page inlines meshcat's viewer (``meshcat/viewer/dist/main.min.js``), embeds the
  packets as base64 in a JSON block and replays them in order with
  ``viewer.handle_command_bytearray`` (the mechanism of meshcat's own ``static_html``, but
  synchronous, so the command order is kept);
- the motion is one ``set_animation`` command: a keyframe track of position and quaternion
  per visual, sampled from the trajectory at ``fps`` frames per second of clip time (real
  time by default), played automatically and looped.
"""

from __future__ import annotations

import base64
import html
import json
import math
import os
import re
import warnings
from collections.abc import Iterable, Mapping
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ConfigError, InputError, MobmanError, ModelError
from ..files import atomic_write
from ..validation import positive

__all__ = ["animate_result", "export_html"]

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

#: Colours of the paths, by subject in order of appearance (no blue, orange, yellow or red:
#: the robot's colours stay recognisable).
_PATH_PALETTE = (0x009E96, 0xC2188B, 0x2E9E3E, 0x7B3FB0, 0x8C6D1F, 0x4D4D4D)
#: Words that mark a reference path (drawn dashed and lighter) and a measured one (solid).
_DESIRED_WORDS = ("desired", "reference", "ref", "target", "planned", "plan", "goal", "command")
_ACTUAL_WORDS = ("actual", "measured", "real", "simulated", "sim", "executed")

#: Vertical field of view of meshcat's default camera [deg] and the aspect ratio the default
#: view is framed for (a wider window shows more).
_CAMERA_FOV_DEG = 75.0
_CAMERA_ASPECT = 4.0 / 3.0


# ----------------------------------------------------------------------------- recorder
class _PacketRecorder:
    """In-process stand-in for ``meshcat.visualizer.ViewerWindow`` that records packets.

    ``meshcat.Visualizer(window=_PacketRecorder())`` is a complete visualizer
    (``__getitem__``, ``set_object``, ``set_transform``, ``set_property``,
    ``set_animation``, ``delete``) whose commands end up here: each is lowered and
    msgpack-encoded as ``ViewerWindow.send`` does, and appended to :attr:`packets`.

    While :attr:`capture` is a dict, ``set_transform`` commands are not recorded but stored
    in it (path → 4×4 matrix): this is how the animation frames are sampled from
    ``MeshcatVisualizer.display``.
    """

    def __init__(self) -> None:
        import umsgpack

        self._packb = umsgpack.packb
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


# ----------------------------------------------------------------------------- validation
def _as_trajectory(robot: Any, t: Any, q: Any) -> tuple[np.ndarray, np.ndarray]:
    for attr in ("model", "visual_model", "to_pinocchio", "nq"):
        if not hasattr(robot, attr):
            raise InputError(
                f"robot must be a mobman_pin.MobileManipulator (no attribute {attr!r} on "
                f"{type(robot).__name__})"
            )
    if robot.visual_model is None:
        raise ModelError(
            f"robot {getattr(robot, 'name', '')!r} has no visual model to draw; load it with "
            "load_geometry=True (e.g. mobman_pin.load_paper_robot(load_geometry=True))"
        )
    nq = int(robot.nq)
    try:
        t = np.asarray(t, dtype=float)
        q = np.asarray(q, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(f"t and q must be numeric arrays: {exc}") from exc
    if t.ndim != 1 or t.size == 0:
        raise InputError(f"t must have shape (N,) with N >= 1 [s], got shape {t.shape}")
    n = t.size
    if q.ndim != 2 or q.shape[1] != nq:
        raise InputError(
            f"q must have shape (N, {nq}) = rows [x, y, φ, θ_R, θ_L, θ_1 … θ_n] of "
            f"{getattr(robot, 'name', 'the robot')!r}, got shape {q.shape}"
        )
    if q.shape[0] != n:
        raise InputError(
            f"t and q must have the same number of samples N, got {n} times and {q.shape[0]} rows of q"
        )
    if not np.all(np.isfinite(t)):
        bad = np.flatnonzero(~np.isfinite(t))
        raise InputError(f"t must be finite; {bad.size} entries are not, the first at index {int(bad[0])}")
    if not np.all(np.isfinite(q)):
        rows, cols = np.nonzero(~np.isfinite(q))
        raise InputError(
            f"q must be finite; {rows.size} entries are not, the first at row {int(rows[0])}, "
            f"column {int(cols[0])}"
        )
    if n > 1:
        dt = np.diff(t)
        if not np.all(dt > 0):
            k = int(np.flatnonzero(dt <= 0)[0])
            raise InputError(f"t must be strictly increasing; t[{k + 1}] = {t[k + 1]!r} <= t[{k}] = {t[k]!r}")
    return t, q


def _as_paths(paths: Any, height: float) -> dict[str, np.ndarray]:
    if paths is None:
        return {}
    if not isinstance(paths, Mapping):
        raise InputError(f"paths must be a dict label → (M, 2) or (M, 3) array, got {type(paths).__name__}")
    out: dict[str, np.ndarray] = {}
    for label, pts in paths.items():
        if not isinstance(label, str) or not label.strip():
            raise InputError(f"paths labels must be non-empty strings, got {label!r}")
        try:
            a = np.asarray(pts, dtype=float)
        except (TypeError, ValueError) as exc:
            raise InputError(f"paths[{label!r}] must be a numeric (M, 2) or (M, 3) array: {exc}") from exc
        if a.ndim != 2 or a.shape[1] not in (2, 3):
            raise InputError(f"paths[{label!r}] must have shape (M, 2) or (M, 3) [m], got shape {a.shape}")
        if a.shape[0] < 2:
            raise InputError(f"paths[{label!r}] needs at least 2 points to draw a line, got {a.shape[0]}")
        if not np.all(np.isfinite(a)):
            row = int(np.flatnonzero(~np.all(np.isfinite(a), axis=1))[0])
            raise InputError(f"paths[{label!r}] must be finite; row {row} is {a[row].tolist()}")
        if a.shape[1] == 2:
            a = np.column_stack([a, np.full(a.shape[0], height)])
        out[label] = a
    return out


def _as_color(value: Any, where: str) -> int:
    if isinstance(value, str):
        m = re.fullmatch(r"#?([0-9a-fA-F]{6})", value.strip())
        if not m:
            raise ConfigError(
                f"{where} must be '#rrggbb', an int 0xRRGGBB or an (r, g, b) in [0, 1], got {value!r}"
            )
        return int(m.group(1), 16)
    if isinstance(value, (int, np.integer)) and not isinstance(value, bool):
        if not 0 <= int(value) <= 0xFFFFFF:
            raise ConfigError(f"{where} must be in 0x000000 … 0xFFFFFF, got {value!r}")
        return int(value)
    rgb = _unit_rgb(value, (3,), f"{where} must be '#rrggbb', an int or an (r, g, b) triple in [0, 1]")
    r, g, b = (round(255 * float(c)) for c in rgb)
    return (r << 16) | (g << 8) | b


def _unit_rgb(value: Any, shape: tuple[int, ...], what: str) -> np.ndarray:
    """``value`` as an array of ``shape`` with entries in [0, 1] (colours), else ConfigError ``what``."""
    try:
        rgb = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        rgb = None
    if rgb is None or rgb.shape != shape or not np.all((rgb >= 0) & (rgb <= 1)):
        raise ConfigError(f"{what}, got {value!r}")
    return rgb


def _words(label: str) -> list[str]:
    return re.findall(r"[a-z0-9]+", label.lower())


def _path_styles(labels: Iterable[str], overrides: Any) -> dict[str, dict[str, Any]]:
    """Colour and dash of each path: same hue per subject, reference paths dashed and lighter."""
    if overrides is None:
        overrides = {}
    if not isinstance(overrides, Mapping):
        raise ConfigError(
            f"path_styles must be a dict label → {{'color': …, 'dashed': …}}, got {overrides!r}"
        )
    labels = list(labels)
    unknown = sorted(set(overrides) - set(labels))
    if unknown:
        raise ConfigError(f"path_styles has labels that are not in paths: {unknown}; paths: {labels}")
    subjects: dict[str, int] = {}
    styles: dict[str, dict[str, Any]] = {}
    for label in labels:
        words = _words(label)
        desired = any(w in _DESIRED_WORDS for w in words)
        subject = " ".join(w for w in words if w not in _DESIRED_WORDS + _ACTUAL_WORDS) or label
        base = _PATH_PALETTE[subjects.setdefault(subject, len(subjects)) % len(_PATH_PALETTE)]
        color = _lighten(base, 0.45) if desired else base
        style = {"color": color, "dashed": desired}
        extra = overrides.get(label, {})
        if not isinstance(extra, Mapping) or set(extra) - {"color", "dashed"}:
            raise ConfigError(
                f"path_styles[{label!r}] must be a dict with keys 'color' and/or 'dashed', got {extra!r}"
            )
        if "color" in extra:
            style["color"] = _as_color(extra["color"], f"path_styles[{label!r}]['color']")
        if "dashed" in extra:
            style["dashed"] = bool(extra["dashed"])
        styles[label] = style
    return styles


def _lighten(color: int, amount: float) -> int:
    rgb = np.array([(color >> 16) & 255, (color >> 8) & 255, color & 255], dtype=float)
    rgb = rgb + (255.0 - rgb) * amount
    r, g, b = (round(float(c)) for c in rgb)
    return (r << 16) | (g << 8) | b


def _check_target(path: Any) -> Path:
    try:
        p = Path(os.fspath(path)).expanduser()
    except TypeError as exc:
        raise InputError(f"path must be a file path (str or os.PathLike), got {type(path).__name__}") from exc
    if str(p) == "" or p.name == "":
        raise InputError(f"path must name an HTML file, got {str(path)!r}")
    p = p.absolute()
    if p.is_dir():
        raise InputError(
            f"cannot write the animation to {str(p)!r}: it is a directory; "
            "give a file name such as 'run.html'"
        )
    parent = p.parent
    if not parent.exists():
        raise InputError(
            f"cannot write the animation to {str(p)!r}: the folder {str(parent)!r} does not exist"
        )
    if not parent.is_dir():
        raise InputError(f"cannot write the animation to {str(p)!r}: {str(parent)!r} is not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise InputError(
            f"cannot write the animation to {str(p)!r}: the folder {str(parent)!r} is not writable"
        )
    if p.exists() and not os.access(p, os.W_OK):
        raise InputError(f"cannot write the animation to {str(p)!r}: the existing file is not writable")
    return p


def _float32_ext(a: np.ndarray) -> Any:
    import umsgpack

    return umsgpack.Ext(_EXT_FLOAT32, np.ascontiguousarray(a, dtype="<f4").tobytes())


def _frame_indices(t: np.ndarray, fps: float, speed: float) -> np.ndarray:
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


def _camera(lo: np.ndarray, hi: np.ndarray) -> dict[str, Any]:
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


def _grid(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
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


def _load_robot(pviz: Any, rec: _PacketRecorder, robot: Any) -> None:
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


def _draw_paths(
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


def _animation_packet(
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


def _viewer_js() -> str:
    try:
        src = (resources.files("meshcat") / "viewer" / "dist" / "main.min.js").read_text(encoding="utf-8")
    except (FileNotFoundError, ModuleNotFoundError, OSError) as exc:  # pragma: no cover - broken install
        raise MobmanError(
            f"meshcat's viewer JavaScript (meshcat/viewer/dist/main.min.js) is missing: {exc}"
        ) from exc
    # Inlined in <script>: a closing tag inside would end the element early; a source map
    # comment would make developer tools fetch a file that is not there.
    src = re.sub(r"</(script)", r"<\\/\1", src, flags=re.IGNORECASE)
    src = re.sub(r"//[#@] sourceMappingURL=\S*", "", src)
    return src


_PAGE_JS = r"""
(function () {
  "use strict";
  var scene = JSON.parse(document.getElementById("mobman-scene").textContent);
  var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
  window.viewer = viewer;
  function bytes(b64) {
    var bin = atob(b64), n = bin.length, out = new Uint8Array(n);
    for (var i = 0; i < n; i++) out[i] = bin.charCodeAt(i);
    return out;
  }
  function replay(list) {
    for (var i = 0; i < list.length; i++) {
      try { viewer.handle_command_bytearray(bytes(list[i])); }
      catch (err) { console.error("mobman_pin: command " + i + " failed", err); }
    }
  }
  replay(scene.packets);
  // Default view. meshcat rotates its scene by -90° about x (three.js is y-up) and puts the
  // camera under a node rotated back, so camera coordinates are (x, z, -y) of the world's.
  try {
    var c = scene.camera, cam = viewer.camera;
    var yup = function (p) { return [p[0], p[2], -p[1]]; };
    var p = yup(c.position), g = yup(c.target);
    cam.position.set(p[0], p[1], p[2]);
    cam.far = c.far;
    cam.updateProjectionMatrix();
    viewer.controls.target.set(g[0], g[1], g[2]);
    viewer.controls.update();
    viewer.set_dirty();
  } catch (err) { console.error("mobman_pin: camera setup failed", err); }
  replay(scene.animation);
  var clock = document.getElementById("mobman-clock"), info = scene.clock;
  if (clock && info) {
    var tick = function () {
      var a = viewer.animator, tc = (a && info.duration > 0) ? a.time : 0;
      clock.textContent = "t = " + (info.t0 + tc * info.speed).toFixed(2) + " s / " +
        (info.t0 + info.duration).toFixed(2) + " s" + (info.speed !== 1 ? "  (×" + info.speed + ")" : "");
      requestAnimationFrame(tick);
    };
    tick();
  }
})();
"""

_PAGE_CSS = """
body { margin: 0; overflow: hidden; font-family: sans-serif; }
#meshcat-pane { width: 100vw; height: 100vh; overflow: hidden; }
#mobman-overlay { position: absolute; left: 8px; top: 8px; padding: 6px 10px; font-size: 13px;
  background: rgba(255, 255, 255, 0.78); border-radius: 4px; color: #222; pointer-events: none; }
#mobman-overlay .title { font-weight: bold; margin-bottom: 2px; }
#mobman-overlay ul { list-style: none; margin: 4px 0 0 0; padding: 0; }
#mobman-overlay li { margin: 1px 0; white-space: nowrap; }
#mobman-overlay .swatch { display: inline-block; width: 22px; height: 0; margin-right: 6px;
  vertical-align: middle; border-top: 3px solid; }
"""


def _page(
    title: str,
    packets: list[bytes],
    animation: list[bytes],
    camera: dict[str, Any],
    clock: dict[str, float] | None,
    legend: list[tuple[str, int, bool]],
) -> Iterable[bytes]:
    """The HTML document, as chunks of UTF-8 bytes."""
    scene = {
        "format": "mobman_pin meshcat packets v1 (base64 msgpack, replayed with handle_command_bytearray)",
        "packets": [base64.b64encode(p).decode("ascii") for p in packets],
        "animation": [base64.b64encode(p).decode("ascii") for p in animation],
        "camera": camera,
        "clock": clock,
    }
    items = "".join(
        f'<li><span class="swatch" style="border-top-color:#{color:06x};'
        f'border-top-style:{"dashed" if dashed else "solid"}"></span>{html.escape(label)}</li>'
        for label, color, dashed in legend
    )
    esc = html.escape(title)
    head = (
        '<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n'
        '<meta name="generator" content="mobman_pin.viz.export_html">\n'
        f"<title>{esc}</title>\n<style>{_PAGE_CSS}</style>\n</head>\n<body>\n"
        '<div id="meshcat-pane"></div>\n'
        f'<div id="mobman-overlay"><div class="title">{esc}</div><div id="mobman-clock"></div>'
        f"{'<ul>' + items + '</ul>' if items else ''}</div>\n"
        "<script>\n"
    )
    yield head.encode("utf-8")
    yield _viewer_js().encode("utf-8")
    yield b'\n</script>\n<script id="mobman-scene" type="application/json">'
    # JSON of ASCII strings and numbers: no '<', so it cannot close the script element.
    yield json.dumps(scene, separators=(",", ":"), allow_nan=False).encode("ascii")
    yield b"</script>\n<script>"
    yield _PAGE_JS.encode("utf-8")
    yield b"</script>\n</body>\n</html>\n"


# ----------------------------------------------------------------------------- public API
def export_html(
    robot: Any,
    t: Any,
    q: Any,
    path: str | os.PathLike[str],
    *,
    paths: dict[str, np.ndarray] | None = None,
    fps: float = 30.0,
    loop: bool = True,
    title: str | None = None,
    speed: float = 1.0,
    autoplay: bool = True,
    path_height: float = 0.01,
    path_styles: dict[str, dict[str, Any]] | None = None,
    max_path_points: int = 4000,
    background: tuple[tuple[float, float, float], tuple[float, float, float]] | None = (
        (0.98, 0.98, 0.98),
        (0.78, 0.80, 0.83),
    ),
) -> Path:
    """Write a trajectory as ONE self-contained HTML animation (meshcat viewer, offline).

    The robot is built from its URDF visuals by ``pinocchio.visualize.MeshcatVisualizer``
    talking to an in-process packet recorder (no meshcat server is started); the page
    inlines meshcat's viewer JavaScript and embeds every command, meshes included, so it
    opens from ``file://`` without network. Playback starts on load.

    Args:
        robot: A :class:`mobman_pin.MobileManipulator` with a visual model.
        t: Sample times, (N,) strictly increasing [s].
        q: Configurations in the paper's coordinates, (N, robot.nq):
            rows ``[x, y, φ, θ_R, θ_L, θ_1 … θ_n]`` [m, rad].
        path: The HTML file to write (its folder must exist). Written atomically: a
            temporary file in the same folder, then ``os.replace``.
        paths: Lines to draw, label → (M, 2) or (M, 3) points [m] (2-D ones at
            ``path_height``). Labels naming a reference ("desired", "reference", "target",
            …) are dashed and lighter; the others ("actual", …) solid; paths about the same
            thing ("ee desired" / "ee actual") share a hue.
        fps: Keyframes per second of clip time; the trajectory (not the physics) is
            decimated to the nearest samples at this rate. The browser interpolates between
            keyframes at its own display rate.
        loop: Repeat the animation forever (else play it once).
        title: Page title and overlay caption (default: the robot's name).
        speed: Playback speed; 1 is real time (clip time = simulation time − t[0]).
        autoplay: Start playing when the page has loaded.
        path_height: Height of 2-D paths above the ground [m].
        path_styles: Per-label overrides, ``{"color": "#rrggbb" | 0xRRGGBB | (r, g, b),
            "dashed": bool}``.
        max_path_points: Longer paths are subsampled to this many points.
        background: Top and bottom colours (r, g, b in [0, 1]) of the background gradient,
            or None for meshcat's default sky.

    Returns:
        The absolute path of the written file.

    Raises:
        InputError: Wrong shapes, mismatched N, non-finite values, non-increasing ``t``, bad
            ``paths``, or a path that cannot be written (missing folder, a directory, not
            writable).
        ConfigError: ``fps`` or ``speed`` not a positive finite number, bad ``path_styles``,
            ``path_height`` or ``max_path_points``.
        ModelError: The robot has no visual model.
        MobmanError: Writing the file failed (the OSError is chained); no partial file is
            left behind.
    """
    t, q = _as_trajectory(robot, t, q)
    fps = positive(fps, "fps", "frames per second")
    speed = positive(speed, "speed", "× real time")
    try:
        height = float(path_height)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"path_height must be a number [m], got {path_height!r}") from exc
    if not math.isfinite(height):
        raise ConfigError(f"path_height must be finite [m], got {path_height!r}")
    if (
        isinstance(max_path_points, bool)
        or not isinstance(max_path_points, (int, np.integer))
        or max_path_points < 2
    ):
        raise ConfigError(f"max_path_points must be an integer >= 2, got {max_path_points!r}")
    if not isinstance(loop, (bool, np.bool_)):
        raise ConfigError(f"loop must be True or False, got {loop!r}")
    if not isinstance(autoplay, (bool, np.bool_)):
        raise ConfigError(f"autoplay must be True or False, got {autoplay!r}")
    if title is None:
        title = f"{getattr(robot, 'name', 'robot')} — mobman_pin"
    elif not isinstance(title, str):
        raise ConfigError(f"title must be a string or None, got {type(title).__name__}")
    if background is not None:
        bg = _unit_rgb(background, (2, 3), "background must be two (r, g, b) triples in [0, 1]")
        background = (bg[0].tolist(), bg[1].tolist())
    lines = _as_paths(paths, height)
    styles = _path_styles(lines, path_styles)
    target = _check_target(path)

    with warnings.catch_warnings():
        # meshcat imports its (unused here) server module, which imports a deprecated pyzmq API.
        warnings.simplefilter("ignore", DeprecationWarning)
        import meshcat
        import meshcat.geometry as mg
        from pinocchio.visualize import MeshcatVisualizer  # imports meshcat too

    rec = _PacketRecorder()
    vis = meshcat.Visualizer(window=rec)  # a real meshcat.Visualizer, but no server behind it
    pviz = MeshcatVisualizer(robot.model, None, robot.visual_model)
    pviz.initViewer(viewer=vis)
    _load_robot(pviz, rec, robot)

    # Keyframes: the robot at the decimated samples, through pinocchio's own placement code.
    idx = _frame_indices(t, fps, speed)
    mats: dict[str, list[np.ndarray]] = {}
    rec.capture = {}
    for i in idx:
        rec.capture.clear()
        pviz.display(robot.to_pinocchio(q[i]))
        for p, m in rec.capture.items():
            mats.setdefault(p, []).append(m)
    rec.capture = None
    pviz.display(robot.to_pinocchio(q[0]))  # the initial pose, as ordinary set_transform packets

    # Extent of the motion (geometry origins at every keyframe, plus the paths).
    pts = [np.stack(v)[:, :3, 3] for v in mats.values()] + list(lines.values()) + [np.zeros((1, 3))]
    allp = np.concatenate(pts)
    lo = allp.min(axis=0) - 0.25
    hi = allp.max(axis=0) + 0.25
    lo[2] = min(lo[2] + 0.25, 0.0)

    if background is not None:
        vis["/Background"].set_property("top_color", list(background[0]))
        vis["/Background"].set_property("bottom_color", list(background[1]))
    seg, col = _grid(lo, hi)
    vis["/Grid"].set_object(
        mg.LineSegments(
            mg.PointsGeometry(seg.T.astype(np.float32), color=col.T.astype(np.float32)),
            mg.LineBasicMaterial(vertexColors=True),
        )
    )
    vis["/Grid"].set_property("visible", True)
    legend = _draw_paths(vis, lines, styles, int(max_path_points))

    animation: list[bytes] = []
    clock = None
    if idx.size > 1:
        times = (t[idx] - t[0]) / speed * fps  # in frames; the clip's fps turns them into seconds
        animation = [_animation_packet(mats, times, fps, play=bool(autoplay), loop=bool(loop))]
        clock = {"t0": float(t[0]), "duration": float(t[-1] - t[0]), "speed": speed}

    packets = [data for _, _, data in rec.packets]
    chunks = _page(title, packets, animation, _camera(lo, hi), clock, legend)

    def write(tmp: str) -> None:
        with open(tmp, "wb") as f:
            for chunk in chunks:
                f.write(chunk)

    atomic_write(target, write)
    return target


def animate_result(
    result: Any,
    path: str | os.PathLike,
    *,
    robot: Any = None,
    fps: float = 30.0,
    loop: bool = True,
    title: str | None = None,
) -> Path:
    """One static HTML animation of a :class:`~mobman_pin.SimulationResult`.

    The robot (built from its URDF visuals) follows the recorded trajectory in real time;
    the desired and actual paths of the end effector and the platform are drawn as lines.

    Args:
        result: A simulation result.
        path: Output ``.html`` file (written atomically).
        robot: The robot to draw (default: the run's own, loaded with its visuals).
        fps: Frames per second of the animation (frames are decimated from the run).
        loop: Loop the animation.
        title: Overlay title (default: robot, weighting, law and limits of the scenario).
    """
    sc = result.scenario
    if robot is None:
        robot = result.resolve_robot(visuals=True)
    platform_desired = result.q[:, :2] + result.platform_error
    paths = {  # the position part of the task (m = 6: its first three coordinates)
        "end effector desired": result.ee_desired[:, :3],
        "end effector actual": result.ee[:, :3],
        "platform desired": platform_desired,
        "platform actual": result.q[:, :2],
    }
    if title is None:
        mech = sc.limits.mechanism
        limits = f", limits {mech.value}" if mech else ""
        title = f"{robot.name}: weighting {sc.control.weighting.value}, law {sc.control.law.value}{limits}"
    return export_html(robot, result.t, result.q, path, paths=paths, fps=fps, loop=loop, title=title)
