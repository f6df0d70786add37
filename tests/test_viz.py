"""The static HTML animation (mobman_pin.viz.export_html): content, animation, validation, I/O."""

from __future__ import annotations

import base64
import gzip
import json
import math
import os
import re
import subprocess
from importlib import resources
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import umsgpack

import mobman_pin
from mobman_pin import viz
from mobman_pin.errors import ConfigError, InputError, MobmanError, ModelError
from mobman_pin.files import atomic_write

pytestmark = pytest.mark.quick  # the quick tier: pytest -m quick

VISUALS = "/meshcat/robot/visuals"


# ----------------------------------------------------------------------------- helpers
def synthetic_trajectory(robot, duration: float = 10.0, rate: float = 1000.0, turn: float = 0.0):
    """Platform at 0.2 m/s (heading rate ``turn`` rad/s), wheels rolling, arm sweeping.

    The wheel angles follow the rolling constraint: θ̇_R = (v + bω)/r, θ̇_L = (v − bω)/r.
    """
    t = np.linspace(0.0, duration, round(duration * rate) + 1)
    v, w = 0.2, turn
    r, b = robot.geometry.r, robot.geometry.half_track
    q = np.zeros((t.size, robot.nq))
    q[:, 2] = w * t
    if w == 0.0:
        q[:, 0] = v * t
    else:
        q[:, 0] = v / w * np.sin(w * t)
        q[:, 1] = v / w * (1.0 - np.cos(w * t))
    q[:, 3] = (v + b * w) / r * t
    q[:, 4] = (v - b * w) / r * t
    for j in range(robot.nq - 5):
        q[:, 5 + j] = 0.6 * np.sin(2.0 * np.pi * t / 5.0 + j)
    return t, q


def _embedded(text: str, element: str, kind: str) -> str:
    m = re.search(rf'<script id="{element}" type="{re.escape(kind)}">(.*?)</script>', text, re.S)
    assert m, f"the page has no {element}"
    return m.group(1)


def _unpacked(text: str, element: str) -> bytes:
    return gzip.decompress(base64.b64decode(_embedded(text, element, "application/gzip;base64")))


def read_page(path: Path) -> tuple[str, dict]:
    """The page's text and its scene: the packets and the keyframes as bytes (unpacked here with
    gzip and base64), the viewer's script, the camera and the clock."""
    text = Path(path).read_text(encoding="utf-8")
    scene = json.loads(_embedded(text, "mobman-scene", "application/json"))
    blob, offset = _unpacked(text, "mobman-packets"), 0
    for part in ("packets", "animation"):
        lengths, scene[part] = scene[part], []
        for n in lengths:
            scene[part].append(blob[offset : offset + n])
            offset += n
    assert offset == len(blob), "the packets' lengths do not add up to what the page holds"
    scene["viewer"] = _unpacked(text, "mobman-viewer").decode("utf-8")
    return text, scene


def decode(packets: list[bytes]) -> list[dict]:
    return [umsgpack.unpackb(p) for p in packets]


def f32(ext) -> np.ndarray:
    assert isinstance(ext, umsgpack.Ext) and ext.type == 0x17, ext
    return np.frombuffer(ext.data, dtype="<f4").astype(float)


def clips_by_path(scene: dict) -> tuple[dict, dict]:
    anims = [c for c in decode(scene["animation"]) if c["type"] == "set_animation"]
    assert len(anims) == 1
    return anims[0], {a["path"]: a["clip"] for a in anims[0]["animations"]}


def track(clip: dict, name: str) -> tuple[np.ndarray, np.ndarray]:
    (tr,) = [x for x in clip["tracks"] if x["name"] == name]
    return f32(tr["times"]), f32(tr["values"])


def fk_placement(robot, q: np.ndarray, geom_name: str) -> pin.SE3:
    """World placement of a visual geometry by Pinocchio's forward kinematics (independent check)."""
    data = robot.model.createData()
    gdata = robot.visual_model.createData()
    pin.forwardKinematics(robot.model, data, robot.to_pinocchio(q))
    pin.updateGeometryPlacements(robot.model, data, robot.visual_model, gdata)
    return gdata.oMg[robot.visual_model.getGeometryId(geom_name)]


def quat_to_matrix(xyzw: np.ndarray) -> np.ndarray:
    x, y, z, w = xyzw / np.linalg.norm(xyzw)
    return pin.Quaternion(w, x, y, z).toRotationMatrix()


def descendants(pid: int) -> dict[int, str]:
    """Live descendant processes of ``pid`` (from /proc), pid → command line."""
    children: dict[int, list[int]] = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_text()
        except OSError:
            continue
        ppid = int(stat.rsplit(")", 1)[1].split()[1])
        children.setdefault(ppid, []).append(int(entry))
    out, todo = {}, [pid]
    while todo:
        for c in children.get(todo.pop(), []):
            try:
                out[c] = Path(f"/proc/{c}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
            except OSError:
                continue
            todo.append(c)
    return out


@pytest.fixture(scope="module")
def paper_traj(paper_robot):
    return synthetic_trajectory(paper_robot, duration=10.0)


@pytest.fixture(scope="module")
def paper_page(paper_robot, paper_traj, tmp_path_factory):
    t, q = paper_traj
    ee = np.array([paper_robot.end_effector_position(x) for x in q[::20]])
    paths = {
        "ee desired": ee + np.array([0.0, 0.02]),
        "ee actual": ee,
        "platform desired": q[:, :2],
        "platform actual": np.column_stack([q[:, :2], np.full(t.size, 0.02)]),
    }
    out = viz.export_html(paper_robot, t, q, tmp_path_factory.mktemp("viz") / "paper.html", paths=paths)
    return out, paths


# ----------------------------------------------------------------------------- the file
def test_one_self_contained_html(paper_page):
    path, _ = paper_page
    assert path.is_absolute() and path.name == "paper.html"
    text, scene = read_page(path)
    assert text.startswith("<!DOCTYPE html>")
    js = (resources.files("meshcat") / "viewer" / "dist" / "main.min.js").read_text(encoding="utf-8")
    assert scene["viewer"] == re.sub(r"//[#@] sourceMappingURL=\S*", "", js), "the viewer is not meshcat's"
    rest = text
    # Nothing is fetched: no external script, stylesheet, image, frame or URL at all.
    assert "http://" not in rest and "https://" not in rest
    assert not re.search(r"<script[^>]*\bsrc\s*=", text, re.I)
    assert not re.search(r"<(link|img|iframe|embed|object|source)\b", rest, re.I)
    assert not re.search(r"@import|url\(", rest, re.I)
    assert not re.search(r"\bfetch\(|XMLHttpRequest|WebSocket", rest)
    # Only the XHTML namespace string appears in the viewer code (not a resource).
    assert set(re.findall(r"https?://[^\s\"')]+", js)) <= {"http://www.w3.org/1999/xhtml"}
    # The decoded commands reference no file or URL either.
    blob = b"".join(scene["packets"] + scene["animation"])
    assert b"http://" not in blob and b"https://" not in blob and b"file://" not in blob
    size = path.stat().st_size
    assert 0.2e6 < size < 1.0e6, f"10 s paper animation is {size / 1e6:.2f} MB"  # packed: 1.3 MB as it is


def test_scene_contains_every_visual_and_the_paths(paper_robot, paper_page):
    path, paths = paper_page
    _, scene = read_page(path)
    cmds = decode(scene["packets"])
    objects = {c["path"]: c["object"] for c in cmds if c["type"] == "set_object"}
    for g in paper_robot.visual_model.geometryObjects:
        assert f"{VISUALS}/{g.name}" in objects
    # URDF colours reach the materials (chassis blue).
    chassis = objects[f"{VISUALS}/base_link_0"]
    assert chassis["materials"][0]["color"] == int(0.20 * 255) * 65536 + int(0.35 * 255) * 256 + int(
        0.65 * 255
    )
    # One line per path; reference paths dashed (LineSegments), measured ones solid (Line).
    lines = {p: o for p, o in objects.items() if p.startswith("/meshcat/paths/")}
    assert sorted(lines) == sorted(f"/meshcat/paths/{k.replace(' ', '_')}" for k in paths)
    kinds = {p.rsplit("/", 1)[1]: o["object"]["type"] for p, o in lines.items()}
    assert kinds == {
        "ee_desired": "LineSegments",
        "ee_actual": "Line",
        "platform_desired": "LineSegments",
        "platform_actual": "Line",
    }
    colors = {p.rsplit("/", 1)[1]: o["materials"][0]["color"] for p, o in lines.items()}
    assert len(set(colors.values())) == 4

    def lum(c):
        return ((c >> 16) & 255) + ((c >> 8) & 255) + (c & 255)

    assert lum(colors["ee_desired"]) > lum(colors["ee_actual"])  # desired is lighter
    # The solid line goes through the given points; 2-D paths are lifted to path_height.
    pos = np.frombuffer(
        lines["/meshcat/paths/ee_actual"]["geometries"][0]["data"]["attributes"]["position"]["array"].data,
        "<f4",
    ).reshape(-1, 3)
    np.testing.assert_allclose(pos[:, :2], paths["ee actual"], atol=1e-6)
    np.testing.assert_allclose(pos[:, 2], 0.01, atol=1e-7)
    pos3 = np.frombuffer(
        lines["/meshcat/paths/platform_actual"]["geometries"][0]["data"]["attributes"]["position"][
            "array"
        ].data,
        "<f4",
    ).reshape(-1, 3)
    assert pos3.shape[0] <= 4000  # subsampled from 10 001 points
    np.testing.assert_allclose(pos3[:, 2], 0.02, atol=1e-7)
    np.testing.assert_allclose(pos3[[0, -1], :2], paths["platform actual"][[0, -1], :2], atol=1e-6)
    # A grid is on, and the background is set.
    assert any(c["type"] == "set_object" and c["path"] == "/Grid" for c in cmds)
    assert {"path": "/Grid", "property": "visible", "value": True}.items() <= next(
        c for c in cmds if c["type"] == "set_property" and c["path"] == "/Grid"
    ).items()


def test_animation_frames_real_time_and_autoplay(paper_robot, paper_traj, paper_page):
    t, _ = paper_traj
    _, scene = read_page(paper_page[0])
    anim, clips = clips_by_path(scene)
    assert anim["options"]["play"] is True
    assert anim["options"]["repetitions"] == math.inf  # loop=True
    assert set(clips) == {f"{VISUALS}/{g.name}" for g in paper_robot.visual_model.geometryObjects}
    duration = t[-1] - t[0]
    for clip in clips.values():
        assert clip["fps"] == 30.0
        times, pos = track(clip, ".position")
        qtimes, quat = track(clip, ".quaternion")
        np.testing.assert_array_equal(times, qtimes)
        assert times.size == round(duration * 30) + 1 == 301
        assert pos.size == 3 * times.size and quat.size == 4 * times.size
        # times are in frames; / fps gives clip seconds = simulation time − t[0] (real time),
        # within half a sample of a regular 1/fps grid.
        np.testing.assert_allclose(times / clip["fps"], np.arange(301) / 30.0, atol=0.5e-3 + 1e-6)
        assert times[-1] / clip["fps"] == pytest.approx(duration, abs=1e-5)
    # The clock overlay knows the time span.
    assert scene["clock"] == {"t0": 0.0, "duration": 10.0, "speed": 1.0}


@pytest.mark.parametrize("geom", ["base_link_0", "right_wheel_1", "arm_link_2_0", "ee_0"])
def test_first_middle_last_frames_match_forward_kinematics(paper_robot, tmp_path, geom):
    t, q = synthetic_trajectory(paper_robot, duration=6.0, turn=0.4)
    _, scene = read_page(viz.export_html(paper_robot, t, q, tmp_path / "arc.html"))
    _, clips = clips_by_path(scene)
    clip = clips[f"{VISUALS}/{geom}"]
    times, pos = track(clip, ".position")
    _, quat = track(clip, ".quaternion")
    pos, quat = pos.reshape(-1, 3), quat.reshape(-1, 4)
    for k in (0, len(times) // 2, len(times) - 1):
        i = int(np.argmin(np.abs(t - times[k] / clip["fps"])))
        M = fk_placement(paper_robot, q[i], geom)
        np.testing.assert_allclose(pos[k], M.translation, atol=2e-6)
        np.testing.assert_allclose(quat_to_matrix(quat[k]), M.rotation, atol=2e-6)
    assert times.size == 6 * 30 + 1


def test_base_link_matches_the_paper_coordinates(paper_robot, tmp_path):
    """Also against the URDF directly: base_link's box is 0.0508 + 0.07 m above (x, y), yawed φ."""
    t, q = synthetic_trajectory(paper_robot, duration=4.0, turn=-0.5)
    _, scene = read_page(viz.export_html(paper_robot, t, q, tmp_path / "a.html"))
    _, clips = clips_by_path(scene)
    _, pos = track(clips[f"{VISUALS}/base_link_0"], ".position")
    _, quat = track(clips[f"{VISUALS}/base_link_0"], ".quaternion")
    pos, quat = pos.reshape(-1, 3), quat.reshape(-1, 4)
    for k, qk in ((0, q[0]), (-1, q[-1])):
        np.testing.assert_allclose(pos[k], [qk[0], qk[1], 0.0508 + 0.07], atol=2e-6)
        x, y, z, w = quat[k]
        assert abs(x) < 1e-6 and abs(y) < 1e-6
        assert math.atan2(2 * w * z, 1 - 2 * z * z) == pytest.approx(qk[2], abs=2e-6)


def test_initial_pose_is_the_first_sample(paper_robot, paper_traj, paper_page):
    _, q = paper_traj
    _, scene = read_page(paper_page[0])
    last = {}
    for c in decode(scene["packets"]):
        if c["type"] == "set_transform":
            last[c["path"]] = np.array(c["matrix"]).reshape(4, 4).T  # lowered column-major
    for g in paper_robot.visual_model.geometryObjects:
        np.testing.assert_allclose(
            last[f"{VISUALS}/{g.name}"], fk_placement(paper_robot, q[0], g.name).homogeneous, atol=1e-12
        )


def test_camera_sees_the_whole_motion(paper_robot, paper_traj, paper_page):
    _, q = paper_traj
    _, scene = read_page(paper_page[0])
    cam = scene["camera"]
    eye, target = np.array(cam["position"]), np.array(cam["target"])
    assert eye[2] > target[2] > -1e-9  # above, looking down at the motion
    fwd = (target - eye) / np.linalg.norm(target - eye)
    right = np.cross(fwd, [0, 0, 1])
    right /= np.linalg.norm(right)
    up = np.cross(right, fwd)
    tan_v = math.tan(math.radians(75 / 2))
    ee = np.array([[*paper_robot.end_effector_position(x), 0.3] for x in q[::100]])
    base = np.column_stack([q[::100, :2], np.full(q[::100].shape[0], 0.12)])
    for p in np.vstack([ee, base]):
        d = p - eye
        depth = d @ fwd
        assert depth > 0
        assert abs(d @ up) / depth < tan_v and abs(d @ right) / depth < tan_v * 4 / 3
    assert cam["far"] > np.linalg.norm(eye - target)


def test_options_fps_loop_speed_autoplay_title(paper_robot, tmp_path):
    t, q = synthetic_trajectory(paper_robot, duration=3.0, rate=500.0)
    out = viz.export_html(
        paper_robot,
        t,
        q,
        tmp_path / "o.html",
        fps=10,
        loop=False,
        speed=0.5,
        autoplay=False,
        title="<run & 1>",
    )
    text, scene = read_page(out)
    anim, clips = clips_by_path(scene)
    assert anim["options"] == {"play": False, "repetitions": 1}
    times, _ = track(next(iter(clips.values())), ".position")
    # speed 0.5: the 3 s run lasts 6 s of clip time, at 10 frames per second.
    assert times.size == 61
    assert times[-1] / 10 == pytest.approx(6.0, abs=1e-6)
    assert "<title>&lt;run &amp; 1&gt;</title>" in text and "<run & 1>" not in text
    # Higher fps than the sampling rate: one keyframe per sample, no duplicates.
    t2, q2 = synthetic_trajectory(paper_robot, duration=1.0, rate=20.0)
    _, scene2 = read_page(viz.export_html(paper_robot, t2, q2, tmp_path / "p.html", fps=240))
    times2, _ = track(next(iter(clips_by_path(scene2)[1].values())), ".position")
    assert times2.size == t2.size and np.all(np.diff(times2) > 0)


def test_time_offset_and_single_sample(paper_robot, tmp_path):
    t, q = synthetic_trajectory(paper_robot, duration=2.0)
    _, scene = read_page(viz.export_html(paper_robot, t + 5.0, q, tmp_path / "off.html"))
    times, _ = track(next(iter(clips_by_path(scene)[1].values())), ".position")
    assert times[0] == 0.0 and times[-1] / 30 == pytest.approx(2.0, abs=1e-6)
    assert scene["clock"]["t0"] == 5.0
    # A single configuration: a still picture, no animation.
    _, still = read_page(viz.export_html(paper_robot, t[:1], q[:1], tmp_path / "still.html"))
    assert still["animation"] == [] and still["clock"] is None


def test_twenty_seconds_at_1khz_is_small(paper_robot, tmp_path):
    t, q = synthetic_trajectory(paper_robot, duration=20.0)
    assert t.size == 20001
    ee = np.array([paper_robot.end_effector_position(x) for x in q[::10]])
    out = viz.export_html(
        paper_robot,
        t,
        q,
        tmp_path / "run20.html",
        paths={"ee desired": ee, "ee actual": ee, "platform desired": q[:, :2], "platform actual": q[:, :2]},
    )
    size = out.stat().st_size
    print(f"paper robot, 20 s at 1 kHz, 4 paths: {size / 1e6:.2f} MB")
    assert size < 2.5e6
    _, scene = read_page(out)
    times, _ = track(clips_by_path(scene)[1][f"{VISUALS}/base_link_0"], ".position")
    assert times.size == 601


def _stl_geometries(tiago, scene) -> list[tuple[str, bytes]]:
    """Each STL visual's mesh file and what the page embeds of it (every visual is in the scene)."""
    objects = {c["path"]: c["object"] for c in decode(scene["packets"]) if c["type"] == "set_object"}
    found = []
    for g in tiago.visual_model.geometryObjects:
        obj = objects[f"{VISUALS}/{g.name}"]
        if g.meshPath.lower().endswith(".stl"):
            (geom,) = obj["geometries"]
            assert geom["type"] == "_meshfile" and geom["format"] == "stl"
            found.append((g.meshPath, geom["data"].data))
    return found


def test_tiago_meshes_are_embedded(tiago, tmp_path):
    """Each mesh within the page's triangle budget, and still the same shape: every vertex
    of the simplified mesh near the original's vertices, the same bounding box."""
    from scipy.spatial import cKDTree

    from mobman_pin.viz.meshes import MESH_TRIANGLES, read_stl

    t, q = synthetic_trajectory(tiago, duration=20.0)
    out = viz.export_html(tiago, t, q, tmp_path / "tiago.html", paths={"platform actual": q[:, :2]})
    size = out.stat().st_size
    print(f"TIAGo, 20 s at 1 kHz: {size / 1e6:.2f} MB")
    assert 1e6 < size < 3.5e6  # packed (gzip), meshes simplified: 10 MB as it is, 4.1 MB packed
    text, scene = read_page(out)
    assert "http://" not in text
    meshes = _stl_geometries(tiago, scene)
    assert len(meshes) >= 30
    simplified = 0
    for path, data in meshes:
        original, shown = read_stl(Path(path).read_bytes()), read_stl(data)
        if original.shape[0] <= MESH_TRIANGLES:
            assert data == Path(path).read_bytes(), path  # the file itself, embedded
            continue
        simplified += 1
        assert 0.5 * MESH_TRIANGLES <= shown.shape[0] <= MESH_TRIANGLES, (path, shown.shape)
        pts, ref = shown.reshape(-1, 3), original.reshape(-1, 3)
        diagonal = np.linalg.norm(ref.max(0) - ref.min(0))
        np.testing.assert_allclose(pts.min(0), ref.min(0), atol=0.02 * diagonal, err_msg=path)
        np.testing.assert_allclose(pts.max(0), ref.max(0), atol=0.02 * diagonal, err_msg=path)
        assert cKDTree(ref).query(pts)[0].max() < 0.05 * diagonal, path
    assert simplified >= 5
    _, clips = clips_by_path(scene)
    times, pos = track(clips[f"{VISUALS}/base_link_0"], ".position")
    pos = pos.reshape(-1, 3)
    np.testing.assert_allclose(pos[0], fk_placement(tiago, q[0], "base_link_0").translation, atol=2e-6)
    np.testing.assert_allclose(pos[-1], fk_placement(tiago, q[-1], "base_link_0").translation, atol=2e-6)
    assert times.size == 601


def test_tiago_meshes_at_full_resolution_are_the_files(tiago, tmp_path):
    t, q = synthetic_trajectory(tiago, duration=0.5)
    out = viz.export_html(tiago, t, q, tmp_path / "full.html", mesh_triangles=None)
    for path, data in _stl_geometries(tiago, read_page(out)[1]):
        assert data == Path(path).read_bytes(), path


def test_an_stl_reads_as_its_triangles_binary_and_ascii():
    """A unit cube's 12 triangles: written binary, read back; written as ASCII text, the same."""
    from mobman_pin.viz.meshes import read_stl, simplified_stl, stl_bytes

    corners = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], float)
    faces = [(0, 1, 3), (0, 3, 2), (4, 6, 7), (4, 7, 5), (0, 4, 5), (0, 5, 1)]
    faces += [(2, 3, 7), (2, 7, 6), (0, 2, 6), (0, 6, 4), (1, 5, 7), (1, 7, 3)]
    tris = corners[np.array(faces)]
    binary = stl_bytes(tris)
    assert len(binary) == 84 + 50 * 12
    np.testing.assert_array_equal(read_stl(binary), tris)
    text = "solid cube\n" + "".join(
        "facet normal 0 0 0\nouter loop\n" + "".join(f"vertex {a} {b} {c}\n" for a, b, c in tri)
        + "endloop\nendfacet\n" for tri in tris
    ) + "endsolid cube\n"  # fmt: skip
    np.testing.assert_array_equal(read_stl(text.encode()), tris)
    assert simplified_stl(binary, 100) == binary  # under the budget: as it is
    normals = np.frombuffer(binary[84:], np.dtype([("n", "<f4", 3), ("v", "<f4", 9), ("a", "<u2")]))["n"]
    np.testing.assert_allclose(np.abs(normals).sum(axis=1), 1.0)  # unit, along an axis


# ----------------------------------------------------------------------------- no server
def test_no_server_and_no_subprocess(paper_robot, tmp_path, monkeypatch):
    import meshcat.servers.zmqserver
    import meshcat.visualizer

    def forbidden(*args, **kwargs):
        raise AssertionError("export_html must not start a process")

    monkeypatch.setattr(meshcat.servers.zmqserver, "start_zmq_server_as_subprocess", forbidden)
    monkeypatch.setattr(meshcat.visualizer, "start_zmq_server_as_subprocess", forbidden)
    monkeypatch.setattr(subprocess, "Popen", forbidden)
    before = descendants(os.getpid())
    t, q = synthetic_trajectory(paper_robot, duration=2.0)
    viz.export_html(paper_robot, t, q, tmp_path / "a.html")
    after = descendants(os.getpid())
    assert set(after) <= set(before), f"new processes: {set(after) - set(before)}"
    assert not [c for c in after.values() if "meshcat" in c or "zmq" in c]


# ----------------------------------------------------------------------------- validation
def _bad_cases(robot, t, q):
    nan_q = q.copy()
    nan_q[3, 2] = np.nan
    inf_t = t.copy()
    inf_t[-1] = np.inf
    flat_t = t.copy()
    flat_t[5] = flat_t[4]
    return [
        ("q columns", dict(q=q[:, :-1]), InputError, r"q must have shape \(N, 7\)"),
        ("q 1-D", dict(q=q[0]), InputError, r"q must have shape \(N, 7\)"),
        ("t 2-D", dict(t=t[:, None]), InputError, r"t must have shape \(N,\)"),
        ("t empty", dict(t=t[:0], q=q[:0]), InputError, r"t must have shape \(N,\) with N >= 1"),
        ("N mismatch", dict(q=q[:-1]), InputError, r"same number of samples N, got 201 times and 200"),
        ("q NaN", dict(q=nan_q), InputError, r"q must be finite.*row 3, column 2"),
        ("t inf", dict(t=inf_t), InputError, r"t must be finite.*index 200"),
        ("t not increasing", dict(t=flat_t), InputError, r"strictly increasing; t\[5\]"),
        ("q text", dict(q="abc"), InputError, r"numeric arrays"),
        ("fps 0", dict(fps=0), ConfigError, r"fps must be a positive finite number"),
        ("fps < 0", dict(fps=-30), ConfigError, r"fps must be a positive finite number"),
        ("fps nan", dict(fps=float("nan")), ConfigError, r"fps must be a positive finite number"),
        ("fps text", dict(fps="fast"), ConfigError, r"fps must be a positive number"),
        ("speed 0", dict(speed=0.0), ConfigError, r"speed must be a positive"),
        (
            "path (M, 4)",
            dict(paths={"ee": np.zeros((5, 4))}),
            InputError,
            r"paths\['ee'\] must have shape \(M, 2\)",
        ),
        ("path one point", dict(paths={"ee": np.zeros((1, 2))}), InputError, r"at least 2 points"),
        (
            "path NaN",
            dict(paths={"ee": np.array([[0, 0], [np.nan, 1]])}),
            InputError,
            r"paths\['ee'\] must be finite",
        ),
        ("path label", dict(paths={3: np.zeros((3, 2))}), InputError, r"labels must be non-empty strings"),
        ("paths not a dict", dict(paths=[np.zeros((3, 2))]), InputError, r"paths must be a dict"),
        (
            "style label",
            dict(paths={"a": np.zeros((3, 2))}, path_styles={"b": {}}),
            ConfigError,
            r"not in paths",
        ),
        (
            "style color",
            dict(paths={"a": np.zeros((3, 2))}, path_styles={"a": {"color": "red"}}),
            ConfigError,
            r"'#rrggbb'",
        ),
        ("loop", dict(loop="yes"), ConfigError, r"loop must be True or False"),
        ("title", dict(title=3), ConfigError, r"title must be a string"),
        ("background", dict(background=((1, 1, 1),)), ConfigError, r"background must be two"),
        ("max_path_points", dict(max_path_points=1), ConfigError, r"max_path_points must be an integer >= 2"),
    ]


def test_bad_inputs_raise_clear_errors(paper_robot, tmp_path):
    t, q = synthetic_trajectory(paper_robot, duration=0.2)
    for name, change, exc, msg in _bad_cases(paper_robot, t, q):
        args = {"t": t, "q": q, **change}
        target = tmp_path / f"{name.replace(' ', '_')}.html"
        kwargs = {k: v for k, v in args.items() if k not in ("t", "q")}
        with pytest.raises(exc, match=msg):
            viz.export_html(paper_robot, args["t"], args["q"], target, **kwargs)
        assert not target.exists(), name
    assert list(tmp_path.iterdir()) == []
    assert issubclass(InputError, MobmanError) and issubclass(ConfigError, MobmanError)


def test_unwritable_paths(paper_robot, tmp_path):
    t, q = synthetic_trajectory(paper_robot, duration=0.2)
    with pytest.raises(InputError, match=r"folder .* does not exist"):
        viz.export_html(paper_robot, t, q, tmp_path / "missing" / "a.html")
    with pytest.raises(InputError, match=r"it is a directory"):
        viz.export_html(paper_robot, t, q, tmp_path)
    (tmp_path / "file").write_text("x")
    with pytest.raises(InputError, match=r"is not a folder"):
        viz.export_html(paper_robot, t, q, tmp_path / "file" / "a.html")
    with pytest.raises(InputError, match=r"path must be a file path"):
        viz.export_html(paper_robot, t, q, 42)
    if os.geteuid() != 0:  # root may write anywhere
        ro = tmp_path / "ro"
        ro.mkdir()
        ro.chmod(0o555)
        try:
            with pytest.raises(InputError, match=r"not writable"):
                viz.export_html(paper_robot, t, q, ro / "a.html")
        finally:
            ro.chmod(0o755)


def test_robot_without_visuals(tmp_path):
    robot = mobman_pin.load_paper_robot(load_geometry=False)
    t, q = synthetic_trajectory(robot, duration=0.2)
    with pytest.raises(ModelError, match=r"no visual model.*load_geometry=True"):
        viz.export_html(robot, t, q, tmp_path / "a.html")
    with pytest.raises(InputError, match=r"MobileManipulator"):
        viz.export_html(object(), t, q, tmp_path / "a.html")


# ----------------------------------------------------------------------------- atomic write
def test_failed_replace_leaves_no_file(paper_robot, tmp_path, monkeypatch):
    t, q = synthetic_trajectory(paper_robot, duration=0.5)

    def boom(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", boom)
    with pytest.raises(MobmanError, match=r"cannot write .*No space left"):
        viz.export_html(paper_robot, t, q, tmp_path / "a.html")
    assert list(tmp_path.iterdir()) == []
    # An existing file is left untouched.
    old = tmp_path / "old.html"
    old.write_text("previous animation")
    with pytest.raises(MobmanError):
        viz.export_html(paper_robot, t, q, old)
    assert old.read_text() == "previous animation"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["old.html"]


def test_interrupted_write_leaves_no_file(tmp_path):
    def chunks():
        yield b"<!DOCTYPE html>" + b"x" * 100_000
        raise KeyboardInterrupt

    def write(items):
        def to(tmp):
            with open(tmp, "wb") as f:
                for chunk in items:
                    f.write(chunk)

        return to

    with pytest.raises(KeyboardInterrupt):
        atomic_write(tmp_path / "a.html", write(chunks()))
    assert list(tmp_path.iterdir()) == []
    atomic_write(tmp_path / "b.html", write([b"ok"]))
    assert (tmp_path / "b.html").read_bytes() == b"ok"
    assert [p.name for p in tmp_path.iterdir()] == ["b.html"]
    assert (tmp_path / "b.html").stat().st_mode & 0o777 == 0o644


def test_overwrites_existing_file(paper_robot, tmp_path):
    t, q = synthetic_trajectory(paper_robot, duration=0.5)
    out = tmp_path / "a.html"
    out.write_text("old")
    assert viz.export_html(paper_robot, t, q, str(out)) == out
    assert out.read_text(encoding="utf-8").startswith("<!DOCTYPE html>")
    assert [p.name for p in tmp_path.iterdir()] == ["a.html"]


def test_unconvertible_visual_is_reported(tmp_path):
    import coal

    robot = mobman_pin.load_paper_robot()  # its own visual model, modified below
    shape = coal.TriangleP(np.zeros(3), np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0]))
    robot.visual_model.addGeometryObject(pin.GeometryObject("bogus", 0, pin.SE3.Identity(), shape))
    t, q = synthetic_trajectory(robot, duration=0.5)
    with pytest.warns(UserWarning, match=r"1 of 12 visuals .* not shown: \['bogus'\]"):
        out = viz.export_html(robot, t, q, tmp_path / "a.html")
    assert out.is_file()


def test_output_is_reproducible_and_anonymous(paper_robot, tmp_path):
    """meshcat's uuid1 ids (host MAC address + time) are renumbered: same input, same bytes."""
    t, q = synthetic_trajectory(paper_robot, duration=1.0)
    a = viz.export_html(paper_robot, t, q, tmp_path / "a.html", paths={"ee": np.ones((3, 2))})
    b = viz.export_html(paper_robot, t, q, tmp_path / "b.html", paths={"ee": np.ones((3, 2))})
    assert a.read_bytes() == b.read_bytes()
    _, scene = read_page(a)
    blob = repr(decode(scene["packets"]))
    assert not re.search(r"[0-9a-f]{8}-[0-9a-f]{4}-1[0-9a-f]{3}-", blob)
    obj = next(c["object"] for c in decode(scene["packets"]) if c["path"] == f"{VISUALS}/base_link_0")
    assert obj["object"]["geometry"] == obj["geometries"][0]["uuid"]
    assert obj["object"]["material"] == obj["materials"][0]["uuid"]
