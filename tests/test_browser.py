"""The exported animation in a real browser: headless Chromium, offline, from file://.

Skipped (with the reason) only when no Chromium binary is found; ``MOBMAN_REQUIRE_BROWSER=1``
(set in CI) turns that skip into a failure. ``MOBMAN_CHROMIUM`` names the binary explicitly.
The screenshots are kept in pytest's tmp folder (``--basetemp`` to choose it).
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
from pathlib import Path

import numpy as np
import pytest

from mobman_pin import viz

WINDOW = (800, 600)
TIMEOUT_S = 180.0
#: The overlay (title, clock, legend) sits in the top-left corner: not part of the 3-D view.
OVERLAY = (slice(0, 140), slice(0, 320))


def chromium_binary() -> tuple[str | None, str]:
    """The Chromium binary to use, or None and why there is none."""
    explicit = os.environ.get("MOBMAN_CHROMIUM")
    if explicit:
        found = shutil.which(explicit)
        return found, "" if found else f"MOBMAN_CHROMIUM={explicit!r} is not an executable"
    for name in ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable", "chrome"):
        found = shutil.which(name)
        if found:
            return found, ""
    return None, "no Chromium binary (chromium, chromium-browser, google-chrome) on PATH"


@pytest.fixture(scope="module")
def chromium() -> str:
    binary, reason = chromium_binary()
    if binary is None:
        if os.environ.get("MOBMAN_REQUIRE_BROWSER") == "1":
            pytest.fail(f"MOBMAN_REQUIRE_BROWSER=1 but {reason}")
        pytest.skip(reason)
    return binary


def screenshot(binary: str, page: Path, out: Path, budget_ms: int, profile: Path) -> np.ndarray:
    """Render ``page`` for ``budget_ms`` of virtual time; return the screenshot as RGB floats."""
    args = [
        binary,
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--enable-unsafe-swiftshader",
        # Networking off: no background traffic, every host unresolvable, every proxy dead.
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--disable-default-apps",
        "--no-first-run",
        "--no-default-browser-check",
        "--host-resolver-rules=MAP * ~NOTFOUND",
        "--proxy-server=http://127.0.0.1:9",
        f"--user-data-dir={profile}",
        f"--window-size={WINDOW[0]},{WINDOW[1]}",
        "--hide-scrollbars",
        f"--virtual-time-budget={budget_ms}",
        f"--screenshot={out}",
        page.resolve().as_uri(),
    ]
    # A session of its own, so a timeout can end the browser and all its helper processes.
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True)
    try:
        _, stderr = proc.communicate(timeout=TIMEOUT_S)
    except BaseException:  # timeout or Ctrl-C: end the browser and its helpers (its own group)
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        raise
    tail = stderr.decode(errors="replace")[-2000:]
    assert out.is_file(), f"no screenshot (exit code {proc.returncode}):\n{tail}"
    import matplotlib.image

    img = matplotlib.image.imread(out)
    assert img.shape[:2] == (WINDOW[1], WINDOW[0]), img.shape
    return np.asarray(img[..., :3], dtype=float)


def hsv(img: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Hue [deg], saturation and value of an RGB image in [0, 1]."""
    mx, mn = img.max(axis=2), img.min(axis=2)
    c = mx - mn
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    safe = np.where(c > 0, c, 1.0)
    h = np.where(mx == r, ((g - b) / safe) % 6, np.where(mx == g, (b - r) / safe + 2, (r - g) / safe + 4))
    h = np.where(c > 0, 60.0 * h, 0.0)
    s = np.where(mx > 0, c / np.where(mx > 0, mx, 1.0), 0.0)
    return h, s, mx


def masks(img: np.ndarray) -> dict[str, np.ndarray]:
    """Pixels in the colours of the paper robot (lit, so hue bands) and of the drawn paths."""
    h, s, v = hsv(img)
    m = {
        # links 0.95 0.55 0.10 (hue 32°) and 0.95 0.80 0.15 (hue 49°), spokes yellow
        "links": (h > 20) & (h < 62) & (s > 0.55) & (v > 0.35),
        # chassis 0.20 0.35 0.65 (hue 220°)
        "chassis": (h > 205) & (h < 235) & (s > 0.45) & (v > 0.2),
        # end effector 0.85 0.10 0.10 (hue 0°)
        "ee": ((h < 12) | (h > 348)) & (s > 0.6) & (v > 0.3),
        # path palette: teal (hue 177°) and magenta (hue 320°)
        "paths": (((h > 165) & (h < 190)) | ((h > 300) & (h < 335))) & (s > 0.25),
    }
    for k in m:
        m[k][OVERLAY] = False
    return m


def trajectory(robot, duration: float = 10.0, rate: float = 1000.0):
    """Platform along x at 0.2 m/s, wheels rolling (θ̇ = v/r), arm joints sweeping."""
    t = np.linspace(0.0, duration, round(duration * rate) + 1)
    q = np.zeros((t.size, robot.nq))
    q[:, 0] = 0.2 * t
    q[:, 3] = q[:, 4] = 0.2 / robot.geometry.r * t
    for j in range(robot.nq - 5):
        q[:, 5 + j] = 0.6 * np.sin(2.0 * np.pi * t / 5.0 + j)
    return t, q


@pytest.fixture(scope="module")
def shots(chromium, paper_robot, tmp_path_factory):
    folder = tmp_path_factory.mktemp("browser")
    t, q = trajectory(paper_robot)
    ee = np.array([paper_robot.end_effector_position(x) for x in q[::10]])
    page = viz.export_html(
        paper_robot,
        t,
        q,
        folder / "paper.html",
        paths={"ee desired": ee, "ee actual": ee, "platform desired": q[:, :2], "platform actual": q[:, :2]},
    )
    images = {}
    for budget in (1500, 6500, 13000):
        images[budget] = screenshot(
            chromium, page, folder / f"paper_{budget}ms.png", budget, folder / f"profile_{budget}"
        )
    return images


@pytest.mark.slow  # headless Chromium renders the page (~15 s with its start)
def test_screenshot_shows_the_robot_and_the_paths(shots):
    for budget, img in shots.items():
        assert img.std() > 0.05, f"{budget} ms: blank canvas"
        colours = np.unique((img * 255).astype(np.uint8).reshape(-1, 3), axis=0)
        assert len(colours) > 200, f"{budget} ms: only {len(colours)} colours"
        m = masks(img)
        assert m["links"].sum() > 150, f"{budget} ms: orange/yellow links not visible ({m['links'].sum()} px)"
        assert m["chassis"].sum() > 300, f"{budget} ms: blue chassis not visible ({m['chassis'].sum()} px)"
        assert m["ee"].sum() > 3, f"{budget} ms: red end effector not visible ({m['ee'].sum()} px)"
        assert m["paths"].sum() > 300, f"{budget} ms: paths not drawn ({m['paths'].sum()} px)"
        # The robot is in the picture, not cut at its border.
        ys, xs = np.nonzero(m["chassis"])
        assert 20 < xs.min() and xs.max() < WINDOW[0] - 20 and 20 < ys.min() and ys.max() < WINDOW[1] - 20


@pytest.mark.slow
def test_animation_plays_and_loops(shots):
    (early, img_a), (late, img_b), (_, img_c) = sorted(shots.items())
    assert np.abs(img_a - img_b).mean() > 1e-3, "the two screenshots are identical"
    # The platform drives along +x at 0.2 m/s: (late - early) s later, the chassis has moved
    # across the screen (the camera looks from the side, x to the right).
    xa = np.nonzero(masks(img_a)["chassis"])[1].mean()
    xb = np.nonzero(masks(img_b)["chassis"])[1].mean()
    assert xb - xa > 30, f"chassis centroid moved {xb - xa:.1f} px in {(late - early) / 1000} s"
    # The clip lasts 10 s and loops: after 13 s of page time the robot is back near the start.
    xc = np.nonzero(masks(img_c)["chassis"])[1].mean()
    assert xc < xb - 30, f"no loop: chassis at {xc:.0f} px after 13 s, {xb:.0f} px after {late / 1000} s"


@pytest.mark.slow  # TIAGo's meshes in a browser (~10 s)
def test_tiago_meshes_render(chromium, tiago, tmp_path):
    t, q = trajectory(tiago, duration=6.0)
    page = viz.export_html(tiago, t, q, tmp_path / "tiago.html", paths={"platform actual": q[:, :2]})
    img = screenshot(chromium, page, tmp_path / "tiago.png", 3000, tmp_path / "profile")
    _, s, v = hsv(img)
    dark = (v < 0.25) & (s < 0.3)  # TIAGo's dark grey arm links (STL meshes, colour 0.1 0.1 0.1)
    dark[OVERLAY] = False
    dark[:30, 540:] = False  # meshcat's "Open Controls" bar
    assert dark.sum() > 300, f"TIAGo's meshes are not visible ({dark.sum()} dark px)"
    ys, xs = np.nonzero(dark)
    assert 20 < xs.min() and xs.max() < WINDOW[0] - 20 and 20 < ys.min()
