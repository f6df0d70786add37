"""The page of the HTML export: one self-contained document with meshcat's viewer inlined, the
recorded packets embedded and replayed in order, an overlay with the title, clock and legend."""

from __future__ import annotations

import base64
import html
import json
import re
from collections.abc import Iterable
from importlib import resources
from typing import Any

from ..errors import MobmanError

__all__ = ["html_page"]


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


def html_page(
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
