"""Self-contained HTML animations of a mobile manipulator (meshcat viewer, no server).

:func:`export_html` writes ONE static HTML file that plays a trajectory in any browser,
offline, from ``file://``:

- the robot is converted from its URDF visuals by ``pinocchio.visualize.MeshcatVisualizer``
  (``loadViewerModel`` / ``display``), so primitive shapes and meshes (TIAGo's STL files)
  take the same code path;
- the visualizer talks to an in-process *recorder*
  (:class:`~mobman_pin.viz.scene.PacketRecorder`) instead of
  meshcat's ZMQ server: every command is lowered (``command.lower()``) and msgpack-encoded
  exactly as ``meshcat.Visualizer`` would send it, and kept as a packet. No server process
  and no socket is ever created;
- the page embeds meshcat's viewer (``meshcat/viewer/dist/main.min.js``) and the packets,
  gzip-compressed and in base64, and replays them in order with
  ``viewer.handle_command_bytearray`` once the browser has unpacked them
  (:mod:`~mobman_pin.viz.page`; the mechanism of meshcat's own ``static_html``, but in order);
- the motion is one ``set_animation`` command: a keyframe track of position and quaternion
  per visual, sampled from the trajectory at ``fps`` frames per second of clip time (real
  time by default), played automatically and looped.
"""

from __future__ import annotations

import math
import os
import re
import warnings
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ConfigError, InputError, ModelError
from ..files import atomic_write
from ..validation import positive
from .meshes import MESH_TRIANGLES
from .page import html_page
from .scene import (
    PacketRecorder,
    animation_packet,
    camera_for,
    draw_obstacles,
    draw_paths,
    frame_indices,
    ground_grid,
    load_robot_visuals,
)

__all__ = ["animate_result", "export_html"]

#: Colours of the paths, by subject in order of appearance (no blue, orange, yellow or red:
#: the robot's colours stay recognisable).
_PATH_PALETTE = (0x009E96, 0xC2188B, 0x2E9E3E, 0x7B3FB0, 0x8C6D1F, 0x4D4D4D)
#: Words that mark a reference path (drawn dashed and lighter) and a measured one (solid).
_DESIRED_WORDS = ("desired", "reference", "ref", "target", "planned", "plan", "goal", "command")
_ACTUAL_WORDS = ("actual", "measured", "real", "simulated", "sim", "executed")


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
    obstacles: tuple = (),
    background: tuple[tuple[float, float, float], tuple[float, float, float]] | None = (
        (0.98, 0.98, 0.98),
        (0.78, 0.80, 0.83),
    ),
    mesh_triangles: int | None = MESH_TRIANGLES,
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
        mesh_triangles: Each STL mesh simplified to at most this many triangles
            (:mod:`~mobman_pin.viz.meshes`); None: every mesh as its file holds it.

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
    if mesh_triangles is not None and (
        isinstance(mesh_triangles, bool)
        or not isinstance(mesh_triangles, (int, np.integer))
        or mesh_triangles < 4
    ):
        raise ConfigError(f"mesh_triangles must be an integer >= 4 or None, got {mesh_triangles!r}")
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

    rec = PacketRecorder(mesh_triangles=None if mesh_triangles is None else int(mesh_triangles))
    vis = meshcat.Visualizer(window=rec)  # a real meshcat.Visualizer, but no server behind it
    pviz = MeshcatVisualizer(robot.model, None, robot.visual_model)
    pviz.initViewer(viewer=vis)
    load_robot_visuals(pviz, rec, robot)

    # Keyframes: the robot at the decimated samples, through pinocchio's own placement code.
    idx = frame_indices(t, fps, speed)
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
    seg, col = ground_grid(lo, hi)
    vis["/Grid"].set_object(
        mg.LineSegments(
            mg.PointsGeometry(seg.T.astype(np.float32), color=col.T.astype(np.float32)),
            mg.LineBasicMaterial(vertexColors=True),
        )
    )
    vis["/Grid"].set_property("visible", True)
    legend = draw_paths(vis, lines, styles, int(max_path_points))
    draw_obstacles(vis, obstacles)

    animation: list[bytes] = []
    clock = None
    if idx.size > 1:
        times = (t[idx] - t[0]) / speed * fps  # in frames; the clip's fps turns them into seconds
        animation = [animation_packet(mats, times, fps, play=bool(autoplay), loop=bool(loop))]
        clock = {"t0": float(t[0]), "duration": float(t[-1] - t[0]), "speed": speed}

    packets = [data for _, _, data in rec.packets]
    chunks = html_page(title, packets, animation, camera_for(lo, hi), clock, legend)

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
    mesh_triangles: int | None = MESH_TRIANGLES,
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
        mesh_triangles: The triangle budget of each mesh (:func:`export_html`).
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
    return export_html(
        robot, result.t, result.q, path, paths=paths, fps=fps, loop=loop, title=title,
        obstacles=result.scenario.world.obstacles, mesh_triangles=mesh_triangles,
    )  # fmt: skip
